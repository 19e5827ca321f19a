"""Reproduce chapter 4 of the thesis: Tables 4.1, 4.2 and Figure 4.10.

``codesign reproduce [table-4.1 | table-4.2 | figure-4.10 | all] [--out DIR]
[--quick]`` (:func:`run_reproduction`) solves the problem files of the
experiments, replays them in MuJoCo where that is possible, prints every
table row by row next to the thesis's numbers, and writes into DIR

* ``report.md``: the tables (thesis, ours, relative difference), the
  commands that reproduce each step, the wall time of every step, the
  library versions and a section "Differences from the thesis" listing every
  row that differs by more than :data:`DIFFERENCE_THRESHOLD` with its
  explanation (:data:`EXPLANATIONS`);
* PNG figures (:mod:`codesign_nlp.app.figures`): the effort against iteration
  (Figure 4.2), joint angles and torques before/after (Figures 4.3, 4.4,
  4.8), morphologies (Figures 4.7, 4.10);
* one ``codesign solve`` folder (``result.json``, ``solution.npz``, and
  ``verify.json`` where verified) per solve, under ``DIR/<target>/...``.

Every solve, check and figure is a *step*: a step that raises is reported as
failed (with the error) and the run goes on; a solver that stops without
converging (e.g. at the iteration limit of ``--quick``) still *ran*, its
status is in the report. Every solve goes through the solve pipeline
(:mod:`codesign_nlp.app.pipeline`) with the solvers of the registry
(:data:`codesign_nlp.solvers.registry.SOLVERS`), in a spawned child process
(:func:`_solve_isolated`) that is killed after ``--time-limit`` seconds
(default :data:`DEFAULT_TIME_LIMIT_S`; the limit is part of the request sent
to the child), so that a solver hanging in compiled code or crashing the
interpreter is a failed step, not a stuck run. Observers of the solve print
its progress (problem, solver, iteration, effort, violation) every 10 s and,
in-process, enforce the time limit between iterations.
:func:`run_reproduction` returns a :class:`Reproduction`; the command exits
0 when every step ran, 2 otherwise.

MuJoCo checks: :func:`codesign_nlp.verify.report.verify_result` for the 2-R
arm and for Laikago (Table 4.2 "Effort (MuJoCo)"), plus a second walk of both
designs (:func:`codesign_nlp.verify.legged_simulation.simulate_result_design`) for the
torque series of Figure 4.9. ``--quick`` walks only the first
:data:`QUICK_MUJOCO_DURATION_S` s and reports no MuJoCo effort. The free
Laikago design (Figure 4.10) is not simulated (nor was it in the thesis).

The thesis's numbers live only here, in :data:`THESIS`; the explanations of
the differences in :data:`EXPLANATIONS`.

Calibrated files (``codesign reproduce``; ``run_reproduction(calibrated=True)``):
each target also solves its file of ``problems/thesis/`` (written by
``scripts/calibrate_thesis.py``, the setup the thesis leaves unstated fitted
to its initial effort) and adds a like-for-like table: ours before/after, the
thesis's final design evaluated in that setup (the design pinned,
:meth:`~codesign_nlp.nlp.robot.CodesignNLP.fix_design`, the motion
re-optimised), the relative reductions, for Table 4.2 also the MuJoCo check
and the design bounds the thesis's result implies, and the calibration's
trade-off table (its log is copied beside report.md). Figure 4.10's
calibrated free design runs only without ``--quick`` (it takes minutes).
"""

from __future__ import annotations

import dataclasses
import importlib.metadata
import math
import multiprocessing
import platform
import sys
import threading
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any, Callable, Mapping, Sequence

import matplotlib
import numpy as np

from codesign_nlp.app import figures
from codesign_nlp.app.animate import AnimationSettings, animate_result
from codesign_nlp.app.console import Verbosity, format_change, format_value, solver_output_overrides
from codesign_nlp.app.pipeline import (
    iteration_limit_overrides,
    load_and_transcribe,
    solve_refined,
    solve_transcribed,
    write_outcome,
)
from codesign_nlp.app.refine import RefinementPlan
from codesign_nlp.exceptions import CodesignError, SolveFailed, SolveInterrupted, StepTimeout
from codesign_nlp.io import write_text_atomic
from codesign_nlp.problem.load import load_problem
from codesign_nlp.results.store import DESIGN_LABELS, load_result, versions
from codesign_nlp.solvers.base import CompositeObserver, IterationRecord, SolveObserver, SolverEntry, SolveStart
from codesign_nlp.solvers.registry import SOLVERS
from codesign_nlp.verify.legged_simulation import LeggedVerification, simulate_result_design
from codesign_nlp.verify.report import verify_result

__all__ = [
    "DIFFERENCE_THRESHOLD",
    "EXPLANATIONS",
    "FULL_ANIMATION",
    "QUICK_ANIMATION",
    "QUICK_ITERATIONS",
    "Reproduction",
    "Row",
    "Section",
    "Step",
    "TARGETS",
    "THESIS",
    "discretisation_note",
    "explanation",
    "relative_difference",
    "run_reproduction",
    "summary_rows",
    "thesis_value",
]

TARGETS = ("table-4.1", "table-4.2", "figure-4.10")
DIFFERENCE_THRESHOLD = 0.05  # relative; rows differing more are listed with an explanation

# ------------------------------------------------------------------ thesis numbers
# Kim (2020), chapter 4: target -> row -> (before optimisation, after optimisation).
THESIS: dict[str, dict[str, tuple[float, float]]] = {
    "table-4.1": {  # Table 4.1: the 2-R planar manipulator, three tasks
        "link 1 length (m)": (1.5, 0.994),
        "link 2 length (m)": (1.5, 1.844),  # the text of 4.1.2 says 1.884
        "effort": (978.649, 789.453),
        "tracking error (m)": (1.2412e-06, 2.5739e-06),
    },
    "table-4.2": {  # Table 4.2: Laikago, quasi-static gait, leg lengths only
        "front upper leg length (m)": (0.253, 0.269),
        "front lower leg length (m)": (0.278, 0.237),
        "rear upper leg length (m)": (0.253, 0.278),
        "rear lower leg length (m)": (0.278, 0.230),
        "effort (Matlab)": (4477.644, 3660.171),
        "effort (MuJoCo)": (5599.212, 4025.264),
    },
    "figure-4.10": {  # Figure 4.10 (text of 4.2.2): every joint frame free, left-right symmetric
        "effort": (4477.644, 2910.441),
    },
}

# Why a row differs from the thesis: (target, row, "before" | "after" | "*") -> text.
EXPLANATIONS: dict[tuple[str, str, str], str] = {
    ("table-4.1", "effort", "before"): (
        "The placement of the three shapes is only in Figure 4.1, which is missing from the text; "
        "the problem file centres them 2 m from the base along +y with gravity along -y. The triangle "
        "and the square are traced rest-to-rest on each edge (so that a spline can follow the corners), "
        "which adds dynamic effort; the circle alone is within 1 % of a third of 978.649."
    ),
    ("table-4.1", "effort", "after"): (
        "Without bounds the optimum is a reach-limited design (the arm just reaches the triangle's apex, "
        "the singular design the thesis warns about at the end of 4.1.2), far below the thesis's 789.453; "
        "the bounded file limits each link to [1, 2] m (+-1/3 of 1.5 m) and stops at the lower bound of "
        "link 1. The initial effort differs as well (see 'effort, before')."
    ),
    ("table-4.1", "link 1 length (m)", "after"): (
        "Reach-limited design of the unbounded file (link 1 shrinks until link 2 alone nearly reaches the "
        "farthest point); the bounded file limits the links to [1, 2] m and link 1 ends on its bound."
    ),
    ("table-4.1", "link 2 length (m)", "after"): (
        "Follows link 1: the arm must still reach every task point (see link 1). Table 4.1 prints 1.844, "
        "the text 1.884."
    ),
    ("table-4.1", "tracking error (m)", "*"): (
        "Tracking is a constraint band of 7e-5 m per axis on 81 samples (problem file), not an exact "
        "inverse-kinematics fit: a cubic B-spline cannot pass through a polygon's corners, so our RMS is "
        "set by the band (1e-5..1e-4 m) while the thesis reports 1e-6 m without saying how it was measured."
    ),
    ("table-4.1", "effort (MuJoCo)", "*"): "Not in the thesis for the 2-R arm (no reference value).",
    ("table-4.2", "effort (Matlab)", "*"): (
        "The gait parameters (step length, step height, trunk path, shift timing) are not given in the "
        "thesis; ours are gait.py's defaults written out in the problem file (step 0.10 m, clearance "
        "0.06 m, trunk 0.436 m high), so the effort scale differs accordingly."
    ),
    ("table-4.2", "effort (MuJoCo)", "*"): (
        "Same gait as the optimiser row; the MuJoCo check of a legged result depends on the legged "
        "verification (controller with foot-force feedback), see the step's status."
    ),
    ("table-4.2", "*", "after"): (
        "Leg lengths: the optimum depends on our gait (not given in the thesis) and on the leg-length "
        "bounds of the problem file (listed under the table, with the lengths that end on a bound)."
    ),
    ("figure-4.10", "effort", "*"): (
        "Gait parameters not given in the thesis (ours from gait.py), so the effort scale differs; the "
        "free design is bounded only by the frame-twist bounds of the problem file."
    ),
}

