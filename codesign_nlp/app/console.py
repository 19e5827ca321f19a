"""What the command line prints: output levels, live progress, summary tables, rounded numbers.

Every command (``solve``, ``pg``, ``compare``, ``reproduce``, ``sweep``)
prints through the same helpers so that they read alike:

* :class:`Verbosity` -- ``-q`` (the summary only), default (one header line,
  live progress, the summary), ``-v`` (also Ipopt's own log);
  :func:`solver_output_overrides` turns it into solver settings (Ipopt's
  ``print_level`` 0 unless verbose; the Ipopt solver then also passes
  ``ipopt.sb = "yes"``, which hides Ipopt's banner).
* :class:`ProgressObserver` -- a :class:`~codesign_nlp.solvers.base.SolveObserver`
  showing iteration, effort, constraint violation, step and elapsed time: a
  live ``tqdm`` bar on a terminal, one line every ``every`` iterations when
  stdout is not a terminal (a log file, a pipe, CI).
* :func:`format_value`, :func:`format_change`, :func:`format_table` --
  rounded, unit-bearing numbers and aligned two-column tables; full
  precision stays in ``result.json``.
* :func:`solve_summary` -- the summary rows of one solve (status, iterations,
  effort before -> after, tracking, design before -> after, wall time, files);
  :func:`status_line` -- ``"stopped: <reason>"`` for a solver that stopped
  on one of its documented criteria, ``"error: ..."`` only for a failure.
* :func:`quiet_native_stderr` -- captures what C/C++ libraries (urdfdom) write
  to file descriptor 2 while a block runs, and numpy's floating-point warnings.
"""

from __future__ import annotations

import contextlib
import enum
import math
import os
import sys
import tempfile
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any, Iterator, Mapping, Sequence

import numpy as np

from codesign_nlp.solvers.base import IterationRecord, SolveObserver, SolveResult, SolveStart

__all__ = [
    "DEFAULT_PROGRESS_EVERY",
    "EFFORT_UNIT",
    "OBJECTIVE_LABELS",
    "ProgressObserver",
    "STOP_REASONS",
    "Verbosity",
    "format_change",
    "format_table",
    "format_value",
    "quiet_native_stderr",
    "refinement_rows",
    "solve_summary",
    "solver_output_overrides",
    "status_line",
    "status_text",
]

DEFAULT_PROGRESS_EVERY = 25
"""Iterations between two progress lines when stdout is not a terminal."""

EFFORT_UNIT = "N^2 m^2 s"
OBJECTIVE_LABELS = {
    "effort": ("effort", EFFORT_UNIT), "electrical": ("electrical energy", "J"), "joule": ("Joule energy", "J"),
    "positive_work": ("positive work", "J"),
}
"""objective.kind -> (summary label, unit) of the optimised objective (``effort_initial``/``effort_final``)."""
"""The unit of the effort (eq. 3.3.22): squared torque integrated over time."""

STOP_REASONS: dict[str, str] = {
    "step_size_collapsed": "the step size collapsed (no feasible descent step)",
    "max_iterations": "iteration limit reached",
    "Maximum_Iterations_Exceeded": "iteration limit reached",
    "Maximum_CpuTime_Exceeded": "time limit reached",
    "Maximum_WallTime_Exceeded": "time limit reached",
    "Solved_To_Acceptable_Level": "solved to Ipopt's acceptable level",
    "Search_Direction_Becomes_Too_Small": "Ipopt's search direction became too small",
    "User_Requested_Stop": "stopped by an observer (e.g. a time limit)",
}
"""Statuses of a documented stopping criterion (not a failure) and their reasons in words."""


class Verbosity(enum.IntEnum):
    """How much a command prints: QUIET (summary only), NORMAL, VERBOSE (plus the solver's own log)."""

    QUIET = 0
    NORMAL = 1
    VERBOSE = 2

    @classmethod
    def from_flags(cls, quiet: bool, verbose: bool) -> Verbosity:
        """The level of ``-q`` / ``-v`` (``-v`` wins when both are given)."""
        if verbose:
            return cls.VERBOSE
        return cls.QUIET if quiet else cls.NORMAL


