"""The problem statement: frozen dataclasses and the runtime objects they build.

A :class:`Problem` states *what* is optimised: the robot and its design rule,
the design variables, the tasks (or the gait), the objective and the
constraints. It is read from a TOML problem file by
:func:`codesign_nlp.problem.load.load_problem` (which validates every key,
see ``docs/problem-files.md``); this module knows nothing about TOML.

Runtime objects are built from the statement by :meth:`Problem.build_design`,
:meth:`Problem.build_design_rule`, :meth:`Problem.build_parametrization`,
:meth:`Problem.build_gait`, :meth:`TaskSpec.sample_times`,
:meth:`TaskSpec.reference_positions` and :meth:`TaskSpec.build_spline`.

A design-variable spec (:class:`TranslationVariableSpec`,
:class:`LinkLengthVariableSpec`, :class:`FrameVariableSpec`) *is* its runtime
:class:`~codesign_nlp.model.design_variables.DesignVariable` (a subclass that
adds the file's ``kind`` and always carries its name), so a variable is built
once, when it is read, and validated once, by
:class:`~codesign_nlp.model.design_variables.DesignParametrization`.
"""

from __future__ import annotations

import functools
import types
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Mapping

import numpy as np
import pinocchio as pin

from codesign_nlp.exceptions import ProblemFileError
from codesign_nlp.model.actuators import Actuator, ActuatorSet
from codesign_nlp.model.bspline import ClampedBSpline
from codesign_nlp.model.design import Design, Frame, design_from_pinocchio_model
from codesign_nlp.model.design_rules import DesignRule, ModelInertiaRule, PointMassRodRule
from codesign_nlp.model.tube import TubeGroup, TubeRule
from codesign_nlp.model.design_variables import (
    AXES,
    DesignParametrization,
    FramePerturbation,
    FrameTranslation,
    LinkLength,
)
from codesign_nlp.problem.gait import Gait, QuasiStaticGaitParameters, quasi_static_gait
from codesign_nlp.problem.trajectories import (
    circle_trajectory,
    csv_trajectory,
    helix_trajectory,
    line_trajectory,
    polygon_trajectory,
    pose_path_positions,
    pose_path_rotations,
    waypoint_trajectory,
)

__all__ = [
    "CircleTrajectory",
    "ConstraintsSpec",
    "CsvTrajectory",
    "DEFAULT_DEGREE",
    "DEFAULT_FRICTION_COEFFICIENT",
    "DEFAULT_GRAVITY",
    "DEFAULT_N_CONTROL",
    "DEFAULT_REGULARIZATION",
    "DEFAULT_SAMPLE_STEP",
    "DEFAULT_TOLERANCE",
    "DESIGN_RULE_KINDS",
    "DesignRuleSpec",
    "DesignVariableSpec",
    "ENERGY_OBJECTIVE_KINDS",
    "FrameSpec",
    "FrameVariableSpec",
    "GaitSpec",
    "HelixTrajectory",
    "IDENTITY_ROTATION",
    "LineTrajectory",
    "LinkLengthVariableSpec",
    "MotionSpec",
    "OBJECTIVE_KINDS",
    "ObjectiveSpec",
    "OrientationSpec",
    "POSE_TRAJECTORY_KINDS",
    "PolygonTrajectory",
    "PoseCsvTrajectory",
    "Problem",
    "QUADRATURE_RULES",
    "RobotSpec",
    "SINGULARITY_KINDS",
    "STEP_TOLERANCE",
    "SingularitySpec",
    "TaskSpec",
    "TrackingSpec",
    "TranslationVariableSpec",
    "TrunkSpec",
    "WaypointTrajectory",
    "has_free_flyer",
    "load_robot_model",
]

DEFAULT_GRAVITY = (0.0, 0.0, -9.81)  # [m/s^2]
DEFAULT_SAMPLE_STEP = 0.05  # [s]
DEFAULT_DEGREE = 3
DEFAULT_N_CONTROL = 25
DEFAULT_TOLERANCE = 1e-4  # [m]
DEFAULT_FRICTION_COEFFICIENT = 0.6  # [-] Coulomb mu of the friction pyramid (thesis eq. 3.2.18)
IDENTITY_ROTATION = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))
OBJECTIVE_KINDS = ("effort", "electrical", "joule", "positive_work")
ENERGY_OBJECTIVE_KINDS = ("electrical", "positive_work")
"""The kinds minimised in slack form (:data:`codesign_nlp.nlp.energy.POWER_OBJECTIVES`)."""
QUADRATURE_RULES = ("gauss", "samples")
"""``objective.quadrature``: Gauss-Legendre per knot span, or the thesis's sample sum (eq. 3.3.22)."""
DEFAULT_REGULARIZATION = 1e-6  # [N^2 m^2 s^4 / rad^2], see ObjectiveSpec
SINGULARITY_KINDS = ("manipulability", "min_singular_value")
"""``constraints.singularity.kind``: Yoshikawa's ``sqrt(det(J J^T))`` or ``sigma_min(J)`` of the tracked rows."""
STEP_TOLERANCE = 1e-9  # [s]: a duration must be a multiple of its sample step up to this