# Table 4.1: (label, problem file) and the solvers run on each.
TWO_R_VARIANTS = (("free", "planar_2r_three_tasks.toml"), ("bounded", "planar_2r_three_tasks_bounded.toml"))
TWO_R_SOLVERS = ("ipopt", "pg")
LEGGED_SOLVERS = ("ipopt",)  # Table 4.2 and Figure 4.10

# --quick: iteration limits (CI); the full run uses the problem files' own limits.
QUICK_ITERATIONS: Mapping[str, int] = MappingProxyType({"ipopt": 12, "pg": 1, "legged": 2})
QUICK_MUJOCO_DURATION_S = 0.25  # --quick: seconds of the Laikago gait walked in MuJoCo


def thesis_value(target: str, row: str, phase: str) -> float | None:
    """The thesis's number of a row (phase ``"before"`` or ``"after"``), None if it has none."""
    values = THESIS.get(target, {}).get(row)
    if values is None:
        return None
    return values[0 if phase == "before" else 1]


def explanation(target: str, row: str, phase: str) -> str:
    """The explanation of a row's difference from the thesis (most specific key first).

    Rows of the calibrated files (names ending in :data:`CALIBRATED_SUFFIX`)
    are explained by :data:`CALIBRATED_EXPLANATIONS`.
    """
    table = EXPLANATIONS
    if row.endswith(CALIBRATED_SUFFIX):
        table, row = CALIBRATED_EXPLANATIONS, row[: -len(CALIBRATED_SUFFIX)]
    for key in ((target, row, phase), (target, row, "*"), (target, "*", phase), (target, "*", "*")):
        if key in table:
            return table[key]
    return "No explanation recorded."


def relative_difference(ours: float | None, thesis: float | None) -> float | None:
    """(ours - thesis) / |thesis|, None when either is missing or not finite."""
    if ours is None or thesis is None or not math.isfinite(ours) or thesis == 0:
        return None
    return (ours - thesis) / abs(thesis)


# ------------------------------------------------------------------ data model
@dataclass
class Step:
    """One solve or check of the reproduction."""

    name: str
    command: str
    ok: bool = False
    status: str = ""
    wall_time_s: float = 0.0
    error: str | None = None


@dataclass
class Row:
    """One row of a table: ours against the thesis, before and after."""

    name: str
    ours_before: float | None
    ours_after: float | None
    thesis_before: float | None = None
    thesis_after: float | None = None
    fmt: str = ".4g"

    def differences(self) -> tuple[float | None, float | None]:
        return (relative_difference(self.ours_before, self.thesis_before),
                relative_difference(self.ours_after, self.thesis_after))


@dataclass
class Table:
    caption: str
    rows: list[Row] = field(default_factory=list)
    note: str = ""


@dataclass
class Section:
    """The part of the report of one target."""

    target: str
    title: str
    tables: list[Table] = field(default_factory=list)
    steps: list[Step] = field(default_factory=list)
    figures: list[tuple[str, str]] = field(default_factory=list)  # (file name, caption)
    animations: list[tuple[str, str]] = field(default_factory=list)  # (video file name, caption)
    notes: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return all(s.ok for s in self.steps)


@dataclass
class Reproduction:
    """What :func:`run_reproduction` did."""

    out_dir: Path
    sections: list[Section]
    quick: bool
    wall_time_s: float
    report_path: Path

    @property
    def ok(self) -> bool:
        return all(s.ok for s in self.sections)


def _print(*args, **kwargs) -> None:
    print(*args, **kwargs, flush=True)


# ------------------------------------------------------------------ steps
def _run_step(section: Section, name: str, command: str, function: Callable[[], Any]) -> Any:
    """Run one step; record its wall time and status; never raise (returns None on failure)."""
    step = Step(name=name, command=command)
    section.steps.append(step)
    _print(f"[{section.target}] {name} ...")
    start = time.perf_counter()
    try:
        value = function()
    except SolveInterrupted:  # Ctrl-C stops the run, it is not a failed step
        raise
    except Exception as error:  # noqa: BLE001 - a failing step is reported, never a crash
        step.wall_time_s = time.perf_counter() - start
        step.ok = False
        step.error = f"{type(error).__name__}: {error}"
        step.status = "failed"
        _print(f"[{section.target}] {name} FAILED after {step.wall_time_s:.1f} s: {step.error}")
        if not isinstance(error, (StepTimeout, SolveFailed)):  # those carry their whole story
            tb = traceback.format_exc(limit=4).rstrip().splitlines()
            _print("    " + "\n    ".join(tb[-6:]))
        return None
    step.wall_time_s = time.perf_counter() - start
    step.ok = True
    if not step.status:
        step.status = "ok"
    _print(f"[{section.target}] {name} done in {step.wall_time_s:.1f} s ({step.status})")
    return value


class _ProgressPrinter(SolveObserver):
    """Prints a solver's progress (iteration, effort, violation, time) every ``interval`` s while it runs.

    The solver tells it every iterate (:meth:`on_iteration`); a daemon
    thread prints the latest one every ``interval`` s when it is new, else a
    heartbeat every 6 intervals. Use as a context manager around the solve;
    with ``enabled=False`` it prints nothing.
    """

    def __init__(self, label: str, interval: float = 10.0, enabled: bool = True):
        self.label, self.interval, self.enabled = label, interval, enabled
        self.start = time.perf_counter()
        self.latest: IterationRecord | None = None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def on_start(self, start: SolveStart) -> None:
        if self.enabled:
            _print(f"    {self.label}: {start.solver} started (at most {start.iteration_limit} iterations), "
                   f"initial effort {format_value(start.effort_initial, 'N^2 m^2 s')}")

    def on_iteration(self, record: IterationRecord) -> None:
        self.latest = record

    def state(self) -> str:
        """The latest iterate, as printed."""
        record = self.latest
        if record is None:
            return "no iterate yet"
        violation = "" if record.constraint_violation is None else f", violation {record.constraint_violation:.1e}"
        return f"iteration {record.iteration}, effort {format_value(record.effort, 'N^2 m^2 s')}{violation}"

    def _run(self) -> None:
        printed_at, printed_state = time.perf_counter(), None
        while not self._stop.wait(self.interval):
            state = self.state()
            now = time.perf_counter()
            if state == printed_state and now - printed_at < 6 * self.interval:
                continue  # nothing new: only a heartbeat every 6 intervals
            printed_at, printed_state = now, state
            _print(f"    {self.label}: {state}, {now - self.start:.0f} s")

    def __enter__(self) -> _ProgressPrinter:
        if self.enabled:
            self._thread.start()
        return self

    def __exit__(self, *exc) -> bool:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=1.0)
        return False


class _TimeLimit(SolveObserver):
    """Raises :class:`~codesign_nlp.exceptions.StepTimeout` at the first iterate after ``seconds`` (None: never).

    Checked between iterations only: a solver stuck inside one iteration
    (or in compiled code) is stopped by killing its process
    (:func:`_solve_isolated`).
    """

    def __init__(self, seconds: float | None):
        self.seconds = seconds
        self.start = time.perf_counter()

    def _check(self) -> None:
        if self.seconds and time.perf_counter() - self.start > self.seconds:
            raise StepTimeout(f"time limit of {self.seconds:g} s exceeded")

    def on_start(self, start: SolveStart) -> None:
        self._check()

    def on_iteration(self, record: IterationRecord) -> None:
        self._check()


# The animations of the experiments: full runs play every motion; --quick (CI) a short, small clip.
FULL_ANIMATION = AnimationSettings(fps=25, height=304, width=400)  # multiples of 8: no resizing by the MP4 encoder
QUICK_ANIMATION = AnimationSettings(fps=20, height=120, width=160, min_duration_s=2.0, duration_s=0.5)

# Per-solve wall-time limit [s] (a solve that exceeds it is a failed step); run_reproduction(time_limit_s=...).
DEFAULT_TIME_LIMIT_S = 1800.0


@dataclass(frozen=True)
class _SolveRequest:
    """One solve of the reproduction (sent to the solver process as it is).

    Attributes:
        path: Problem file.
        solver: Registered solver name.
        out_dir: Folder for result.json and solution.npz.
        iteration_limit: Overrides the file's iteration limits (None: keep).
        time_limit_s: Wall-time limit of the solve [s] (None or 0: none).
        verbosity: QUIET prints nothing, NORMAL progress lines, VERBOSE Ipopt's log.
        refine_levels: 0: solve the file's discretisation only; n >= 1:
            refine up to n levels (:func:`~codesign_nlp.app.pipeline.solve_refined`);
            result.json then has its ``discretisation`` record.
    """

    path: Path
    solver: str
    out_dir: Path
    iteration_limit: int | None
    time_limit_s: float | None
    verbosity: Verbosity = Verbosity.NORMAL
    refine_levels: int = 0
    fixed_design: tuple[float, ...] | None = None  # pin the design here (CodesignNLP.fix_design)


