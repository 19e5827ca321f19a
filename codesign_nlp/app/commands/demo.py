"""``codesign demo``: print the frames and link lengths of designs (default the shipped 2-R file)."""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from codesign_nlp.app.console import quiet_native_stderr
from codesign_nlp.app.shipped import DEMO_PROBLEM, resolve_problem_path
from codesign_nlp.problem.load import load_problem

__all__ = ["add_arguments", "run"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The arguments of the subcommand."""
    parser.add_argument("problems", nargs="*", type=Path, default=[],
                        help=f"problem files or names of shipped ones (default {DEMO_PROBLEM})")


def _print_design(title: str, design) -> None:
    print(f"== {title}")
    for frame in design.frames:
        p = np.round(frame.position, 4).tolist()
        z = np.round(frame.axis, 4).tolist()
        print(f"  {frame.name:<18} {frame.kind:<12} parent={str(frame.parent):<12} position={p} z_axis={z}")
    for name, length in design.link_lengths().items():
        print(f"  link {name:<34} {length:.4f} m")


def run(args: argparse.Namespace) -> int:
    """Print the designs of problem files (default the shipped 2-R file, found from any folder)."""
    for path in args.problems or [DEMO_PROBLEM]:
        path = resolve_problem_path(path)
        with quiet_native_stderr():
            problem = load_problem(path)
        _print_design(f"{problem.name} ({path})", problem.build_design())
    return 0
