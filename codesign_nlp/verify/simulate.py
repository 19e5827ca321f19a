"""The MuJoCo step loop that replays a plan under a controller (arms and legged robots).

:func:`run_simulation` starts from a given state and, at every step ``k`` of a
:class:`StepGrid`:

1. evaluates the state (``mj_forward``); a non-finite state, or a state
   MuJoCo reset after a non-finite acceleration (``mjWARN_BADQACC``), ends
   the simulation as *diverged*;
2. measures it (:meth:`~codesign_nlp.verify.controllers.Actuation.measure`:
   joint angles and rates, ground reactions on the feet) and records it;
3. shows it to every :class:`Probe` (recorders, fall detectors); a probe
   that returns a reason (a fall) ends the simulation after every probe has
   seen the state;
4. asks the :class:`~codesign_nlp.verify.controllers.Controller` for the
   joint torques at the plan's :class:`Reference` target of the step (the
   feedback terms at the step's start ``t_k``, the feed-forward at its
   midpoint ``t_k + dt/2``, so that the held torque matches the plan to
   second order in dt; taken at t_k it would lag by dt/2), writes them to
   ``data.qfrc_applied`` on the driven dofs (other dofs, e.g. a free trunk,
   get none: ideal, unlimited direct-drive motors) and integrates one step
   with the torque held constant over it (zero-order hold, ``mj_step``).

Under an implicit integrator a controller's
:meth:`~codesign_nlp.verify.controllers.Controller.implicit_damping` ``kd``
becomes MuJoCo joint damping: the loop applies ``tau + kd dq(t_k)`` and MuJoCo
adds ``-kd dq(t_k+1)``, integrated implicitly; the recorded torque is the sum
of both (what acted over the step).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass, field

import mujoco
import numpy as np

from codesign_nlp.verify.controllers import Actuation, Controller, Measurement, Target
from codesign_nlp.verify.metrics import relative_difference
from codesign_nlp.verify.plan import TIME_TOLERANCE

__all__ = [
    "DIVERGED",
    "IMPLICIT_INTEGRATORS",
    "Probe",
    "Reference",
    "ReplayResult",
    "StepGrid",
    "StepLog",
    "run_simulation",
]

IMPLICIT_INTEGRATORS = (mujoco.mjtIntegrator.mjINT_IMPLICIT, mujoco.mjtIntegrator.mjINT_IMPLICITFAST)
DIVERGED = "simulation diverged"  # stop reason of a non-finite or reset state


@dataclass(frozen=True, eq=False)
class StepGrid:
    """The simulation's time grid: K steps of equal length from t_0 to t_1.

    Attributes:
        times: (K+1,) step boundaries [s]; the last is exactly t_1.
        timestep: The step dt [s].
    """

    times: np.ndarray = field(repr=False)
    timestep: float

    @classmethod
    def spanning(cls, t0: float, t1: float, timestep: float) -> "StepGrid":
        """Steps of at most ``timestep`` whose whole number ends exactly at t1.

        The step is ``timestep`` when the span is a whole number of them (to
        :data:`~codesign_nlp.verify.plan.TIME_TOLERANCE`), else shortened.
        """
        span = t1 - t0
        steps = max(1, int(round(span / timestep)))
        if abs(steps * timestep - span) > TIME_TOLERANCE * max(span, 1.0):
            steps = int(math.ceil(span / timestep - TIME_TOLERANCE))
        step = span / steps
        times = t0 + step * np.arange(steps + 1)
        times[-1] = t1
        return cls(times, step)

    @property
    def n_steps(self) -> int:
        """Number of steps K."""
        return self.times.size - 1

    @property
    def midpoints(self) -> np.ndarray:
        """(K,) step midpoints [s], where the feed-forward is taken."""
        return 0.5 * (self.times[:-1] + self.times[1:])


@dataclass(frozen=True, eq=False)
class Reference:
    """The plan on a :class:`StepGrid`: what the controller is asked to do at each step.

    Attributes:
        q: (K+1, n) planned angles at the step starts [rad].
        dq: (K+1, n) planned rates [rad/s].
        tau: (K, n) feed-forward torques at the step midpoints [N m].
        forces: (K, n_feet, 3) planned ground reactions at the midpoints,
            world [N], or None.
    """

    q: np.ndarray = field(repr=False)
    dq: np.ndarray = field(repr=False)
    tau: np.ndarray = field(repr=False)
    forces: np.ndarray | None = field(default=None, repr=False)

    def target(self, step: int) -> Target:
        """The controller's target over step ``step``."""
        return Target(self.q[step], self.dq[step], self.tau[step], None if self.forces is None else self.forces[step])


