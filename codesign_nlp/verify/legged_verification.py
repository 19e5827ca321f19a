"""Certify a legged (floating-base) plan in MuJoCo: thesis section 4.2.1, Table 4.2.

The thesis replays the quadruped's planned gait in MuJoCo with "the inverse
dynamics control scheme in [23] (Mistry 2009) which utilizes the PD signal of
the joint trajectories and P signal of the external foot forces" and reports
the simulated effort ("Effort (MuJoCo)" 5599.212 -> 4025.264, -28.1 %).

Model (:func:`legged_mujoco_model`): the design with its design-rule
inertias on a free trunk (:func:`~codesign_nlp.verify.mujoco_model.build_mujoco_model`,
``floating_base=True``), a contact sphere of radius ``r`` centred on every
foot point and the floor plane lowered to ``z = -r``: a sphere then touches
the floor exactly when its centre (the planned foot point, whose stance
height is ``z = 0``) is at the plan's height, so plan and simulation share
world coordinates (equivalently: the floor at 0 and everything raised by r).
Torques act as ideal motors through ``data.qfrc_applied`` on the joint dofs;
the trunk's free-joint dofs get none.

Controller (:class:`LeggedController`), for every leg at every step::

    tau = tau_plan(t) + kp (q_plan(t) - q) + kd (dq_plan(t) - dq)
          - J_w(q)^T kf (f_plan(t) - f_meas)

* ``tau_plan``: the planner's joint torques, floating-base inverse dynamics
  of the planned motion with the planned ground reactions (legged.py:
  ``tau = ID - J_foot^T R_b^T f``; the MuJoCo model reproduces them to 1e-11
  N m, see the tests), i.e. the feed-forward of the inverse-dynamics scheme;
* PD on the planned joint trajectories (gains in N m/rad and N m s/rad);
* P on the foot forces: ``f`` is the ground reaction on the foot in the
  world (the planner's variable), ``f_meas`` the sum of MuJoCo's contact
  forces on the foot sphere, ``J_w = d p_foot / d q_leg`` the world-frame
  translational Jacobian of the foot with respect to the leg's joints. Sign:
  a ground reaction ``f`` on the foot costs the torques ``-J_w^T f`` (the
  ``- J^T f`` of the planned torques, the statics of the leg), so the
  torques that add the missing reaction ``f_plan - f_meas`` are ``-J_w^T
  (f_plan - f_meas)``, scaled by ``kf`` (0: no force feedback, 1: the whole
  difference). Swing legs (f_plan = 0) are pushed off an unplanned contact.

The feed-forward terms (``tau_plan``, ``f_plan``) are taken at the step's
midpoint (zero-order hold, as the 2-R verification), PD and the measured
forces at its start. Between the plan's samples the joints follow the
planner's B-spline (exact q, dq); ``tau_plan`` and ``f_plan`` are linear in
time between samples (the planner defines them at the samples only; linear
interpolation never overshoots at lift-off and touchdown, where the planned
force jumps to zero).

Start: the planned state at t = 0 (trunk pose and body twist from the gait,
joints q(0), dq(0)), feet on the floor.

Fall (:func:`trunk_state_fell`): the trunk origin lower than
``fall_height_fraction`` (default 0.6) times its planned height, or its roll
or pitch relative to the planned orientation beyond ``fall_tilt`` (default
0.5 rad). The simulation stops at a fall or a divergence.

Metrics per design (:class:`LeggedSimulationResult`): efforts as the 2-R
verification (the planner's ``1/2 dt sum_j tau_j^T tau_j`` at the samples for
the plan and for the control law at the sampled simulated state; the
integral ``1/2 sum_k dt tau_k^T tau_k`` of the applied torques and of the
interpolated plan), joint tracking RMS/max [rad], world foot tracking RMS/max
at the samples [m], foot force error RMS at the stance samples [N], trunk
position error (final and max) [m], trunk tilt max [rad], fall time and
reason.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Mapping, Sequence

import mujoco
import numpy as np
import pinocchio as pin

from codesign_nlp.model.design import Design
from codesign_nlp.exceptions import CodesignError, InputShapeError
from codesign_nlp.verify.mujoco_model import MujocoSettings, build_mujoco_spec, compile_spec, pinocchio_to_mujoco_state

__all__ = [
    "DEFAULT_LEGGED_SETTINGS",
    "LegPlan",
    "LeggedController",
    "LeggedPlan",
    "LeggedSimulationResult",
    "LeggedThresholds",
    "THESIS_TABLE_4_2",
    "legged_mujoco_model",
    "legged_plan_from_result",
    "simulate_legged_plan",
    "trunk_state_fell",
    "verify_legged",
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
_INITIAL_FOOT_TOLERANCE = 1e-3  # [m] planned feet start on the floor to this
DEFAULT_FOOT_RADIUS = 0.01  # [m] small: the sphere rolls, its centre moves r * (shank rotation)

THESIS_TABLE_4_2 = {
    "effort_matlab": {"initial": 4477.644, "optimised": 3660.171},
    "effort_mujoco": {"initial": 5599.212, "optimised": 4025.264},
}


def _gain(name: str, value) -> np.ndarray:
    array = np.atleast_1d(np.asarray(value, dtype=float))
    if array.ndim != 1 or not np.all(np.isfinite(array)) or np.any(array < 0.0):
        raise InputShapeError(f"{name} must be a finite number >= 0 or a 1-D array of them, got {value!r}")
    return array


@dataclass(frozen=True)
class LeggedController:
    """Inverse-dynamics feed-forward + joint PD + foot-force P (module docstring).

    Attributes:
        kp: Joint stiffness [N m/rad], scalar or one per leg joint (in leg
            order, joints within a leg).
        kd: Joint damping [N m s/rad], same shapes.
        kf: Foot-force gain [-] (0: no force feedback).
    """

    kp: float | Sequence[float] = 300.0
    kd: float | Sequence[float] = 3.0
    kf: float = 0.5

    def __post_init__(self):
        _gain("kp", self.kp)
        _gain("kd", self.kd)
        _gain("kf", self.kf)
        if _gain("kf", self.kf).size != 1:
            raise InputShapeError(f"kf must be one number, got {self.kf!r}")

    def gains(self, n: int) -> tuple[np.ndarray, np.ndarray, float]:
        """(kp, kd) broadcast to n joints and kf.

        Raises:
            InputShapeError: per-joint gains whose length is not n.
        """
        out = []
        for name in ("kp", "kd"):
            g = _gain(name, getattr(self, name))
            if g.size not in (1, n):
                raise InputShapeError(f"{name} has {g.size} entries for {n} leg joints")
            out.append(np.broadcast_to(g, (n,)).copy())
        return out[0], out[1], float(self.kf)

    def as_dict(self) -> dict:
        """JSON description of the law and its gains."""
        return {
            "law": "tau = tau_plan + kp (q_plan - q) + kd (dq_plan - dq) - J_foot_world^T kf (f_plan - f_meas)",
            "feedforward": "plan (floating-base inverse dynamics with the planned foot forces)",
            "kp_Nm_per_rad": _gain("kp", self.kp).tolist(),
            "kd_Nms_per_rad": _gain("kd", self.kd).tolist(),
            "kf": float(self.kf),
        }


@dataclass(frozen=True)
class LeggedThresholds:
    """Fall criteria (module docstring).

    Attributes:
        fall_height_fraction: The trunk fell below this fraction of its
            planned height [-].
        fall_tilt: Largest accepted roll or pitch error [rad].
        max_trunk_drift: Largest accepted trunk position error [m] over the
            gait (a robot whose feet slide has not walked the planned gait
            even if it stays up); None: no drift check.
    """

    fall_height_fraction: float = 0.6
    fall_tilt: float = 0.5
    max_trunk_drift: float | None = 0.05

    def as_dict(self) -> dict:
        """JSON form."""
        return {
            "fall_height_fraction": self.fall_height_fraction,
            "fall_tilt_rad": self.fall_tilt,
            "max_trunk_drift_m": self.max_trunk_drift,
        }


# ==================================================================== plan
@dataclass(frozen=True, eq=False)
class LegPlan:
    """One leg's planned motion.

    Attributes:
        name: Leg name.
        foot: Foot end-effector (MuJoCo site).
        joints: Joint names from the trunk to the foot.
        q, dq, tau: (N, n) planned angles [rad], rates [rad/s], torques [N m].
        ddq: (N, n) planned accelerations [rad/s^2].
        forces: (N, 3) planned ground reaction on the foot, world [N].
        stance: (N,) planned stance.
        foot_positions: (N, 3) planned world foot positions [m].
        spline: The planner's B-spline (or None: quintic Hermite of the samples).
        control_points: (n_control, n) its control points or None.
    """

    name: str
    foot: str
    joints: tuple[str, ...]
    q: np.ndarray = field(repr=False)
    dq: np.ndarray = field(repr=False)
    ddq: np.ndarray = field(repr=False)
    tau: np.ndarray = field(repr=False)
    forces: np.ndarray = field(repr=False)
    stance: np.ndarray = field(repr=False)
    foot_positions: np.ndarray = field(repr=False)
    spline: object = None
    control_points: np.ndarray | None = field(default=None, repr=False)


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
        """Uniform sample step [s]."""
        steps = np.diff(self.times)
        step = float((self.times[-1] - self.times[0]) / (self.times.size - 1))
        if np.abs(steps - step).max() > 1e-6 * step:
            raise InputShapeError("the sample times are not uniformly spaced")
        return step

    def planned_effort(self) -> float:
        """1/2 dt sum_legs sum_j tau^T tau (eq. 3.3.22)."""
        return 0.5 * self.sample_step * float(sum(np.sum(leg.tau**2) for leg in self.legs))


def legged_plan_from_result(loaded, label: str) -> LeggedPlan:
    """The plan of one design of a legged ``codesign solve`` folder.

    The gait (trunk motion, world feet) is rebuilt from the problem's initial
    design, as the NLP does; the legs' motions, torques and forces come from
    ``solution.npz`` (``<leg>/[initial_]q``, ``dq``, ``ddq``, ``tau``,
    ``forces``, ``control_points``, ``stance``, ``times``, ``joints``).

    Raises:
        CodesignError: missing or inconsistent arrays.
    """
    from codesign_nlp.verify.verification import DESIGN_LABELS, _PLAN_CONSISTENCY

    problem = loaded.problem
    prefix = DESIGN_LABELS[label]
    gait = problem.build_gait(problem.build_design())
    spline = problem.gait.build_spline()
    times = np.asarray(gait.times, dtype=float)
    legs = []
    for leg, foot in problem.gait.feet.items():
        joints = tuple(str(j) for j in loaded.array(f"{leg}/joints"))
        saved_times = np.asarray(loaded.array(f"{leg}/times"), dtype=float)
        if saved_times.shape != times.shape or np.abs(saved_times - times).max() > 1e-9:
            raise CodesignError(f"{loaded.solution_file}: {leg}/times differ from the problem's gait samples")
        arrays = {k: np.asarray(loaded.array(f"{leg}/{prefix}{k}"), dtype=float) for k in ("q", "dq", "ddq", "tau", "forces")}
        for k, v in arrays.items():
            want = (times.size, 3 if k == "forces" else len(joints))
            if v.shape != want:
                raise CodesignError(f"{loaded.solution_file}: {leg}/{prefix}{k} has shape {v.shape}, expected {want}")
        points = loaded.arrays.get(f"{leg}/{prefix}control_points")
        use_spline = (
            points is not None
            and np.shape(points) == (spline.n_control, len(joints))
            and np.abs(spline.evaluate(np.asarray(points, float), times) - arrays["q"]).max() <= _PLAN_CONSISTENCY
        )
        stance = loaded.arrays.get(f"{leg}/stance")
        stance = np.asarray(gait.stance[leg] if stance is None else stance, dtype=bool)
        legs.append(
            LegPlan(
                name=leg, foot=foot, joints=joints, q=arrays["q"], dq=arrays["dq"], ddq=arrays["ddq"],
                tau=arrays["tau"], forces=arrays["forces"], stance=stance,
                foot_positions=np.asarray(gait.foot_positions[leg], dtype=float),
                spline=spline if use_spline else None,
                control_points=np.asarray(points, float) if use_spline else None,
            )
        )
    return LeggedPlan(
        times=times,
        trunk_position=np.asarray(gait.trunk_position, dtype=float),
        trunk_rotation=np.asarray(gait.trunk_rotation, dtype=float),
        trunk_velocity=np.asarray(gait.trunk_velocity, dtype=float),
        legs=tuple(legs),
    )


# =================================================================== model
def legged_mujoco_model(
    design: Design,
    joint_inertias: Mapping[str, pin.Inertia],
    base_inertia: pin.Inertia,
    gravity: Sequence[float],
    settings: MujocoSettings,
    foot_radius: float = DEFAULT_FOOT_RADIUS,
) -> mujoco.MjModel:
    """Floating-base model with foot spheres and the floor at ``z = -foot_radius``."""
    spec = build_mujoco_spec(
        design, joint_inertias, floating_base=True, base_inertia=base_inertia, gravity=gravity,
        settings=settings, foot_radius=foot_radius, floor=True, name="codesign_legged",
    )
    spec.geom("floor").pos = [0.0, 0.0, -float(foot_radius)]
    return compile_spec(spec, design, floating_base=True)


def _tilt(R_plan: np.ndarray, R: np.ndarray) -> tuple[float, float]:
    """(roll, pitch) [rad] of ``R_plan^T R`` (ZYX Euler angles)."""
    E = R_plan.T @ R
    roll = math.atan2(E[2, 1], E[2, 2])
    pitch = math.asin(max(-1.0, min(1.0, -E[2, 0])))
    return roll, pitch


def trunk_state_fell(
    height: float, planned_height: float, roll: float, pitch: float, thresholds: LeggedThresholds
) -> str | None:
    """The fall reason, or None if the trunk is up (module docstring)."""
    if height < thresholds.fall_height_fraction * planned_height:
        return f"trunk height {height:.3f} m < {thresholds.fall_height_fraction:g} x planned {planned_height:.3f} m"
    if abs(roll) > thresholds.fall_tilt:
        return f"|roll| {abs(roll):.3f} rad > {thresholds.fall_tilt:g} rad"
    if abs(pitch) > thresholds.fall_tilt:
        return f"|pitch| {abs(pitch):.3f} rad > {thresholds.fall_tilt:g} rad"
    return None


def _foot_forces(model: mujoco.MjModel, data: mujoco.MjData, geom_leg: dict[int, int], n_legs: int) -> np.ndarray:
    """(n_legs, 3) world contact force on every foot sphere [N]."""
    out = np.zeros((n_legs, 3))
    wrench = np.zeros(6)
    for i in range(data.ncon):
        contact = data.contact[i]
        for geom, sign in ((contact.geom2, 1.0), (contact.geom1, -1.0)):
            leg = geom_leg.get(int(geom))
            if leg is None:
                continue
            mujoco.mj_contactForce(model, data, i, wrench)
            # contact frame rows: normal (geom1 -> geom2), tangents; the force acts on geom2
            out[leg] += sign * (contact.frame.reshape(3, 3).T @ wrench[:3])
    return out


# ============================================================== simulation
@dataclass(frozen=True, eq=False)
class LeggedSimulationResult:
    """One legged plan replayed in MuJoCo (module docstring).

    Per-step arrays have K + 1 rows (states at the step starts and the end)
    or K rows (torques held over each step); columns of joint arrays are the
    legs' joints in leg order. After a fall or divergence the rows are NaN.
    """

    joint_names: tuple[str, ...]
    times: np.ndarray = field(repr=False)
    q: np.ndarray = field(repr=False)
    q_plan: np.ndarray = field(repr=False)
    tau: np.ndarray = field(repr=False)
    tau_plan: np.ndarray = field(repr=False)
    tau_at_samples: np.ndarray = field(repr=False)
    trunk_position: np.ndarray = field(repr=False)
    trunk_position_plan: np.ndarray = field(repr=False)
    foot_positions: np.ndarray = field(repr=False)  # (N, legs, 3) at the samples
    foot_forces: np.ndarray = field(repr=False)  # (N, legs, 3) measured at the samples
    foot_forces_steps: np.ndarray = field(repr=False)  # (K+1, legs, 3) measured at every step
    initial_foot_heights: np.ndarray = field(repr=False)  # (legs,) foot points' z at t = 0 [m] (plan: 0)
    timestep: float
    planned_effort: float
    planned_effort_integral: float
    simulated_effort: float
    simulated_effort_integral: float
    joint_tracking_rms: float
    joint_tracking_max: float
    foot_tracking_rms: float
    foot_tracking_max: float
    foot_force_error_rms: float
    trunk_position_error_final: float
    trunk_position_error_max: float
    trunk_tilt_max: float
    trunk_height_min: float
    fell: bool
    fell_at: float | None
    fall_reason: str | None
    diverged: bool
    completed_fraction: float
    model: mujoco.MjModel = field(repr=False, compare=False)


def _interp(times: np.ndarray, values: np.ndarray, t: np.ndarray) -> np.ndarray:
    flat = values.reshape(values.shape[0], -1)
    out = np.column_stack([np.interp(t, times, flat[:, k]) for k in range(flat.shape[1])])
    return out.reshape((t.size,) + values.shape[1:])


def _joint_motion(leg: LegPlan, times: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    if leg.spline is not None:
        tc = np.clip(t, 0.0, leg.spline.duration)
        return leg.spline.evaluate(leg.control_points, tc), leg.spline.evaluate(leg.control_points, tc, derivative=1)
    from codesign_nlp.verify.verification import JointPlan

    plan = JointPlan.from_samples(leg.joints, times, leg.q, leg.dq, leg.ddq, leg.tau)
    q, dq, _, _ = plan.evaluate(t)
    return q, dq


def simulate_legged_plan(
    design: Design,
    joint_inertias: Mapping[str, pin.Inertia],
    base_inertia: pin.Inertia,
    gravity: Sequence[float],
    plan: LeggedPlan,
    settings: MujocoSettings | None = None,
    controller: LeggedController | None = None,
    thresholds: LeggedThresholds | None = None,
    *,
    foot_radius: float = DEFAULT_FOOT_RADIUS,
    duration: float | None = None,
) -> LeggedSimulationResult:
    """Walk a legged plan in MuJoCo under :class:`LeggedController`.

    Args:
        design: The design (base = trunk frame).
        joint_inertias, base_inertia: The design rule's inertias.
        gravity: World gravity [m/s^2].
        plan: The :class:`LeggedPlan`.
        settings: Default :data:`DEFAULT_LEGGED_SETTINGS`.
        controller: Default :class:`LeggedController()`.
        thresholds: Fall criteria, default :class:`LeggedThresholds()`.
        foot_radius: Contact sphere radius [m].
        duration: Simulate only ``[0, duration]`` (default: the whole plan).

    Returns:
        The :class:`LeggedSimulationResult`.
    """
    from codesign_nlp.verify.verification import _step_grid

    settings = DEFAULT_LEGGED_SETTINGS if settings is None else settings
    controller = LeggedController() if controller is None else controller
    thresholds = LeggedThresholds() if thresholds is None else thresholds
    times = plan.times
    dt_s = plan.sample_step
    t_end = times[-1] if duration is None else min(float(duration), times[-1])
    model = legged_mujoco_model(design, joint_inertias, base_inertia, gravity, settings, foot_radius)
    n_steps, h = _step_grid(times[0], t_end, settings.timestep)
    model.opt.timestep = h
    data = mujoco.MjData(model)
    legs = plan.legs
    n_legs = len(legs)
    dofs = [np.array([model.joint(j).dofadr[0] for j in leg.joints]) for leg in legs]
    qadr = [np.array([model.joint(j).qposadr[0] for j in leg.joints]) for leg in legs]
    all_dofs = np.concatenate(dofs)
    all_qadr = np.concatenate(qadr)
    names = tuple(j for leg in legs for j in leg.joints)
    n = len(names)
    kp, kd, kf = controller.gains(n)
    sites = [model.site(leg.foot).id for leg in legs]
    geom_leg = {model.geom(f"{leg.foot}_contact").id: k for k, leg in enumerate(legs)}
    base_body = model.joint(design.base_name).id
    base_body = model.jnt_bodyid[base_body]
    implicit_damping = settings.integrator in ("implicit", "implicitfast")
    if implicit_damping:
        model.dof_damping[all_dofs] = kd

    grid = times[0] + h * np.arange(n_steps + 1)
    grid[-1] = t_end
    mid = 0.5 * (grid[:-1] + grid[1:])
    q_plan = np.zeros((n_steps + 1, n))
    dq_plan = np.zeros((n_steps + 1, n))
    col = 0
    for leg in legs:
        q_l, dq_l = _joint_motion(leg, times, grid)
        q_plan[:, col : col + len(leg.joints)], dq_plan[:, col : col + len(leg.joints)] = q_l, dq_l
        col += len(leg.joints)
    tau_samples = np.hstack([leg.tau for leg in legs])  # (N, n)
    force_samples = np.stack([leg.forces for leg in legs], axis=1)  # (N, legs, 3)
    tau_mid = _interp(times, tau_samples, mid)
    force_mid = _interp(times, force_samples, mid)
    trunk_plan = _interp(times, plan.trunk_position, grid)
    sample_step_index = {int(round((t - times[0]) / h)): j for j, t in enumerate(times) if t <= t_end + 1e-9}

    # initial state: planned trunk pose and twist, joints q(0), dq(0)
    q0 = np.zeros(model.nq)
    q0[:3] = plan.trunk_position[0]
    q0[3:7] = pin.Quaternion(plan.trunk_rotation[0]).normalized().coeffs()
    v0 = np.zeros(model.nv)
    v0[:6] = plan.trunk_velocity[0]
    q0[all_qadr] = q_plan[0]  # same layout as MuJoCo after the 7 free-joint entries
    v0[all_dofs] = dq_plan[0]
    data.qpos[:], data.qvel[:] = pinocchio_to_mujoco_state(q0, v0)

    q_sim = np.full((n_steps + 1, n), np.nan)
    trunk = np.full((n_steps + 1, 3), np.nan)
    tilt = np.full(n_steps + 1, np.nan)
    tau_sim = np.full((n_steps, n), np.nan)
    N = times.size
    tau_at = np.full((N, n), np.nan)
    feet_at = np.full((N, n_legs, 3), np.nan)
    forces_at = np.full((N, n_legs, 3), np.nan)
    forces_steps = np.full((n_steps + 1, n_legs, 3), np.nan)
    jac = np.zeros((3, model.nv))
    J = [np.zeros((3, len(d))) for d in dofs]
    fell_at = fall_reason = None
    initial_feet = np.full(n_legs, np.nan)
    diverged = False
    last = -1

    def law(k, tau_ff, f_ff, f_meas, q, dq):
        tau = tau_ff + kp * (q_plan[k] - q) + kd * (dq_plan[k] - dq)
        col = 0
        for l in range(n_legs):
            m = dofs[l].size
            tau[col : col + m] -= J[l].T @ (kf * (f_ff[l] - f_meas[l]))
            col += m
        return tau

    for k in range(n_steps + 1):
        mujoco.mj_forward(model, data)
        if not (np.all(np.isfinite(data.qpos)) and np.all(np.isfinite(data.qvel))) or data.warning[mujoco.mjtWarning.mjWARN_BADQACC].number > 0:
            diverged = True
            fall_reason = fall_reason or "simulation diverged"
            fell_at = float(grid[k])
            break
        q = data.qpos[all_qadr].copy()
        dq = data.qvel[all_dofs].copy()
        q_sim[k] = q
        trunk[k] = data.xpos[base_body]
        R = data.xmat[base_body].reshape(3, 3)
        R_plan = plan.trunk_rotation[min(int(np.searchsorted(times, grid[k])), N - 1)]
        roll, pitch = _tilt(R_plan, R)
        tilt[k] = max(abs(roll), abs(pitch))
        last = k
        reason = trunk_state_fell(float(trunk[k, 2]), float(trunk_plan[k, 2]), roll, pitch, thresholds)
        f_meas = _foot_forces(model, data, geom_leg, n_legs)
        forces_steps[k] = f_meas
        for l in range(n_legs):
            mujoco.mj_jacSite(model, data, jac, None, sites[l])
            J[l] = jac[:, dofs[l]].copy()
        if k == 0:
            initial_feet = data.site_xpos[sites, 2].copy()
        j = sample_step_index.get(k)
        if j is not None:
            feet_at[j] = data.site_xpos[sites]
            forces_at[j] = f_meas
            tau_at[j] = law(k, tau_samples[j], force_samples[j], f_meas, q, dq)
        if reason is not None:
            fell_at, fall_reason = float(grid[k]), reason
            break
        if k == n_steps:
            break
        tau = law(k, tau_mid[k], force_mid[k], f_meas, q, dq)
        data.qfrc_applied[:] = 0.0
        if implicit_damping:
            # the damping part -kd dq is MuJoCo's joint damping (integrated
            # implicitly): apply the rest, record what acted, -kd dq(t_k+1)
            data.qfrc_applied[all_dofs] = tau + kd * dq
            mujoco.mj_step(model, data)
            tau_sim[k] = tau + kd * dq - kd * data.qvel[all_dofs]
        else:
            data.qfrc_applied[all_dofs] = tau
            mujoco.mj_step(model, data)
            tau_sim[k] = tau

    fell = fall_reason is not None
    done = slice(0, last + 1)
    steps_done = slice(0, max(last, 0))
    e_q = q_plan[done] - q_sim[done]
    sampled = [j for j in range(N) if np.all(np.isfinite(feet_at[j]))]
    foot_err = np.linalg.norm(feet_at[sampled] - np.stack([leg.foot_positions for leg in legs], axis=1)[sampled], axis=2)
    stance = np.stack([leg.stance for leg in legs], axis=1)  # (N, legs)
    s_idx = [(j, l) for j in sampled for l in range(n_legs) if stance[j, l]]
    f_err = np.array([forces_at[j, l] - force_samples[j, l] for j, l in s_idx]).reshape(-1, 3)
    trunk_err = np.linalg.norm(trunk[done] - trunk_plan[done], axis=1)
    tau_plan_steps = tau_mid
    full = not fell and last == n_steps
    return LeggedSimulationResult(
        joint_names=names,
        times=grid,
        q=q_sim,
        q_plan=q_plan,
        tau=tau_sim,
        tau_plan=tau_plan_steps,
        tau_at_samples=tau_at,
        trunk_position=trunk,
        trunk_position_plan=trunk_plan,
        foot_positions=feet_at,
        foot_forces=forces_at,
        foot_forces_steps=forces_steps,
        initial_foot_heights=initial_feet,
        timestep=h,
        planned_effort=0.5 * dt_s * float(np.sum(tau_samples[[j for j in range(N) if times[j] <= t_end + 1e-9]] ** 2)),
        planned_effort_integral=0.5 * h * float(np.sum(tau_plan_steps**2)),
        simulated_effort=0.5 * dt_s * float(np.sum(tau_at[sampled] ** 2)) if full else math.nan,
        simulated_effort_integral=0.5 * h * float(np.sum(tau_sim[steps_done] ** 2)) if full else math.nan,
        joint_tracking_rms=float(np.sqrt(np.mean(e_q**2))) if e_q.size else math.nan,
        joint_tracking_max=float(np.max(np.abs(e_q))) if e_q.size else math.nan,
        foot_tracking_rms=float(np.sqrt(np.mean(foot_err**2))) if foot_err.size else math.nan,
        foot_tracking_max=float(np.max(foot_err)) if foot_err.size else math.nan,
        foot_force_error_rms=float(np.sqrt(np.mean(np.sum(f_err**2, axis=1)))) if f_err.size else math.nan,
        trunk_position_error_final=float(trunk_err[-1]) if trunk_err.size else math.nan,
        trunk_position_error_max=float(np.max(trunk_err)) if trunk_err.size else math.nan,
        trunk_tilt_max=float(np.nanmax(tilt[done])) if last >= 0 else math.nan,
        trunk_height_min=float(np.min(trunk[done, 2])) if last >= 0 else math.nan,
        fell=fell,
        fell_at=fell_at,
        fall_reason=fall_reason,
        diverged=diverged,
        completed_fraction=float((grid[last] - grid[0]) / (t_end - grid[0])) if last >= 0 else 0.0,
        model=model,
    )


# ================================================================== verify
def _finite(value) -> float | None:
    return None if value is None or not math.isfinite(value) else float(value)


def _relative(value: float | None, reference: float | None) -> float | None:
    if value is None or reference is None or not math.isfinite(value) or reference == 0.0:
        return None
    return (value - reference) / abs(reference)


def _design_entry(simulation: LeggedSimulationResult, reported, leg_lengths, thresholds: LeggedThresholds) -> dict:
    planned, simulated = simulation.planned_effort, simulation.simulated_effort
    drift = _finite(simulation.trunk_position_error_max)
    checks = {
        "not_fallen": not simulation.fell,
        "not_diverged": not simulation.diverged,
        "trunk_drift": thresholds.max_trunk_drift is None or (drift is not None and drift <= thresholds.max_trunk_drift),
    }
    tau = simulation.tau[np.all(np.isfinite(simulation.tau), axis=1)]
    return {
        "planned_effort": _finite(planned),
        "simulated_effort": _finite(simulated),
        "effort_relative_difference": _relative(_finite(simulated), planned),
        "planned_effort_integral": _finite(simulation.planned_effort_integral),
        "simulated_effort_integral": _finite(simulation.simulated_effort_integral),
        "effort_integral_relative_difference": _relative(
            _finite(simulation.simulated_effort_integral), simulation.planned_effort_integral
        ),
        "planner_reported_effort": reported if isinstance(reported, (int, float)) else None,
        "joint_tracking_rms_rad": _finite(simulation.joint_tracking_rms),
        "joint_tracking_max_rad": _finite(simulation.joint_tracking_max),
        "foot_tracking_rms_m": _finite(simulation.foot_tracking_rms),
        "foot_tracking_max_m": _finite(simulation.foot_tracking_max),
        "foot_force_error_rms_n": _finite(simulation.foot_force_error_rms),
        "trunk_position_error_final_m": _finite(simulation.trunk_position_error_final),
        "trunk_position_error_max_m": _finite(simulation.trunk_position_error_max),
        "trunk_tilt_max_rad": _finite(simulation.trunk_tilt_max),
        "trunk_height_min_m": _finite(simulation.trunk_height_min),
        "max_abs_torque_Nm": _finite(float(np.max(np.abs(tau)))) if tau.size else None,
        "initial_foot_height_max_m": _finite(float(np.max(np.abs(simulation.initial_foot_heights)))),
        "fell": bool(simulation.fell),
        "fell_at_s": simulation.fell_at,
        "fall_reason": simulation.fall_reason,
        "diverged": bool(simulation.diverged),
        "completed_fraction": simulation.completed_fraction,
        "duration_s": float(simulation.times[-1] - simulation.times[0]),
        "timestep_s": simulation.timestep,
        "n_steps": int(simulation.times.size - 1),
        "leg_lengths_m": leg_lengths,
        "checks": checks,
        "passed": all(checks.values()),
    }


def verify_legged(
    loaded,
    *,
    settings: MujocoSettings | None = None,
    controller: LeggedController | None = None,
    thresholds: LeggedThresholds | None = None,
    foot_radius: float = DEFAULT_FOOT_RADIUS,
    duration: float | None = None,
) -> dict:
    """Walk both designs of a legged solve in MuJoCo; write ``verify.json``.

    ``verify.json`` (atomic, in the result folder) holds ``kind: "legged"``,
    ``problem``, ``simulator`` (MuJoCo version, step, integrator, contact
    parameters, foot radius, floor height), ``controller`` (law, gains),
    ``thresholds`` (fall criteria), ``designs`` (``"initial"`` and
    ``"optimised"``: :func:`_design_entry` keys: efforts sampled and
    integrated, tracking, trunk drift, fall), ``comparison`` (relative
    effort change optimised vs initial, planned and simulated, next to
    thesis Table 4.2), ``render`` (not supported), ``warnings`` and
    ``passed`` (neither design fell, diverged or drifted beyond
    ``thresholds.max_trunk_drift``).

    Args:
        loaded: A :class:`~codesign_nlp.verify.verification.LoadedResult` of a
            ``[gait]`` problem.
        settings: Default :data:`DEFAULT_LEGGED_SETTINGS`.
        controller: Default :class:`LeggedController()`.
        thresholds: Default :class:`LeggedThresholds()`.
        foot_radius: Contact sphere radius [m].
        duration: Simulate only the first seconds of the gait (tests).

    Returns:
        The report dictionary.
    """
    from codesign_nlp.io import write_json_atomic

    settings = DEFAULT_LEGGED_SETTINGS if settings is None else settings
    controller = LeggedController() if controller is None else controller
    thresholds = LeggedThresholds() if thresholds is None else thresholds
    problem = loaded.problem
    designs = {}
    simulations = {}
    warnings = list(loaded.warnings)
    for label in ("initial", "optimised"):
        design = loaded.designs[label]
        plan = legged_plan_from_result(loaded, label)
        try:
            simulation = simulate_legged_plan(
                design, loaded.rule.joint_inertias(design), loaded.rule.base_body_inertia(design),
                problem.gravity, plan, settings, controller, thresholds, foot_radius=foot_radius, duration=duration,
            )
        except InputShapeError as error:
            raise CodesignError(f"{loaded.solution_file}: {label} design: {error}") from None
        simulations[label] = simulation
        reported = loaded.record.get("effort_initial" if label == "initial" else "effort_final")
        lengths = loaded.record.get("leg_lengths_initial_m" if label == "initial" else "leg_lengths_m")
        designs[label] = _design_entry(simulation, reported, lengths, thresholds)
        height = designs[label]["initial_foot_height_max_m"]
        if height is None or height > _INITIAL_FOOT_TOLERANCE:
            warnings.append(
                f"{label} design: a foot starts {height} m off its planned height z = 0 (contact spheres "
                f"touch the floor at z = -{foot_radius} m when the foot point is at z = 0)"
            )
    thesis = THESIS_TABLE_4_2
    comparison = {
        "planned_effort_change": _relative(designs["optimised"]["planned_effort"], designs["initial"]["planned_effort"]),
        "simulated_effort_change": _relative(
            designs["optimised"]["simulated_effort"], designs["initial"]["simulated_effort"]
        ),
        "thesis_table_4_2": {
            **thesis,
            "effort_matlab_change": _relative(thesis["effort_matlab"]["optimised"], thesis["effort_matlab"]["initial"]),
            "effort_mujoco_change": _relative(thesis["effort_mujoco"]["optimised"], thesis["effort_mujoco"]["initial"]),
        },
    }
    report = {
        "kind": "legged",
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
            "friction": settings.friction,
            "condim": settings.condim,
            "cone": settings.cone,
            "contact_solref": list(settings.contact_solref),
            "contact_solimp": list(settings.contact_solimp),
            "foot_radius_m": float(foot_radius),
            "floor_z_m": -float(foot_radius),
            "base": "floating",
            "torque_input": "data.qfrc_applied on the joint dofs (kd as implicit joint damping), held over each step",
            "start": "planned state at t = 0 (trunk pose/twist from the gait, joints q(0), dq(0))",
        },
        "controller": controller.as_dict(),
        "thresholds": thresholds.as_dict(),
        "designs": designs,
        "comparison": comparison,
        "render": {"requested": False, "files": [], "skipped": None},
        "warnings": warnings,
        "passed": all(d["passed"] for d in designs.values()),
    }
    write_json_atomic(loaded.directory / "verify.json", report)
    return report