@dataclass(frozen=True)
class _RunOptions:
    """How :func:`run_reproduction` runs its solves.

    Attributes:
        quick: Reduced iteration limits and MuJoCo walks (``--quick``).
        quick_iterations: The iteration limits of ``--quick`` per solver
            name, ``"legged"`` for the Laikago files.
        time_limit_s: Wall-time limit of every solve [s] (None or 0: none).
        isolate: Run every solve in a spawned child process.
        verbosity: How much the solves print (:class:`~codesign_nlp.app.console.Verbosity`).
        animation: How the animation of every experiment is rendered (None: none).
        refine_levels: 0: no refinement; n >= 1: the solves of the
            ``refinable`` tables (Table 4.1's Ipopt solves, Table 4.2) are
            refined up to n levels (``codesign reproduce --refine``).
    """

    quick: bool
    quick_iterations: Mapping[str, int]
    time_limit_s: float | None
    isolate: bool
    verbosity: Verbosity = Verbosity.NORMAL
    animation: AnimationSettings | None = None
    refine_levels: int = 0

    def iteration_limit(self, solver: str, legged: bool = False) -> int | None:
        """The iteration limit of a solve (None: the problem file's own)."""
        if not self.quick:
            return None
        return self.quick_iterations.get("legged" if legged else solver)

    def iteration_flag(self, solver: str, legged: bool = False) -> str:
        """`` --max-iterations N`` of the equivalent ``codesign solve`` command ("" without a limit)."""
        limit = self.iteration_limit(solver, legged)
        return "" if limit is None else f" --max-iterations {limit}"

    def request(self, path: Path, solver: str, out_dir: Path, legged: bool = False,
                refinable: bool = False) -> _SolveRequest:
        """The :class:`_SolveRequest` of one solve under these options (refined if ``refinable`` and asked for)."""
        return _SolveRequest(path, solver, out_dir, self.iteration_limit(solver, legged), self.time_limit_s,
                             self.verbosity, self.refine_levels if refinable else 0)

    def refine_flag(self, refinable: bool) -> str:
        """`` --refine --max-levels N`` of the equivalent ``codesign solve`` command ("" without refinement)."""
        return f" --refine --max-levels {self.refine_levels}" if refinable and self.refine_levels else ""


@dataclass
class _Solved:
    """A finished solve of the reproduction: its record and, when written, its arrays."""

    problem: Any
    record: dict
    arrays: dict
    out_dir: Path


def _solve(request: _SolveRequest) -> _Solved:
    """Solve one problem file with one solver (the pipeline); write result.json and solution.npz."""
    overrides = {**solver_output_overrides(request.verbosity), **iteration_limit_overrides(request.iteration_limit)}
    transcribed = load_and_transcribe(request.path, overrides)
    problem, nlp = transcribed.problem, transcribed.nlp
    talk = request.verbosity >= Verbosity.NORMAL
    if talk:
        _print(f"    {problem.name}: transcribed in {format_value(transcribed.transcription_time_s, 's', 2)} "
               f"({nlp.n_variables} variables, {nlp.constraint_lower.size} constraints); solving with {request.solver}")
    x0 = None if request.fixed_design is None else nlp.fix_design(np.array(request.fixed_design))
    with _ProgressPrinter(f"{problem.name}/{request.solver}", enabled=request.verbosity == Verbosity.NORMAL) as progress:
        observer = CompositeObserver([progress, _TimeLimit(request.time_limit_s)])
        if request.refine_levels:
            plan = RefinementPlan.from_settings(transcribed.refinement, max_levels=request.refine_levels)
            outcome = solve_refined(transcribed, request.solver, plan, observer=observer).outcome
        else:
            outcome = solve_transcribed(transcribed, request.solver, x0=x0, observer=observer)
    result, record = outcome.result, outcome.record
    arrays = write_outcome(outcome, request.out_dir) if np.all(np.isfinite(result.x)) else {}
    if talk:
        _print(f"    {problem.name}/{request.solver}: {result.status} after {result.iterations} iterations, "
               f"{format_value(result.wall_time_s, 's', 3)}; effort "
               f"{format_change(record['effort_initial'], record['effort_final'], 'N^2 m^2 s')}")
    return _Solved(problem, record, arrays, request.out_dir)


def _solve_child(connection, request: _SolveRequest) -> None:
    """Target of the solver process: :func:`_solve`, then its record (or its error) through the pipe."""
    try:
        solved = _solve(request)
        connection.send({"ok": True, "record": solved.record, "written": bool(solved.arrays)})
    except BaseException as error:  # noqa: BLE001 - everything goes back to the parent
        text = traceback.format_exc(limit=6)
        print(text.rstrip(), file=sys.stderr, flush=True)
        connection.send({"ok": False, "error": f"{type(error).__name__}: {error}", "traceback": text})
    finally:
        connection.close()


def _solve_isolated(request: _SolveRequest) -> _Solved:
    """:func:`_solve` in a separate (spawned) process, killed after the request's time limit.

    A solver that hangs in compiled code (where no Python signal reaches it)
    or crashes the interpreter is then a failed step, not a stuck run.
    """
    context = multiprocessing.get_context("spawn")
    receiver, sender = context.Pipe(duplex=False)
    process = context.Process(target=_solve_child, daemon=True, args=(sender, request))
    process.start()
    sender.close()
    limit = request.time_limit_s
    deadline = None if not limit else time.monotonic() + float(limit)
    message = None
    try:
        while True:
            remaining = None if deadline is None else deadline - time.monotonic()
            if remaining is not None and remaining <= 0:
                raise StepTimeout(f"time limit of {limit:g} s exceeded (solver process killed)")
            try:
                ready = receiver.poll(1.0 if remaining is None else max(0.0, min(1.0, remaining)))
            except (EOFError, OSError):
                ready = False
            if ready:
                try:
                    message = receiver.recv()
                except (EOFError, OSError):
                    message = None
                break
            if not process.is_alive():
                break
    finally:
        if process.is_alive() and message is None:
            process.kill()
        process.join(timeout=30)
        if process.is_alive():
            process.kill()
            process.join(timeout=5)
        receiver.close()
    if message is None:
        raise SolveFailed(f"the solver process ended without a result (exit code {process.exitcode})")
    if not message["ok"]:
        raise SolveFailed(message["error"])
    arrays = {}
    if message["written"]:
        with np.load(Path(request.out_dir) / "solution.npz") as data:
            arrays = {k: data[k] for k in data.files}
    return _Solved(load_problem(request.path), message["record"], arrays, Path(request.out_dir))


def _run_solve(request: _SolveRequest, isolate: bool) -> _Solved:
    """One solve, isolated in a child process or not (run_reproduction(isolate=...))."""
    if isolate:
        return _solve_isolated(request)
    return _solve(request)


def _mark_solver_status(section: Section, outcome: _Solved | None) -> None:
    if outcome is not None:
        r = outcome.record
        section.steps[-1].status = f"{r['status']}, {r['iterations']} iterations"


def _verify(out_dir: Path) -> dict:
    """The MuJoCo check of a solve folder (raises when unavailable)."""
    return verify_result(out_dir)


def _rms(values: Sequence[float | None]) -> float | None:
    vals = [v for v in values if v is not None]
    if not vals or len(vals) != len(values):
        return None
    return float(np.sqrt(np.mean(np.square(vals))))


def _figure(section: Section, out: Path, name: str, caption: str, function: Callable[[Path], Any]) -> None:
    """Draw one figure; a figure that fails is a note (and a failed step), never a crash."""
    path = out / name
    value = _run_step(section, f"figure {name}", "(drawn by codesign reproduce)", lambda: function(path))
    if value is not None or path.exists():
        section.figures.append((name, caption))


def _animation(section: Section, out: Path, name: str, caption: str, folder: Path, options: _RunOptions) -> None:
    """Render one experiment's animation beside report.md; without an OpenGL context a note, not a failure."""
    if options.animation is None:
        return
    skipped: list[str] = []

    def render():
        try:
            return animate_result(folder, out / name, side_by_side=True, settings=options.animation)
        except CodesignError as error:
            if "no OpenGL context" not in str(error):
                raise
            skipped.append(str(error))
            _print(f"[{section.target}] animation {name} skipped: {error}")
            return None

    clip = "" if options.animation.duration_s is None else f" --duration {options.animation.duration_s:g}"
    _run_step(section, f"animation {name}", f"codesign animate {folder} --side-by-side{clip} --out {out / name}", render)
    if skipped:
        section.steps[-1].status = "skipped (no OpenGL context)"
        section.notes.append(f"Animation {name}: not rendered ({skipped[0]}).")
    elif (out / name).exists():
        section.animations.append((name, caption))


# ------------------------------------------------------------------ table 4.1
def _two_r_rows(record: dict, verify: dict | None) -> list[Row]:
    target = "table-4.1"
    before = list((record.get("link_lengths_initial_m") or {}).values())
    after = list((record.get("link_lengths_m") or {}).values())

    def get(values, i):
        return values[i] if len(values) > i else None

    rows = [
        Row("link 1 length (m)", get(before, 0), get(after, 0), fmt=".4f"),
        Row("link 2 length (m)", get(before, 1), get(after, 1), fmt=".4f"),
        Row("effort", record.get("effort_initial"), record.get("effort_final"), fmt=".3f"),
        Row("tracking error (m)", record.get("tracking_rms_initial_m"), record.get("tracking_rms_m"), fmt=".4e"),
    ]
    if verify is not None:
        designs = verify["designs"]
        rows.append(Row("effort (MuJoCo)", designs["initial"]["simulated_effort"],
                        designs["optimised"]["simulated_effort"], fmt=".3f"))
        rows.append(Row("tracking error in MuJoCo (m)",
                        _rms([t["end_effector_tracking_rms_m"] for t in designs["initial"]["tasks"].values()]),
                        _rms([t["end_effector_tracking_rms_m"] for t in designs["optimised"]["tasks"].values()]),
                        fmt=".4e"))
    for row in rows:
        row.thesis_before = thesis_value(target, row.name, "before")
        row.thesis_after = thesis_value(target, row.name, "after")
    return rows


