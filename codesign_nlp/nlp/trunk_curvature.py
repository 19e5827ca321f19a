"""The exact curvature of the trunk equation (2): second derivatives by CasADi, evaluated in batches.

``lam_h^T h = sum_j lam_j^T (Y_j phi_b(xi) + sum_chains F_0,l(z_l,j))``
(:mod:`codesign_nlp.nlp.trunk`, eq. A.3.16), with ``z_l,j = (xi_l, q_j, dq_j,
ddq_j, f_j)`` the design variables chain l depends on and its motion and
foot force at sample j. Its Hessian is, exactly,

* per chain and sample, ``L_j^T H_j L_j``: ``H_j`` the Hessian in ``z`` of
  ``lam_j^T F_0,l`` (Algorithm 1 with the design frames ``T_k = exp(eta_k)
  T_k0``, ``eta = B (xi - xi0)`` (eq. 3.2.7), the design rule's inertias and
  the foot force's tip wrench, written in CasADi:
  :func:`~codesign_nlp.dynamics.symbolic.chain_inverse_dynamics_symbolic`,
  :mod:`~codesign_nlp.model.symbolic_design_rules`), differentiated twice by
  CasADi and run on all samples at once (:class:`~codesign_nlp.nlp.batched_sx.BatchedSX`);
  ``L_j = dz_j/dx`` the B-spline basis of the sample's window (eq. 3.2.12)
  and the identity on xi and on the sample's force variables;
* the Hessian in xi of ``w^T phi_b(xi)``, ``w = sum_j Y_j^T lam_j``.

Design variables with equal bounds are left out of ``z`` (Ipopt treats them
as parameters). Measured on laikago_quasistatic_free.toml (4 legs, 161
samples, 21 free design variables per leg): ~10^5 instructions a sample,
about 45 ms CPU for the whole Hessian, against ~0.75-1.0 s for the forward
differences of the analytic Jacobian it replaces.
"""

from __future__ import annotations

from typing import Sequence

import casadi as ca
import numpy as np

from codesign_nlp.dynamics.symbolic import chain_inverse_dynamics_symbolic, chain_screws_casadi, tip_wrench_casadi
from codesign_nlp.model.symbolic_design_rules import base_inertia_casadi, link_inertia_casadi
from codesign_nlp.model.symbolic_spatial import design_frames_casadi
from codesign_nlp.nlp.base import ChainTranscription
from codesign_nlp.nlp.batched_sx import BatchedSX
from codesign_nlp.nlp.trunk import TrunkEquation

__all__ = [
    "TrunkCurvature",
    "base_wrench_casadi",
]


def base_wrench_casadi(parametrization, design0, rule, chain: ChainTranscription, xi, q, dq, ddq, force,
                       base_acceleration, base_velocity, base_rotation):
    """``F_0``, the wrench the trunk exerts on the chain's first link (trunk frame), symbolic.

    The chain's screws ``A_i = (p_i x z_i, z_i)`` and inertias from the
    design frames at xi, the tip wrench ``(f_n, p_ee x f_n)``, ``f_n = R_n^T
    R_b^T f`` of a world foot force (:mod:`codesign_nlp.nlp.contacts`, eq. 1)
    where the chain touches the ground.
    """
    frames = design_frames_casadi(parametrization, design0, xi)
    n = chain.n_joints
    screws = chain_screws_casadi(frames, chain.chain)
    inertias = ca.vertcat(*(link_inertia_casadi(rule, design0, frames, joint) for joint in chain.chain))
    tip = ca.SX.zeros(6)
    if chain.has_contact:
        tip = tip_wrench_casadi(screws, q, frames[chain.end_effector][0:3, 3], force, base_rotation)
    _, wrench = chain_inverse_dynamics_symbolic(
        screws, inertias, q, dq, ddq, base_acceleration, base_velocity, tip, ca.DM.zeros(6 * n)
    )
    return wrench


def _free_dependencies(expression, xi, free: np.ndarray) -> np.ndarray:
    """Indices of the free design variables the expression depends on (its SX Jacobian's sparsity)."""
    used = np.asarray(ca.DM(ca.jacobian(expression, xi).sparsity(), 1)).sum(axis=0) > 0
    return np.flatnonzero(used & free)


