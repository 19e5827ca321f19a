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

import os
from concurrent.futures import ThreadPoolExecutor
from typing import Sequence

import casadi as ca
import numpy as np

from codesign_nlp.model.symbolic_design_rules import base_inertia_casadi
from codesign_nlp.model.symbolic_spatial import design_frames_casadi
from codesign_nlp.nlp.base import ChainTranscription
from codesign_nlp.nlp.chain_curvature import ChainCurvature, chain_dynamics_casadi, free_dependencies
from codesign_nlp.nlp.trunk import TrunkEquation

__all__ = [
    "TrunkCurvature",
    "base_wrench_casadi",
]


def base_wrench_casadi(parametrization, design0, rule, chain: ChainTranscription, xi, q, dq, ddq, force,
                       base_acceleration, base_velocity, base_rotation):
    """``F_0``, the wrench the trunk exerts on the chain's first link (trunk frame), symbolic
    (:func:`~codesign_nlp.nlp.chain_curvature.chain_dynamics_casadi`)."""
    return chain_dynamics_casadi(parametrization, design0, rule, chain, xi, q, dq, ddq, force, base_acceleration,
                                 base_velocity, base_rotation)[1]


class TrunkCurvature:
    """Exact upper-triangle Hessian of ``lam_h^T h`` for one trunk equation.

    The chains' Hessians are evaluated side by side on a thread pool of one
    thread a core (at most one a chain): the SX interpreter releases the GIL
    (:class:`~codesign_nlp.nlp.batched_sx.BatchedSX`), and each chain has its
    own work buffers. Measured on laikago_quasistatic_free.toml at load 0.6
    on 2 cores: 24.5 ms a Hessian against 43.9 ms one chain after the other,
    the same values to the last bit.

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
        self._chains = [
            ChainCurvature(chain, "base_wrench", parametrization, design0, rule, n_design, n_variables, window)
            for chain, window in zip(trunk.chains, windows)
        ]
        # the chains' Hessians run side by side (the SX interpreter releases the GIL): one thread a core
        self._pool = ThreadPoolExecutor(max_workers=max(1, min(len(self._chains), os.cpu_count() or 1)))
        rows = [chain.rows for chain in self._chains]
        cols = [chain.cols for chain in self._chains]
        phi_b = base_inertia_casadi(rule, design0, design_frames_casadi(parametrization, design0, xi))
        w = ca.SX.sym("w", 10)
        base_depends = free_dependencies(phi_b, xi, free)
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
        values = list(self._pool.map(lambda c, f: c.values(x, f, a0, V, Rb, lam), self._chains, forces))
        w = np.einsum("tab,ta->b", self.trunk.regressor, lam)
        values.append(np.asarray(self._base_hessian(xi, w))[self._base_mask])
        return np.bincount(self._inverse, weights=np.concatenate(values), minlength=self.keys.size)
