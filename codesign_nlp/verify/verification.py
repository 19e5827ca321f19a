"""Certify planned motions in MuJoCo (thesis section 4.2.1, Table 4.2 "Effort (MuJoCo)").

The planner's torques are inverse dynamics of its own model; this module
checks them in an independent simulator. A planned motion (joint angles,
rates, accelerations and torques at the sample times) is replayed on the
MuJoCo model of the design (:func:`~codesign_nlp.verify.mujoco_model.build_mujoco_model`,
same rigid-body dynamics as :meth:`Design.to_model`) under a feedback
controller, and the torques the controller actually applies are compared with
the planned ones.

Controller (:class:`ComputedTorqueController`): feed-forward along the plan
plus a PD correction scaled by the current mass matrix::

    tau = tau_ff(t) + M(q) (Kp (q_plan(t) - q) + Kd (dq_plan(t) - dq))

To first order in the error ``e = q_plan - q`` the closed loop is ``e'' + Kd
e' + Kp e = 0`` (natural frequency ``sqrt(Kp)``, damping ratio ``Kd / (2
sqrt(Kp))``; defaults 10 rad/s and 1): the computed-torque law with the
inverse dynamics evaluated along the plan instead of at the measured state.
The feed-forward ``tau_ff`` is either

* ``"model"`` (default): MuJoCo's own inverse dynamics of the planned motion,
  ``mj_inverse(q_plan, dq_plan, ddq_plan)``. The simulator then certifies the
  planner's torques independently: if they were wrong, the motion is still
  tracked but the simulated effort differs from the planned one. No torque
  needs interpolating between samples (a cubic B-spline's ddq has kinks at
  its knots, which a spline through the sampled torques rounds off); or
* ``"plan"``: the planner's sampled torques, interpolated. Wrong planned
  torques then show as tracking errors and PD effort. This is the form legged
  robots need (their planned torques hold the contact forces); the thesis
  (section 4.2.1) adds "the P signal of the external foot forces" for the
  quadruped: :mod:`codesign_nlp.verify.legged_verification`.

Simulation (:func:`simulate_plan`): fixed base, start at ``q(t_0)``,
``dq(t_0)``; every step the state is evaluated (``mj_forward``), the mass
matrix read (``mj_fullM``), the controller torque computed and written to
``data.qfrc_applied`` on the joint dofs (the designs carry no actuators: the
torques act as ideal, unlimited direct-drive motors), then ``mj_step``
integrates one step with the torque held constant over it (zero-order hold;
RK4 by default). The PD term uses the state and the plan at the step's start
t_k, the feed-forward is taken at the step's midpoint ``t_k + dt/2``, so that
the held torque matches the plan to second order in dt (taken at t_k it would
lag by dt/2: a first-order tracking error). The step is ``settings.timestep``, shortened if needed so that a whole number of
steps ends exactly at the plan's last sample.

Plan between samples (:class:`JointPlan`): the B-spline of the planner when
its control points are known (exact q, dq, ddq at any time); otherwise a
piecewise quintic Hermite interpolant through (q, dq, ddq) at every sample
(``scipy.interpolate.BPoly.from_derivatives``: C2, reproduces all three
sampled quantities, and dq, ddq are its exact derivatives, so the PD terms are
consistent). The torque is interpolated with a cubic spline
(``scipy.interpolate.CubicSpline``, not-a-knot) either way.

Efforts (all [N^2 m^2 s]), two discretisations, compared like with like:

* sampled, the planner's formula (thesis eq. 3.3.22):
  ``1/2 Delta t sum_j tau(t_j)^T tau(t_j)`` over the N sample times (both
  ends), for the planned torques (``planned_effort``) and for the
  controller's torques at those times (``simulated_effort``): the control law
  evaluated with the simulated state at t_j (a step boundary when Delta t is
  a multiple of the step), the plan and the feed-forward at t_j (not the held
  torques of the steps around t_j, whose feed-forward is half a step away);
* integral over the simulation, rectangle rule on the piecewise-constant
  applied torques, ``1/2 dt sum_k tau_k^T tau_k`` (exact for the applied
  torques; ``simulated_effort_integral``), and the same sum of the planner's
  interpolated torques at the step midpoints (``planned_effort_integral``,
  the midpoint rule; it carries the torque interpolation error, e.g. at the
  kinks of a cubic B-spline plan, of order 0.1 % for the 2-R tasks).

The acceptance check compares the sampled efforts. Only the joints of the
task's chain count; other joints (branches of a tree) are held at zero by the
same PD law (feed-forward: the inverse dynamics holding them at rest, or none
with ``"plan"``).

Files: :func:`verify_result` reads a ``codesign solve`` folder
(``result.json``, ``solution.npz``, see :mod:`codesign_nlp.results.store`),
simulates every task for the initial and the optimised design, and writes
``verify.json`` (layout in :func:`verify_result`) and, on request, PNG frames
under ``frames/``. :func:`export_result_design` writes either design as URDF
or MJCF.
"""

from __future__ import annotations

import io
import json
import math
import sys
import warnings
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Sequence

import mujoco
import numpy as np
import pinocchio as pin
from scipy.interpolate import BPoly, CubicSpline

from codesign_nlp.model.bspline import ClampedBSpline
from codesign_nlp.model.design import Design
from codesign_nlp.exceptions import CodesignError, DesignError, InputShapeError
from codesign_nlp.io import write_bytes_atomic, write_json_atomic, write_text_atomic
from codesign_nlp.verify.mujoco_model import MujocoSettings, build_mujoco_model

__all__ = [
    "ComputedTorqueController",
    "DESIGN_LABELS",
    "EXPORT_FORMATS",
    "FEEDFORWARD_SOURCES",
    "JointPlan",
    "LoadedResult",
    "SimulationResult",
    "VerificationThresholds",
    "export_result_design",
    "load_result",
    "render_frames",
    "sampled_effort",
    "simulate_plan",
    "trunk_fell",
    "verify_result",
]

DESIGN_LABELS = {"initial": "initial_", "optimised": ""}  # design label -> solution.npz key prefix
EXPORT_FORMATS = {"urdf": "urdf", "mjcf": "xml"}  # format -> file extension
_TIME_TOLERANCE = 1e-9  # relative: steps and sample grids this close are equal
_PLAN_CONSISTENCY = 1e-6  # [rad] B-spline control points must reproduce the sampled q this well
_RENDER_SIZE = (480, 640)  # (height, width) [px]
_RENDER_FRAMES = 4


