"""``sweep.png``: what a sweep found (matplotlib, Agg).

* one axis: the final effort and each optimal design variable against the
  axis value (converged points as dots joined by a line, others as red
  crosses at their final value);
* two axes combined as a product: a heat map of the final effort and of each
  design variable over the grid (non-converged cells blank);
* a multi-start: a histogram of the converged starts' final efforts, the best
  marked;
* anything else: the final effort against the point index.

Axis values that are not numbers (arrays, strings) are placed at their
position along the axis and labelled with their text.
"""

from __future__ import annotations

import io
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator

from codesign_nlp.app.sweep.spec import Sweep
from codesign_nlp.io import write_bytes_atomic

__all__ = ["plot_sweep"]

_SAME_OPTIMUM_SPREAD = 1e-3  # relative spread of final efforts below which the histogram spans best +- 1 %


def _new_figure(width: float, height: float) -> Figure:
    figure = Figure(figsize=(width, height), dpi=100)
    FigureCanvasAgg(figure)
    return figure


def _save(figure: Figure, path: str | Path) -> Path:
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png")
    return write_bytes_atomic(path, buffer.getvalue())


def _numeric(values: Sequence[Any]) -> tuple[np.ndarray, list[str] | None]:
    """Positions of axis values on a plot axis and tick labels (None for numbers)."""
    if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values):
        return np.asarray(values, dtype=float), None
    return np.arange(len(values), dtype=float), [str(v) for v in values]


def _design_columns(rows: Sequence[Mapping[str, Any]]) -> list[str]:
    return sorted({c for row in rows for c in row if c.startswith("design.")})


def _value(row: Mapping[str, Any], column: str) -> float:
    value = row.get(column)
    return float("nan") if value is None else float(value)


def _one_axis(figure, rows, key: str) -> None:
    quantities = ["effort_final", *_design_columns(rows)]
    axis_values, labels = _numeric([row[key] for row in rows])
    ok = np.array([bool(row.get("success")) for row in rows])
    for k, column in enumerate(quantities):
        ax = figure.add_subplot(len(quantities), 1, k + 1)
        y = np.array([_value(row, column) for row in rows])
        ax.plot(axis_values[ok], y[ok], "o-", color="tab:blue", label="converged")
        if (~ok).any():
            ax.plot(axis_values[~ok], y[~ok], "x", color="tab:red", label="not converged")
            ax.legend(fontsize=8)
        ax.set_ylabel("effort [N$^2$m$^2$s]" if column == "effort_final" else f"{column[len('design.'):]} [m]")
        ax.grid(alpha=0.3)
        ax.ticklabel_format(axis="y", useOffset=False)
        if labels is not None:
            ax.set_xticks(axis_values, labels, fontsize=7)
    ax.set_xlabel(key)
    figure.axes[0].set_title("optimum against the swept parameter")


def _two_axes(figure, rows, keys: Sequence[str], sweep: Sweep) -> None:
    quantities = ["effort_final", *_design_columns(rows)]
    first, second = sweep.axes
    x, x_labels = _numeric(list(first.values))
    y, y_labels = _numeric(list(second.values))
    for k, column in enumerate(quantities):
        grid = np.full((len(y), len(x)), np.nan)
        for n, row in enumerate(rows):
            i, j = divmod(n, len(y))  # product order: the last axis varies fastest
            if row.get("success"):
                grid[j, i] = _value(row, column)
        ax = figure.add_subplot(1, len(quantities), k + 1)
        image = ax.imshow(grid, origin="lower", aspect="auto", cmap="viridis")
        figure.colorbar(image, ax=ax, shrink=0.8)
        ax.set_xticks(range(len(x)), x_labels or [f"{v:.3g}" for v in x], fontsize=7, rotation=45)
        ax.set_yticks(range(len(y)), y_labels or [f"{v:.3g}" for v in y], fontsize=7)
        ax.set_xlabel(keys[0], fontsize=8)
        ax.set_ylabel(keys[1], fontsize=8)
        ax.set_title("final effort" if column == "effort_final" else column[len("design."):], fontsize=9)


def _histogram(figure, rows) -> None:
    efforts = np.array([_value(r, "effort_final") for r in rows if r.get("success")])
    ax = figure.add_subplot(1, 1, 1)
    if efforts.size:
        best, spread = efforts.min(), efforts.max() - efforts.min()
        span = None
        if spread <= _SAME_OPTIMUM_SPREAD * abs(best):  # one optimum: do not magnify solver noise into bins
            span = (best - 0.01 * abs(best), best + 0.01 * abs(best))
        ax.hist(efforts, bins=max(5, min(30, efforts.size)), range=span, color="tab:blue", edgecolor="white")
        ax.axvline(best, color="tab:red", linestyle="--",
                   label=f"best {best:.6g} (spread of converged starts {spread / abs(best):.1e} relative)")
        ax.legend(fontsize=8)
        ax.yaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_xlabel("final effort [N$^2$m$^2$s]")
    ax.set_ylabel("starts")
    ax.set_title(f"multi-start: {efforts.size} of {len(rows)} starts converged")


def _by_index(figure, rows) -> None:
    ax = figure.add_subplot(1, 1, 1)
    index = np.array([row["index"] for row in rows], dtype=float)
    ax.plot(index, [_value(r, "effort_final") for r in rows], "o")
    ax.set_xlabel("point")
    ax.set_ylabel("final effort [N$^2$m$^2$s]")


def plot_sweep(rows: Sequence[Mapping[str, Any]], sweep: Sweep, path: str | Path) -> Path:
    """Write the figure of a sweep's table (see the module docstring); returns its path."""
    keys = list(sweep.axis_keys)
    n_designs = len(_design_columns(rows))
    if sweep.multistart is not None:
        figure = _new_figure(7, 4.5)
        _histogram(figure, rows)
    elif len(keys) == 1:
        figure = _new_figure(7, 2.2 * (1 + n_designs) + 0.5)
        _one_axis(figure, rows, keys[0])
    elif len(keys) == 2 and sweep.combine == "product":
        figure = _new_figure(4.5 * (1 + n_designs), 4.2)
        _two_axes(figure, rows, keys, sweep)
    else:
        figure = _new_figure(7, 4)
        _by_index(figure, rows)
    figure.tight_layout()
    return _save(figure, path)