def _empty_mapping() -> Mapping:
    return types.MappingProxyType({})


# ============================================================ robot specs
@dataclass(frozen=True)
class FrameSpec:
    """One ``[[robot.frames]]`` entry.

    Attributes:
        name: Frame name.
        kind: ``"base"``, ``"joint"`` or ``"end_effector"``.
        parent: Parent frame name (None for the base).
        position: Origin in the base frame at the zero configuration [m].
        rotation: 3x3 rotation (rows) of the frame in the base frame; for a
            joint its third column is the joint axis.
    """

    name: str
    kind: str
    parent: str | None
    position: tuple[float, float, float]
    rotation: tuple[tuple[float, float, float], ...] = IDENTITY_ROTATION

    def placement(self) -> np.ndarray:
        """(4, 4) homogeneous pose in the base frame [m]."""
        T = np.eye(4)
        T[:3, :3] = np.array(self.rotation, dtype=float)
        T[:3, 3] = self.position
        return T

    def build_frame(self) -> Frame:
        """The :class:`~codesign_nlp.model.design.Frame` of this entry."""
        return Frame(self.name, self.kind, self.parent, self.placement())


@dataclass(frozen=True)
class TrunkSpec:
    """``[robot.trunk]``: the rigid body of a floating base.

    Attributes:
        mass: Mass [kg], > 0.
        inertia: ``(xx, yy, zz, xy, xz, yz)`` rotational inertia about the
            centre of mass, base-frame axes [kg m^2].
        com: Centre of mass in the base frame [m].
    """

    mass: float
    inertia: tuple[float, float, float, float, float, float] = (0.0,) * 6
    com: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def rotational_inertia(self) -> np.ndarray:
        """(3, 3) symmetric rotational inertia about the centre of mass [kg m^2]."""
        xx, yy, zz, xy, xz, yz = self.inertia
        return np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])

    def to_inertia(self) -> pin.Inertia:
        """The trunk as a ``pin.Inertia`` in the base frame."""
        return pin.Inertia(self.mass, np.array(self.com, dtype=float), self.rotational_inertia())


@dataclass(frozen=True)
class DesignRuleSpec:
    """``[robot.design_rule]``: how link inertias follow the design.

    Attributes:
        kind: One of :data:`DESIGN_RULE_KINDS`: ``"point_mass_rod"`` (thesis
            A.2), ``"tube"`` (:mod:`codesign_nlp.model.tube`) or
            ``"model_inertia"``.
        linear_density: Rod density [kg/m] (point_mass_rod only, else None).
        point_masses: frame -> point mass at its origin [kg] (point_mass_rod, tube).
        density: Material density [kg/m^3] (tube).
        outer_radius, wall_thickness: Section of the links in no tube group [m] (tube).
        tubes: The tube groups (tube).
    """

    kind: str
    linear_density: float | None = None
    point_masses: Mapping[str, float] = field(default_factory=_empty_mapping)
    density: float | None = None
    outer_radius: float | None = None
    wall_thickness: float | None = None
    tubes: tuple[TubeGroup, ...] = ()

    def build(self, joint_inertias: Mapping[str, pin.Inertia], base_inertia: pin.Inertia | None) -> DesignRule:
        """The :class:`~codesign_nlp.model.design_rules.DesignRule` of this kind.

        Args:
            joint_inertias: Joint name -> model body inertia in its joint
                frame (used by ``model_inertia``).
            base_inertia: The base body (floating bases; None for a fixed
                base).
        """
        return _DESIGN_RULE_BUILDERS[self.kind](self, joint_inertias, base_inertia)


def _point_mass_rod_rule(
    spec: DesignRuleSpec, joint_inertias: Mapping[str, pin.Inertia], base_inertia: pin.Inertia | None
) -> PointMassRodRule:
    return PointMassRodRule(dict(spec.point_masses), float(spec.linear_density), base_inertia=base_inertia)


def _tube_rule(
    spec: DesignRuleSpec, joint_inertias: Mapping[str, pin.Inertia], base_inertia: pin.Inertia | None
) -> TubeRule:
    return TubeRule(dict(spec.point_masses), float(spec.density), float(spec.outer_radius),
                    float(spec.wall_thickness), spec.tubes, base_inertia=base_inertia)


def _model_inertia_rule(
    spec: DesignRuleSpec, joint_inertias: Mapping[str, pin.Inertia], base_inertia: pin.Inertia | None
) -> ModelInertiaRule:
    return ModelInertiaRule(joint_inertias, base_inertia)