def solver_output_overrides(verbosity: Verbosity) -> dict[str, int]:
    """Solver-settings overrides of a verbosity: Ipopt's ``print_level`` 5 (its log) if verbose, else 0."""
    return {"print_level": 5 if verbosity >= Verbosity.VERBOSE else 0}


# ------------------------------------------------------------------ numbers
def format_value(value: Any, unit: str = "", digits: int = 4) -> str:
    """A number rounded to ``digits`` significant digits, with its unit.

    Magnitudes in [1e-3, 1e5) print in fixed point, others in scientific
    notation; None prints as ``n/a``, NaN as ``nan``.

    Examples:
        ``format_value(8.137363486166248e-05, "m") == "8.137e-05 m"``,
        ``format_value(1137.4531, "N^2 m^2 s") == "1137 N^2 m^2 s"``.
    """
    if value is None:
        text = "n/a"
    elif isinstance(value, (bool, np.bool_)):
        text = str(bool(value))
    elif isinstance(value, (int, np.integer)):
        text = str(int(value))
    else:
        number = float(value)
        if not math.isfinite(number):
            text = str(number)
        elif number == 0.0:
            text = "0"
        elif 1e-3 <= abs(number) < 1e5:
            decimals = max(0, digits - 1 - int(math.floor(math.log10(abs(number)))))
            text = f"{number:.{decimals}f}"
        else:
            text = f"{number:.{digits - 1}e}"
    return f"{text} {unit}" if unit and value is not None else text


def format_change(before: Any, after: Any, unit: str = "", digits: int = 4) -> str:
    """``"before -> after unit (+x.x %)"`` with rounded numbers (no percentage when before is 0 or missing)."""
    text = f"{format_value(before, '', digits)} -> {format_value(after, unit, digits)}"
    try:
        if before and after is not None and math.isfinite(float(before)) and math.isfinite(float(after)):
            text += f" ({100.0 * (float(after) - float(before)) / abs(float(before)):+.1f} %)"
    except (TypeError, ValueError):
        pass
    return text


def format_table(rows: Sequence[tuple[str, str]], title: str | None = None) -> str:
    """Aligned two-column text table of (label, value) rows, with an optional title line."""
    width = max((len(label) for label, _ in rows), default=0)
    lines = [title] if title else []
    lines += [f"  {label:<{width}}  {value}" for label, value in rows]
    return "\n".join(lines)


def refinement_rows(discretisation: Mapping[str, Any]) -> list[tuple[str, str]]:
    """Summary rows of a ``discretisation`` record: one per level, then the verdict.

    A level's row: its samples and control points (largest over the
    chains), iterations, optimal effort, design variables and wall time.
    """
    rows = []
    for level in discretisation.get("levels", []):
        design = ", ".join(f"{name} {value:.4f}" for name, value in level["design"].items())
        rows.append((
            f"level {level['level']}",
            f"{max(level['samples'].values(), default=0)} samples, {max(level['control_points'].values(), default=0)} "
            f"control points, {level['iterations']} it, effort {level['effort']:.3f}, {design}, "
            f"{format_value(level['wall_time_s'], 's', 2)}" + ("" if level["success"] else f" ({level['status']})"),
        ))
    last = discretisation.get("change_last")
    if last is not None:
        rows.append(("last change", f"effort {last['effort']:.2e}, largest {last['largest']:.2e} "
                                    f"(tolerance {discretisation['tolerance']:g})"))
    levels = discretisation.get("levels", [])
    verdict = (f"converged at level {len(levels) - 1}" if discretisation.get("converged")
               else f"not converged ({discretisation.get('stop_reason')})")
    ratio = discretisation.get("wall_time_ratio")
    rows.append(("discretisation", f"{verdict}; all levels "
                                   f"{format_value(discretisation.get('total_wall_time_s'), 's', 2)}"
                                   + ("" if ratio is None else f" = {ratio:.2f} x the first")))
    return rows