def discretisation_note(record: dict) -> str | None:
    """Markdown table of a refined solve: the file's (thesis) discretisation and the converged one side by side.

    One column per level (samples and control points per chain, effort,
    link lengths, iterations, wall time), then whether the last two levels
    agree within the tolerance. None without a ``discretisation`` record.
    """
    discretisation = record.get("discretisation")
    if not discretisation:
        return None
    levels = discretisation["levels"]
    header = ["", "file's discretisation (thesis)"] + [f"level {level['level']}" for level in levels[1:]]
    rows = [
        ["samples per chain"] + [", ".join(f"{n}" for n in dict.fromkeys(level["samples"].values())) for level in levels],
        ["control points per chain"] + [", ".join(str(n) for n in level["control_points"].values()) for level in levels],
        ["effort"] + [f"{level['effort']:.3f}" for level in levels],
    ]
    for name in levels[0]["link_lengths_m"]:
        rows.append([f"link {name} (m)"] + [f"{level['link_lengths_m'][name]:.4f}" for level in levels])
    rows.append(["iterations"] + [str(level["iterations"]) for level in levels])
    rows.append(["wall time (s)"] + [f"{level['wall_time_s']:.2f}" for level in levels])
    last = discretisation.get("change_last")
    verdict = ("converged: the last two levels agree within " if discretisation["converged"]
               else f"NOT converged ({discretisation['stop_reason']}) within ")
    lines = ["**Discretisation (`--refine`): the thesis's discretisation and the converged one**", "",
             "| " + " | ".join(header) + " |", "|" + " --- |" * len(header)]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    change = "" if last is None else f" (last change: effort {last['effort']:.2e}, largest {last['largest']:.2e})"
    lines += ["", f"{verdict}{discretisation['tolerance']:g}{change}; all levels "
                  f"{discretisation['total_wall_time_s']:.1f} s = {discretisation['wall_time_ratio']:.2f} x the first."]
    return "\n".join(lines)


def _table_4_1(out: Path, problems: Path, options: _RunOptions) -> Section:
    section = Section("table-4.1", "Table 4.1: the 2-R planar manipulator (three tasks)")
    variants = TWO_R_VARIANTS
    solvers = TWO_R_SOLVERS
    outcomes: dict[tuple[str, str], _Solved] = {}
    for variant, file in variants:
        for solver in solvers:
            refinable = solver == "ipopt"
            flag = options.iteration_flag(solver) + options.refine_flag(refinable)
            folder = out / "table-4.1" / variant / solver
            outcome = _run_step(
                section, f"solve {file} with {solver}",
                f"codesign solve problems/{file} --solver {solver} --out {folder}{flag}",
                lambda: _run_solve(options.request(problems / file, solver, folder, refinable=refinable),
                                   options.isolate),
            )
            _mark_solver_status(section, outcome)
            verify = None
            if outcome is not None and outcome.arrays:
                verify = _run_step(section, f"MuJoCo check of {variant}/{solver}", f"codesign verify {folder}",
                                   lambda: _verify(folder))
                if verify is not None:
                    section.steps[-1].status = "passed" if verify.get("passed") else "thresholds not met"
            if outcome is not None:
                outcomes[(variant, solver)] = outcome
                table = Table(f"{file} ({variant}), solver {solver}: {outcome.record['status']}, "
                              f"{outcome.record['iterations']} iterations, {outcome.record['wall_time_s']:.2f} s",
                              _two_r_rows(outcome.record, verify))
                if verify is None:
                    table.note = "MuJoCo check not available (see the steps)."
                section.tables.append(table)
                _print(format_table(table, section.target))
                note = discretisation_note(outcome.record)
                if note is not None:
                    section.notes.append(f"{file} ({variant}), {solver}:\n\n{note}")
                    _print(note)
    # Figures
    histories = {f"{v}/{s}": o.record.get("history") or [] for (v, s), o in outcomes.items()}
    if histories:
        _figure(section, out, "figure_4_2_effort_history.png",
                "Figure 4.2: effort against iteration, Ipopt and the projected gradient (pg), both files; "
                "dashed: the thesis's initial and final effort. Ipopt's intermediate iterates need not satisfy "
                "the tracking constraints (its curve may dip below its final value); the projected gradient's "
                "iterates are re-projected onto them.",
                lambda p: figures.plot_effort_histories(histories, p, title="2-R arm: effort during the optimisation",
                                                        reference=THESIS["table-4.1"]["effort"]))
    first = next((o for (v, s), o in outcomes.items() if s == "ipopt" and o.arrays), None)
    if first is not None:
        _animation(section, out, "animation_2r.mp4",
                   f"The 2-R arm before (left) and after (right) performing the three tasks "
                   f"({first.record['problem']['name']}, ipopt); target path in green.", first.out_dir, options)
    for variant, _ in variants:
        o = outcomes.get((variant, "ipopt")) or outcomes.get((variant, "pg"))
        if o is None or not o.arrays:
            continue
        label = f"{variant}, {o.record['solver']}"
        _figure(section, out, f"figure_4_3_joint_angles_{variant}.png",
                f"Figure 4.3 ({label}): joint angles of each task before (dashed) and after (solid) the optimisation.",
                lambda p, o=o: figures.plot_task_trajectories(o.arrays, "q", p, title=f"2-R joint angles ({label})"))
        _figure(section, out, f"figure_4_4_joint_torques_{variant}.png",
                f"Figure 4.4 ({label}): joint torques of each task before (dashed) and after (solid).",
                lambda p, o=o: figures.plot_task_trajectories(o.arrays, "tau", p, title=f"2-R joint torques ({label})"))
        _figure(section, out, f"morphology_2r_{variant}.png",
                f"2-R morphology ({label}) before and after, x-y plane, motors at the joint frames, "
                "with the three task paths.",
                lambda p, o=o: figures.plot_morphology(o.arrays, _design_topology(o.problem), p,
                                                       views=("xy",), title=f"2-R design ({label})",
                                                       references=_references(o.arrays)))
    return section


def _design_topology(problem) -> dict[str, tuple[str | None, str]]:
    """frame name -> (parent, kind) of a problem's initial design."""
    return {f.name: (f.parent, f.kind) for f in problem.build_design().frames}


def _references(arrays: dict) -> list[np.ndarray]:
    return [arrays[k] for k in arrays if k.endswith("/reference")]


# ------------------------------------------------------------------ table 4.2 and figure 4.10
_LEG_ROWS = (  # row -> (leg, link index in the leg's chain: 1 = T2->T3 (upper), 2 = T3->foot (lower))
    ("front upper leg length (m)", "FR", 1),
    ("front lower leg length (m)", "FR", 2),
    ("rear upper leg length (m)", "RR", 1),
    ("rear lower leg length (m)", "RR", 2),
)


def _leg_length(lengths: dict | None, leg: str, index: int) -> float | None:
    if not lengths or leg not in lengths:
        return None
    values = list(lengths[leg].values())
    return values[index] if len(values) > index else None


def _legged_verify(folder: Path, duration: float | None = None) -> dict:
    """The MuJoCo check of a legged solve (writes ``verify.json``).

    :func:`codesign_nlp.verify.report.verify_result` (with ``duration``: only
    the first seconds of the gait, for ``--quick``). Raises when the check is
    not available.
    """
    report = verify_result(folder, legged=LeggedVerification(duration=duration))
    if duration is not None:
        report = dict(report, partial=True,
                      method=f"--quick: only the first {duration:g} s of the gait walked, no MuJoCo effort reported")
    return report


def _legged_torque_series(folder: Path, duration: float | None = None) -> dict:
    """Per-leg MuJoCo torques at the plan's samples, both designs (Figure 4.9).

    Walks both designs again with
    :func:`~codesign_nlp.verify.legged_simulation.simulate_result_design` (its default
    settings and controller, as the check) and returns arrays shaped like
    ``solution.npz``: ``<leg>/times``, ``<leg>/joints``, ``<leg>/initial_tau``
    and ``<leg>/tau`` (NaN after a fall).
    """
    loaded = load_result(folder)
    options = LeggedVerification(duration=duration)
    arrays: dict[str, np.ndarray] = {}
    gait_duration = loaded.problem.gait.parameters.duration
    walked = gait_duration if duration is None else min(duration, gait_duration)
    for label in DESIGN_LABELS:
        _print(f"    MuJoCo: walking the {label} design for the torque series ({walked:.1f} of {gait_duration:.1f} s)")
        plan, sim = simulate_result_design(loaded, label, options)
        tau = np.asarray(sim.tau_at_samples, dtype=float)
        column = 0
        for leg in plan.legs:
            n = len(leg.joints)
            arrays[f"{leg.name}/times"] = np.asarray(plan.times)[: tau.shape[0]]
            arrays[f"{leg.name}/joints"] = np.asarray(leg.joints)
            arrays[loaded.design_key(leg.name, label, "tau")] = tau[:, column:column + n]
            column += n
    return arrays


def _legged_note(verify: dict | None) -> str:
    if not verify:
        return ""
    notes = []
    for label, d in verify.get("designs", {}).items():
        if d.get("fell") or d.get("diverged"):
            what = "fell" if d.get("fell") else "diverged"
            fell_at = d.get("fell_at_s", d.get("fell_at"))
            when = "" if fell_at is None else f" at {fell_at:.2f} s"
            reason = d.get("fall_reason") or "no reason given"
            notes.append(f"the {label} design {what}{when} ({reason}); its MuJoCo effort is not reported")
    method = verify.get("method")
    return (f" MuJoCo check: {method}." if method else "") + ("" if not notes else " " + "; ".join(notes) + ".")


