"""Problem statements: frozen dataclasses read from TOML problem files.

A problem file (``problems/*.toml``, read with :mod:`tomllib`) states *what*
is optimised: the robot and its design rule, the design variables, the tasks,
the objective and the constraints. *How* it is solved lives in its
``[solver]`` table, read into a separate
:class:`~codesign_nlp.solvers.settings.SolverSettings` by
:func:`load_solver_settings` (never part of :class:`Problem`). Every key, its
type, default and unit is documented in ``docs/problem-files.md``.

Validation is strict: an unknown key anywhere, a value of the wrong type, a
value out of range, a frame that does not exist, bounds that exclude the
initial design, ... all raise :class:`~codesign_nlp.exceptions.ProblemFileError`
whose message starts with the file and the dotted key path, e.g.
``planar.toml: tasks[1].trajectory.diameter must be > 0, got -1.0``
(arrays of tables are indexed from 0).

Runtime objects are built from the statement by :meth:`Problem.build_design`,
:meth:`Problem.build_design_rule`, :meth:`Problem.build_parametrization`,
:meth:`TaskSpec.sample_times`, :meth:`TaskSpec.reference_positions` and
:meth:`TaskSpec.build_spline`. Whether the tasks are reachable is checked
later, by the NLP's initial inverse kinematics.
"""

from __future__ import annotations

import difflib
import functools
import hashlib
import math
import tomllib
import types
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, Mapping, NoReturn, Sequence

import numpy as np
import pinocchio as pin

from codesign_nlp.model.design import FRAME_KINDS, Design, Frame, design_from_pinocchio_model
from codesign_nlp.exceptions import CodesignError, DesignError, GaitError, InputShapeError, ProblemFileError
from codesign_nlp.problem.gait import LEGS, QuasiStaticGaitParameters
from codesign_nlp.nlp.options import CONSTRAINT_CURVATURES, TranscriptionOptions
from codesign_nlp.solvers.settings import SolverSettings
from codesign_nlp.problem.trajectories import (
    DIRECTIONS,
    TIME_LAWS,
    circle_trajectory,
    csv_trajectory,
    plane_basis,
    polygon_trajectory,
)

__all__ = [
    "CircleTrajectory",
    "ConstraintsSpec",
    "CsvTrajectory",
    "DesignRuleSpec",
    "FrameSpec",
    "FrameVariableSpec",
    "GaitSpec",
    "LinkLengthVariableSpec",
    "MotionSpec",
    "ObjectiveSpec",
    "PolygonTrajectory",
    "Problem",
    "RobotSpec",
    "TaskSpec",
    "TrackingSpec",
    "TranslationVariableSpec",
    "TrunkSpec",
    "load_problem",
    "load_problem_with_settings",
    "load_solver_settings",
    "load_transcription_options",
]

AXES = ("x", "y", "z")
DESIGN_RULE_KINDS = ("point_mass_rod", "model_inertia")
DESIGN_VARIABLE_KINDS = ("translation", "link_length", "frame")
OBJECTIVE_KINDS = ("effort",)
TRAJECTORY_KINDS = ("circle", "triangle", "square", "polygon", "csv")
DEFAULT_GRAVITY = (0.0, 0.0, -9.81)  # [m/s^2]
DEFAULT_SAMPLE_STEP = 0.05  # [s]
DEFAULT_DEGREE = 3
DEFAULT_N_CONTROL = 25
DEFAULT_TOLERANCE = 1e-4  # [m]
DEFAULT_FRICTION_COEFFICIENT = 0.6  # [-] Coulomb mu of the friction pyramid (thesis eq. 3.2.18)
_UNIT_TOLERANCE = 1e-6  # unit vectors and rotation matrices
_STEP_TOLERANCE = 1e-9  # [s]: duration must be a multiple of sample_step up to this
_MISSING = object()


# =========================================================== TOML reading
def _type_name(value: Any) -> str:
    names = {bool: "boolean", int: "integer", float: "number", str: "string", list: "array", dict: "table"}
    return names.get(type(value), type(value).__name__)


def _show(value: Any) -> str:
    return f"{value!r} ({_type_name(value)})"