# ================================================================ planning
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
class JointPlan:
    """A planned joint motion and its torques, evaluable at any time.

    Build it with :meth:`from_samples`. Between samples it follows the
    planner's B-spline (when ``spline`` and ``control_points`` are given) or a
    quintic Hermite interpolant of (q, dq, ddq); the torque follows a cubic
    spline of the sampled torques (see the module docstring).

    Attributes:
        joint_names: Joints of the plan, in column order.
        times: (N,) increasing sample times [s].
        q: (N, n) joint angles [rad] at the samples.
        dq: (N, n) joint rates [rad/s].
        ddq: (N, n) joint accelerations [rad/s^2].
        tau: (N, n) planned joint torques [N m].
        spline: The planner's B-spline basis on ``[0, times[-1]]`` or None.
        control_points: (n_control, n) control points of ``spline`` or None.
    """

    joint_names: tuple[str, ...]
    times: np.ndarray = field(repr=False)
    q: np.ndarray = field(repr=False)
    dq: np.ndarray = field(repr=False)
    ddq: np.ndarray = field(repr=False)
    tau: np.ndarray = field(repr=False)
    spline: ClampedBSpline | None = None
    control_points: np.ndarray | None = field(default=None, repr=False)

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

        Returns:
            The plan.

        Raises:
            InputShapeError: wrong shapes, NaN values, times that do not
                increase, a spline given without control points (or the
                reverse) or not spanning the sample times.
        """
        names = tuple(str(name) for name in joint_names)
        t = np.asarray(times, dtype=float)
        if t.ndim != 1 or t.size < 2 or not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0.0):
            raise InputShapeError(f"times must be a 1-D strictly increasing array of >= 2 finite times [s], got {t}")
        arrays = [_as_samples(label, v, t.size, len(names)) for label, v in (("q", q), ("dq", dq), ("ddq", ddq), ("tau", tau))]
        if (spline is None) != (control_points is None):
            raise InputShapeError("give both spline and control_points, or neither")
        c = None
        if spline is not None:
            c = np.asarray(control_points, dtype=float)
            if c.ndim == 1 and len(names) == 1:
                c = c[:, None]
            if c.shape != (spline.n_control, len(names)):
                raise InputShapeError(
                    f"control_points must have shape (n_control = {spline.n_control}, n_joints = {len(names)}), got {c.shape}"
                )
            tol = _TIME_TOLERANCE * spline.duration
            if abs(t[0]) > tol or abs(t[-1] - spline.duration) > tol:
                raise InputShapeError(
                    f"the spline spans [0, {spline.duration}] s but the samples span [{t[0]}, {t[-1]}] s"
                )
        return cls(names, t, *arrays, spline=spline, control_points=c)

    def __post_init__(self):
        if self.spline is None:
            motion = BPoly.from_derivatives(self.times, np.stack([self.q, self.dq, self.ddq], axis=1))
            object.__setattr__(self, "_motion", (motion, motion.derivative(1), motion.derivative(2)))
        else:
            object.__setattr__(self, "_motion", None)
        object.__setattr__(self, "_torque", CubicSpline(self.times, self.tau, axis=0))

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
        """Uniform sample step Delta t [s] of the planner's effort quadrature.

        Raises:
            InputShapeError: the sample times are not uniformly spaced.
        """
        steps = np.diff(self.times)
        step = float((self.times[-1] - self.times[0]) / (self.times.size - 1))
        if np.abs(steps - step).max() > 1e-6 * step:
            raise InputShapeError("the sample times are not uniformly spaced: the planner's effort needs one Delta t")
        return step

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


def sampled_effort(tau: np.ndarray, sample_step: float) -> float:
    """The planner's effort ``1/2 Delta t sum_j tau_j^T tau_j`` (eq. 3.3.22).

    Args:
        tau: (N, n) torques at the samples [N m].
        sample_step: Delta t [s].

    Returns:
        The effort [N^2 m^2 s].
    """
    tau = np.asarray(tau, dtype=float)
    return 0.5 * float(sample_step) * float(np.sum(tau * tau))


# ============================================================== controller
def _gains(name: str, value: Any) -> np.ndarray:
    array = np.atleast_1d(np.asarray(value, dtype=float))
    if array.ndim != 1 or not np.all(np.isfinite(array)) or np.any(array < 0.0):
        raise InputShapeError(f"{name} must be a finite number >= 0 or a 1-D array of them, got {value!r}")
    return array


FEEDFORWARD_SOURCES = ("model", "plan")


@dataclass(frozen=True)
class ComputedTorqueController:
    """Feed-forward plus mass-matrix-scaled PD (module docstring)::

        tau = tau_ff + M(q) (kp (q_plan - q) + kd (dq_plan - dq))

    Attributes:
        kp: Position gain [1/s^2]: a scalar or one per joint (default 100,
            i.e. a 10 rad/s natural frequency).
        kd: Rate gain [1/s]: a scalar or one per joint (default 20, critical
            damping with the default kp). ``kp = kd = 0`` is feed-forward
            only.
        feedforward: ``"model"`` (MuJoCo inverse dynamics of the planned
            motion, default) or ``"plan"`` (the planner's torques).

    Raises:
        InputShapeError: negative or non-finite gains, an unknown
            feed-forward source.
    """

    kp: float | Sequence[float] = 100.0
    kd: float | Sequence[float] = 20.0
    feedforward: str = "model"

    def __post_init__(self):
        _gains("kp", self.kp)
        _gains("kd", self.kd)
        if self.feedforward not in FEEDFORWARD_SOURCES:
            raise InputShapeError(f"feedforward must be one of {FEEDFORWARD_SOURCES}, got {self.feedforward!r}")

    def torque(
        self,
        mass_matrix: np.ndarray,
        q: np.ndarray,
        dq: np.ndarray,
        q_plan: np.ndarray,
        dq_plan: np.ndarray,
        tau_feedforward: np.ndarray,
    ) -> np.ndarray:
        """Joint torques [N m] of the control law.

        Args:
            mass_matrix: (n, n) joint-space mass matrix M(q) [kg m^2].
            q, dq: (n,) measured angles [rad] and rates [rad/s].
            q_plan, dq_plan: (n,) planned angles and rates.
            tau_feedforward: (n,) feed-forward torques [N m].

        Returns:
            (n,) torques.

        Raises:
            InputShapeError: per-joint gains whose length is not n.
        """
        n = np.asarray(q).size
        kp, kd = _gains("kp", self.kp), _gains("kd", self.kd)
        for name, gain in (("kp", kp), ("kd", kd)):
            if gain.size not in (1, n):
                raise InputShapeError(f"{name} has {gain.size} entries for {n} joints")
        correction = kp * (np.asarray(q_plan) - q) + kd * (np.asarray(dq_plan) - dq)
        return np.asarray(tau_feedforward, dtype=float) + np.asarray(mass_matrix) @ correction

    def as_dict(self) -> dict:
        """JSON description of the law, its gains and feed-forward source."""
        return {
            "law": "tau = tau_ff + M(q) (kp (q_plan - q) + kd (dq_plan - dq))",
            "kp_per_s2": _gains("kp", self.kp).tolist(),
            "kd_per_s": _gains("kd", self.kd).tolist(),
            "feedforward": self.feedforward,
        }


# ============================================================= simulation
def trunk_fell(model: mujoco.MjModel, data: mujoco.MjData, min_trunk_height: float | None) -> bool:
    """Whether a legged robot fell: its trunk (free body) is below a height.

    The legged hook: a fixed-base model never falls (False), as does any model
    when ``min_trunk_height`` is None.

    Args:
        model: The MuJoCo model.
        data: Its data after ``mj_forward`` or ``mj_step``.
        min_trunk_height: Smallest accepted height [m] of the free body's
            origin above ``z = 0`` (world frame).

    Returns:
        True if a free joint's body is lower than ``min_trunk_height``.
    """
    if min_trunk_height is None:
        return False
    for joint in range(model.njnt):
        if model.jnt_type[joint] == mujoco.mjtJoint.mjJNT_FREE:
            if data.xpos[model.jnt_bodyid[joint], 2] < min_trunk_height:
                return True
    return False


@dataclass(frozen=True, eq=False)
class SimulationResult:
    """One plan replayed in MuJoCo (module docstring for the definitions).

    States are recorded at the K + 1 ``times`` (the start of every step and
    the end); the K applied torques at ``torque_times``, the step midpoints:
    row k of ``tau`` is held over ``[t_k, t_k+1)``. Columns are
    ``joint_names``.

    Attributes:
        joint_names: The plan's joints.
        times: (K+1,) simulation times [s] (plan clock).
        q, dq: (K+1, n) simulated angles [rad] and rates [rad/s].
        q_plan, dq_plan: (K+1, n) plan at ``times``.
        torque_times: (K,) step midpoints [s].
        tau: (K, n) applied torques [N m].
        tau_plan: (K, n) planner's torques at ``torque_times``
            (interpolated).
        tau_feedforward: (K, n) feed-forward the controller used (its
            ``feedforward`` source).
        tau_at_samples: (N, n) the control law at the sample times: the
            simulated state there, plan and feed-forward at t_j [N m].
        end_effector: Tracked end-effector (site) name or None.
        end_effector_positions: (K+1, 3) site position [m] in the world
            (= base) frame, or None.
        sample_times: (N,) the plan's sample times [s].
        timestep: Simulation step used [s].
        interpolation: ``"bspline"`` or ``"quintic_hermite"``.
        planned_effort: Planner's sampled effort of ``tau_plan`` [N^2 m^2 s].
        planned_effort_integral: Midpoint-rule integral of the plan over the
            steps [N^2 m^2 s].
        simulated_effort: Sampled effort of ``tau_at_samples`` [N^2 m^2 s].
        simulated_effort_integral: Rectangle-rule integral of the applied
            torques over the steps [N^2 m^2 s].
        joint_tracking_rms: RMS of ``q_plan - q`` over every step and joint [rad].
        joint_tracking_max: Largest ``|q_plan - q|`` [rad].
        end_effector_tracking_rms: RMS over the samples of the distance (on
            the tracked axes) between the simulated site and the reference
            [m], or None without a reference.
        end_effector_tracking_max: Largest such distance [m] or None.
        end_effector_plan_rms: Same RMS between the simulated site and the
            site at the planned angles [m] (how well the controller follows
            the plan, whatever the plan's own tracking error), or None.
        fell: The trunk fell (:func:`trunk_fell`; False for a fixed base).
        diverged: MuJoCo's state became non-finite or was reset (bad
            acceleration); the rows from there on are NaN.
        model: The simulated ``mujoco.MjModel`` (for rendering).
    """

    joint_names: tuple[str, ...]
    times: np.ndarray = field(repr=False)
    q: np.ndarray = field(repr=False)
    dq: np.ndarray = field(repr=False)
    q_plan: np.ndarray = field(repr=False)
    dq_plan: np.ndarray = field(repr=False)
    torque_times: np.ndarray = field(repr=False)
    tau: np.ndarray = field(repr=False)
    tau_plan: np.ndarray = field(repr=False)
    tau_feedforward: np.ndarray = field(repr=False)
    tau_at_samples: np.ndarray = field(repr=False)
    end_effector: str | None
    end_effector_positions: np.ndarray | None = field(repr=False)
    sample_times: np.ndarray = field(repr=False)
    timestep: float
    interpolation: str
    planned_effort: float
    planned_effort_integral: float
    simulated_effort: float
    simulated_effort_integral: float
    joint_tracking_rms: float
    joint_tracking_max: float
    end_effector_tracking_rms: float | None
    end_effector_tracking_max: float | None
    end_effector_plan_rms: float | None
    fell: bool
    diverged: bool
    model: mujoco.MjModel = field(repr=False, compare=False)

    @property
    def effort_relative_difference(self) -> float:
        """``(simulated_effort - planned_effort) / planned_effort`` (sampled efforts)."""
        return _relative_difference(self.simulated_effort, self.planned_effort)

    @property
    def effort_integral_relative_difference(self) -> float:
        """Same for the integrals over the simulation steps."""
        return _relative_difference(self.simulated_effort_integral, self.planned_effort_integral)


def _relative_difference(value: float, reference: float) -> float:
    if reference == 0.0:
        return 0.0 if value == 0.0 else math.inf
    return (value - reference) / abs(reference)


def _step_grid(t0: float, t1: float, timestep: float) -> tuple[int, float]:
    """Number of steps K and the step (<= timestep) with K steps = t1 - t0."""
    span = t1 - t0
    steps = max(1, int(round(span / timestep)))
    if abs(steps * timestep - span) > _TIME_TOLERANCE * max(span, 1.0):
        steps = int(math.ceil(span / timestep - _TIME_TOLERANCE))
    return steps, span / steps


def _interpolate_rows(grid: np.ndarray, values: np.ndarray, times: np.ndarray) -> np.ndarray:
    """Linear interpolation of the rows of values (exact at grid points)."""
    return np.column_stack([np.interp(times, grid, values[:, k]) for k in range(values.shape[1])])


def _rms(vectors: np.ndarray) -> float:
    """sqrt(mean over rows of |row|^2)."""
    return float(np.sqrt(np.mean(np.sum(vectors * vectors, axis=1))))


def _feedforward(
    model: mujoco.MjModel,
    source: str,
    columns: np.ndarray,
    q: np.ndarray,
    dq: np.ndarray,
    ddq: np.ndarray,
    tau_plan: np.ndarray,
) -> np.ndarray:
    """(m, nv) feed-forward at m plan points: MuJoCo inverse dynamics or the plan.

    Joints outside ``columns`` are at rest at zero (inverse dynamics holds
    them there; the plan gives them no torque).
    """
    out = np.zeros((q.shape[0], model.nv))
    if source == "plan":
        out[:, columns] = tau_plan
        return out
    data = mujoco.MjData(model)
    for k in range(q.shape[0]):
        data.qpos[:], data.qvel[:], data.qacc[:] = 0.0, 0.0, 0.0
        data.qpos[columns], data.qvel[columns], data.qacc[columns] = q[k], dq[k], ddq[k]
        mujoco.mj_inverse(model, data)
        out[k] = data.qfrc_inverse
    return out


def _torques_at_samples(
    model: mujoco.MjModel,
    controller: ComputedTorqueController,
    plan: JointPlan,
    columns: np.ndarray,
    grid: np.ndarray,
    q_sim: np.ndarray,
    dq_sim: np.ndarray,
) -> np.ndarray:
    """(N, n) the control law at the sample times: simulated state there
    (linear interpolation between steps, exact on the step grid), plan and
    feed-forward at t_j."""
    q_plan, dq_plan, ddq_plan, tau_plan = plan.evaluate(plan.times)
    feedforward = _feedforward(model, controller.feedforward, columns, q_plan, dq_plan, ddq_plan, tau_plan)
    q_at, dq_at = _interpolate_rows(grid, q_sim, plan.times), _interpolate_rows(grid, dq_sim, plan.times)
    q_full, dq_full = np.zeros_like(q_at), np.zeros_like(dq_at)
    q_full[:, columns], dq_full[:, columns] = q_plan, dq_plan
    data = mujoco.MjData(model)
    mass_matrix = np.zeros((model.nv, model.nv))
    out = np.full((plan.times.size, columns.size), np.nan)
    for j in range(plan.times.size):
        if not (np.all(np.isfinite(q_at[j])) and np.all(np.isfinite(dq_at[j]))):
            continue
        data.qpos[:], data.qvel[:] = q_at[j], dq_at[j]
        mujoco.mj_forward(model, data)
        mujoco.mj_fullM(model, data, mass_matrix)
        out[j] = controller.torque(mass_matrix, q_at[j], dq_at[j], q_full[j], dq_full[j], feedforward[j])[columns]
    return out


def simulate_plan(
    design: Design,
    joint_inertias: Mapping[str, pin.Inertia] | None,
    gravity: Sequence[float],
    times: np.ndarray,
    q: np.ndarray,
    dq: np.ndarray,
    ddq: np.ndarray,
    tau: np.ndarray,
    settings: MujocoSettings | None = None,
    controller: ComputedTorqueController | None = None,
    *,
    joint_names: Sequence[str] | None = None,
    spline: ClampedBSpline | None = None,
    control_points: np.ndarray | None = None,
    end_effector: str | None = None,
    reference: np.ndarray | None = None,
    tracked_axes: Sequence[int] = (0, 1, 2),
    min_trunk_height: float | None = None,
) -> SimulationResult:
    """Replay a planned motion on the fixed-base MuJoCo model of a design.

    Args:
        design: The design (its base is fixed at the world origin).
        joint_inertias: joint name -> inertia in that joint's frame (e.g.
            ``rule.joint_inertias(design)``).
        gravity: Gravity in the world (= base) frame [m/s^2].
        times: (N,) uniformly spaced sample times [s].
        q, dq, ddq: (N, n) planned angles [rad], rates [rad/s],
            accelerations [rad/s^2] of ``joint_names``.
        tau: (N, n) planned torques [N m].
        settings: MuJoCo settings (timestep [s], integrator); default
            :class:`MujocoSettings()` (1 ms, RK4).
        controller: The controller (default :class:`ComputedTorqueController()`).
        joint_names: The n planned joints (default all of the design's, in
            :attr:`Design.joint_names` order).
        spline: The planner's B-spline, to follow it between samples.
        control_points: (n_control, n) control points of ``spline``.
        end_effector: End-effector (MuJoCo site) to record.
        reference: (N, 3) reference positions of the end-effector at the
            samples [m], base frame.
        tracked_axes: Components (0, 1, 2 = x, y, z) of the reference that
            count in the end-effector RMS.
        min_trunk_height: Fall threshold [m] (legged hook, see
            :func:`trunk_fell`; None: never falls).

    Returns:
        The :class:`SimulationResult`.

    Raises:
        InputShapeError: inconsistent shapes, non-uniform sample times.
        DesignError: unknown joint or end-effector names, a design MuJoCo
            rejects.
    """
    settings = MujocoSettings() if settings is None else settings
    controller = ComputedTorqueController() if controller is None else controller
    names = tuple(design.joint_names if joint_names is None else joint_names)
    unknown = [n for n in names if n not in design.joint_names]
    if unknown:
        raise DesignError(f"planned joints {unknown} are not joints of the design {list(design.joint_names)}")
    plan = JointPlan.from_samples(names, times, q, dq, ddq, tau, spline=spline, control_points=control_points)
    sample_step = plan.sample_step
    if end_effector is not None and end_effector not in design.end_effector_names:
        raise DesignError(f"'{end_effector}' is not an end-effector of the design {list(design.end_effector_names)}")
    if reference is not None:
        reference = np.asarray(reference, dtype=float)
        if end_effector is None or reference.shape != (plan.times.size, 3):
            raise InputShapeError(
                f"reference needs an end_effector and shape (N = {plan.times.size}, 3), got {reference.shape}"
            )
    axes = sorted({int(a) for a in tracked_axes})
    if not axes or any(a not in (0, 1, 2) for a in axes):
        raise InputShapeError(f"tracked_axes must be a non-empty subset of (0, 1, 2), got {tracked_axes}")

    model = build_mujoco_model(design, joint_inertias, gravity=gravity, settings=settings)
    n_steps, timestep = _step_grid(plan.times[0], plan.times[-1], settings.timestep)
    model.opt.timestep = timestep
    data = mujoco.MjData(model)
    columns = np.array([model.joint(name).dofadr[0] for name in names])  # fixed base: qposadr = dofadr
    nv = model.nv
    grid = plan.times[0] + timestep * np.arange(n_steps + 1)
    grid[-1] = plan.times[-1]
    midpoints = 0.5 * (grid[:-1] + grid[1:])
    q_plan, dq_plan, _, _ = plan.evaluate(grid)
    q_mid, dq_mid, ddq_mid, tau_plan = plan.evaluate(midpoints)
    q_full, dq_full = np.zeros((n_steps + 1, nv)), np.zeros((n_steps + 1, nv))
    q_full[:, columns], dq_full[:, columns] = q_plan, dq_plan
    tau_feedforward = _feedforward(model, controller.feedforward, columns, q_mid, dq_mid, ddq_mid, tau_plan)
    site = None if end_effector is None else model.site(end_effector).id

    q_sim, dq_sim = np.full((n_steps + 1, nv), np.nan), np.full((n_steps + 1, nv), np.nan)
    tau_sim = np.full((n_steps, nv), np.nan)
    ee = None if site is None else np.full((n_steps + 1, 3), np.nan)
    mass_matrix = np.zeros((nv, nv))
    data.qpos[:] = q_full[0]
    data.qvel[:] = dq_full[0]
    fell = diverged = False
    for k in range(n_steps + 1):
        mujoco.mj_forward(model, data)
        if not (np.all(np.isfinite(data.qpos)) and np.all(np.isfinite(data.qvel))):
            diverged = True
            break
        q_sim[k], dq_sim[k] = data.qpos, data.qvel
        if site is not None:
            ee[k] = data.site_xpos[site]
        fell = fell or trunk_fell(model, data, min_trunk_height)
        if k == n_steps:
            break
        mujoco.mj_fullM(model, data, mass_matrix)
        # Feed-forward at the step's midpoint: the held torque then matches
        # the plan to second order in the step; PD on the state at t_k.
        tau_sim[k] = controller.torque(mass_matrix, data.qpos, data.qvel, q_full[k], dq_full[k], tau_feedforward[k])
        data.qfrc_applied[:] = tau_sim[k]
        mujoco.mj_step(model, data)
        if data.warning[mujoco.mjtWarning.mjWARN_BADQACC].number > 0:
            diverged = True  # MuJoCo reset the state after a non-finite acceleration
            break

    tau_at_samples = _torques_at_samples(model, controller, plan, columns, grid, q_sim, dq_sim)
    q_sim, dq_sim, tau_sim = q_sim[:, columns], dq_sim[:, columns], tau_sim[:, columns]
    error = q_plan - q_sim
    ee_rms = ee_max = plan_rms = None
    if ee is not None and reference is not None:
        at_samples = _interpolate_rows(grid, ee, plan.times)
        distance = (at_samples - reference)[:, axes]
        ee_rms = _rms(distance)
        ee_max = float(np.max(np.linalg.norm(distance, axis=1)))
        # The site at the planned angles: what the controller is asked to follow.
        scratch = mujoco.MjData(model)
        planned_sites = np.zeros((plan.times.size, 3))
        q_samples = plan.evaluate(plan.times)[0]
        for j in range(plan.times.size):
            scratch.qpos[:] = 0.0
            scratch.qpos[columns] = q_samples[j]
            mujoco.mj_kinematics(model, scratch)
            planned_sites[j] = scratch.site_xpos[site]
        plan_rms = _rms((at_samples - planned_sites)[:, axes])
    return SimulationResult(
        joint_names=names,
        times=grid,
        q=q_sim,
        dq=dq_sim,
        q_plan=q_plan,
        dq_plan=dq_plan,
        torque_times=midpoints,
        tau=tau_sim,
        tau_plan=tau_plan,
        tau_feedforward=tau_feedforward[:, columns],
        tau_at_samples=tau_at_samples,
        end_effector=end_effector,
        end_effector_positions=ee,
        sample_times=plan.times.copy(),
        timestep=timestep,
        interpolation=plan.interpolation,
        planned_effort=sampled_effort(plan.tau, sample_step),
        planned_effort_integral=0.5 * timestep * float(np.sum(tau_plan**2)),
        simulated_effort=sampled_effort(tau_at_samples, sample_step),
        simulated_effort_integral=0.5 * timestep * float(np.sum(tau_sim**2)),
        joint_tracking_rms=float(np.sqrt(np.mean(error * error))),
        joint_tracking_max=float(np.max(np.abs(error))),
        end_effector_tracking_rms=ee_rms,
        end_effector_tracking_max=ee_max,
        end_effector_plan_rms=plan_rms,
        fell=bool(fell),
        diverged=bool(diverged),
        model=model,
    )


# ============================================================== rendering
def _camera(model: mujoco.MjModel, points: np.ndarray) -> mujoco.MjvCamera:
    """Free camera looking at all points along the axis of least spread."""
    low, high = points.min(axis=0), points.max(axis=0)
    camera = mujoco.MjvCamera()
    mujoco.mjv_defaultFreeCamera(model, camera)
    camera.lookat[:] = 0.5 * (low + high)
    radius = 0.5 * float(np.linalg.norm(high - low)) + 0.1
    camera.distance = 1.2 * radius / math.tan(math.radians(model.vis.global_.fovy) / 2.0)
    normal = int(np.argmin(high - low))
    camera.azimuth, camera.elevation = {0: (0.0, 0.0), 1: (90.0, 0.0), 2: (90.0, -89.9)}[normal]
    return camera


def render_frames(
    simulation: SimulationResult,
    directory: str | Path,
    stem: str,
    *,
    n_frames: int = _RENDER_FRAMES,
    size: tuple[int, int] = _RENDER_SIZE,
) -> list[Path]:
    """Save PNG snapshots of a simulation, evenly spaced in time.

    Needs an OpenGL context (``MUJOCO_GL=egl`` or ``osmesa`` without a
    display, set before Python starts).

    Args:
        simulation: A :func:`simulate_plan` result.
        directory: Output folder (created if missing).
        stem: File name prefix; files are ``<stem>_<k>.png``.
        n_frames: Number of snapshots (first and last time included).
        size: (height, width) [px].

    Returns:
        The written files.

    Raises:
        mujoco.FatalError, RuntimeError, ImportError, OSError: no usable
            OpenGL context, or the files cannot be written.
    """
    import matplotlib.image

    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    model = simulation.model
    data = mujoco.MjData(model)
    valid = np.flatnonzero(np.all(np.isfinite(simulation.q), axis=1))
    picks = valid[np.linspace(0, valid.size - 1, max(1, n_frames)).round().astype(int)] if valid.size else []
    points = []
    for k in valid[:: max(1, valid.size // 50)]:
        data.qpos[:] = 0.0
        data.qpos[[model.joint(n).qposadr[0] for n in simulation.joint_names]] = simulation.q[k]
        mujoco.mj_kinematics(model, data)
        points.append(np.vstack([data.xpos, data.site_xpos]))
    if not points:
        return []
    camera = _camera(model, np.vstack(points))
    written = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # GLFW warns before MuJoCo raises when there is no display
        renderer = mujoco.Renderer(model, height=size[0], width=size[1])
    try:
        for index, k in enumerate(picks):
            data.qpos[:] = 0.0
            data.qpos[[model.joint(n).qposadr[0] for n in simulation.joint_names]] = simulation.q[k]
            mujoco.mj_forward(model, data)
            renderer.update_scene(data, camera=camera)
            buffer = io.BytesIO()
            matplotlib.image.imsave(buffer, renderer.render(), format="png")
            written.append(write_bytes_atomic(directory / f"{stem}_{index}.png", buffer.getvalue()))
    finally:
        renderer.close()
    return written


# ================================================================ results
@dataclass(frozen=True)
class VerificationThresholds:
    """Acceptance of a verified task (2-R: thesis section 4.1).

    Attributes:
        effort_relative_tolerance: Largest ``|simulated - planned| /
            planned`` of the sampled efforts [-].
        max_end_effector_rms: Largest end-effector tracking RMS against the
            reference [m].
        min_trunk_height: Fall threshold of legged robots [m] (None: no fall
            check; fixed bases never fall).
    """

    effort_relative_tolerance: float = 0.05
    max_end_effector_rms: float = 1e-3
    min_trunk_height: float | None = None

    def as_dict(self) -> dict:
        """JSON form."""
        return {
            "effort_relative_tolerance": self.effort_relative_tolerance,
            "max_end_effector_rms_m": self.max_end_effector_rms,
            "min_trunk_height_m": self.min_trunk_height,
        }


@dataclass(frozen=True, eq=False)
class LoadedResult:
    """A ``codesign solve`` folder read back.

    Attributes:
        directory: The folder.
        record: ``result.json`` as a dictionary.
        arrays: ``solution.npz`` arrays by name.
        problem: The :class:`~codesign_nlp.problem.spec.Problem` it was solved for.
        designs: ``"initial"`` and ``"optimised"`` designs (problem design
            with the saved frame placements).
        rule: The problem's design rule.
        warnings: Non-fatal findings (e.g. the problem file changed since).
    """

    directory: Path
    record: dict = field(repr=False)
    arrays: dict = field(repr=False)
    problem: Any = field(repr=False)
    designs: dict = field(repr=False)
    rule: Any = field(repr=False)
    warnings: tuple[str, ...] = ()

    @property
    def result_file(self) -> Path:
        """``DIR/result.json``."""
        return self.directory / "result.json"

    @property
    def solution_file(self) -> Path:
        """``DIR/solution.npz``."""
        return self.directory / "solution.npz"

    def array(self, key: str) -> np.ndarray:
        """One ``solution.npz`` array.

        Raises:
            CodesignError: the array is missing (the message names the file).
        """
        if key not in self.arrays:
            raise CodesignError(f"{self.solution_file}: missing array '{key}'")
        return self.arrays[key]


def _read_json(path: Path) -> dict:
    if not path.is_file():
        raise CodesignError(f"{path}: result file not found (run `codesign solve` to write it)")
    try:
        record = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
        raise CodesignError(f"{path}: not a valid JSON result file: {error}") from None
    if not isinstance(record, dict):
        raise CodesignError(f"{path}: expected a JSON object, got {type(record).__name__}")
    return record


def _read_npz(path: Path) -> dict[str, np.ndarray]:
    if not path.is_file():
        raise CodesignError(f"{path}: solution file not found (run `codesign solve` to write it)")
    try:
        with np.load(path, allow_pickle=False) as archive:
            return {name: archive[name] for name in archive.files}
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as error:
        raise CodesignError(f"{path}: not a valid .npz solution file: {error}") from None


def _problem_path(record: dict, result_file: Path) -> Path:
    try:
        text = record["problem"]["path"]
    except (KeyError, TypeError):
        raise CodesignError(f"{result_file}: missing key 'problem.path'") from None
    if not isinstance(text, str):
        raise CodesignError(f"{result_file}: problem.path must be a string, got {text!r}")
    path = Path(text)
    candidates = [path] if path.is_absolute() else [path, result_file.parent / path]
    for candidate in candidates:
        if candidate.is_file():
            return candidate
    raise CodesignError(f"{result_file}: problem.path '{text}' does not exist")


def load_result(result_dir: str | Path) -> LoadedResult:
    """Read ``result.json``, ``solution.npz`` and the problem file they name.

    Args:
        result_dir: A folder written by ``codesign solve``.

    Returns:
        The :class:`LoadedResult`, with the initial (``frames_initial``) and
        optimised (``frames``) designs rebuilt with
        :meth:`Design.with_placements` on the problem's design.

    Raises:
        CodesignError: a missing or invalid file or key (the message names
            the file); :class:`~codesign_nlp.exceptions.ProblemFileError` for
            an invalid problem file.
    """
    from codesign_nlp.problem.load import load_problem

    directory = Path(result_dir)
    if not directory.is_dir():
        raise CodesignError(f"{directory}: result folder not found")
    result_file = directory / "result.json"
    solution_file = directory / "solution.npz"
    record = _read_json(result_file)
    arrays = _read_npz(solution_file)
    problem = load_problem(_problem_path(record, result_file))
    notes = []
    saved_sha = record["problem"].get("sha256")
    if saved_sha is not None and saved_sha != problem.sha256:
        notes.append(f"{problem.path} changed since the solve (sha256 differs from {result_file})")
    base_design = problem.build_design()
    for key in ("frame_names", "frames_initial", "frames"):
        if key not in arrays:
            raise CodesignError(f"{solution_file}: missing array '{key}'")
    frame_names = [str(name) for name in arrays["frame_names"]]
    if sorted(frame_names) != sorted(base_design.names):
        raise CodesignError(
            f"{solution_file}: frame_names {frame_names} differ from the problem's frames {list(base_design.names)}"
        )
    designs = {}
    for label, key in (("initial", "frames_initial"), ("optimised", "frames")):
        frames = np.asarray(arrays[key], dtype=float)
        if frames.shape != (len(frame_names), 4, 4):
            raise CodesignError(f"{solution_file}: {key} must have shape ({len(frame_names)}, 4, 4), got {frames.shape}")
        try:
            designs[label] = base_design.with_placements(dict(zip(frame_names, frames)))
        except CodesignError as error:
            raise CodesignError(f"{solution_file}: {key}: {error}") from None
    return LoadedResult(directory, record, arrays, problem, designs, problem.build_design_rule(), tuple(notes))


def _task_plan_arrays(loaded: LoadedResult, task, label: str, design: Design) -> dict:
    """Keyword arguments of :func:`simulate_plan` for one task of one design."""
    prefix = DESIGN_LABELS[label]
    name = task.name
    joints = tuple(str(j) for j in loaded.array(f"{name}/joints"))
    chain = design.chain(task.end_effector)
    if joints != chain:
        raise CodesignError(
            f"{loaded.solution_file}: {name}/joints {list(joints)} differ from the chain {list(chain)} of '{task.end_effector}'"
        )
    kwargs = {
        "joint_names": joints,
        "times": loaded.array(f"{name}/times"),
        "q": loaded.array(f"{name}/{prefix}q"),
        "dq": loaded.array(f"{name}/{prefix}dq"),
        "ddq": loaded.array(f"{name}/{prefix}ddq"),
        "tau": loaded.array(f"{name}/{prefix}tau"),
        "reference": loaded.array(f"{name}/reference"),
        "end_effector": task.end_effector,
        "tracked_axes": task.tracking.axis_indices,
    }
    points_key = f"{name}/{prefix}control_points"
    if points_key in loaded.arrays:
        spline = task.build_spline()
        points = np.asarray(loaded.arrays[points_key], dtype=float)
        times = np.asarray(kwargs["times"], dtype=float)
        consistent = (
            points.shape == (spline.n_control, len(joints))
            and times.ndim == 1
            and times.size >= 2
            and abs(times[0]) <= _TIME_TOLERANCE * spline.duration
            and abs(times[-1] - spline.duration) <= _TIME_TOLERANCE * spline.duration
            and np.shape(kwargs["q"]) == (times.size, len(joints))
            and np.abs(spline.evaluate(points, times) - kwargs["q"]).max() <= _PLAN_CONSISTENCY
        )
        if consistent:  # otherwise the samples alone define the plan
            kwargs["spline"], kwargs["control_points"] = spline, points
    return kwargs


def _finite(value: float | None) -> float | None:
    """JSON-safe float: NaN and inf become None."""
    return None if value is None or not math.isfinite(value) else float(value)


def _task_entry(simulation: SimulationResult, thresholds: VerificationThresholds) -> dict:
    rel = simulation.effort_relative_difference
    ee_rms = simulation.end_effector_tracking_rms
    checks = {
        "effort": bool(abs(rel) <= thresholds.effort_relative_tolerance),
        "end_effector_tracking": bool(ee_rms is not None and ee_rms <= thresholds.max_end_effector_rms),
        "not_fallen": not simulation.fell,
        "not_diverged": not simulation.diverged,
    }
    return {
        "planned_effort": _finite(simulation.planned_effort),
        "simulated_effort": _finite(simulation.simulated_effort),
        "effort_relative_difference": _finite(rel),
        "planned_effort_integral": _finite(simulation.planned_effort_integral),
        "simulated_effort_integral": _finite(simulation.simulated_effort_integral),
        "effort_integral_relative_difference": _finite(simulation.effort_integral_relative_difference),
        "joint_tracking_rms_rad": _finite(simulation.joint_tracking_rms),
        "joint_tracking_max_rad": _finite(simulation.joint_tracking_max),
        "end_effector_tracking_rms_m": _finite(ee_rms),
        "end_effector_tracking_max_m": _finite(simulation.end_effector_tracking_max),
        "end_effector_plan_rms_m": _finite(simulation.end_effector_plan_rms),
        "max_abs_torque_Nm": _finite(float(np.max(np.abs(simulation.tau)))),
        "fell": simulation.fell,
        "diverged": simulation.diverged,
        "interpolation": simulation.interpolation,
        "timestep_s": simulation.timestep,
        "n_steps": int(simulation.times.size - 1),
        "checks": checks,
        "passed": all(checks.values()),
    }


def verify_result(
    result_dir: str | Path,
    *,
    render: bool = False,
    settings: MujocoSettings | None = None,
    controller: ComputedTorqueController | None = None,
    thresholds: VerificationThresholds | None = None,
    legged_controller=None,
) -> dict:
    """Simulate every task of a solve for both designs; write ``verify.json``.

    A legged (``[gait]``, floating-base) result is walked instead by
    :func:`codesign_nlp.verify.legged_verification.verify_legged` (its own
    ``verify.json`` layout, ``"kind": "legged"``; ``settings`` default to
    :data:`~codesign_nlp.verify.legged_verification.DEFAULT_LEGGED_SETTINGS`,
    ``legged_controller`` to :class:`~codesign_nlp.verify.legged_verification.LeggedController()`).

    ``verify.json`` (written atomically into ``result_dir``) holds:

    * ``problem``: path, name, sha256 (of the file now) and
      ``sha256_matches`` (against ``result.json``);
    * ``simulator``: MuJoCo version, timestep [s], integrator, how torques
      are applied; ``controller``: law and gains; ``thresholds``;
    * ``designs``: for ``"initial"`` and ``"optimised"``: ``tasks`` (task
      name -> planned/simulated effort (sampled, eq. 3.3.22) and their
      relative difference, the same for the integrals over the simulation,
      joint tracking RMS/max [rad], end-effector tracking RMS/max against the
      reference [m] and RMS against the planned motion [m], largest torque,
      ``fell``, ``diverged``, interpolation, timestep, ``checks`` and
      ``passed``), the totals over the tasks (``planned_effort``,
      ``simulated_effort``, ``effort_relative_difference``: the Table 4.2
      "Effort (Matlab)" / "Effort (MuJoCo)" pair, unweighted), the
      planner's own weighted total from ``result.json``
      (``planner_reported_effort``) and ``passed``;
    * ``render``: requested, written files, reason when skipped;
    * ``warnings`` and ``passed`` (every task of both designs).

    Args:
        result_dir: A ``codesign solve`` output folder.
        render: Also save PNG frames to ``result_dir/frames`` (skipped with a
            printed message when no OpenGL context can be made).
        settings: MuJoCo settings (default :class:`MujocoSettings()`).
        controller: Default :class:`ComputedTorqueController()`.
        thresholds: Default :class:`VerificationThresholds()`.

    Returns:
        The ``verify.json`` dictionary.

    Raises:
        CodesignError: missing or invalid files, a floating-base problem
            without a gait.
    """
    loaded = load_result(result_dir)
    problem = loaded.problem
    if problem.floating_base:
        from codesign_nlp.verify.legged_verification import verify_legged

        if getattr(problem, "gait", None) is None:
            raise CodesignError(
                f"{loaded.result_file}: problem '{problem.name}' has a floating base but no [gait]; "
                "only gait (legged) problems can be verified with a floating base"
            )
        if render:
            print("codesign verify: rendering is not supported for legged results (skipped)", file=sys.stderr)
        report = verify_legged(loaded, settings=settings, controller=legged_controller)
        if render:
            report["render"] = {"requested": True, "files": [], "skipped": "not supported for legged results"}
            write_json_atomic(loaded.directory / "verify.json", report)
        return report
    settings = MujocoSettings() if settings is None else settings
    controller = ComputedTorqueController() if controller is None else controller
    thresholds = VerificationThresholds() if thresholds is None else thresholds
    report_designs = {}
    simulations = {}
    for label in DESIGN_LABELS:
        design = loaded.designs[label]
        inertias = loaded.rule.joint_inertias(design)
        tasks = {}
        for task in problem.tasks:
            kwargs = _task_plan_arrays(loaded, task, label, design)
            try:
                simulation = simulate_plan(
                    design, inertias, problem.gravity, settings=settings, controller=controller,
                    min_trunk_height=thresholds.min_trunk_height, **kwargs,
                )
            except InputShapeError as error:
                raise CodesignError(f"{loaded.solution_file}: task '{task.name}', {label} design: {error}") from None
            simulations[(label, task.name)] = simulation
            tasks[task.name] = _task_entry(simulation, thresholds)
        planned = sum(simulations[(label, t.name)].planned_effort for t in problem.tasks)
        simulated = sum(simulations[(label, t.name)].simulated_effort for t in problem.tasks)
        reported = loaded.record.get("effort_initial" if label == "initial" else "effort_final")
        report_designs[label] = {
            "tasks": tasks,
            "planned_effort": planned,
            "simulated_effort": _finite(simulated),
            "effort_relative_difference": _finite(_relative_difference(simulated, planned)),
            "planner_reported_effort": reported if isinstance(reported, (int, float)) else None,
            "passed": all(t["passed"] for t in tasks.values()),
        }
    render_report = {"requested": bool(render), "files": [], "skipped": None}
    if render:
        render_report.update(_render_all(loaded.directory / "frames", simulations))
    report = {
        "result_dir": str(loaded.directory.resolve()),
        "problem": {
            "path": str(problem.path),
            "name": problem.name,
            "sha256": problem.sha256,
            "sha256_matches": loaded.record["problem"].get("sha256") == problem.sha256,
        },
        "simulator": {
            "mujoco": mujoco.__version__,
            "timestep_s": settings.timestep,
            "integrator": settings.integrator,
            "torque_input": "data.qfrc_applied on the joint dofs, held constant over each step",
            "base": "fixed",
        },
        "controller": controller.as_dict(),
        "thresholds": thresholds.as_dict(),
        "designs": report_designs,
        "render": render_report,
        "warnings": list(loaded.warnings),
        "passed": all(d["passed"] for d in report_designs.values()),
    }
    write_json_atomic(loaded.directory / "verify.json", report)
    return report


def _render_all(directory: Path, simulations: dict) -> dict:
    """Render every simulation; on a missing OpenGL context skip with a message."""
    files = []
    try:
        for (label, task), simulation in simulations.items():
            files += [str(p) for p in render_frames(simulation, directory, f"{label}_{task}")]
    except (mujoco.FatalError, RuntimeError, ImportError, OSError) as error:
        reason = f"{type(error).__name__}: {error}"
        print(
            f"codesign verify: rendering skipped ({reason}); set MUJOCO_GL=egl or MUJOCO_GL=osmesa to render offscreen",
            file=sys.stderr,
        )
        return {"files": files, "skipped": reason}
    return {"files": files, "skipped": None}


# ================================================================== export
def export_result_design(
    result_dir: str | Path,
    fmt: str,
    design_label: str = "optimised",
    output: str | Path | None = None,
) -> Path:
    """Write one design of a solve, with its design-rule inertias, as URDF or MJCF.

    Args:
        result_dir: A ``codesign solve`` output folder.
        fmt: ``"urdf"`` or ``"mjcf"``.
        design_label: ``"initial"`` or ``"optimised"``.
        output: Destination file (default ``result_dir/design_<label>.urdf``
            or ``.xml``); its folder is created if missing.

    Returns:
        The written path (written atomically).

    Raises:
        CodesignError: an unknown format or design label, missing or invalid
            result files.
    """
    from codesign_nlp.export import design_to_mjcf, design_to_urdf

    if fmt not in EXPORT_FORMATS:
        raise CodesignError(f"unknown export format '{fmt}' (expected one of {sorted(EXPORT_FORMATS)})")
    if design_label not in DESIGN_LABELS:
        raise CodesignError(f"unknown design '{design_label}' (expected one of {sorted(DESIGN_LABELS)})")
    loaded = load_result(result_dir)
    problem = loaded.problem
    design = loaded.designs[design_label]
    inertias = loaded.rule.joint_inertias(design)
    floating = problem.floating_base
    base_inertia = loaded.rule.base_body_inertia(design) if floating else None
    name = f"{problem.name}_{design_label}"
    if fmt == "urdf":
        text = design_to_urdf(design, inertias, floating_base=floating, base_inertia=base_inertia, name=name)
    else:
        text = design_to_mjcf(
            design, inertias, floating_base=floating, base_inertia=base_inertia, name=name,
            gravity=problem.gravity, floor=floating,
        )
    path = Path(output) if output is not None else loaded.directory / f"design_{design_label}.{EXPORT_FORMATS[fmt]}"
    path.parent.mkdir(parents=True, exist_ok=True)
    return write_text_atomic(path, text)
