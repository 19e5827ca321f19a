"""Exact second derivatives of a chain's per-point dynamics, by CasADi, on all points at once.

Both the trunk equation's curvature (:mod:`codesign_nlp.nlp.trunk_curvature`)
and the effort's residual curvature (:mod:`codesign_nlp.nlp.effort_curvature`)
are sums over a chain's effort points ``t_j`` of a weighted output of
Algorithm 1 (:func:`~codesign_nlp.dynamics.symbolic.chain_inverse_dynamics_symbolic`)::

    phi(x) = sum_j lam_j^T F(z_j),    z_j = (xi_l, q_j, dq_j, ddq_j, f_j)

with ``xi_l`` the free design variables the chain depends on, its motion
and foot force at ``t_j``, and ``F`` the joint torques ``tau`` (n,) or the
base wrench ``F_0`` (6,). Its Hessian is, exactly, ``sum_j L_j^T H_j L_j``:
``H_j`` the Hessian in ``z`` of ``lam_j^T F`` (the design frames ``T_k =
exp(eta_k) T_k0``, ``eta = B (xi - xi0)`` (eq. 3.2.7), the design rule's
inertias and the foot force's tip wrench written in CasADi), differentiated
twice by CasADi and run on all points at once
(:class:`~codesign_nlp.nlp.batched_sx.BatchedSX`); ``L_j = dz_j/dx`` the
B-spline basis of the point's window (eq. 3.2.12) and the identity on xi and
on the point's force variables. Design variables with equal bounds are left
out of ``z`` (Ipopt treats them as parameters). Force-force blocks are zero
(the outputs are linear in the force) and are not stored. The products with
``L_j`` are one fixed sparse matrix applied to all ``H_j`` at once
(:mod:`codesign_nlp.nlp.point_lift`: every column of ``L_j`` has at most three nonzeros).

:class:`ChainCurvature` is that sum for one chain and one output; the
callers give the weights ``lam_j``.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import scipy.sparse as sp

from codesign_nlp.dynamics.symbolic import chain_inverse_dynamics_symbolic, chain_screws_casadi, tip_wrench_casadi
from codesign_nlp.model.symbolic_design_rules import link_inertia_casadi
from codesign_nlp.model.symbolic_spatial import design_frames_casadi
from codesign_nlp.nlp.base import ChainTranscription
from codesign_nlp.nlp.batched_sx import BatchedSX
from codesign_nlp.nlp.point_lift import column_nonzeros, lift_entries

__all__ = [
    "CHAIN_OUTPUTS",
    "ChainCurvature",
    "chain_dynamics_casadi",
    "free_dependencies",
]

CHAIN_OUTPUTS = {"torques": 0, "base_wrench": 1}
"""Output name -> its index in :func:`chain_dynamics_casadi`'s ``(tau, F_0)``."""


def chain_dynamics_casadi(parametrization, design0, rule, chain: ChainTranscription, xi, q, dq, ddq, force,
                          base_acceleration, base_velocity, base_rotation):
    """``(tau, F_0)`` of one chain at one point, symbolic: joint torques [N m] and the base wrench (trunk frame).

    The chain's screws ``A_i = (p_i x z_i, z_i)`` and inertias from the
    design frames at xi, the tip wrench ``(f_n, p_ee x f_n)``, ``f_n = R_n^T
    R_b^T f`` of a world foot force (:mod:`codesign_nlp.nlp.contacts`, eq. 1)
    where the chain touches the ground (zero otherwise).
    """
    frames = design_frames_casadi(parametrization, design0, xi)
    n = chain.n_joints
    screws = chain_screws_casadi(frames, chain.chain)
    inertias = ca.vertcat(*(link_inertia_casadi(rule, design0, frames, joint) for joint in chain.chain))
    tip = ca.SX.zeros(6)
    if chain.has_contact:
        tip = tip_wrench_casadi(screws, q, frames[chain.end_effector][0:3, 3], force, base_rotation)
    return chain_inverse_dynamics_symbolic(
        screws, inertias, q, dq, ddq, base_acceleration, base_velocity, tip, ca.DM.zeros(6 * n)
    )


def free_dependencies(expression, xi, free: np.ndarray) -> np.ndarray:
    """Indices of the free design variables the expression depends on (its SX Jacobian's sparsity)."""
    used = np.asarray(ca.DM(ca.jacobian(expression, xi).sparsity(), 1)).sum(axis=0) > 0
    return np.flatnonzero(used & free)


