"""Finite-difference helpers shared by the tests."""

from __future__ import annotations

import numpy as np


def central_difference(f, x, step=1e-6):
    """Central-difference Jacobian of f: R^k -> R^m (f's output is flattened).

    Args:
        f: Function of a (k,) array; its output is flattened to (m,).
        x: (k,) point.
        step: Difference step h.

    Returns:
        (m, k) array with column j equal to (f(x + h e_j) - f(x - h e_j)) / (2 h).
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
