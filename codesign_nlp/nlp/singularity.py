"""Singularity margins: rows that keep the tracked frame's positional Jacobian well conditioned.

With ``J`` the rows of the tracked frame's positional Jacobian (base frame,
[m/rad]) for the tracked axes, and ``G`` its Gram matrix of the smaller size
``r = min(rows, joints)`` (``J J^T`` if ``J`` has no more rows than columns,
else ``J^T J``; both have the nonzero squared singular values of ``J`` as
eigenvalues), a ``[constraints.singularity]`` margin ``mu`` is imposed as
smooth (polynomial in ``J``) rows at every tracking point of a chain:

* ``"manipulability"`` (Yoshikawa 1985: ``w = sqrt(det(J J^T))``, the
  volume of the velocity ellipsoid): one row ``det(G) >= mu^2`` [m^(2r)].
  The square root is left out because its gradient is infinite at a
  singularity, and ``|det J|`` is not differentiable there.
* ``"min_singular_value"``: ``sigma_min(J) >= mu`` [m] is ``G - mu^2 I``
  positive semi-definite, which holds exactly when every elementary
  symmetric polynomial of its eigenvalues is non-negative (their
  polynomial ``prod (t + lambda_i) = sum_k e_k t^(r-k)`` has no positive
  root): ``r`` rows ``e_k(G - mu^2 I) >= 0``, ``k = 1 ... r`` [m^(2k)]. They
  are smooth where ``sigma_min`` itself is not (where two singular values
  cross), and ``e_k`` comes from the traces ``p_i = tr(A^i)`` by Newton's
  identities ``k e_k = sum_{i=1}^k (-1)^(i-1) e_(k-i) p_i``.

The numerical measures (:func:`singularity_measure`) are the quantities
themselves (``w`` [m^r], ``sigma_min`` [m]), from an SVD, for reports and
tests.
"""

from __future__ import annotations

import types
from dataclasses import dataclass
from typing import Callable, Mapping

import casadi as ca
import numpy as np

__all__ = [
    "SINGULARITY_MEASURES",
    "SingularityMeasure",
    "elementary_symmetric_casadi",
    "gram_matrix",
    "position_jacobians",
    "singularity_measure",
]


def gram_matrix(J):
    """``J J^T`` if ``J`` has no more rows than columns, else ``J^T J`` (CasADi or numpy, last two axes)."""
    rows, cols = J.shape[-2], J.shape[-1]
    if isinstance(J, np.ndarray):
        Jt = np.swapaxes(J, -1, -2)
        return J @ Jt if rows <= cols else Jt @ J
    return ca.mtimes(J, J.T) if rows <= cols else ca.mtimes(J.T, J)


def elementary_symmetric_casadi(A) -> list:
    """``[e_1(A), ..., e_r(A)]`` of a symmetric ``(r, r)`` CasADi matrix (Newton's identities).

    ``e_k`` is the k-th elementary symmetric polynomial of the eigenvalues
    (``e_1 = tr A``, ``e_r = det A``), from ``k e_k = sum_{i=1}^k (-1)^(i-1)
    e_(k-i) p_i`` with ``p_i = tr(A^i)`` and ``e_0 = 1``.
    """
    r = A.shape[0]
    power, traces = ca.DM.eye(r), []
    for _ in range(r):
        power = ca.mtimes(power, A)
        traces.append(ca.trace(power))
    e = [1.0]
    for k in range(1, r + 1):
        e.append(sum((-1) ** (i - 1) * e[k - i] * traces[i - 1] for i in range(1, k + 1)) / k)
    return e[1:]


@dataclass(frozen=True)
class SingularityMeasure:
    """One kind of singularity margin: its constraint rows and its numerical value.

    Attributes:
        rows: ``(G, margin) -> (rows, lower bounds, row labels)``: the smooth
            rows (CasADi) of the Gram matrix ``G`` and their lower bounds
            (the upper bounds are infinite).
        value: ``(..., m, n) J -> (...)`` the measure itself (numpy).
    """

    rows: Callable
    value: Callable[[np.ndarray], np.ndarray]


def _manipulability_rows(G, margin: float):
    """``det(G) >= margin^2``: Yoshikawa's ``w^2`` (the determinant is the last elementary symmetric polynomial)."""
    return [elementary_symmetric_casadi(G)[-1]], [margin**2], ["manipulability"]


def _min_singular_value_rows(G, margin: float):
    """``e_k(G - margin^2 I) >= 0``, k = 1 ... r: ``G - margin^2 I`` positive semi-definite."""
    r = G.shape[0]
    e = elementary_symmetric_casadi(G - margin**2 * ca.DM.eye(r))
    return e, [0.0] * r, [f"e{k + 1}" for k in range(r)]


def _manipulability(J: np.ndarray) -> np.ndarray:
    """``w = prod sigma_i`` = ``sqrt(det(G))`` [m^r]."""
    return np.prod(np.linalg.svd(J, compute_uv=False), axis=-1)


def _min_singular_value(J: np.ndarray) -> np.ndarray:
    """``sigma_min(J)`` over the ``min(m, n)`` singular values [m]."""
    return np.linalg.svd(J, compute_uv=False).min(axis=-1)


SINGULARITY_MEASURES: Mapping[str, SingularityMeasure] = types.MappingProxyType({
    "manipulability": SingularityMeasure(_manipulability_rows, _manipulability),
    "min_singular_value": SingularityMeasure(_min_singular_value_rows, _min_singular_value),
})
"""``constraints.singularity.kind`` -> its :class:`SingularityMeasure`."""


def singularity_measure(kind: str, J: np.ndarray) -> np.ndarray:
    """The measure ``kind`` of every Jacobian in ``J`` (..., m, n): ``w`` [m^r] or ``sigma_min`` [m]."""
    return SINGULARITY_MEASURES[kind].value(np.asarray(J, dtype=float))


def position_jacobians(frames: np.ndarray, screws: np.ndarray, point: np.ndarray) -> np.ndarray:
    """(T, 3, n) Jacobian of a point on the last link w.r.t. the joint angles, base frame [m/rad].

    Column i is ``v_i + w_i x p`` with ``(v_i, w_i) = Ad_{T_{0,i}} A_i`` the
    joint's current screw (eq. A.1.2; ``exp([A_i] q_i)`` leaves ``A_i``
    unchanged, so ``Ad_{T_{0,i}} A_i = Ad_{T_{0,i-1}} A_i``) and ``p`` the
    point's current position.

    Args:
        frames: (T, n, 4, 4) link poses from :func:`~codesign_nlp.dynamics.chain.chain_frames`.
        screws: (n, 6) joint screws (v, w) at q = 0, base frame.
        point: (T, 3) the point's positions [m].
    """
    R, t = frames[..., :3, :3], frames[..., :3, 3]  # (T, n, 3, 3), (T, n, 3)
    w = np.einsum("tnij,nj->tni", R, screws[:, 3:])
    v = np.einsum("tnij,nj->tni", R, screws[:, :3]) + np.cross(t, w)
    return np.swapaxes(v + np.cross(w, point[:, None, :]), 1, 2)