def _bounds_note(problem, record: dict, rows: Sequence[Row]) -> str:
    """The leg-length bounds of the problem file and which rows end on one (never raises)."""
    try:
        specs = {f"{v.parent}->{v.child}": v for v in problem.design_variables if getattr(v, "kind", "") == "link_length"}
        parts, on_bound = [], []
        for (name, leg, index), row in zip(_LEG_ROWS, rows):
            keys = list((record.get("leg_lengths_m") or record.get("leg_lengths_initial_m") or {}).get(leg, {}))
            spec = specs.get(keys[index]) if len(keys) > index else None
            if spec is None:
                continue
            parts.append(f"{name.replace(' length (m)', '')} [{spec.lower:.4f}, {spec.upper:.4f}]")
            value = row.ours_after
            if value is not None:
                for bound, label in ((spec.lower, "lower"), (spec.upper, "upper")):
                    if abs(value - bound) <= 1e-3 * max(abs(bound), 1e-9):
                        on_bound.append(f"{name.replace(' length (m)', '')} on its {label} bound")
        if not parts:
            return ""
        return (f" Leg-length bounds of the file (m): {'; '.join(parts)}."
                + (f" After the solve: {', '.join(on_bound)}." if on_bound else " No length ends on a bound."))
    except Exception:  # noqa: BLE001 - a note, never a failure
        return ""


def _verify_totals(verify: dict | None) -> tuple[float | None, float | None]:
    if verify is None:
        return None, None
    if verify.get("partial"):
        return None, None
    designs = verify.get("designs", {})

    def total(label):
        d = designs.get(label, {})
        return None if d.get("fell") or d.get("diverged") else d.get("simulated_effort")

    return total("initial"), total("optimised")


def _table_4_2(out: Path, problems: Path, options: _RunOptions) -> Section:
    quick = options.quick
    target = "table-4.2"
    section = Section(target, "Table 4.2: Laikago on the quasi-static gait (leg lengths, left-right symmetric)")
    file = "laikago_quasistatic_legs.toml"
    folder = out / target / "ipopt"
    flag = options.iteration_flag("ipopt", legged=True) + options.refine_flag(True)
    outcome = _run_step(section, f"solve {file} with ipopt",
                        f"codesign solve problems/{file} --solver ipopt --out {folder}{flag}",
                        lambda: _run_solve(options.request(problems / file, "ipopt", folder, legged=True,
                                                           refinable=True), options.isolate))
    _mark_solver_status(section, outcome)
    note = None if outcome is None else discretisation_note(outcome.record)
    if note is not None:
        section.notes.append(note)
        _print(note)
    verify = None
    verify_reason = "the solve failed"
    if outcome is not None and outcome.arrays:
        step_count = len(section.steps)
        duration = QUICK_MUJOCO_DURATION_S if quick else None
        verify = _run_step(section, "MuJoCo check (legged)", f"codesign verify {folder}",
                           lambda: _legged_verify(folder, duration))
        if verify is None:
            verify_reason = section.steps[step_count].error or "unknown"
        else:
            section.steps[-1].status = "passed (no fall)" if verify.get("passed") else "a design fell or diverged"
            if verify.get("partial"):
                section.steps[-1].status += f", first {duration:g} s only"
    if outcome is not None:
        r = outcome.record
        rows = [Row(name, _leg_length(r.get("leg_lengths_initial_m"), leg, i),
                    _leg_length(r.get("leg_lengths_m"), leg, i), fmt=".4f") for name, leg, i in _LEG_ROWS]
        rows.append(Row("effort (Matlab)", r.get("effort_initial"), r.get("effort_final"), fmt=".3f"))
        mj_before, mj_after = _verify_totals(verify)
        rows.append(Row("effort (MuJoCo)", mj_before, mj_after, fmt=".3f"))
        for row in rows:
            row.thesis_before = thesis_value(target, row.name, "before")
            row.thesis_after = thesis_value(target, row.name, "after")
        table = Table(f"{file}, solver ipopt: {r['status']}, {r['iterations']} iterations, {r['wall_time_s']:.1f} s", rows)
        ratios = ""
        if None not in (mj_before, mj_after, r.get("effort_initial"), r.get("effort_final")):
            (tb, ta), (mb, ma) = THESIS[target]["effort (Matlab)"], THESIS[target]["effort (MuJoCo)"]
            ratios = (f" Ratio MuJoCo / optimiser effort: ours {mj_before / r['effort_initial']:.3f} (before), "
                      f"{mj_after / r['effort_final']:.3f} (after); thesis {mb / tb:.3f}, {ma / ta:.3f}.")
        table.note = ("'effort (Matlab)' is our optimiser's effort (the thesis's optimiser ran in Matlab)."
                      + (_legged_note(verify) + ratios if verify is not None
                         else f" Effort (MuJoCo): not available ({verify_reason})."))
        table.note += _bounds_note(outcome.problem, r, rows)
        section.tables.append(table)
        _print(format_table(table, target))
        if outcome.arrays:
            topology = _design_topology(outcome.problem)
            _figure(section, out, "figure_4_7_morphology_legs.png",
                    "Figure 4.7: Laikago morphology before (grey) and after (colour), side view (x-z) and front "
                    "view (y-z), motors at the joint frames.",
                    lambda p: figures.plot_morphology(outcome.arrays, topology, p, views=("xz", "yz"),
                                                      title="Laikago, leg lengths optimised"))
            _figure(section, out, "figure_4_8_joint_torques.png",
                    "Figure 4.8: joint torques of every leg before (dashed) and after (solid), from the optimiser.",
                    lambda p: figures.plot_task_trajectories(outcome.arrays, "tau", p,
                                                             title="Laikago joint torques (optimiser)"))
            _figure(section, out, "laikago_joint_angles.png",
                    "Joint angles of every leg before (dashed) and after (solid).",
                    lambda p: figures.plot_task_trajectories(outcome.arrays, "q", p, title="Laikago joint angles"))
            _figure(section, out, "laikago_effort_history.png", "Effort against iteration (Ipopt, Laikago legs).",
                    lambda p: figures.plot_effort_histories({"ipopt": r.get("history") or []}, p,
                                                            title="Laikago (legs): effort during the optimisation",
                                                            reference=THESIS[target]["effort (Matlab)"]))
        if outcome.arrays:
            _animation(section, out, "animation_laikago_legs.mp4",
                       "Laikago before (left) and after (right) the leg-length optimisation walking the planned gait; "
                       "planned ground reactions as arrows, target foot paths as beads.", folder, options)
        series = None
        if outcome.arrays:
            series = _run_step(section, "MuJoCo torque series (Figure 4.9)",
                               "(codesign_nlp.verify.legged_simulation.simulate_result_design, both designs)",
                               lambda: _legged_torque_series(folder, QUICK_MUJOCO_DURATION_S if quick else None))
        if series:
            _figure(section, out, "figure_4_9_joint_torques_mujoco.png",
                    "Figure 4.9: joint torques of every leg in MuJoCo before (dashed) and after (solid)"
                    + (f" (--quick: first {QUICK_MUJOCO_DURATION_S:g} s only)." if quick else "."),
                    lambda p: figures.plot_task_trajectories(series, "tau", p, title="Laikago joint torques (MuJoCo)"))
        else:
            section.notes.append("Figure 4.9 (torques in MuJoCo): not available (see the steps).")
    return section


def _figure_4_10(out: Path, problems: Path, options: _RunOptions) -> Section:
    target = "figure-4.10"
    section = Section(target, "Figure 4.10: Laikago without design limitation (left-right symmetric frames)")
    file = "laikago_quasistatic_free.toml"
    folder = out / target / "ipopt"
    flag = options.iteration_flag("ipopt", legged=True) + options.refine_flag(True)
    outcome = _run_step(section, f"solve {file} with ipopt",
                        f"codesign solve problems/{file} --solver ipopt --out {folder}{flag}",
                        lambda: _run_solve(options.request(problems / file, "ipopt", folder, legged=True,
                                                           refinable=True), options.isolate))
    _mark_solver_status(section, outcome)
    note = None if outcome is None else discretisation_note(outcome.record)
    if note is not None:
        section.notes.append(note)
        _print(note)
    if outcome is not None:
        r = outcome.record
        row = Row("effort", r.get("effort_initial"), r.get("effort_final"),
                  *THESIS[target]["effort"], fmt=".3f")
        rows = [row]
        rows += [Row(name, _leg_length(r.get("leg_lengths_initial_m"), leg, i),
                     _leg_length(r.get("leg_lengths_m"), leg, i), fmt=".4f") for name, leg, i in _LEG_ROWS]
        table = Table(f"{file}, solver ipopt: {r['status']}, {r['iterations']} iterations, {r['wall_time_s']:.1f} s",
                      rows, note="The thesis gives only the effort; the leg lengths are ours, for reference. "
                                 "The thesis did not verify this design in MuJoCo, nor do we.")
        section.tables.append(table)
        _print(format_table(table, target))
        if outcome.arrays:
            topology = _design_topology(outcome.problem)
            _figure(section, out, "figure_4_10_morphology_free.png",
                    "Figure 4.10: Laikago morphology without design limitation before (grey) and after (colour), "
                    "side view (x-z) and front view (y-z); motors at the joint frames, short lines: joint axes.",
                    lambda p: figures.plot_morphology(outcome.arrays, topology, p, views=("xz", "yz"),
                                                      title="Laikago, every joint frame free", show_axes=True))
            _figure(section, out, "figure_4_10_joint_torques.png",
                    "Joint torques of every leg, free design, before (dashed) and after (solid).",
                    lambda p: figures.plot_task_trajectories(outcome.arrays, "tau", p,
                                                             title="Laikago (free design) joint torques"))
            _animation(section, out, "animation_laikago_free.mp4",
                       "Laikago before (left) and after (right), every joint frame free, walking the planned gait; "
                       "planned ground reactions as arrows.", folder, options)
    return section


