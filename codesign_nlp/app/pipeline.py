"""The one solve pipeline: load a problem file, transcribe it, solve it, write the result.

``codesign solve``, ``codesign compare`` and ``codesign reproduce`` all go
through these steps:

1. :func:`load_and_transcribe` -- the problem, its solver settings (with
   overrides such as ``max_iterations`` or ``print_level``) and transcription
   options from the file; the NLP (:func:`codesign_nlp.nlp.transcribe.transcribe`)
   and its initial point. ``compare`` does this once for all its solvers.
2. :func:`solve_transcribed` -- build a registered solver
   (:data:`codesign_nlp.solvers.registry.SOLVERS`) and run it from x0,
   telling a :class:`~codesign_nlp.solvers.base.SolveObserver` (progress,
   time limits, histories).
3. :func:`write_outcome` -- ``result.json`` and ``solution.npz``
   (:mod:`codesign_nlp.results.store`).

:func:`solve_file` is the three in a row.
"""

from __future__ import annotations

import dataclasses
import tempfile
import time
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import TYPE_CHECKING, Any, Mapping

import numpy as np

from codesign_nlp.app.refine import (
    LevelChange,
    LevelSummary,
    RefinementPlan,
    level_summary,
    refined_options,
    refined_problem,
    relative_changes,
    warm_start,
)
from codesign_nlp.exceptions import CodesignError, ResultWriteError, SolveInterrupted, SolverError
from codesign_nlp.nlp.transcribe import transcribe
from codesign_nlp.problem.load import (
    Problem,
    load_problem_text,
    load_refinement_settings,
    load_solver_settings,
    load_transcription_options,
    read_problem_text,
)
from codesign_nlp.results.store import (
    check_output_folder,
    discretisation_record,
    result_record,
    solution_arrays,
    write_result,
)
from codesign_nlp.solvers.base import CompositeObserver, HistoryObserver, SolveObserver, SolveResult, SolverRegistry
from codesign_nlp.solvers.registry import SOLVERS
from codesign_nlp.solvers.settings import RefinementSettings, SolverSettings

if TYPE_CHECKING:
    from codesign_nlp.nlp.base import NLP

__all__ = [
    "RefinedOutcome",
    "SolveOutcome",
    "Transcribed",
    "apply_overrides",
    "interrupted_result",
    "iteration_limit_overrides",
    "load_and_transcribe",
    "solve_file",
    "solve_refined",
    "solve_transcribed",
    "write_outcome",
]


@dataclass(frozen=True, eq=False)
class Transcribed:
    """A loaded and transcribed problem file, ready for any solver.

    Attributes:
        path: The problem file.
        problem: The loaded :class:`~codesign_nlp.problem.spec.Problem`.
        settings: Its solver settings, overrides applied.
        nlp: The transcribed NLP.
        x0: (n_variables,) initial point ``nlp.initial_guess()``.
        transcription_time_s: Wall time of the transcription and the initial
            guess [s].
        refinement: The file's ``[solver]`` refinement keys (apart from the
            solver settings, never in the Problem).
    """

    path: Path
    problem: Problem
    settings: SolverSettings
    nlp: NLP
    x0: np.ndarray
    transcription_time_s: float
    refinement: RefinementSettings = RefinementSettings()

    @property
    def n_residuals(self) -> int:
        """Length of the torque residual r(x)."""
        return int(self.nlp.residual_sparsity.size1())


@dataclass(eq=False)
class SolveOutcome:
    """One solver's run on a transcribed problem.

    Attributes:
        transcribed: The problem and NLP it ran on.
        solver: The solver's name.
        x0: The start point it ran from.
        result: Its :class:`~codesign_nlp.solvers.base.SolveResult`.
        setup_time_s: Wall time of building the solver (e.g. the AD
            expression of ``ipopt-ad``) [s].
        settings: The settings the solver ran with (the file's, overrides
            and the solver's fixed settings applied,
            :meth:`~codesign_nlp.solvers.base.SolverRegistry.settings_for`);
            None: ``transcribed.settings``.
        discretisation: The ``discretisation`` record of a refinement
            (:func:`codesign_nlp.results.store.discretisation_record`), or None.
    """

    transcribed: Transcribed
    solver: str
    x0: np.ndarray
    result: SolveResult
    setup_time_s: float
    settings: SolverSettings | None = None
    discretisation: dict | None = None

    @property
    def problem(self) -> Problem:
        return self.transcribed.problem

    @property
    def nlp(self) -> NLP:
        return self.transcribed.nlp

    @cached_property
    def record(self) -> dict:
        """The ``result.json`` record (:func:`codesign_nlp.results.store.result_record`), computed once."""
        return result_record(self.problem, self.nlp, self.result, self.x0,
                             self.transcribed.settings if self.settings is None else self.settings,
                             self.discretisation)


