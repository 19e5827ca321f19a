"""One NLP for every robot: arms on a fixed base and legged robots on a gait.

The problem's scenarios (:mod:`codesign_nlp.nlp.scenarios`) give the chains,
their samples and the base's motion; this class transcribes them into a
collocation-free B-spline NLP (variable layout in :mod:`codesign_nlp.nlp.base`).

Objective (thesis eq. 3.1.3 discretised as eq. 3.3.22, eq. 4.2.1)::

    effort(x) = sum_chains 1/2 w dt sum_j tau_j^T tau_j = 1/2 r(x)^T r(x),
    r = stack_chains sqrt(w dt) tau          (chain-major, sample, joint)

(``objective.kind = "joule"``: other torque-row factors, :mod:`codesign_nlp.nlp.actuators`;
``"positive_work"`` and ``"electrical"``: ``c^T x`` over a block of slack
variables ending x, :attr:`CodesignNLP.objective_linear`, with their power
rows as constraints, :mod:`codesign_nlp.nlp.energy`.)

Torques of chain l at sample t_j (docs/conventions.md): base velocity =
the scenario's base body twist ``V_b`` (none on a fixed base), base
acceleration ``a_0 = dV_b - (R_b^T g, 0)``, and, where the chain touches the
ground, the tip wrench of the contact force
(:mod:`codesign_nlp.nlp.contacts`): ``tau = ID - J_n^T F_tip``. Their
Jacobian comes from the recursive differential dynamics
(:func:`codesign_nlp.dynamics.chain.serial_chain_derivatives`): the design
derivative is ``dtau/dxi = (S_eta + Y D) E(xi)`` (thesis eq. 3.2.21), with
``D = dPhi/deta`` from the design rule and ``E = deta/dxi`` the
left-trivialised derivative of the design parametrisation, completed by the
chain rule through the tip wrench; the motion derivative goes through the
B-spline basis matrices (eq. 3.2.12): each sample depends on ``degree + 1``
control points only, and the Jacobian has a fixed sparsity.

Constraints, in row order:

1. per chain, its tracking bands, singularity margins and joint limits
   (:class:`codesign_nlp.nlp.tracking.KinematicRows`, CasADi);
2. the friction pyramid of every stance sample, then, with a load ramp
   (``gait.force_ramp_duration``), the rate rows of the normal forces (both
   linear; :class:`codesign_nlp.nlp.contacts.ContactForces`);
3. per floating-base scenario, the trunk's Newton-Euler equation, 6 rows per
   sample (:class:`codesign_nlp.nlp.trunk.TrunkEquation`), with an analytic
   sparse Jacobian;
4. the actuator-limit, strength and energy-objective rows, where the problem
   has them.

:attr:`CodesignNLP.constraint_rows` (:class:`codesign_nlp.nlp.callbacks.StackedRows`)
is all of them in this order, ``g(x)`` and one sparse ``dg/dx`` of fixed
sparsity, which the solvers wrap as their external functions.

``constraint_hessian_function(x, lam)`` is the upper triangle of the
constraint part of Ipopt's ``hess_lag`` (the solver adds ``lam_f J_r^T
J_r``), chosen by :attr:`TranscriptionOptions.constraint_curvature
<codesign_nlp.nlp.options.TranscriptionOptions.constraint_curvature>`:
``"none"``, ``"kinematic"`` (exact Hessian of the tracking rows),
``"kinematic-convex"`` (its positive part per sample) or ``"full"`` (that plus
the trunk equation's exact Hessian, :class:`codesign_nlp.nlp.trunk_curvature.TrunkCurvature`).

Measured on laikago_quasistatic_legs.toml (+-30 % bounds; a loaded 2-core
machine, OPENBLAS_NUM_THREADS=1): ``"none"`` Solve_Succeeded in 36 iterations /
18 s (3.7 s once the machine was quiet), effort 1803.45 -> 956.37;
``"kinematic-convex"`` the same optimum in 131 iterations / 95 s;
``"kinematic"`` 279 iterations (old bounds) with an inertia correction at
every iteration and a worse local optimum (980.35 against 966.92 with pure
Gauss-Newton on the same old bounds); ``"full"`` the same optimum in 38
iterations / 142 s (then by forward differences of the analytic trunk
Jacobian; the exact trunk curvature has replaced them). The kinematic curvature ``lam^T d2p/dx2`` alone is
indefinite, and Ipopt's regularisation then (probably) damps the weakly-curved
force directions; so ``"auto"`` uses ``"none"`` with a trunk equation. On
laikago_quasistatic_free.toml (48 frame twists, most ending on a bound) only
``"full"`` converged (Solve_Succeeded, 255 iterations with the
finite-difference trunk curvature, 368 with the exact one, the same optimum
642.78); ``"none"`` stops at 500 iterations. On the fixed-base 2-R files the exact kinematic curvature
(``"auto"`` there) is what the published numbers use. A separate
:attr:`CodesignNLP.design_damping` (default 0) adds a constant to the design
block's diagonal of the Hessian approximation (steps in weakly-curved design
directions are damped; the solution is unchanged).
"""

from __future__ import annotations

import types
import warnings
from dataclasses import dataclass, field
from functools import cached_property
from typing import Mapping, Sequence

import casadi as ca
import numpy as np
import scipy.sparse as sp

from codesign_nlp.dynamics.chain import (
    ChainBodies,
    chain_derivatives,
    chain_frames,
    chain_inverse_dynamics,
    spatial_inertia_matrix,
)
from codesign_nlp.exceptions import InputShapeError, TranscriptionError
from codesign_nlp.model.design import Design
from codesign_nlp.model.kinematics import track_positions
from codesign_nlp.model.tube import TubeRule
from codesign_nlp.nlp.actuators import ActuatorRows
from codesign_nlp.nlp.banded import BandedSystem
from codesign_nlp.nlp.base import ChainTranscription, Scenario
from codesign_nlp.nlp.callbacks import FixedPattern, RowBlock, StackedRows, buffer_input, write_buffer
from codesign_nlp.nlp.contacts import ContactForces, TipWrench, tip_wrench
from codesign_nlp.nlp.effort_curvature import EffortCurvature
from codesign_nlp.nlp.energy import POWER_OBJECTIVES, PowerRows
from codesign_nlp.nlp.options import TranscriptionOptions
from codesign_nlp.nlp.quadrature import dense_rule, gauss_rule, sample_rule
from codesign_nlp.nlp.scenarios import build_scenarios
from codesign_nlp.nlp.singularity import position_jacobians, singularity_measure
from codesign_nlp.nlp.strength import StrengthRows
from codesign_nlp.nlp.tracking import KinematicRows, basis_window, window_rows
from codesign_nlp.nlp.trunk import TrunkEquation
from codesign_nlp.nlp.trunk_curvature import TrunkCurvature

__all__ = [
    "CodesignNLP",
    "Evaluation",
]

_ACTUATOR_METRICS = (
    "objective_kind", "gear_ratios", "armature_kg_m2", "joule_energy_j", "positive_work_j", "electrical_energy_j",
    "torque_effort", "peak_motor_torque_nm", "peak_torque_ratio_max", "peak_motor_speed_rad_s",
    "motor_speed_ratio_max",
)
_TUBE_METRICS = ("tube_sections_m", "tube_masses_kg", "stress_ratio_max")


@dataclass(frozen=True)
class Evaluation:
    """Everything the dynamics give at one x (cached by :meth:`CodesignNLP.evaluate`).

    Attributes:
        residual: (n_residuals,) ``r``: the torque rows [N m s^0.5], then the
            regularisation rows (if any).
        residual_jacobian: Sparse ``dr/dx``.
        trunk: Per trunk equation, (6 N,) its residual (2) [N, N m].
        trunk_jacobians: Per trunk equation, sparse ``dh/dx``.
        torques: Per chain, (M, n) joint torques at its effort points [N m]
            (the samples unless ``objective.quadrature = "gauss"``; with
            actuators the reflected rotor inertia included).
        limits: (n_limit,) the actuator limit rows: motor torques ``tau / N``
            [N m] of the peak-torque rows, then motor speeds ``N dq`` [rad/s]
            (empty without them).
        limits_jacobian: Sparse ``d limits / dx``, or None.
        strength: (n_strength,) the tubes' stress ratios ``sigma / sigma_allow``
            (:mod:`codesign_nlp.nlp.strength`; empty without them).
        strength_jacobian: Sparse ``d strength / dx``, or None.
        power_rows: (n_power,) the energy objective's rows ``s - c P``
            (:mod:`codesign_nlp.nlp.energy`; empty without them).
        power_jacobian: Sparse ``d power_rows / dx``, or None.
        power_terms: Per chain, its :class:`~codesign_nlp.nlp.energy.PowerTerms`
            (empty without an energy objective).
    """

    residual: np.ndarray
    residual_jacobian: sp.csc_matrix
    trunk: tuple[np.ndarray, ...]
    trunk_jacobians: tuple[sp.csc_matrix, ...]
    torques: tuple[np.ndarray, ...]
    limits: np.ndarray
    limits_jacobian: sp.csc_matrix | None
    strength: np.ndarray = field(default_factory=lambda: np.zeros(0))
    strength_jacobian: sp.csc_matrix | None = None
    power_rows: np.ndarray = field(default_factory=lambda: np.zeros(0))
    power_jacobian: sp.csc_matrix | None = None
    power_terms: tuple = ()


def _through_basis(blocks: Sequence[np.ndarray], basis: np.ndarray) -> np.ndarray:
    """Derivatives in (q, dq, ddq) carried to the control points of each point's window (eq. 3.2.12).

    ``out[j, r, m, i] = sum_d blocks[d][j, r, i] N_d[j, m]``: row r's derivative
    in control point m of joint i, as one batched product.

    Args:
        blocks: Three (N, rows, n) derivatives in q, dq and ddq at N points.
        basis: (3, N, p1) value, velocity and acceleration basis of the points' windows.

    Returns:
        (N, rows, p1, n) array.
    """
    stacked = np.stack(blocks, axis=-1)  # (N, rows, n, 3)
    return (stacked @ basis.transpose(1, 0, 2)[:, None]).transpose(0, 1, 3, 2)


@dataclass(frozen=True, eq=False)
class _DesignPoint:
    """The design at one value of the frame and rule variables, and what the dynamics of every chain needs of it.

    Built once per design point (:meth:`CodesignNLP._design_point`): a
    solver's trial point and its Jacobian at the same x, and the tasks that
    share a chain, then reuse the design, its link inertias and the checked
    :class:`~codesign_nlp.dynamics.chain.ChainBodies`.
    """

    values: np.ndarray  # x[: n_frame_design + n_rule_design], the design variables it was built at
    design: Design
    rule: object  # the DesignRule with its own variables at their values
    phi_all: np.ndarray  # (n_joints, 10) link inertias, base frame
    bodies: Mapping[tuple[str, ...], ChainBodies]  # chain (joint names) -> its checked screws and inertias


@dataclass(frozen=True)
class _DesignTerms:
    """What every chain shares at one design (see :meth:`CodesignNLP._design_terms`)."""

    point: _DesignPoint  # the design, its link inertias and the chains' checked bodies
    dphi_all: np.ndarray  # (n_joints, 10, 6 nf + n_p) the link inertias' derivative D, then d/d(rule variables)
    eta_jac: np.ndarray  # (6 nf + n_p, n_frame_design + n_p) blockdiag(E(xi), 1)
    trunk_h: list  # per trunk equation, (N, 6) the trunk's own terms
    trunk_s: list  # per trunk equation, (N, 6, 6 nf + n_p) their design derivative
    factors: tuple | None = None  # the tubes' bending factors and their derivative (with strength rows)

    @property
    def design(self) -> Design:
        return self.point.design

    @property
    def phi_all(self) -> np.ndarray:
        """(n_joints, 10) link inertias, base frame."""
        return self.point.phi_all


