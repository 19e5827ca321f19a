"""Solver comparison: the same problem and start point through several solvers.

``codesign compare FILE`` (:func:`run_comparison`) transcribes the problem
once, computes the initial point ``nlp.initial_guess()`` once and runs every
requested solver from it (default: Ipopt with analytic derivatives, the
thesis's projected gradient, Ipopt with finite-difference and with CasADi-AD
torque Jacobians). It writes into the output folder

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
from typing import Any, Sequence

import numpy as np

from codesign_nlp.io import write_bytes_atomic, write_json_atomic
from codesign_nlp.solvers.ipopt import SolveResult
from codesign_nlp.results.store import result_record
from codesign_nlp.solvers.registry import make_solver

__all__ = [
    "DEFAULT_SOLVERS",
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


def _effort_or_nan(nlp, x: np.ndarray) -> float:
    """nlp.effort(x), NaN if it cannot be evaluated."""
    try:
        return float(nlp.effort(x))
    except Exception:  # noqa: BLE001
        return float("nan")


def solve_and_record(name: str, settings, problem, nlp, x0: np.ndarray) -> dict:
    """Run one solver from x0 and return its result record (never raises for a solver failure).

    Args:
        name: Solver name (:data:`codesign_nlp.solvers.registry.SOLVER_NAMES`).
        settings: :class:`~codesign_nlp.solvers.settings.SolverSettings`.
        problem: The loaded problem (for the record's problem fields).
        nlp: The transcribed problem, shared by all solvers.
        x0: (n_variables,) start point (copied for the solver).

    Returns:
        The :func:`~codesign_nlp.results.store.result_record` dictionary with
        ``setup_time_s`` added; for a solver that raised, ``status`` is
        ``"error: <ExceptionType>: <message>"`` (``"not_supported: <why>"``
        for a variant that does not exist for this NLP, e.g. ``ipopt-ad`` on
        the legged NLP), ``success`` false and the final values are null.
    """
    start = time.perf_counter()
    setup_time = 0.0
    try:
        solver = make_solver(name, settings, nlp)
        setup_time = time.perf_counter() - start
        result = solver.solve(nlp, x0.copy())
    except Exception as error:  # noqa: BLE001 - any solver failure becomes a row
        from codesign_nlp.solvers.jacobian_providers import NotSupportedError

        status = (f"not_supported: {error}" if isinstance(error, NotSupportedError)
                  else f"error: {type(error).__name__}: {error}")
        result = SolveResult(
            solver=name,
            status=status,
            success=False,
            iterations=0,
            wall_time_s=time.perf_counter() - start - setup_time,
            x=np.full(nlp.n_variables, np.nan),
            effort_initial=_effort_or_nan(nlp, x0),
            effort_final=float("nan"),
            jacobian_evaluations=0,
            history=[],
        )
    try:
        record = result_record(problem, nlp, result, x0)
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


def format_table(records: Sequence[dict]) -> str:
    """The comparison table: one row per solver.

    Columns: solver, status, iterations, wall time [s], torque-Jacobian
    evaluations, final effort [N^2 m^2 s], tracking RMS [m], largest
    constraint violation.
    """
    header = ("solver", "status", "iter", "wall [s]", "jac evals", "effort", "tracking RMS [m]", "max violation")
    rows = [header]
    for r in records:
        status = str(r.get("status", ""))
        rows.append((
            str(r.get("solver", "")),
            status if len(status) <= 48 else status[:45] + "...",
            _cell(r.get("iterations"), "d"),
            _cell(r.get("wall_time_s"), ".2f"),
            _cell(r.get("jacobian_evaluations"), "d"),
            _cell(r.get("effort_final"), ".3f"),
            _cell(r.get("tracking_rms_m"), ".3e"),
            _cell(r.get("max_constraint_violation"), ".3e"),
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
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    figure = Figure(figsize=(11, 4.2), dpi=110)
    FigureCanvasAgg(figure)
    by_iteration, by_time = figure.subplots(1, 2)
    for r in records:
        history = [h for h in (r.get("history") or []) if h.get("effort") is not None]
        if not history:
            continue
        label = f"{r['solver']} ({r['status']})" if not r.get("success") else r["solver"]
        label = label if len(label) <= 40 else label[:37] + "..."
        effort = [h["effort"] for h in history]
        by_iteration.plot([h["iteration"] for h in history], effort, marker=".", label=label)
        times = [max(h.get("time_s") or 0.0, 1e-4) for h in history]
        by_time.plot(times, effort, marker=".", label=label)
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
    log=print,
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

    Returns:
        The result records, one per solver, in order.
    """
    from codesign_nlp.problem.load import load_problem, load_solver_settings, load_transcription_options
    from codesign_nlp.nlp.transcribe import transcribe

    problem = load_problem(problem_path)
    settings = dataclasses.replace(load_solver_settings(problem_path), print_level=print_level)
    if max_iterations is not None:
        settings = dataclasses.replace(settings, max_iterations=max_iterations, pg_max_iterations=max_iterations)
    nlp = transcribe(problem, load_transcription_options(problem_path))
    x0 = nlp.initial_guess()
    log = log or (lambda *args, **kwargs: None)
    log(f"codesign compare: {problem.name} ({nlp.n_variables} variables, {nlp.constraint_lower.size} constraints, "
        f"{nlp.n_residuals} torque residuals); initial effort {nlp.effort(x0):.3f}", flush=True)
    records = []
    for name in solvers:
        log(f"  running {name} ...", flush=True)
        record = solve_and_record(name, settings, problem, nlp, x0)
        log(f"  {name}: {record['status']} in {_cell(record['wall_time_s'], '.2f')} s", flush=True)
        records.append(record)
    if out_dir is not None:
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        write_json_atomic(out / "compare.json", records)
        plot_effort_history(records, out / "effort_history.png", title=problem.name)
    return records
