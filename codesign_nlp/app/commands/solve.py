"""``codesign solve``: solve a problem file with one solver and write result.json, solution.npz and figures."""

from __future__ import annotations

import argparse
import importlib
import sys
import time
from pathlib import Path

from codesign_nlp.app.commands.arguments import (
    EXIT_INTERRUPTED,
    EXIT_SOLVER_FAILED,
    add_output_flags,
    iteration_limit,
    level_count,
    refine_tolerance,
)
from codesign_nlp.app.console import (
    ProgressObserver,
    Verbosity,
    format_table,
    format_value,
    quiet_native_stderr,
    refinement_rows,
    solve_summary,
    solver_output_overrides,
    status_line,
)
from codesign_nlp.app.pipeline import (
    iteration_limit_overrides,
    load_and_transcribe,
    solve_refined,
    solve_transcribed,
    write_outcome,
)
from codesign_nlp.app.refine import RefinementPlan
from codesign_nlp.exceptions import CodesignError, SolveInterrupted
from codesign_nlp.results.store import check_output_folder
from codesign_nlp.solvers.registry import SOLVERS

__all__ = ["FIGURES_MODULE", "add_arguments", "refinement_plan", "run"]

FIGURES_MODULE = "codesign_nlp.app.figures"
"""The module whose ``write_solve_figures`` and ``plot_refinement`` draw the figures; imported only when
they are asked for (``--no-plots`` does not pay for Matplotlib)."""


def refinement_plan(args: argparse.Namespace, transcribed) -> RefinementPlan | None:
    """The refinement of ``solve``: --refine (or the file's ``[solver] refine``), --check-discretisation, or None.

    Raises:
        CodesignError: --refine with --check-discretisation, or
            --refine-tolerance / --max-levels without a refinement.
    """
    if args.check_discretisation:
        if args.refine:
            raise CodesignError("--refine and --check-discretisation exclude each other (the check is one level up)")
        if args.refine_tolerance is not None or args.max_levels is not None:
            raise CodesignError("--refine-tolerance and --max-levels need --refine, not --check-discretisation")
        return RefinementPlan.discretisation_check()
    refine = transcribed.refinement.refine if args.refine is None else args.refine
    if not refine:
        if args.refine_tolerance is not None or args.max_levels is not None:
            raise CodesignError("--refine-tolerance and --max-levels need --refine (or [solver] refine = true)")
        return None
    return RefinementPlan.from_settings(transcribed.refinement, args.refine_tolerance, args.max_levels)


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
    parser.add_argument("--refine", action=argparse.BooleanOptionalAction, default=None,
                        help="re-solve warm-started with knot spans and samples x 2 until the optimum stops moving "
                             "(default: the file's [solver] refine)")
    parser.add_argument("--refine-tolerance", type=refine_tolerance, default=None,
                        help="relative change of the effort and every design variable between two levels under "
                             "which --refine stops (default: [solver] refine_tolerance, else 1e-3)")
    parser.add_argument("--max-levels", type=level_count, default=None,
                        help="most levels --refine solves, the file's included (default: [solver] "
                             "refine_max_levels, else 4)")
    parser.add_argument("--check-discretisation", action="store_true",
                        help="also solve one level finer (warm-started) and warn if the optimum moves by > 1 %%")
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
    plan = refinement_plan(args, transcribed)
    refined = None
    try:
        if plan is None:
            outcome = solve_transcribed(transcribed, args.solver, observer=progress)
        else:
            refined = solve_refined(transcribed, args.solver, plan, observer=progress)
            outcome = refined.outcome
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
        figures = importlib.import_module(FIGURES_MODULE)
        files += figures.write_solve_figures(arrays, outcome.record, topology, out, weights=weights)
        if refined is not None:
            files.append(figures.plot_refinement(refined.discretisation, out / figures.REFINEMENT_FIGURE,
                                                 title=f"{transcribed.problem.name} / {args.solver}: refinement"))
    print(format_table(solve_summary(outcome.record, result, files, time.perf_counter() - started),
                       title=f"{transcribed.problem.name} / {args.solver}"))
    if refined is not None:
        print(format_table(refinement_rows(refined.discretisation), title="discretisation (level 0 is the file's)"))
        if plan.check and not refined.converged:
            change = refined.changes[-1].largest if refined.changes else float("nan")
            print(f"codesign: warning: one level finer (knot spans and samples x 2) the effort or a design variable "
                  f"moves by {100 * change:.2g} % (> {100 * plan.tolerance:g} %): the discretisation, not the "
                  "physics, limits this optimum; solve with --refine", file=sys.stderr)
    if not result.success:
        print(f"codesign: {status_line(result)}", file=sys.stderr)
        return EXIT_SOLVER_FAILED
    if refined is not None and refined.stop_reason.startswith("solve failed"):
        print(f"codesign: refinement {refined.stop_reason}", file=sys.stderr)
        return EXIT_SOLVER_FAILED
    return 0
