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
regressor, the sparsity of ``dh/dx``, the least-torque initial forces that
satisfy (2), and the colouring of its curvature (the ``"full"`` constraint
curvature, by forward differences of the analytic ``dh/dx``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Iterable, Sequence

import numpy as np
from scipy.optimize import minimize

from codesign_nlp.dynamics.chain import spatial_inertia_matrix
from codesign_nlp.model.spatial import ad
from codesign_nlp.nlp.base import ChainTranscription, Scenario
from codesign_nlp.nlp.callbacks import FixedPattern
from codesign_nlp.nlp.contacts import friction_faces

__all__ = [
    "TrunkEquation",
    "TrunkHessianColors",
]

_PARAMETER_BASIS = spatial_inertia_matrix(np.eye(10))  # (10, 6, 6): G(phi) = sum_k phi_k G(e_k)
_WRENCH_LABELS = ("fx", "fy", "fz", "mx", "my", "mz")


@dataclass(frozen=True)
class TrunkHessianColors:
    """Colouring of the finite-difference Hessian of ``lam_h^T h``.

    Attributes:
        variables: Per colour, the x indices perturbed together.
        targets: Per colour, where each of its entries lands among the
            constraint-Hessian keys.
        weights: Per colour, the weight of each of its groups (1/2 where an
            entry is estimated twice).
        rows: Row of each nonzero of ``dh/dx`` (CSC order).
        keys: Per colour, the column-major upper-triangle key ``col * n +
            row`` of each of its groups.
        chains: Per colour, the NLP chain indices whose dynamics it can
            change (a motion colour), or None (a design colour: any chain).
        entries: Per colour, the nonzeros of ``dh/dx`` (CSC positions) it can
            change: for a motion colour those in the design columns and in
            its chain's columns; for a design colour all.
        groups: Per colour, the start (in its entries) of every run of
            entries of one column and one sample: they fill one key.
    """

    variables: list[np.ndarray]
    targets: list[np.ndarray]
    weights: list[np.ndarray]
    rows: np.ndarray
    keys: list[np.ndarray]
    chains: list
    entries: list
    groups: list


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
                            K_base: Sequence[np.ndarray], friction_coefficient: float) -> list[np.ndarray]:
        """Stance forces of least torque that satisfy (2) and the friction pyramid, sample by sample.

        Per sample j with stance chains s: ``min sum_s |tau_s + K_tau,s f_s|^2``
        subject to ``h0_j + sum_s K_base,s f_s = 0`` and the pyramid: the
        equality-constrained least-squares solution, then a small QP (SLSQP)
        from it when it leaves the pyramid.

        Args:
            h0: (N, 6) equation (2) without foot forces.
            tau0, K_tau, K_base: per chain, (N, n) torques without forces and
                (N, n, 3), (N, 6, 3) their derivatives with respect to the foot force.
            friction_coefficient: mu.

        Returns:
            Per chain, (N, 3) forces (zero outside stance).
        """
        N = self.n_samples
        out = [np.zeros((N, 3)) for _ in self.chains]
        faces = friction_faces(friction_coefficient)
        for j in range(N):
            legs = [k for k, chain in enumerate(self.chains) if chain.stance[j]]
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
            C = np.zeros((4 * len(legs) + len(legs), m))
            for s in range(len(legs)):
                C[4 * s : 4 * s + 4, 3 * s : 3 * s + 3] = faces
                C[4 * len(legs) + s, 3 * s + 2] = 1.0
            if np.min(C @ f) < 0.0:
                result = minimize(
                    lambda f: 0.5 * f @ H @ f + g @ f, f, jac=lambda f: H @ f + g, method="SLSQP",
                    constraints=[
                        {"type": "eq", "fun": lambda f: A @ f + h0[j], "jac": lambda f: A},
                        {"type": "ineq", "fun": lambda f: C @ f, "jac": lambda f: C},
                    ],
                    options={"maxiter": 200, "ftol": 1e-12},
                )
                f = result.x
            for s, k in enumerate(legs):
                out[k][j] = f[3 * s : 3 * s + 3]
        return out

    def hessian_colors(self, n_design: int, n_variables: int, fixed_design: np.ndarray) -> TrunkHessianColors:
        """Colouring of the finite-difference Hessian of ``lam_h^T h``.

        ``h_j`` (6 rows of sample j) depends on xi, the control points of
        the window of every chain and joint at j, and the stance forces at
        j; it is linear in the forces. One colour perturbs one design
        variable (all samples), or one (chain, joint, residue s mod p1) set
        of control points: every window holds exactly one of them, so the
        change of the per-sample gradient ``J_h,j^T lam_j`` is one column of
        that sample's Hessian. The force columns follow by symmetry (the
        force-force block is zero), so forces are not perturbed. Entries
        estimated twice (both variables perturbed) are averaged.

        Args:
            n_design, n_variables: Sizes of xi and x.
            fixed_design: (n_design,) True where a design variable cannot move
                (equal bounds): not perturbed.
        """
        N = self.n_samples
        pattern = self.pattern
        rows = pattern.indices  # CSC order of dh/dx
        cols = np.repeat(np.arange(n_variables), np.diff(pattern.indptr))
        sample = rows // 6
        perturbed = np.zeros(n_variables, dtype=bool)
        colors = []  # (variables perturbed together, (N,) the perturbed variable of each sample)
        changed_chains = []
        for d in range(n_design):
            if not fixed_design[d]:
                colors.append((np.array([d]), np.full(N, d)))
                changed_chains.append(None)
                perturbed[d] = True
        for k, chain, (start, p1) in zip(self.scenario.chains, self.chains, self.windows):
            n = chain.n_joints
            m_idx = start[:, None] + np.arange(p1)[None, :]
            for i in range(n):
                for r in range(p1):
                    members = np.arange(r, chain.n_control, p1)
                    m_j = m_idx[np.arange(N), (r - start) % p1]
                    colors.append((chain.offset + members * n + i, chain.offset + m_j * n + i))
                    changed_chains.append((k,))
                    perturbed[chain.offset + members * n + i] = True
        chain_columns = {}
        for k, chain in zip(self.scenario.chains, self.chains):
            own = np.zeros(n_variables, dtype=bool)
            own[chain.offset : chain.offset + chain.n_variables] = True
            if chain.has_contact:
                own[chain.force_offset : chain.force_offset + chain.n_forces] = True
            chain_columns[k] = np.flatnonzero((cols < n_design) | own[cols])
        keys, weights, entries, groups = [], [], [], []
        everything = np.arange(rows.size)
        for (_, v_of_sample), changed in zip(colors, changed_chains):
            part = everything if changed is None else chain_columns[changed[0]]
            v = v_of_sample[sample[part]]
            c = cols[part]
            # entries of one (column, sample) are contiguous in CSC order and share their key: summed first
            first = np.flatnonzero(np.r_[True, (c[1:] != c[:-1]) | (sample[part][1:] != sample[part][:-1])])
            lo, hi = np.minimum(c[first], v[first]), np.maximum(c[first], v[first])
            keys.append(hi * n_variables + lo)  # column-major upper triangle
            weights.append(np.where(perturbed[c[first]] & (c[first] != v[first]), 0.5, 1.0))
            entries.append(part)
            groups.append(first)
        return TrunkHessianColors([c for c, _ in colors], [], weights, rows, keys, changed_chains, entries, groups)

    @staticmethod
    def hessian_values(colors: TrunkHessianColors, targets: Sequence[np.ndarray], n_keys: int, lam_h: np.ndarray,
                       step: float, J0: np.ndarray, jacobians: Iterable[tuple[int, np.ndarray]]) -> np.ndarray:
        """Upper-triangle Hessian values of ``lam_h^T h`` by forward differences of ``dh/dx``.

        Args:
            colors: :meth:`hessian_colors`.
            targets: Per colour, the positions of its entries among the ``n_keys`` keys.
            n_keys: Number of constraint-Hessian keys.
            lam_h: (6N,) multipliers of (2).
            step: Forward-difference step.
            J0: The nonzeros of ``dh/dx`` at the point (CSC order).
            jacobians: ``(colour, nonzeros of dh/dx at x + step e_colour)``
                for every colour, in any order; only the colour's
                :attr:`TrunkHessianColors.entries` are read (the others
                cannot differ from ``J0``).

        Returns:
            (n_keys,) values.
        """
        lam_nz = lam_h[colors.rows] / step
        contributions, keys = [], []
        for c, J in jacobians:
            part = colors.entries[c]
            weighted = lam_nz[part] * (J[part] - J0[part])
            contributions.append(colors.weights[c] * np.add.reduceat(weighted, colors.groups[c]))
            keys.append(targets[c])
        if not contributions:
            return np.zeros(n_keys)
        return np.bincount(np.concatenate(keys), weights=np.concatenate(contributions), minlength=n_keys)