class _Table:
    """A TOML table with its dotted path, typed getters and unknown-key checks."""

    def __init__(self, data: Mapping[str, Any], where: str, file: str):
        self.data = data
        self.where = where
        self.file = file

    def path(self, key: str) -> str:
        return f"{self.where}.{key}" if self.where else key

    def fail(self, key: str | None, message: str) -> NoReturn:
        where = self.path(key) if key is not None else self.where
        separator = "" if message.startswith(":") else " "
        if not where:
            raise ProblemFileError(f"{self.file}: {message.lstrip(': ')}")
        raise ProblemFileError(f"{self.file}: {where}{separator}{message}")

    def __contains__(self, key: str) -> bool:
        return key in self.data

    def check_keys(self, allowed: Sequence[str], what: str = "") -> None:
        """Refuse keys outside ``allowed`` (before reading, so typos are named first)."""
        for key in self.data:
            if key not in allowed:
                close = difflib.get_close_matches(key, allowed, n=1)
                hint = f"; did you mean '{close[0]}'?" if close else ""
                self.fail(key, f"is not a known key{what} (known keys: {', '.join(sorted(allowed))}){hint}")

    def take(self, key: str, default: Any = _MISSING) -> Any:
        if key not in self.data:
            if default is _MISSING:
                self.fail(key, "is required but missing")
            return default
        return self.data[key]

    # ---------------------------------------------------------- typed getters
    def string(self, key: str, default: Any = _MISSING, choices: Sequence[str] | None = None) -> Any:
        value = self.take(key, default)
        if value is default and key not in self.data:
            return value
        if not isinstance(value, str):
            self.fail(key, f"must be a string, got {_show(value)}")
        if choices is not None and value not in choices:
            self.fail(key, f"must be one of {list(choices)}, got {value!r}")
        return value

    def _number(self, key: str, value: Any) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            self.fail(key, f"must be a number, got {_show(value)}")
        if not math.isfinite(value):
            self.fail(key, f"must be finite, got {value!r}")
        return float(value)

    def number(self, key: str, default: Any = _MISSING, *, gt: float | None = None, ge: float | None = None) -> Any:
        value = self.take(key, default)
        if key not in self.data:
            return value
        value = self._number(key, value)
        if gt is not None and not value > gt:
            self.fail(key, f"must be > {gt:g}, got {value!r}")
        if ge is not None and not value >= ge:
            self.fail(key, f"must be >= {ge:g}, got {value!r}")
        return value

    def integer(self, key: str, default: Any = _MISSING, *, ge: int | None = None) -> Any:
        value = self.take(key, default)
        if key not in self.data:
            return value
        if isinstance(value, bool) or not isinstance(value, int):
            self.fail(key, f"must be an integer, got {_show(value)}")
        if ge is not None and value < ge:
            self.fail(key, f"must be >= {ge}, got {value!r}")
        return value

    def boolean(self, key: str, default: Any = _MISSING) -> Any:
        value = self.take(key, default)
        if key in self.data and not isinstance(value, bool):
            self.fail(key, f"must be a boolean (true or false), got {_show(value)}")
        return value

    def vector(self, key: str, n: int | None, default: Any = _MISSING) -> Any:
        value = self.take(key, default)
        if key not in self.data:
            return value
        if not isinstance(value, list):
            count = f"{n} " if n is not None else ""
            self.fail(key, f"must be an array of {count}numbers, got {_show(value)}")
        if n is not None and len(value) != n:
            self.fail(key, f"must have {n} entries, got {len(value)}")
        return tuple(self._number(f"{key}[{k}]", v) for k, v in enumerate(value))

    def matrix3(self, key: str) -> tuple[tuple[float, ...], ...]:
        value = self.take(key)
        if not isinstance(value, list) or len(value) != 3:
            self.fail(key, f"must be a 3x3 array of rows [[..], [..], [..]], got {_show(value)}")
        rows = []
        for k, row in enumerate(value):
            if not isinstance(row, list) or len(row) != 3:
                self.fail(f"{key}[{k}]", f"must be a row of 3 numbers, got {_show(row)}")
            rows.append(tuple(self._number(f"{key}[{k}][{c}]", v) for c, v in enumerate(row)))
        return tuple(rows)

    def strings(self, key: str, default: Any = _MISSING) -> Any:
        value = self.take(key, default)
        if key not in self.data:
            return value
        if not isinstance(value, list):
            self.fail(key, f"must be an array of strings, got {_show(value)}")
        for k, v in enumerate(value):
            if not isinstance(v, str):
                self.fail(f"{key}[{k}]", f"must be a string, got {_show(v)}")
        return tuple(value)

    def table(self, key: str, required: bool = False) -> "_Table":
        value = self.take(key, _MISSING if required else {})
        if not isinstance(value, dict):
            self.fail(key, f"must be a table, got {_show(value)}")
        return _Table(value, self.path(key), self.file)

    def tables(self, key: str, required: bool = False) -> list["_Table"]:
        value = self.take(key, _MISSING if required else [])
        if not isinstance(value, list) or not all(isinstance(v, dict) for v in value):
            self.fail(key, f"must be an array of tables ([[{self.path(key)}]]), got {_show(value)}")
        return [_Table(v, f"{self.path(key)}[{k}]", self.file) for k, v in enumerate(value)]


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
    rotation: tuple[tuple[float, float, float], ...] = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))

    def placement(self) -> np.ndarray:
        """(4, 4) homogeneous pose in the base frame [m]."""
        T = np.eye(4)
        T[:3, :3] = np.array(self.rotation, dtype=float)
        T[:3, 3] = self.position
        return T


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

    def to_inertia(self) -> pin.Inertia:
        """The trunk as a ``pin.Inertia`` in the base frame."""
        xx, yy, zz, xy, xz, yz = self.inertia
        I = np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])
        return pin.Inertia(self.mass, np.array(self.com, dtype=float), I)


