"""``codesign sweep``: solve a sweep file's points on Dask; ``--summary`` and ``--sensitivity``."""

from __future__ import annotations

import argparse
from pathlib import Path

from codesign_nlp.app.commands.arguments import add_output_flags
from codesign_nlp.app.console import Verbosity
from codesign_nlp.app.sweep.command import sensitivity_command, summary_command, sweep_command
from codesign_nlp.exceptions import CodesignError
from codesign_nlp.solvers.registry import SOLVERS

__all__ = ["add_arguments", "run"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The arguments of the subcommand."""
    parser.add_argument("file", nargs="?", type=Path, default=None,
                        help="sweep file (a problem file with --sensitivity)")
    parser.add_argument("--out", type=Path, default=None, help="sweep folder (default results/sweeps/<sweep file>)")
    parser.add_argument("--scheduler", default=None, metavar="ADDRESS",
                        help="Dask scheduler address, e.g. tcp://host:8786 (default: a local cluster)")
    parser.add_argument("--workers", type=int, default=None, help="local cluster worker processes (default: cores)")
    parser.add_argument("--threads-per-worker", type=int, default=1, help="local cluster threads per worker (default 1)")
    parser.add_argument("--force", action="store_true", help="solve finished points again (default: resume)")
    parser.add_argument("--summary", type=Path, default=None, metavar="DIR", help="print the table of a sweep folder")
    parser.add_argument("--sensitivity", default=None, metavar="KEY",
                        help="central-difference sensitivity of the optimum to the number at KEY of the problem file")
    parser.add_argument("--step", type=float, default=None, help="--sensitivity step h (default 1e-3 max(1, |p|))")
    parser.add_argument("--solver", default="ipopt", choices=SOLVERS.names(), metavar="SOLVER",
                        help="--sensitivity solver (default ipopt)")
    add_output_flags(parser)  # -v: as the default (the points' solver logs follow the file's solver.print_level)


def run(args: argparse.Namespace) -> int:
    """Run a sweep file (default), print a sweep folder's table (--summary) or a local sensitivity (--sensitivity)."""
    if args.summary is not None:
        return summary_command(args.summary)
    if args.file is None:
        raise CodesignError("codesign sweep needs a sweep file (or --summary DIR, or a problem file with --sensitivity)")
    if args.sensitivity is not None:
        return sensitivity_command(args.file, args.sensitivity, args.step, args.solver, args.out)
    return sweep_command(args.file, args.out, scheduler=args.scheduler, workers=args.workers,
                         threads_per_worker=args.threads_per_worker, force=args.force,
                         verbosity=Verbosity.from_flags(args.quiet, args.verbose))