_DESIGN_RULE_BUILDERS: Mapping[str, Callable[..., DesignRule]] = types.MappingProxyType({
    "point_mass_rod": _point_mass_rod_rule,
    "tube": _tube_rule,
    "model_inertia": _model_inertia_rule,
})
DESIGN_RULE_KINDS = tuple(_DESIGN_RULE_BUILDERS)
"""Valid :attr:`DesignRuleSpec.kind` values (the keys of the builder registry)."""


@functools.lru_cache(maxsize=16)
def load_robot_model(source: str, reference: str, floating_base: bool,
                     locked_joints: tuple[str, ...] = ()) -> pin.Model:
    """Pinocchio model of an example-robot-data name or a URDF path (cached).

    Args:
        source: ``"model"`` (``reference`` is an example-robot-data name) or
            ``"urdf"`` (``reference`` is a file path).
        reference: The name or path.
        floating_base: Put a free-flyer root under a URDF robot.
        locked_joints: Joints fixed at the neutral configuration
            (``pinocchio.buildReducedModel``).

    Raises:
        KeyError: a locked joint the model does not have.
    """
    if source == "model":
        import example_robot_data  # deferred: ~30 ms of start-up, needed only for its models

        model = example_robot_data.load(reference).model
    elif floating_base:
        model = pin.buildModelFromUrdf(reference, pin.JointModelFreeFlyer())
    else:
        model = pin.buildModelFromUrdf(reference)
    if not locked_joints:
        return model
    missing = [name for name in locked_joints if not model.existJointName(name)]
    if missing:
        raise KeyError(f"no joint {missing[0]!r} in the model")
    ids = [model.getJointId(name) for name in locked_joints]
    return pin.buildReducedModel(model, ids, pin.neutral(model))


def has_free_flyer(model: pin.Model) -> bool:
    """Whether the model's root joint is a free-flyer."""
    return model.njoints > 1 and model.joints[1].shortname() == "JointModelFreeFlyer"


@dataclass(frozen=True)
class RobotSpec:
    """``[robot]``: where the initial design comes from.

    Attributes:
        source: ``"frames"`` (inline ``[[robot.frames]]``), ``"model"``
            (example-robot-data name) or ``"urdf"``.
        frames: The inline frames (empty for model/urdf).
        model: example-robot-data robot name (source ``"model"``).
        urdf: Absolute URDF path (source ``"urdf"``).
        end_effectors: Model frames kept as end-effectors (model/urdf).
        floating_base: The base is a free-flyer.
        design_rule: The inertia rule.
        trunk: Floating-base body (or None).
        locked_joints: Model joints fixed at the neutral configuration
            (model/urdf; e.g. a gripper's prismatic fingers).
        reference_q: Model joint -> angle [rad] of the configuration the
            design is taken at (model/urdf; joints not named: 0): the design's
            zero configuration, hence the gait's nominal feet and the IK
            seeds, and the zero of every joint angle of the NLP
            (:func:`~codesign_nlp.model.design.design_from_pinocchio_model`).
    """

    source: str
    frames: tuple[FrameSpec, ...]
    model: str | None
    urdf: Path | None
    end_effectors: tuple[str, ...]
    floating_base: bool
    design_rule: DesignRuleSpec
    trunk: TrunkSpec | None
    locked_joints: tuple[str, ...] = ()
    reference_q: Mapping[str, float] = field(default_factory=_empty_mapping)

    def _model_design(self) -> tuple[Design, dict[str, pin.Inertia], pin.Inertia | None]:
        reference = self.model if self.source == "model" else str(self.urdf)
        # floating_base only matters for a URDF (a model's root joint says it): one cache entry per robot
        model = load_robot_model(self.source, reference, self.floating_base and self.source == "urdf",
                                 self.locked_joints)
        return design_from_pinocchio_model(model, self.end_effectors, self.reference_q)

    def build_design(self) -> Design:
        """The initial :class:`~codesign_nlp.model.design.Design` (base frame, zero configuration = the
        model's ``reference_q``)."""
        if self.source == "frames":
            return Design(f.build_frame() for f in self.frames)
        return self._model_design()[0]

    def build_model_inertias(self) -> tuple[dict[str, pin.Inertia], pin.Inertia | None]:
        """Joint name -> body inertia in the design's joint frame, and the base body's.

        From the model for model/urdf robots (the trunk, when given, replaces
        the model's base body); empty and the trunk (or None) for inline
        frames.
        """
        trunk = self.trunk.to_inertia() if self.trunk is not None else None
        if self.source == "frames":
            return {}, trunk
        _, joint_inertias, base = self._model_design()
        return joint_inertias, trunk if trunk is not None else base

    def build_design_rule(self) -> DesignRule:
        """The :class:`~codesign_nlp.model.design_rules.DesignRule` of ``design_rule``."""
        joint_inertias, base_inertia = self.build_model_inertias()
        return self.design_rule.build(joint_inertias, base_inertia if self.floating_base else None)