@dataclass(frozen=True)
class DesignRuleSpec:
    """``[robot.design_rule]``: how link inertias follow the design.

    Attributes:
        kind: ``"point_mass_rod"`` (thesis A.2) or ``"model_inertia"``.
        linear_density: Rod density [kg/m] (point_mass_rod only, else None).
        point_masses: frame -> point mass at its origin [kg] (point_mass_rod).
    """

    kind: str
    linear_density: float | None = None
    point_masses: Mapping[str, float] = field(default_factory=lambda: types.MappingProxyType({}))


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
    """

    source: str
    frames: tuple[FrameSpec, ...]
    model: str | None
    urdf: Path | None
    end_effectors: tuple[str, ...]
    floating_base: bool
    design_rule: DesignRuleSpec
    trunk: TrunkSpec | None

    def _model_design(self) -> tuple[Design, dict[str, pin.Inertia], pin.Inertia | None]:
        model = _load_model(self.source, self.model if self.source == "model" else str(self.urdf), self.floating_base)
        return design_from_pinocchio_model(model, self.end_effectors)

    def build_design(self) -> Design:
        """The initial :class:`~codesign_nlp.model.design.Design` (base frame, zero configuration)."""
        if self.source == "frames":
            return Design(Frame(f.name, f.kind, f.parent, f.placement()) for f in self.frames)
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

    def build_design_rule(self):
        """The :class:`~codesign_nlp.model.design_rules.DesignRule` of ``design_rule``."""
        from codesign_nlp.model.design_rules import ModelInertiaRule, PointMassRodRule

        joint_inertias, base_inertia = self.build_model_inertias()
        if self.design_rule.kind == "point_mass_rod":
            return PointMassRodRule(
                dict(self.design_rule.point_masses),
                float(self.design_rule.linear_density),
                base_inertia=base_inertia if self.floating_base else None,
            )
        return ModelInertiaRule(joint_inertias, base_inertia if self.floating_base else None)


@functools.lru_cache(maxsize=16)
def _load_model(source: str, reference: str, floating_base: bool) -> pin.Model:
    """Pinocchio model of an example-robot-data name or a URDF path (cached)."""
    if source == "model":
        import example_robot_data

        return example_robot_data.load(reference).model
    if floating_base:
        return pin.buildModelFromUrdf(reference, pin.JointModelFreeFlyer())
    return pin.buildModelFromUrdf(reference)


def _has_free_flyer(model: pin.Model) -> bool:
    return model.njoints > 1 and model.joints[1].shortname() == "JointModelFreeFlyer"


# ================================================== design variable specs
@dataclass(frozen=True)
class TranslationVariableSpec:
    """``kind = "translation"``: one base-frame coordinate of a frame origin [m].

    Attributes mirror :class:`codesign_nlp.model.design_variables.FrameTranslation`;
    ``lower``/``upper`` bound the coordinate itself (not its change).
    """

    name: str
    frame: str
    axis: str
    lower: float
    upper: float
    mirror: str | None = None
    move_descendants: bool = False
    kind: str = "translation"

    def build(self):
        """The :class:`~codesign_nlp.model.design_variables.FrameTranslation`."""
        from codesign_nlp.model.design_variables import FrameTranslation

        return FrameTranslation(
            self.frame, self.axis, self.lower, self.upper,
            mirror=self.mirror, move_descendants=self.move_descendants, name=self.name,
        )


@dataclass(frozen=True)
class LinkLengthVariableSpec:
    """``kind = "link_length"``: distance from ``parent`` to its child ``child`` [m].

    Attributes mirror :class:`codesign_nlp.model.design_variables.LinkLength`.
    """

    name: str
    parent: str
    child: str
    lower: float
    upper: float
    mirror: tuple[str, str] | None = None
    kind: str = "link_length"

    def build(self):
        """The :class:`~codesign_nlp.model.design_variables.LinkLength`."""
        from codesign_nlp.model.design_variables import LinkLength

        return LinkLength(self.parent, self.child, self.lower, self.upper, mirror=self.mirror, name=self.name)


@dataclass(frozen=True)
class FrameVariableSpec:
    """``kind = "frame"``: the whole twist eta = (v [m], w [rad]) of one frame.

    Attributes mirror :class:`codesign_nlp.model.design_variables.FramePerturbation`;
    ``lower``/``upper`` bound eta, which starts at 0.
    """

    name: str
    frame: str
    lower: tuple[float, ...]
    upper: tuple[float, ...]
    mirror: str | None = None
    kind: str = "frame"

    def build(self):
        """The :class:`~codesign_nlp.model.design_variables.FramePerturbation`."""
        from codesign_nlp.model.design_variables import FramePerturbation

        return FramePerturbation(self.frame, self.lower, self.upper, mirror=self.mirror, name=self.name)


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
    """``[tasks.tracking]``: the band |p_a(t_j) - p_ref,a(t_j)| <= tolerance.

    Attributes:
        axes: Tracked base-frame axes, in x, y, z order.
        tolerance: Half-width of the band [m].
    """

    axes: tuple[str, ...] = AXES
    tolerance: float = DEFAULT_TOLERANCE

    @property
    def axis_indices(self) -> tuple[int, ...]:
        """Tracked components as indices 0, 1, 2."""
        return tuple(AXES.index(a) for a in self.axes)


@dataclass(frozen=True)
class TaskSpec:
    """One ``[[tasks]]`` entry: an end-effector path, its sampling and motion.

    Attributes:
        name: Task name (unique).
        end_effector: Tracked end-effector frame.
        duration: Task time t_f [s].
        sample_step: Time between samples Delta t [s] (also the step of the
            effort quadrature, eq. 3.3.22).
        trajectory: :class:`CircleTrajectory`, :class:`PolygonTrajectory` or
            :class:`CsvTrajectory`.
        motion: The B-spline settings and IK seed.
        tracking: The tracking band.
    """

    name: str
    end_effector: str
    duration: float
    sample_step: float
    trajectory: CircleTrajectory | PolygonTrajectory | CsvTrajectory
    motion: MotionSpec = MotionSpec()
    tracking: TrackingSpec = TrackingSpec()

    @property
    def n_samples(self) -> int:
        """Number of samples N = duration / sample_step + 1."""
        return int(round(self.duration / self.sample_step)) + 1

    def sample_times(self) -> np.ndarray:
        """(N,) times 0, Delta t, ..., duration [s] (both ends included).

        Raises:
            ProblemFileError: duration is not a multiple of sample_step
                (within 1e-9 s).
        """
        n = self.n_samples - 1
        if n < 1 or abs(n * self.sample_step - self.duration) > _STEP_TOLERANCE:
            raise ProblemFileError(
                f"task '{self.name}': duration {self.duration} s is not a multiple of sample_step {self.sample_step} s"
            )
        times = np.arange(n + 1) * self.sample_step
        times[-1] = self.duration
        return times

    def reference_positions(self) -> np.ndarray:
        """(N, 3) desired end-effector positions at :meth:`sample_times` [m], base frame."""
        return self.trajectory.positions(self.sample_times(), self.duration)

    def build_spline(self):
        """The task's :class:`~codesign_nlp.model.bspline.ClampedBSpline` on [0, duration]."""
        from codesign_nlp.model.bspline import ClampedBSpline

        return ClampedBSpline(self.motion.degree, self.motion.n_control, self.duration)


# ================================================= objective, constraints
@dataclass(frozen=True)
class ObjectiveSpec:
    """``[objective]``: ``weight * 1/2 int tau^T tau dt``, summed over the tasks.

    Discretised as eq. 3.3.22: ``1/2 Delta t sum_j tau_j^T tau_j``.

    Attributes:
        kind: ``"effort"`` (the only kind).
        weight: Positive factor [-].
    """

    kind: str = "effort"
    weight: float = 1.0