class TrunkCurvature:
    """Exact upper-triangle Hessian of ``lam_h^T h`` for one trunk equation.

    Args:
        trunk: The :class:`~codesign_nlp.nlp.trunk.TrunkEquation`.
        parametrization, design0, rule: The NLP's design parametrization,
            initial design and design rule.
        n_design, n_variables: Sizes of xi and x.
        windows: Per chain of the trunk equation, ``(start, p1)`` of its
            samples' basis windows (:func:`~codesign_nlp.nlp.tracking.basis_window`).

    Attributes:
        keys: The column-major upper-triangle keys ``col * n + row`` it fills.
    """

    def __init__(self, trunk: TrunkEquation, parametrization, design0, rule, n_design: int, n_variables: int,
                 windows: Sequence[tuple[np.ndarray, int]]):
        self.trunk = trunk
        self.n_variables = n_variables
        self.n_design = n_design
        N = trunk.n_samples
        free = np.asarray(parametrization.lower) < np.asarray(parametrization.upper)
        xi = ca.SX.sym("xi", n_design)
        self._chains = []
        rows, cols, keep = [], [], []
        for chain, (start, p1) in zip(trunk.chains, windows):
            n = chain.n_joints
            q, dq, ddq = (ca.SX.sym(name, n) for name in ("q", "dq", "ddq"))
            f, a0, V, lam = ca.SX.sym("f", 3), ca.SX.sym("a0", 6), ca.SX.sym("V", 6), ca.SX.sym("lam", 6)
            Rb = ca.SX.sym("Rb", 3, 3)
            weighted = ca.dot(lam, base_wrench_casadi(parametrization, design0, rule, chain, xi, q, dq, ddq, f,
                                                      a0, V, Rb))
            depends = _free_dependencies(weighted, xi, free)
            m = depends.size
            z = ca.vertcat(*[xi[int(k)] for k in depends], q, dq, ddq, *([f] if chain.has_contact else []))
            H = ca.densify(ca.hessian(weighted, z)[0])
            function = ca.Function(f"base_wrench_hessian_{chain.name}", [xi, q, dq, ddq, f, a0, V, Rb, lam], [H])
            hessian = BatchedSX(function, N, [True] + [False] * 8)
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
            self._chains.append((chain, hessian, L, mask))
            rows.append(r[mask])
            cols.append(c[mask])
        phi_b = base_inertia_casadi(rule, design0, design_frames_casadi(parametrization, design0, xi))
        w = ca.SX.sym("w", 10)
        base_depends = _free_dependencies(phi_b, xi, free)
        Hb = ca.densify(ca.hessian(ca.dot(w, phi_b), ca.vertcat(*[xi[int(k)] for k in base_depends]))[0])
        self._base_hessian = ca.Function("base_inertia_hessian", [xi, w], [Hb])
        rb = np.broadcast_to(base_depends[:, None], Hb.shape)
        cb = np.broadcast_to(base_depends[None, :], Hb.shape)
        self._base_mask = rb <= cb
        rows.append(rb[self._base_mask])
        cols.append(cb[self._base_mask])
        keys = np.concatenate(cols) * n_variables + np.concatenate(rows)
        self.keys, self._inverse = np.unique(keys, return_inverse=True)

    def hessian_values(self, x: np.ndarray, forces: Sequence[np.ndarray], lam_h: np.ndarray) -> np.ndarray:
        """Values at :attr:`keys` of the upper triangle of ``d2/dx2 lam_h^T h``.

        Args:
            x: The point.
            forces: Per chain of the trunk equation, (N, 3) its world foot
                forces at the samples (zero in swing) [N].
            lam_h: (6N,) multipliers of (2).
        """
        scenario = self.trunk.scenario
        N = self.trunk.n_samples
        lam = lam_h.reshape(N, 6)
        xi = x[: self.n_design]
        Rb = np.broadcast_to(np.eye(3), (N, 3, 3)) if scenario.base_rotation is None else scenario.base_rotation
        Rb = np.swapaxes(Rb, -1, -2).reshape(N, 9)  # column-major
        a0 = np.broadcast_to(scenario.base_acceleration, (N, 6))
        V = np.broadcast_to(scenario.base_velocity, (N, 6))
        values = []
        for (chain, hessian, L, mask), f in zip(self._chains, forces):
            c = x[chain.offset : chain.offset + chain.n_variables].reshape(chain.n_control, chain.n_joints)
            motion = [chain.effort_point_basis[d] @ c for d in range(3)]
            H = hessian(xi, *motion, f, a0, V, Rb, lam)[0]  # (N, nz, nz), symmetric
            values.append(np.einsum("jzk,jzw,jwl->jkl", L, H, L, optimize=True)[mask])
        w = np.einsum("tab,ta->b", self.trunk.regressor, lam)
        values.append(np.asarray(self._base_hessian(xi, w))[self._base_mask])
        return np.bincount(self._inverse, weights=np.concatenate(values), minlength=self.keys.size)
