"""``codesign reproduce``: reproduce Tables 4.1, 4.2 and Figure 4.10 of the thesis; write report.md."""

from __future__ import annotations

import argparse
import contextlib
import io
import sys
from pathlib import Path

from codesign_nlp.app.commands.arguments import EXIT_SOLVER_FAILED, add_output_flags, level_count, time_limit
from codesign_nlp.app.console import Verbosity, format_table
from codesign_nlp.app.reproduce import DEFAULT_TIME_LIMIT_S, TARGETS, run_reproduction
from codesign_nlp.app.reproduce import summary_rows as reproduce_summary_rows

__all__ = ["add_arguments", "run"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The arguments of the subcommand."""
    parser.add_argument("targets", nargs="*", default=["all"],
                        choices=["all", *TARGETS],
                        help="what to reproduce (default all)")
    parser.add_argument("--out", type=Path, default=None, help="output folder (default results/reproduce)")
    parser.add_argument("--quick", action="store_true",
                        help="reduced iteration limits, for CI (numbers not converged)")
    parser.add_argument("--time-limit", type=time_limit, default=DEFAULT_TIME_LIMIT_S,
                        help=f"wall-time limit of every solve in s (default {DEFAULT_TIME_LIMIT_S:g}; 0: none)")
    parser.add_argument("--no-animations", action="store_true",
                        help="do not render the experiments' animations (they need an OpenGL context)")
    parser.add_argument("--no-calibrated", action="store_true",
                        help="skip the like-for-like rows of the calibrated files (problems/thesis/)")
    parser.add_argument("--refine", action="store_true",
                        help="also refine Table 4.1's Ipopt solves and Table 4.2's solve and report the thesis's "
                             "discretisation and the converged one side by side (not Figure 4.10: too costly)")
    parser.add_argument("--max-levels", type=level_count, default=4,
                        help="with --refine: most levels per solve, the file's included (default 4)")
    add_output_flags(parser)


def run(args: argparse.Namespace) -> int:
    """Reproduce chapter 4; exit 0 when every step ran, 2 when one failed."""
    argv = ["reproduce", *args.targets] + (["--out", str(args.out)] if args.out else []) + (["--quick"] if args.quick else [])
    argv += ["--refine", "--max-levels", str(args.max_levels)] if args.refine else []
    out = args.out if args.out else Path("results") / "reproduce"
    verbosity = Verbosity.from_flags(args.quiet, args.verbose)
    with contextlib.redirect_stdout(io.StringIO()) if verbosity == Verbosity.QUIET else contextlib.nullcontext():
        run = run_reproduction(args.targets, out, quick=args.quick, argv=argv, time_limit_s=args.time_limit,
                               verbosity=verbosity, animate=not args.no_animations,
                               refine_levels=args.max_levels if args.refine else 0,
                               calibrated=not args.no_calibrated)
    print(format_table(reproduce_summary_rows(run), title="codesign reproduce" + (" (quick)" if args.quick else "")))
    for section in run.sections:
        for step in section.steps:
            if not step.ok:
                print(f"codesign: error: {section.target}: {step.name} failed: {step.error}", file=sys.stderr)
    return 0 if run.ok else EXIT_SOLVER_FAILED