# ================================================== design variable specs
@dataclass(frozen=True)
class TranslationVariableSpec(FrameTranslation):
    """``kind = "translation"``: one base-frame coordinate of a frame origin [m].

    A :class:`~codesign_nlp.model.design_variables.FrameTranslation` (same
    attributes); ``lower``/``upper`` bound the coordinate itself (not its
    change), and ``name`` defaults to the derived ``"position_<axis>:<frame>"``.
    """

    kind: str = "translation"

    def __post_init__(self) -> None:
        object.__setattr__(self, "name", self.label)


@dataclass(frozen=True)
class LinkLengthVariableSpec(LinkLength):
    """``kind = "link_length"``: distance from ``parent`` to its child ``child`` [m].

    A :class:`~codesign_nlp.model.design_variables.LinkLength` (same
    attributes); ``name`` defaults to ``"length:<parent>-><child>"``.
    """

    kind: str = "link_length"

    def __post_init__(self) -> None:
        object.__setattr__(self, "name", self.label)


@dataclass(frozen=True)
class FrameVariableSpec(FramePerturbation):
    """``kind = "frame"``: the whole twist eta = (v [m], w [rad]) of one frame.

    A :class:`~codesign_nlp.model.design_variables.FramePerturbation` (same
    attributes); ``lower``/``upper`` bound eta, which starts at 0, and
    ``name`` defaults to ``"eta:<frame>"``.
    """

    kind: str = "frame"

    def __post_init__(self) -> None:
        object.__setattr__(self, "name", self.label)


# ============================================================ task specs
@dataclass(frozen=True)
class CircleTrajectory:
    """``kind = "circle"`` (see :func:`codesign_nlp.problem.trajectories.circle_trajectory`).

    Attributes:
        center: Centre [m]. diameter: [m]. normal: unit plane normal.
        start_angle: [rad] from the plane's reference axis. direction:
        ``"ccw"``/``"cw"`` about the normal. time_law: ``"uniform"``/``"smooth"``.
    """

    center: tuple[float, float, float]
    diameter: float
    normal: tuple[float, float, float] = (0.0, 0.0, 1.0)
    start_angle: float = 0.0
    direction: str = "ccw"
    time_law: str = "uniform"
    kind: str = "circle"

    def positions(self, times: np.ndarray, duration: float) -> np.ndarray:
        """(N, 3) positions [m] at the sample times [s]."""
        return circle_trajectory(
            times, center=self.center, diameter=self.diameter, duration=duration, normal=self.normal,
            start_angle=self.start_angle, direction=self.direction, time_law=self.time_law,
        )


@dataclass(frozen=True)
class PolygonTrajectory:
    """``kind = "triangle" | "square" | "polygon"`` (see :func:`codesign_nlp.problem.trajectories.polygon_trajectory`).

    Attributes:
        center: Centroid [m]. side_length: [m]. sides: number of edges.
        normal: unit plane normal. rotation: angle of the first vertex [rad].
        direction: ``"ccw"``/``"cw"``. time_law: ``"smooth"``/``"uniform"``.
        kind: The file's kind (``"triangle"`` has 3 sides, ``"square"`` 4).
    """

    center: tuple[float, float, float]
    side_length: float
    sides: int
    normal: tuple[float, float, float] = (0.0, 0.0, 1.0)
    rotation: float = 0.0
    direction: str = "ccw"
    time_law: str = "smooth"
    kind: str = "polygon"

    def positions(self, times: np.ndarray, duration: float) -> np.ndarray:
        """(N, 3) positions [m] at the sample times [s]."""
        return polygon_trajectory(
            times, center=self.center, side_length=self.side_length, sides=self.sides, duration=duration,
            normal=self.normal, rotation=self.rotation, direction=self.direction, time_law=self.time_law,
        )


@dataclass(frozen=True)
class HelixTrajectory:
    """``kind = "helix"`` (see :func:`codesign_nlp.problem.trajectories.helix_trajectory`).

    Attributes:
        center: Centre of the first circle [m]. radius: [m]. height: rise
        along the axis [m]. turns: revolutions. axis: unit axis.
        start_angle: [rad]. direction: ``"ccw"``/``"cw"``. time_law:
        ``"uniform"``/``"smooth"``.
    """

    center: tuple[float, float, float]
    radius: float
    height: float
    turns: float
    axis: tuple[float, float, float] = (0.0, 0.0, 1.0)
    start_angle: float = 0.0
    direction: str = "ccw"
    time_law: str = "uniform"
    kind: str = "helix"

    def positions(self, times: np.ndarray, duration: float) -> np.ndarray:
        """(N, 3) positions [m] at the sample times [s]."""
        return helix_trajectory(
            times, center=self.center, radius=self.radius, height=self.height, turns=self.turns,
            duration=duration, axis=self.axis, start_angle=self.start_angle, direction=self.direction,
            time_law=self.time_law,
        )