# ------------------------------------------------------------------ calibrated files (problems/thesis/)
# The like-for-like comparison of issue "closer to the thesis": the files written by
# scripts/calibrate_thesis.py, whose unstated setup is fitted to the thesis's initial efforts.
CALIBRATED_DIR = "thesis"  # under the problems folder
CALIBRATED_SUFFIX = " (calibrated)"  # ends the name of every row of a calibrated table
# Why a calibrated row differs from the thesis: (target, row without the suffix, phase) -> text.
CALIBRATED_EXPLANATIONS: Mapping[tuple[str, str, str], str] = MappingProxyType({
    ("table-4.1", "effort at the thesis's final design (motion re-optimised)", "after"): (
        "No placement of the shapes found gives both 978.649 initially and 789.453 at the thesis's final "
        "design (the trade-off table of the calibration below): the calibration keeps the initial effort within "
        "1 % and takes the candidate with the least error at the thesis's design."
    ),
    ("table-4.1", "*", "after"): (
        "The calibrated setup changes where the shapes lie, not the problem: without design bounds the optimum "
        "is again reach-limited (the arm stretches until it just reaches the farthest task point), so our "
        "optimiser goes past the thesis's final design to a lower effort; the row 'at the thesis's final "
        "design' compares like for like."
    ),
    ("table-4.1", "tracking error (m)", "*"): EXPLANATIONS[("table-4.1", "tracking error (m)", "*")],
    ("table-4.1", "*", "*"): "Calibrated setup: the fitted placement is in the file's header and the log below.",
    ("table-4.2", "effort at the thesis's final legs (motion re-optimised)", "after"): (
        "The thesis's final legs in the calibrated gait (design fixed, motion and foot forces re-optimised): "
        "the calibration chose, among gaits within 2 % of 4477.644 initially, the one nearest to 3660.171 here."
    ),
    ("table-4.2", "effort (MuJoCo)", "*"): (
        "MuJoCo replays our calibrated plan with our controller (feed-forward + joint PD + foot-force P): its "
        "overhead over the optimiser's effort is ours, not the thesis's controller's."
    ),
    ("table-4.2", "*", "after"): (
        "In the calibrated gait the trunk is low (the knees bent) and shorter legs stand straighter, so every "
        "length falls (the lower legs to their bound) and the effort falls far below the thesis's 3660.171; "
        "the thesis's own final legs in this gait (row 'at the thesis's final legs') give nearly its number, "
        "i.e. our optimiser finds a better design for this gait. The table with the design bounds the "
        "thesis's result implies stops the lengths where the thesis's stopped."
    ),
    ("table-4.2", "*", "*"): "Calibrated gait: the fitted values are in the file's header and the log below.",
    ("figure-4.10", "*", "after"): (
        "Every frame free (+-0.03 m, +-0.1 rad, left-right symmetric) in the calibrated gait: as for the leg "
        "lengths, the low trunk lets the optimiser straighten the legs, far below the thesis's 2910.441."
    ),
    ("figure-4.10", "*", "*"): "Calibrated gait (the legs file's): see the file's header.",
})
CALIBRATION_LOGS = ("calibration_log.md", "calibration_log.csv")
CALIBRATION_ROWS_SHOWN = 10  # rows of a calibration trade-off front quoted in report.md
# The thesis's final designs as the calibrated files' design variables (in their order).
THESIS_FINAL_DESIGNS: Mapping[str, tuple[float, ...]] = MappingProxyType({
    "table-4.1": (0.994, 0.994 + 1.844),  # [m] joint2.y, ee.y: links 0.994 / 1.844 m (Table 4.1)
    "table-4.2": (0.269, 0.237, 0.278, 0.230),  # [m] front upper/lower, rear upper/lower (Table 4.2)
})


def _mark_calibrated(rows: list[Row]) -> list[Row]:
    """The rows with :data:`CALIBRATED_SUFFIX` appended to their names (their explanations differ)."""
    for row in rows:
        row.name += CALIBRATED_SUFFIX
    return rows


def _reduction(before: float | None, after: float | None) -> float | None:
    """after / before - 1 (None when either is missing)."""
    if before is None or after is None or not before:
        return None
    return after / before - 1.0


def _thesis_reduction(target: str, row: str) -> float:
    before, after = THESIS[target][row]
    return after / before - 1.0


def _calibrated_solve(section: Section, out: Path, path: Path, label: str, options: _RunOptions,
                      legged: bool, fixed_design: tuple[float, ...] | None = None) -> _Solved | None:
    """One solve of a calibrated file (its design pinned with ``fixed_design``), as a step."""
    folder = out / section.target / "calibrated" / label
    request = options.request(path, "ipopt", folder, legged=legged)
    if fixed_design is not None:
        request = dataclasses.replace(request, fixed_design=tuple(fixed_design))
    pinned = "" if fixed_design is None else f" (design fixed at {', '.join(f'{v:g}' for v in fixed_design)})"
    command = (f"codesign solve {path} --solver ipopt --out {folder}{options.iteration_flag('ipopt', legged)}"
               if fixed_design is None else "(codesign reproduce: CodesignNLP.fix_design, then ipopt)")
    outcome = _run_step(section, f"solve {path.name}{pinned}", command, lambda: _run_solve(request, options.isolate))
    _mark_solver_status(section, outcome)
    return outcome


def _caption(path: Path, what: str, outcome: _Solved) -> str:
    r = outcome.record
    return f"{path.name} ({what}), ipopt: {r['status']}, {r['iterations']} iterations, {r['wall_time_s']:.1f} s"


def _calibration_notes(section: Section, out: Path, problems: Path, robot_title: str) -> None:
    """Copy the calibration log beside report.md and quote its trade-off table for one robot."""
    folder = problems / CALIBRATED_DIR
    for name in CALIBRATION_LOGS:
        if (folder / name).exists():
            write_text_atomic(out / name, (folder / name).read_text())
    log = folder / CALIBRATION_LOGS[0]
    if not log.exists():
        section.notes.append(f"No calibration log ({log}): run scripts/calibrate_thesis.py.")
        return
    lines, body, keep = [], [], False
    for line in log.read_text().splitlines():
        if line.startswith("## "):
            keep = line.startswith(f"## {robot_title}")
            if keep:
                line = "**Calibration of the unstated setup: " + line.split(":", 1)[-1].strip() + "**"
        if keep:
            (body if line.startswith("| ") and not line.startswith(("| setup", "| ---")) else lines).append(line)
    shown = body
    if len(body) > CALIBRATION_ROWS_SHOWN:  # a small table: rows evenly spaced along the front
        picks = np.unique(np.round(np.linspace(0, len(body) - 1, CALIBRATION_ROWS_SHOWN)).astype(int))
        shown = [body[i] for i in picks]
    while lines and not lines[-1].strip():
        lines.pop()
    if lines:
        section.notes.append("\n".join(lines + shown) + f"\n\n{len(shown)} of the {len(body)} candidates of the front "
                             f"shown; all in [{CALIBRATION_LOGS[0]}]({CALIBRATION_LOGS[0]}), every candidate in "
                             f"[{CALIBRATION_LOGS[1]}]({CALIBRATION_LOGS[1]}) (scripts/calibrate_thesis.py).")


def _calibrated_table_4_1(section: Section, out: Path, problems: Path, options: _RunOptions) -> None:
    """Table 4.1, like for like: the calibrated 2-R file, and the thesis's final design in its setup."""
    target = section.target
    path = problems / CALIBRATED_DIR / "planar_2r_calibrated.toml"
    if not path.exists():
        section.notes.append(f"Calibrated file {path} missing: run scripts/calibrate_thesis.py.")
        return
    free = _calibrated_solve(section, out, path, "ipopt", options, legged=False)
    fixed = _calibrated_solve(section, out, path, "thesis-design", options, legged=False,
                              fixed_design=THESIS_FINAL_DESIGNS[target])
    if free is not None:
        rows = _two_r_rows(free.record, None)
        ours_before = free.record.get("effort_initial")
        thesis_drop = _thesis_reduction(target, "effort")
        rows.append(Row("effort reduction", None, _reduction(ours_before, free.record.get("effort_final")),
                        None, thesis_drop, fmt=".4f"))
        if fixed is not None:
            fixed_after = fixed.record.get("effort_final")
            rows.append(Row("effort at the thesis's final design (motion re-optimised)",
                            fixed.record.get("effort_initial"), fixed_after, None, THESIS[target]["effort"][1],
                            fmt=".3f"))
            rows.append(Row("effort reduction at the thesis's final design", None,
                            _reduction(ours_before, fixed_after), None, thesis_drop, fmt=".4f"))
        table = Table("Like for like: " + _caption(path, "calibrated setup", free), _mark_calibrated(rows),
                      note="Calibrated file: the shapes' placement fitted to the thesis's initial effort "
                           "(scripts/calibrate_thesis.py; fitted values in the file's header). 'At the thesis's final "
                           "design': links fixed at 0.994 / 1.844 m, the motion re-optimised by Ipopt (before: its "
                           "start, the inverse-kinematics motion). Reductions: after / before - 1, against our "
                           "calibrated initial effort.")
        section.tables.append(table)
        _print(format_table(table, target))
    _calibration_notes(section, out, problems, "2-R")