def iteration_limit_overrides(max_iterations: int | None) -> dict[str, int]:
    """Settings overrides of one iteration limit for every solver (Ipopt's and the projected gradient's).

    Returns:
        ``{"max_iterations": n, "pg_max_iterations": n}``, empty for None.
    """
    if max_iterations is None:
        return {}
    return {"max_iterations": max_iterations, "pg_max_iterations": max_iterations}


def apply_overrides(settings: SolverSettings, overrides: Mapping[str, Any] | None) -> SolverSettings:
    """The settings with some fields replaced (validated as the file's own values).

    Raises:
        SolverError: an override that is not a setting, or an invalid value.
    """
    if not overrides:
        return settings
    for name, value in overrides.items():
        problem = SolverSettings.check_value(name, value)
        if problem is not None:
            raise SolverError(f"solver setting override {name} {problem}")
    return dataclasses.replace(settings, **overrides)


def load_and_transcribe(path: str | Path, overrides: Mapping[str, Any] | None = None) -> Transcribed:
    """Load a problem file and transcribe it.

    Args:
        path: Problem file (TOML).
        overrides: Solver-settings fields replacing the file's ``[solver]``
            values (e.g. ``{"print_level": 0}``, :func:`iteration_limit_overrides`).

    Raises:
        ProblemFileError, UnreachableTaskError, ...: the file's errors
            (:mod:`codesign_nlp.problem.load`, the transcription).
        SolverError: an invalid override.
    """
    path = Path(path)
    problem = load_problem_text(read_problem_text(path), path)
    settings = apply_overrides(load_solver_settings(path), overrides)
    refinement = load_refinement_settings(path)
    start = time.perf_counter()
    nlp = transcribe(problem, load_transcription_options(path))
    x0 = nlp.initial_guess()
    return Transcribed(path, problem, settings, nlp, x0, time.perf_counter() - start, refinement)


def solve_transcribed(
    transcribed: Transcribed,
    solver_name: str,
    *,
    x0: np.ndarray | None = None,
    observer: SolveObserver | None = None,
    registry: SolverRegistry = SOLVERS,
) -> SolveOutcome:
    """Build a registered solver and run it on a transcribed problem.

    Args:
        transcribed: From :func:`load_and_transcribe`.
        solver_name: A name of the registry.
        x0: Start point (default ``transcribed.x0``; the solver gets a copy).
        observer: Told the start, every iteration and the result.
        registry: Where the solver is looked up (default the package's).

    Returns:
        The :class:`SolveOutcome` (also for a solver that did not converge).

    Raises:
        SolverError: an unknown solver name; a solver that cannot run.
        SolveInterrupted: Ctrl-C during the solve; its ``outcome`` has the
            last iterate (:func:`interrupted_result`), for :func:`write_outcome`.
    """
    x0 = transcribed.x0 if x0 is None else x0
    start = time.perf_counter()
    solver = registry.create(solver_name, transcribed.settings, transcribed.nlp)
    setup_time = time.perf_counter() - start
    history = HistoryObserver()
    evaluations_before = transcribed.nlp.jacobian_evaluations
    settings = registry.settings_for(solver_name, transcribed.settings)
    solve_start = time.perf_counter()
    try:
        result = solver.solve(transcribed.nlp, x0.copy(), CompositeObserver([history, observer]))
    except KeyboardInterrupt as interrupt:
        result = interrupted_result(
            solver_name, history, x0, time.perf_counter() - solve_start,
            transcribed.nlp.jacobian_evaluations - evaluations_before,
        )
        outcome = SolveOutcome(transcribed, solver_name, x0, result, setup_time, settings)
        raise SolveInterrupted(
            f"{solver_name} interrupted after {result.iterations} iterations", outcome
        ) from interrupt
    return SolveOutcome(transcribed, solver_name, x0, result, setup_time, settings)


