"""Other ways to get the torque residual's Jacobian, for the solver comparison.

Both providers have the signature of
:meth:`CodesignNLP.residual_and_jacobian <codesign_nlp.nlp.robot.CodesignNLP.residual_and_jacobian>`:
``provider(x) -> (r, J)`` with ``r = stack_k sqrt(w dt_k) tau_k`` (eq. 3.3.22)
and J a ``scipy.sparse.csc_matrix`` with exactly the NLP's residual sparsity
(``nlp.residual_sparsity``: same indices and index pointers, so that Ipopt's
callbacks can use ``J.data`` as it is). Both cache the last point (Ipopt asks
for r and J at the same x separately) and count their Jacobian evaluations in
``jacobian_evaluations``.

* :class:`FiniteDifferenceJacobian` -- "what earlier work did": central
  differences of the torques computed independently by ``pin.rnea`` on
  Pinocchio models rebuilt for every perturbed design. Design columns are
  perturbed one by one (a rebuilt model each); a control point only changes
  the samples in its B-spline support, so its column re-runs RNEA on those
  samples only.
* :class:`AutomaticDifferentiationJacobian` -- CasADi automatic
  differentiation of one SX expression of r(x) for the whole NLP: the design
  frames ``T_k = exp(eta_k) T_k0`` with ``eta = B (xi - xi0)`` (eq. 3.2.7),
  the design rule's inertias written symbolically (point masses and thin
  rods, eq. A.2.5, or rigidly carried model inertias), the B-spline motion
  (eq. 3.2.10) and Algorithm 1 in CasADi
  (:func:`codesign_nlp.dynamics.symbolic.chain_inverse_dynamics_symbolic`)
  on the scenario's base motion (the trunk's twist and acceleration on a
  gait), with the tip wrench of the foot force on a stance leg;
  ``casadi.jacobian`` of it, evaluated by a ``casadi.Function`` (SX virtual
  machine). Exact up to rounding.

:class:`IpoptWithJacobianProvider` runs Ipopt with such a provider and reports
the provider's Jacobian count (``ipopt-fd``, ``ipopt-ad``).
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np
import pinocchio as pin
import scipy.sparse as sp

from codesign_nlp.model.symbolic_spatial import design_frames_casadi
from codesign_nlp.model.symbolic_design_rules import link_inertia_casadi
from codesign_nlp.dynamics.chain import chain_model
from codesign_nlp.dynamics.symbolic import chain_inverse_dynamics_symbolic, chain_screws_casadi, tip_wrench_casadi
from codesign_nlp.exceptions import SolverError
from codesign_nlp.solvers.base import SolveObserver, SolveResult, SolverRegistry
from codesign_nlp.solvers.ipopt import IpoptSolver
from codesign_nlp.solvers.settings import SolverSettings

if TYPE_CHECKING:
    from codesign_nlp.nlp.base import NLP

__all__ = [
    "AutomaticDifferentiationJacobian",
    "FiniteDifferenceJacobian",
    "GenericFiniteDifferenceJacobian",
    "IPOPT_AD_DESCRIPTION",
    "IPOPT_FD_DESCRIPTION",
    "IpoptWithJacobianProvider",
    "automatic_differentiation_jacobian",
    "finite_difference_jacobian",
    "register_jacobian_provider_solvers",
    "residual_expression",
]

IPOPT_FD_DESCRIPTION = "Ipopt, finite-difference torque Jacobians, the earlier-work baseline"
IPOPT_AD_DESCRIPTION = "Ipopt, CasADi automatic-differentiation torque Jacobians"

_FD_RELATIVE_STEP = 6e-6  # ~ cbrt(machine eps): central-difference step h = 6e-6 max(1, |x_j|)


def _pattern(nlp) -> tuple[np.ndarray, np.ndarray]:
    """(indptr, indices) of the NLP's residual sparsity (CSC, sorted rows)."""
    s = nlp.residual_sparsity
    return np.asarray(s.colind(), dtype=np.int64), np.asarray(s.row(), dtype=np.int64)