@dataclass(frozen=True)
class ConstraintsSpec:
    """``[constraints]``; the design bounds come from the design variables.

    Attributes:
        joint_limits: joint name -> (lower, upper) angle [rad], imposed at
            every sample.
        friction_coefficient: Coulomb coefficient mu of the friction pyramid
            ``|f_x|, |f_y| <= mu f_z`` of the stance feet (gait problems,
            thesis eqs. 3.2.18 and 4.2.1) [-].
    """

    joint_limits: Mapping[str, tuple[float, float]] = field(default_factory=lambda: types.MappingProxyType({}))
    friction_coefficient: float = DEFAULT_FRICTION_COEFFICIENT


@dataclass(frozen=True)
class GaitSpec:
    """``[gait]``: the quasi-static crawl gait of a floating-base problem (thesis 4.2.1).

    The trunk motion and the world foot paths are prescribed by
    :func:`codesign_nlp.problem.gait.quasi_static_gait`; the legs' joint motions are
    B-splines over the whole gait and the stance-foot forces are variables
    (:class:`codesign_nlp.nlp.legged.LeggedCodesignNLP`).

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

    def build_spline(self):
        """The joints' :class:`~codesign_nlp.model.bspline.ClampedBSpline` on [0, duration]."""
        from codesign_nlp.model.bspline import ClampedBSpline

        return ClampedBSpline(self.motion.degree, self.motion.n_control, self.parameters.duration)


@dataclass(frozen=True)
class Problem:
    """A co-design problem statement (no solver settings).

    Attributes:
        name: Problem name.
        description: Free text.
        path: Absolute path of the problem file.
        sha256: Hex SHA-256 of the file's bytes.
        gravity: Gravity in the world (= base) frame [m/s^2].
        robot: The robot and its design rule.
        design_variables: Translation/link-length/frame variable specs.
        tasks: The tasks, in file order.
        objective: The objective.
        constraints: Extra constraints.
        gait: The prescribed gait of a legged floating-base problem (None
            otherwise; then ``tasks`` is empty).
    """

    name: str
    description: str
    path: Path
    sha256: str
    gravity: tuple[float, float, float]
    robot: RobotSpec
    design_variables: tuple[TranslationVariableSpec | LinkLengthVariableSpec | FrameVariableSpec, ...]
    tasks: tuple[TaskSpec, ...]
    objective: ObjectiveSpec = ObjectiveSpec()
    constraints: ConstraintsSpec = ConstraintsSpec()
    gait: GaitSpec | None = None

    @property
    def floating_base(self) -> bool:
        """Whether the base is a free-flyer."""
        return self.robot.floating_base

    def nominal_feet(self, design: Design | None = None) -> dict[str, np.ndarray]:
        """Leg -> world foot position at t = 0 [m]: the zero-configuration foot
        of the design, with the trunk frame ``trunk_height`` above the ground.

        Raises:
            ProblemFileError: the problem has no ``[gait]``.
        """
        if self.gait is None:
            raise ProblemFileError(f"{self.path}: the problem has no [gait]")
        design = self.build_design() if design is None else design
        lift = np.array([0.0, 0.0, self.gait.parameters.trunk_height])
        return {leg: design[frame].position + lift for leg, frame in self.gait.feet.items()}

    def build_gait(self, design: Design | None = None):
        """The sampled :class:`~codesign_nlp.problem.gait.Gait` from the design's feet (thesis 4.2.1).

        Raises:
            ProblemFileError: no ``[gait]``.
            GaitError: the feet are not on the ground or no trunk path keeps
                the CoM/ZMP margins.
        """
        from codesign_nlp.problem.gait import quasi_static_gait

        return quasi_static_gait(self.nominal_feet(design), self.gait.parameters)

    def build_design(self) -> Design:
        """The initial design (see :meth:`RobotSpec.build_design`)."""
        return self.robot.build_design()

    def build_model_inertias(self) -> tuple[dict[str, pin.Inertia], pin.Inertia | None]:
        """Model inertias (see :meth:`RobotSpec.build_model_inertias`)."""
        return self.robot.build_model_inertias()

    def build_design_rule(self):
        """The design rule (see :meth:`RobotSpec.build_design_rule`)."""
        return self.robot.build_design_rule()

    def build_parametrization(self, design: Design | None = None):
        """The :class:`~codesign_nlp.model.design_variables.DesignParametrization`.

        Args:
            design: Initial design (default :meth:`build_design`).
        """
        from codesign_nlp.model.design_variables import DesignParametrization

        design = self.build_design() if design is None else design
        return DesignParametrization(design, [v.build() for v in self.design_variables])


# ================================================================ parsing
_TOP_KEYS = (
    "name", "description", "gravity", "robot", "design_variables", "tasks", "gait", "objective", "constraints",
    "solver", "transcription",
)


def _read(path: str | Path) -> tuple[Path, str, bytes, dict]:
    path = Path(path)
    file = str(path)
    try:
        raw = path.read_bytes()
    except OSError as error:
        raise ProblemFileError(f"{file}: cannot read problem file ({error.strerror or error})") from None
    try:
        data = tomllib.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, tomllib.TOMLDecodeError) as error:
        raise ProblemFileError(f"{file}: invalid TOML: {error}") from None
    return path, file, raw, data


