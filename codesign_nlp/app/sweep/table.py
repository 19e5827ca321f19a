"""The sweep table: one row per point, ``DIR/sweep.parquet`` and ``DIR/sweep.csv``.

Columns: ``index``, ``hash``, one column per axis (named by its key; arrays
as JSON text), ``start`` (multi-start), ``status``, ``success``,
``iterations``, ``wall_time_s`` (the solver's) and ``point_time_s`` (load,
transcription and solve) [s], ``effort_initial`` and ``effort_final``
[N^2 m^2 s], ``tracking_rms_initial_m`` and ``tracking_rms_m`` [m],
``max_constraint_violation``, ``design.<name>`` and
``design_initial.<name>``, ``link.<parent->child>`` and
``link_initial.<parent->child>`` [m], every other number of ``result.json``
(the NLP's metrics, dense effort or tracking figures when the result has
them), ``worker`` and ``message``.

The parquet file's schema metadata ``codesign_sweep`` (JSON) keeps the axis
keys and the multi-start tolerance, so that :func:`format_summary` works from
the table alone.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any, Mapping, Sequence

import pyarrow as pa
import pyarrow.csv as pa_csv
import pyarrow.parquet as pq

from codesign_nlp.app.console import EFFORT_UNIT, format_value
from codesign_nlp.app.sweep.points import point_folder, read_point
from codesign_nlp.app.sweep.spec import Sweep
from codesign_nlp.exceptions import SweepError

__all__ = [
    "MultiStartSummary",
    "format_summary",
    "multistart_summaries",
    "read_table",
    "sweep_rows",
    "write_table",
]

_METADATA_KEY = b"codesign_sweep"
_RESULT_COLUMNS = ("iterations", "wall_time_s", "effort_initial", "effort_final", "tracking_rms_initial_m",
                   "tracking_rms_m", "max_constraint_violation")
_SKIPPED_RESULT_KEYS = {"status", "success", "solver", "jacobian_evaluations"}


def _cell(value: Any) -> Any:
    """An axis value as a table cell: numbers as floats, arrays and tables as JSON text."""
    if isinstance(value, bool) or isinstance(value, str):
        return value
    if isinstance(value, (int, float)):
        return float(value)
    return json.dumps(value)


def _result_columns(result: Mapping[str, Any]) -> dict[str, Any]:
    row = {key: result.get(key) for key in _RESULT_COLUMNS}
    for prefix, key in (("design", "design"), ("design_initial", "design_initial"),
                        ("link", "link_lengths_m"), ("link_initial", "link_lengths_initial_m")):
        for name, value in (result.get(key) or {}).items():
            row[f"{prefix}.{name}"] = value
    for key, value in result.items():  # metrics, dense effort/tracking: whatever numbers the result has
        if key not in row and key not in _SKIPPED_RESULT_KEYS and isinstance(value, (int, float)) \
                and not isinstance(value, bool):
            row[key] = value
    return row


def sweep_rows(sweep: Sweep, out: str | Path, failures: Mapping[str, Mapping[str, Any]] | None = None) -> list[dict]:
    """One row per point of the sweep, in point order, from the point folders under out.

    Args:
        sweep: The sweep.
        out: Its folder DIR.
        failures: hash -> {status, message} of points that have no folder
            (worker deaths); other points without a folder are ``"missing"``.
    """
    failures = failures or {}
    rows = []
    for point in sweep.points:
        row: dict[str, Any] = {"index": point.index, "hash": point.hash}
        row.update({key: _cell(value) for key, value in point.values})
        if sweep.multistart is not None:
            row["start"] = point.start
        folder = point_folder(out, point.hash)
        record = read_point(folder)
        if record is None:
            failure = failures.get(point.hash, {"status": "missing", "message": "no result folder"})
            row.update(status=failure["status"], success=False, message=failure["message"], worker=None)
            rows.append(row)
            continue
        row.update(status=record["status"], success=record["success"])
        result_path = folder / "result.json"
        if result_path.is_file():
            row.update(_result_columns(json.loads(result_path.read_text())))
        row.update(point_time_s=record.get("point_time_s"), worker=record.get("worker"), message=record["message"])
        rows.append(row)
    return rows


def _write_atomic(path: Path, write) -> Path:
    temporary = path.with_name(f".{path.name}.tmp")
    write(temporary)
    os.replace(temporary, path)
    return path


def write_table(rows: Sequence[Mapping[str, Any]], out: str | Path, sweep: Sweep) -> list[Path]:
    """Write ``sweep.parquet`` and ``sweep.csv`` (atomically) into out; returns their paths."""
    out = Path(out)
    columns: dict[str, None] = {}
    for row in rows:
        columns.update(dict.fromkeys(row))
    table = pa.Table.from_pylist([{c: row.get(c) for c in columns} for row in rows])
    metadata = {"axes": list(sweep.axis_keys), "combine": sweep.combine,
                "multistart_tolerance": None if sweep.multistart is None else sweep.multistart.tolerance}
    table = table.replace_schema_metadata({_METADATA_KEY: json.dumps(metadata).encode()})
    return [_write_atomic(out / "sweep.parquet", lambda p: pq.write_table(table, p)),
            _write_atomic(out / "sweep.csv", lambda p: pa_csv.write_csv(table, p))]


def read_table(out: str | Path) -> tuple[list[dict[str, Any]], dict[str, Any]]:
    """The rows and the metadata of ``DIR/sweep.parquet``.

    Raises:
        SweepError: no readable table in the folder.
    """
    path = Path(out) / "sweep.parquet"
    try:
        table = pq.read_table(path)
    except (OSError, pa.ArrowInvalid) as error:
        raise SweepError(f"{out}: no readable sweep table ({path}: {error})") from None
    metadata = json.loads((table.schema.metadata or {}).get(_METADATA_KEY, b"{}"))
    return table.to_pylist(), metadata


class MultiStartSummary:
    """The best start of one group of multi-start points and how many reached it.

    Attributes:
        group: (axis key, value) pairs of the group (empty without axes).
        best: The row of the lowest final effort among converged starts (None if none converged).
        reached: Converged starts whose final effort is within the tolerance of the best.
        converged: Converged starts.
        starts: Starts in the group.
        tolerance: Relative effort tolerance [-].
    """

    def __init__(self, group, best, reached, converged, starts, tolerance):
        self.group, self.best, self.reached = group, best, reached
        self.converged, self.starts, self.tolerance = converged, starts, tolerance


def multistart_summaries(rows: Sequence[Mapping[str, Any]], axes: Sequence[str],
                         tolerance: float) -> list[MultiStartSummary]:
    """Per group of equal axis values: the best start and how many reached it.

    A start reached the best when it converged and |effort / best - 1| <= tolerance.
    """
    groups: dict[tuple, list] = {}
    for row in rows:
        groups.setdefault(tuple((key, row.get(key)) for key in axes), []).append(row)
    summaries = []
    for group, members in groups.items():
        converged = [r for r in members if r.get("success") and r.get("effort_final") is not None]
        best = min(converged, key=lambda r: r["effort_final"], default=None)
        reached = 0 if best is None else sum(
            1 for r in converged if abs(r["effort_final"] - best["effort_final"])
            <= tolerance * max(abs(best["effort_final"]), 1e-300))
        summaries.append(MultiStartSummary(group, best, reached, len(converged), len(members), tolerance))
    return summaries


_UNITS = {"effort_initial": f"[{EFFORT_UNIT}]", "effort_final": f"[{EFFORT_UNIT}]", "point_time_s": "[s]",
          "iterations": "", "index": "", "status": "", "worker": "", "start": ""}
"""Units of the summary's columns (second header line); design variables have their own (translations [m])."""