@dataclass(frozen=True)
class _ChainTerms:
    """One chain's share of an :class:`Evaluation` (design columns before ``E(xi)``)."""

    inputs: np.ndarray  # everything these terms depend on (:meth:`CodesignNLP._chain_inputs`)
    tau: np.ndarray  # (N, n) [N m] joint torques (armature included)
    rows: np.ndarray  # (N, n) the objective's torque rows
    scale: np.ndarray  # (N, 1, 1) sqrt(w w_q) at the effort points
    s_tau: np.ndarray  # (N, n, 6 nf) scaled d tau / d eta_frames
    d_motion: np.ndarray  # (N, n, p1, n) scaled d tau / d control points
    force_block: np.ndarray | None  # scaled d tau / d stance forces
    base_wrench: np.ndarray  # (N, 6)
    s_base: np.ndarray | None  # (N, 6, 6 nf) d F_0 / d eta_frames (chains of a trunk equation)
    trunk_blocks: list  # d F_0 / d control points, d F_0 / d forces
    gear: np.ndarray | None = None  # (N, n, n_gear) d rows / d gear ratios (with actuators)
    peak: object | None = None  # JointRows of the peak-torque rows (with actuators)
    speed: tuple | None = None  # motor-speed rows, their motion and gear blocks (with actuators)
    strength: object | None = None  # StrengthBlocks of the strength rows (with allowable_stress)
    power: object | None = None  # PowerTerms of an energy objective


class _ConstraintHessian(ca.Callback):
    """Upper triangle of the constraint curvature ``(x, lam) -> (n, n)``, fixed sparsity."""

    def __init__(self, nlp: "CodesignNLP"):
        ca.Callback.__init__(self)
        self.nlp = nlp
        self.construct("constraints_hess", {})

    def get_n_in(self):
        return 2

    def get_n_out(self):
        return 1

    def get_sparsity_in(self, i):
        n = self.nlp.n_variables if i == 0 else self.nlp.constraint_lower.size
        return ca.Sparsity.dense(n, 1)

    def get_sparsity_out(self, i):
        return self.nlp.constraint_hessian_sparsity

    def has_eval_buffer(self):
        return True

    def eval_buffer(self, arg, res):
        write_buffer(res[0], self.nlp.constraint_hessian_values(buffer_input(arg[0]),
                                                                buffer_input(arg[1])))
        return 0