def _legged_rows(target: str, record: dict, verify: dict | None = None) -> list[Row]:
    """Leg lengths and efforts of a legged record against Table 4.2."""
    rows = [Row(name, _leg_length(record.get("leg_lengths_initial_m"), leg, i),
                _leg_length(record.get("leg_lengths_m"), leg, i), fmt=".4f") for name, leg, i in _LEG_ROWS]
    rows.append(Row("effort (Matlab)", record.get("effort_initial"), record.get("effort_final"), fmt=".3f"))
    if verify is not None:
        rows.append(Row("effort (MuJoCo)", *_verify_totals(verify), fmt=".3f"))
    for row in rows:
        row.thesis_before = thesis_value(target, row.name, "before")
        row.thesis_after = thesis_value(target, row.name, "after")
    return rows


def _calibrated_table_4_2(section: Section, out: Path, problems: Path, options: _RunOptions) -> None:
    """Table 4.2, like for like: the calibrated legs file (with its MuJoCo check), the thesis's final legs
    in its gait, and the file with the design bounds the thesis's result implies."""
    target = section.target
    folder = problems / CALIBRATED_DIR
    path, bounded = folder / "laikago_legs_calibrated.toml", folder / "laikago_legs_calibrated_bounded.toml"
    if not path.exists():
        section.notes.append(f"Calibrated file {path} missing: run scripts/calibrate_thesis.py.")
        return
    free = _calibrated_solve(section, out, path, "ipopt", options, legged=True)
    verify = None
    if free is not None and free.arrays:
        duration = QUICK_MUJOCO_DURATION_S if options.quick else None
        verify = _run_step(section, "MuJoCo check (calibrated legs)", f"codesign verify {free.out_dir}",
                           lambda: _legged_verify(free.out_dir, duration))
    fixed = _calibrated_solve(section, out, path, "thesis-design", options, legged=True,
                              fixed_design=THESIS_FINAL_DESIGNS[target])
    implied = _calibrated_solve(section, out, bounded, "implied-bounds", options, legged=True) \
        if bounded.exists() else None
    thesis_drop = _thesis_reduction(target, "effort (Matlab)")
    if free is not None:
        rows = _legged_rows(target, free.record, verify)
        before = free.record.get("effort_initial")
        rows.append(Row("effort reduction", None, _reduction(before, free.record.get("effort_final")), None,
                        thesis_drop, fmt=".4f"))
        if fixed is not None:
            rows.append(Row("effort at the thesis's final legs (motion re-optimised)", fixed.record.get("effort_initial"),
                            fixed.record.get("effort_final"), None, THESIS[target]["effort (Matlab)"][1], fmt=".3f"))
            rows.append(Row("effort reduction at the thesis's final legs", None,
                            _reduction(before, fixed.record.get("effort_final")), None, thesis_drop, fmt=".4f"))
        mj = _verify_totals(verify)
        ratios = ""
        if None not in (*mj, before, free.record.get("effort_final")):
            (tb, ta), (mb, ma) = THESIS[target]["effort (Matlab)"], THESIS[target]["effort (MuJoCo)"]
            ratios = (f" Ratio MuJoCo / optimiser effort: ours {mj[0] / before:.3f} (before), "
                      f"{mj[1] / free.record['effort_final']:.3f} (after); thesis {mb / tb:.3f}, {ma / ta:.3f}.")
        table = Table("Like for like: " + _caption(path, "calibrated gait", free), _mark_calibrated(rows),
                      note="Calibrated file: the gait fitted to the thesis's initial effort (fitted values in the "
                           "file's header). 'At the thesis's final legs': front 0.269 / 0.237, rear 0.278 / 0.230 m "
                           "fixed, the joint motions and foot forces re-optimised in the same gait."
                           + (_legged_note(verify) + ratios if verify is not None else "")
                           + _bounds_note(free.problem, free.record, rows))
        section.tables.append(table)
        _print(format_table(table, target))
    if implied is not None:
        rows = _legged_rows(target, implied.record)
        rows.append(Row("effort reduction", None, _reduction(implied.record.get("effort_initial"),
                                                             implied.record.get("effort_final")),
                        None, thesis_drop, fmt=".4f"))
        table = Table("Like for like, design bounds implied by the thesis's result: "
                      + _caption(bounded, "calibrated gait", implied), _mark_calibrated(rows),
                      note="Bounds (file header): every leg length within [0.8276, 1.1010] x its Table A.1 length, "
                           "the smallest box of common relative bounds that holds the thesis's final legs "
                           "(rear lower 0.230 / 0.2779 = 0.8276, rear upper 0.278 / 0.2525 = 1.1010), so that no "
                           "length can go further than the thesis's own result went."
                           + _bounds_note(implied.problem, implied.record, rows))
        section.tables.append(table)
        _print(format_table(table, target))
    _calibration_notes(section, out, problems, "Laikago")


def _calibrated_figure_4_10(section: Section, out: Path, problems: Path, options: _RunOptions) -> None:
    """Figure 4.10, like for like: the calibrated free file and its MuJoCo check (full runs only: ~10 min)."""
    target = section.target
    path = problems / CALIBRATED_DIR / "laikago_free_calibrated.toml"
    if options.quick:
        section.notes.append("Calibrated free design (laikago_free_calibrated.toml): full runs only "
                             "(`codesign reproduce all`), not --quick.")
        return
    if not path.exists():
        section.notes.append(f"Calibrated file {path} missing: run scripts/calibrate_thesis.py.")
        return
    free = _calibrated_solve(section, out, path, "ipopt", options, legged=True)
    if free is None:
        return
    verify = None
    if free.arrays:
        verify = _run_step(section, "MuJoCo check (calibrated free design)", f"codesign verify {free.out_dir}",
                           lambda: _legged_verify(free.out_dir))
    r = free.record
    rows = [Row("effort", r.get("effort_initial"), r.get("effort_final"), *THESIS[target]["effort"], fmt=".3f"),
            Row("effort reduction", None, _reduction(r.get("effort_initial"), r.get("effort_final")), None,
                _thesis_reduction(target, "effort"), fmt=".4f")]
    if verify is not None:
        rows.append(Row("effort (MuJoCo)", *_verify_totals(verify), fmt=".3f"))
    rows += [Row(name, _leg_length(r.get("leg_lengths_initial_m"), leg, i), _leg_length(r.get("leg_lengths_m"), leg, i),
                 fmt=".4f") for name, leg, i in _LEG_ROWS]
    table = Table("Like for like: " + _caption(path, "calibrated gait", free), _mark_calibrated(rows),
                  note="Calibrated gait (the legs file's); the thesis gives only the effort and did not check this "
                       "design in MuJoCo." + (_legged_note(verify) if verify is not None else ""))
    section.tables.append(table)
    _print(format_table(table, target))


_CALIBRATED_RUNNERS = {"table-4.1": _calibrated_table_4_1, "table-4.2": _calibrated_table_4_2,
                       "figure-4.10": _calibrated_figure_4_10}
# ------------------------------------------------------------------ end of the calibrated files


# ------------------------------------------------------------------ formatting
def _cell(value: float | None, fmt: str) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "–"
    return format(value, fmt)


def _percent(value: float | None) -> str:
    return "–" if value is None else f"{100 * value:+.1f} %"


_HEADER = ("row", "thesis before", "ours before", "rel. diff", "thesis after", "ours after", "rel. diff")


def _table_cells(table: Table) -> list[tuple[str, ...]]:
    rows = []
    for row in table.rows:
        d_before, d_after = row.differences()
        rows.append((row.name, _cell(row.thesis_before, row.fmt), _cell(row.ours_before, row.fmt), _percent(d_before),
                     _cell(row.thesis_after, row.fmt), _cell(row.ours_after, row.fmt), _percent(d_after)))
    return rows


def format_table(table: Table, target: str = "") -> str:
    """A plain-text table for the terminal."""
    cells = [_HEADER] + _table_cells(table)
    widths = [max(len(r[k]) for r in cells) for k in range(len(_HEADER))]
    lines = [f"  {target}: {table.caption}"]
    for i, r in enumerate(cells):
        lines.append("  " + "  ".join(c.ljust(w) if k == 0 else c.rjust(w) for k, (c, w) in enumerate(zip(r, widths))))
        if i == 0:
            lines.append("  " + "  ".join("-" * w for w in widths))
    if table.note:
        lines.append(f"  note: {table.note}")
    return "\n".join(lines)


def _markdown_table(table: Table) -> str:
    lines = [f"**{table.caption}**", "", "| " + " | ".join(_HEADER) + " |", "|" + " --- |" * len(_HEADER)]
    for cells in _table_cells(table):
        lines.append("| " + " | ".join(cells) + " |")
    if table.note:
        lines += ["", table.note]
    return "\n".join(lines)


def _versions() -> dict[str, str]:
    out = dict(versions())
    for distribution in ("mujoco", "matplotlib", "scipy"):
        try:
            out[distribution] = importlib.metadata.version(distribution)
        except importlib.metadata.PackageNotFoundError:
            out[distribution] = "not available"
    out["platform"] = platform.platform()
    return out