class ChainCurvature:
    """Exact upper-triangle Hessian of ``sum_j lam_j^T F(z_j)`` for one chain and one output.

    Args:
        chain: The chain; its points are its effort points (the samples for
            a legged chain, whose stance samples carry the force variables).
        output: ``"torques"`` (``lam_j`` (n,)) or ``"base_wrench"`` (``lam_j`` (6,)).
        parametrization, design0, rule: The NLP's design parametrization,
            initial design and design rule.
        n_design: Size of xi (the frame design variables).
        n_variables: Size of x.
        window: ``(start, p1)`` of the chain's effort-point basis windows
            (:func:`~codesign_nlp.nlp.tracking.basis_window`).

    Attributes:
        rows, cols: (K,) variable indices (row <= col) of the values
            :meth:`values` returns, in that order.
    """

    def __init__(self, chain: ChainTranscription, output: str, parametrization, design0, rule, n_design: int,
                 n_variables: int, window: tuple[np.ndarray, int]):
        self.chain = chain
        self.n_design = n_design
        start, p1 = window
        N = chain.n_effort_points
        free = np.asarray(parametrization.lower) < np.asarray(parametrization.upper)
        n = chain.n_joints
        xi = ca.SX.sym("xi", n_design)
        q, dq, ddq = (ca.SX.sym(name, n) for name in ("q", "dq", "ddq"))
        f, a0, V = ca.SX.sym("f", 3), ca.SX.sym("a0", 6), ca.SX.sym("V", 6)
        Rb = ca.SX.sym("Rb", 3, 3)
        F = chain_dynamics_casadi(parametrization, design0, rule, chain, xi, q, dq, ddq, f, a0, V, Rb)[
            CHAIN_OUTPUTS[output]]
        lam = ca.SX.sym("lam", F.shape[0])
        weighted = ca.dot(lam, F)
        depends = free_dependencies(weighted, xi, free)
        m = depends.size
        z = ca.vertcat(*[xi[int(k)] for k in depends], q, dq, ddq, *([f] if chain.has_contact else []))
        H = ca.densify(ca.hessian(weighted, z)[0])
        function = ca.Function(f"{output}_hessian_{chain.name}", [xi, q, dq, ddq, f, a0, V, Rb, lam], [H])
        self._hessian = BatchedSX(function, N, [True] + [False] * 8)
        n_force = 3 if chain.has_contact else 0
        nz, K = m + 3 * n + n_force, m + p1 * n + n_force
        m_idx = start[:, None] + np.arange(p1)[None, :]  # (N, p1)
        basis = [chain.effort_point_basis[d][np.arange(N)[:, None], m_idx] for d in range(3)]
        L = np.zeros((N, nz, K))
        L[:, np.arange(m), np.arange(m)] = 1.0
        X = np.full((N, K), -1, dtype=np.int64)
        X[:, :m] = depends
        for s in range(p1):
            for i in range(n):
                for d in range(3):
                    L[:, m + d * n + i, m + s * n + i] = basis[d][:, s]
                X[:, m + s * n + i] = chain.offset + m_idx[:, s] * n + i
        if chain.has_contact:
            stance = chain.stance_samples
            for a in range(3):
                L[stance, m + 3 * n + a, m + p1 * n + a] = 1.0
                X[stance, m + p1 * n + a] = chain.force_offset + 3 * np.arange(stance.size) + a
        r = np.broadcast_to(X[:, :, None], (N, K, K))
        c = np.broadcast_to(X[:, None, :], (N, K, K))
        is_force = np.zeros(K, dtype=bool)
        is_force[m + p1 * n :] = True
        both_force = is_force[:, None] & is_force[None, :]
        mask = (r >= 0) & (c >= 0) & (r <= c) & ~both_force[None]
        self.rows, self.cols = r[mask], c[mask]
        rows, weights = column_nonzeros(L)
        entry, source, weight = lift_entries(rows, weights, *np.nonzero(mask), nz)
        self._lift = sp.csr_matrix((weight, (entry, source)), shape=(self.rows.size, N * nz * nz))  # H -> values

    def values(self, x: np.ndarray, force: np.ndarray, base_acceleration: np.ndarray, base_velocity: np.ndarray,
               base_rotation: np.ndarray, lam: np.ndarray) -> np.ndarray:
        """Values at (:attr:`rows`, :attr:`cols`) of the upper triangle of ``d2/dx2 sum_j lam_j^T F(z_j)``.

        Args:
            x: The point.
            force: (N, 3) the chain's world foot force at its points (zero in swing) [N].
            base_acceleration, base_velocity: (N, 6) the base's ``a_0`` and body twist.
            base_rotation: (N, 9) ``R_b`` column-major.
            lam: (N, len(F)) the weights.
        """
        chain = self.chain
        c = x[chain.offset : chain.offset + chain.n_variables].reshape(chain.n_control, chain.n_joints)
        motion = [chain.effort_point_basis[d] @ c for d in range(3)]
        H = self._hessian(x[: self.n_design], *motion, force, base_acceleration, base_velocity, base_rotation,
                          lam)[0]  # (N, nz, nz), symmetric
        return self._lift @ H.ravel()