def load_problem(path: str | Path) -> Problem:
    """Read and validate a problem file.

    The ``[solver]`` table is validated too (a bad solver setting fails
    here), but it is returned only by :func:`load_solver_settings`.

    Args:
        path: The ``.toml`` file.

    Returns:
        The frozen :class:`Problem`.

    Raises:
        ProblemFileError: unreadable or invalid TOML, an unknown key, a wrong
            type or value, a frame or joint that does not exist, bounds that
            exclude the initial design (the message names the file and key).
    """
    path, file, raw, data = _read(path)
    root = _Table(data, "", file)
    root.check_keys(_TOP_KEYS, " at the top level")
    _parse_solver(root.table("solver"))
    _parse_transcription(root.table("transcription"), root.table("solver"))
    name = root.string("name")
    description = root.string("description", "")
    gravity = root.vector("gravity", 3, DEFAULT_GRAVITY)
    robot, design = _parse_robot(root.table("robot", required=True), path.parent)
    variables = _parse_design_variables(root, design)
    gait = None
    if "gait" in root:
        if not robot.floating_base:
            root.fail("gait", "is only used with a floating base (robot.floating_base = true)")
        if "tasks" in root:
            root.fail("tasks", "cannot be given together with [gait] (the gait prescribes the feet)")
        gait = _parse_gait(root.table("gait"), design)
    task_tables = root.tables("tasks", required=gait is None)
    if gait is None and not task_tables:
        root.fail("tasks", "must hold at least one [[tasks]] entry")
    tasks = []
    for t in task_tables:
        task = _parse_task(t, design, path.parent)
        if any(other.name == task.name for other in tasks):
            t.fail("name", f"'{task.name}' is used by another task (task names must be unique)")
        tasks.append(task)
    objective = _parse_objective(root.table("objective"))
    constraints = _parse_constraints(root.table("constraints"), design)
    problem = Problem(
        name=name,
        description=description,
        path=path.resolve(),
        sha256=hashlib.sha256(raw).hexdigest(),
        gravity=tuple(gravity),
        robot=robot,
        design_variables=tuple(variables),
        tasks=tuple(tasks),
        objective=objective,
        constraints=constraints,
        gait=gait,
    )
    if gait is not None:
        try:
            problem.build_gait(design)
        except (GaitError, InputShapeError) as error:
            raise ProblemFileError(f"{file}: gait: {error}") from None
    try:
        problem.build_design_rule().link_inertias(design)
    except (DesignError, InputShapeError) as error:
        raise ProblemFileError(f"{file}: robot.design_rule: {error}") from None
    try:
        problem.build_parametrization(design)
    except (DesignError, InputShapeError) as error:
        raise ProblemFileError(f"{file}: design_variables: {error}") from None
    return problem


def load_solver_settings(path: str | Path) -> SolverSettings:
    """Read the ``[solver]`` table of a problem file (defaults if absent).

    Args:
        path: The ``.toml`` file.

    Returns:
        The :class:`~codesign_nlp.solvers.settings.SolverSettings`.

    Raises:
        ProblemFileError: unreadable or invalid TOML, or an invalid solver
            setting (e.g. ``solver.linear_solver = "ma97"``).
    """
    _, file, _, data = _read(path)
    root = _Table(data, "", file)
    return _parse_solver(root.table("solver"))


def load_transcription_options(path: str | Path) -> TranscriptionOptions:
    """Read the ``[transcription]`` table of a problem file (defaults if absent).

    ``[solver] constraint_curvature`` (where it was documented before) is read
    as the same option; giving it in both tables is an error.

    Raises:
        ProblemFileError: unreadable or invalid TOML, or an invalid option.
    """
    _, file, _, data = _read(path)
    root = _Table(data, "", file)
    return _parse_transcription(root.table("transcription"), root.table("solver"))


def load_problem_with_settings(path: str | Path) -> tuple[Problem, SolverSettings]:
    """:func:`load_problem` and :func:`load_solver_settings` of one file."""
    return load_problem(path), load_solver_settings(path)


def _parse_transcription(t: _Table, solver: _Table) -> TranscriptionOptions:
    t.check_keys(("constraint_curvature",), " of [transcription]")
    values = {}
    if "constraint_curvature" in solver:
        if "constraint_curvature" in t:
            solver.fail("constraint_curvature", "is also given as transcription.constraint_curvature (give it once)")
        values["constraint_curvature"] = solver.string("constraint_curvature", choices=CONSTRAINT_CURVATURES)
    if "constraint_curvature" in t:
        values["constraint_curvature"] = t.string("constraint_curvature", choices=CONSTRAINT_CURVATURES)
    return TranscriptionOptions(**values)


def _parse_solver(t: _Table) -> SolverSettings:
    known = [f.name for f in fields(SolverSettings)]
    t.check_keys(known + ["constraint_curvature"], " of [solver]")  # the latter: a transcription option
    values = {}
    for key in known:
        if key in t:
            value = t.take(key)
            problem = SolverSettings.check_value(key, value)
            if problem is not None:
                t.fail(key, problem)
            values[key] = value
    try:
        return SolverSettings(**values)
    except CodesignError as error:  # pragma: no cover - check_value catches everything first
        t.fail(None, str(error))


# ------------------------------------------------------------------ robot
def _parse_frame(t: _Table) -> FrameSpec:
    t.check_keys(("name", "kind", "parent", "position", "rotation", "z_axis"), " of a robot frame")
    name = t.string("name")
    kind = t.string("kind", choices=FRAME_KINDS)
    if kind == "base":
        if "parent" in t:
            t.fail("parent", f"must not be given for the base frame '{name}'")
        parent = None
        position = t.vector("position", 3, (0.0, 0.0, 0.0))
    else:
        parent = t.string("parent")
        position = t.vector("position", 3)
    if "rotation" in t and "z_axis" in t:
        t.fail("z_axis", f"of frame '{name}' cannot be given together with rotation")
    rotation = FrameSpec.__dataclass_fields__["rotation"].default
    if "rotation" in t:
        R = np.array(t.matrix3("rotation"))
        error = np.abs(R.T @ R - np.eye(3)).max()
        if error > _UNIT_TOLERANCE or np.linalg.det(R) <= 0.0:
            t.fail(
                "rotation",
                f"of frame '{name}' is not a rotation matrix (orthonormal rows, det = +1): "
                f"max |R^T R - I| = {error:.3g}, det = {np.linalg.det(R):.6g}",
            )
        rotation = tuple(tuple(row) for row in R.tolist())
    elif "z_axis" in t:
        z = np.array(t.vector("z_axis", 3))
        norm = float(np.linalg.norm(z))
        if abs(norm - 1.0) > _UNIT_TOLERANCE:
            t.fail("z_axis", f"of frame '{name}' must be a unit vector, got |z_axis| = {norm:.9g}")
        u, v = plane_basis(z)
        rotation = tuple(tuple(row) for row in np.column_stack([u, v, z]).tolist())
    return FrameSpec(name, kind, parent, tuple(position), rotation)


