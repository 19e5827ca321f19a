"""Energy objectives inside the NLP: positive mechanical work and electrical energy, exact slack form.

``objective.kind = "positive_work"`` and ``"electrical"`` (registry
:data:`POWER_OBJECTIVES`) minimise, on each chain's effort quadrature (weights
``w w_q``), the sum of a non-smooth function of a power ``P_g`` per group
``g``::

    positive_work: groups (chain, point, joint),  P = tau_i dq_i               E = sum w w_q max(P, 0)
    electrical:    groups (chain, point),         P = sum_i (R_i I_i^2 + tau_i dq_i),  I_i = tau_i / (k_t,i N_i)
                                                  E = sum w w_q (max(P, 0) + eta min(P, 0))

(``tau`` the joint torque with the armature, ``eta`` =
``objective.regeneration_efficiency``; the same figures as
:func:`codesign_nlp.model.actuators.energy_figures`). For ``0 <= eta <= 1``,
``max(P, 0) + eta min(P, 0) = max(P, eta P)``, so with one slack variable
``s_g`` per group the problem is exactly::

    min  sum_g w_g s_g        s.t.  s_g - P_g(x) >= 0,   s_g - eta P_g(x) >= 0   (eta > 0)
                                    s_g >= 0                                     (eta = 0, a bound)

Every function is smooth (the kink of ``max`` is where two constraints are
active together), the objective is linear (its Hessian is zero) and at a
solution ``s_g = max(P_g, eta P_g)``. This is preferred to a smoothed
positive part, which changes the optimum by the smoothing and is badly
conditioned as the smoothing shrinks. The slacks are a block of x after
everything else; the torque rows of the least-squares part are ``sqrt(rho_tau w
w_q) tau`` (``objective.torque_regularization``, default 0; reported with the
regularisation), beside the ``objective.regularization`` rows. Positive work
alone is nearly flat in the gear ratios (they enter through the armature only)
and in the split of the stance forces, so a small ``rho_tau`` is what makes it
converge (numbers in docs/problem-files.md).

Derivatives (``T = dtau/dx``: design incl. the gear ratios, control points,
stance forces; :meth:`~codesign_nlp.nlp.actuators.ActuatorRows.torque_rows`;
``V = d dq/dx``: ``d dq_qi/dc_m,i = B1_qm``; ``kappa_i = R_i / (k_t,i N_i)^2``,
zero for positive work)::

    dP_qi/dx = (dq_qi + 2 kappa_i tau_qi) T_qi + tau_qi V_qi - 2 kappa_i tau_qi^2 / N_i e_{N_i}

summed over the joints of a group. Hessian (Ipopt's ``hess_lag``, through
:meth:`CodesignNLP.constraint_hessian_values
<codesign_nlp.nlp.robot.CodesignNLP.constraint_hessian_values>`): the
constraint ``s - c P`` (``c`` = 1 or ``eta``) with multiplier ``lam`` adds
``-c lam d2P``, with the structured approximation that drops the second
derivatives of the torques (and of the current ``I`` in its Gauss-Newton
square)::

    d2(tau dq) ~ T^T V + V^T T,        d2(R I^2) ~ 2 R U^T U,   U = dI/dx = T / (k_t N) - tau / (k_t N^2) e_N

Ipopt's multipliers of ``>= 0`` rows are ``<= 0``, so the Joule part is
positive semi-definite; the mechanical part is indefinite (rank two per
joint), which Ipopt's inertia correction handles. Measured on
problems/laikago_actuators_electrical.toml without its load ramp (2 cores
shared, load 4-6): this Hessian, Solve_Succeeded in 68 iterations (51 s),
75.656 J; without the mechanical term (:attr:`PowerRows.mechanical_curvature`
= 0) the 500-iteration limit (345 s) at 76.65 J; L-BFGS
(``ipopt-lbfgs``) the 500-iteration limit (247 s) at 75.69 J. The shipped
file (``codesign solve problems/laikago_actuators_electrical.toml``, with
``--solver ipopt-lbfgs``): 58 iterations (61 s at load ~6, 10.8 s at load
2.5), 77.889 J, against the 500-iteration limit (458 s, load ~6) at 77.92 J.
"""

