"""Solver comparison: the same problem and start point through several solvers.

``codesign compare FILE`` (:func:`run_comparison`) loads and transcribes the
problem once and computes the initial point ``nlp.initial_guess()`` once
(:func:`codesign_nlp.app.pipeline.load_and_transcribe`), then runs every
requested solver of the registry from it
(:func:`codesign_nlp.app.pipeline.solve_transcribed`; default: Ipopt with
analytic derivatives, the thesis's projected gradient, Ipopt with
finite-difference and with CasADi-AD torque Jacobians). It writes into the
output folder

* ``compare.json``: the list of result records, one per solver, in the
  schema of ``result.json`` (:func:`codesign_nlp.results.store.result_record`)
  plus ``setup_time_s`` (building the solver, e.g. the AD expression [s]);
  non-finite numbers are written as ``null``;
* ``effort_history.png``: the effort against iteration and against wall time
  for every solver (thesis Figure 4.2),

and prints a table (:func:`format_table`). A solver that fails -- an
exception, an iteration limit, NaN -- is a row with its status, never a crash
of the comparison.
"""

from __future__ import annotations

import dataclasses
import io
import math
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, Sequence

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from codesign_nlp.app.console import format_value, status_text
from codesign_nlp.app.figures import distinct_style
from codesign_nlp.app.pipeline import (
    Transcribed,
    iteration_limit_overrides,
    load_and_transcribe,
    solve_transcribed,
)
from codesign_nlp.exceptions import NotSupportedError, SolveInterrupted
from codesign_nlp.io import write_bytes_atomic, write_json_atomic
from codesign_nlp.results.store import result_record
from codesign_nlp.solvers.base import SolveResult, SolverRegistry
from codesign_nlp.solvers.registry import SOLVERS

if TYPE_CHECKING:
    from codesign_nlp.nlp.base import NLP

__all__ = [
    "DEFAULT_SOLVERS",
    "compare_transcribed",
    "format_table",
    "plot_effort_history",
    "run_comparison",
    "solve_and_record",
]

DEFAULT_SOLVERS = ("ipopt", "pg", "ipopt-fd", "ipopt-ad")


