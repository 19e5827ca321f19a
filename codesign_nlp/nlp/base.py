"""What every solver may use of an NLP, and the data shared by its pieces.

An NLP here is a robot co-design problem transcribed by
:class:`codesign_nlp.nlp.robot.CodesignNLP`. Variables
``x = [xi, c_1, ..., c_K, f_1, ..., f_K]``:

* ``xi``: the reduced design variables (:mod:`codesign_nlp.model.design_variables`);
* ``c_k``: the B-spline control points of chain k, shape ``(n_control,
  n_joints)`` flattened row-major (control point m, joint i at
  ``m * n_joints + i``);
* ``f_k``: the ground reaction force on chain k's foot [N], world frame, at
  every stance sample, sample-major, ``(f_x, f_y, f_z)``-minor (chains
  without contact have none).

A *chain* (:class:`ChainTranscription`) is a serial chain of joints from the
base to a tracked frame, moving along a sampled B-spline; a *scenario*
(:class:`Scenario`) is what several chains share: the sample times and the
base's motion (fixed, or a prescribed trunk motion), and whether the feet
touch the ground (contact forces, friction pyramid) and the trunk's equation
of motion holds. The 2-R arm of thesis 4.1 is three scenarios of one chain
each; the Laikago of thesis 4.2 is one gait scenario of four chains.

:class:`NLP` is the typed interface the solvers, the result store and the
pipeline use (no solver inspects what kind of robot it solves).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import TYPE_CHECKING, Callable, Protocol, Sequence

import numpy as np
import scipy.sparse as sp

from codesign_nlp.nlp.quadrature import QuadratureRule, sample_rule

if TYPE_CHECKING:  # typing only
    import casadi as ca

    from codesign_nlp.model.design import Design
    from codesign_nlp.model.design_rules import DesignRule
    from codesign_nlp.model.design_variables import DesignParametrization
    from codesign_nlp.nlp.callbacks import StackedRows

__all__ = [
    "ChainTranscription",
    "NLP",
    "Scenario",
]


@dataclass(frozen=True)
class Scenario:
    """What the chains of one task (or one gait) share.

    Attributes:
        name: Task or gait name.
        times: (N,) sample times [s].
        dt: Sample step [s] (eq. 3.3.22).
        base_acceleration: (6,) or (N, 6) ``a_0 = dV_b - (R_b^T g, 0)``
            [m/s^2, rad/s^2], base frame, (linear, angular); gravity enters
            as a base acceleration (docs/conventions.md).
        base_velocity: (N, 6) base body twist ``V_b`` [m/s, rad/s], or None
            for a fixed base.
        base_rotation: (N, 3, 3) base orientation in the world ``R_b``, or
            None for a fixed base (identity).
        base_position: (N, 3) base position in the world [m], or None.
        chains: Indices of the scenario's chains in ``NLP.tasks``.
        trunk_equation: True if the base (trunk) is a free body whose
            Newton-Euler equation (eq. A.3.16) is a constraint.
    """

    name: str
    times: np.ndarray
    dt: float
    base_acceleration: np.ndarray
    base_velocity: np.ndarray | None
    base_rotation: np.ndarray | None
    base_position: np.ndarray | None
    chains: tuple[int, ...]
    trunk_equation: bool

    @property
    def n_samples(self) -> int:
        """Samples N."""
        return len(self.times)


@dataclass(frozen=True)
class ChainTranscription:
    """The sampled data of one chain inside the NLP (a task, or a leg).

    Attributes:
        name: Task or leg name (``"circle"``, ``"FR"``, ...).
        label: How messages name it (``"circle"``, ``"leg FR"``).
        end_effector: Tracked frame.
        chain: Joint names from the base to the end-effector.
        joint_indices: Positions of ``chain`` in ``Design.joint_names``.
        scenario: Index of its :class:`Scenario` in ``NLP.scenarios``.
        times: (N,) sample times [s] (the scenario's).
        dt: Sample step [s] (eq. 3.3.22).
        reference: (N, 3) reference positions in the base frame [m].
        world_reference: (N, 3) reference positions in the world [m] (equal
            to ``reference`` on a fixed base).
        axes: Tracked position components (0, 1, 2 = x, y, z).
        tolerance: Tracking band half-width [m].
        basis: (3, N, n_control) value, first and second derivative basis.
        offset: Index of this chain's first control point in x.
        n_control: Control points per joint.
        weight: Objective weight.
        joint_limits: (n, 2) lower/upper joint limits [rad] or None.
        initial_q: Seed of the initial inverse kinematics [rad] (may be
            shorter than the chain; zeros beyond).
        stance: (N,) True where the end-effector (foot) is on the ground.
        stance_samples: (S,) sample indices with a force variable.
        force_offset: Index of the chain's first force variable in x (-1
            without contact).
        spline: The joints' B-spline basis (for points off the samples), or
            None.
        effort: The effort's quadrature rule, or None: the samples
            (eq. 3.3.22); see :attr:`effort_rule`.
        effort_basis: (3, M, n_control) value, first and second derivative
            basis at the rule's points (None: :attr:`basis`).
        band_basis: (K, n_control) value basis at the tracking points
            between the samples (``tracking.check_step``), or None.
        band_reference: (K, 3) reference positions there [m], base frame.
        band_margin: The imposed band is ``(1 - band_margin) tolerance``
            (``tracking.check_margin``).
        orientation: (N, 3, 3) ``R_ref(t_j)`` the tool's rotation is held
            near at the samples, or None (``[tasks.orientation]``; a fixed
            target repeats one rotation).
        band_orientation: (K, 3, 3) ``R_ref`` at the band points, or None.
        orientation_at: ``times (M,) -> (M, 3, 3)`` ``R_ref`` at any time
            (the dense check), or None.
        orientation_tolerance: Largest angle of ``R_ref^T R`` [rad].
        singularity: ``constraints.singularity.kind`` when this chain keeps
            a singularity margin at its tracking points
            (:mod:`codesign_nlp.nlp.singularity`), or None.
        singularity_margin: That margin [m^r or m].
        reference_at: ``times (M,) -> (M, 3)`` base-frame reference positions
            at any time [m] (fixed-base tasks), or None (legs: the gait is
            sampled).
        force_ramp: (S,) load factor ``r`` in [0, 1] of the foot at its stance
            samples (``gait.force_ramp_duration``): ``f_z <= r W`` where ``r <
            1`` (:class:`codesign_nlp.nlp.contacts.ContactForces`), or None
            (no ramp).
        force_ramp_duration: The ramp's T [s] (0: no ramp); the normal force
            also changes by at most ``W dt / T`` between consecutive stance
            samples.
    """

    name: str
    label: str
    end_effector: str
    chain: tuple[str, ...]
    joint_indices: tuple[int, ...]
    scenario: int
    times: np.ndarray
    dt: float
    reference: np.ndarray
    world_reference: np.ndarray
    axes: tuple[int, ...]
    tolerance: float
    basis: np.ndarray
    offset: int
    n_control: int
    weight: float
    joint_limits: np.ndarray | None
    initial_q: np.ndarray
    stance: np.ndarray
    stance_samples: np.ndarray
    force_offset: int = -1
    spline: object | None = None
    effort: QuadratureRule | None = None
    effort_basis: np.ndarray | None = None
    band_basis: np.ndarray | None = None
    band_reference: np.ndarray | None = None
    reference_at: Callable[[np.ndarray], np.ndarray] | None = None
    band_margin: float = 0.0
    orientation: np.ndarray | None = None
    band_orientation: np.ndarray | None = None
    orientation_at: Callable[[np.ndarray], np.ndarray] | None = None
    orientation_tolerance: float = 0.0
    singularity: str | None = None
    singularity_margin: float = 0.0
    force_ramp: np.ndarray | None = None
    force_ramp_duration: float = 0.0

    @cached_property
    def effort_rule(self) -> QuadratureRule:
        """The effort's quadrature (the samples with weight Delta t unless :attr:`effort` says otherwise; built
        once, it is read at every evaluation)."""
        return self.effort if self.effort is not None else sample_rule(self.times, self.dt)

    @property
    def effort_point_basis(self) -> np.ndarray:
        """(3, M, n_control) basis at the effort's points."""
        return self.effort_basis if self.effort_basis is not None else self.basis

    @property
    def n_effort_points(self) -> int:
        """Points M of the effort quadrature."""
        return self.effort_point_basis.shape[1]

    @property
    def n_joints(self) -> int:
        """Joints in the chain."""
        return len(self.chain)

    @property
    def n_variables(self) -> int:
        """Control-point entries of this chain in x."""
        return self.n_control * self.n_joints

    @property
    def n_forces(self) -> int:
        """Force entries of this chain in x (3 per stance sample)."""
        return 3 * len(self.stance_samples)

    @property
    def has_contact(self) -> bool:
        """True if the chain's end-effector touches the ground at some sample."""
        return len(self.stance_samples) > 0


