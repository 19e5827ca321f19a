"""Replay a fixed-base arm's planned task in MuJoCo (thesis section 4.2.1, Table 4.2 "Effort (MuJoCo)").

The planner's torques are inverse dynamics of its own model; this module
checks them in an independent simulator. A :class:`~codesign_nlp.verify.plan.TaskPlan`
is replayed on the fixed-base MuJoCo model of the design
(:func:`~codesign_nlp.verify.mujoco_model.build_mujoco_model`, same
rigid-body dynamics as :meth:`Design.to_model`) under a feedback controller
(default :class:`~codesign_nlp.verify.controllers.ComputedTorqueController`)
by :func:`~codesign_nlp.verify.simulate.run_simulation`, and the torques the
controller actually applies are compared with the planned ones. Every joint of
the design is driven; joints outside the plan are held at zero. Start:
``q(t_0)``, ``dq(t_0)``; the step is ``settings.timestep``, shortened if needed
so that a whole number of steps ends exactly at the plan's last sample.

Efforts (all [N^2 m^2 s]), two discretisations, compared like with like:

* sampled, the planner's formula (thesis eq. 3.3.22):
  ``1/2 Delta t sum_j tau(t_j)^T tau(t_j)`` over the N sample times (both
  ends), for the planned torques (``planned_effort``) and for the
  controller's torques at those times (``simulated_effort``): the control law
  evaluated with the simulated state at t_j (linear interpolation between
  steps, exact at a step boundary, i.e. when Delta t is a multiple of the
  step), the plan and the feed-forward at t_j (not the held torques of the
  steps around t_j, whose feed-forward is half a step away);
* integral over the simulation, rectangle rule on the piecewise-constant
  applied torques, ``1/2 dt sum_k tau_k^T tau_k`` (exact for the applied
  torques; ``simulated_effort_integral``), and the same sum of the planner's
  interpolated torques at the step midpoints (``planned_effort_integral``,
  the midpoint rule; it carries the torque interpolation error, e.g. at the
  kinks of a cubic B-spline plan, of order 0.1 % for the 2-R tasks).

Only the joints of the task's chain count.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Mapping, Sequence

import mujoco
import numpy as np
import pinocchio as pin

from codesign_nlp.exceptions import CodesignError, DesignError, InputShapeError
from codesign_nlp.model.bspline import ClampedBSpline
from codesign_nlp.model.design import Design
from codesign_nlp.problem.load import TaskSpec
from codesign_nlp.results.store import LoadedResult
from codesign_nlp.verify.controllers import Actuation, ComputedTorqueController, Controller, Target
from codesign_nlp.verify.metrics import rms, row_rms, sampled_effort
from codesign_nlp.verify.mujoco_model import MujocoSettings, build_mujoco_model
from codesign_nlp.verify.plan import JointPlan, PlanPoints, TaskPlan, interpolate_rows, task_plan_from_result
from codesign_nlp.verify.probes import SiteProbe, TrunkHeightProbe
from codesign_nlp.verify.simulate import Reference, ReplayResult, StepGrid, run_simulation
from codesign_nlp.verify.thresholds import VerificationThresholds

__all__ = [
    "ArmVerification",
    "SimulationResult",
    "simulate_plan",
    "simulate_result_task",
    "simulate_task",
]


@dataclass(frozen=True)
class ArmVerification:
    """How a fixed-base result is checked.

    Attributes:
        settings: MuJoCo settings (default 1 ms, RK4).
        controller: The controller (default :class:`ComputedTorqueController()`).
        thresholds: Acceptance of a task.
    """

    settings: MujocoSettings = field(default_factory=MujocoSettings)
    controller: Controller = field(default_factory=ComputedTorqueController)
    thresholds: VerificationThresholds = field(default_factory=VerificationThresholds)


@dataclass(frozen=True, eq=False)
class SimulationResult(ReplayResult):
    """One task plan replayed in MuJoCo (module docstring for the definitions).

    The fields of :class:`~codesign_nlp.verify.simulate.ReplayResult` (row k
    of ``tau`` is held over ``[t_k, t_k+1)``, ``tau_at_samples`` is the law at
    the simulated state at t_j, plan and feed-forward at t_j; ``fell``: a free
    trunk fell, :class:`~codesign_nlp.verify.probes.TrunkHeightProbe`, never
    for a fixed base; ``model`` for rendering), and:

    Attributes:
        dq: (K+1, n) simulated rates [rad/s].
        dq_plan: (K+1, n) planned rates at ``times``.
        torque_times: (K,) step midpoints [s].
        tau_feedforward: (K, n) feed-forward the controller used.
        end_effector: Tracked end-effector (site) name or None.
        end_effector_positions: (K+1, 3) site position [m] in the world
            (= base) frame, or None.
        sample_times: (N,) the plan's sample times [s].
        interpolation: ``"bspline"`` or ``"quintic_hermite"``.
        end_effector_tracking_rms: RMS over the samples of the distance (on
            the tracked axes) between the simulated site and the reference
            [m], or None without a reference.
        end_effector_tracking_max: Largest such distance [m] or None.
        end_effector_plan_rms: Same RMS between the simulated site and the
            site at the planned angles [m] (how well the controller follows
            the plan, whatever the plan's own tracking error), or None.
    """

    dq: np.ndarray = field(repr=False)
    dq_plan: np.ndarray = field(repr=False)
    torque_times: np.ndarray = field(repr=False)
    tau_feedforward: np.ndarray = field(repr=False)
    end_effector: str | None
    end_effector_positions: np.ndarray | None = field(repr=False)
    sample_times: np.ndarray = field(repr=False)
    interpolation: str
    end_effector_tracking_rms: float | None
    end_effector_tracking_max: float | None
    end_effector_plan_rms: float | None


def _check_joints(design: Design, names: Sequence[str]) -> None:
    unknown = [n for n in names if n not in design.joint_names]
    if unknown:
        raise DesignError(f"planned joints {unknown} are not joints of the design {list(design.joint_names)}")


def _on_all_joints(values: np.ndarray, columns: np.ndarray, nv: int) -> np.ndarray:
    """(m, nv) copy of (m, n) plan columns, zero on the joints outside the plan."""
    out = np.zeros((values.shape[0], nv))
    out[:, columns] = values
    return out


def _plan_points(plan: JointPlan, times: np.ndarray, columns: np.ndarray, nv: int) -> PlanPoints:
    """The plan at the given times on every joint (those outside it at rest at zero)."""
    return PlanPoints(*(_on_all_joints(values, columns, nv) for values in plan.evaluate(times)))


def _law_at_samples(
    model: mujoco.MjModel,
    controller: Controller,
    actuation: Actuation,
    plan: JointPlan,
    columns: np.ndarray,
    grid: StepGrid,
    q_sim: np.ndarray,
    dq_sim: np.ndarray,
) -> np.ndarray:
    """(N, n) the control law at the sample times: simulated state there
    (linear interpolation between steps, exact on the step grid), plan and
    feed-forward at t_j."""
    points = _plan_points(plan, plan.times, columns, model.nv)
    feedforward = controller.feedforward_torques(model, actuation, points)
    q_at, dq_at = interpolate_rows(grid.times, q_sim, plan.times), interpolate_rows(grid.times, dq_sim, plan.times)
    data = mujoco.MjData(model)
    out = np.full((plan.times.size, columns.size), np.nan)
    for j in range(plan.times.size):
        if not (np.all(np.isfinite(q_at[j])) and np.all(np.isfinite(dq_at[j]))):
            continue
        data.qpos[:], data.qvel[:] = q_at[j], dq_at[j]
        mujoco.mj_forward(model, data)
        state = actuation.measure(model, data)
        target = Target(points.q[j], points.dq[j], feedforward[j])
        out[j] = controller.torque(model, data, actuation, state, target)[columns]
    return out


def _planned_sites(model: mujoco.MjModel, site: int, columns: np.ndarray, q: np.ndarray) -> np.ndarray:
    """(N, 3) the site at the planned angles: what the controller is asked to follow."""
    data = mujoco.MjData(model)
    out = np.zeros((q.shape[0], 3))
    for j in range(q.shape[0]):
        data.qpos[:] = 0.0
        data.qpos[columns] = q[j]
        mujoco.mj_kinematics(model, data)
        out[j] = data.site_xpos[site]
    return out


def simulate_task(
    design: Design,
    joint_inertias: Mapping[str, pin.Inertia] | None,
    gravity: Sequence[float],
    task: TaskPlan,
    settings: MujocoSettings | None = None,
    controller: Controller | None = None,
    *,
    min_trunk_height: float | None = None,
    armature: Mapping[str, float] | None = None,
) -> SimulationResult:
    """Replay a task plan on the fixed-base MuJoCo model of a design.

    Args:
        design: The design (its base is fixed at the world origin).
        joint_inertias: joint name -> inertia in that joint's frame (e.g.
            ``rule.joint_inertias(design)``).
        gravity: Gravity in the world (= base) frame [m/s^2].
        task: The plan (uniformly spaced samples) and its end-effector.
        settings: MuJoCo settings (timestep [s], integrator); default
            :class:`MujocoSettings()` (1 ms, RK4).
        controller: The controller (default :class:`ComputedTorqueController()`).
        min_trunk_height: Fall threshold [m] (:func:`~codesign_nlp.verify.probes.trunk_fell`;
            None: never falls).
        armature: joint -> reflected rotor inertia ``N^2 J_m`` [kg m^2] (None: none).

    Returns:
        The :class:`SimulationResult`.

    Raises:
        InputShapeError: inconsistent shapes, non-uniform sample times.
        DesignError: unknown joint or end-effector names, a design MuJoCo
            rejects.
    """
    settings = MujocoSettings() if settings is None else settings
    controller = ComputedTorqueController() if controller is None else controller
    plan = task.motion
    names = plan.joint_names
    _check_joints(design, names)
    sample_step = plan.sample_step
    end_effector = task.end_effector
    if end_effector is not None and end_effector not in design.end_effector_names:
        raise DesignError(f"'{end_effector}' is not an end-effector of the design {list(design.end_effector_names)}")
    reference = None if task.reference is None else np.asarray(task.reference, dtype=float)
    if reference is not None and (end_effector is None or reference.shape != (plan.times.size, 3)):
        raise InputShapeError(
            f"reference needs an end_effector and shape (N = {plan.times.size}, 3), got {reference.shape}"
        )
    axes = sorted({int(a) for a in task.tracked_axes})
    if not axes or any(a not in (0, 1, 2) for a in axes):
        raise InputShapeError(f"tracked_axes must be a non-empty subset of (0, 1, 2), got {task.tracked_axes}")

    model = build_mujoco_model(design, joint_inertias, gravity=gravity, settings=settings, armature=armature)
    grid = StepGrid.spanning(plan.times[0], plan.times[-1], settings.timestep)
    model.opt.timestep = grid.timestep
    data = mujoco.MjData(model)
    actuation = Actuation.of_joints(model, design.joint_names)
    columns = np.array([model.joint(name).dofadr[0] for name in names])  # fixed base: qposadr = dofadr
    nv = model.nv
    q_plan, dq_plan, _, _ = plan.evaluate(grid.times)
    q_mid, dq_mid, ddq_mid, tau_plan = plan.evaluate(grid.midpoints)
    at_midpoints = PlanPoints(*(_on_all_joints(v, columns, nv) for v in (q_mid, dq_mid, ddq_mid, tau_plan)))
    tau_feedforward = controller.feedforward_torques(model, actuation, at_midpoints)
    site = None if end_effector is None else model.site(end_effector).id
    probes = (TrunkHeightProbe(min_trunk_height),) + (() if site is None else (SiteProbe([site], grid.n_steps),))
    on_grid = Reference(_on_all_joints(q_plan, columns, nv), _on_all_joints(dq_plan, columns, nv), tau_feedforward)
    data.qpos[:] = on_grid.q[0]
    data.qvel[:] = on_grid.dq[0]
    log = run_simulation(model, data, grid, actuation, controller, on_grid, probes)

    tau_at_samples = _law_at_samples(model, controller, actuation, plan, columns, grid, log.q, log.dq)
    q_sim, dq_sim, tau_sim = log.q[:, columns], log.dq[:, columns], log.tau[:, columns]
    error = q_plan - q_sim
    ee = None if site is None else probes[1].positions[:, 0]
    ee_rms = ee_max = plan_rms = None
    if ee is not None and reference is not None:
        at_samples = interpolate_rows(grid.times, ee, plan.times)
        distance = (at_samples - reference)[:, axes]
        ee_rms = row_rms(distance)
        ee_max = float(np.max(np.linalg.norm(distance, axis=1)))
        planned_sites = _planned_sites(model, site, columns, plan.evaluate(plan.times)[0])
        plan_rms = row_rms((at_samples - planned_sites)[:, axes])
    return SimulationResult(
        joint_names=names,
        times=grid.times,
        q=q_sim,
        dq=dq_sim,
        q_plan=q_plan,
        dq_plan=dq_plan,
        torque_times=grid.midpoints,
        tau=tau_sim,
        tau_plan=tau_plan,
        tau_feedforward=tau_feedforward[:, columns],
        tau_at_samples=tau_at_samples,
        tau_planned_at_samples=np.asarray(plan.tau, dtype=float),
        dq_at_samples=interpolate_rows(grid.times, dq_sim, plan.times),
        dq_planned_at_samples=np.asarray(plan.evaluate(plan.times)[1], dtype=float),
        sample_step=sample_step,
        end_effector=end_effector,
        end_effector_positions=ee,
        sample_times=plan.times.copy(),
        timestep=grid.timestep,
        interpolation=plan.interpolation,
        planned_effort=sampled_effort(plan.tau, sample_step),
        planned_effort_integral=sampled_effort(tau_plan, grid.timestep),
        simulated_effort=sampled_effort(tau_at_samples, sample_step),
        simulated_effort_integral=sampled_effort(tau_sim, grid.timestep),
        joint_tracking_rms=rms(error),
        joint_tracking_max=float(np.max(np.abs(error))),
        end_effector_tracking_rms=ee_rms,
        end_effector_tracking_max=ee_max,
        end_effector_plan_rms=plan_rms,
        fell=log.stop_reason is not None and not log.diverged,
        diverged=log.diverged,
        model=model,
    )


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
    controller: Controller | None = None,
    *,
    joint_names: Sequence[str] | None = None,
    spline: ClampedBSpline | None = None,
    control_points: np.ndarray | None = None,
    end_effector: str | None = None,
    reference: np.ndarray | None = None,
    tracked_axes: Sequence[int] = (0, 1, 2),
    min_trunk_height: float | None = None,
) -> SimulationResult:
    """Replay sampled planned motion on the fixed-base MuJoCo model of a design (:func:`simulate_task`).

    Args:
        design, joint_inertias, gravity, settings, controller,
            min_trunk_height: As :func:`simulate_task`.
        times: (N,) uniformly spaced sample times [s].
        q, dq, ddq: (N, n) planned angles [rad], rates [rad/s],
            accelerations [rad/s^2] of ``joint_names``.
        tau: (N, n) planned torques [N m].
        joint_names: The n planned joints (default all of the design's, in
            :attr:`Design.joint_names` order).
        spline: The planner's B-spline, to follow it between samples.
        control_points: (n_control, n) control points of ``spline``.
        end_effector: End-effector (MuJoCo site) to record.
        reference: (N, 3) reference positions of the end-effector at the
            samples [m], base frame.
        tracked_axes: Components (0, 1, 2 = x, y, z) of the reference that
            count in the end-effector RMS.

    Returns and raises as :func:`simulate_task`.
    """
    names = tuple(design.joint_names if joint_names is None else joint_names)
    _check_joints(design, names)
    motion = JointPlan.from_samples(names, times, q, dq, ddq, tau, spline=spline, control_points=control_points)
    task = TaskPlan(motion, end_effector, reference, tuple(tracked_axes))
    return simulate_task(design, joint_inertias, gravity, task, settings, controller, min_trunk_height=min_trunk_height)


def simulate_result_task(loaded: LoadedResult, task: TaskSpec, label: str, options: ArmVerification) -> SimulationResult:
    """Replay one task of one design of a fixed-base ``codesign solve`` folder.

    Raises:
        CodesignError: missing or invalid arrays (the message names the file,
            task and design).
    """
    design = loaded.designs[label]
    try:
        plan = task_plan_from_result(loaded, task, label)
        return simulate_task(
            design, loaded.design_rule(label).joint_inertias(design), loaded.problem.gravity, plan, options.settings,
            options.controller, min_trunk_height=options.thresholds.min_trunk_height,
            armature=loaded.armature(label),
        )
    except InputShapeError as error:
        raise CodesignError(f"{loaded.solution_file}: task '{task.name}', {label} design: {error}") from None