@dataclass(frozen=True)
class LineTrajectory:
    """``kind = "line"``: rest to rest from ``start`` to ``end`` [m]
    (see :func:`codesign_nlp.problem.trajectories.line_trajectory`)."""

    start: tuple[float, float, float]
    end: tuple[float, float, float]
    kind: str = "line"

    def positions(self, times: np.ndarray, duration: float) -> np.ndarray:
        """(N, 3) positions [m] at the sample times [s]."""
        return line_trajectory(times, start=self.start, end=self.end, duration=duration)


@dataclass(frozen=True)
class WaypointTrajectory:
    """``kind = "waypoints"``: a C2 path through 3-D points [m] at given times [s], at rest at both ends
    (see :func:`codesign_nlp.problem.trajectories.waypoint_trajectory`)."""

    points: tuple[tuple[float, float, float], ...]
    times: tuple[float, ...]
    kind: str = "waypoints"

    def positions(self, times: np.ndarray, duration: float) -> np.ndarray:
        """(N, 3) positions [m] at the sample times [s]."""
        return waypoint_trajectory(times, points=self.points, point_times=self.times, duration=duration)


@dataclass(frozen=True)
class CsvTrajectory:
    """``kind = "csv"`` (see :func:`codesign_nlp.problem.trajectories.csv_trajectory`).

    Attributes:
        path: Absolute path of the ``t,x,y,z`` file (resolved against the
            problem file's folder).
    """

    path: Path
    kind: str = "csv"

    def positions(self, times: np.ndarray, duration: float) -> np.ndarray:
        """(N, 3) positions [m], linearly interpolated at the sample times [s]."""
        return csv_trajectory(times, self.path)


@dataclass(frozen=True, eq=False)
class PoseCsvTrajectory:
    """``kind = "pose_csv"``: an SE(3) path read from a ``t,x,y,z,qw,qx,qy,qz`` file (read once, at load time).

    Positions follow the C2 cubic spline through the rows
    (:func:`~codesign_nlp.problem.trajectories.pose_path_positions`),
    rotations the C2 spline on SO(3)
    (:func:`~codesign_nlp.problem.trajectories.pose_path_rotations`); the
    rotations are tracked with ``[tasks.orientation] keep = "trajectory"``.

    Attributes:
        path: Absolute path of the file (resolved against the problem file's folder).
        file_times: (K,) the rows' times [s].
        file_positions: (K, 3) the rows' positions [m], base frame.
        file_quaternions: (K, 4) the rows' unit quaternions ``[w, x, y, z]``.
    """

    path: Path
    file_times: np.ndarray
    file_positions: np.ndarray
    file_quaternions: np.ndarray
    kind: str = "pose_csv"

    def positions(self, times: np.ndarray, duration: float) -> np.ndarray:
        """(N, 3) positions [m] at the sample times [s]."""
        return pose_path_positions(times, self.file_times, self.file_positions, self.path)

    def rotations(self, times: np.ndarray, duration: float) -> np.ndarray:
        """(N, 3, 3) tool rotations in the base frame at the sample times [s]."""
        return pose_path_rotations(times, self.file_times, self.file_quaternions, self.path)


POSE_TRAJECTORY_KINDS = ("pose_csv",)
"""Trajectory kinds that also give rotations (``[tasks.orientation] keep = "trajectory"``)."""


@dataclass(frozen=True)
class MotionSpec:
    """``[tasks.motion]``: the joint B-spline of a task.

    Attributes:
        degree: Polynomial degree of the clamped B-spline (3 = cubic, C2).
        n_control: Control points per joint.
        initial_q: IK seed for the first sample [rad], one angle per joint of
            the task's chain (base to end-effector); picks the IK branch.
            Problem files fill in zeros; ``()`` also means zeros.
    """

    degree: int = DEFAULT_DEGREE
    n_control: int = DEFAULT_N_CONTROL
    initial_q: tuple[float, ...] = ()


@dataclass(frozen=True)
class TrackingSpec:
    """``[tasks.tracking]``: the band |p_a(t) - p_ref,a(t)| <= tolerance.

    Attributes:
        axes: Tracked base-frame axes, in x, y, z order.
        tolerance: Half-width of the band [m].
        check_step: Step [s] of the grid on which the band is imposed besides
            the samples (``None``: the default of the quadrature rule, see
            :func:`codesign_nlp.nlp.scenarios.build_scenarios`).
        check_margin: Fraction ``0 <= m < 1`` by which the imposed band is
            narrowed, ``(1 - m) tolerance``, so that the error between the
            grid points stays within ``tolerance`` (``None``: the rule's
            default).
    """

    axes: tuple[str, ...] = AXES
    tolerance: float = DEFAULT_TOLERANCE
    check_step: float | None = None
    check_margin: float | None = None

    @property
    def axis_indices(self) -> tuple[int, ...]:
        """Tracked components as indices 0, 1, 2."""
        return tuple(AXES.index(a) for a in self.axes)


