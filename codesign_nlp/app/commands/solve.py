"""``codesign solve``: solve a problem file with one solver and write result.json, solution.npz and figures."""

from __future__ import annotations

import argparse
import importlib
import sys
import time
from pathlib import Path

from codesign_nlp.app.commands.arguments import EXIT_INTERRUPTED, EXIT_SOLVER_FAILED, add_output_flags, iteration_limit
from codesign_nlp.app.console import (
    ProgressObserver,
    Verbosity,
    format_table,
    format_value,
    quiet_native_stderr,
    solve_summary,
    solver_output_overrides,
    status_line,
)
from codesign_nlp.app.pipeline import iteration_limit_overrides, load_and_transcribe, solve_transcribed, write_outcome
from codesign_nlp.exceptions import SolveInterrupted
from codesign_nlp.results.store import check_output_folder
from codesign_nlp.solvers.registry import SOLVERS

__all__ = ["FIGURES_MODULE", "add_arguments", "run"]

FIGURES_MODULE = "codesign_nlp.app.figures"
"""The module whose ``write_solve_figures`` draws the figures; imported only when they are asked for
(``--no-plots`` does not pay for Matplotlib)."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The arguments of the subcommand."""
    parser.add_argument("problem", type=Path)
    parser.add_argument("--solver", default="ipopt", choices=SOLVERS.names(), metavar="SOLVER",
                        help=f"solver (default ipopt): {SOLVERS.help_text()}")
    parser.add_argument("--out", type=Path, default=None, help="output folder (default results/<problem>/<solver>)")
    parser.add_argument("--max-iterations", type=iteration_limit, default=None,
                        help="override max_iterations and pg_max_iterations of the file")
    parser.add_argument("--plots", action=argparse.BooleanOptionalAction, default=True,
                        help="write figures beside result.json (default on)")
    add_output_flags(parser)


def run(args: argparse.Namespace) -> int:
    """Solve a problem file with one solver; exit 0 if it converged, 2 if not (the result is written)."""
    started = time.perf_counter()
    verbosity = Verbosity.from_flags(args.quiet, args.verbose)
    overrides = {**solver_output_overrides(verbosity), **iteration_limit_overrides(args.max_iterations)}
    with quiet_native_stderr(echo=verbosity >= Verbosity.VERBOSE):
        transcribed = load_and_transcribe(args.problem, overrides)
    out = check_output_folder(args.out if args.out else Path("results") / transcribed.problem.name / args.solver)
    nlp = transcribed.nlp
    if verbosity >= Verbosity.NORMAL:
        print(f"codesign solve: {transcribed.problem.name} with {args.solver}: {nlp.n_variables} variables, "
              f"{nlp.constraint_lower.size} constraints, {transcribed.n_residuals} torque residuals "
              f"(set up in {format_value(transcribed.transcription_time_s, 's', 2)})", flush=True)
    progress = ProgressObserver() if verbosity == Verbosity.NORMAL else None
    try:
        outcome = solve_transcribed(transcribed, args.solver, observer=progress)
    except SolveInterrupted as interrupt:  # Ctrl-C: save the last iterate, then exit 130
        write_outcome(interrupt.outcome, out)
        print(f"codesign: interrupted after {interrupt.outcome.result.iterations} iterations; "
              f"the last iterate was written to {out}", file=sys.stderr)
        return EXIT_INTERRUPTED
    result = outcome.result
    arrays = write_outcome(outcome, out)
    files = [out / "result.json", out / "solution.npz"]
    if args.plots:
        topology = {f.name: (f.parent, f.kind) for f in transcribed.nlp.design0.frames}
        weights = {task.name: task.weight for task in transcribed.nlp.tasks}
        files += importlib.import_module(FIGURES_MODULE).write_solve_figures(arrays, outcome.record, topology, out, weights=weights)
    print(format_table(solve_summary(outcome.record, result, files, time.perf_counter() - started),
                       title=f"{transcribed.problem.name} / {args.solver}"))
    if not result.success:
        print(f"codesign: {status_line(result)}", file=sys.stderr)
        return EXIT_SOLVER_FAILED
    return 0