class NLP(Protocol):
    """The interface solvers, the result store and the pipeline use.

    Units: x mixes design variables [m, rad], control points [rad] and forces
    [N]; the residual ``r = stack sqrt(w dt) tau`` is in [N m s^0.5], so that
    the effort is ``1/2 r^T r`` [N^2 m^2 s] (eq. 3.3.22).
    """

    n_variables: int
    n_design: int
    n_residuals: int
    residual_sparsity: "ca.Sparsity"
    constraint_lower: np.ndarray
    constraint_upper: np.ndarray
    constraint_names: list[str]
    constraint_rows: "StackedRows"  # g(x) and its sparse Jacobian, in the order of constraint_names
    constraint_hessian_function: "ca.Function"
    jacobian_evaluations: int
    design0: "Design"
    rule: "DesignRule"
    parametrization: "DesignParametrization"
    tasks: list[ChainTranscription]
    scenarios: list[Scenario]
    has_contacts: bool
    has_trunk_equation: bool
    has_actuators: bool
    has_objective_curvature: bool
    objective_linear: np.ndarray | None  # c of an energy objective's c^T x (None: f = 1/2 r^T r alone)
    metric_names: tuple[str, ...]

    def check_shape(self, x: np.ndarray) -> np.ndarray: ...

    def initial_guess(self) -> np.ndarray: ...

    def with_least_torque_forces(self, x: np.ndarray) -> np.ndarray: ...

    def fit_inside_band(self, x: np.ndarray, max_iterations: int = 30, target: float = 0.5, *,
                        sparse: bool = False) -> np.ndarray: ...

    def bounds(self) -> tuple[np.ndarray, np.ndarray]: ...

    def residual(self, x: np.ndarray) -> np.ndarray: ...

    def residual_and_jacobian(self, x: np.ndarray) -> tuple[np.ndarray, sp.csc_matrix]: ...

    def effort(self, x: np.ndarray) -> float: ...

    def effort_only(self, x: np.ndarray) -> float: ...

    def effort_by_rule(self, x: np.ndarray, rule: str) -> float | None: ...

    def regularization_term(self, x: np.ndarray) -> float: ...

    def tracking_max_dense(self, x: np.ndarray) -> tuple[float | None, bool | None]: ...

    def orientation_max_dense(self, x: np.ndarray) -> float | None: ...

    def constraints(self, x: np.ndarray) -> np.ndarray: ...

    def constraint_jacobian(self, x: np.ndarray) -> sp.csc_matrix: ...

    def constraint_hessian_values(self, x: np.ndarray, lam: np.ndarray) -> np.ndarray:
        """The nonzeros of ``constraint_hessian_function(x, lam)`` (its sparsity's column-major order)."""

    def objective_curvature_values(self, x: np.ndarray) -> np.ndarray:
        """The residual curvature ``sum_k r_k d2 r_k/dx2`` on ``constraint_hessian_function``'s sparsity."""

    def constraint_violation(self, x: np.ndarray) -> float: ...

    def design(self, x: np.ndarray) -> "Design": ...

    def design_values(self, x: np.ndarray) -> np.ndarray: ...

    def control_points(self, x: np.ndarray, task: ChainTranscription) -> np.ndarray: ...

    def motion(self, x: np.ndarray, task: ChainTranscription) -> tuple[np.ndarray, np.ndarray, np.ndarray]: ...

    def torques(self, x: np.ndarray, task: ChainTranscription) -> np.ndarray: ...

    def forces(self, x: np.ndarray, task: ChainTranscription) -> np.ndarray: ...

    def tracking_errors(self, x: np.ndarray, task: ChainTranscription) -> np.ndarray: ...

    def tracking_rms(self, x: np.ndarray, tasks: Sequence[ChainTranscription] | None = None) -> float: ...

    def metrics(self, x: np.ndarray) -> dict: ...