def interrupted_result(
    solver_name: str, history: HistoryObserver, x0: np.ndarray, wall_time_s: float, jacobian_evaluations: int
) -> SolveResult:
    """The result of a solve stopped by Ctrl-C, from what its observer saw.

    Args:
        solver_name: The solver's name.
        history: The observer of the solve (its start, records and last
            finite iterate).
        x0: The start point, saved when no iterate was reported yet.
        wall_time_s: Wall time of the solve until the interrupt [s].
        jacobian_evaluations: Torque-Jacobian evaluations until then.

    Returns:
        Status ``"interrupted"``, ``success`` False, ``x`` the last finite
        iterate (else x0), ``effort_final`` its effort [N^2 m^2 s] (NaN
        without an iterate and a start record), the history so far.
    """
    effort_initial = float("nan") if history.start is None else history.start.effort_initial
    last = history.last
    return SolveResult(
        solver=solver_name,
        status="interrupted",
        success=False,
        iterations=0 if last is None else last.iteration,
        wall_time_s=wall_time_s,
        x=np.array(x0, dtype=float) if last is None else last.x.copy(),
        effort_initial=effort_initial,
        effort_final=effort_initial if last is None else last.effort,
        jacobian_evaluations=jacobian_evaluations,
        history=history.history(),
    )


def write_outcome(outcome: SolveOutcome, out_dir: str | Path) -> dict[str, np.ndarray]:
    """Write ``result.json`` and ``solution.npz`` of a solve into out_dir (created).

    If out_dir cannot be written (after a long solve: e.g. its disk filled
    up or it was removed), the result goes to a fallback folder, so that the
    solve is not lost: ``./codesign-unsaved-<problem>-<solver>-XXXX`` or, if
    the working folder is not writable either, the same in the system's
    temporary folder.

    Returns:
        The arrays written to ``solution.npz``.

    Raises:
        ResultWriteError: out_dir could not be written; its message names
            the fallback folder the result was written to (``fallback``;
            None if that failed too).
    """
    arrays = solution_arrays(outcome.nlp, outcome.result.x, outcome.x0)
    try:
        write_result(Path(out_dir), outcome.record, arrays)
        return arrays
    except (OSError, CodesignError) as error:
        reason = f"cannot write the result to {out_dir} ({getattr(error, 'strerror', None) or error})"
    prefix = f"codesign-unsaved-{outcome.problem.name}-{outcome.solver}-"
    for parent in (Path.cwd(), Path(tempfile.gettempdir())):
        try:
            fallback = Path(tempfile.mkdtemp(prefix=prefix, dir=parent)) / "result"
            write_result(fallback, outcome.record, arrays)
        except OSError:
            continue
        raise ResultWriteError(f"{reason}; the result was written to {fallback} instead", fallback)
    raise ResultWriteError(f"{reason}; no fallback folder could be written either")


def solve_file(
    path: str | Path,
    solver_name: str,
    *,
    overrides: Mapping[str, Any] | None = None,
    observer: SolveObserver | None = None,
    out_dir: str | Path | None = None,
) -> SolveOutcome:
    """Load, transcribe and solve a problem file; write the result when out_dir is given.

    Args:
        path: Problem file (TOML).
        solver_name: A registered solver name.
        overrides: Solver-settings overrides (see :func:`load_and_transcribe`).
        observer: Told the start, every iteration and the result.
        out_dir: Folder for ``result.json`` and ``solution.npz`` (None: write
            nothing).

    Returns:
        The :class:`SolveOutcome`.

    Raises:
        CodesignError: out_dir cannot be a writable folder (checked before
            the solve, see :func:`check_output_folder`).
        ResultWriteError: writing failed after the solve (see :func:`write_outcome`).
    """
    transcribed = load_and_transcribe(path, overrides)
    if out_dir is not None:
        check_output_folder(out_dir)
    outcome = solve_transcribed(transcribed, solver_name, observer=observer)
    if out_dir is not None:
        write_outcome(outcome, out_dir)
    return outcome