def _finite_or_none(value: Any) -> Any:
    """The value with every NaN/inf float (nested in dicts and lists) replaced by None."""
    if isinstance(value, dict):
        return {k: _finite_or_none(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite_or_none(v) for v in value]
    if isinstance(value, (float, np.floating)):
        return float(value) if math.isfinite(value) else None
    return value


def _effort_or_nan(nlp: NLP, x: np.ndarray) -> float:
    """nlp.effort(x), NaN if it cannot be evaluated."""
    try:
        return float(nlp.effort(x))
    except Exception:  # noqa: BLE001
        return float("nan")


def _failed_result(name: str, error: Exception, nlp: NLP, x0: np.ndarray, wall_time_s: float) -> SolveResult:
    """The result of a solver that raised: its status names the error, the final values are NaN."""
    status = (f"not_supported: {error}" if isinstance(error, NotSupportedError)
              else f"error: {type(error).__name__}: {error}")
    return SolveResult(
        solver=name,
        status=status,
        success=False,
        iterations=0,
        wall_time_s=wall_time_s,
        x=np.full(nlp.n_variables, np.nan),
        effort_initial=_effort_or_nan(nlp, x0),
        effort_final=float("nan"),
        jacobian_evaluations=0,
        history=[],
    )


def solve_and_record(
    transcribed: Transcribed, name: str, x0: np.ndarray | None = None, registry: SolverRegistry = SOLVERS
) -> dict:
    """Run one solver from x0 and return its result record (never raises for a solver failure).

    Args:
        transcribed: The loaded and transcribed problem
            (:func:`codesign_nlp.app.pipeline.load_and_transcribe`), shared
            by all solvers.
        name: Solver name (a name of the registry).
        x0: (n_variables,) start point (default ``transcribed.x0``; copied
            for the solver).
        registry: Where the solver is looked up (default the package's).

    Returns:
        The :func:`~codesign_nlp.results.store.result_record` dictionary with
        ``setup_time_s`` added; for a solver that raised, ``status`` is
        ``"error: <ExceptionType>: <message>"`` (``"not_supported: <why>"``
        for a variant that does not exist for this NLP, e.g. ``ipopt-ad`` on
        the legged NLP), ``success`` false and the final values are null.
    """
    problem, nlp = transcribed.problem, transcribed.nlp
    x0 = transcribed.x0 if x0 is None else x0
    start = time.perf_counter()
    try:
        outcome = solve_transcribed(transcribed, name, x0=x0, registry=registry)
    except SolveInterrupted:  # Ctrl-C stops the comparison, it is not a failed row
        raise
    except Exception as error:  # noqa: BLE001 - any solver failure becomes a row
        result = _failed_result(name, error, nlp, x0, time.perf_counter() - start)
        record, setup_time = result_record(problem, nlp, result, x0), 0.0
    else:
        result, setup_time = outcome.result, outcome.setup_time_s
        try:
            record = outcome.record
        except Exception as error:  # noqa: BLE001 - e.g. a final design the rule rejects
            record = result_record(problem, nlp, dataclasses.replace(result, x=np.full(nlp.n_variables, np.nan)), x0)
            record["status"] = f"{result.status} (final point unusable: {type(error).__name__}: {error})"
            record["success"] = False
    record["setup_time_s"] = setup_time
    return _finite_or_none(record)


def _cell(value: Any, spec: str) -> str:
    if value is None:
        return "-"
    return format(value, spec)


def _whole_time(record: dict) -> float | None:
    """Setup plus solve wall time [s] of a result record (None when either is missing)."""
    solve, setup = record.get("wall_time_s"), record.get("setup_time_s")
    return None if solve is None or setup is None else float(solve) + float(setup)


def format_table(records: Sequence[dict]) -> str:
    """The comparison table: one row per solver.

    Columns: solver, status, iterations, the solve's wall time [s], the
    solver's setup [s] (building it, e.g. ``ipopt-ad``'s expression graph and
    its derivative), the whole solve (setup + solve) [s], torque-Jacobian
    evaluations, final effort [N^2 m^2 s], tracking RMS [m], largest
    constraint violation.
    """
    header = ("solver", "status", "iter", "wall [s]", "setup [s]", "whole [s]", "jac evals", "effort",
              "tracking RMS [m]", "max violation")
    rows = [header]
    for r in records:
        status = str(r.get("status", ""))
        rows.append((
            str(r.get("solver", "")),
            status if len(status) <= 48 else status[:45] + "...",
            _cell(r.get("iterations"), "d"),
            _cell(r.get("wall_time_s"), ".2f"),
            _cell(r.get("setup_time_s"), ".2f"),
            _cell(_whole_time(r), ".2f"),
            _cell(r.get("jacobian_evaluations"), "d"),
            _cell(r.get("effort_final"), ".2f"),
            _cell(r.get("tracking_rms_m"), ".2e"),
            _cell(r.get("max_constraint_violation"), ".1e"),
        ))
    widths = [max(len(row[k]) for row in rows) for k in range(len(header))]
    lines = []
    for i, row in enumerate(rows):
        cells = [c.ljust(w) if k < 2 else c.rjust(w) for k, (c, w) in enumerate(zip(row, widths))]
        lines.append("  ".join(cells).rstrip())
        if i == 0:
            lines.append("  ".join("-" * w for w in widths))
    return "\n".join(lines)


def plot_effort_history(records: Sequence[dict], path: str | Path, title: str = "") -> Path:
    """Write effort against iteration and against wall time (thesis Figure 4.2) as a PNG.

    Args:
        records: Result records with a ``history`` of ``{"iteration",
            "effort", "time_s"}`` entries (solvers without history are
            listed in the legend only by their absence).
        path: Destination PNG (written atomically).
        title: Figure title.

    Returns:
        The path written.
    """
    figure = Figure(figsize=(11, 4.2), dpi=110)
    FigureCanvasAgg(figure)
    by_iteration, by_time = figure.subplots(1, 2)
    for k, r in enumerate(records):
        history = [h for h in (r.get("history") or []) if h.get("effort") is not None]
        if not history:
            continue
        label = f"{r['solver']} ({r['status']})" if not r.get("success") else r["solver"]
        label = label if len(label) <= 40 else label[:37] + "..."
        effort = [h["effort"] for h in history]
        style = distinct_style(k, len(history))  # runs with equal histories (ipopt, -fd, -ad) stay visible
        by_iteration.plot([h["iteration"] for h in history], effort, label=label, **style)
        times = [max(h.get("time_s") or 0.0, 1e-4) for h in history]
        by_time.plot(times, effort, label=label, **style)
    by_iteration.set_xlabel("iteration")
    by_iteration.set_ylabel("effort [N$^2$ m$^2$ s]")
    by_iteration.grid(True, alpha=0.3)
    by_time.set_xscale("log")
    by_time.set_xlabel("wall time [s]")
    by_time.set_ylabel("effort [N$^2$ m$^2$ s]")
    by_time.grid(True, alpha=0.3, which="both")
    if by_iteration.lines:
        by_iteration.legend(fontsize=8)
    if title:
        figure.suptitle(title)
    figure.tight_layout()
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png")
    return write_bytes_atomic(path, buffer.getvalue())


def run_comparison(
    problem_path: str | Path,
    solvers: Sequence[str] = DEFAULT_SOLVERS,
    out_dir: str | Path | None = None,
    max_iterations: int | None = None,
    print_level: int = 0,
    log: Callable[..., None] | None = print,
    registry: SolverRegistry = SOLVERS,
) -> list[dict]:
    """Run several solvers on one problem from one initial point.

    Args:
        problem_path: Problem file (TOML); its ``[solver]`` table gives the
            settings of every solver.
        solvers: Solver names, run in this order.
        out_dir: Folder for ``compare.json`` and ``effort_history.png``
            (created; None: write nothing).
        max_iterations: Overrides both ``max_iterations`` (Ipopt) and
            ``pg_max_iterations`` (projected gradient).
        print_level: Ipopt verbosity during the comparison (default 0: only
            the table; use ``codesign solve`` for Ipopt's log).
        log: Progress printer (``print``; None for silence).
        registry: Where the solvers are looked up (default the package's).

    Returns:
        The result records, one per solver, in order.
    """
    overrides = {"print_level": print_level, **iteration_limit_overrides(max_iterations)}
    return compare_transcribed(load_and_transcribe(problem_path, overrides), solvers, out_dir, log, registry)


def compare_transcribed(
    transcribed: Transcribed,
    solvers: Sequence[str] = DEFAULT_SOLVERS,
    out_dir: str | Path | None = None,
    log: Callable[..., None] | None = print,
    registry: SolverRegistry = SOLVERS,
) -> list[dict]:
    """Run several solvers on a transcribed problem from its initial point (see :func:`run_comparison`)."""
    problem, nlp, x0 = transcribed.problem, transcribed.nlp, transcribed.x0
    log = log or (lambda *args, **kwargs: None)
    log(f"codesign compare: {problem.name} ({nlp.n_variables} variables, {nlp.constraint_lower.size} constraints, "
        f"{transcribed.n_residuals} torque residuals); initial effort {format_value(nlp.effort(x0), 'N^2 m^2 s')}",
        flush=True)
    records = []
    for name in solvers:
        record = solve_and_record(transcribed, name, x0, registry)
        log(f"  {name}: {status_text(str(record['status']), bool(record['success']))}, "
            f"{record['iterations']} iterations, {format_value(record['wall_time_s'], 's', 3)}", flush=True)
        records.append(record)
    if out_dir is not None:
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        write_json_atomic(out / "compare.json", records)
        plot_effort_history(records, out / "effort_history.png", title=problem.name)
    return records
