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
* singularity margin (``[constraints.singularity]``), after those rows of
  every point: ``det(G) >= mu^2`` or ``e_k(G - mu^2 I) >= 0`` with ``G`` the
  Gram matrix of ``J = dp_a/dq`` (:mod:`codesign_nlp.nlp.singularity`; ``J``
  by CasADi's exact differentiation of the same kinematics, so the rows'
  Jacobian and Hessian follow as for the tracking rows);
* joint limits: ``lo_i <= q_i(t_j) <= hi_i`` where a limit is finite.

The end-effector kinematics are one small CasADi SX function of ``(xi, q)``
per chain, mapped over the samples inside an MX graph (the reference
expression). The solver sees the rows through :meth:`KinematicRows.values` and
:meth:`KinematicRows.jacobian` instead: with ``z_j = (xi_c, q_j)``, ``xi_c``
the design variables the chain's kinematics depend on (structurally), and
``q_j = sum_m N_m(t_j) c_m`` (linear in x), ``dp(z_j)/dx = P_j L_j`` and
``d2/dx2 sum_a lam_ja p_a(z_j) = L_j^T H_j L_j`` where ``P_j``, ``H_j`` are the
small SX Jacobian and Hessian in z (run on all points at once,
:class:`~codesign_nlp.nlp.batched_sx.BatchedSX`) and ``L_j = dz_j/dx``
(B-spline basis); the joint-limit rows are linear.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import casadi as ca
import numpy as np
import scipy.sparse as sp

from codesign_nlp.model.symbolic_spatial import chain_point_casadi, design_frames_casadi
from codesign_nlp.nlp.base import ChainTranscription
from codesign_nlp.nlp.batched_sx import BatchedSX
from codesign_nlp.nlp.callbacks import FixedPattern
from codesign_nlp.nlp.point_lift import lift_entries
from codesign_nlp.nlp.singularity import SINGULARITY_MEASURES, gram_matrix