# ------------------------------------------------------------------ status
def status_line(result: SolveResult) -> str:
    """One line on how a solve ended.

    ``"converged: <status>"`` on success; ``"stopped: <reason> (<status>)"``
    for a documented stopping criterion (:data:`STOP_REASONS`); otherwise
    ``"error: <status>"``.
    """
    return status_text(result.status, result.success)


def status_text(status: str, success: bool) -> str:
    """:func:`status_line` of a status and success flag (as in a ``result.json`` record)."""
    if success:
        return f"converged ({status})"
    reason = STOP_REASONS.get(status)
    if reason is not None:
        return f"stopped: {reason} ({status})"
    if status.startswith(("error", "not_supported")):
        return status
    return f"error: {status}"


def _design_rows(record: Mapping[str, Any]) -> list[tuple[str, str]]:
    """Design before -> after: link lengths [m] (arms), leg lengths [m] (legged), else design variables."""
    rows = []
    lengths, lengths0 = record.get("link_lengths_m"), record.get("link_lengths_initial_m") or {}
    legs, legs0 = record.get("leg_lengths_m"), record.get("leg_lengths_initial_m") or {}
    if legs0:
        for leg, parts in legs0.items():
            for part, value in parts.items():
                after = None if not legs else legs.get(leg, {}).get(part)
                rows.append((f"{leg} {part}", format_change(value, after, "m")))
    elif lengths0:
        for name, value in lengths0.items():
            rows.append((f"link {name}", format_change(value, None if lengths is None else lengths.get(name), "m")))
    else:
        design, design0 = record.get("design"), record.get("design_initial") or {}
        for name, value in design0.items():
            rows.append((name, format_change(value, None if design is None else design.get(name))))
    return rows


def solve_summary(
    record: Mapping[str, Any],
    result: SolveResult,
    files: Sequence[Path] = (),
    total_time_s: float | None = None,
) -> list[tuple[str, str]]:
    """The summary rows of one solve.

    Args:
        record: Its ``result.json`` record (:func:`codesign_nlp.results.store.result_record`).
        result: Its :class:`~codesign_nlp.solvers.base.SolveResult`.
        files: Files written (shown as one folder and the file names).
        total_time_s: Wall time of the whole command [s] (loading and
            transcription included), None to leave it out.

    Returns:
        (label, value) rows for :func:`format_table`.
    """
    label, unit = OBJECTIVE_LABELS[record.get("objective_kind", "effort")]
    rows = [
        ("status", status_line(result)),
        ("iterations", str(result.iterations)),
        (label, format_change(record.get("effort_initial"), record.get("effort_final"), unit)),
        ("tracking RMS", format_change(record.get("tracking_rms_initial_m"), record.get("tracking_rms_m"), "m", 3)
         .split(" (")[0]),
        ("max violation", "n/a" if record.get("max_constraint_violation") is None
         else f"{record['max_constraint_violation']:.1e} (m, rad, N)"),
    ]
    rows += _design_rows(record)
    wall = f"{format_value(result.wall_time_s, 's', 3)} solve"
    if total_time_s is not None:
        wall += f", {format_value(total_time_s, 's', 3)} in all"
    rows.append(("wall time", wall))
    if files:
        folders = sorted({str(Path(f).parent) for f in files})
        rows.append(("files", f"{', '.join(folders)}/ ({', '.join(Path(f).name for f in files)})"))
    return rows