def _parse_robot(t: _Table, folder: Path) -> tuple[RobotSpec, Design]:
    t.check_keys(
        ("frames", "model", "urdf", "end_effectors", "floating_base", "design_rule", "trunk"), " of [robot]"
    )
    sources = [k for k in ("frames", "model", "urdf") if k in t]
    if len(sources) != 1:
        t.fail(None, f"needs exactly one of 'frames', 'model' or 'urdf', got {sources or 'none'}")
    source = sources[0]
    frames: tuple[FrameSpec, ...] = ()
    model_name = None
    urdf = None
    end_effectors: tuple[str, ...] = ()
    floating_given = t.boolean("floating_base", None)
    floating = bool(floating_given)
    if source == "frames":
        if "end_effectors" in t:
            t.fail("end_effectors", "is only used with 'model' or 'urdf' (inline frames have kind = \"end_effector\")")
        frame_tables = t.tables("frames")
        specs = []
        for ft in frame_tables:
            spec = _parse_frame(ft)
            if any(s.name == spec.name for s in specs):
                ft.fail("name", f"'{spec.name}' is used by another frame")
            specs.append(spec)
        names = [s.name for s in specs]
        for ft, spec in zip(frame_tables, specs):
            if spec.parent is not None and spec.parent not in names:
                ft.fail("parent", f"of frame '{spec.name}': frame '{spec.parent}' does not exist (frames: {names})")
        frames = tuple(specs)
        try:
            design = Design(Frame(f.name, f.kind, f.parent, f.placement()) for f in frames)
        except DesignError as error:
            t.fail("frames", f": {error}")
    else:
        end_effectors = t.strings("end_effectors", ())
        if source == "model":
            model_name = t.string("model")
            reference = model_name
        else:
            urdf_text = t.string("urdf")
            urdf = (folder / urdf_text).resolve()
            if not urdf.is_file():
                t.fail("urdf", f"'{urdf_text}' does not exist (resolved to {urdf})")
            reference = str(urdf)
        try:
            model = _load_model(source, reference, floating and source == "urdf")
        except Exception as error:  # example-robot-data / URDF parser errors
            t.fail(source, f"cannot be loaded: {error}")
        if _has_free_flyer(model):
            if floating_given is False:
                t.fail("floating_base", f"is false but the model '{reference}' has a free-flyer root joint")
            floating = True
        elif floating and source == "model":
            t.fail("floating_base", f"is true but the model '{reference}' has no free-flyer root joint")
        try:
            design, _, _ = design_from_pinocchio_model(model, end_effectors)
        except DesignError as error:
            t.fail("end_effectors" if "end-effector" in str(error) else source, f": {error}")
    trunk = None
    if "trunk" in t:
        if not floating:
            t.fail("trunk", "is only used with a floating base (floating_base = true)")
        trunk = _parse_trunk(t.table("trunk"))
    rule = _parse_design_rule(t, source, design)
    spec = RobotSpec(source, frames, model_name, urdf, end_effectors, floating, rule, trunk)
    return spec, design


def _parse_trunk(t: _Table) -> TrunkSpec:
    t.check_keys(("mass", "inertia", "com"), " of [robot.trunk]")
    mass = t.number("mass", gt=0.0)
    inertia = t.vector("inertia", 6, (0.0,) * 6)
    com = t.vector("com", 3, (0.0, 0.0, 0.0))
    xx, yy, zz, xy, xz, yz = inertia
    eigenvalues = np.linalg.eigvalsh(np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]]))
    if eigenvalues.min() < -1e-12:
        t.fail("inertia", f"is not positive semi-definite (eigenvalues {np.round(eigenvalues, 9).tolist()} kg m^2)")
    return TrunkSpec(mass, tuple(inertia), tuple(com))


def _parse_design_rule(robot: _Table, source: str, design: Design) -> DesignRuleSpec:
    if source == "frames" and "design_rule" not in robot:
        robot.fail("design_rule", "is required for inline frames (kind = \"point_mass_rod\")")
    t = robot.table("design_rule")
    default_kind = "model_inertia" if source != "frames" else _MISSING
    kind = t.string("kind", default_kind, choices=DESIGN_RULE_KINDS)
    if kind == "model_inertia":
        t.check_keys(("kind",), " of a model_inertia design rule")
        if source == "frames":
            t.fail("kind", "= \"model_inertia\" needs robot.model or robot.urdf (inline frames have no inertias)")
        return DesignRuleSpec(kind)
    t.check_keys(("kind", "linear_density", "point_masses"), " of a point_mass_rod design rule")
    density = t.number("linear_density", ge=0.0)
    masses_table = t.table("point_masses")
    masses = {}
    for frame, _ in masses_table.data.items():
        if frame not in design:
            masses_table.fail(frame, f": frame '{frame}' does not exist (frames: {list(design.names)})")
        if frame == design.base_name:
            masses_table.fail(frame, ": the base frame cannot carry a point mass (use [robot.trunk])")
        masses[frame] = masses_table.number(frame, ge=0.0)
    return DesignRuleSpec(kind, density, types.MappingProxyType(masses))


# -------------------------------------------------------- design variables
def _frame_name(t: _Table, key: str, design: Design, value: Any = _MISSING) -> str:
    name = t.string(key) if value is _MISSING else value
    if name not in design:
        t.fail(key, f": frame '{name}' does not exist (frames: {list(design.names)})")
    return name