@dataclass(eq=False)
class RefinedOutcome:
    """A solve repeated on ever finer discretisations (:func:`solve_refined`).

    Attributes:
        plan: The :class:`~codesign_nlp.app.refine.RefinementPlan` it followed.
        outcomes: One :class:`SolveOutcome` per level, the file's first.
        levels: Their :class:`~codesign_nlp.app.refine.LevelSummary`.
        changes: The :class:`~codesign_nlp.app.refine.LevelChange` between
            successive levels.
        stop_reason: ``"converged"``, ``"level limit"`` or ``"solve failed
            at level L"``.
    """

    plan: RefinementPlan
    outcomes: list[SolveOutcome]
    levels: list[LevelSummary]
    changes: list[LevelChange]
    stop_reason: str

    @property
    def converged(self) -> bool:
        """True when the last two levels agree within the plan's tolerance."""
        return bool(self.changes) and self.changes[-1].largest < self.plan.tolerance

    @cached_property
    def discretisation(self) -> dict:
        """The ``discretisation`` record of ``result.json``."""
        return discretisation_record(
            [level.as_record() for level in self.levels], [change.as_record() for change in self.changes],
            tolerance=self.plan.tolerance, max_levels=self.plan.max_levels, check=self.plan.check,
            stop_reason=self.stop_reason,
        )

    @cached_property
    def outcome(self) -> SolveOutcome:
        """The file's solve (level 0) carrying the ``discretisation`` record: what :func:`write_outcome` writes."""
        return dataclasses.replace(self.outcomes[0], discretisation=self.discretisation)


def solve_refined(
    transcribed: Transcribed,
    solver_name: str,
    plan: RefinementPlan,
    *,
    observer: SolveObserver | None = None,
    registry: SolverRegistry = SOLVERS,
) -> RefinedOutcome:
    """Solve the file's discretisation, then finer ones warm-started, until the optimum stops moving.

    Level ``L + 1`` is :func:`~codesign_nlp.app.refine.refined_problem` of
    level ``L`` (knot spans and sample steps halved), transcribed with the
    same options (but :func:`~codesign_nlp.app.refine.refined_options`) and
    solved with the same settings (but
    :meth:`~codesign_nlp.app.refine.RefinementPlan.level_settings`: a small
    barrier and bound push, a tolerance of 1e-3 of the plan's) from
    :func:`~codesign_nlp.app.refine.warm_start` of level ``L``'s optimum.
    The loop stops when the effort and every design variable change by less
    than ``plan.tolerance`` between two levels, after ``plan.max_levels``
    levels, or when a level's solve fails (its finer levels would start
    from a non-optimum).

    Args:
        transcribed: The file's transcribed problem (level 0).
        solver_name: A registered solver.
        plan: Tolerance and level limit.
        observer: Told the start, the iterations and the result of every level.
        registry: Where the solver is looked up.

    Raises:
        SolveInterrupted: Ctrl-C; its outcome is the file's level (the last
            iterate if that was the one interrupted, else its optimum with the
            finished levels' ``discretisation`` record).
    """
    start = time.perf_counter()
    outcome = solve_transcribed(transcribed, solver_name, observer=observer, registry=registry)
    outcomes = [outcome]
    levels = [level_summary(0, transcribed.nlp, outcome.x0, outcome.result, transcribed.transcription_time_s,
                            time.perf_counter() - start, transcribed.settings.tolerance)]
    changes: list[LevelChange] = []
    stop_reason = "level limit"
    while len(levels) < plan.max_levels:
        if not outcome.result.success:
            stop_reason = f"solve failed at level {len(levels) - 1}"
            break
        start = time.perf_counter()
        coarse = outcome.transcribed
        problem = refined_problem(coarse.problem)
        nlp = transcribe(problem, refined_options(coarse.nlp.options, coarse.nlp.has_trunk_equation))
        x0 = warm_start(coarse.nlp, outcome.result.x, nlp)
        finer = dataclasses.replace(coarse, problem=problem, nlp=nlp, x0=x0,
                                    settings=plan.level_settings(coarse.settings),
                                    transcription_time_s=time.perf_counter() - start)
        start = time.perf_counter()
        try:
            outcome = solve_transcribed(finer, solver_name, observer=observer, registry=registry)
        except SolveInterrupted as interrupt:  # keep the finished levels: the file's optimum is written
            stopped = RefinedOutcome(plan, outcomes, levels, changes, f"interrupted at level {len(levels)}")
            raise SolveInterrupted(str(interrupt), stopped.outcome) from interrupt
        outcomes.append(outcome)
        levels.append(level_summary(len(levels), nlp, x0, outcome.result, finer.transcription_time_s,
                                    time.perf_counter() - start, finer.settings.tolerance))
        changes.append(relative_changes(levels[-2], levels[-1]))
        if changes[-1].largest < plan.tolerance and outcome.result.success:
            stop_reason = "converged"
            break
    if stop_reason == "level limit" and not outcome.result.success:
        stop_reason = f"solve failed at level {len(levels) - 1}"
    return RefinedOutcome(plan, outcomes, levels, changes, stop_reason)
