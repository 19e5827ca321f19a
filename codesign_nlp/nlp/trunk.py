"""The trunk's Newton-Euler equation of a floating-base scenario (appendix A.3.2).

Six rows per sample, in the trunk frame (eq. A.3.16)::

    h = G_b a_0 - ad(V_b)^T G_b V_b + sum_chains F_0,l = 0              (2)

where ``F_0,l`` is the wrench the trunk exerts on chain l's first link (the
base wrench of :func:`codesign_nlp.dynamics.chain.serial_chain_derivatives`),
so that the chain exerts ``-F_0,l`` on the trunk, and ``G_b a_0`` contains
the trunk's gravity wrench ``-G_b (R_b^T g, 0)``. ``G_b`` is the design
rule's base inertia (trunk + the motors on it). ``h`` equals the free-flyer
rows of ``pin.rnea`` of the whole robot with the foot forces as ``fext``.
Its derivative (eq. A.3.17, completed with the design rule and the foot
forces) comes from the recursive differential dynamics
(:meth:`codesign_nlp.nlp.robot.CodesignNLP.evaluate`).

This module holds what is particular to (2): the trunk's own terms and their
regressor, the sparsity of ``dh/dx`` and the least-torque initial forces that
satisfy (2). Its exact curvature (the ``"full"`` constraint curvature) is
:mod:`codesign_nlp.nlp.trunk_curvature`.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from codesign_nlp.dynamics.chain import spatial_inertia_matrix
from codesign_nlp.model.spatial import ad
from codesign_nlp.nlp.base import ChainTranscription, Scenario
from codesign_nlp.nlp.callbacks import FixedPattern
from codesign_nlp.nlp.contacts import friction_faces

__all__ = [
    "TrunkEquation",
]

_PARAMETER_BASIS = spatial_inertia_matrix(np.eye(10))  # (10, 6, 6): G(phi) = sum_k phi_k G(e_k)
_WRENCH_LABELS = ("fx", "fy", "fz", "mx", "my", "mz")


class TrunkEquation:
    """Equation (2) of one floating-base scenario.

    Args:
        scenario: The scenario (``trunk_equation`` True).
        chains: Its chains (the NLP's chain records, in scenario order).
        n_design: Number of design variables.
        n_variables: Length of x.
        windows: Per chain, ``(start, p1)``: the first control point of each
            sample's basis window (N,) and the window size.
    """

    def __init__(self, scenario: Scenario, chains: Sequence[ChainTranscription], n_design: int, n_variables: int,
                 windows: Sequence[tuple[np.ndarray, int]]):
        self.scenario = scenario
        self.chains = list(chains)
        self.n_samples = scenario.n_samples
        self.n_rows = 6 * self.n_samples
        self.windows = list(windows)
        N = self.n_samples
        pattern = FixedPattern(self.n_rows, n_variables)
        base_rows = np.arange(self.n_rows).reshape(N, 6)
        pattern.add(base_rows[:, :, None], np.arange(n_design)[None, None, :])
        for chain, (start, p1) in zip(self.chains, self.windows):
            n = chain.n_joints
            m_idx = start[:, None] + np.arange(p1)[None, :]
            motion_cols = chain.offset + m_idx[:, :, None] * n + np.arange(n)[None, None, :]  # (N, p1, n)
            pattern.add(base_rows[:, :, None, None], motion_cols[:, None, :, :])
            if chain.has_contact:
                force_cols = chain.force_offset + np.arange(chain.n_forces).reshape(-1, 3)
                pattern.add(base_rows[chain.stance_samples][:, :, None], force_cols[:, None, :])
        pattern.finish()
        self.pattern = pattern
        self.sparsity = pattern.sparsity
        self.names = [f"trunk_equation[{j}].{c}" for j in range(N) for c in _WRENCH_LABELS]
        V, a0 = scenario.base_velocity, scenario.base_acceleration
        adT = np.swapaxes(ad(V), -1, -2)  # (N, 6, 6)
        GkV = np.einsum("kab,tb->tak", _PARAMETER_BASIS, V)  # (N, 6, 10)
        Gka = np.einsum("kab,tb->tak", _PARAMETER_BASIS, a0)
        Y = Gka - adT @ GkV
        self.regressor = Y  # (N, 6, 10): the trunk's terms are regressor @ phi_base

    def trunk_terms(self, phi_base: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Trunk part of (2): ``G_b a_0 - ad(V_b)^T G_b V_b`` (N, 6) and its (N, 6, 10) regressor.

        The regressor depends on the prescribed trunk motion alone: computed
        once (:attr:`regressor`).
        """
        return self.regressor @ phi_base, self.regressor

    def least_torque_forces(self, h0: np.ndarray, tau0: Sequence[np.ndarray], K_tau: Sequence[np.ndarray],
                            K_base: Sequence[np.ndarray], friction_coefficient: float,
                            normal_limits: Sequence[np.ndarray] | None = None) -> list[np.ndarray]:
        """Stance forces of least torque that satisfy (2) and the friction pyramid, sample by sample.

        Per sample j with stance chains s: ``min sum_s |tau_s + K_tau,s f_s|^2``
        subject to ``h0_j + sum_s K_base,s f_s = 0``, the pyramid and ``f_z <=
        limit``: the equality-constrained least-squares solution, then a small
        QP (SLSQP) from it when it leaves the pyramid or the limit. A chain
        whose limit is 0 at j carries no force there; a force the QP leaves
        above its limit (no force within it balances the trunk) is scaled
        onto it, so that the start keeps the variable bounds.

        Args:
            h0: (N, 6) equation (2) without foot forces.
            tau0, K_tau, K_base: per chain, (N, n) torques without forces and
                (N, n, 3), (N, 6, 3) their derivatives with respect to the foot force.
            friction_coefficient: mu.
            normal_limits: per chain, (N,) upper bound of ``f_z`` [N] (inf:
                none), or None: no bound.

        Returns:
            Per chain, (N, 3) forces (zero outside stance).
        """
        N = self.n_samples
        out = [np.zeros((N, 3)) for _ in self.chains]
        faces = friction_faces(friction_coefficient)
        if normal_limits is None:
            normal_limits = [np.full(N, np.inf) for _ in self.chains]
        for j in range(N):
            legs = [k for k, chain in enumerate(self.chains) if chain.stance[j] and normal_limits[k][j] > 0.0]
            if not legs:
                continue
            m = 3 * len(legs)
            A = np.hstack([K_base[k][j] for k in legs])  # (6, m)
            K = [K_tau[k][j] for k in legs]
            H = 1e-6 * np.eye(m)
            g = np.zeros(m)
            for s, k in enumerate(legs):
                block = slice(3 * s, 3 * s + 3)
                H[block, block] += K[s].T @ K[s]
                g[block] += K[s].T @ tau0[k][j]
            kkt = np.block([[H, A.T], [A, np.zeros((6, 6))]])
            f = np.linalg.lstsq(kkt, np.concatenate([-g, -h0[j]]), rcond=None)[0][:m]
            bounded = [s for s, k in enumerate(legs) if np.isfinite(normal_limits[k][j])]
            C = np.zeros((5 * len(legs) + len(bounded), m))
            d = np.zeros(C.shape[0])  # C f >= d
            for s in range(len(legs)):
                C[4 * s : 4 * s + 4, 3 * s : 3 * s + 3] = faces
                C[4 * len(legs) + s, 3 * s + 2] = 1.0
            for r, s in enumerate(bounded):  # -f_z >= -limit
                C[5 * len(legs) + r, 3 * s + 2] = -1.0
                d[5 * len(legs) + r] = -normal_limits[legs[s]][j]
            if np.min(C @ f - d) < 0.0:
                from scipy.optimize import minimize  # rarely needed; scipy.optimize is ~0.15 s of every import

                result = minimize(
                    lambda f: 0.5 * f @ H @ f + g @ f, f, jac=lambda f: H @ f + g, method="SLSQP",
                    constraints=[
                        {"type": "eq", "fun": lambda f: A @ f + h0[j], "jac": lambda f: A},
                        {"type": "ineq", "fun": lambda f: C @ f - d, "jac": lambda f: C},
                    ],
                    options={"maxiter": 200, "ftol": 1e-12},
                )
                f = result.x
            for s, k in enumerate(legs):
                force = f[3 * s : 3 * s + 3]
                if force[2] > normal_limits[k][j]:  # the QP found no force within the limit: scale onto it
                    force = force * (normal_limits[k][j] / force[2])  # (stays inside the pyramid)
                out[k][j] = force
        return out