@dataclass(frozen=True)
class OrientationSpec:
    """``[tasks.orientation]``: the tool's orientation held within an angle.

    The constraint is ``theta(t) <= tolerance`` with ``theta`` the angle of
    ``R_ref(t)^T R(t)`` (``R`` the end-effector frame's rotation in the base
    frame), imposed as ``(3 - trace(R_ref^T R)) / 2 = 1 - cos(theta) <= 1 -
    cos(tolerance)`` on the same points as the position band.

    Attributes:
        rotation: ``R_ref`` as rows (from ``rotation`` or ``quaternion``), or
            None: keep the orientation the tool has at ``motion.initial_q`` in
            the initial design (``keep = "initial"``), or follow the
            trajectory's rotations (``follow_trajectory``).
        tolerance: Largest angle [rad], > 0.
        follow_trajectory: ``keep = "trajectory"``: ``R_ref(t)`` is the
            rotation of the task's SE(3) path (a ``pose_csv`` trajectory) at
            every point.
    """

    rotation: tuple[tuple[float, ...], ...] | None
    tolerance: float
    follow_trajectory: bool = False


@dataclass(frozen=True)
class TaskSpec:
    """One ``[[tasks]]`` entry: an end-effector path, its sampling and motion.

    Attributes:
        name: Task name (unique).
        end_effector: Tracked end-effector frame.
        duration: Task time t_f [s].
        sample_step: Time between samples Delta t [s] (also the step of the
            effort quadrature, eq. 3.3.22).
        trajectory: :class:`CircleTrajectory`, :class:`PolygonTrajectory`,
            :class:`CsvTrajectory`, :class:`HelixTrajectory`,
            :class:`LineTrajectory`, :class:`WaypointTrajectory` or
            :class:`PoseCsvTrajectory`.
        motion: The B-spline settings and IK seed.
        tracking: The tracking band.
        orientation: The tool's orientation constraint (``[tasks.orientation]``), or None.
    """

    name: str
    end_effector: str
    duration: float
    sample_step: float
    trajectory: (CircleTrajectory | PolygonTrajectory | CsvTrajectory | HelixTrajectory | LineTrajectory
                 | WaypointTrajectory | PoseCsvTrajectory)
    motion: MotionSpec = MotionSpec()
    tracking: TrackingSpec = TrackingSpec()
    orientation: OrientationSpec | None = None

    @property
    def n_samples(self) -> int:
        """Number of samples N = duration / sample_step + 1."""
        return int(round(self.duration / self.sample_step)) + 1

    def sample_times(self) -> np.ndarray:
        """(N,) times 0, Delta t, ..., duration [s] (both ends included).

        Raises:
            ProblemFileError: duration is not a multiple of sample_step
                (within :data:`STEP_TOLERANCE`).
        """
        n = self.n_samples - 1
        if n < 1 or abs(n * self.sample_step - self.duration) > STEP_TOLERANCE:
            raise ProblemFileError(
                f"task '{self.name}': duration {self.duration} s is not a multiple of sample_step {self.sample_step} s"
            )
        times = np.arange(n + 1) * self.sample_step
        times[-1] = self.duration
        return times

    def reference_positions(self) -> np.ndarray:
        """(N, 3) desired end-effector positions at :meth:`sample_times` [m], base frame."""
        return self.trajectory.positions(self.sample_times(), self.duration)

    def build_spline(self) -> ClampedBSpline:
        """The task's :class:`~codesign_nlp.model.bspline.ClampedBSpline` on [0, duration]."""
        return ClampedBSpline(self.motion.degree, self.motion.n_control, self.duration)