__all__ = [
    "KinematicRows",
    "basis_window",
    "orientation_error_casadi",
    "window_rows",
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
    start = np.argmax(support, axis=1)  # the first nonzero of every row (each sample has one)
    return np.minimum(start, n_control - p1), p1


def window_rows(basis: np.ndarray, start: np.ndarray, p1: int) -> sp.csr_matrix:
    """The rows of a basis stack as one CSR matrix, read from the samples' windows (:func:`basis_window`).

    Equals ``sp.csr_matrix(np.concatenate(list(basis)))`` (the same nonzeros
    and values, sorted indices), in O(D N p1) instead of O(D N n_control).

    Args:
        basis: (D, N, n_control) value (and derivative) bases at N points.
        start: (N,) first control point of every point's window.
        p1: Window size.

    Returns:
        (D N, n_control) matrix, rows of ``basis[0]`` first.
    """
    D, N, n_control = basis.shape
    columns = start[:, None] + np.arange(p1)  # (N, p1)
    values = np.take_along_axis(basis, np.broadcast_to(columns, (D, N, p1)), axis=2).reshape(D * N, p1)
    rows = sp.csr_matrix((values.ravel(), np.tile(columns, (D, 1)).ravel(), np.arange(0, D * N * p1 + 1, p1)),
                         shape=(D * N, n_control))
    rows.eliminate_zeros()
    return rows


@dataclass
class _ChainRows:
    """Where one chain's rows and Hessian blocks are."""

    tracking_row: int
    hessian: BatchedSX  # (xi, q (P, n), lam (P, n_out)) -> (P, nz, nz) H_j
    jacobian: BatchedSX  # (xi, q (P, n)) -> (P, nz, n_out) P_j^T
    values: BatchedSX  # (xi, q (P, n)) -> (P, 1, n_out) the rows' functions at every point
    targets: np.ndarray  # (P, n_out) what the values are compared with (reference positions, 0)
    lift_rows: np.ndarray  # (K,) the one z coordinate every column of L_j reads (the same for every j)
    lift_weights: np.ndarray  # (P, K) its weight: L_j[lift_rows[k], k] (1 for design, basis value for control)
    columns: np.ndarray  # (P, K) x index of each local coordinate
    value_basis: sp.csr_matrix  # (P, n_control) basis at the tracking points (samples, then band points), sparse
    n_outputs: int  # rows per point: tracked axes (+ 1 orientation row)
    limits: list  # (joint, (N, p1) basis values at the samples' windows) of the joints with limit rows
    parameters: list  # [] or [(P, 9) R_ref per point, column-major]: per-point inputs after q


class KinematicRows:
    """The tracking and joint-limit rows of every chain (CasADi) and their exact Hessian.

    Args:
        chains: The NLP's chains.
        parametrization: The design parametrization (symbolic frames).
        design0: The initial design.
        n_design, n_variables: Sizes of xi and x.
        x: The MX symbol of x the rows are built on.

    Attributes:
        margin_rows: (n_rows,) True at the singularity-margin rows.
    """

    def __init__(self, chains: Sequence[ChainTranscription], parametrization, design0, n_design: int,
                 n_variables: int, x: ca.MX):
        self.n_variables = n_variables
        self.n_design = n_design
        self._transcriptions = list(chains)
        xi_s = ca.SX.sym("xi", n_design)
        frames = design_frames_casadi(parametrization, design0, xi_s)
        g, lower, upper, names, margin_rows = [], [], [], [], []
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
            value_rows = window_rows(value_basis[None], start, p1)  # CSR (P, n_control)
            N, P, n = len(chain.times), value_basis.shape[0], chain.n_joints
            axes = list(chain.axes)
            q_s = ca.SX.sym("q", n)
            position = chain_point_casadi(frames, chain.chain, chain.end_effector, q_s)[axes]
            point = position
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
                    parameters.append(targets_R.transpose(0, 2, 1).reshape(P, 9))
                point = ca.vertcat(
                    point, orientation_error_casadi(frames, chain.chain, chain.end_effector, q_s, target)
                )
                n_out += 1
                row_lower.append(-1.0)  # 1 - cos(theta) >= 0 anyway
                row_upper.append(1.0 - np.cos((1.0 - chain.band_margin) * chain.orientation_tolerance))
            n_tracked, margin_labels = n_out, []
            if chain.singularity is not None:
                G = gram_matrix(ca.jacobian(position, q_s))
                rows, bounds, margin_labels = SINGULARITY_MEASURES[chain.singularity].rows(G, chain.singularity_margin)
                point = ca.vertcat(point, *rows)
                n_out += len(rows)
                row_lower += bounds
                row_upper += [np.inf] * len(rows)
            end_effector = ca.Function(f"end_effector_{chain.name}", symbols, [point])
            c = ca.reshape(x[chain.offset : chain.offset + chain.n_variables], n, chain.n_control)
            basis_T = ca.DM(ca.Sparsity(chain.n_control, P, value_rows.indptr.tolist(), value_rows.indices.tolist()),
                            value_rows.data)  # lists: CasADi reads NumPy index arrays an element at a time
            Q_all = ca.mtimes(c, basis_T)  # (n, P) joint angles at the points (basis_T: CSC of value_rows.T)
            Q = Q_all[:, :N]  # at the samples
            positions = end_effector.map(P)(x[:n_design], Q_all, *(ca.DM(p.T) for p in parameters))  # (n_out, P)
            targets = np.vstack([reference[:, axes].T, np.zeros((n_out - len(axes), P))])
            g.append(ca.reshape(positions - ca.DM(targets), n_out * P, 1))  # point-major
            lower.append(np.tile(row_lower, P))
            upper.append(np.tile(row_upper, P))
            outputs = ["xyz"[a] for a in axes] + (["orientation"] if chain.orientation is not None else [])
            for label in labels:
                names += [f"{chain.name}.{label}.{o}" for o in outputs]
                names += [f"{chain.name}.{label.replace('tracking', 'singularity', 1)}.{o}" for o in margin_labels]
            margin_rows.append(np.tile([False] * n_tracked + [True] * (n_out - n_tracked), P))
            limited = [] if chain.joint_limits is None else [
                i for i, (lo, hi) in enumerate(chain.joint_limits) if np.isfinite(lo) or np.isfinite(hi)
            ]
            self._chains.append(
                self._point_blocks(chain, value_basis, value_rows, start, p1, symbols, end_effector, row, n_out,
                                   limited, parameters, targets.T.copy())
            )
            row += n_out * P
            for i in limited:
                lo, hi = chain.joint_limits[i]
                g.append(Q[i, :].T)
                lower.append(np.full(N, lo))
                upper.append(np.full(N, hi))
                names += [f"{chain.name}.joint_limit[{j}].{chain.chain[i]}" for j in range(N)]
                margin_rows.append(np.zeros(N, dtype=bool))
                row += N
        self.expression = ca.vertcat(*g) if g else ca.MX(0, 1)
        self.values_function = ca.Function("kinematic_rows", [x], [self.expression])
        self.n_rows = row
        self.lower = np.concatenate(lower) if lower else np.zeros(0)
        self.upper = np.concatenate(upper) if upper else np.zeros(0)
        self.names = names
        self.margin_rows = np.concatenate(margin_rows) if margin_rows else np.zeros(0, dtype=bool)
        self._scatter()
        self._build_jacobian_pattern(chains)
        self._last_jacobian: tuple[np.ndarray, sp.csc_matrix] | None = None
        self._last_values: tuple[np.ndarray, np.ndarray] | None = None

    def _point_blocks(self, chain, value_basis, value_rows, start, p1, symbols, end_effector, row, n_out, limited,
                      parameters, targets) -> _ChainRows:
        """Per-point value, Jacobian and Hessian functions of the chain's tracking rows in ``z = (xi_c, q)`` and
        their lift to x; ``xi_c`` are the design variables the end-effector function depends on (its SX
        sparsity).

        ``L_j = dz_j/dx`` has one nonzero per column k (a design variable's 1, or
        the basis value ``N_s(t_j)`` of control point s of joint i, read by
        ``z = nd + i``), so ``(P_j L_j)[o, k] = w_jk P_j[o, r_k]`` and ``(L_j^T H_j
        L_j)[a, b] = w_ja w_jb H_j[r_a, r_b]`` with ``r = lift_rows``, ``w =
        lift_weights``: gathers, no products with ``L_j``."""
        P, n = value_basis.shape[0], chain.n_joints
        xi_s, q_s, *parameter_symbols = symbols
        lam = ca.SX.sym("lam", n_out)
        point = end_effector(*symbols)
        depends = np.flatnonzero(np.asarray(ca.DM(ca.jacobian(point, xi_s).sparsity(), 1)).sum(axis=0))
        xi_c = [xi_s[int(k)] for k in depends]
        nd = len(xi_c)
        z = ca.vertcat(*xi_c, q_s)
        H = ca.densify(ca.hessian(ca.dot(lam, point), z)[0])
        Jz = ca.densify(ca.jacobian(point, z))
        hessian = BatchedSX(
            ca.Function(f"end_effector_hessian_{chain.name}", [xi_s, q_s, lam, *parameter_symbols], [H]), P,
            [True, False, False] + [False] * len(parameter_symbols),
        )
        jacobian = BatchedSX(
            ca.Function(f"end_effector_jacobian_{chain.name}", [xi_s, q_s, *parameter_symbols], [Jz]), P,
            [True, False] + [False] * len(parameter_symbols),
        )
        values = BatchedSX(end_effector, P, [True, False] + [False] * len(parameter_symbols))
        m_idx = start[:, None] + np.arange(p1)[None, :]
        K = nd + p1 * n
        lift_rows = np.concatenate([np.arange(nd), nd + np.tile(np.arange(n), p1)]).astype(np.int64)
        X = np.empty((P, K), dtype=np.int64)
        X[:, :nd] = depends
        B = value_basis[np.arange(P)[:, None], m_idx]  # (P, p1)
        lift_weights = np.ones((P, K))
        lift_weights[:, nd:] = np.repeat(B, n, axis=1)  # column nd + s n + i: N_s(t_j)
        X[:, nd:] = chain.offset + (m_idx[:, :, None] * n + np.arange(n)[None, None, :]).reshape(P, p1 * n)
        N = len(chain.times)
        limits = [(i, B[:N]) for i in limited]
        return _ChainRows(row, hessian, jacobian, values, targets, lift_rows, lift_weights, X,
                          value_rows, n_out, limits, parameters)

    def _build_jacobian_pattern(self, chains: Sequence[ChainTranscription]) -> None:
        """The fixed pattern of ``dg_kin/dx``: per point its design and window columns, per limit row its window."""
        pattern = FixedPattern(self.n_rows, self.n_variables)
        for chain, block in zip(chains, self._chains):
            P, K = block.columns.shape
            rows = block.tracking_row + np.arange(P * block.n_outputs).reshape(P, block.n_outputs)
            pattern.add(rows[:, :, None], block.columns[:, None, :])
            row = block.tracking_row + P * block.n_outputs
            for i, B in block.limits:
                N, p1 = B.shape
                cols = block.columns[:N, K - p1 * chain.n_joints + i :: chain.n_joints]  # (N, p1) joint i's window
                pattern.add(row + np.arange(N)[:, None], cols)
                row += N
        pattern.finish()
        self.jacobian_pattern = pattern
        self.jacobian_sparsity = pattern.sparsity

    def values(self, x: np.ndarray) -> np.ndarray:
        """g_kin(x): the tracking errors [m] (and orientation rows), then the joint angles of the limit rows [rad].

        Run per chain on all points at once (:class:`~codesign_nlp.nlp.batched_sx.BatchedSX`); equal to the
        reference expression's :attr:`values_function` (tested). The last one is kept: Ipopt asks for g at
        a point and again with its Jacobian (planar_2r_three_tasks.toml: 211 requests at 79 points); the same
        array comes back (not to be modified).
        """
        x = np.asarray(x, dtype=float).ravel()
        if self._last_values is not None and np.array_equal(x, self._last_values[0]):
            return self._last_values[1]
        out = np.empty(self.n_rows)
        for chain, block in zip(self._transcriptions, self._chains):
            q = block.value_basis @ x[chain.offset : chain.offset + chain.n_variables].reshape(
                chain.n_control, chain.n_joints)
            P = q.shape[0]
            points = block.values(x[: self.n_design], q, *block.parameters)[0].reshape(P, block.n_outputs)
            row = block.tracking_row
            out[row : row + P * block.n_outputs] = (points - block.targets).ravel()
            row += P * block.n_outputs
            N = len(chain.times)
            for i, _ in block.limits:
                out[row : row + N] = q[:N, i]
                row += N
        self._last_values = (x.copy(), out)
        return out

    def jacobian(self, chains: Sequence[ChainTranscription], x: np.ndarray) -> sp.csc_matrix:
        """``dg_kin/dx`` (:attr:`jacobian_sparsity`): ``P_j L_j`` per point, the basis values per limit row.

        The last one is kept: Ipopt asks for the constraint Jacobian at a point twice (its equality and its
        inequality rows), and the same matrix comes back (not to be modified).
        """
        x = np.asarray(x, dtype=float).ravel()
        if self._last_jacobian is not None and np.array_equal(x, self._last_jacobian[0]):
            return self._last_jacobian[1]
        values = []
        for chain, block in zip(chains, self._chains):
            q = block.value_basis @ x[chain.offset : chain.offset + chain.n_variables].reshape(
                chain.n_control, chain.n_joints)
            Pt = block.jacobian(x[: self.n_design], q, *block.parameters)[0]  # (P, nz, n_out): P_j^T
            values.append(Pt[:, block.lift_rows, :].transpose(0, 2, 1) * block.lift_weights[:, None, :])  # P_j L_j
            values += [B for _, B in block.limits]
        jacobian = self.jacobian_pattern.matrix(values)
        self._last_jacobian = (x.copy(), jacobian)
        return jacobian

    def _scatter(self) -> None:
        """Fixed scatter of the per-point Hessians into the upper triangle (column-major keys).

        ``(L_j^T H_j L_j)[a, b] = w_ja w_jb H_j[r_a, r_b]`` (:meth:`_point_blocks`,
        :func:`~codesign_nlp.nlp.point_lift.lift_entries` with one nonzero a column), so the upper triangle
        of the sum over points is one fixed sparse matrix ``S`` (:attr:`keys` x every ``H_j`` entry)
        times the Hessians of all points, flattened; entries of one key are summed by ``S``.
        """
        n_var = self.n_variables
        keys, targets, sources, weights = [], [], [], []
        offset = n_entries = 0
        for block in self._chains:
            P, K = block.columns.shape
            nz = int(block.lift_rows.max()) + 1 if K else 0
            a, b = np.triu_indices(K)
            a, b = np.concatenate([a, b[a != b]]), np.concatenate([b, a[a != b]])  # every ordered pair
            rows, cols = block.columns[:, a], block.columns[:, b]  # (P, pairs)
            j, pair = np.nonzero(rows <= cols)
            keys.append(cols[j, pair] * n_var + rows[j, pair])
            # H_j[r_a, r_b] of the (P, nz, nz) batch in point j's column-major layout (BatchedSX): j, r_b, r_a
            entry, source, weight = lift_entries(np.broadcast_to(block.lift_rows[None, :, None], (P, K, 1)),
                                                 block.lift_weights[:, :, None], j, b[pair], a[pair], nz)
            targets.append(n_entries + entry)
            sources.append(offset + source)
            weights.append(weight)
            n_entries += j.size
            offset += P * nz * nz
        keys = np.concatenate(keys) if keys else np.zeros(0, np.int64)
        self.keys, inverse = np.unique(keys, return_inverse=True)
        self._hessian_scatter = sp.csr_matrix(
            (np.concatenate(weights) if weights else np.zeros(0),
             (inverse[np.concatenate(targets)] if targets else np.zeros(0, np.int64),
              np.concatenate(sources) if sources else np.zeros(0, np.int64))),
            shape=(self.keys.size, offset),
        )
        self._hessian_scatter.sum_duplicates()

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
            H = block.hessian(x[: self.n_design], q, lam_axes, *block.parameters)[0]  # H_j^T (column-major)
            if convex:
                w, V = np.linalg.eigh(0.5 * (H + H.transpose(0, 2, 1)))
                H = (V * np.maximum(w, 0.0)[:, None, :]) @ V.transpose(0, 2, 1)
            blocks.append(H.ravel())
        if not blocks:
            return np.zeros(0)
        return self._hessian_scatter @ np.concatenate(blocks)
