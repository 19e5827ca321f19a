"""Kinematic constraint rows: tracking bands and joint limits, with their curvature.

Rows, per chain in chain order (sample-major, axis-minor; then joint-major):

* tracking: ``|p_a(t_j) - p_ref,a(t_j)| <= tolerance`` on the tracked axes a,
  both in the base frame (eq. 3.3.21), with ``p`` the end-effector position
  through the design frames (eq. A.3.11), at the samples and then at the
  chain's band points between them (``tracking.check_step``;
  :attr:`ChainTranscription.band_basis
  <codesign_nlp.nlp.base.ChainTranscription.band_basis>`);
* orientation (``[tasks.orientation]``), one row per point after its
  position rows: ``(3 - trace(R_ref(t)^T R)) / 2 = 1 - cos(theta) <= 1 -
  cos(tolerance)``, ``R`` the end-effector's rotation in the base frame
  (its columns from the positions of three points of the tool frame) and
  ``R_ref(t)`` the target at that point: a constant of the per-point
  function for a fixed target, a parameter of it (one value per point) for
  an SE(3) path;
* joint limits: ``lo_i <= q_i(t_j) <= hi_i`` where a limit is finite.

The end-effector kinematics are one small CasADi SX function of ``(xi, q)``
per chain, mapped over the samples inside an MX graph, so the Jacobian and
the Hessian keep the per-sample structure. Curvature: with ``z_j = (xi,
q_j)`` and ``q_j = sum_m N_m(t_j) c_m`` (linear in x),
``d2/dx2 sum_a lam_ja p_a(z_j) = L_j^T H_j L_j`` where ``H_j`` is the small
SX Hessian in z and ``L_j = dz_j/dx`` (B-spline basis); the joint-limit rows
are linear.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import casadi as ca
import numpy as np
import scipy.sparse as sp

from codesign_nlp.model.symbolic_spatial import chain_point_casadi, design_frames_casadi
from codesign_nlp.nlp.base import ChainTranscription

__all__ = [
    "KinematicRows",
    "basis_window",
    "orientation_error_casadi",
]


def orientation_error_casadi(frames: dict, chain, end_effector: str, q, target):
    """``(3 - trace(R_ref^T R(q))) / 2 = 1 - cos(theta)``, symbolic (0 when the tool's rotation is ``R_ref``).

    ``R``'s column k is ``p_k - p`` with ``p_k`` the position of the point one
    metre along the tool frame's axis k (eq. A.3.11 applied to three points).

    Args:
        frames, chain, end_effector, q: As for ``chain_point_casadi``.
        target: ``R_ref``: a (3, 3) array, or a 3x3 CasADi symbol (a
            parameter: the target of the point the function is evaluated at).
    """
    target = ca.DM(target) if isinstance(target, np.ndarray) else target
    origin = chain_point_casadi(frames, chain, end_effector, q)
    trace = 0.0
    for k in range(3):
        offset = np.eye(4)
        offset[k, 3] = 1.0
        shifted = dict(frames)
        shifted["__axis__"] = frames[end_effector] @ ca.DM(offset)
        column = chain_point_casadi(shifted, chain, "__axis__", q) - origin
        trace = trace + ca.dot(target[:, k], column)
    return (3.0 - trace) / 2.0


def basis_window(basis: np.ndarray, n_control: int) -> tuple[np.ndarray, int]:
    """First control point of every sample's B-spline window (N,) and the window size p1.

    Sample j depends on the control points ``start_j ... start_j + p1 - 1``
    only (``p1 = degree + 1``; eq. 3.2.12).
    """
    support = np.abs(basis).sum(axis=0) > 0  # (N, n_control)
    p1 = int(support.sum(axis=1).max())
    start = np.array([np.flatnonzero(s)[0] for s in support])
    return np.minimum(start, n_control - p1), p1


@dataclass
class _ChainRows:
    """Where one chain's rows and Hessian blocks are."""

    tracking_row: int
    hessian: ca.Function
    lift: np.ndarray  # (P, nd + n, K) L_j
    columns: np.ndarray  # (P, K) x index of each local coordinate
    value_basis: np.ndarray  # (P, n_control) basis at the tracking points (samples, then band points)
    n_outputs: int  # rows per point: tracked axes (+ 1 orientation row)
    parameters: list  # [] or [(9, P) R_ref per point, column-major]


class KinematicRows:
    """The tracking and joint-limit rows of every chain (CasADi) and their exact Hessian.

    Args:
        chains: The NLP's chains.
        parametrization: The design parametrization (symbolic frames).
        design0: The initial design.
        n_design, n_variables: Sizes of xi and x.
        x: The MX symbol of x the rows are built on.
    """

    def __init__(self, chains: Sequence[ChainTranscription], parametrization, design0, n_design: int,
                 n_variables: int, x: ca.MX):
        self.n_variables = n_variables
        self.n_design = n_design
        xi_s = ca.SX.sym("xi", n_design)
        frames = design_frames_casadi(parametrization, design0, xi_s)
        g, lower, upper, names = [], [], [], []
        self._chains: list[_ChainRows] = []
        row = 0
        for chain in chains:
            value_basis, reference = chain.basis[0], chain.reference
            labels = [f"tracking[{j}]" for j in range(len(chain.times))]
            if chain.band_basis is not None:
                value_basis = np.vstack([value_basis, chain.band_basis])
                reference = np.vstack([reference, chain.band_reference])
                labels += [f"tracking_between[{k}]" for k in range(chain.band_basis.shape[0])]
            start, p1 = basis_window(value_basis[None], chain.n_control)
            N, P, n = len(chain.times), value_basis.shape[0], chain.n_joints
            axes = list(chain.axes)
            q_s = ca.SX.sym("q", n)
            point = chain_point_casadi(frames, chain.chain, chain.end_effector, q_s)[axes]
            n_out = len(axes)
            row_lower = [-(1.0 - chain.band_margin) * chain.tolerance] * n_out
            row_upper = [(1.0 - chain.band_margin) * chain.tolerance] * n_out
            symbols, parameters = [xi_s, q_s], []
            if chain.orientation is not None:
                targets_R = np.asarray(chain.orientation, dtype=float)
                if chain.band_basis is not None:
                    targets_R = np.concatenate([targets_R, chain.band_orientation])
                if np.all(targets_R == targets_R[0]):  # a fixed target: a constant of the function
                    target = targets_R[0]
                else:  # a path: R_ref of every point is a parameter
                    target = ca.SX.sym("R_ref", 3, 3)
                    symbols.append(ca.reshape(target, 9, 1))
                    parameters.append(targets_R.transpose(0, 2, 1).reshape(P, 9).T)
                point = ca.vertcat(
                    point, orientation_error_casadi(frames, chain.chain, chain.end_effector, q_s, target)
                )
                n_out += 1
                row_lower.append(-1.0)  # 1 - cos(theta) >= 0 anyway
                row_upper.append(1.0 - np.cos((1.0 - chain.band_margin) * chain.orientation_tolerance))
            end_effector = ca.Function(f"end_effector_{chain.name}", symbols, [point])
            c = ca.reshape(x[chain.offset : chain.offset + chain.n_variables], n, chain.n_control)
            Q_all = ca.mtimes(c, ca.DM(sp.csc_matrix(value_basis.T)))  # (n, P) joint angles at the points
            Q = Q_all[:, :N]  # at the samples
            positions = end_effector.map(P)(x[:n_design], Q_all, *map(ca.DM, parameters))  # (n_out, P)
            targets = reference[:, axes].T
            if chain.orientation is not None:
                targets = np.vstack([targets, np.zeros((1, P))])
            g.append(ca.reshape(positions - ca.DM(targets), n_out * P, 1))  # point-major
            lower.append(np.tile(row_lower, P))
            upper.append(np.tile(row_upper, P))
            outputs = ["xyz"[a] for a in axes] + (["orientation"] if chain.orientation is not None else [])
            names += [f"{chain.name}.{label}.{o}" for label in labels for o in outputs]
            self._chains.append(
                self._hessian_blocks(chain, value_basis, start, p1, symbols, end_effector, row, n_out, parameters)
            )
            row += n_out * P
            if chain.joint_limits is not None:
                for i, (lo, hi) in enumerate(chain.joint_limits):
                    if np.isfinite(lo) or np.isfinite(hi):
                        g.append(Q[i, :].T)
                        lower.append(np.full(N, lo))
                        upper.append(np.full(N, hi))
                        names += [f"{chain.name}.joint_limit[{j}].{chain.chain[i]}" for j in range(N)]
                        row += N
        self.expression = ca.vertcat(*g) if g else ca.MX(0, 1)
        self.n_rows = row
        self.lower = np.concatenate(lower) if lower else np.zeros(0)
        self.upper = np.concatenate(upper) if upper else np.zeros(0)
        self.names = names
        self._scatter()

    def _hessian_blocks(self, chain, value_basis, start, p1, symbols, end_effector, row, n_out,
                        parameters) -> _ChainRows:
        """Per-point Hessian function of the chain's tracking rows and its lift to x."""
        N, n, nd = value_basis.shape[0], chain.n_joints, self.n_design
        xi_s, q_s, *parameter_symbols = symbols
        lam = ca.SX.sym("lam", n_out)
        z = ca.vertcat(xi_s, q_s)
        H = ca.densify(ca.hessian(ca.dot(lam, end_effector(*symbols)), z)[0])
        hessian = ca.Function(f"end_effector_hessian_{chain.name}", [xi_s, q_s, lam, *parameter_symbols], [H]).map(N)
        m_idx = start[:, None] + np.arange(p1)[None, :]
        K = nd + p1 * n
        L = np.zeros((N, nd + n, K))
        L[:, np.arange(nd), np.arange(nd)] = 1.0
        X = np.empty((N, K), dtype=np.int64)
        X[:, :nd] = np.arange(nd)
        B = value_basis[np.arange(N)[:, None], m_idx]  # (N, p1)
        for s in range(p1):
            for i in range(n):
                L[:, nd + i, nd + s * n + i] = B[:, s]
                X[:, nd + s * n + i] = chain.offset + m_idx[:, s] * n + i
        return _ChainRows(row, hessian, L, X, value_basis, n_out, parameters)

    def _scatter(self) -> None:
        """Fixed scatter of the per-sample blocks into the upper triangle (column-major keys)."""
        n_var = self.n_variables
        rows, cols = [], []
        for block in self._chains:
            N, K = block.columns.shape
            rows.append(np.broadcast_to(block.columns[:, :, None], (N, K, K)).ravel())
            cols.append(np.broadcast_to(block.columns[:, None, :], (N, K, K)).ravel())
        rows = np.concatenate(rows) if rows else np.zeros(0, np.int64)
        cols = np.concatenate(cols) if cols else np.zeros(0, np.int64)
        self._upper = rows <= cols
        keys = cols[self._upper] * n_var + rows[self._upper]
        self.keys, self._inverse = np.unique(keys, return_inverse=True)

    def hessian_values(self, chains: Sequence[ChainTranscription], x: np.ndarray, lam: np.ndarray,
                       convex: bool = False) -> np.ndarray:
        """Values at :attr:`keys` of the upper triangle of ``d2/dx2 lam^T g_kin``.

        Args:
            chains: The NLP's chains (as given to the constructor).
            x: The point.
            lam: Multipliers of these rows (the first :attr:`n_rows` of the NLP's).
            convex: Replace every per-sample Hessian ``H_j`` (in ``z_j = (xi,
                q_j)``) by its positive part ``V max(w, 0) V^T`` before the
                scatter, so that the sum is positive semi-definite.
        """
        blocks = []
        for chain, block in zip(chains, self._chains):
            c = x[chain.offset : chain.offset + chain.n_variables].reshape(chain.n_control, chain.n_joints)
            q = block.value_basis @ c
            N, na = q.shape[0], block.n_outputs
            lam_axes = lam[block.tracking_row : block.tracking_row + na * N].reshape(N, na)
            H = np.asarray(block.hessian(x[: self.n_design], q.T, lam_axes.T, *block.parameters))  # (nz, nz N)
            nz = H.shape[0]
            H = H.reshape(nz, N, nz).transpose(1, 0, 2)  # (N, nz, nz)
            if convex:
                w, V = np.linalg.eigh(0.5 * (H + H.transpose(0, 2, 1)))
                H = (V * np.maximum(w, 0.0)[:, None, :]) @ V.transpose(0, 2, 1)
            L = block.lift
            blocks.append(np.einsum("jzk,jzw,jwl->jkl", L, H, L, optimize=True).ravel())
        if not blocks:
            return np.zeros(0)
        values = np.concatenate(blocks)[self._upper]
        return np.bincount(self._inverse, weights=values, minlength=self.keys.size)