def _parse_design_variables(root: _Table, design: Design) -> list:
    out = []
    for t in root.tables("design_variables"):
        kind = t.string("kind", choices=DESIGN_VARIABLE_KINDS)
        if kind == "translation":
            t.check_keys(("kind", "name", "frame", "axis", "lower", "upper", "mirror", "move_descendants"),
                         " of a translation design variable")
            frame = _frame_name(t, "frame", design)
            axis = t.string("axis", choices=AXES)
            lower, upper = t.number("lower"), t.number("upper")
            mirror = _frame_name(t, "mirror", design) if "mirror" in t else None
            move = t.boolean("move_descendants", False)
            from codesign_nlp.model.design_variables import FrameTranslation

            name = t.string("name", None) or FrameTranslation(frame, axis, lower, upper).label
            spec = TranslationVariableSpec(name, frame, axis, lower, upper, mirror, move)
        elif kind == "link_length":
            t.check_keys(("kind", "name", "parent", "child", "lower", "upper", "mirror"),
                         " of a link_length design variable")
            parent = _frame_name(t, "parent", design)
            child = _frame_name(t, "child", design)
            lower, upper = t.number("lower", gt=0.0), t.number("upper", gt=0.0)
            mirror = None
            if "mirror" in t:
                pair = t.strings("mirror")
                if len(pair) != 2:
                    t.fail("mirror", f"must be [parent, child], got {list(pair)}")
                for name_ in pair:
                    _frame_name(t, "mirror", design, name_)
                mirror = tuple(pair)
            from codesign_nlp.model.design_variables import LinkLength

            name = t.string("name", None) or LinkLength(parent, child, lower, upper).label
            spec = LinkLengthVariableSpec(name, parent, child, lower, upper, mirror)
        else:
            t.check_keys(("kind", "name", "frame", "lower", "upper", "mirror"), " of a frame design variable")
            frame = _frame_name(t, "frame", design)
            lower, upper = t.vector("lower", 6), t.vector("upper", 6)
            mirror = _frame_name(t, "mirror", design) if "mirror" in t else None
            from codesign_nlp.model.design_variables import FramePerturbation

            name = t.string("name", None) or FramePerturbation(frame, lower, upper).label
            spec = FrameVariableSpec(name, frame, tuple(lower), tuple(upper), mirror)
        if any(other.name == spec.name for other in out):
            t.fail("name", f"'{spec.name}' is used by another design variable")
        _check_variable(t, spec, design)
        out.append(spec)
    return out


def _check_variable(t: _Table, spec, design: Design) -> None:
    """Expand one variable on the initial design: frames, mirrors, bounds."""
    try:
        columns = spec.build().columns(design)
    except (DesignError, InputShapeError) as error:
        t.fail(None, f": {error}")
    for column in columns:
        if column.lower > column.upper:
            t.fail("lower", f"('{column.name}') = {column.lower} is above upper = {column.upper}")
        if not column.lower <= column.initial <= column.upper:
            t.fail(
                None,
                f"('{column.name}'): bounds [{column.lower}, {column.upper}] exclude the initial value "
                f"{column.initial:.6g} of the design",
            )


# ------------------------------------------------------------------ tasks
_SHAPE_KEYS = ("center", "normal", "direction", "time_law")


def _parse_trajectory(t: _Table, folder: Path):
    kind = t.string("kind", choices=TRAJECTORY_KINDS)
    if kind == "csv":
        t.check_keys(("kind", "path"), " of a csv trajectory (its times come from the file)")
        text = t.string("path")
        path = (folder / text).resolve()
        if not path.is_file():
            t.fail("path", f"'{text}' does not exist (resolved to {path})")
        return CsvTrajectory(path)
    if kind == "circle":
        t.check_keys(("kind", "diameter", "start_angle", *_SHAPE_KEYS), " of a circle trajectory")
    elif kind == "polygon":
        t.check_keys(("kind", "side_length", "sides", "rotation", *_SHAPE_KEYS), " of a polygon trajectory")
    else:
        t.check_keys(("kind", "side_length", "rotation", *_SHAPE_KEYS), f" of a {kind} trajectory")
    center = t.vector("center", 3)
    normal = np.array(t.vector("normal", 3, (0.0, 0.0, 1.0)))
    norm = float(np.linalg.norm(normal))
    if norm < 1e-12:
        t.fail("normal", "must be a non-zero vector")
    normal = tuple((normal / norm).tolist())
    direction = t.string("direction", "ccw", choices=DIRECTIONS)
    if kind == "circle":
        time_law = t.string("time_law", "uniform", choices=TIME_LAWS)
        return CircleTrajectory(
            tuple(center), t.number("diameter", gt=0.0), normal, t.number("start_angle", 0.0), direction, time_law
        )
    time_law = t.string("time_law", "smooth", choices=TIME_LAWS)
    sides = {"triangle": 3, "square": 4}.get(kind) or t.integer("sides", ge=3)
    return PolygonTrajectory(
        tuple(center), t.number("side_length", gt=0.0), sides, normal, t.number("rotation", 0.0),
        direction, time_law, kind,
    )


