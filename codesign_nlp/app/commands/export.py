"""``codesign export``: write a solve's initial or optimised design with its inertias as URDF or MJCF."""

from __future__ import annotations

import argparse
from pathlib import Path

from codesign_nlp.export import export_result_design

__all__ = ["add_arguments", "run"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The arguments of the subcommand."""
    parser.add_argument("result_dir", type=Path, help="folder with result.json and solution.npz")
    parser.add_argument("--format", required=True, choices=["urdf", "mjcf"])
    parser.add_argument("--design", default="optimised", choices=["initial", "optimised"])
    parser.add_argument("--output", type=Path, default=None, help="output file (default DIR/design_<design>.urdf or .xml)")


def run(args: argparse.Namespace) -> int:
    """Write a design of a solve (with its design-rule inertias) as URDF or MJCF."""
    path = export_result_design(args.result_dir, args.format, args.design, args.output)
    print(f"wrote {path}")
    return 0