from __future__ import annotations

import types
from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np
import scipy.sparse as sp

from codesign_nlp.model.actuators import ActuatorSet
from codesign_nlp.nlp.actuators import JointRows
from codesign_nlp.nlp.base import ChainTranscription
from codesign_nlp.nlp.callbacks import FixedPattern

__all__ = [
    "POWER_OBJECTIVES",
    "PowerKind",
    "PowerRows",
    "PowerTerms",
]


@dataclass(frozen=True)
class PowerKind:
    """How one energy objective groups and measures power.

    Attributes:
        joule: The Joule losses ``R I^2`` belong to the power (electrical).
        per_joint: One group per joint (positive work of every joint), else
            one per chain and point (one supply per chain).
        regenerates: ``objective.regeneration_efficiency`` applies (else 0).
        figure: Key of :func:`~codesign_nlp.model.actuators.energy_figures`
            that is this objective.
    """

    joule: bool
    per_joint: bool
    regenerates: bool
    figure: str


POWER_OBJECTIVES: Mapping[str, PowerKind] = types.MappingProxyType({
    "electrical": PowerKind(joule=True, per_joint=False, regenerates=True, figure="electrical_j"),
    "positive_work": PowerKind(joule=False, per_joint=True, regenerates=False, figure="positive_work_j"),
})
"""``objective.kind`` -> :class:`PowerKind` of the energy objectives in slack form."""


@dataclass(frozen=True)
class PowerTerms:
    """One chain's powers at one x, their derivative blocks and the Hessian factors.

    Attributes:
        power: (M, G) the group powers ``P`` [W].
        design: (M, G, n_design) ``dP`` w.r.t. the design (frames after ``E(xi)``, gear ratios).
        motion: (M, G, p1, n) ``dP`` w.r.t. the control-point window.
        force: (S, G, 3) ``dP`` w.r.t. the stance forces, or None.
        T: (M, n, K) ``dtau/dx`` on the point's support columns.
        V: (M, n, K) ``d dq/dx`` on the same columns.
        U: (M, n, K) ``dI/dx`` (Joule), or None.
    """

    power: np.ndarray
    design: np.ndarray
    motion: np.ndarray
    force: np.ndarray | None
    T: np.ndarray
    V: np.ndarray
    U: np.ndarray | None