class Probe(ABC):
    """Sees every simulated state: records what it needs, may stop the simulation."""

    @abstractmethod
    def observe(self, step: int, model: mujoco.MjModel, data: mujoco.MjData, state: Measurement) -> str | None:
        """Look at the state at the start of step ``step`` (after ``mj_forward``).

        Returns:
            A reason to stop (e.g. a fall), or None.
        """


@dataclass(frozen=True, eq=False)
class StepLog:
    """What :func:`run_simulation` recorded; rows after the last state are NaN.

    Attributes:
        q: (K+1, n) measured angles of the driven joints [rad].
        dq: (K+1, n) measured rates [rad/s].
        tau: (K, n) torques that acted over each step [N m].
        last_step: Index of the last recorded state (-1: none).
        stop_reason: Why the simulation stopped early (a probe's reason or
            :data:`DIVERGED`), or None if it reached the grid's end.
        stopped_at: Time [s] of the state that stopped it, or None.
    """

    q: np.ndarray = field(repr=False)
    dq: np.ndarray = field(repr=False)
    tau: np.ndarray = field(repr=False)
    last_step: int
    stop_reason: str | None
    stopped_at: float | None

    @property
    def diverged(self) -> bool:
        """MuJoCo's state became non-finite or was reset (bad acceleration)."""
        return self.stop_reason == DIVERGED


@dataclass(frozen=True, eq=False)
class ReplayResult:
    """What every replay of a plan reports (arms: :class:`~codesign_nlp.verify.arm_simulation.SimulationResult`,
    legged robots: :class:`~codesign_nlp.verify.legged_simulation.LeggedSimulationResult`).

    States are recorded at the K + 1 ``times`` (the start of every step and
    the end), torques held over each step in K rows; columns of joint arrays
    are ``joint_names``. After a stop (fall, divergence) the rows are NaN.

    Attributes:
        joint_names: The planned (driven) joints.
        timestep: Simulation step used [s].
        times: (K+1,) simulation times [s] (plan clock).
        q: (K+1, n) simulated angles [rad].
        q_plan: (K+1, n) plan at ``times``.
        joint_tracking_rms: RMS of ``q_plan - q`` over the steps and joints [rad].
        joint_tracking_max: Largest ``|q_plan - q|`` [rad].
        tau: (K, n) applied torques [N m].
        tau_plan: (K, n) planner's torques at the step midpoints (interpolated).
        tau_at_samples: (N, n) the control law at the plan's sample times [N m].
        tau_planned_at_samples: (N, n) the planner's torques at its samples [N m].
        dq_at_samples: (N, n) simulated joint rates at the sample times [rad/s]
            (NaN for samples not reached), or None.
        dq_planned_at_samples: (N, n) planned joint rates at the samples [rad/s], or None.
        sample_step: The plan's sample step Delta t [s].
        planned_effort: Planner's sampled effort of the planned torques [N^2 m^2 s].
        planned_effort_integral: Midpoint-rule integral of the plan over the
            steps [N^2 m^2 s].
        simulated_effort: Sampled effort of ``tau_at_samples`` [N^2 m^2 s].
        simulated_effort_integral: Rectangle-rule integral of the applied
            torques over the steps [N^2 m^2 s].
        fell: The robot fell.
        diverged: MuJoCo's state became non-finite or was reset (bad
            acceleration).
        model: The simulated ``mujoco.MjModel``.
    """

    joint_names: tuple[str, ...]
    timestep: float
    times: np.ndarray = field(repr=False)
    # states and how well they follow the plan
    q: np.ndarray = field(repr=False)
    q_plan: np.ndarray = field(repr=False)
    joint_tracking_rms: float
    joint_tracking_max: float
    # torques and their efforts
    tau: np.ndarray = field(repr=False)
    tau_plan: np.ndarray = field(repr=False)
    tau_at_samples: np.ndarray = field(repr=False)
    tau_planned_at_samples: np.ndarray = field(repr=False)
    sample_step: float
    planned_effort: float
    planned_effort_integral: float
    simulated_effort: float
    simulated_effort_integral: float
    # how it ended
    fell: bool
    diverged: bool
    model: mujoco.MjModel = field(repr=False, compare=False)
    # joint rates at the samples (the energy figures of the actuators)
    dq_at_samples: np.ndarray | None = field(default=None, repr=False, kw_only=True)
    dq_planned_at_samples: np.ndarray | None = field(default=None, repr=False, kw_only=True)

    @property
    def effort_relative_difference(self) -> float:
        """``(simulated_effort - planned_effort) / planned_effort`` (sampled efforts)."""
        return relative_difference(self.simulated_effort, self.planned_effort)

    @property
    def effort_integral_relative_difference(self) -> float:
        """Same for the integrals over the simulation steps."""
        return relative_difference(self.simulated_effort_integral, self.planned_effort_integral)