class _CachedProvider:
    """Caches (r, J) at the last x and counts Jacobian evaluations."""

    def __init__(self, nlp):
        self.nlp = nlp
        self.indptr, self.indices = _pattern(nlp)
        self.jacobian_evaluations = 0
        self._x = None
        self._value = None

    def __call__(self, x: np.ndarray) -> tuple[np.ndarray, sp.csc_matrix]:
        """``(r, J)`` at x, J with the NLP's residual sparsity."""
        x = self.nlp.check_shape(x)
        if self._x is not None and np.array_equal(x, self._x):
            return self._value
        self.jacobian_evaluations += 1
        r, data = self._evaluate(x)
        J = sp.csc_matrix((data, self.indices, self.indptr), shape=(self.nlp.n_residuals, self.nlp.n_variables))
        self._x, self._value = x.copy(), (r, J)
        return self._value

    def _evaluate(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:  # pragma: no cover - interface
        raise NotImplementedError


# ------------------------------------------------------ finite differences
class FiniteDifferenceJacobian(_CachedProvider):
    """Central differences of ``pin.rnea`` torques on rebuilt models (the baseline).

    Args:
        nlp: The :class:`~codesign_nlp.nlp.robot.CodesignNLP`.
        relative_step: h_j = relative_step * max(1, |x_j|).

    Per Jacobian: 2 n_design residuals on rebuilt models plus, per
    control-point entry, 2 RNEA calls on each sample of its support.
    """

    def __init__(self, nlp, relative_step: float = _FD_RELATIVE_STEP):
        super().__init__(nlp)
        self.relative_step = float(relative_step)
        self.gravity = pin.Motion(np.asarray(nlp.gravity, dtype=float), np.zeros(3))
        self._row0 = []
        row = 0
        for task in nlp.tasks:
            self._row0.append(row)
            row += len(task.times) * task.n_joints
        # samples touched by each control point (value, velocity or acceleration basis)
        self._support = [
            [np.flatnonzero(np.any(task.basis[:, :, m] != 0.0, axis=0)) for m in range(task.n_control)]
            for task in nlp.tasks
        ]

    def _models(self, x: np.ndarray) -> list:
        """Per task, a (model, data) of its chain on the design of x (rebuilt)."""
        design = self.nlp.design(x)
        phi = self.nlp.rule.link_inertias(design)
        out = []
        for task in self.nlp.tasks:
            model = chain_model(design, phi[list(task.joint_indices)], task.chain)
            model.gravity = self.gravity
            out.append((model, model.createData()))
        return out

    @staticmethod
    def _rnea(model, data, q, dq, ddq) -> np.ndarray:
        """(N, n) torques by pin.rnea at every row of q, dq, ddq [N m]."""
        return np.array([pin.rnea(model, data, q[j], dq[j], ddq[j]) for j in range(q.shape[0])])

    def residual(self, x: np.ndarray, models: list | None = None) -> np.ndarray:
        """r(x) by pin.rnea on the design of x (model rebuilt unless given)."""
        models = models if models is not None else self._models(x)
        parts = []
        for task, (model, data) in zip(self.nlp.tasks, models):
            q, dq, ddq = self.nlp.motion(x, task)
            parts.append(np.sqrt(task.weight * task.dt) * self._rnea(model, data, q, dq, ddq).ravel())
        return np.concatenate(parts)

    def _evaluate(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        nlp = self.nlp
        models = self._models(x)
        r = self.residual(x, models)
        data = np.zeros(self.indices.size)
        column = np.zeros(nlp.n_residuals)

        def store(c: int, values: np.ndarray) -> None:
            lo, hi = self.indptr[c], self.indptr[c + 1]
            data[lo:hi] = values[self.indices[lo:hi]]

        for c in range(nlp.n_design):
            h = self.relative_step * max(1.0, abs(x[c]))
            plus, minus = x.copy(), x.copy()
            plus[c] += h
            minus[c] -= h
            store(c, (self.residual(plus) - self.residual(minus)) / (2.0 * h))
        for task, (model, rdata), row0, support in zip(nlp.tasks, models, self._row0, self._support):
            n = task.n_joints
            q, dq, ddq = nlp.motion(x, task)
            scale = np.sqrt(task.weight * task.dt)
            for m in range(task.n_control):
                samples = support[m]
                if samples.size == 0:
                    continue
                b = task.basis[:, samples, m]  # (3, S)
                rows = row0 + (samples[:, None] * n + np.arange(n)[None, :]).ravel()
                for i in range(n):
                    c = task.offset + m * n + i
                    h = self.relative_step * max(1.0, abs(x[c]))
                    shifted = []
                    for sign in (1.0, -1.0):
                        qs, dqs, ddqs = q[samples].copy(), dq[samples].copy(), ddq[samples].copy()
                        qs[:, i] += sign * h * b[0]
                        dqs[:, i] += sign * h * b[1]
                        ddqs[:, i] += sign * h * b[2]
                        shifted.append(self._rnea(model, rdata, qs, dqs, ddqs).ravel())
                    column[:] = 0.0
                    column[rows] = scale * (shifted[0] - shifted[1]) / (2.0 * h)
                    store(c, column)
        return r, data


def _column_groups(indptr: np.ndarray, indices: np.ndarray, n_rows: int) -> list[np.ndarray]:
    """Greedy colouring of the columns of a CSC pattern: columns of one group share no row (Curtis-Powell-Reed)."""
    n_cols = indptr.size - 1
    groups: list[list[int]] = []
    used: list[np.ndarray] = []  # per group, rows already touched
    order = np.argsort(-np.diff(indptr), kind="stable")  # densest columns first
    for c in order:
        rows = indices[indptr[c] : indptr[c + 1]]
        for g, mask in enumerate(used):
            if not mask[rows].any():
                groups[g].append(int(c))
                mask[rows] = True
                break
        else:
            mask = np.zeros(n_rows, dtype=bool)
            mask[rows] = True
            used.append(mask)
            groups.append([int(c)])
    return [np.array(sorted(g), dtype=int) for g in groups]


class GenericFiniteDifferenceJacobian(_CachedProvider):
    """Central differences of ``nlp.residual_and_jacobian(x)[0]`` with the NLP's fixed sparsity (any NLP).

    Used for the legged NLP (the rebuilt-model baseline of
    :class:`FiniteDifferenceJacobian` is for fixed-base chains). Columns
    that share no residual row are perturbed together (greedy colouring of
    ``nlp.residual_sparsity``), so one Jacobian costs ``2 n_groups + 1``
    residual evaluations instead of ``2 n_variables + 1``; every entry is
    still the central difference of its own column.

    Args:
        nlp: Any NLP with ``residual_and_jacobian`` and ``residual_sparsity``.
        relative_step: h_j = relative_step * max(1, |x_j|).
    """

    def __init__(self, nlp, relative_step: float = _FD_RELATIVE_STEP):
        super().__init__(nlp)
        self.relative_step = float(relative_step)
        self.groups = _column_groups(self.indptr, self.indices, nlp.n_residuals)

    def residual(self, x: np.ndarray) -> np.ndarray:
        """r(x) (the NLP's torques alone, :meth:`~codesign_nlp.nlp.base.NLP.residual`)."""
        return np.array(self.nlp.residual(x), dtype=float)

    def _evaluate(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        r = self.residual(x)
        data = np.zeros(self.indices.size)
        for group in self.groups:
            h = self.relative_step * np.maximum(1.0, np.abs(x[group]))
            plus, minus = x.copy(), x.copy()
            plus[group] += h
            minus[group] -= h
            difference = self.residual(plus) - self.residual(minus)
            for c, hc in zip(group, h):
                lo, hi = self.indptr[c], self.indptr[c + 1]
                data[lo:hi] = difference[self.indices[lo:hi]] / (2.0 * hc)
        return r, data


def _fixed_base_without_contacts(nlp) -> bool:
    """True if every chain is on a fixed base and touches nothing (the torques are plain RNEA)."""
    return not nlp.has_contacts and all(s.base_velocity is None for s in nlp.scenarios)


def _residual_is_sampled_torques(nlp) -> bool:
    """True if r is ``sqrt(w dt) tau`` at the samples only (eq. 3.3.22; no Gauss points, no regularisation rows)."""
    sampled = sum(len(task.times) * task.n_joints for task in nlp.tasks)
    return nlp.n_residuals == sampled and all(task.effort is None for task in nlp.tasks)


def finite_difference_jacobian(nlp, relative_step: float = _FD_RELATIVE_STEP):
    """A finite-difference provider for nlp.

    :class:`FiniteDifferenceJacobian` (RNEA on rebuilt models) for a
    fixed-base robot whose residual is the sampled torques (eq. 3.3.22),
    :class:`GenericFiniteDifferenceJacobian` (coloured central differences of
    the NLP's residual) otherwise: legged robots, the Gauss rule, the
    regularisation rows.
    """
    if _fixed_base_without_contacts(nlp) and _residual_is_sampled_torques(nlp) and not nlp.has_actuators:
        return FiniteDifferenceJacobian(nlp, relative_step)
    return GenericFiniteDifferenceJacobian(nlp, relative_step)


# ---------------------------------------------------- automatic differentiation
def _stance_forces_symbolic(x, task) -> list:
    """Per sample, the chain's world foot force (3,) as SX entries of x (zero in swing)."""
    forces = [ca.DM.zeros(3) for _ in task.times]
    for s, j in enumerate(task.stance_samples):
        forces[int(j)] = x[task.force_offset + 3 * s : task.force_offset + 3 * s + 3]
    return forces


def residual_expression(nlp):
    """``(x, r)``: an SX symbol x of the NLP's variables and the SX residual r(x).

    The same rows as the NLP's residual, in its order: per chain the torques at
    its effort points ``sqrt(w w_q) tau(t_q)`` (the samples, eq. 3.3.22, or the
    Gauss points of ``objective.quadrature = "gauss"``), then, when
    ``objective.regularization`` rho > 0, per chain the rows
    ``sqrt(rho w_q) (dq(t_q), ddq(t_q))``. Fixed-base chains and legs alike:
    the scenario's base acceleration and body twist at every point, and on a
    leg the tip wrench of its foot force (:func:`~codesign_nlp.dynamics.symbolic.tip_wrench_casadi`,
    ``tau = ID - J_n^T F_tip``; a legged chain's effort points are its samples).
    """
    x = ca.SX.sym("x", nlp.n_variables)
    frames = design_frames_casadi(nlp.parametrization, nlp.design0, x[: nlp.n_design])
    zero6 = ca.DM.zeros(6)
    parts, regular = [], []
    for task in nlp.tasks:
        scenario = nlp.scenarios[task.scenario]
        basis = task.effort_point_basis  # (3, M, n_control)
        weights = np.asarray(task.effort_rule.weights, dtype=float)  # (M,) w_q [s]
        M = task.n_effort_points
        base_acceleration = np.broadcast_to(np.asarray(scenario.base_acceleration, dtype=float), (M, 6))
        base_velocity = (np.zeros((M, 6)) if scenario.base_velocity is None
                         else np.asarray(scenario.base_velocity, dtype=float))
        n = task.n_joints
        screws = chain_screws_casadi(frames, task.chain)
        inertias = ca.vertcat(*(link_inertia_casadi(nlp.rule, nlp.design0, frames, joint) for joint in task.chain))
        C = ca.reshape(x[task.offset : task.offset + task.n_variables], n, task.n_control).T
        Q, dQ, ddQ = (ca.mtimes(ca.sparsify(ca.DM(basis[d])), C) for d in range(3))
        scale = np.sqrt(task.weight * weights)  # (M,) sqrt(w w_q)
        eta = ca.DM.zeros(6 * n)
        forces = _stance_forces_symbolic(x, task) if task.has_contact else None
        foot = frames[task.end_effector][0:3, 3]
        for j in range(M):
            tip = zero6
            if forces is not None and task.stance[j]:
                tip = tip_wrench_casadi(screws, Q[j, :].T, foot, forces[j], scenario.base_rotation[j])
            tau, _ = chain_inverse_dynamics_symbolic(
                screws, inertias, Q[j, :].T, dQ[j, :].T, ddQ[j, :].T, ca.DM(base_acceleration[j]),
                ca.DM(base_velocity[j]), tip, eta,
            )
            parts.append(float(scale[j]) * tau)
        if nlp.regularization > 0.0:
            rho_scale = ca.repmat(ca.DM(np.sqrt(nlp.regularization * weights)), 1, n)  # (M, n) sqrt(rho w_q)
            for derivative in (dQ, ddQ):  # rows (derivative, point, joint), the NLP's order
                regular.append(ca.reshape((derivative * rho_scale).T, -1, 1))
    return x, ca.vertcat(*parts, *regular)


class AutomaticDifferentiationJacobian(_CachedProvider):
    """CasADi AD (SX) of the whole torque residual r(x).

    Args:
        nlp: The :class:`~codesign_nlp.nlp.robot.CodesignNLP`.

    Attributes:
        function: ``casadi.Function("torque_residual_ad", [x], [r, dr/dx])``.
        residual_function: ``casadi.Function`` of r alone (line-search trial points).
        setup_time_s: Time to build the expression and its Jacobian [s].

    Raises:
        SolverError: a design rule without a symbolic form, or an AD
            structural nonzero outside the NLP's residual sparsity.
    """

    def __init__(self, nlp):
        if nlp.has_actuators:
            raise SolverError("automatic differentiation (ipopt-ad) does not model [[actuators]] (armature, gear "
                              "ratios, Joule rows): use the analytic solver (ipopt) or ipopt-fd")
        super().__init__(nlp)
        start = time.perf_counter()
        x, r = residual_expression(nlp)
        J = ca.jacobian(r, x)
        self.function = ca.Function("torque_residual_ad", [x], [r, J], ["x"], ["r", "jacobian"])
        self.residual_function = ca.Function("torque_residual_ad_value", [x], [r], ["x"], ["r"])
        pattern = self.function.sparsity_out(1)
        ad_rows = np.asarray(pattern.row(), dtype=np.int64)
        ad_cols = np.repeat(np.arange(nlp.n_variables), np.diff(np.asarray(pattern.colind())))
        n_rows = nlp.n_residuals
        keys_nlp = np.repeat(np.arange(nlp.n_variables), np.diff(self.indptr)) * n_rows + self.indices
        keys_ad = ad_cols * n_rows + ad_rows
        position = np.searchsorted(keys_nlp, keys_ad)
        position = np.minimum(position, keys_nlp.size - 1)
        outside = keys_nlp[position] != keys_ad
        if np.any(outside):
            k = int(np.flatnonzero(outside)[0])
            raise SolverError(
                f"AD Jacobian has {int(outside.sum())} structural nonzeros outside the NLP's residual sparsity "
                f"(first: row {ad_rows[k]}, column {ad_cols[k]})"
            )
        self._position = position
        self.setup_time_s = time.perf_counter() - start

    def residual(self, x: np.ndarray) -> np.ndarray:
        """r(x) alone (the SX expression without its Jacobian)."""
        return np.asarray(self.residual_function(self.nlp.check_shape(x))).ravel()

    def _evaluate(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        r, J = self.function(x)
        data = np.zeros(self.indices.size)
        data[self._position] = np.asarray(J.nonzeros())
        return np.asarray(r).ravel(), data


def automatic_differentiation_jacobian(nlp) -> AutomaticDifferentiationJacobian:
    """An :class:`AutomaticDifferentiationJacobian` provider for nlp (arms and legged robots, the sample rule
    or the Gauss rule, with or without regularisation rows)."""
    return AutomaticDifferentiationJacobian(nlp)


# ---------------------------------------------------------------- solver
class IpoptWithJacobianProvider:
    """Ipopt fed by a residual/Jacobian provider, reporting the provider's count.

    Args:
        settings: :class:`~codesign_nlp.solvers.settings.SolverSettings`.
        name: Solver name written to results (``ipopt-fd``, ``ipopt-ad``).
        provider: A :class:`FiniteDifferenceJacobian` or
            :class:`AutomaticDifferentiationJacobian` (any
            :class:`~codesign_nlp.solvers.ipopt.JacobianProvider`).
        description: One line for the help text.
    """

    def __init__(self, settings: SolverSettings, name: str, provider, description: str = ""):
        self.provider = provider
        self.name = name
        self.description = description
        self.ipopt = IpoptSolver(settings, name=name, residual_and_jacobian=provider, description=description)

    def solve(self, nlp: NLP, x0: np.ndarray | None = None, observer: SolveObserver | None = None) -> SolveResult:
        """Ipopt's result, ``jacobian_evaluations`` counted by the provider."""
        return self.ipopt.solve(nlp, x0, observer)


def _make_ipopt_fd(settings: SolverSettings, nlp: NLP) -> IpoptWithJacobianProvider:
    return IpoptWithJacobianProvider(settings, "ipopt-fd", finite_difference_jacobian(nlp), IPOPT_FD_DESCRIPTION)


def _make_ipopt_ad(settings: SolverSettings, nlp: NLP) -> IpoptWithJacobianProvider:
    return IpoptWithJacobianProvider(
        settings, "ipopt-ad", automatic_differentiation_jacobian(nlp), IPOPT_AD_DESCRIPTION
    )


def register_jacobian_provider_solvers(registry: SolverRegistry) -> None:
    """Register ``ipopt-fd`` and ``ipopt-ad``."""
    registry.register("ipopt-fd", IPOPT_FD_DESCRIPTION, _make_ipopt_fd)
    registry.register("ipopt-ad", IPOPT_AD_DESCRIPTION, _make_ipopt_ad)
