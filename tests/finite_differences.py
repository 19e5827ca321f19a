"""Finite-difference helpers shared by the tests.

``central_difference`` differentiates any function of a vector (output
flattened);
``samplewise_central_difference`` differentiates a function that maps a
batch of samples ``(T, k)`` to per-sample outputs ``(T, ...)`` (each output
sample depends only on its own input sample), perturbing one input column of
all samples at once. ``assert_jacobian_close`` compares an analytic Jacobian
with a numerical one to a relative tolerance scaled by the Jacobian's size.
"""

from __future__ import annotations

from typing import Callable

import numpy as np

__all__ = [
    "assert_jacobian_close",
    "central_difference",
    "directional_difference",
    "legged_columns",
    "relative_error",
    "samplewise_central_difference",
    "unit_vector",
]


def central_difference(f: Callable[[np.ndarray], np.ndarray], x: np.ndarray, step: float = 1e-6) -> np.ndarray:
    """Central-difference Jacobian of f: R^k -> R^m (f's output is flattened).

    Args:
        f: Function of a (k,) array; its output (any shape) is flattened to (m,).
        x: (k,) point.
        step: Difference step h.

    Returns:
        (m, k) array with column j equal to ``(f(x + h e_j) - f(x - h e_j)) / (2 h)``
        (truncation error O(h^2), rounding error O(eps |f| / h)).
    """
    x = np.asarray(x, dtype=float).ravel()
    columns = []
    for j in range(x.size):
        e = np.zeros_like(x)
        e[j] = step
        plus = np.asarray(f(x + e), dtype=float).ravel()
        minus = np.asarray(f(x - e), dtype=float).ravel()
        columns.append((plus - minus) / (2.0 * step))
    return np.stack(columns, axis=1) if columns else np.zeros((np.asarray(f(x)).size, 0))


def directional_difference(f: Callable[[np.ndarray], object], x: np.ndarray, direction: np.ndarray,
                           step: float = 1e-6):
    """Central difference of f along a direction: ``(f(x + h v) - f(x - h v)) / (2 h)``.

    Args:
        f: Function of an array like x; it may return an array or a tuple of
            arrays (each differenced, shapes kept).
        x: Point.
        direction: v, same shape as x (a unit vector e_j gives column j; ones
            give the derivative of an elementwise function).
        step: Difference step h.
    """
    x = np.asarray(x, dtype=float)
    v = np.asarray(direction, dtype=float)
    plus, minus = f(x + step * v), f(x - step * v)
    if isinstance(plus, tuple):
        return tuple((np.asarray(p) - np.asarray(m)) / (2.0 * step) for p, m in zip(plus, minus))
    return (np.asarray(plus) - np.asarray(minus)) / (2.0 * step)


def unit_vector(size: int, index: int) -> np.ndarray:
    """e_index of length size."""
    e = np.zeros(size)
    e[index] = 1.0
    return e


def samplewise_central_difference(
    f: Callable[[np.ndarray], np.ndarray], x: np.ndarray, step: float = 1e-6
) -> np.ndarray:
    """Per-sample Jacobians of a sample-wise function by central differences.

    Args:
        f: Function mapping (T, k) inputs to (T, *S) outputs, where output
            sample t depends only on input sample t.
        x: (T, k) inputs.
        step: Difference step h.

    Returns:
        (T, *S, k) array: ``out[t, ..., j] = d f(x)[t, ...] / d x[t, j]``.
    """
    x = np.asarray(x, dtype=float)
    if x.ndim != 2:
        raise ValueError(f"x must be (T, k), got shape {x.shape}")
    columns = []
    for j in range(x.shape[1]):
        e = np.zeros_like(x)
        e[:, j] = step
        columns.append((np.asarray(f(x + e)) - np.asarray(f(x - e))) / (2.0 * step))
    return np.stack(columns, axis=-1)


def relative_error(actual: np.ndarray, reference: np.ndarray, scale: float | None = None) -> float:
    """``max |actual - reference| / scale``, ``scale`` defaulting to ``max |reference|``.

    Pass the size of a whole Jacobian as ``scale`` when comparing one of its
    blocks (a block may be zero up to finite-difference noise). Absolute
    error if the scale is zero.
    """
    actual, reference = np.asarray(actual), np.asarray(reference)
    if actual.shape != reference.shape:
        raise ValueError(f"shapes differ: {actual.shape} vs {reference.shape}")
    if scale is None:
        scale = np.abs(reference).max(initial=0.0)
    diff = np.abs(actual - reference).max(initial=0.0)
    return float(diff / scale) if scale > 0.0 else float(diff)


def assert_jacobian_close(
    actual: np.ndarray, reference: np.ndarray, rtol: float = 1e-6, name: str = "", scale: float | None = None
) -> None:
    """Assert ``relative_error(actual, reference, scale) <= rtol`` with a readable message."""
    err = relative_error(actual, reference, scale)
    assert err <= rtol, f"{name}: relative error {err:.3e} > {rtol:.1e} (max |ref| = {np.abs(reference).max():.3e})"


def legged_columns(nlp, seed: int, n_design: int | None = None, n_motion: int = 6, n_force: int = 6) -> np.ndarray:
    """Columns of a legged NLP's x to difference: the design columns (all, or a random subset of
    ``n_design``), then random control-point and stance-force columns (seeded)."""
    rng = np.random.default_rng(seed)
    nd = nlp.n_design
    design = np.arange(nd) if n_design is None else rng.choice(nd, n_design, replace=False)
    first_force = nlp.tasks[0].force_offset
    motion = rng.choice(np.arange(nd, first_force), n_motion, replace=False)
    force = rng.choice(np.arange(first_force, nlp.n_variables), n_force, replace=False)
    return np.concatenate([design, motion, force])