class PowerRows:
    """The slack variables, constraint rows, objective gradient and curvature of an energy objective.

    Args:
        actuators: The :class:`~codesign_nlp.model.actuators.ActuatorSet`.
        kind: A key of :data:`POWER_OBJECTIVES`.
        regeneration: ``objective.regeneration_efficiency`` ``eta`` in [0, 1].
        tasks: The NLP's chains.
        windows: Per chain, the B-spline window ``(start, p1)`` at its effort points.
        n_design: Size of the design block (frames, then gear ratios).
        slack_offset: Index in x of the first slack (the slacks end x).

    Attributes:
        mechanical_curvature: Factor of the indefinite ``T^T V + V^T T`` term of
            the curvature (1; 0 drops it, measured worse: module docstring).
    """

    def __init__(self, actuators: ActuatorSet, kind: str, regeneration: float,
                 tasks: Sequence[ChainTranscription], windows: Sequence[tuple[np.ndarray, int]], n_design: int,
                 slack_offset: int):
        self.set = actuators
        self.kind = kind
        self.spec = POWER_OBJECTIVES[kind]
        self.regeneration = float(regeneration) if self.spec.regenerates else 0.0
        self.coefficients = (1.0,) if self.regeneration == 0.0 else (1.0, self.regeneration)
        self.tasks = list(tasks)
        self.windows = list(windows)
        self.n_design = int(n_design)
        self.slack_offset = int(slack_offset)
        self.groups = [task.n_joints if self.spec.per_joint else 1 for task in self.tasks]
        sizes = [task.n_effort_points * g for task, g in zip(self.tasks, self.groups)]
        self.chain_offsets = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
        self.n_slacks = int(self.chain_offsets[-1])
        self.n_rows = len(self.coefficients) * self.n_slacks
        self.mechanical_curvature = 1.0

    # --------------------------------------------------------------- layout
    @property
    def slack_lower(self) -> float:
        """Lower bound of every slack: 0 without regeneration (``max(P, 0)``), else none."""
        return 0.0 if self.regeneration == 0.0 else -np.inf

    def slack_columns(self, k: int) -> np.ndarray:
        """(M, G) the slack indices in x of chain k."""
        task = self.tasks[k]
        start = self.slack_offset + self.chain_offsets[k]
        return start + np.arange(task.n_effort_points * self.groups[k]).reshape(task.n_effort_points, -1)

    def objective_gradient(self, n_variables: int) -> np.ndarray:
        """(n_variables,) ``c`` of the linear objective ``c^T x``: ``w w_q`` at every slack [s]."""
        c = np.zeros(n_variables)
        for k, task in enumerate(self.tasks):
            c[self.slack_columns(k)] = (task.weight * task.effort_rule.weights)[:, None]
        return c

    def support(self, k: int, n_variables: int) -> tuple[np.ndarray, np.ndarray]:
        """Chain k's columns of a point's power: (M, K) indices (-1 where a swing point has no force) and
        the (K,) block sizes (design, motion window p1 n, forces 3)."""
        task = self.tasks[k]
        start, p1 = self.windows[k]
        M, n = task.n_effort_points, task.n_joints
        design = np.broadcast_to(np.arange(self.n_design), (M, self.n_design))
        motion = (task.offset + (start[:, None] + np.arange(p1)[None, :])[:, :, None] * n
                  + np.arange(n)[None, None, :]).reshape(M, p1 * n)
        force = np.full((M, 3), -1, dtype=np.int64)
        if task.has_contact:
            force[task.stance_samples] = task.force_offset + np.arange(task.n_forces).reshape(-1, 3)
        return np.concatenate([design, motion, force], axis=1).astype(np.int64), np.array([self.n_design, p1 * n, 3])

    def build_pattern(self, n_variables: int, row0: int = 0) -> tuple[FixedPattern, list[str]]:
        """The Jacobian pattern of the rows ``s - c P`` (copy c, chain, point, group: design, motion window,
        stance forces, the slack) and the row names."""
        pattern = FixedPattern(self.n_rows, n_variables)
        names = []
        for c, coefficient in enumerate(self.coefficients):
            for k, task in enumerate(self.tasks):
                M, n, G = task.n_effort_points, task.n_joints, self.groups[k]
                rows = c * self.n_slacks + self.chain_offsets[k] + np.arange(M * G).reshape(M, G)
                start, p1 = self.windows[k]
                m_idx = start[:, None] + np.arange(p1)[None, :]
                motion_cols = task.offset + m_idx[:, :, None] * n + np.arange(n)[None, None, :]  # (M, p1, n)
                pattern.add(rows[:, :, None], np.arange(self.n_design)[None, None, :])
                pattern.add(rows[:, :, None, None], motion_cols[:, None, :, :])
                if task.has_contact:
                    force_cols = task.force_offset + np.arange(task.n_forces).reshape(-1, 3)
                    pattern.add(rows[task.stance_samples][:, :, None], force_cols[:, None, :])
                pattern.add(rows, self.slack_columns(k))
                label = "power" if coefficient == 1.0 else "regenerated_power"
                joints = task.chain if self.spec.per_joint else ("all",)
                names += [f"{label}[{task.label}][{q}].{joint}" for q in range(M) for joint in joints]
        pattern.finish()
        return pattern, names

    # --------------------------------------------------------------- values
    def _joule_coefficients(self, x: np.ndarray, task: ChainTranscription) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(n,) gear ratios N, ``kappa = R / (k_t N)^2`` (0 without Joule) and the motor mask of a chain."""
        joints = np.asarray(task.joint_indices)
        ratio = self.set.ratios(x)[joints]
        mask = self.set.has_motor[joints].astype(float)
        kappa = (self.set.resistance[joints] / (self.set.torque_constant[joints] * ratio) ** 2
                 if self.spec.joule else np.zeros(joints.size))
        return ratio, kappa, mask

    def _group(self, values: np.ndarray) -> np.ndarray:
        """Sum per-joint values (axis 1) into the groups (kept per joint for positive work)."""
        return values if self.spec.per_joint else values.sum(axis=1, keepdims=True)

    def powers(self, x: np.ndarray, task: ChainTranscription, tau: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """(M, G) group powers [W] of joint torques ``tau`` (armature included) and velocities ``dq``."""
        _, kappa, mask = self._joule_coefficients(x, task)
        return self._group(mask * (tau * dq + kappa * tau * tau))

    def rows(self, x: np.ndarray, powers: Sequence[np.ndarray]) -> np.ndarray:
        """The constraint rows ``s - c P`` (copy, chain, point, group) of every chain's powers."""
        s = np.asarray(x)[self.slack_offset : self.slack_offset + self.n_slacks]
        p = np.concatenate([pw.ravel() for pw in powers])
        return np.concatenate([s - c * p for c in self.coefficients])

    def slack_values(self, powers: Sequence[np.ndarray]) -> np.ndarray:
        """(n_slacks,) ``max(P, eta P)``: the slacks at which every row is active or satisfied."""
        p = np.concatenate([pw.ravel() for pw in powers])
        return np.maximum(p, self.regeneration * p)

    def energy(self, x: np.ndarray) -> float:
        """The linear objective ``sum_g w_g s_g`` at x [J]."""
        return float(self.objective_gradient(np.asarray(x).size) @ np.asarray(x))

    # ---------------------------------------------------------- derivatives
    def terms(self, x: np.ndarray, k: int, torque: JointRows, dq: np.ndarray, basis1: np.ndarray,
              eta_jac: np.ndarray) -> PowerTerms:
        """Chain k's powers and their derivatives (module docstring).

        Args:
            x: The point.
            k: The chain.
            torque: Unscaled torque rows and blocks (:meth:`ActuatorRows.torque_rows`).
            dq: (M, n) joint velocities [rad/s].
            basis1: (M, p1) first-derivative basis on the window.
            eta_jac: (6 nf, n_frame_design) ``E(xi)``.
        """
        task = self.tasks[k]
        M, n = dq.shape
        p1 = basis1.shape[1]
        tau = torque.rows
        ratio, kappa, mask = self._joule_coefficients(x, task)
        a = mask * (dq + 2.0 * kappa * tau)  # (M, n) coefficient of dtau
        T_design = np.concatenate([torque.eta @ eta_jac, torque.gear], axis=2)  # (M, n, n_design)
        gear_extra = np.zeros_like(T_design)  # d kappa / dN = -2 kappa / N
        variable = self.set.variable[np.asarray(task.joint_indices)]
        n_frame = self.n_design - self.set.n_variables
        for i in np.flatnonzero(variable >= 0):
            gear_extra[:, i, n_frame + variable[i]] = -mask[i] * 2.0 * kappa[i] * tau[:, i] ** 2 / ratio[i]
        V_motion = np.zeros((M, n, p1, n))
        for i in range(n):
            V_motion[:, i, :, i] = basis1
        d_design = a[:, :, None] * T_design + gear_extra
        d_motion = a[:, :, None, None] * torque.motion + (mask * tau)[:, :, None, None] * V_motion
        d_force = None
        if torque.force is not None:
            d_force = self._group(a[task.stance_samples][:, :, None] * torque.force)
        T = np.zeros((M, n, self.n_design + p1 * n + 3))
        T[:, :, : self.n_design] = T_design
        T[:, :, self.n_design : self.n_design + p1 * n] = torque.motion.reshape(M, n, p1 * n)
        if torque.force is not None:
            T[task.stance_samples, :, self.n_design + p1 * n :] = torque.force
        V = np.zeros_like(T)
        V[:, :, self.n_design : self.n_design + p1 * n] = V_motion.reshape(M, n, p1 * n)
        U = None
        if self.spec.joule:
            current = 1.0 / (self.set.torque_constant[np.asarray(task.joint_indices)] * ratio)  # (n,)
            U = T * current[None, :, None]
            for i in np.flatnonzero(variable >= 0):
                U[:, i, n_frame + variable[i]] -= tau[:, i] * current[i] / ratio[i]
        return PowerTerms(
            self._group(mask * (tau * dq + kappa * tau * tau)), self._group(d_design), self._group(d_motion),
            d_force, T, V, U,
        )

    def jacobian_values(self, terms: Sequence[PowerTerms]) -> list[np.ndarray]:
        """The blocks of the rows' Jacobian in :meth:`build_pattern` order."""
        values = []
        for c in self.coefficients:
            for k, t in enumerate(terms):
                values += [-c * t.design, -c * t.motion]
                if t.force is not None:
                    values.append(-c * t.force)
                values.append(np.ones(t.power.shape))
        return values

    # ---------------------------------------------------------------- curvature
    def hessian_layout(self, n_variables: int) -> tuple[np.ndarray, list[tuple[np.ndarray, np.ndarray]]]:
        """The upper-triangle keys (``col * n + row``) of the curvature and, per chain, the selection of the
        (M, K, K) point blocks that lands on them and its targets in the keys."""
        selections = []
        all_keys = []
        for k in range(len(self.tasks)):
            cols, _ = self.support(k, n_variables)
            M, K = cols.shape
            row = np.broadcast_to(cols[:, :, None], (M, K, K))
            col = np.broadcast_to(cols[:, None, :], (M, K, K))
            keep = (row >= 0) & (col >= 0) & (row <= col)
            flat = np.flatnonzero(keep.ravel())
            keys = col.ravel()[flat] * n_variables + row.ravel()[flat]
            selections.append((flat, keys))
            all_keys.append(keys)
        keys = np.unique(np.concatenate(all_keys)) if all_keys else np.zeros(0, np.int64)
        return keys, [(flat, np.searchsorted(keys, chain_keys)) for flat, chain_keys in selections]

    def hessian_values(self, x: np.ndarray, terms: Sequence[PowerTerms], lam: np.ndarray,
                       layout: Sequence[tuple[np.ndarray, np.ndarray]], n_keys: int) -> np.ndarray:
        """Values at the :meth:`hessian_layout` keys of ``sum_rows lam_r d2(s - c P)_r`` (module docstring).

        Args:
            x: The point.
            terms: Every chain's :class:`PowerTerms` at x.
            lam: (n_rows,) multipliers of the rows ``s - c P``.
            layout: :meth:`hessian_layout`'s selections.
            n_keys: Number of keys.
        """
        lam = np.asarray(lam, dtype=float).reshape(len(self.coefficients), self.n_slacks)
        mu_all = -np.asarray(self.coefficients) @ lam  # (n_slacks,) weight of d2P per group
        values = np.zeros(n_keys)
        for k, (task, t, (flat, targets)) in enumerate(zip(self.tasks, terms, layout)):
            M, n = task.n_effort_points, task.n_joints
            mu = mu_all[self.chain_offsets[k] : self.chain_offsets[k + 1]].reshape(M, self.groups[k])
            _, kappa, mask = self._joule_coefficients(x, task)
            mu = np.broadcast_to(mu, (M, n)) * mask
            TV = np.einsum("mi,mik,mil->mkl", mu, t.T, t.V)
            H = (TV + TV.transpose(0, 2, 1)) * self.mechanical_curvature
            if t.U is not None:
                R = self.set.resistance[np.asarray(task.joint_indices)]
                H += np.einsum("mi,mik,mil->mkl", 2.0 * R * mu, t.U, t.U)
            values += np.bincount(targets, weights=H.ravel()[flat], minlength=n_keys)
        return values

    def hessian_matrix(self, x: np.ndarray, terms: Sequence[PowerTerms], lam: np.ndarray,
                       n_variables: int) -> sp.csc_matrix:
        """The full symmetric curvature matrix of :meth:`hessian_values` (tests)."""
        keys, layout = self.hessian_layout(n_variables)
        values = self.hessian_values(x, terms, lam, layout, keys.size)
        upper = sp.csc_matrix((values, (keys % n_variables, keys // n_variables)), shape=(n_variables,) * 2)
        return (upper + sp.triu(upper, 1).T).tocsc()