def _stacked_product(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """``A @ B`` for a stack of matrices A (..., a, b) and one matrix B (b, c), as a single matrix product.

    NumPy's broadcast ``A @ B`` multiplies the stack one small matrix at a time;
    ``(A.reshape(-1, b) @ B).reshape(..., a, c)`` is the same product in one
    BLAS call (2-4x faster on the (161, 3-6, 30-100) blocks of a Laikago leg).
    """
    return (A.reshape(-1, A.shape[-1]) @ B).reshape(A.shape[:-1] + (B.shape[1],))


class CodesignNLP:
    """A co-design problem transcribed to an NLP (no solver options here).

    Args:
        problem: A loaded :class:`~codesign_nlp.problem.spec.Problem`.
        options: :class:`~codesign_nlp.nlp.options.TranscriptionOptions`
            (defaults if None).

    Attributes:
        tasks: One :class:`~codesign_nlp.nlp.base.ChainTranscription` per
            chain (a task of an arm, a leg of a legged robot), in x order.
        scenarios: The :class:`~codesign_nlp.nlp.base.Scenario` records.
        contacts: The contact-force component (None without stance samples).
        trunk_equations: One :class:`~codesign_nlp.nlp.trunk.TrunkEquation`
            per floating-base scenario.
        gait: The built gait of a ``[gait]`` problem, else None.
        constraint_curvature: The resolved curvature option.

    The numerical pieces (``residual_and_jacobian``, ``constraints``,
    ``constraint_jacobian``) are shared by every solver: Ipopt through CasADi
    and the projected-gradient baseline.
    """

    def __init__(self, problem, options: TranscriptionOptions | None = None):
        options = options or TranscriptionOptions()
        self.problem = problem
        self.options = options
        self.design0: Design = problem.build_design()
        self.rule = problem.build_design_rule()
        self.parametrization = problem.build_parametrization(self.design0)
        self.gravity = np.asarray(problem.gravity, dtype=float)
        self.n_frame_design = len(self.parametrization.names)
        self.n_rule_design = len(self.rule.parameter_names)  # the rule's own variables (tube sections)
        self.actuator_set = problem.build_actuators(self.n_frame_design + self.n_rule_design, self.design0)
        # frame variables, then the rule's variables, then gear ratios
        self.n_design = self.n_frame_design + self.n_rule_design + self.actuator_set.n_variables
        self.scenarios, self.tasks, self.n_variables, self.gait = build_scenarios(
            problem, self.design0, self.n_design
        )
        self._windows = [basis_window(chain.basis, chain.n_control) for chain in self.tasks]
        self._effort_windows = [basis_window(chain.effort_point_basis, chain.n_control) for chain in self.tasks]
        # (3, N, p1) value, velocity and acceleration basis of every effort point's window, read once
        self._effort_window_bases = [
            np.take_along_axis(chain.effort_point_basis, (start[:, None] + np.arange(p1))[None], axis=2)
            for chain, (start, p1) in zip(self.tasks, self._effort_windows)
        ]
        # an energy objective (positive work, electrical): one slack per power group, a block ending x
        self.power = None
        if problem.objective.kind in POWER_OBJECTIVES:
            self.power = PowerRows(self.actuator_set, problem.objective.kind, problem.objective.regeneration_efficiency,
                                   self.tasks, self._effort_windows, self.n_design, self.n_variables)
            self.n_variables += self.power.n_slacks
        self.objective_linear = None if self.power is None else self.power.objective_gradient(self.n_variables)
        self.has_contacts = any(chain.has_contact for chain in self.tasks)
        self.has_trunk_equation = any(s.trunk_equation for s in self.scenarios)
        self.constraint_curvature = options.resolved_curvature(self.has_trunk_equation)
        self.contacts = (
            ContactForces(self.tasks, self.n_variables, problem.constraints.friction_coefficient,
                          self.initial_weight())
            if self.has_contacts else None
        )
        self._frame_index = {name: i for i, name in enumerate(self.design0.names)}
        # the bases as sparse matrices (a B-spline value has k + 1 nonzeros): motions in O(points), not
        # O(points x control points) (a refined level has many of both); the value, velocity and acceleration
        # rows stacked in one CSR matrix, one product per motion (a row's product does not depend on the
        # rows around it: the same numbers as three products)
        self._sparse_bases = {}  # id -> (basis, CSR); legs share one basis
        for chain, window, effort_window in zip(self.tasks, self._windows, self._effort_windows):
            for basis, (start, p1) in ((chain.basis, window), (chain.effort_point_basis, effort_window)):
                if id(basis) not in self._sparse_bases:
                    self._sparse_bases[id(basis)] = (basis, window_rows(basis, start, p1))
        self.regularization = float(problem.objective.regularization)
        self.has_actuators = bool(problem.actuators)
        self.actuators = ActuatorRows(
            self.actuator_set, problem.objective.kind, self.tasks, self._effort_windows, self.n_design,
            self.n_variables, problem.constraints.peak_torque, problem.constraints.motor_speed,
            problem.objective.regeneration_efficiency,
            np.sqrt(problem.objective.torque_regularization) if self.power is not None else 1.0,
        ) if self.has_actuators else None
        self.strength = None
        if problem.constraints.allowable_stress is not None:
            if not isinstance(self.rule, TubeRule):
                raise TranscriptionError("constraints.allowable_stress needs the tube design rule")
            self.strength = StrengthRows(self.rule, self.design0, problem.constraints.allowable_stress, self.tasks,
                                         self._effort_windows, self.n_design, self.n_variables, self.n_frame_design)
        self.trunk_equations = [
            TrunkEquation(s, [self.tasks[k] for k in s.chains], self.n_frame_design + self.n_rule_design,
                          self.n_variables,
                          [self._windows[k] for k in s.chains])
            for s in self.scenarios if s.trunk_equation
        ]
        self._trunk_of_scenario = {}
        for t, trunk in enumerate(self.trunk_equations):
            self._trunk_of_scenario[self.scenarios.index(trunk.scenario)] = t
        self._rule_cache: dict = {}
        # files on the Gauss rule start inside the band; the thesis files (sample rule) keep the thesis's
        # least-squares fit, whose effort is the thesis's initial number
        self.feasible_start = problem.objective.quadrature == "gauss"
        self._fixed_design: np.ndarray | None = None  # set by fix_design
        self.design_damping = 0.0
        self.hessian_evaluations = 0
        self.jacobian_evaluations = 0
        self._cache_x: np.ndarray | None = None
        self._cache: Evaluation | None = None
        self._cache_terms: tuple[_DesignTerms, list[_ChainTerms]] | None = None
        self._values_x: np.ndarray | None = None
        self._values: tuple[np.ndarray, tuple[np.ndarray, ...]] | None = None
        self._last_design_point: _DesignPoint | None = None
        self._trial_values: dict[str, np.ndarray] = {}
        self._build_residual_pattern()
        self._build_constraints()
        self._build_constraint_hessian()

    def initial_weight(self) -> float:
        """``|g|`` times the total mass (base body and every link) of the initial design [N]: the ``W`` of the
        legs' load ramp (:mod:`codesign_nlp.nlp.contacts`)."""
        base = self.rule.base_inertia(self.design0)
        mass = float(np.sum(self.rule.link_inertias(self.design0)[:, 0])) + (0.0 if base is None else float(base[0]))
        return float(np.linalg.norm(self.gravity)) * mass

    # ------------------------------------------------------------ unpacking
    def check_shape(self, x: np.ndarray) -> np.ndarray:
        """x as a float vector of the right length, or InputShapeError."""
        x = np.asarray(x, dtype=float).ravel()
        if x.shape != (self.n_variables,):
            raise InputShapeError(f"x has {x.size} entries, the NLP has {self.n_variables} variables")
        if not np.all(np.isfinite(x)):
            raise InputShapeError("x holds NaN or inf")
        return x

    def design_values(self, x: np.ndarray) -> np.ndarray:
        """The reduced design variables xi of the frames (the gear ratios follow them in x)."""
        return np.asarray(x)[: self.n_frame_design]

    def gear_ratios(self, x: np.ndarray) -> dict[str, float]:
        """Actuator name -> gear ratio at x [-] (empty without ``[[actuators]]``)."""
        return self.actuator_set.ratio_by_actuator(x)

    def design(self, x: np.ndarray) -> Design:
        """The design at x."""
        return self.parametrization.design(self.design_values(x))

    def rule_values(self, x: np.ndarray) -> np.ndarray:
        """The design rule's own variables at x (tube radii and wall thicknesses [m]; empty for other rules)."""
        return np.asarray(x)[self.n_frame_design : self.n_frame_design + self.n_rule_design]

    def rule_at(self, x: np.ndarray):
        """The design rule with its own variables at their values in x."""
        return self.rule.with_parameters(self.rule_values(x))

    def _design_point(self, x: np.ndarray) -> _DesignPoint:
        """The :class:`_DesignPoint` of x's frame and rule variables (kept for the last ones)."""
        values = np.asarray(x)[: self.n_frame_design + self.n_rule_design]
        point = self._last_design_point
        if point is not None and np.array_equal(values, point.values):
            return point
        design = self.design(x)
        rule = self.rule_at(x)
        phi_all = rule.link_inertias(design)
        bodies = {}
        for task in self.tasks:
            if task.chain not in bodies:
                bodies[task.chain] = ChainBodies.checked(design.screws(task.chain), phi_all[list(task.joint_indices)])
        point = _DesignPoint(values.copy(), design, rule, phi_all, types.MappingProxyType(bodies))
        self._last_design_point = point
        return point

    def control_points(self, x: np.ndarray, task: ChainTranscription) -> np.ndarray:
        """(n_control, n_joints) control points of a chain."""
        return np.asarray(x)[task.offset : task.offset + task.n_variables].reshape(task.n_control, task.n_joints)

    def motion(self, x: np.ndarray, task: ChainTranscription) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Sampled (q, dq, ddq) of a chain, each (N, n_joints) [rad, rad/s, rad/s^2] (eq. 3.2.10)."""
        return self._basis_products(task.basis, self.control_points(x, task))

    def forces(self, x: np.ndarray, task: ChainTranscription) -> np.ndarray:
        """(N, 3) world ground reaction force on the chain's end-effector at every sample [N] (zero in swing)."""
        if self.contacts is None:
            return np.zeros((len(task.times), 3))
        return self.contacts.forces(x, task)

    def scenario_of(self, task: ChainTranscription) -> Scenario:
        """The scenario a chain belongs to."""
        return self.scenarios[task.scenario]

    # -------------------------------------------------------- initial guess
    def initial_guess(self) -> np.ndarray:
        """x0: initial design; per chain IK at the samples + B-spline fit (refined inside the band by
        :meth:`fit_inside_band` when :attr:`feasible_start`); least-torque stance forces.

        The forces at every sample minimise ``sum_chains |tau|^2`` of the
        fitted motion subject to the trunk equation and the friction pyramid
        (:meth:`codesign_nlp.nlp.trunk.TrunkEquation.least_torque_forces`).

        Raises:
            UnreachableTaskError: a reference sample the initial design
                cannot reach (names the task or leg and the sample).
        """
        x0 = np.zeros(self.n_variables)
        x0[: self.n_frame_design] = self.parametrization.initial
        x0[self.n_frame_design : self.n_frame_design + self.n_rule_design] = self.rule.parameter_values
        x0[self.n_frame_design + self.n_rule_design : self.n_design] = self.actuator_set.initial
        design = self.design0
        model = design.to_model(self.rule.joint_inertias(design))
        for task in self.tasks:
            seed = np.zeros(model.nq)
            if task.initial_q.size:
                seed[list(task.joint_indices)[: task.initial_q.size]] = task.initial_q
            q = track_positions(
                model, task.end_effector, task.reference, seed, axes=task.axes,
                task_name=task.label, times=task.times,
            )[:, list(task.joint_indices)]
            control, *_ = np.linalg.lstsq(task.basis[0], q, rcond=None)  # eq. 3.2.14
            x0[task.offset : task.offset + task.n_variables] = control.ravel()
            for joint in self.ineffective_joints(design, task, task.basis[0] @ control):
                warnings.warn(
                    f"{task.label}: joint '{joint}' does not move the tracked frame '{task.end_effector}' anywhere "
                    "on the initial path (its task-Jacobian column is zero); only objective.regularization "
                    "keeps it still", RuntimeWarning, stacklevel=2,
                )
        if self.feasible_start:
            x0 = self.fit_inside_band(x0)
        for trunk in self.trunk_equations:
            self._initial_forces(x0, trunk)
        return self._set_slacks(x0)

    def fit_inside_band(self, x: np.ndarray, max_iterations: int = 30, target: float = 0.5, *,
                        sparse: bool = False) -> np.ndarray:
        """Refine the control points until every kinematic row holds (the design and forces unchanged).

        Levenberg-Marquardt on the violation of the narrowed bounds ``v = g -
        clip(g, z + target (lo - z), z + target (hi - z))`` with ``z`` the
        bound nearest to 0 (0 itself for tracking and orientation rows), over
        the tracking, orientation and joint-limit rows (not the singularity
        margin's, which the design must meet); a step is taken only if it
        lowers ``|v|``, and the refinement stops as soon as every row is
        inside its own bounds.

        Args:
            x: The point (its design and forces are kept).
            max_iterations: Most Levenberg-Marquardt steps.
            target: Fraction of the band the violated rows are pulled into.
            sparse: Solve the steps' normal equations in their band
                (:class:`~codesign_nlp.nlp.banded.BandedSystem`: banded Cholesky) on the rows' per-point
                values and Jacobian (:meth:`KinematicRows.values`,
                :meth:`KinematicRows.jacobian`; the refinement's large NLPs,
                where the dense solve costs seconds per step);
                False (default): the dense solve on CasADi's Jacobian, the
                initial guess's, whose results the shipped files pin.

        Returns:
            The refined x. Warns (``RuntimeWarning``) naming the rows that
            still miss and suggesting more control points when it cannot
            fit.
        """
        x = np.array(x, dtype=float)
        rows = self.kinematic_rows.n_rows
        lower, upper = self.constraint_lower[:rows], self.constraint_upper[:rows]
        zero = np.clip(0.0, lower, upper)
        narrow_lower, narrow_upper = zero + target * (lower - zero), zero + target * (upper - zero)
        margin = self.kinematic_rows.margin_rows
        narrow_lower[margin], narrow_upper[margin] = -np.inf, np.inf
        motion = np.concatenate([np.arange(t.offset, t.offset + t.n_variables) for t in self.tasks])
        def rows_at(y):  # sparse: the solver's per-chain rows (equal to the expression's to rounding)
            return (self.kinematic_rows.values(y) if sparse
                    else self.kinematic_constraint_function(y).full().ravel()[:rows])

        def violation_at(y):
            g = rows_at(y)
            return g, g - np.clip(g, narrow_lower, narrow_upper)

        damping = 1e-6
        g, violation = violation_at(x)
        for _ in range(max_iterations):
            if np.all((g >= lower) & (g <= upper) | margin):
                return x
            J = (self.kinematic_rows.jacobian(self.tasks, x).tocsc() if sparse  # the per-point Jacobian
                 else self.kinematic_jacobian_function(x).sparse()[:rows])[:, motion].tocsc()
            active = np.flatnonzero(violation != 0.0)
            Ja = J[active]
            A = BandedSystem(Ja.T @ Ja) if sparse else (Ja.T @ Ja).toarray()
            b = Ja.T @ violation[active]
            merit = float(violation @ violation)
            while damping < 1e6:  # Levenberg-Marquardt: accept a step only if the violation decreases
                trial = x.copy()
                if sparse:
                    step = A.solve(damping * (1.0 + A.matrix.diagonal()), b)
                else:
                    step = np.linalg.solve(A + damping * np.diag(1.0 + np.diag(A)), b)
                trial[motion] -= step
                g_trial, v_trial = violation_at(trial)
                if float(v_trial @ v_trial) < merit:
                    x, g, violation, damping = trial, g_trial, v_trial, max(damping / 10.0, 1e-9)
                    break
                damping *= 10.0
            else:
                break
        g = rows_at(x)
        missing = [self.constraint_names[i] for i in np.flatnonzero(((g < lower) | (g > upper)) & ~margin)]
        if missing:
            suggestion = {t.label: min(len(t.times), int(np.ceil(1.5 * t.n_control))) for t in self.tasks}
            warnings.warn(
                f"the initial motion cannot be fitted inside the band: {len(missing)} rows miss "
                f"({', '.join(missing[:5])}{', ...' if len(missing) > 5 else ''}); try more control points "
                f"(n_control: {suggestion})", RuntimeWarning, stacklevel=2,
            )
        return x

    @staticmethod
    def ineffective_joints(design: Design, task: ChainTranscription, q: np.ndarray, step: float = 1e-6,
                           threshold: float = 1e-9) -> list[str]:
        """Joints whose column of the tracked-axis position Jacobian ``dp_a/dq_i`` is zero at every sample
        (none when the chain's orientation is tracked).

        Args:
            design: The design.
            task: The chain.
            q: (N, n) joint angles along the path [rad].
            step: Central-difference step [rad].
            threshold: Largest ``|dp_a/dq_i|`` [m/rad] still counted as zero.
        """
        if task.orientation is not None:  # every revolute joint turns the tool
            return []
        screws = design.screws(task.chain)
        tip = np.append(design[task.end_effector].position, 1.0)
        axes = list(task.axes)
        out = []
        for i, name in enumerate(task.chain):
            delta = np.zeros(task.n_joints)
            delta[i] = step
            plus = (chain_frames(screws, q + delta)[:, -1] @ tip)[:, axes]
            minus = (chain_frames(screws, q - delta)[:, -1] @ tip)[:, axes]
            if np.abs(plus - minus).max() / (2 * step) <= threshold:
                out.append(name)
        return out

    def with_least_torque_forces(self, x: np.ndarray) -> np.ndarray:
        """A copy of x whose stance forces are the least-torque distribution of its design and motion.

        Per sample, the forces of :meth:`codesign_nlp.nlp.trunk.TrunkEquation.least_torque_forces`
        (the trunk equation and the friction pyramid hold); x unchanged for a
        robot without a trunk equation. A warm start whose motion came from
        elsewhere (e.g. a coarser discretisation) gets consistent forces.
        """
        x = np.array(self.check_shape(x), dtype=float)
        for trunk in self.trunk_equations:
            self._initial_forces(x, trunk)
        return self._set_slacks(x)

    def _set_slacks(self, x: np.ndarray) -> np.ndarray:
        """x with the energy objective's slacks at ``max(P, eta P)`` of its powers (in place; x unchanged
        without an energy objective)."""
        if self.power is not None:
            powers = [self.power.powers(x, task, self._torques_at(x, task, task.effort_basis),
                                        self.effort_motion(x, task)[1]) for task in self.tasks]
            x[self.power.slack_offset : self.power.slack_offset + self.power.n_slacks] = self.power.slack_values(powers)
        return x

    def _initial_forces(self, x: np.ndarray, trunk: TrunkEquation) -> None:
        """Fill the force entries of one trunk equation's chains with the least-torque distribution (in place)."""
        point = self._design_point(x)
        design = point.design
        scenario = trunk.scenario
        h0 = trunk.trunk_terms(point.rule.base_inertia(design))[0]
        tau0, K_tau, K_base = [], [], []
        for task in trunk.chains:
            q, dq, ddq = self.motion(x, task)
            out = chain_derivatives(point.bodies[task.chain], q, dq, ddq, scenario.base_acceleration,
                                    scenario.base_velocity)
            h0 = h0 + out.base_wrench
            tip = TipWrench.at(design, task, q, np.zeros((len(q), 3)), scenario.base_rotation)
            tau0.append(out.tau)
            K_tau.append(out.tip_jacobian @ tip.d_force)
            K_base.append(out.base_wrench_tip_jacobian @ tip.d_force)
        limits = [self.contacts.normal_force_limits(task) for task in trunk.chains]
        forces = trunk.least_torque_forces(h0, tau0, K_tau, K_base, self.contacts.friction_coefficient, limits)
        for task, f in zip(trunk.chains, forces):
            if task.has_contact:
                x[task.force_offset : task.force_offset + task.n_forces] = f[task.stance_samples].ravel()

    def fix_design(self, values: np.ndarray) -> np.ndarray:
        """Pin the design variables at ``values`` and return a start point for that design.

        From then on :meth:`bounds` has ``lower = upper = values`` on the
        design entries, so a solver optimises the motion (and the stance
        forces) of that one design on this NLP's own paths and gait: the
        gait stays the one built from the initial design (used to evaluate a
        published final design in this setup).

        Args:
            values: (n_frame_design,) frame design variables xi [m, rad], inside the
                problem's design bounds.

        Returns:
            x: :meth:`initial_guess` with the design entries set to values,
            its control points refitted inside the band for that design
            (:meth:`fit_inside_band`) and least-torque stance forces.

        Raises:
            InputShapeError: values of the wrong length, not finite, or
                outside the design bounds.
        """
        values = np.asarray(values, dtype=float).ravel()
        if values.shape != (self.n_frame_design,) or not np.all(np.isfinite(values)):
            raise InputShapeError(f"fix_design needs {self.n_frame_design} finite design values, got {values.tolist()}")
        lower, upper = self.parametrization.lower, self.parametrization.upper
        outside = [self.parametrization.names[i] for i in np.flatnonzero((values < lower) | (values > upper))]
        if outside:
            raise InputShapeError(f"fix_design: values outside the design bounds of {outside}")
        x = self.initial_guess()
        x[: self.n_frame_design] = values
        x = self.fit_inside_band(x)
        for trunk in self.trunk_equations:
            self._initial_forces(x, trunk)
        self._fixed_design = values.copy()
        return self._set_slacks(x)

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Variable bounds: design bounds (or the values of :meth:`fix_design`), control points free,
        ``f_z >= 0`` (eq. 4.2.1)."""
        lower = np.full(self.n_variables, -np.inf)
        upper = np.full(self.n_variables, np.inf)
        lower[: self.n_frame_design] = self.parametrization.lower
        upper[: self.n_frame_design] = self.parametrization.upper
        rule_lower, rule_upper = self.rule.parameter_bounds
        nr = self.n_frame_design + self.n_rule_design
        lower[self.n_frame_design : nr], upper[self.n_frame_design : nr] = rule_lower, rule_upper
        lower[nr : self.n_design] = self.actuator_set.lower
        upper[nr : self.n_design] = self.actuator_set.upper
        if self._fixed_design is not None:
            lower[: self.n_frame_design] = upper[: self.n_frame_design] = self._fixed_design
        if self.contacts is not None:
            self.contacts.apply_bounds(lower, upper)
        if self.power is not None:
            lower[self.power.slack_offset :] = self.power.slack_lower
        return lower, upper

    # ------------------------------------------------------------- dynamics
    def _build_residual_pattern(self) -> None:
        """Fixed (row, col) pattern of dr/dx: per chain design (dense), motion window, stance forces; then the
        regularisation rows (motion window) of every chain when :attr:`regularization` > 0."""
        nd = self.n_design
        n_torque = sum(t.n_effort_points * t.n_joints for t in self.tasks)
        n_regular = 2 * n_torque if self.regularization > 0.0 else 0
        pattern = FixedPattern(n_torque + n_regular, self.n_variables)
        row0 = 0
        self._chain_rows = []
        motion_columns = []
        for task, (start, p1) in zip(self.tasks, self._effort_windows):
            M, n = task.n_effort_points, task.n_joints
            rows = row0 + np.arange(M * n).reshape(M, n)
            m_idx = start[:, None] + np.arange(p1)[None, :]  # (M, p1)
            motion_cols = task.offset + m_idx[:, :, None] * n + np.arange(n)[None, None, :]  # (M, p1, n)
            motion_columns.append(motion_cols)
            pattern.add(rows[:, :, None], np.arange(nd)[None, None, :])
            pattern.add(rows[:, :, None, None], motion_cols[:, None, :, :])
            if task.has_contact:  # legged chains: the effort points are the samples
                force_cols = task.force_offset + np.arange(task.n_forces).reshape(-1, 3)  # (S, 3)
                pattern.add(rows[task.stance_samples][:, :, None], force_cols[:, None, :])
            self._chain_rows.append(row0)
            row0 += M * n
        self.n_torque_residuals = row0
        if n_regular:
            for task, motion_cols in zip(self.tasks, motion_columns):
                M, n = task.n_effort_points, task.n_joints
                rows = row0 + np.arange(2 * M * n).reshape(2, M, n, 1)  # (derivative, point, joint)
                pattern.add(rows, motion_cols.transpose(0, 2, 1)[None])  # (2, M, n, p1)
                row0 += 2 * M * n
            self._regularization_values = self._regularization_jacobian_values()
        pattern.finish()
        self._residual_pattern = pattern
        self.n_residuals = row0
        self.residual_sparsity = pattern.sparsity

    def _regularization_jacobian_values(self) -> list[np.ndarray]:
        """Constant Jacobian blocks of the regularisation rows ``sqrt(rho w_q) d^d q_i(t_q) / d c_m,i``, d = 1, 2."""
        blocks = []
        for task, window_basis in zip(self.tasks, self._effort_window_bases):
            _, M, p1 = window_basis.shape
            scale = np.sqrt(self.regularization * task.effort_rule.weights)[:, None]
            value = scale * window_basis[1:]  # (2, M, p1): velocity and acceleration
            blocks.append(np.broadcast_to(value[:, :, None, :], (2, M, task.n_joints, p1)).copy())
        return blocks

    def _regularization_residual(self, x: np.ndarray) -> list[np.ndarray]:
        """Per chain the (2, M, n) regularisation rows ``sqrt(rho w_q) (dq(t_q), ddq(t_q))`` [rad s^-0.5, ...]."""
        out = []
        for task in self.tasks:
            c = self.control_points(x, task)
            scale = np.sqrt(self.regularization * task.effort_rule.weights)[:, None]
            basis = task.effort_point_basis
            out.append(np.stack([scale * (basis[d] @ c) for d in (1, 2)]))
        return out

    def evaluate(self, x: np.ndarray) -> Evaluation:
        """Torque residuals, trunk equations and their Jacobians at x (cached for the last x)."""
        x = self.check_shape(x)
        if self._cache_x is not None and np.array_equal(x, self._cache_x):
            return self._cache
        self.jacobian_evaluations += 1
        design_terms = self._design_terms(x)
        chain_terms = [self._chain_terms(x, design_terms, k) for k in range(len(self.tasks))]
        evaluation = self._assemble(x, design_terms, chain_terms)
        self._cache_x = x.copy()
        self._cache = evaluation
        self._cache_terms = (design_terms, chain_terms)
        return evaluation

    def _design_terms(self, x: np.ndarray) -> _DesignTerms:
        """What every chain shares at x: the design, the rule's inertias and derivatives, the trunk's own terms."""
        xi = self.design_values(x)
        point = self._design_point(x)
        design, rule = point.design, point.rule
        n_p = self.n_rule_design
        trunk_h, trunk_s = [], []
        if self.trunk_equations:
            phi_base = rule.base_inertia(design)
            dphi_base = rule.base_inertia_derivative(design)  # the base body never depends on the rule's variables
            dphi_base = np.concatenate([dphi_base, np.zeros((dphi_base.shape[0], n_p))], axis=1)
            for trunk in self.trunk_equations:
                h, Y_base = trunk.trunk_terms(phi_base)
                trunk_h.append(h)
                trunk_s.append(_stacked_product(Y_base, dphi_base))  # (N, 6, nf6 + n_p)
        E = self.parametrization.eta_jacobian(xi)  # (6 nf, n_frame_design)
        eta_jac = np.zeros((E.shape[0] + n_p, E.shape[1] + n_p))
        eta_jac[: E.shape[0], : E.shape[1]] = E
        eta_jac[E.shape[0] :, E.shape[1] :] = np.eye(n_p)
        dphi = np.concatenate(
            [rule.link_inertias_derivative(design), rule.link_inertias_parameter_derivative(design)], axis=2
        )  # (n_joints, 10, 6 nf + n_p)
        return _DesignTerms(
            point,
            dphi,
            eta_jac,
            trunk_h,
            trunk_s,
            rule.bending_factors(design) if self.strength is not None else None,
        )

    def _chain_inputs(self, x: np.ndarray, terms: _DesignTerms, k: int) -> np.ndarray:
        """Everything chain k's terms depend on, flattened (equal inputs give equal :class:`_ChainTerms`)."""
        task = self.tasks[k]
        idx = list(task.joint_indices)
        parts = [terms.design.placement(name).ravel() for name in task.chain + (task.end_effector,)]
        parts += [terms.phi_all[idx].ravel(), terms.dphi_all[idx].ravel(),
                  np.asarray(x)[self.n_frame_design : self.n_design],
                  np.asarray(x)[task.offset : task.offset + task.n_variables]]
        if task.has_contact:
            parts.append(np.asarray(x)[task.force_offset : task.force_offset + task.n_forces])
        return np.concatenate(parts)

    def _chain_terms(self, x: np.ndarray, terms: _DesignTerms, k: int) -> _ChainTerms:
        """Chain k's torques, residual Jacobian blocks and trunk-equation contributions (before ``E(xi)``)."""
        task = self.tasks[k]
        design, phi_all, dphi_all = terms.design, terms.phi_all, terms.dphi_all
        nf6 = terms.eta_jac.shape[0]
        scenario = self.scenarios[task.scenario]
        idx = list(task.joint_indices)
        n = task.n_joints
        q, dq, ddq = self.effort_motion(x, task)
        tip = None
        if task.has_contact:
            tip = TipWrench.at(design, task, q, self.contacts.forces(x, task), scenario.base_rotation)
        out = chain_derivatives(
            terms.point.bodies[task.chain], q, dq, ddq, scenario.base_acceleration, scenario.base_velocity,
            None if tip is None else tip.wrench,
        )
        scale = np.sqrt(task.weight * task.effort_rule.weights)[:, None, None]  # (N, 1, 1) sqrt(w w_q)
        jac = out.jacobian  # (N, n, 9n)
        # design: (S_eta scattered to frames + Y D) E (eq. 3.2.21), through the tip wrench where in contact
        eta_tau = jac[:, :, : 6 * n]
        if tip is not None:
            eta_tau = eta_tau + out.tip_jacobian @ tip.d_eta
        s_tau = _stacked_product(out.regressor, dphi_all[idx].reshape(10 * n, nf6))
        for a, name in enumerate(task.chain):
            f = self._frame_index[name]
            s_tau[:, :, 6 * f : 6 * f + 6] += eta_tau[:, :, 6 * a : 6 * a + 6]
        motion_tau = [jac[:, :, 6 * n + d * n : 6 * n + (d + 1) * n] for d in range(3)]
        if tip is not None:
            f = self._frame_index[task.end_effector]
            s_tau[:, :, 6 * f : 6 * f + 6] += out.tip_jacobian @ tip.d_foot
            d_q = tip.d_q(out.tip_jacobian)
            motion_tau[0] = motion_tau[0] + out.tip_jacobian @ d_q
        basis = self._effort_window_bases[k]  # (3, N, p1)
        d_motion = _through_basis(motion_tau, basis)  # (N, n, p1, n)
        gear, peak, speed, strength, power = None, None, None, None, None
        force = None if tip is None else (out.tip_jacobian @ tip.d_force)[task.stance_samples]  # unscaled
        # the joint torques with the armature and their unscaled blocks (strength and energy rows)
        joint = None
        if self.actuators is not None and (self.strength is not None or self.power is not None):
            joint = self.actuators.torque_rows(x, task, out.tau, ddq, s_tau, d_motion, force, basis[2])
        if self.strength is not None:
            blocks = ((out.tau, s_tau, d_motion, force, None) if joint is None
                      else (joint.rows, joint.eta, joint.motion, joint.force, joint.gear))
            strength = self.strength.blocks(*terms.factors, k, *blocks)
        if self.actuators is None:
            tau, rows = out.tau, scale[:, :, 0] * out.tau
            force_block = None if force is None else scale[task.stance_samples] * force
            s_tau, d_motion = scale * s_tau, scale[..., None] * d_motion
        else:
            blocks = (out.tau, ddq, scale, s_tau, d_motion, force, basis[2])
            if self.power is not None:
                power = self.power.terms(x, k, joint, dq, basis[1], terms.eta_jac)
            objective = self.actuators.rows(x, task, *blocks, peak=False)
            if self.actuators.has_peak_rows:
                peak = self.actuators.rows(x, task, *blocks, peak=True)
            if self.actuators.has_speed_rows:
                speed = self.actuators.speed_rows(x, task, dq, basis[1])
            tau = self.actuators.joint_torques(x, task, out.tau, ddq)
            rows, s_tau, d_motion, force_block, gear = (
                objective.rows, objective.eta, objective.motion, objective.force, objective.gear)
        s_base, trunk_blocks = None, []
        if task.scenario in self._trunk_of_scenario:
            eta_base = out.base_wrench_jacobian[:, :, : 6 * n]
            baseJ = out.base_wrench_tip_jacobian
            if tip is not None:
                eta_base = eta_base + baseJ @ tip.d_eta
            s_base = _stacked_product(out.base_wrench_regressor, dphi_all[idx].reshape(10 * n, nf6))
            for a, name in enumerate(task.chain):
                f = self._frame_index[name]
                s_base[:, :, 6 * f : 6 * f + 6] += eta_base[:, :, 6 * a : 6 * a + 6]
            jb = out.base_wrench_jacobian
            motion_base = [jb[:, :, 6 * n + d * n : 6 * n + (d + 1) * n] for d in range(3)]
            if tip is not None:
                f = self._frame_index[task.end_effector]
                s_base[:, :, 6 * f : 6 * f + 6] += baseJ @ tip.d_foot
                motion_base[0] = motion_base[0] + baseJ @ d_q
            trunk_blocks.append(_through_basis(motion_base, basis))
            if tip is not None:
                trunk_blocks.append((baseJ @ tip.d_force)[task.stance_samples])
        return _ChainTerms(
            self._chain_inputs(x, terms, k), tau, rows, scale, s_tau, d_motion, force_block,
            out.base_wrench, s_base, trunk_blocks, gear, peak, speed, strength, power,
        )

    def _assemble(self, x: np.ndarray, terms: _DesignTerms, chains: Sequence[_ChainTerms]) -> Evaluation:
        """The :class:`Evaluation` from the design terms and every chain's terms (eq. 3.2.21 with ``E(xi)``)."""
        eta_jac = terms.eta_jac
        values = []
        trunk_h = list(terms.trunk_h)
        trunk_s = list(terms.trunk_s)
        trunk_values = [[] for _ in self.trunk_equations]
        limit_values, strength_values = [], []
        for task, c in zip(self.tasks, chains):
            design_block = _stacked_product(c.s_tau, eta_jac)
            if c.gear is not None:
                design_block = np.concatenate([design_block, c.gear], axis=2)
            values += [design_block, c.d_motion]
            if c.force_block is not None:
                values.append(c.force_block)
            if c.peak is not None:
                limit_values += [np.concatenate([_stacked_product(c.peak.eta, eta_jac), c.peak.gear], axis=2),
                                 c.peak.motion]
                if c.peak.force is not None:
                    limit_values.append(c.peak.force)
            if c.strength is not None and c.strength.rows.shape[1]:
                strength_values += [
                    np.concatenate([_stacked_product(c.strength.eta, eta_jac), c.strength.gear], axis=2),
                    c.strength.motion,
                ]
                if c.strength.force is not None:
                    strength_values.append(c.strength.force)
        for c in chains:
            if c.speed is not None:
                limit_values += [c.speed[2], c.speed[1]]
            t = self._trunk_of_scenario.get(task.scenario)
            if t is not None:
                trunk_h[t] = trunk_h[t] + c.base_wrench
                trunk_s[t] = trunk_s[t] + c.s_base
                trunk_values[t] += c.trunk_blocks
        if self.regularization > 0.0:
            values += self._regularization_values
        J = self._residual_pattern.matrix(values)
        trunk_jacobians = tuple(
            trunk.pattern.matrix([_stacked_product(s, eta_jac)] + blocks)
            for trunk, s, blocks in zip(self.trunk_equations, trunk_s, trunk_values)
        )
        residual = [c.rows.ravel() for c in chains]
        if self.regularization > 0.0:
            residual += [r.ravel() for r in self._regularization_residual(x)]
        limits, limits_jacobian = np.zeros(0), None
        if limit_values:
            limits = np.concatenate([c.peak.rows.ravel() for c in chains if c.peak is not None]
                                    + [c.speed[0].ravel() for c in chains if c.speed is not None])
            limits_jacobian = self.actuators.limit_pattern.matrix(limit_values)
        strength, strength_jacobian = np.zeros(0), None
        if self.strength is not None:
            strength = np.concatenate([c.strength.rows.ravel() for c in chains])
            strength_jacobian = self.strength.pattern.matrix(strength_values)
        power_rows, power_jacobian, power_terms = np.zeros(0), None, ()
        if self.power is not None:
            power_terms = tuple(c.power for c in chains)
            power_rows = self.power.rows(x, [t.power for t in power_terms])
            power_jacobian = self._power_pattern.matrix(self.power.jacobian_values(power_terms))
        return Evaluation(
            np.concatenate(residual), J, tuple(h.ravel() for h in trunk_h), trunk_jacobians,
            tuple(c.tau for c in chains), limits, limits_jacobian, strength, strength_jacobian,
            power_rows, power_jacobian, power_terms,
        )

    def residual_and_jacobian(self, x: np.ndarray) -> tuple[np.ndarray, sp.csc_matrix]:
        """r(x) = stack_chains sqrt(w dt) tau and its sparse Jacobian dr/dx (fixed pattern).

        Returns:
            ``(r, J)`` with r of shape (n_residuals,) [N m s^0.5] and J a
            ``scipy.sparse.csc_matrix`` of shape (n_residuals, n_variables).
        """
        e = self.evaluate(x)
        return e.residual, e.residual_jacobian

    def residual(self, x: np.ndarray) -> np.ndarray:
        """r(x) alone (n_residuals,) [N m s^0.5]: torques only, no derivatives (Ipopt's trial points).

        Equal to ``residual_and_jacobian(x)[0]``; see :meth:`torque_values`.
        """
        return self.torque_values(x)[0]

    def torque_values(self, x: np.ndarray) -> tuple[np.ndarray, tuple[np.ndarray, ...], np.ndarray]:
        """``(r, h, m)``: the residual, every trunk equation (2) (6 N,) and the actuator limit rows (motor
        torques [N m], motor speeds [rad/s]; empty without actuators) from the torques alone.

        Algorithm 1 without derivatives (the base wrench ``F_0`` of every
        chain comes with its torques); the values of :meth:`evaluate` where
        it holds x, else computed and kept for the last x. A line search's
        trial points pay for these only; the Jacobians are computed when the
        solver asks for them.
        """
        x = self.check_shape(x)
        if self._cache_x is not None and np.array_equal(x, self._cache_x):
            return self._cache.residual, self._cache.trunk, self._cache.limits
        if self._values_x is not None and np.array_equal(x, self._values_x):
            return self._values
        point = self._design_point(x)
        design, rule = point.design, point.rule
        trunk_h = []
        if self.trunk_equations:
            phi_base = rule.base_inertia(design)
            trunk_h = [trunk.trunk_terms(phi_base)[0] for trunk in self.trunk_equations]
        factors = rule.bending_factors(design)[0] if self.strength is not None else None
        residual, peak, speed, strength, powers = [], [], [], [], []
        for k, task in enumerate(self.tasks):
            scenario = self.scenarios[task.scenario]
            q, dq, ddq = self.effort_motion(x, task)  # legged chains: the samples, as the trunk equation's
            wrench = None
            if task.has_contact:
                wrench = tip_wrench(design, task, q, self.contacts.forces(x, task), scenario.base_rotation)
            tau, base_wrench = chain_inverse_dynamics(
                point.bodies[task.chain], q, dq, ddq, scenario.base_acceleration, scenario.base_velocity, wrench,
            )
            if self.actuators is not None:
                tau = self.actuators.joint_torques(x, task, tau, ddq)
            if self.strength is not None:
                strength.append(self.strength.ratios(factors, k, tau).ravel())
            if self.actuators is not None:
                if self.actuators.has_peak_rows:
                    peak.append(self.actuators.motor_torques(x, task, tau).ravel())
                if self.actuators.has_speed_rows:
                    speed.append(self.actuators.motor_speeds(x, task, dq).ravel())
                if self.power is not None:
                    powers.append(self.power.powers(x, task, tau, dq))
                tau = self.actuators.objective_rows(x, task, tau)
            residual.append((np.sqrt(task.weight * task.effort_rule.weights)[:, None] * tau).ravel())
            t = self._trunk_of_scenario.get(task.scenario)
            if t is not None:
                trunk_h[t] = trunk_h[t] + base_wrench
        if self.regularization > 0.0:
            residual += [r.ravel() for r in self._regularization_residual(x)]
        self._values = (
            np.concatenate(residual), tuple(h.ravel() for h in trunk_h),
            np.concatenate(peak + speed) if peak or speed else np.zeros(0),
        )
        self._trial_values = {
            "strength": np.concatenate(strength) if strength else np.zeros(0),
            "power_rows": np.zeros(0) if self.power is None else self.power.rows(x, powers),
        }
        self._values_x = x.copy()
        return self._values

    def strength_values(self, x: np.ndarray) -> np.ndarray:
        """The strength rows (stress ratios ``sigma / sigma_allow``, :mod:`codesign_nlp.nlp.strength`) from the
        torques alone (the evaluation's where it holds x); empty without ``constraints.allowable_stress``."""
        return self._trial_rows(x, "strength")

    def power_rows(self, x: np.ndarray) -> np.ndarray:
        """The energy objective's rows ``s - c P`` (:mod:`codesign_nlp.nlp.energy`) from the torques alone
        (the evaluation's where it holds x); empty without an energy objective."""
        return self._trial_rows(x, "power_rows")

    def _trial_rows(self, x: np.ndarray, name: str) -> np.ndarray:
        """The :class:`Evaluation` field ``name`` where the evaluation holds x, else from :meth:`torque_values`."""
        x = self.check_shape(x)
        if self._cache_x is not None and np.array_equal(x, self._cache_x):
            return getattr(self._cache, name)
        self.torque_values(x)
        return self._trial_values[name]

    def effort(self, x: np.ndarray) -> float:
        """Effort ``1/2 sum_chains w sum_q w_q |tau(t_q)|^2`` [N^2 m^2 s] on each chain's quadrature
        (eqs. 3.3.22, 4.2.1; the regularisation is apart, :meth:`regularization_term`): the objective's
        least-squares torque rows (Joule: [J]); for an energy objective ``c^T x = sum w w_q s`` [J]
        (:attr:`objective_linear`) alone, its torque rows (``objective.torque_regularization``) counting in
        :meth:`regularization_term`.

        Absurd inputs (e.g. ``linear_density = 1e300``) overflow the sum of
        squares to ``inf``, which every solver treats as a failure; numpy's
        overflow warning is silenced here (and in the other effort sums).
        """
        if self.power is not None:
            return self._linear_objective(self.check_shape(x))
        r = self.evaluate(x).residual[: self.n_torque_residuals]
        with np.errstate(over="ignore", invalid="ignore"):
            return 0.5 * float(r @ r)

    def _linear_objective(self, x: np.ndarray) -> float:
        """``c^T x``: the energy objective's ``sum_g w_g s_g`` [J] (0 without one, :mod:`codesign_nlp.nlp.energy`)."""
        return 0.0 if self.objective_linear is None else float(self.objective_linear @ np.asarray(x))

    def regularization_term(self, x: np.ndarray) -> float:
        """``1/2 rho sum_chains sum_q w_q (|dq(t_q)|^2 + |ddq(t_q)|^2)`` (``objective.regularization``), plus
        ``1/2 rho_tau sum w w_q |tau|^2`` of an energy objective (``objective.torque_regularization``)."""
        r = self.evaluate(x).residual[0 if self.power is not None else self.n_torque_residuals :]
        with np.errstate(over="ignore", invalid="ignore"):
            return 0.5 * float(r @ r)

    def effort_motion(self, x: np.ndarray, task: ChainTranscription) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q, dq, ddq) of a chain at its effort quadrature's points, each (M, n_joints)."""
        return self._basis_products(task.effort_point_basis, self.control_points(x, task))

    def _basis_products(self, basis: np.ndarray, c: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(basis[0] @ c, basis[1] @ c, basis[2] @ c)``, through the sparse copy of a chain's basis
        (the dense product for a basis that is not one of this NLP's chains')."""
        cached = self._sparse_bases.get(id(basis))
        if cached is None or cached[0] is not basis:
            return tuple(basis[d] @ c for d in range(3))
        values = cached[1] @ c
        points = values.shape[0] // 3
        return values[:points], values[points : 2 * points], values[2 * points :]

    def _torques_at(self, x: np.ndarray, task: ChainTranscription, basis: np.ndarray | None) -> np.ndarray:
        """(M, n) torques [N m] of a chain on the motion ``basis @ c`` (None: the samples, with the contact
        forces and the base motion there); no derivatives."""
        point = self._design_point(x)
        design = point.design
        scenario = self.scenarios[task.scenario]
        c = self.control_points(x, task)
        wrench = None
        if basis is None:
            basis = task.basis
            base_acceleration, base_velocity = scenario.base_acceleration, scenario.base_velocity
            if task.has_contact:
                q = basis[0] @ c
                wrench = tip_wrench(design, task, q, self.contacts.forces(x, task), scenario.base_rotation)
        elif scenario.base_velocity is None:
            base_acceleration, base_velocity = scenario.base_acceleration, None
        else:
            raise InputShapeError(f"{task.label}: the base motion is only known at the samples")
        tau, _ = chain_inverse_dynamics(
            point.bodies[task.chain], *(basis[d] @ c for d in range(3)), base_acceleration, base_velocity, wrench,
        )
        if self.actuators is not None:
            tau = self.actuators.joint_torques(x, task, tau, basis[2] @ c)
        return tau

    def _objective_squares(self, x: np.ndarray, task: ChainTranscription, tau: np.ndarray) -> np.ndarray:
        """(M,) ``sum_i (f_i tau_i)^2`` per point: ``|tau|^2`` for the effort, ``2 sum_i R_i i_i^2`` for Joule
        (0 for the energy objectives)."""
        if self.actuators is not None:
            tau = self.actuators.objective_rows(x, task, tau)
        return np.sum(tau * tau, axis=1)

    def _chain_objective(self, x: np.ndarray, task: ChainTranscription, tau: np.ndarray, dq: np.ndarray,
                         weights: np.ndarray) -> float:
        """One chain's objective on a quadrature (weights [s]) without the chain weight: the least-squares part
        ``1/2 sum_q w_q sum_i (f_i tau_i)^2``, or the energy objective's figure [J] (positive work, electrical;
        without its torque regularisation)."""
        with np.errstate(over="ignore", invalid="ignore"):  # overflow: inf, a failure for the solvers
            if self.power is None:
                return 0.5 * float(weights @ self._objective_squares(x, task, tau))
            return self.actuators.chain_energies(x, task, tau, dq, weights)[self.power.spec.figure]

    def effort_only(self, x: np.ndarray) -> float:
        """The same effort as :meth:`effort` from the torques alone: no derivatives, no cache (for line searches)."""
        x = self.check_shape(x)
        if self.power is not None:
            return self._linear_objective(x)
        total = 0.0
        for task in self.tasks:
            basis = None if task.effort_basis is None else task.effort_basis
            tau = self._torques_at(x, task, basis)
            with np.errstate(over="ignore", invalid="ignore"):  # overflow: inf, a failure for the solvers
                total += 0.5 * task.weight * float(task.effort_rule.weights @ self._objective_squares(x, task, tau))
        return total

    def _rule_basis(self, task: ChainTranscription, rule: str):
        """(QuadratureRule, basis) of a named rule for a chain (cached), or None where it cannot be evaluated."""
        key = (self.tasks.index(task), rule)
        if key not in self._rule_cache:
            if rule == "samples":
                self._rule_cache[key] = (sample_rule(task.times, task.dt), None)
            elif task.spline is None or self.scenarios[task.scenario].base_velocity is not None:
                self._rule_cache[key] = None  # a legged chain: forces and trunk motion only at the samples
            else:
                points = gauss_rule(task.spline.knots) if rule == "gauss" else dense_rule(
                    task.times[-1] - task.times[0], task.dt)
                basis = np.stack([task.spline.basis(points.times, derivative=d) for d in range(3)])
                self._rule_cache[key] = (points, basis)
        return self._rule_cache[key]

    def effort_by_rule(self, x: np.ndarray, rule: str) -> float | None:
        """The effort of the motion at x on one quadrature [N^2 m^2 s], whatever the NLP uses.

        Args:
            x: The point.
            rule: ``"samples"`` (eq. 3.3.22), ``"gauss"``
                (:func:`~codesign_nlp.nlp.quadrature.gauss_rule`) or
                ``"dense"`` (the ``Delta t / 20`` trapezoid of the spline
                motion, :func:`~codesign_nlp.nlp.quadrature.dense_rule`).

        Returns:
            The effort, or None for ``"gauss"``/``"dense"`` on a legged
            problem (its contact forces and trunk motion exist at the samples
            only).
        """
        x = self.check_shape(x)
        total = 0.0
        for task in self.tasks:
            entry = self._rule_basis(task, rule)
            if entry is None:
                return None
            points, basis = entry
            tau = self._torques_at(x, task, basis)
            dq = (task.basis if basis is None else basis)[1] @ self.control_points(x, task)
            total += task.weight * self._chain_objective(x, task, tau, dq, points.weights)
        return total

    def torques(self, x: np.ndarray, task: ChainTranscription) -> np.ndarray:
        """(N, n_joints) joint torques of a chain at the samples [N m] (``tau = ID - J_n^T F_tip`` in contact)."""
        if task.effort_basis is None:
            return self.evaluate(x).torques[self.tasks.index(task)]
        return self._torques_at(self.check_shape(x), task, None)

    def base_equation(self, x: np.ndarray, trunk: int = 0) -> np.ndarray:
        """(N, 6) trunk-equation residual (2) [N, N m], trunk frame (eq. A.3.16), of trunk equation ``trunk``."""
        return self.evaluate(x).trunk[trunk].reshape(-1, 6)

    def base_equation_jacobian(self, x: np.ndarray, trunk: int = 0) -> sp.csc_matrix:
        """Sparse (6N, n_variables) derivative of :meth:`base_equation` (eq. A.3.17, completed)."""
        return self.evaluate(x).trunk_jacobians[trunk]

    def trunk_inertia(self, x: np.ndarray) -> np.ndarray:
        """(6, 6) spatial inertia G_b of the trunk body (trunk + motors on it), trunk frame."""
        return spatial_inertia_matrix(self.rule_at(x).base_inertia(self.design(x)))

    # ---------------------------------------------------------- constraints
    def _build_constraints(self) -> None:
        """Kinematic rows (CasADi), friction and force-rate rows (linear), trunk equations (Callbacks), bounds."""
        x = ca.MX.sym("x", self.n_variables)
        self.kinematic_rows = KinematicRows(
            self.tasks, self.parametrization, self.design0, self.n_frame_design, self.n_variables, x
        )
        g = [self.kinematic_rows.expression]
        lower, upper = [self.kinematic_rows.lower], [self.kinematic_rows.upper]
        names = list(self.kinematic_rows.names)
        # The solvers' rows g(x) with one sparse Jacobian (StackedRows, in row order): the kinematic rows with the
        # per-point Jacobian (KinematicRows.jacobian), the linear friction and force-rate rows, the trunk equations
        # and the limit rows of the recursive dynamics.
        blocks = [RowBlock(
            self.kinematic_rows.n_rows, self.kinematic_rows.values,
            lambda y: self.kinematic_rows.jacobian(self.tasks, y), self.kinematic_rows.jacobian_sparsity,
        )]
        if self.contacts is not None:
            friction, friction_names = self.contacts.friction_rows()
            g.append(ca.mtimes(ca.DM(friction), x))
            blocks.append(RowBlock.linear(friction))
            lower.append(np.zeros(friction.shape[0]))
            upper.append(np.full(friction.shape[0], np.inf))
            names += friction_names
            rate, rate_names, rate_limits = self.contacts.rate_rows()
            if rate_names:
                g.append(ca.mtimes(ca.DM(rate), x))
                blocks.append(RowBlock.linear(rate))
                lower.append(-rate_limits)
                upper.append(rate_limits)
                names += rate_names
        g = ca.vertcat(*g)
        self.n_kinematic_rows = int(g.shape[0])
        self.kinematic_constraint_function = ca.Function("kinematic_constraints", [x], [g])
        self._kinematic_expression = (x, g)  # its Jacobian function is built when first asked for
        blocks += [
            RowBlock(trunk.n_rows, lambda x, t=t: self.torque_values(x)[1][t],
                     lambda x, t=t: self.evaluate(x).trunk_jacobians[t], trunk.sparsity)
            for t, trunk in enumerate(self.trunk_equations)
        ]
        n_before_limits = len(blocks)
        # the actuator limits |tau / N| <= peak torque, |N dq| <= no-load speed
        if self.actuators is not None and self.actuators.has_limit_rows:
            blocks.append(RowBlock(
                self.actuators.n_limit_rows, lambda x: self.torque_values(x)[2],
                lambda x: self.evaluate(x).limits_jacobian, self.actuators.limit_pattern.sparsity,
            ))
        if self.strength is not None and self.strength.n_rows:  # the tubes' stress ratios
            blocks.append(RowBlock(
                self.strength.n_rows, self.strength_values,
                lambda x: self.evaluate(x).strength_jacobian, self.strength.pattern.sparsity,
            ))
        # the energy objective's rows s - c P >= 0
        if self.power is not None:
            self._power_pattern, power_names = self.power.build_pattern(self.n_variables)
            blocks.append(RowBlock(
                self.power.n_rows, self.power_rows,
                lambda x: self.evaluate(x).power_jacobian, self._power_pattern.sparsity,
            ))
        self._has_limit_rows = len(blocks) > n_before_limits
        self.constraint_rows = StackedRows(blocks, self.n_variables)
        for trunk in self.trunk_equations:
            names += trunk.names
            lower.append(np.zeros(trunk.n_rows))
            upper.append(np.zeros(trunk.n_rows))
        self.n_trunk_rows = sum(trunk.n_rows for trunk in self.trunk_equations)
        if self.actuators is not None and self.actuators.has_limit_rows:
            names += self.actuators.limit_names
            lower.append(self.actuators.limit_lower)
            upper.append(self.actuators.limit_upper)
        if self.strength is not None and self.strength.n_rows:
            names += self.strength.names
            lower.append(self.strength.lower)
            upper.append(self.strength.upper)
        if self.power is not None:
            names += power_names
            lower.append(np.zeros(self.power.n_rows))
            upper.append(np.full(self.power.n_rows, np.inf))
        self.constraint_lower = np.concatenate(lower)
        self.constraint_upper = np.concatenate(upper)
        self.constraint_names = names
        # the rows end with the strength rows, then the energy objective's rows
        m = len(names)
        n_power = self.power.n_rows if self.power is not None else 0
        n_strength = self.strength.n_rows if self.strength is not None else 0
        self._strength_row_slice = slice(m - n_power - n_strength, m - n_power)
        self._power_row_slice = slice(m - n_power, m)

    @cached_property
    def kinematic_jacobian_function(self) -> ca.Function:
        """CasADi's ``d g_kin / dx`` of the kinematic, friction and force-rate rows (built on first use: the
        solvers take the per-point Jacobian, :meth:`KinematicRows.jacobian`)."""
        x, g = self._kinematic_expression
        return ca.Function("kinematic_constraints_jac", [x], [ca.jacobian(g, x)])

    def constraints(self, x: np.ndarray) -> np.ndarray:
        """g(x): tracking errors [m], joint angles [rad], friction faces, force rates [N], trunk equations [N, N m],
        singularity margins, motor torques [N m] and speeds [rad/s] of the actuator limit rows."""
        x = self.check_shape(x)
        kinematic = self.kinematic_constraint_function(x).full().ravel()
        if not self.trunk_equations and not self._has_limit_rows:
            return kinematic
        e = self.evaluate(x)
        peak = self._limit_blocks(e.limits, e.strength, e.power_rows)
        return np.concatenate([kinematic] + [e.trunk[t] for t in range(len(self.trunk_equations))] + peak)

    def constraint_jacobian(self, x: np.ndarray) -> sp.csc_matrix:
        """Sparse dg/dx (kinematic rows from CasADi, trunk rows analytic)."""
        x = self.check_shape(x)
        J = self.kinematic_jacobian_function(x)
        sparsity = J.sparsity()
        Jk = sp.csc_matrix(
            (np.asarray(J.nonzeros()), np.asarray(sparsity.row()), np.asarray(sparsity.colind())), shape=J.shape
        )
        if not self.trunk_equations and not self._has_limit_rows:
            return Jk
        e = self.evaluate(x)
        peak = self._limit_blocks(e.limits_jacobian, e.strength_jacobian, e.power_jacobian)
        return sp.vstack([Jk, *e.trunk_jacobians, *peak]).tocsc()

    def _limit_blocks(self, actuator_block, strength_block, power_block) -> list:
        """The actuator-limit, strength and energy-objective blocks of g (or of its Jacobian), in row order, where
        the NLP has them."""
        out = [actuator_block] if self.actuators is not None and self.actuators.has_limit_rows else []
        out += [strength_block] if self.strength is not None and self.strength.n_rows else []
        return out + ([power_block] if self.power is not None else [])

    def constraint_violation(self, x: np.ndarray) -> float:
        """Largest violation of the constraint bounds and variable bounds."""
        x = self.check_shape(x)
        g = self.constraints(x)
        lower, upper = self.bounds()
        v = [np.max(np.maximum(self.constraint_lower - g, g - self.constraint_upper), initial=0.0)]
        v.append(np.max(np.maximum(lower - x, x - upper), initial=0.0))
        return float(max(v))

    # -------------------------------------------------- constraint curvature
    def _build_constraint_hessian(self) -> None:
        """The sparsity of :attr:`constraint_hessian_function` for the chosen curvature."""
        n_var, nd = self.n_variables, self.n_design
        diagonal = np.arange(nd, dtype=np.int64) * (n_var + 1)  # design block diagonal (for design_damping)
        kinematic = self.kinematic_rows.keys if self.constraint_curvature != "none" else np.zeros(0, np.int64)
        self._trunk_curvatures = []
        if self.constraint_curvature == "full":
            self._trunk_curvatures = [
                TrunkCurvature(trunk, self.parametrization, self.design0, self.rule,
                               self.n_frame_design, n_var,
                               [self._effort_windows[k] for k in trunk.scenario.chains])
                for trunk in self.trunk_equations
            ]
        trunk_keys = [curvature.keys for curvature in self._trunk_curvatures]
        self._effort_curvature = None
        if self.options.objective_curvature == "exact":
            if self.has_actuators:
                raise TranscriptionError(
                    "transcription.objective_curvature = \"exact\" is not available with [[actuators]] (their "
                    "objective rows are not joint torques); use \"gauss-newton\""
                )
            self._effort_curvature = EffortCurvature(
                self.tasks, self.scenarios, self.parametrization, self.design0, self.rule, self.n_frame_design,
                n_var, self._effort_windows,
            )
        effort_keys = [] if self._effort_curvature is None else [self._effort_curvature.keys]
        strength = self.strength.curvature_keys if self.strength is not None else np.zeros(0, np.int64)
        power_keys = np.zeros(0, np.int64)
        if self.power is not None:  # the energy objective's curvature, whatever the option
            power_keys, self._power_layout = self.power.hessian_layout(n_var)
        keys = np.unique(np.concatenate([kinematic, diagonal, strength, power_keys] + trunk_keys + effort_keys))
        self._strength_targets = np.searchsorted(keys, strength)
        self._power_targets = np.searchsorted(keys, power_keys)
        self._effort_targets = (None if self._effort_curvature is None
                                else np.searchsorted(keys, self._effort_curvature.keys))
        self._kinematic_targets = np.searchsorted(keys, kinematic)
        self._trunk_targets = [np.searchsorted(keys, k) for k in trunk_keys]
        self._constraint_hessian_keys = keys
        self._design_diagonal_targets = np.searchsorted(keys, diagonal)
        self.constraint_hessian_sparsity = ca.Sparsity.triplet(
            n_var, n_var, (keys % n_var).tolist(), (keys // n_var).tolist()
        )
        self.constraint_hessian_function = _ConstraintHessian(self)

    def kinematic_hessian_values(self, x: np.ndarray, lam: np.ndarray, convex: bool = False) -> np.ndarray:
        """Values at ``kinematic_rows.keys`` of the upper triangle of ``d2/dx2 lam_kin^T g_kin`` (eq. A.3.11)."""
        x = np.asarray(x, dtype=float).ravel()
        return self.kinematic_rows.hessian_values(self.tasks, x, np.asarray(lam, dtype=float).ravel(), convex)

    def trunk_hessian_values(self, x: np.ndarray, lam_h: np.ndarray) -> np.ndarray:
        """Values (:attr:`constraint_hessian_sparsity`) of the upper triangle of ``d2/dx2 lam_h^T h(x)``, exact
        (:class:`~codesign_nlp.nlp.trunk_curvature.TrunkCurvature`); zero unless ``constraint_curvature`` is
        ``"full"``. Evaluations are counted in :attr:`hessian_evaluations`."""
        x = self.check_shape(x)
        lam_h = np.asarray(lam_h, dtype=float).ravel()
        values = np.zeros(self._constraint_hessian_keys.size)
        row = 0
        for trunk, curvature, targets in zip(self.trunk_equations, self._trunk_curvatures, self._trunk_targets):
            forces = [self.forces(x, chain) for chain in trunk.chains]
            values[targets] += curvature.hessian_values(x, forces, lam_h[row : row + trunk.n_rows])
            row += trunk.n_rows
            self.hessian_evaluations += 1
        return values

    @property
    def has_objective_curvature(self) -> bool:
        """Whether :meth:`objective_curvature_values` is nonzero (``objective_curvature = "exact"``)."""
        return self._effort_curvature is not None

    def objective_curvature_values(self, x: np.ndarray) -> np.ndarray:
        """Values (:attr:`constraint_hessian_sparsity`) of the upper triangle of ``sum_k r_k d2 r_k/dx2``.

        The part of the effort's Hessian the Gauss-Newton term ``J_r^T J_r``
        leaves out (:class:`~codesign_nlp.nlp.effort_curvature.EffortCurvature`),
        for one unit of Ipopt's objective factor; zero unless
        ``objective_curvature = "exact"``.
        """
        x = self.check_shape(x)
        values = np.zeros(self._constraint_hessian_keys.size)
        if self._effort_curvature is None:
            return values
        residual = self.evaluate(x).residual
        rows, forces = [], []
        for task, row in zip(self.tasks, self._chain_rows):
            M, n = task.n_effort_points, task.n_joints
            rows.append(residual[row : row + M * n].reshape(M, n))
            forces.append(self.forces(x, task) if task.has_contact else None)
        values[self._effort_targets] += self._effort_curvature.hessian_values(x, rows, forces)
        self.hessian_evaluations += 1
        return values

    def strength_hessian_values(self, x: np.ndarray, lam_s: np.ndarray) -> np.ndarray:
        """Values at ``strength.curvature_keys`` of the section part of ``d2/dx2 lam_s^T g_strength``
        (:meth:`codesign_nlp.nlp.strength.StrengthRows.hessian`; added whatever ``constraint_curvature``)."""
        x = self.check_shape(x)
        e = self.evaluate(x)
        point = self._design_point(x)
        design, rule = point.design, point.rule
        factors, d_factors = rule.bending_factors(design)
        return self.strength.hessian(e.strength, e.strength_jacobian, factors, d_factors,
                                     rule.bending_factor_hessians(design), np.asarray(lam_s, dtype=float))

    def power_hessian_values(self, x: np.ndarray, lam_p: np.ndarray) -> np.ndarray:
        """Values at the energy objective's curvature keys of the upper triangle of ``sum lam_p d2(s - c P)``,
        the structured approximation of :mod:`codesign_nlp.nlp.energy` (multipliers ``lam_p`` of its rows)."""
        e = self.evaluate(x)
        return self.power.hessian_values(x, e.power_terms, lam_p, self._power_layout, self._power_targets.size)

    def constraint_hessian_values(self, x: np.ndarray, lam: np.ndarray) -> np.ndarray:
        """Values (:attr:`constraint_hessian_sparsity`) of the upper triangle of the chosen constraint curvature.

        Nothing (``"none"``), the tracking rows' exact ``d2/dx2 lam_kin^T
        g_kin`` (``"kinematic"``, or its per-sample positive part with
        ``"kinematic-convex"``), or that plus the trunk equations' exact
        Hessian (``"full"``, :class:`~codesign_nlp.nlp.trunk_curvature.TrunkCurvature`); plus :attr:`design_damping`
        on the design diagonal and, whatever the option, the strength rows' curvature in the tube sections
        (:meth:`strength_hessian_values`) and an energy objective's rows' curvature (:meth:`power_hessian_values`).
        """
        lam = np.asarray(lam, dtype=float).ravel()
        values = np.zeros(self._constraint_hessian_keys.size)
        values[self._design_diagonal_targets] = self.design_damping
        if self._strength_targets.size:
            values[self._strength_targets] += self.strength_hessian_values(x, lam[self._strength_row_slice])
        if self.power is not None:
            values[self._power_targets] += self.power_hessian_values(x, lam[self._power_row_slice])
        if self.constraint_curvature == "none":
            return values
        values[self._kinematic_targets] += self.kinematic_hessian_values(
            x, lam, convex=self.constraint_curvature == "kinematic-convex"
        )
        if self.constraint_curvature == "full" and self.trunk_equations:
            values += self.trunk_hessian_values(x, lam[self.n_kinematic_rows :])
        return values

    # ----------------------------------------------------------- kinematics
    def end_effector_positions(self, x: np.ndarray, task: ChainTranscription) -> np.ndarray:
        """(N, 3) end-effector positions in the base frame [m] (numerical forward kinematics)."""
        design = self.design(x)
        q, _, _ = self.motion(x, task)
        frames = chain_frames(design.screws(task.chain), q)
        p = np.append(design[task.end_effector].position, 1.0)
        return (frames[:, -1] @ p)[:, :3]

    def tracking_errors(self, x: np.ndarray, task: ChainTranscription) -> np.ndarray:
        """(N, 3) end-effector position errors p(t_j) - p_ref(t_j) in the base frame [m] (all axes)."""
        return self.end_effector_positions(x, task) - task.reference

    def dense_tracking_errors(self, x: np.ndarray, task: ChainTranscription) -> np.ndarray | None:
        """(D, n_axes) tracked-axis errors on the ``Delta t / 20`` grid of the spline motion [m], base frame, or
        None for a chain whose reference is only known at the samples (legs)."""
        entry = self._rule_basis(task, "dense")
        if entry is None or task.reference_at is None:
            return None
        points, basis = entry
        design = self.design(x)
        frames = chain_frames(design.screws(task.chain), basis[0] @ self.control_points(x, task))
        p = (frames[:, -1] @ np.append(design[task.end_effector].position, 1.0))[:, :3]
        return (p - np.asarray(task.reference_at(points.times), dtype=float))[:, list(task.axes)]

    def orientation_max_dense(self, x: np.ndarray) -> float | None:
        """Largest angle of ``R_ref(t)^T R(t)`` on the dense grid over the chains whose orientation is tracked [rad]
        (None without any)."""
        worst = None
        design = self.design(x)
        for task in self.tasks:
            entry = self._rule_basis(task, "dense")
            if task.orientation_at is None or entry is None:
                continue
            q = entry[1][0] @ self.control_points(x, task)
            R = (chain_frames(design.screws(task.chain), q)[:, -1] @ design.placement(task.end_effector))[:, :3, :3]
            target = np.asarray(task.orientation_at(entry[0].times), dtype=float)
            cosine = (np.einsum("nji,nji->n", target, R) - 1.0) / 2.0
            largest = float(np.arccos(np.clip(cosine, -1.0, 1.0)).max())
            worst = largest if worst is None else max(worst, largest)
        return worst

    def tracking_max_dense(self, x: np.ndarray) -> tuple[float | None, bool | None]:
        """Largest tracked-axis error on the dense grid over all chains [m], and whether every chain's dense
        error stays inside its band (None, None where no chain's reference is known between samples)."""
        worst, inside = None, True
        for task in self.tasks:
            errors = self.dense_tracking_errors(x, task)
            if errors is None:
                continue
            largest = float(np.abs(errors).max())
            worst = largest if worst is None else max(worst, largest)
            inside = inside and largest <= task.tolerance * (1.0 + 1e-6)
        return worst, (inside if worst is not None else None)

    def tracking_rms(self, x: np.ndarray, tasks: Sequence[ChainTranscription] | None = None) -> float:
        """RMS of the end-effector position error over all samples (and chains) [m] (Table 4.1)."""
        errors = np.concatenate([self.tracking_errors(x, t) for t in (tasks or self.tasks)])
        return float(np.sqrt(np.mean(np.sum(errors**2, axis=1))))

    def friction_margin(self, x: np.ndarray) -> float:
        """Least friction-pyramid margin over all stance samples [N] (>= 0: inside); needs contacts."""
        return self.contacts.friction_margin(x)

    def singularity_margins(self, x: np.ndarray, task: ChainTranscription) -> np.ndarray:
        """(P,) the chain's singularity measure at its tracking points (samples, then band points) [m^r or m].

        ``task.singularity`` (``[constraints.singularity].kind``) of the
        tracked rows of the positional Jacobian (numerical kinematics,
        :func:`~codesign_nlp.nlp.singularity.position_jacobians`); for a
        chain without a margin, its manipulability.
        """
        design = self.design(x)
        basis = task.basis[0] if task.band_basis is None else np.vstack([task.basis[0], task.band_basis])
        q = basis @ self.control_points(x, task)
        screws = design.screws(task.chain)
        frames = chain_frames(screws, q)
        point = (frames[:, -1] @ np.append(design[task.end_effector].position, 1.0))[:, :3]
        J = position_jacobians(frames, screws, point)[:, list(task.axes)]
        return singularity_measure(task.singularity or "manipulability", J)

    @property
    def metric_names(self) -> tuple[str, ...]:
        """Keys of :meth:`metrics`."""
        return (("base_equation_residual_max",) if self.trunk_equations else ()) + (
            ("friction_margin_min_n", "force_jump_max_n") if self.contacts is not None else ()
        ) + (("singularity_margin_min",) if any(t.singularity is not None for t in self.tasks) else ()) + (
            _ACTUATOR_METRICS if self.actuators is not None else ()
        ) + (_TUBE_METRICS if isinstance(self.rule, TubeRule) else ())

    def metrics(self, x: np.ndarray) -> dict:
        """Figures of the components at x: the largest trunk-equation residual [N, N m], the
        smallest friction margin [N], the largest force change between consecutive samples
        (lift-off and touch-down included) [N] (empty for a robot without them) and the
        smallest singularity measure over the chains with ``[constraints.singularity]``
        (:meth:`singularity_margins`)."""
        out = {}
        if self.trunk_equations:
            out["base_equation_residual_max"] = float(
                max(np.abs(self.base_equation(x, t)).max() for t in range(len(self.trunk_equations)))
            )
        if self.contacts is not None:
            out["friction_margin_min_n"] = self.friction_margin(x)
            out["force_jump_max_n"] = self.contacts.force_jump(x)
        margins = [self.singularity_margins(x, t).min() for t in self.tasks if t.singularity is not None]
        if margins:
            out["singularity_margin_min"] = float(min(margins))
        if self.actuators is not None:
            out.update(self.actuator_metrics(x))
        if isinstance(self.rule, TubeRule):
            out.update(self.tube_metrics(x))
        return out

    def tube_metrics(self, x: np.ndarray) -> dict:
        """Tube figures at x (keys :data:`_TUBE_METRICS`): ``tube_sections_m`` (link ``joint->child`` ->
        ``[r_o, t]`` [m]), ``tube_masses_kg`` (link -> ``rho A L``) and ``stress_ratio_max`` (largest ``|sigma| /
        sigma_allow`` over the strength rows, <= 1 when they hold; None without ``constraints.allowable_stress``)."""
        x = self.check_shape(x)
        design, rule = self.design(x), self.rule_at(x)
        masses = rule.link_masses(design)
        links = rule.links(design)
        strength = self.strength_values(x) if self.strength is not None else np.zeros(0)
        return {
            "tube_sections_m": {f"{l.joint}->{l.child}": [l.outer_radius, l.wall_thickness] for l in links},
            "tube_masses_kg": {f"{l.joint}->{l.child}": masses[l.child] for l in links},
            "stress_ratio_max": float(np.abs(strength).max()) if strength.size else None,
        }

    def actuator_metrics(self, x: np.ndarray) -> dict:
        """Actuator figures at x on every chain's effort quadrature (keys :data:`_ACTUATOR_METRICS`).

        ``objective_kind``; ``gear_ratios`` (actuator -> N [-]); ``armature_kg_m2``
        (actuator -> ``N^2 J_m``); ``joule_energy_j``, ``positive_work_j``,
        ``electrical_energy_j`` (the chains' sums of
        :func:`~codesign_nlp.model.actuators.energy_figures`, weighted by
        the chain weights: the objective's quadrature, armature included;
        the one of ``objective.kind`` is the optimised one);
        ``torque_effort`` (``1/2 sum w int |tau|^2``, the thesis's effort of
        the same torques); ``peak_motor_torque_nm`` (actuator -> largest
        ``|tau / N|``); ``peak_torque_ratio_max`` (largest ``|tau / N| /
        peak_torque`` over the motors, <= 1 when the limits hold);
        ``peak_motor_speed_rad_s`` (actuator -> largest ``|N dq|``) and
        ``motor_speed_ratio_max`` (largest ``|N dq| / no_load_speed``).
        """
        x = self.check_shape(x)
        e = self.evaluate(x)
        totals = dict.fromkeys(("joule_j", "positive_work_j", "electrical_j"), 0.0)
        effort, ratio_max, speed_max = 0.0, 0.0, 0.0
        peak_by_joint: dict[str, float] = {}
        speed_by_joint: dict[str, float] = {}
        aset = self.actuator_set
        for task, tau in zip(self.tasks, e.torques):
            weights = task.effort_rule.weights
            dq = self.effort_motion(x, task)[1]
            for key, value in self.actuators.chain_energies(x, task, tau, dq, weights).items():
                totals[key] += task.weight * value
            effort += 0.5 * task.weight * float(weights @ np.sum(tau * tau, axis=1))
            motor = np.abs(self.actuators.motor_torques(x, task, tau)).max(axis=0)
            speed = np.abs(self.actuators.motor_speeds(x, task, dq)).max(axis=0)
            for i, joint in enumerate(task.chain):
                j = task.joint_indices[i]
                if aset.has_motor[j]:
                    peak_by_joint[joint] = max(peak_by_joint.get(joint, 0.0), float(motor[i]))
                    speed_by_joint[joint] = max(speed_by_joint.get(joint, 0.0), float(speed[i]))
                    ratio_max = max(ratio_max, float(motor[i] / aset.peak_torque[j]))
                    speed_max = max(speed_max, float(speed[i] / aset.no_load_speed[j]))
        ratios = self.gear_ratios(x)
        return {
            "objective_kind": self.problem.objective.kind,
            "gear_ratios": ratios,
            "armature_kg_m2": {a.name: ratios[a.name] ** 2 * a.motor.rotor_inertia for a in aset.actuators},
            "joule_energy_j": totals["joule_j"],
            "positive_work_j": totals["positive_work_j"],
            "electrical_energy_j": totals["electrical_j"],
            "torque_effort": effort,
            "peak_motor_torque_nm": {
                a.name: max((peak_by_joint[j] for j in a.joints if j in peak_by_joint), default=0.0)
                for a in aset.actuators
            },
            "peak_torque_ratio_max": ratio_max,
            "peak_motor_speed_rad_s": {
                a.name: max((speed_by_joint[j] for j in a.joints if j in speed_by_joint), default=0.0)
                for a in aset.actuators
            },
            "motor_speed_ratio_max": speed_max,
        }