def _diverged(data: mujoco.MjData) -> bool:
    return bool(
        not (np.all(np.isfinite(data.qpos)) and np.all(np.isfinite(data.qvel)))
        or data.warning[mujoco.mjtWarning.mjWARN_BADQACC].number > 0
    )


def run_simulation(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    grid: StepGrid,
    actuation: Actuation,
    controller: Controller,
    reference: Reference,
    probes: tuple[Probe, ...] = (),
) -> StepLog:
    """Step a model from the state in ``data`` along a grid under a controller (module docstring).

    Args:
        model: The model; its timestep must be ``grid.timestep``. Under an
            implicit integrator the controller's implicit damping is set as
            the driven dofs' joint damping.
        data: Its data, holding the initial state (``qpos``, ``qvel``).
        grid: The step grid.
        actuation: The driven joints and feet.
        controller: The control law.
        reference: The plan on ``grid``.
        probes: Recorders and fall detectors, in the order they observe.

    Returns:
        The :class:`StepLog`.
    """
    n_steps, n = grid.n_steps, actuation.n_joints
    damping = controller.implicit_damping(n) if model.opt.integrator in IMPLICIT_INTEGRATORS else None
    if damping is not None:
        model.dof_damping[actuation.dofs] = damping
    q, dq = np.full((n_steps + 1, n), np.nan), np.full((n_steps + 1, n), np.nan)
    tau = np.full((n_steps, n), np.nan)
    last, reason = -1, None
    for k in range(n_steps + 1):
        mujoco.mj_forward(model, data)
        if _diverged(data):
            reason = DIVERGED
            break
        state = actuation.measure(model, data)
        q[k], dq[k] = state.q, state.dq
        last = k
        reasons = [probe.observe(k, model, data, state) for probe in probes]
        reason = next((r for r in reasons if r is not None), None)
        if reason is not None or k == n_steps:
            break
        command = controller.torque(model, data, actuation, state, reference.target(k))
        data.qfrc_applied[:] = 0.0
        if damping is None:
            data.qfrc_applied[actuation.dofs] = command
            mujoco.mj_step(model, data)
            tau[k] = command
        else:
            data.qfrc_applied[actuation.dofs] = command + damping * state.dq
            mujoco.mj_step(model, data)
            tau[k] = command + damping * state.dq - damping * data.qvel[actuation.dofs]
    stopped_at = None if reason is None else float(grid.times[k])
    return StepLog(q, dq, tau, last, reason, stopped_at)