def _format(value: Any, width: int) -> str:
    """A cell rounded to 4 significant digits (:func:`~codesign_nlp.app.console.format_value`), right-aligned."""
    if isinstance(value, float):
        return format_value(value, "", 4).rjust(width)
    return format_value(value).rjust(width) if value is None else str(value).rjust(width)


def format_summary(rows: Sequence[Mapping[str, Any]], metadata: Mapping[str, Any]) -> str:
    """The table as text (axes, status, iterations, efforts, design, time) and, for a multi-start, the best point.

    Numbers are rounded to 4 significant digits with their units on a second
    header line (efforts [N^2 m^2 s], point time [s]); full precision stays
    in ``sweep.parquet`` and ``sweep.csv``.
    """
    axes = list(metadata.get("axes", []))
    designs = sorted({c for row in rows for c in row if c.startswith("design.")})
    columns = ["index", *axes] + (["start"] if any("start" in r for r in rows) else []) + \
        ["status", "iterations", "effort_initial", "effort_final", *designs, "point_time_s", "worker"]
    units = [_UNITS.get(c, "") for c in columns]
    cells = [[_format(row.get(c), 0) for c in columns] for row in rows]
    widths = [max([len(c), len(u), 6] + [len(line[i]) for line in cells])
              for i, (c, u) in enumerate(zip(columns, units))]
    lines = ["  ".join(c.rjust(w) for c, w in zip(columns, widths))]
    if any(units):
        lines.append("  ".join(u.rjust(w) for u, w in zip(units, widths)).rstrip())
    for line in cells:
        lines.append("  ".join(cell.rjust(w) for cell, w in zip(line, widths)))
    statuses: dict[str, int] = {}
    for row in rows:
        statuses[row["status"]] = statuses.get(row["status"], 0) + 1
    lines.append(f"{len(rows)} points: " + ", ".join(f"{n} {s}" for s, n in sorted(statuses.items())))
    tolerance = metadata.get("multistart_tolerance")
    if tolerance is not None:
        for summary in multistart_summaries(rows, axes, tolerance):
            where = ", ".join(f"{k} = {v}" for k, v in summary.group)
            prefix = f"multi-start{' at ' + where if where else ''}"
            if summary.best is None:
                lines.append(f"{prefix}: no start converged ({summary.starts} starts)")
                continue
            design = ", ".join(f"{c[len('design.'):]} = {format_value(summary.best[c])}" for c in designs
                               if summary.best.get(c) is not None)
            lines.append(f"{prefix}: best point {summary.best['index']} (start {summary.best.get('start')}): "
                         f"effort {format_value(summary.best['effort_final'], EFFORT_UNIT)}, {design}; "
                         f"reached by {summary.reached} of "
                         f"{summary.converged} converged starts ({summary.starts} starts; |effort/best - 1| <= "
                         f"{tolerance:g})")
    return "\n".join(lines)
