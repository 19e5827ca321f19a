"""Planned motions to replay in MuJoCo, evaluable at any time.

* :class:`JointPlan`: joint angles, rates, accelerations and torques at the
  planner's sample times. Between samples the motion follows the planner's
  B-spline when its control points are known (exact q, dq, ddq at any time);
  otherwise a piecewise quintic Hermite interpolant through (q, dq, ddq) at
  every sample (``scipy.interpolate.BPoly.from_derivatives``: C2, reproduces
  all three sampled quantities, and dq, ddq are its exact derivatives, so
  feedback terms are consistent). The torque between samples is a cubic
  spline (``scipy.interpolate.CubicSpline``, not-a-knot; fixed-base arms,
  whose cubic B-spline ddq has kinks at its knots, which a spline through the
  sampled torques rounds off) or linear (legs: it never overshoots at
  lift-off and touchdown, where the planned force jumps to zero).
* :class:`TaskPlan`: one task of a fixed-base arm: its :class:`JointPlan`,
  end-effector and reference (:func:`task_plan_from_result`).
* :class:`LegPlan` and :class:`LeggedPlan`: a gait: the prescribed trunk
  motion and, per leg, a :class:`JointPlan` with linear torques, the planned
  ground reactions and stance (:func:`legged_plan_from_result`).
* :class:`PlanPoints`: any of them evaluated at a set of times, on the
  simulated joints.

Plans are read from a result folder through
:class:`~codesign_nlp.results.store.LoadedResult`; saved control points are
used only when they reproduce the saved samples (:data:`PLAN_CONSISTENCY`),
otherwise the samples alone define the motion.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np
from scipy.interpolate import BPoly, CubicSpline

from codesign_nlp.exceptions import CodesignError, InputShapeError
from codesign_nlp.model.bspline import ClampedBSpline
from codesign_nlp.problem.load import TaskSpec
from codesign_nlp.results.store import LoadedResult

__all__ = [
    "JointPlan",
    "LegPlan",
    "LeggedPlan",
    "PLAN_CONSISTENCY",
    "PlanPoints",
    "TIME_TOLERANCE",
    "TORQUE_INTERPOLATIONS",
    "TaskPlan",
    "interpolate_rows",
    "legged_plan_from_result",
    "task_plan_from_result",
    "uniform_step",
]

TIME_TOLERANCE = 1e-9  # relative: steps and sample grids this close are equal
PLAN_CONSISTENCY = 1e-6  # [rad] B-spline control points must reproduce the sampled q this well
TORQUE_INTERPOLATIONS = ("cubic", "linear")
_GAIT_TIME_TOLERANCE = 1e-9  # [s] saved leg sample times must equal the gait's to this


def uniform_step(times: np.ndarray) -> float:
    """The uniform step Delta t [s] of sample times (the planner's effort quadrature).

    Raises:
        InputShapeError: the times are not uniformly spaced.
    """
    steps = np.diff(times)
    step = float((times[-1] - times[0]) / (times.size - 1))
    if np.abs(steps - step).max() > 1e-6 * step:
        raise InputShapeError("the sample times are not uniformly spaced: the planner's effort needs one Delta t")
    return step


def interpolate_rows(grid: np.ndarray, values: np.ndarray, times: np.ndarray) -> np.ndarray:
    """Piecewise-linear interpolation in time of an array's rows (exact at grid points).

    Args:
        grid: (N,) increasing times [s].
        values: (N, ...) values at ``grid``.
        times: (m,) times [s] (clamped to the ends by ``np.interp``).

    Returns:
        (m, ...) interpolated values.
    """
    flat = values.reshape(values.shape[0], -1)
    out = np.column_stack([np.interp(times, grid, flat[:, k]) for k in range(flat.shape[1])])
    return out.reshape((times.size,) + values.shape[1:])


def _as_samples(name: str, values: Any, n_samples: int, n_joints: int) -> np.ndarray:
    array = np.asarray(values, dtype=float)
    if array.ndim == 1 and n_joints == 1:
        array = array[:, None]
    if array.shape != (n_samples, n_joints):
        raise InputShapeError(f"{name} must have shape (N = {n_samples}, n_joints = {n_joints}), got {array.shape}")
    if not np.all(np.isfinite(array)):
        raise InputShapeError(f"{name} holds NaN or inf")
    return array


@dataclass(frozen=True, eq=False)
class PlanPoints:
    """A plan evaluated at m times, on the simulated joints (columns).

    Attributes:
        q: (m, n) angles [rad].
        dq: (m, n) rates [rad/s].
        ddq: (m, n) accelerations [rad/s^2].
        tau: (m, n) planned torques [N m].
        forces: (m, n_feet, 3) planned ground reactions on the feet, world
            [N], or None (no contacts planned).
    """

    q: np.ndarray = field(repr=False)
    dq: np.ndarray = field(repr=False)
    ddq: np.ndarray = field(repr=False)
    tau: np.ndarray = field(repr=False)
    forces: np.ndarray | None = field(default=None, repr=False)


@dataclass(frozen=True, eq=False)
class JointPlan:
    """A planned joint motion and its torques, evaluable at any time.

    Build it with :meth:`from_samples`. Between samples it follows the
    planner's B-spline (when ``spline`` and ``control_points`` are given) or a
    quintic Hermite interpolant of (q, dq, ddq); the torque follows a cubic
    spline or the straight lines between the sampled torques (module
    docstring).

    Attributes:
        joint_names: Joints of the plan, in column order.
        times: (N,) increasing sample times [s].
        q: (N, n) joint angles [rad] at the samples.
        dq: (N, n) joint rates [rad/s].
        ddq: (N, n) joint accelerations [rad/s^2].
        tau: (N, n) planned joint torques [N m].
        spline: The planner's B-spline basis on ``[0, times[-1]]`` or None.
        control_points: (n_control, n) control points of ``spline`` or None.
        torque_interpolation: ``"cubic"`` (not-a-knot spline) or ``"linear"``.
    """

    joint_names: tuple[str, ...]
    times: np.ndarray = field(repr=False)
    q: np.ndarray = field(repr=False)
    dq: np.ndarray = field(repr=False)
    ddq: np.ndarray = field(repr=False)
    tau: np.ndarray = field(repr=False)
    spline: ClampedBSpline | None = None
    control_points: np.ndarray | None = field(default=None, repr=False)
    torque_interpolation: str = "cubic"

    @classmethod
    def from_samples(
        cls,
        joint_names: Sequence[str],
        times: np.ndarray,
        q: np.ndarray,
        dq: np.ndarray,
        ddq: np.ndarray,
        tau: np.ndarray,
        *,
        spline: ClampedBSpline | None = None,
        control_points: np.ndarray | None = None,
        torque_interpolation: str = "cubic",
    ) -> "JointPlan":
        """Check shapes and build the plan.

        Args:
            joint_names: n joint names.
            times: (N,) strictly increasing sample times [s], N >= 2.
            q, dq, ddq: (N, n) sampled angles [rad], rates [rad/s],
                accelerations [rad/s^2].
            tau: (N, n) planned torques [N m].
            spline: Optional planner B-spline; needs ``times[0] = 0`` and
                ``times[-1] = spline.duration``.
            control_points: (n_control, n) control points of ``spline``.
            torque_interpolation: One of :data:`TORQUE_INTERPOLATIONS`.

        Returns:
            The plan.

        Raises:
            InputShapeError: wrong shapes, NaN values, times that do not
                increase, a spline given without control points (or the
                reverse) or not spanning the sample times, an unknown torque
                interpolation.
        """
        names = tuple(str(name) for name in joint_names)
        t = np.asarray(times, dtype=float)
        if t.ndim != 1 or t.size < 2 or not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0.0):
            raise InputShapeError(f"times must be a 1-D strictly increasing array of >= 2 finite times [s], got {t}")
        arrays = [_as_samples(label, v, t.size, len(names)) for label, v in (("q", q), ("dq", dq), ("ddq", ddq), ("tau", tau))]
        if (spline is None) != (control_points is None):
            raise InputShapeError("give both spline and control_points, or neither")
        if torque_interpolation not in TORQUE_INTERPOLATIONS:
            raise InputShapeError(
                f"torque_interpolation must be one of {TORQUE_INTERPOLATIONS}, got {torque_interpolation!r}"
            )
        c = None
        if spline is not None:
            c = np.asarray(control_points, dtype=float)
            if c.ndim == 1 and len(names) == 1:
                c = c[:, None]
            if c.shape != (spline.n_control, len(names)):
                raise InputShapeError(
                    f"control_points must have shape (n_control = {spline.n_control}, n_joints = {len(names)}), got {c.shape}"
                )
            if not _spans(spline, t):
                raise InputShapeError(
                    f"the spline spans [0, {spline.duration}] s but the samples span [{t[0]}, {t[-1]}] s"
                )
        return cls(names, t, *arrays, spline=spline, control_points=c, torque_interpolation=torque_interpolation)

    def __post_init__(self):
        if self.spline is None:
            motion = BPoly.from_derivatives(self.times, np.stack([self.q, self.dq, self.ddq], axis=1))
            object.__setattr__(self, "_motion", (motion, motion.derivative(1), motion.derivative(2)))
        else:
            object.__setattr__(self, "_motion", None)
        if self.torque_interpolation == "cubic":
            object.__setattr__(self, "_torque", CubicSpline(self.times, self.tau, axis=0))
        else:
            object.__setattr__(self, "_torque", lambda t: interpolate_rows(self.times, self.tau, t))

    @property
    def n_joints(self) -> int:
        """Number of joints n."""
        return len(self.joint_names)

    @property
    def interpolation(self) -> str:
        """``"bspline"`` (planner's control points) or ``"quintic_hermite"``."""
        return "bspline" if self.spline is not None else "quintic_hermite"

    @property
    def sample_step(self) -> float:
        """Uniform sample step Delta t [s] of the planner's effort quadrature (:func:`uniform_step`)."""
        return uniform_step(self.times)

    def evaluate(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Plan at the given times (clipped to the sampled interval).

        Args:
            times: (m,) times [s].

        Returns:
            ``(q, dq, ddq, tau)``, each (m, n) [rad, rad/s, rad/s^2, N m].
        """
        t = np.clip(np.atleast_1d(np.asarray(times, dtype=float)), self.times[0], self.times[-1])
        if self._motion is None:
            q, dq, ddq = (self.spline.evaluate(self.control_points, t, derivative=d) for d in range(3))
        else:
            q, dq, ddq = (np.asarray(p(t)).reshape(t.size, self.n_joints) for p in self._motion)
        return q, dq, ddq, np.asarray(self._torque(t)).reshape(t.size, self.n_joints)


def _spans(spline: ClampedBSpline, times: np.ndarray) -> bool:
    """Whether sample times run from 0 to the spline's duration (to :data:`TIME_TOLERANCE`)."""
    tol = TIME_TOLERANCE * spline.duration
    return abs(times[0]) <= tol and abs(times[-1] - spline.duration) <= tol


def _consistent_control_points(
    spline: ClampedBSpline, points: np.ndarray | None, times: np.ndarray, q: np.ndarray, n_joints: int
) -> np.ndarray | None:
    """Saved control points if they define the saved samples' motion, else None.

    They do when they have the spline's shape, the samples span the spline and
    the spline through them reproduces the sampled angles to
    :data:`PLAN_CONSISTENCY`; otherwise the samples alone define the plan.
    """
    if points is None:
        return None
    points = np.asarray(points, dtype=float)
    consistent = (
        points.shape == (spline.n_control, n_joints)
        and times.ndim == 1
        and times.size >= 2
        and _spans(spline, times)
        and np.shape(q) == (times.size, n_joints)
        and np.abs(spline.evaluate(points, times) - q).max() <= PLAN_CONSISTENCY
    )
    return points if consistent else None


# ====================================================================== arms
@dataclass(frozen=True, eq=False)
class TaskPlan:
    """One task of a fixed-base arm: the planned motion and what its end-effector tracks.

    Attributes:
        motion: The planned joint motion (columns: the task's chain).
        end_effector: End-effector (MuJoCo site) to record, or None.
        reference: (N, 3) reference positions of the end-effector at the
            samples [m], base frame, or None.
        tracked_axes: Components (0, 1, 2 = x, y, z) of the reference that
            count in the end-effector RMS.
    """

    motion: JointPlan
    end_effector: str | None = None
    reference: np.ndarray | None = field(default=None, repr=False)
    tracked_axes: tuple[int, ...] = (0, 1, 2)


def task_plan_from_result(loaded: LoadedResult, task: TaskSpec, label: str) -> TaskPlan:
    """The plan of one task of one design of a fixed-base ``codesign solve`` folder.

    Arrays ``<task>/times``, ``reference``, ``joints`` and the design's
    ``[initial_]q``, ``dq``, ``ddq``, ``tau`` and (used when consistent)
    ``control_points``.

    Raises:
        CodesignError: missing arrays, joints that are not the chain of the
            task's end-effector.
        InputShapeError: arrays of the wrong shape or with NaN values.
    """
    name = task.name
    joints = tuple(str(j) for j in loaded.array(f"{name}/joints"))
    chain = loaded.designs[label].chain(task.end_effector)
    if joints != chain:
        raise CodesignError(
            f"{loaded.solution_file}: {name}/joints {list(joints)} differ from the chain {list(chain)} of '{task.end_effector}'"
        )
    times = loaded.array(f"{name}/times")
    q, dq, ddq, tau = (loaded.design_array(name, label, quantity) for quantity in ("q", "dq", "ddq", "tau"))
    reference = loaded.array(f"{name}/reference")
    spline = task.build_spline()
    points = _consistent_control_points(
        spline, loaded.arrays.get(loaded.design_key(name, label, "control_points")),
        np.asarray(times, dtype=float), q, len(joints),
    )
    motion = JointPlan.from_samples(
        joints, times, q, dq, ddq, tau,
        spline=None if points is None else spline, control_points=points,
    )
    return TaskPlan(motion, task.end_effector, reference, task.tracking.axis_indices)


# ==================================================================== legged
@dataclass(frozen=True, eq=False)
class LegPlan:
    """One leg's planned motion.

    Attributes:
        name: Leg name.
        foot: Foot end-effector (MuJoCo site).
        motion: The leg's joints (trunk to foot), their planned motion and
            torques (linear between samples).
        forces: (N, 3) planned ground reaction on the foot, world [N].
        stance: (N,) planned stance.
        foot_positions: (N, 3) planned world foot positions [m].
    """

    name: str
    foot: str
    motion: JointPlan
    forces: np.ndarray = field(repr=False)
    stance: np.ndarray = field(repr=False)
    foot_positions: np.ndarray = field(repr=False)

    @property
    def joints(self) -> tuple[str, ...]:
        """Joint names from the trunk to the foot."""
        return self.motion.joint_names

    @property
    def q(self) -> np.ndarray:
        """(N, n) planned angles [rad]."""
        return self.motion.q

    @property
    def dq(self) -> np.ndarray:
        """(N, n) planned rates [rad/s]."""
        return self.motion.dq

    @property
    def ddq(self) -> np.ndarray:
        """(N, n) planned accelerations [rad/s^2]."""
        return self.motion.ddq

    @property
    def tau(self) -> np.ndarray:
        """(N, n) planned torques [N m]."""
        return self.motion.tau


@dataclass(frozen=True, eq=False)
class LeggedPlan:
    """A planned gait: trunk motion (prescribed) and every leg's plan.

    Attributes:
        times: (N,) uniformly spaced sample times from 0 [s].
        trunk_position: (N, 3) world trunk origin [m].
        trunk_rotation: (N, 3, 3) trunk orientation.
        trunk_velocity: (N, 6) body twist (v, w) [m/s, rad/s].
        legs: The legs' plans.
    """

    times: np.ndarray = field(repr=False)
    trunk_position: np.ndarray = field(repr=False)
    trunk_rotation: np.ndarray = field(repr=False)
    trunk_velocity: np.ndarray = field(repr=False)
    legs: tuple[LegPlan, ...]

    @property
    def sample_step(self) -> float:
        """Uniform sample step [s] (:func:`uniform_step`)."""
        return uniform_step(self.times)

    @property
    def joint_names(self) -> tuple[str, ...]:
        """Every leg's joints, in leg order: the columns of joint arrays."""
        return tuple(joint for leg in self.legs for joint in leg.joints)

    @property
    def forces(self) -> np.ndarray:
        """(N, n_legs, 3) planned ground reactions on the feet, world [N]."""
        return np.stack([leg.forces for leg in self.legs], axis=1)

    def samples(self) -> PlanPoints:
        """The plan at its sample times: every leg's sampled motion, torques and ground reactions."""
        q, dq, ddq, tau = (np.hstack([getattr(leg, name) for leg in self.legs]) for name in ("q", "dq", "ddq", "tau"))
        return PlanPoints(q, dq, ddq, tau, self.forces)

    def evaluate(self, times: np.ndarray) -> PlanPoints:
        """Every leg's motion, torques (linear) and ground reactions (linear) at the given times."""
        legs = [leg.motion.evaluate(times) for leg in self.legs]
        q, dq, ddq, tau = (np.hstack([values[k] for values in legs]) for k in range(4))
        return PlanPoints(q, dq, ddq, tau, interpolate_rows(self.times, self.forces, np.asarray(times, dtype=float)))


def legged_plan_from_result(loaded: LoadedResult, label: str) -> LeggedPlan:
    """The plan of one design of a legged ``codesign solve`` folder.

    The gait (trunk motion, world feet) is rebuilt from the problem's initial
    design, as the NLP does; the legs' motions, torques and forces come from
    ``solution.npz`` (``<leg>/[initial_]q``, ``dq``, ``ddq``, ``tau``,
    ``forces``, ``control_points``, ``stance``, ``times``, ``joints``).

    Raises:
        CodesignError: missing or inconsistent arrays.
        InputShapeError: NaN values in the legs' samples.
    """
    problem = loaded.problem
    gait = problem.build_gait(problem.build_design())
    spline = problem.gait.build_spline()
    times = np.asarray(gait.times, dtype=float)
    legs = []
    for leg, foot in problem.gait.feet.items():
        joints = tuple(str(j) for j in loaded.array(f"{leg}/joints"))
        saved_times = np.asarray(loaded.array(f"{leg}/times"), dtype=float)
        if saved_times.shape != times.shape or np.abs(saved_times - times).max() > _GAIT_TIME_TOLERANCE:
            raise CodesignError(f"{loaded.solution_file}: {leg}/times differ from the problem's gait samples")
        arrays = {}
        for quantity in ("q", "dq", "ddq", "tau", "forces"):
            arrays[quantity] = np.asarray(loaded.design_array(leg, label, quantity), dtype=float)
            want = (times.size, 3 if quantity == "forces" else len(joints))
            if arrays[quantity].shape != want:
                raise CodesignError(
                    f"{loaded.solution_file}: {loaded.design_key(leg, label, quantity)} has shape "
                    f"{arrays[quantity].shape}, expected {want}"
                )
        points = _consistent_control_points(
            spline, loaded.arrays.get(loaded.design_key(leg, label, "control_points")), times, arrays["q"], len(joints)
        )
        stance = loaded.arrays.get(f"{leg}/stance")
        motion = JointPlan.from_samples(
            joints, times, arrays["q"], arrays["dq"], arrays["ddq"], arrays["tau"],
            spline=None if points is None else spline, control_points=points, torque_interpolation="linear",
        )
        legs.append(
            LegPlan(
                name=leg, foot=foot, motion=motion, forces=arrays["forces"],
                stance=np.asarray(gait.stance[leg] if stance is None else stance, dtype=bool),
                foot_positions=np.asarray(gait.foot_positions[leg], dtype=float),
            )
        )
    return LeggedPlan(
        times=times,
        trunk_position=np.asarray(gait.trunk_position, dtype=float),
        trunk_rotation=np.asarray(gait.trunk_rotation, dtype=float),
        trunk_velocity=np.asarray(gait.trunk_velocity, dtype=float),
        legs=tuple(legs),
    )
