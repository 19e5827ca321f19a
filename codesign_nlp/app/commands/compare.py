"""``codesign compare``: run several solvers from one initial point; write compare.json and effort_history.png."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from codesign_nlp.app.commands.arguments import EXIT_INVALID_INPUT, add_output_flags, iteration_limit
from codesign_nlp.app.comparison import DEFAULT_SOLVERS, compare_transcribed
from codesign_nlp.app.comparison import format_table as format_comparison_table
from codesign_nlp.app.console import Verbosity, quiet_native_stderr, solver_output_overrides
from codesign_nlp.app.pipeline import iteration_limit_overrides, load_and_transcribe
from codesign_nlp.solvers.registry import SOLVERS

__all__ = ["add_arguments", "run"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The arguments of the subcommand."""
    parser.add_argument("problem", type=Path)
    parser.add_argument("--solvers", default=",".join(DEFAULT_SOLVERS),
                        help=f"comma-separated solver names (default {','.join(DEFAULT_SOLVERS)}); "
                        f"{SOLVERS.help_text()}")
    parser.add_argument("--out", type=Path, default=None, help="output folder (default results/<problem>/compare)")
    parser.add_argument("--max-iterations", type=iteration_limit, default=None,
                        help="override max_iterations and pg_max_iterations of the file")
    add_output_flags(parser)


def run(args: argparse.Namespace) -> int:
    """Run several solvers from one initial point; exit 1 for an unknown solver name."""
    names = [n.strip() for n in args.solvers.split(",") if n.strip()]
    unknown = [n for n in names if n not in SOLVERS]
    if not names or unknown:
        print(f"codesign: error: unknown solver(s) {unknown} (choose from {', '.join(SOLVERS.names())})",
              file=sys.stderr)
        return EXIT_INVALID_INPUT
    verbosity = Verbosity.from_flags(args.quiet, args.verbose)
    overrides = {**solver_output_overrides(verbosity), **iteration_limit_overrides(args.max_iterations)}
    with quiet_native_stderr(echo=verbosity >= Verbosity.VERBOSE):
        transcribed = load_and_transcribe(args.problem, overrides)
    out = Path(args.out) if args.out else Path("results") / transcribed.problem.name / "compare"
    records = compare_transcribed(transcribed, names, out, log=print if verbosity >= Verbosity.NORMAL else None)
    print(format_comparison_table(records))
    print(f"wrote {out / 'compare.json'} and {out / 'effort_history.png'}")
    return 0
