"""Walk a legged (floating-base) plan in MuJoCo: thesis section 4.2.1, Table 4.2.

The thesis replays the quadruped's planned gait in MuJoCo with "the inverse
dynamics control scheme in [23] (Mistry 2009) which utilizes the PD signal of
the joint trajectories and P signal of the external foot forces"
(:class:`~codesign_nlp.verify.controllers.LeggedController`) and reports the
simulated effort ("Effort (MuJoCo)" 5599.212 -> 4025.264, -28.1 %).

Model (:func:`legged_mujoco_model`): the design with its design-rule
inertias on a free trunk (:func:`~codesign_nlp.verify.mujoco_model.build_mujoco_spec`,
``floating_base=True``), a contact sphere of radius ``r`` centred on every
foot point and the floor plane lowered to ``z = -r``: a sphere then touches
the floor exactly when its centre (the planned foot point, whose stance
height is ``z = 0``) is at the plan's height, so plan and simulation share
world coordinates (equivalently: the floor at 0 and everything raised by r).
Torques act as ideal motors on the legs' joints; the trunk's free-joint dofs
get none.

Simulation (:func:`simulate_legged_plan`, by
:func:`~codesign_nlp.verify.simulate.run_simulation`): start at the planned
state at t = 0 (trunk pose and body twist from the gait, joints q(0), dq(0)),
feet on the floor. Between the plan's samples the joints follow the planner's
B-spline (exact q, dq); the planned torques and forces are linear in time
(:class:`~codesign_nlp.verify.plan.LeggedPlan`). The feed-forward terms are
taken at the step's midpoint, PD and the measured forces at its start. The
simulation stops at a fall (:class:`~codesign_nlp.verify.probes.TrunkPoseProbe`:
the trunk origin lower than ``fall_height_fraction`` (default 0.6) times its
planned height, or its roll or pitch relative to the planned orientation
beyond ``fall_tilt`` (default 0.5 rad)) or a divergence.

Metrics (:class:`LeggedSimulationResult`): efforts as the arm's
(:mod:`codesign_nlp.verify.arm_simulation`: the planner's ``1/2 dt sum_j tau_j^T
tau_j`` at the samples for the plan and for the control law at the sampled
simulated state, here the state at the step nearest each sample; the integral
``1/2 sum_k dt tau_k^T tau_k`` of the applied torques and of the interpolated
plan), joint tracking RMS/max [rad], world foot tracking RMS/max at the
samples [m], foot force error RMS at the stance samples [N], trunk position
error (final and max) [m], trunk tilt max [rad], fall time and reason.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Mapping, Sequence

import mujoco
import numpy as np
import pinocchio as pin

from codesign_nlp.exceptions import CodesignError, InputShapeError
from codesign_nlp.model.design import Design
from codesign_nlp.results.store import LoadedResult
from codesign_nlp.verify.controllers import Actuation, Controller, LeggedController
from codesign_nlp.verify.metrics import rms, row_rms, sampled_effort
from codesign_nlp.verify.mujoco_model import MujocoSettings, build_mujoco_spec, compile_spec, pinocchio_to_mujoco_state
from codesign_nlp.verify.plan import LeggedPlan, interpolate_rows, legged_plan_from_result
from codesign_nlp.verify.probes import FootForceProbe, SampledLawProbe, SiteProbe, TrunkPoseProbe
from codesign_nlp.verify.simulate import Reference, ReplayResult, StepGrid, run_simulation
from codesign_nlp.verify.thresholds import LeggedThresholds

__all__ = [
    "DEFAULT_FOOT_RADIUS",
    "DEFAULT_LEGGED_SETTINGS",
    "LeggedSimulationResult",
    "LeggedVerification",
    "legged_mujoco_model",
    "simulate_legged_plan",
    "simulate_result_design",
]

# The thesis gives no MuJoCo settings. Stiff foot contacts (time constant
# 2 ms = 8 steps, critically damped), friction 0.8 > the planner's pyramid
# mu = 0.6, implicit-in-velocity integration (the joint damping kd is MuJoCo
# joint damping, integrated implicitly). The step is 0.25 ms: the lower legs
# weigh 20-35 g (rods, massless feet), and at 1 ms the stance legs chatter on
# the floor with the default gains (the feet creep, the trunk drifts by
# centimetres per second); at 0.25 ms the gait is tracked to millimetres.
DEFAULT_LEGGED_SETTINGS = MujocoSettings(
    timestep=2.5e-4,
    integrator="implicitfast",
    friction=0.8,
    condim=3,
    cone="elliptic",
    contact_solref=(0.002, 1.0),
    contact_solimp=(0.95, 0.99, 0.001, 0.5, 2.0),
)
DEFAULT_FOOT_RADIUS = 0.01  # [m] small: the sphere rolls, its centre moves r * (shank rotation)
_SAMPLE_TIME_TOLERANCE = 1e-9  # [s] samples up to the simulated end (+ this) count


@dataclass(frozen=True)
class LeggedVerification:
    """How a legged result is walked and checked.

    Attributes:
        settings: MuJoCo settings (default :data:`DEFAULT_LEGGED_SETTINGS`).
        controller: The controller (default :class:`~codesign_nlp.verify.controllers.LeggedController()`).
        thresholds: Fall and drift criteria.
        foot_radius: Contact sphere radius [m].
        duration: Walk only the first seconds of the gait (None: all of it).
    """

    settings: MujocoSettings = DEFAULT_LEGGED_SETTINGS
    controller: Controller = field(default_factory=LeggedController)
    thresholds: LeggedThresholds = field(default_factory=LeggedThresholds)
    foot_radius: float = DEFAULT_FOOT_RADIUS
    duration: float | None = None


def legged_mujoco_model(
    design: Design,
    joint_inertias: Mapping[str, pin.Inertia],
    base_inertia: pin.Inertia,
    gravity: Sequence[float],
    settings: MujocoSettings,
    foot_radius: float = DEFAULT_FOOT_RADIUS,
    armature: Mapping[str, float] | None = None,
) -> mujoco.MjModel:
    """Floating-base model with foot spheres and the floor at ``z = -foot_radius`` (joint armature
    ``N^2 J_m`` [kg m^2] where given)."""
    spec = build_mujoco_spec(
        design, joint_inertias, floating_base=True, base_inertia=base_inertia, gravity=gravity,
        settings=settings, foot_radius=foot_radius, floor=True, name="codesign_legged", armature=armature,
    )
    spec.geom("floor").pos = [0.0, 0.0, -float(foot_radius)]
    return compile_spec(spec, design, floating_base=True)


@dataclass(frozen=True, eq=False)
class LeggedSimulationResult(ReplayResult):
    """One legged plan walked in MuJoCo (module docstring).

    The fields of :class:`~codesign_nlp.verify.simulate.ReplayResult`
    (columns of joint arrays: the legs' joints in leg order; ``fell``: the
    walk stopped, at a fall or a divergence), and:

    Attributes:
        trunk_position: (K+1, 3) simulated world trunk origin [m].
        trunk_height_min: Lowest trunk height [m].
        trunk_tilt_max: Largest roll or pitch off the planned orientation [rad].
        trunk_position_plan: (K+1, 3) planned trunk origin at the steps [m].
        trunk_position_error_final: Trunk position error at the last state [m].
        trunk_position_error_max: Largest trunk position error [m].
        foot_positions: (N, legs, 3) simulated world foot points at the samples [m].
        foot_tracking_rms: RMS over the samples walked of the world foot error [m].
        foot_tracking_max: Largest world foot error [m].
        foot_forces: (N, legs, 3) measured ground reactions at the samples [N].
        foot_forces_steps: (K+1, legs, 3) measured ground reactions at every step [N].
        foot_force_error_rms: RMS of the ground-reaction error at the stance samples [N].
        initial_foot_heights: (legs,) foot points' z at t = 0 [m] (plan: 0).
        fell_at: Time of the fall or divergence [s], or None.
        fall_reason: Why the walk stopped, or None.
        completed_fraction: Share of the requested duration walked [-].
    """

    # the trunk, and against the plan
    trunk_position: np.ndarray = field(repr=False)
    trunk_height_min: float
    trunk_tilt_max: float
    trunk_position_plan: np.ndarray = field(repr=False)
    trunk_position_error_final: float
    trunk_position_error_max: float
    # the feet
    foot_positions: np.ndarray = field(repr=False)
    foot_tracking_rms: float
    foot_tracking_max: float
    foot_forces: np.ndarray = field(repr=False)
    foot_forces_steps: np.ndarray = field(repr=False)
    foot_force_error_rms: float
    initial_foot_heights: np.ndarray = field(repr=False)
    # how far it walked
    fell_at: float | None
    fall_reason: str | None
    completed_fraction: float


def _initial_state(model: mujoco.MjModel, plan: LeggedPlan, actuation: Actuation, reference: Reference):
    """MuJoCo ``(qpos, qvel)`` of the planned state at t = 0: trunk pose and twist, joints q(0), dq(0)."""
    q0 = np.zeros(model.nq)
    q0[:3] = plan.trunk_position[0]
    q0[3:7] = pin.Quaternion(plan.trunk_rotation[0]).normalized().coeffs()
    v0 = np.zeros(model.nv)
    v0[:6] = plan.trunk_velocity[0]
    q0[actuation.qpos] = reference.q[0]  # same layout as MuJoCo after the 7 free-joint entries
    v0[actuation.dofs] = reference.dq[0]
    return pinocchio_to_mujoco_state(q0, v0)


def simulate_legged_plan(
    design: Design,
    joint_inertias: Mapping[str, pin.Inertia],
    base_inertia: pin.Inertia,
    gravity: Sequence[float],
    plan: LeggedPlan,
    settings: MujocoSettings | None = None,
    controller: Controller | None = None,
    thresholds: LeggedThresholds | None = None,
    *,
    foot_radius: float = DEFAULT_FOOT_RADIUS,
    duration: float | None = None,
    armature: Mapping[str, float] | None = None,
) -> LeggedSimulationResult:
    """Walk a legged plan in MuJoCo under a controller.

    Args:
        design: The design (base = trunk frame).
        joint_inertias, base_inertia: The design rule's inertias.
        gravity: World gravity [m/s^2].
        plan: The :class:`~codesign_nlp.verify.plan.LeggedPlan`.
        settings: Default :data:`DEFAULT_LEGGED_SETTINGS`.
        controller: Default :class:`~codesign_nlp.verify.controllers.LeggedController()`.
        thresholds: Fall criteria, default :class:`LeggedThresholds()`.
        foot_radius: Contact sphere radius [m].
        duration: Simulate only ``[0, duration]`` (default: the whole plan).
        armature: joint -> reflected rotor inertia ``N^2 J_m`` [kg m^2] (None: none).

    Returns:
        The :class:`LeggedSimulationResult`.

    Raises:
        InputShapeError: gains that do not fit the legs' joints, non-uniform
            sample times.
    """
    settings = DEFAULT_LEGGED_SETTINGS if settings is None else settings
    controller = LeggedController() if controller is None else controller
    thresholds = LeggedThresholds() if thresholds is None else thresholds
    times = plan.times
    sample_step = plan.sample_step
    t_end = times[-1] if duration is None else min(float(duration), times[-1])
    model = legged_mujoco_model(design, joint_inertias, base_inertia, gravity, settings, foot_radius, armature)
    grid = StepGrid.spanning(times[0], t_end, settings.timestep)
    model.opt.timestep = grid.timestep
    data = mujoco.MjData(model)
    actuation = Actuation.of_legs(model, [(leg.foot, leg.joints) for leg in plan.legs])
    n_legs, n_steps = len(plan.legs), grid.n_steps
    at_steps = plan.evaluate(grid.times)
    at_midpoints = plan.evaluate(grid.midpoints)
    samples = plan.samples()
    reference = Reference(
        at_steps.q, at_steps.dq, controller.feedforward_torques(model, actuation, at_midpoints), at_midpoints.forces
    )
    trunk_plan = interpolate_rows(times, plan.trunk_position, grid.times)
    step_of_sample = {
        int(round((t - times[0]) / grid.timestep)): j
        for j, t in enumerate(times) if t <= t_end + _SAMPLE_TIME_TOLERANCE
    }
    trunk = TrunkPoseProbe(
        model.jnt_bodyid[model.joint(design.base_name).id], grid.times, trunk_plan[:, 2], times,
        plan.trunk_rotation, thresholds,
    )
    feet = SiteProbe([foot.site for foot in actuation.feet], n_steps)
    forces = FootForceProbe(n_legs, n_steps)
    law = SampledLawProbe(
        controller, actuation, reference, step_of_sample,
        controller.feedforward_torques(model, actuation, samples), samples.forces,
    )
    data.qpos[:], data.qvel[:] = _initial_state(model, plan, actuation, reference)
    log = run_simulation(model, data, grid, actuation, controller, reference, (trunk, feet, forces, law))

    last = log.last_step
    fell = log.stop_reason is not None
    done = slice(0, last + 1)
    feet_at = np.full((times.size, n_legs, 3), np.nan)
    forces_at = np.full((times.size, n_legs, 3), np.nan)
    for k, j in step_of_sample.items():
        if k <= last:
            feet_at[j], forces_at[j] = feet.positions[k], forces.forces[k]
    e_q = at_steps.q[done] - log.q[done]
    sampled = [j for j in range(times.size) if np.all(np.isfinite(feet_at[j]))]
    foot_err = np.linalg.norm(feet_at[sampled] - np.stack([leg.foot_positions for leg in plan.legs], axis=1)[sampled], axis=2)
    stance = np.stack([leg.stance for leg in plan.legs], axis=1)  # (N, legs)
    stance_samples = [(j, l) for j in sampled for l in range(n_legs) if stance[j, l]]
    f_err = np.array([forces_at[j, l] - samples.forces[j, l] for j, l in stance_samples]).reshape(-1, 3)
    trunk_err = np.linalg.norm(trunk.positions[done] - trunk_plan[done], axis=1)
    full = not fell and last == n_steps
    simulated = [j for j in range(times.size) if times[j] <= t_end + _SAMPLE_TIME_TOLERANCE]
    return LeggedSimulationResult(
        joint_names=actuation.joint_names,
        times=grid.times,
        q=log.q,
        q_plan=at_steps.q,
        tau=log.tau,
        tau_plan=reference.tau,
        tau_at_samples=law.tau,
        tau_planned_at_samples=np.asarray(samples.tau, dtype=float),
        dq_at_samples=law.dq,
        dq_planned_at_samples=np.asarray(samples.dq, dtype=float),
        sample_step=sample_step,
        trunk_position=trunk.positions,
        trunk_position_plan=trunk_plan,
        foot_positions=feet_at,
        foot_forces=forces_at,
        foot_forces_steps=forces.forces,
        initial_foot_heights=feet.positions[0, :, 2].copy(),
        timestep=grid.timestep,
        planned_effort=sampled_effort(samples.tau[simulated], sample_step),
        planned_effort_integral=sampled_effort(reference.tau, grid.timestep),
        simulated_effort=sampled_effort(law.tau[sampled], sample_step) if full else math.nan,
        simulated_effort_integral=sampled_effort(log.tau[0 : max(last, 0)], grid.timestep) if full else math.nan,
        joint_tracking_rms=rms(e_q) if e_q.size else math.nan,
        joint_tracking_max=float(np.max(np.abs(e_q))) if e_q.size else math.nan,
        foot_tracking_rms=rms(foot_err) if foot_err.size else math.nan,
        foot_tracking_max=float(np.max(foot_err)) if foot_err.size else math.nan,
        foot_force_error_rms=row_rms(f_err) if f_err.size else math.nan,
        trunk_position_error_final=float(trunk_err[-1]) if trunk_err.size else math.nan,
        trunk_position_error_max=float(np.max(trunk_err)) if trunk_err.size else math.nan,
        trunk_tilt_max=float(np.nanmax(trunk.tilt[done])) if last >= 0 else math.nan,
        trunk_height_min=float(np.min(trunk.positions[done, 2])) if last >= 0 else math.nan,
        fell=fell,
        fell_at=log.stopped_at,
        fall_reason=log.stop_reason,
        diverged=log.diverged,
        completed_fraction=float((grid.times[last] - grid.times[0]) / (t_end - grid.times[0])) if last >= 0 else 0.0,
        model=model,
    )


def simulate_result_design(
    loaded: LoadedResult, label: str, options: LeggedVerification
) -> tuple[LeggedPlan, LeggedSimulationResult]:
    """Walk one design of a legged ``codesign solve`` folder.

    Returns:
        The design's plan and its simulation.

    Raises:
        CodesignError: missing or invalid arrays (the message names the file
            and design).
    """
    design = loaded.designs[label]
    rule = loaded.design_rule(label)
    try:
        plan = legged_plan_from_result(loaded, label)
        simulation = simulate_legged_plan(
            design, rule.joint_inertias(design), rule.base_body_inertia(design), loaded.problem.gravity,
            plan, options.settings, options.controller, options.thresholds,
            foot_radius=options.foot_radius, duration=options.duration, armature=loaded.armature(label),
        )
    except InputShapeError as error:
        raise CodesignError(f"{loaded.solution_file}: {label} design: {error}") from None
    return plan, simulation