def _parse_task(t: _Table, design: Design, folder: Path) -> TaskSpec:
    t.check_keys(
        ("name", "end_effector", "duration", "sample_step", "trajectory", "motion", "tracking"), " of a task"
    )
    name = t.string("name")
    end_effector = t.string("end_effector")
    if end_effector not in design or design[end_effector].kind != "end_effector":
        t.fail("end_effector", f": '{end_effector}' is not an end-effector of the design "
                               f"(end-effectors: {list(design.end_effector_names)})")
    duration = t.number("duration", gt=0.0)
    step = t.number("sample_step", DEFAULT_SAMPLE_STEP, gt=0.0)
    intervals = round(duration / step)
    if intervals < 1 or abs(intervals * step - duration) > _STEP_TOLERANCE:
        t.fail("sample_step", f"= {step} s does not divide duration = {duration} s (within {_STEP_TOLERANCE} s)")
    trajectory = _parse_trajectory(t.table("trajectory", required=True), folder)

    motion_table = t.table("motion")
    motion_table.check_keys(("degree", "n_control", "initial_q"), " of [tasks.motion]")
    degree = motion_table.integer("degree", DEFAULT_DEGREE, ge=2)
    n_control = motion_table.integer("n_control", DEFAULT_N_CONTROL, ge=degree + 1)
    if n_control > intervals + 1:
        motion_table.fail("n_control", f"= {n_control} exceeds the {intervals + 1} samples of the task "
                                       "(the control points would not be determined by the samples)")
    chain = design.chain(end_effector)
    initial_q = motion_table.vector("initial_q", None, (0.0,) * len(chain))
    if len(initial_q) != len(chain):
        motion_table.fail("initial_q", f"must have one angle per joint of the chain {list(chain)} "
                                       f"({len(chain)}), got {len(initial_q)}")
    motion = MotionSpec(degree, n_control, tuple(initial_q))

    tracking_table = t.table("tracking")
    tracking_table.check_keys(("axes", "tolerance"), " of [tasks.tracking]")
    axes = tracking_table.strings("axes", AXES)
    for k, axis in enumerate(axes):
        if axis not in AXES:
            tracking_table.fail(f"axes[{k}]", f"must be one of {list(AXES)}, got {axis!r}")
    if not axes or len(set(axes)) != len(axes):
        tracking_table.fail("axes", f"must be a non-empty list of distinct axes, got {list(axes)}")
    tolerance = tracking_table.number("tolerance", DEFAULT_TOLERANCE, ge=0.0)
    tracking = TrackingSpec(tuple(a for a in AXES if a in axes), tolerance)

    task = TaskSpec(name, end_effector, duration, step, trajectory, motion, tracking)
    try:
        task.reference_positions()
        task.build_spline()
    except (CodesignError, ValueError) as error:
        t.fail("trajectory", f": {error}")
    return task


# ---------------------------------------------------- objective, constraints
def _parse_objective(t: _Table) -> ObjectiveSpec:
    t.check_keys(("kind", "weight"), " of [objective]")
    return ObjectiveSpec(t.string("kind", "effort", choices=OBJECTIVE_KINDS), t.number("weight", 1.0, gt=0.0))


def _parse_constraints(t: _Table, design: Design) -> ConstraintsSpec:
    t.check_keys(("joint_limits", "friction_coefficient"),
                 " of [constraints] (design bounds come from [[design_variables]])")
    mu = t.number("friction_coefficient", DEFAULT_FRICTION_COEFFICIENT, gt=0.0)
    limits_table = t.table("joint_limits")
    limits = {}
    for joint in limits_table.data:
        if joint not in design.joint_names:
            limits_table.fail(joint, f": '{joint}' is not a joint of the design (joints: {list(design.joint_names)})")
        lower, upper = limits_table.vector(joint, 2)
        if not lower < upper:
            limits_table.fail(joint, f"must be [lower, upper] with lower < upper [rad], got [{lower}, {upper}]")
        limits[joint] = (lower, upper)
    return ConstraintsSpec(types.MappingProxyType(limits), mu)


_GAIT_FIELDS = tuple(f.name for f in fields(QuasiStaticGaitParameters))


def _parse_gait(t: _Table, design: Design) -> GaitSpec:
    t.check_keys((*_GAIT_FIELDS, "feet", "motion", "tracking"), " of [gait]")
    values: dict[str, Any] = {}  # fields left out keep the defaults of gait.py
    for name in _GAIT_FIELDS:
        if name not in t:
            continue
        if name == "n_cycles":
            values[name] = t.integer(name, ge=1)
        elif name == "swing_order":
            values[name] = t.strings(name)
        elif name == "com_offset":
            values[name] = t.vector(name, 3)
        else:
            values[name] = t.number(name)
    try:
        parameters = QuasiStaticGaitParameters(**values)
    except GaitError as error:
        t.fail(None, f": {error}")

    feet_table = t.table("feet", required=True)
    feet_table.check_keys(LEGS, " of [gait.feet] (leg names)")
    feet = {}
    joints_seen: dict[str, str] = {}
    for leg in LEGS:
        frame = feet_table.string(leg)
        if frame not in design or design[frame].kind != "end_effector":
            feet_table.fail(leg, f": '{frame}' is not an end-effector of the design "
                                 f"(end-effectors: {list(design.end_effector_names)})")
        chain = design.chain(frame)
        if not chain:
            feet_table.fail(leg, f": foot '{frame}' hangs on the base (a leg needs at least one joint)")
        for joint in chain:
            if joint in joints_seen:
                feet_table.fail(leg, f": joint '{joint}' is shared with leg {joints_seen[joint]} (legs must be "
                                     "separate chains on the trunk)")
            joints_seen[joint] = leg
        feet[leg] = frame

    motion_table = t.table("motion")
    motion_table.check_keys(("degree", "n_control"), " of [gait.motion]")
    degree = motion_table.integer("degree", DEFAULT_DEGREE, ge=2)
    n_control = motion_table.integer("n_control", DEFAULT_N_CONTROL, ge=degree + 1)
    if n_control > parameters.n_samples:
        motion_table.fail("n_control", f"= {n_control} exceeds the {parameters.n_samples} samples of the gait "
                                       "(the control points would not be determined by the samples)")
    tracking_table = t.table("tracking")
    tracking_table.check_keys(("tolerance",), " of [gait.tracking]")
    tolerance = tracking_table.number("tolerance", DEFAULT_TOLERANCE, ge=0.0)
    return GaitSpec(parameters, types.MappingProxyType(feet), MotionSpec(degree, n_control), tolerance)