# ------------------------------------------------------------------ progress
@dataclass
class ProgressObserver(SolveObserver):
    """Live progress of a solve: iteration, effort, constraint violation, step, elapsed time.

    On a terminal (``stream.isatty()``) a ``tqdm`` bar over the iteration
    limit, updated in place; otherwise one line every ``every`` iterations
    (iteration 0 and the last are not printed: the header and the summary
    say them).

    Attributes:
        stream: Where to print (default ``sys.stdout``).
        every: Iterations between two lines when not on a terminal.
        label: Prefix of every line (e.g. the solver name in ``compare``).
        live: Force the live bar on (True) or off (False); None: ``stream.isatty()``.
    """

    stream: IO[str] | None = None
    every: int = DEFAULT_PROGRESS_EVERY
    label: str = ""
    live: bool | None = None
    _bar: Any = field(default=None, init=False, repr=False)

    def _out(self) -> IO[str]:
        return sys.stdout if self.stream is None else self.stream

    def _is_live(self) -> bool:
        if self.live is not None:
            return self.live
        isatty = getattr(self._out(), "isatty", None)
        return bool(isatty and isatty())

    def on_start(self, start: SolveStart) -> None:
        if self._is_live():
            from tqdm import tqdm  # deferred: ~45 ms of start-up, needed only on a terminal

            self._bar = tqdm(total=start.iteration_limit, desc=self.label or start.solver, file=self._out(),
                             unit="it", leave=False, dynamic_ncols=True)

    def on_iteration(self, record: IterationRecord) -> None:
        fields = self.fields(record)
        if self._bar is not None:
            self._bar.n = record.iteration
            self._bar.set_postfix_str(", ".join(f"{k} {v}" for k, v in fields.items()), refresh=True)
        elif record.iteration > 0 and record.iteration % max(1, self.every) == 0:
            prefix = f"{self.label}: " if self.label else ""
            print(prefix + "  ".join(f"{k} {v}" for k, v in fields.items()), file=self._out(), flush=True)

    def on_finish(self, result: SolveResult) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None

    @staticmethod
    def fields(record: IterationRecord) -> dict[str, str]:
        """The rounded values shown for an iterate (iteration, effort, violation, step, elapsed)."""
        fields = {"iter": str(record.iteration), "effort": format_value(record.effort, "", 4)}
        if record.constraint_violation is not None:
            fields["violation"] = f"{record.constraint_violation:.1e}"
        step = record.details.get("step_size") if record.details else None
        if step is not None:
            fields["step"] = format_value(step, "", 2)
        fields["elapsed"] = format_value(record.elapsed_s, "s", 2)
        return fields


# ------------------------------------------------------------------ native output
@contextlib.contextmanager
def quiet_native_stderr(echo: bool = False) -> Iterator[list[str]]:
    """Capture what native libraries write to file descriptor 2 inside the block; silence numpy's FP warnings.

    urdfdom (Pinocchio's URDF parser) prints its messages with C++ streams,
    which Python's ``sys.stderr`` cannot redirect; the descriptor is pointed
    at a temporary file for the block and restored afterwards.

    Args:
        echo: Write the captured text to ``sys.stderr`` after the block
            (for ``-v``).

    Yields:
        A list that holds the captured lines once the block has ended.
    """
    captured: list[str] = []
    try:
        sys.stderr.flush()
        saved = os.dup(2)
    except (OSError, ValueError, AttributeError):  # no real descriptor (e.g. an embedded interpreter)
        with np.errstate(over="ignore", invalid="ignore"), warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            yield captured
        return
    with tempfile.TemporaryFile(mode="w+b") as sink:
        os.dup2(sink.fileno(), 2)
        try:
            with np.errstate(over="ignore", invalid="ignore"), warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)
                yield captured
        finally:
            with contextlib.suppress(OSError, ValueError):
                sys.stderr.flush()
            os.dup2(saved, 2)
            os.close(saved)
            sink.seek(0)
            captured.extend(sink.read().decode(errors="replace").splitlines())
    if echo and captured:
        print("\n".join(captured), file=sys.stderr)