def _differences(sections: Sequence[Section]) -> list[str]:
    """Markdown bullets: per table, the rows beyond the threshold grouped by their explanation."""
    lines = []
    for section in sections:
        for table in section.tables:
            groups: dict[str, list[str]] = {}
            for row in table.rows:
                for phase, diff, ours, thesis in (("before", row.differences()[0], row.ours_before, row.thesis_before),
                                                  ("after", row.differences()[1], row.ours_after, row.thesis_after)):
                    if thesis is None:
                        continue
                    if diff is not None and abs(diff) <= DIFFERENCE_THRESHOLD:
                        continue
                    what = "not available" if diff is None else f"{100 * diff:+.1f} %"
                    groups.setdefault(explanation(section.target, row.name, phase), []).append(
                        f"{row.name}, {phase} (thesis {_cell(thesis, row.fmt)}, ours {_cell(ours, row.fmt)}, {what})")
            if groups:
                lines.append(f"- **{section.target}, {table.caption}**")
                for text, rows in groups.items():
                    lines.append(f"  - {'; '.join(rows)}: {text}")
    return lines


def write_report(path: Path, sections: Sequence[Section], argv: Sequence[str], quick: bool, wall: float,
                 solvers: Sequence[SolverEntry] = ()) -> Path:
    """Write report.md (atomically); ``solvers`` are listed with their descriptions."""
    lines = ["# Reproduction of the thesis's chapter 4", "",
             f"Command: `codesign {' '.join(argv)}`" if argv else "Command: `codesign reproduce`", "",
             f"Mode: {'quick (reduced iteration limits, for CI: the numbers are NOT converged)' if quick else 'full'}. "
             f"Total wall time: {wall:.1f} s. Status: "
             f"{'every step ran' if all(s.ok for s in sections) else 'SOME STEPS FAILED'}.", "",
             "Relative difference = (ours - thesis) / |thesis|. Efforts in N^2 m^2 s (1/2 sum dt tau^T tau).", ""]
    if solvers:
        lines += ["Solvers: " + "; ".join(f"`{entry.name}`: {entry.description}" for entry in solvers) + ".", ""]
    for section in sections:
        lines += [f"## {section.title}", ""]
        for table in section.tables:
            lines += [_markdown_table(table), ""]
        if not section.tables:
            lines += ["No results: the solve failed (see the steps below).", ""]
        for note in section.notes:
            lines += [note, ""]
        for name, caption in section.figures:
            lines += [f"![{name}]({name})", "", f"*{name}*: {caption}", ""]
        for name, caption in section.animations:
            lines += [f"Animation: [{name}]({name}): {caption}", ""]
        lines += ["Steps:", "", "| step | status | wall time (s) | command |", "| --- | --- | --- | --- |"]
        for step in section.steps:
            status = step.status if step.ok else f"FAILED: {step.error}"
            status = status.replace("|", "/").replace("\n", " ")
            lines.append(f"| {step.name} | {status} | {step.wall_time_s:.2f} | `{step.command}` |")
        lines.append("")
    lines += ["## Differences from the thesis", "",
              f"Every row that differs from the thesis by more than {100 * DIFFERENCE_THRESHOLD:g} % (or that we could "
              "not compute):", ""]
    lines += _differences(sections) or ["None."]
    lines += ["", "## Versions", ""]
    lines += [f"- {k}: {v}" for k, v in _versions().items()]
    return write_text_atomic(path, "\n".join(lines) + "\n")


def summary_rows(run: Reproduction) -> list[tuple[str, str]]:
    """(label, text) rows of a reproduction's closing summary: every target's status, steps and time, the files."""
    rows = []
    for section in run.sections:
        failed = [step for step in section.steps if not step.ok]
        status = "ok" if not failed else f"FAILED ({len(failed)} of {len(section.steps)} steps)"
        wall = sum(step.wall_time_s for step in section.steps)
        efforts = [f"{row.name} {format_change(row.ours_before, row.ours_after, 'N^2 m^2 s')}"
                   for table in section.tables[:1] for row in table.rows if row.name.startswith("effort")]
        rows.append((section.target, f"{status}, {len(section.steps)} steps, {format_value(wall, 's', 3)}"
                     + (f"; {efforts[0]}" if efforts else "")))
        if section.animations:
            rows.append(("", "animation " + ", ".join(name for name, _ in section.animations)))
    rows.append(("wall time", format_value(run.wall_time_s, "s", 3)))
    rows.append(("report", str(run.report_path)))
    return rows


# ------------------------------------------------------------------ entry point
_RUNNERS = {"table-4.1": _table_4_1, "table-4.2": _table_4_2, "figure-4.10": _figure_4_10}


def _default_problems_dir() -> Path:
    return Path(__file__).resolve().parents[2] / "problems"


def run_reproduction(
    targets: Sequence[str] | str = "all",
    out_dir: str | Path = "results/reproduce",
    *,
    quick: bool = False,
    problems_dir: str | Path | None = None,
    argv: Sequence[str] = (),
    time_limit_s: float | None = DEFAULT_TIME_LIMIT_S,
    isolate: bool = True,
    quick_iterations: Mapping[str, int] = QUICK_ITERATIONS,
    verbosity: Verbosity = Verbosity.NORMAL,
    animate: bool = True,
    refine_levels: int = 0,
    calibrated: bool = False,
) -> Reproduction:
    """Run the selected reproductions and write ``out_dir/report.md``.

    Args:
        targets: ``"all"`` or some of :data:`TARGETS`.
        out_dir: Output folder (created).
        quick: Reduced iteration limits (``quick_iterations``), for CI.
        problems_dir: Folder of the problem files (default: the repository's
            ``problems/``).
        argv: The command line, for the report.
        time_limit_s: Wall-time limit of every solve [s] (None or 0: none);
            a solve that exceeds it is a failed step (its process is killed;
            in-process the limit is checked between iterations, by an
            observer of the solve).
        isolate: Run every solve in a spawned child process (default), so
            that a hang or a crash of a solver is a failed step.
        quick_iterations: The iteration limits of ``quick`` per solver name
            (``"legged"``: the Laikago files), default :data:`QUICK_ITERATIONS`.
        verbosity: QUIET: the solves print nothing (the caller prints a
            summary), NORMAL: progress lines, VERBOSE: also Ipopt's log.
        animate: Render one animation per experiment beside report.md
            (:func:`~codesign_nlp.app.animate.animate_result`; ``quick``: a
            short, small clip, :data:`QUICK_ANIMATION`); skipped with a note
            when no OpenGL context can be made.
        refine_levels: 0 (default): the files' discretisations only; n >= 1
            (``--refine``): Table 4.1's Ipopt solves and Table 4.2's solve are
            refined up to n levels and the report puts the thesis's
            discretisation and the converged one side by side. Figure 4.10
            (the free-design Laikago, ~8 min per level at the file's
            discretisation) is never refined.
        calibrated: Also the like-for-like tables of the calibrated files
            (``problems_dir/thesis/``, written by
            ``scripts/calibrate_thesis.py``): ours before/after, the thesis's
            final design evaluated in our setup, relative reductions and the
            calibration log (:func:`_calibrated_table_4_1` and the two
            after it; Figure 4.10's only without ``quick``). ``codesign
            reproduce`` turns it on (``--no-calibrated``: off).

    Returns:
        The :class:`Reproduction`; ``ok`` is False when any step failed.

    Raises:
        CodesignError: an unknown target.
        SolverError: a solver of the reproduction that is not registered.
    """
    matplotlib.use("Agg", force=False)
    if isinstance(targets, str):
        targets = [targets]
    selected = list(TARGETS) if "all" in targets else [t for t in TARGETS if t in targets]
    unknown = [t for t in targets if t != "all" and t not in TARGETS]
    if unknown or not selected:
        raise CodesignError(f"unknown target(s) {unknown} (choose from all, {', '.join(TARGETS)})")
    solvers = [SOLVERS.entry(name) for name in dict.fromkeys(TWO_R_SOLVERS + LEGGED_SOLVERS)]
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    problems = Path(problems_dir) if problems_dir is not None else _default_problems_dir()
    animation = (QUICK_ANIMATION if quick else FULL_ANIMATION) if animate else None
    if isinstance(refine_levels, bool) or not isinstance(refine_levels, int) or refine_levels < 0:
        raise CodesignError(f"refine_levels must be an integer >= 0, got {refine_levels!r}")
    options = _RunOptions(quick, MappingProxyType(dict(quick_iterations)), time_limit_s, bool(isolate),
                          Verbosity(verbosity), animation, refine_levels)
    start = time.perf_counter()
    sections = []
    for target in selected:
        _print(f"== {target}{' (quick)' if quick else ''}")
        section_start = time.perf_counter()
        try:
            section = _RUNNERS[target](out, problems, options)
            if calibrated:
                _CALIBRATED_RUNNERS[target](section, out, problems, options)
        except SolveInterrupted:
            raise
        except Exception as error:  # noqa: BLE001 - belt and braces: a section never crashes the run
            section = Section(target, target)
            section.steps.append(Step(f"{target}", "", ok=False, status="failed",
                                      wall_time_s=time.perf_counter() - section_start,
                                      error=f"{type(error).__name__}: {error}"))
            _print(f"[{target}] FAILED: {type(error).__name__}: {error}")
        sections.append(section)
        _print(f"== {target}: {'ok' if section.ok else 'FAILED'} in {time.perf_counter() - section_start:.1f} s")
    wall = time.perf_counter() - start
    report = write_report(out / "report.md", sections, list(argv), quick, wall, solvers)
    return Reproduction(out, sections, quick, wall, Path(report))