# ================================================= objective, constraints
@dataclass(frozen=True)
class ObjectiveSpec:
    """``[objective]``: ``weight * 1/2 int tau^T tau dt`` (or the Joule losses), summed over the tasks, plus a
    regularisation.

    Attributes:
        kind: One of :data:`OBJECTIVE_KINDS`: ``"effort"`` (``1/2 int
            tau^T tau dt``, eq. 3.1.3; with ``[[actuators]]`` the joint torques
            include the reflected rotor inertia) or ``"joule"`` (the motors'
            Joule losses ``int sum_j R_j (tau_j / (k_t,j N_j))^2 dt`` [J],
            needs a motor on every joint of the chains;
            :mod:`codesign_nlp.model.actuators`), ``"positive_work"`` (``int
            sum_j max(0, tau_j dq_j) dt`` [J]) or ``"electrical"`` (``int
            max(P, 0) + eta min(P, 0) dt`` [J] of each chain's electrical power
            ``P = sum_j R_j I_j^2 + tau_j dq_j``); these two are minimised in
            the exact slack form of :mod:`codesign_nlp.nlp.energy`. ``"joule"``,
            ``"positive_work"`` and ``"electrical"`` need a motor on every
            joint of the chains.
        weight: Positive factor [-].
        quadrature: How the integral is discretised (:data:`QUADRATURE_RULES`):
            ``"samples"`` is the thesis's ``1/2 Delta t sum_j tau_j^T tau_j``
            over the samples (eq. 3.3.22); ``"gauss"`` is Gauss-Legendre with
            :data:`codesign_nlp.nlp.quadrature.GAUSS_POINTS` points per knot
            span of the joint B-spline (gait problems always use the samples:
            their forces and trunk equation live there).
        regularization: ``rho >= 0`` of the extra term ``1/2 rho int
            (|dq|^2 + |ddq|^2) dt`` [N^2 m^2 s^4 / rad^2 numerically; the
            velocity and acceleration terms are summed as numbers], on the
            same quadrature; it keeps joints that do not move the tracked
            point still and is reported apart from the effort.
        regeneration_efficiency: Share ``eta`` of negative electrical power
            recovered [-] (in [0, 1]): in the reported electrical energy, and
            in the objective with ``kind = "electrical"``.
        torque_regularization: ``rho_tau >= 0`` of ``1/2 rho_tau int tau^T tau
            dt`` added to an energy objective (:data:`ENERGY_OBJECTIVE_KINDS`;
            0 elsewhere), reported with the regularisation, not the energy.
    """

    kind: str = "effort"
    weight: float = 1.0
    quadrature: str = "gauss"
    regularization: float = DEFAULT_REGULARIZATION
    regeneration_efficiency: float = 0.0
    torque_regularization: float = 0.0


@dataclass(frozen=True)
class SingularitySpec:
    """``[constraints.singularity]``: a margin from singularity at every tracking point of some chains.

    ``J`` is the tracked frame's positional Jacobian (base frame) restricted
    to the tracked axes; the rows (:mod:`codesign_nlp.nlp.singularity`) are
    ``det(G) >= margin^2`` for ``"manipulability"`` (``sqrt(det(J J^T)) >=
    margin``) and ``e_k(G - margin^2 I) >= 0`` for ``"min_singular_value"``
    (``sigma_min(J) >= margin``), ``G`` the Gram matrix of ``J``.

    Attributes:
        kind: One of :data:`SINGULARITY_KINDS`.
        margin: The least value [m^r for manipulability with ``r = min(tracked
            axes, joints)``, m for the smallest singular value], >= 0.
        tasks: Names of the constrained tasks (or gait legs).
    """

    kind: str
    margin: float
    tasks: tuple[str, ...]


@dataclass(frozen=True)
class ConstraintsSpec:
    """``[constraints]``; the design bounds come from the design variables.

    Attributes:
        joint_limits: joint name -> (lower, upper) angle [rad], imposed at
            every sample.
        friction_coefficient: Coulomb coefficient mu of the friction pyramid
            ``|f_x|, |f_y| <= mu f_z`` of the stance feet (gait problems,
            thesis eqs. 3.2.18 and 4.2.1) [-].
        singularity: The singularity margin, or None.
        peak_torque: Impose ``|tau_j / N_j| <= peak_torque`` of the joint's
            catalogue motor at every effort point (joints with an actuator).
        motor_speed: Impose ``|N_j dq_j| <= no_load_speed`` of the joint's
            catalogue motor at every effort point (joints with an actuator).
        allowable_stress: sigma_allow [Pa] of the strength rows ``|sigma| <=
            sigma_allow`` of every tube at every effort point
            (:mod:`codesign_nlp.nlp.strength`; tube rule only), or None.
    """

    joint_limits: Mapping[str, tuple[float, float]] = field(default_factory=_empty_mapping)
    friction_coefficient: float = DEFAULT_FRICTION_COEFFICIENT
    singularity: SingularitySpec | None = None
    peak_torque: bool = True
    motor_speed: bool = True
    allowable_stress: float | None = None


@dataclass(frozen=True)
class GaitSpec:
    """``[gait]``: the quasi-static crawl gait of a floating-base problem (thesis 4.2.1).

    The trunk motion and the world foot paths are prescribed by
    :func:`codesign_nlp.problem.gait.quasi_static_gait`; the legs' joint motions are
    B-splines over the whole gait and the stance-foot forces are variables
    (:class:`codesign_nlp.nlp.robot.CodesignNLP`).

    Attributes:
        parameters: The :class:`~codesign_nlp.problem.gait.QuasiStaticGaitParameters`.
        feet: Leg name (``"FR"``, ``"FL"``, ``"RR"``, ``"RL"``) -> its foot
            (end-effector) frame.
        motion: Degree and control points of every joint's B-spline over
            ``[0, duration]`` (``initial_q`` unused: the IK starts from zero).
        tolerance: Half-width of the foot-tracking band [m], every axis, in
            the trunk frame.
    """

    parameters: QuasiStaticGaitParameters
    feet: Mapping[str, str]
    motion: MotionSpec = MotionSpec()
    tolerance: float = DEFAULT_TOLERANCE

    @property
    def n_samples(self) -> int:
        """Number of samples, duration / sample_step + 1."""
        return self.parameters.n_samples

    def build_spline(self) -> ClampedBSpline:
        """The joints' :class:`~codesign_nlp.model.bspline.ClampedBSpline` on [0, duration]."""
        return ClampedBSpline(self.motion.degree, self.motion.n_control, self.parameters.duration)


