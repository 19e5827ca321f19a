"""The lift of per-point Hessians to the NLP's variables: ``L_j^T H_j L_j`` as gathers.

A per-point function ``F(z_j)`` of a few local coordinates ``z_j = L_j x``
(design variables, the motion of the point's B-spline window, a force) has
the Hessian ``L_j^T H_j L_j`` in x, with ``H_j`` its small (nz, nz) Hessian in
z. Every column k of ``L_j`` has at most a few nonzeros (a design variable's
1; the basis values of q, dq, ddq at a control point; a force's 1), so an
entry of the lifted Hessian is

    (L_j^T H_j L_j)[k, l] = sum_{d, e} w_jkd w_jle H_j[r_jkd, r_jle]

over the nonzeros ``L_j[r_jkd, k] = w_jkd`` of columns k and l: a fixed
weighted gather from all points' ``H_j``, flattened. :func:`lift_entries`
gives its (target, source, weight) triplets, for the callers to assemble as
one sparse matrix (:mod:`codesign_nlp.nlp.tracking`,
:mod:`codesign_nlp.nlp.chain_curvature`).
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "column_nonzeros",
    "lift_entries",
]


def column_nonzeros(L: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The rows and values of every column's nonzeros of a stack of lifts.

    Args:
        L: (N, nz, K) ``L_j = dz_j/dx`` restricted to the point's K variables.

    Returns:
        ``(rows, weights)``, each (N, K, D) with D the most nonzeros of a
        column: row indices into z and their values (0 past a column's
        nonzeros).
    """
    depth = max(1, int((L != 0).sum(axis=1).max()))
    order = np.argsort(L == 0, axis=1, kind="stable")[:, :depth, :]  # (N, D, K) the nonzero rows first
    return np.swapaxes(order, 1, 2), np.take_along_axis(L, order, axis=1).swapaxes(1, 2)


def lift_entries(rows: np.ndarray, weights: np.ndarray, j: np.ndarray, k: np.ndarray, l: np.ndarray,
                 nz: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Triplets of the entries ``(L_j^T H_j L_j)[k, l]`` (module docstring) in terms of the flattened ``H``.

    Args:
        rows, weights: (N, K, D) :func:`column_nonzeros` of the lifts.
        j, k, l: (E,) the entries wanted: point, row and column variable.
        nz: Size of z (``H`` is (N, nz, nz), read at ``j nz^2 + r_k nz + r_l``).

    Returns:
        ``(entry, source, weight)``: entry e of the list gets ``weight *
        H.ravel()[source]`` summed over its triplets (zero weights left out),
        in the order d, e of the columns' nonzeros.
    """
    entry = np.arange(j.size)
    entries, sources, values = [], [], []
    for d in range(rows.shape[2]):
        for e in range(rows.shape[2]):
            w = weights[j, k, d] * weights[j, l, e]
            keep = w != 0.0
            entries.append(entry[keep])
            sources.append((j * nz * nz + rows[j, k, d] * nz + rows[j, l, e])[keep])
            values.append(w[keep])
    return np.concatenate(entries), np.concatenate(sources), np.concatenate(values)