DesignVariableSpec = TranslationVariableSpec | LinkLengthVariableSpec | FrameVariableSpec


@dataclass(frozen=True)
class Problem:
    """A co-design problem statement (no solver settings).

    Attributes:
        name: Problem name.
        description: Free text.
        path: Absolute path of the problem file.
        sha256: Hex SHA-256 of the file's text encoded as UTF-8 (its bytes,
            less a UTF-8 byte-order mark).
        gravity: Gravity in the world (= base) frame [m/s^2].
        robot: The robot and its design rule.
        design_variables: Translation/link-length/frame variable specs.
        tasks: The tasks, in file order.
        objective: The objective.
        constraints: Extra constraints.
        gait: The prescribed gait of a legged floating-base problem (None
            otherwise; then ``tasks`` is empty).
        actuators: The ``[[actuators]]`` (motors and gear ratios), may be empty.
        source_text: The problem file's text as read (what ``result.json``
            embeds, so that a result folder is self-contained).
    """

    name: str
    description: str
    path: Path
    sha256: str
    gravity: tuple[float, float, float]
    robot: RobotSpec
    design_variables: tuple[DesignVariableSpec, ...]
    tasks: tuple[TaskSpec, ...]
    objective: ObjectiveSpec = ObjectiveSpec()
    constraints: ConstraintsSpec = ConstraintsSpec()
    gait: GaitSpec | None = None
    actuators: tuple[Actuator, ...] = ()
    source_text: str = field(default="", repr=False, compare=False)
    _gaits: dict = field(default_factory=dict, init=False, repr=False, compare=False)  # feet -> built Gait

    @property
    def floating_base(self) -> bool:
        """Whether the base is a free-flyer."""
        return self.robot.floating_base

    def nominal_feet(self, design: Design | None = None) -> dict[str, np.ndarray]:
        """Leg -> world foot position at t = 0 [m]: on the ground (z = 0) below
        the zero-configuration foot of the design, with the trunk frame
        ``trunk_height`` above the ground and at the world origin.

        When ``trunk_height`` equals the feet's depth below the trunk frame
        the legs start in their zero configuration; a lower trunk bends them
        (the joint angles come from the inverse kinematics of the initial
        guess; a trunk too high for the legs' reach is an unreachable task).

        Raises:
            ProblemFileError: the problem has no ``[gait]``.
        """
        if self.gait is None:
            raise ProblemFileError(f"{self.path}: the problem has no [gait]")
        design = self.build_design() if design is None else design
        ground = np.array([1.0, 1.0, 0.0])
        return {leg: design[frame].position * ground for leg, frame in self.gait.feet.items()}

    def build_gait(self, design: Design | None = None) -> Gait:
        """The sampled :class:`~codesign_nlp.problem.gait.Gait` from the design's feet (thesis 4.2.1).

        Built once per foot placement and kept (the same object is returned again).

        Raises:
            ProblemFileError: no ``[gait]``.
            GaitError: the feet are not on the ground or no trunk path keeps
                the CoM/ZMP margins.
        """
        feet = self.nominal_feet(design)
        key = tuple((leg, position.tobytes()) for leg, position in feet.items())
        if key not in self._gaits:  # the loader validates the gait; the NLP reuses it
            self._gaits[key] = quasi_static_gait(feet, self.gait.parameters)
        return self._gaits[key]

    def build_design(self) -> Design:
        """The initial design (see :meth:`RobotSpec.build_design`)."""
        return self.robot.build_design()

    def build_model_inertias(self) -> tuple[dict[str, pin.Inertia], pin.Inertia | None]:
        """Model inertias (see :meth:`RobotSpec.build_model_inertias`)."""
        return self.robot.build_model_inertias()

    def build_design_rule(self) -> DesignRule:
        """The design rule (see :meth:`RobotSpec.build_design_rule`)."""
        return self.robot.build_design_rule()

    def build_parametrization(self, design: Design | None = None) -> DesignParametrization:
        """The :class:`~codesign_nlp.model.design_variables.DesignParametrization` of the design variables.

        Args:
            design: Initial design (default :meth:`build_design`).
        """
        design = self.build_design() if design is None else design
        return DesignParametrization(design, self.design_variables)

    def build_actuators(self, offset: int, design: Design | None = None) -> ActuatorSet:
        """The :class:`~codesign_nlp.model.actuators.ActuatorSet` of the actuators.

        Args:
            offset: Index in x of the first gear-ratio variable.
            design: Initial design (default :meth:`build_design`).
        """
        design = self.build_design() if design is None else design
        return ActuatorSet(design.joint_names, self.actuators, offset)
