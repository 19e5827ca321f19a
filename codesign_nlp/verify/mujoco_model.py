"""MuJoCo models of designs, built with the mjSpec API (no XML strings).

:func:`build_mujoco_spec` turns a :class:`~codesign_nlp.model.design.Design` and
its inertias into an ``mujoco.MjSpec`` that has the same rigid-body dynamics
as :meth:`Design.to_model` (mass matrix and bias forces equal to rounding):

* one body per joint frame, posed ``T_parent^-1 T_child`` in its parent body
  (parent = nearest joint ancestor, or the base), a hinge about the body's
  local z axis at its origin, no damping, armature, stiffness, friction loss
  or limits;
* the explicit inertia of each body (mass, centre of mass, full rotational
  inertia about the centre of mass, in the joint frame); inertias are never
  inferred from geoms (``compiler.inertiafromgeom = false``), so every geom is
  massless;
* the base: a static body at the world origin (fixed base) or a body with a
  free joint (floating base), never re-aligned with its inertial frame;
* a site per end-effector, named as the end-effector;
* for a floating base, a contact sphere of radius ``foot_radius`` centred on
  each end-effector (``"<end-effector>_contact"``), and optionally a floor
  plane ``z = 0`` in the world (``"floor"``); feet touch the floor only (not
  each other); thin capsules between frames are for viewing only (no contact).

MuJoCo refuses moving bodies whose mass or principal inertia is below
``mjMINVAL = 1e-15`` and inertias that fail ``A + B >= C`` (which exact flat
plates do after rounding). Such bodies are padded: the mass is raised to
``MujocoSettings.min_body_mass`` (at the centre of mass) and an isotropic
``delta * I3`` is added to the rotational inertia about the centre of mass,
just enough for ``min(eig) >= min_body_inertia`` and ``A + B - C >=
max(min_body_inertia, 1e-10 C)`` (C: largest principal inertia). Physical inertias of real links are never touched; with
the defaults (1e-12 kg, 1e-12 kg m^2) a padded body changes any mass-matrix
entry by at most ``1e-12 (1 + r^2)`` (r: distance in m from the body to the
joint axes it hangs on), i.e. < 1e-11 for metre-sized robots; an exactly flat
body (A + B = C) gets at most a relative 1e-10 of its own inertia. An inertia that
clearly violates the triangle inequality is not physical and raises
:class:`DesignError`.

State layout (same joint order as the Pinocchio model of the design):

* fixed base: ``qpos = q``, ``qvel = v`` (joint angles [rad], rates [rad/s]).
* floating base: MuJoCo's free joint has ``qpos = (p, quat_wxyz, q_joints)``
  and ``qvel = (v_world, w_body, dq_joints)`` where ``v_world`` is the
  velocity of the base origin in the world frame and ``w_body`` the angular
  velocity in the base frame; Pinocchio's free-flyer has ``q = (p,
  quat_xyzw, q_joints)`` and ``v = (R^T v_world, w_body, dq_joints)`` (body
  twist, linear part first). :func:`pinocchio_to_mujoco_state` and
  :func:`mujoco_to_pinocchio_state` convert states;
  :func:`mujoco_to_pinocchio_velocity_map` gives the matrix ``S`` with
  ``v_pin = S qvel`` so that ``M_mj = S^T M_pin S`` and generalised forces map
  as ``qfrc_mj = S^T tau_pin``; :func:`mujoco_to_pinocchio_acceleration`
  includes the ``dS/dt`` term (``a_lin = R^T qacc_lin - w x v_body``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping, Sequence

import mujoco
import numpy as np
import pinocchio as pin

from codesign_nlp.model.design import Design
from codesign_nlp.exceptions import DesignError, InputShapeError

__all__ = [
    "INTEGRATORS",
    "MujocoSettings",
    "build_mujoco_model",
    "build_mujoco_spec",
    "compile_spec",
    "mujoco_inertial",
    "mujoco_joint_names",
    "mujoco_to_pinocchio_acceleration",
    "mujoco_to_pinocchio_state",
    "mujoco_to_pinocchio_velocity_map",
    "pinocchio_to_mujoco_acceleration",
    "pinocchio_to_mujoco_force",
    "pinocchio_to_mujoco_state",
    "relative_placement",
]

INTEGRATORS = {
    "Euler": mujoco.mjtIntegrator.mjINT_EULER,
    "RK4": mujoco.mjtIntegrator.mjINT_RK4,
    "implicit": mujoco.mjtIntegrator.mjINT_IMPLICIT,
    "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
}
_CONES = {
    "pyramidal": mujoco.mjtCone.mjCONE_PYRAMIDAL,
    "elliptic": mujoco.mjtCone.mjCONE_ELLIPTIC,
}
_NON_PHYSICAL_TOLERANCE = 1e-9  # relative violation of A + B >= C that is more than rounding
_TRIANGLE_MARGIN = 1e-10  # relative slack A + B - C kept, so MuJoCo's own rounding cannot break it
_FOOT_CONTYPE = 1  # feet collide with the floor (conaffinity 1) and nothing else
_FLOOR_CONAFFINITY = 1
_VISUAL_GROUP = 2
_MIN_VISUAL_LENGTH = 1e-6  # [m] shorter links get no viewing capsule


@dataclass(frozen=True)
class MujocoSettings:
    """Simulation settings of a MuJoCo model of a design.

    Attributes:
        timestep: Integration step [s].
        integrator: ``"RK4"`` (default; accurate for smooth, undamped
            dynamics), ``"implicitfast"`` (robust with stiff contacts),
            ``"implicit"`` or ``"Euler"``.
        friction: Sliding friction coefficient mu of foot and floor contacts
            (MuJoCo uses the larger of the two geoms').
        torsional_friction: Torsional friction coefficient [m] (used when
            ``condim >= 4``).
        rolling_friction: Rolling friction coefficient [m] (``condim = 6``).
        condim: Contact dimensionality: 1 (frictionless), 3 (sliding), 4, 6.
        cone: Friction cone, ``"pyramidal"`` or ``"elliptic"``.
        contact_solref: ``(timeconst [s], dampratio)`` of contacts, MuJoCo's
            ``solref``; the time constant should be at least 2 timesteps.
        contact_solimp: ``(dmin, dmax, width [m], midpoint, power)``, MuJoCo's
            ``solimp``.
        min_body_mass: Smallest mass [kg] of a moving body; lighter bodies
            are padded (see module docstring).
        min_body_inertia: Smallest principal inertia [kg m^2] (and triangle
            inequality slack) of a moving body.
        visual_radius: Radius [m] of the massless, non-colliding capsules
            drawn between frames (0: none).
    """

    timestep: float = 1e-3
    integrator: str = "RK4"
    friction: float = 1.0
    torsional_friction: float = 0.005
    rolling_friction: float = 1e-4
    condim: int = 3
    cone: str = "pyramidal"
    contact_solref: tuple[float, float] = (0.02, 1.0)
    contact_solimp: tuple[float, float, float, float, float] = (0.9, 0.95, 0.001, 0.5, 2.0)
    min_body_mass: float = 1e-12
    min_body_inertia: float = 1e-12
    visual_radius: float = 0.01

    def __post_init__(self):
        if not (np.isfinite(self.timestep) and self.timestep > 0.0):
            raise InputShapeError(f"MujocoSettings.timestep must be a positive number of seconds, got {self.timestep}")
        if self.integrator not in INTEGRATORS:
            raise InputShapeError(f"MujocoSettings.integrator must be one of {sorted(INTEGRATORS)}, got '{self.integrator}'")
        if self.cone not in _CONES:
            raise InputShapeError(f"MujocoSettings.cone must be one of {sorted(_CONES)}, got '{self.cone}'")
        if self.condim not in (1, 3, 4, 6):
            raise InputShapeError(f"MujocoSettings.condim must be 1, 3, 4 or 6, got {self.condim}")
        for name in ("friction", "torsional_friction", "rolling_friction", "min_body_mass", "min_body_inertia", "visual_radius"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value >= 0.0):
                raise InputShapeError(f"MujocoSettings.{name} must be a finite number >= 0, got {value}")
        if len(self.contact_solref) != 2 or len(self.contact_solimp) != 5:
            raise InputShapeError(
                "MujocoSettings.contact_solref needs 2 numbers and contact_solimp 5, "
                f"got {len(self.contact_solref)} and {len(self.contact_solimp)}"
            )


# --------------------------------------------------------------- geometry
def _quat_wxyz(R: np.ndarray) -> np.ndarray:
    """Unit quaternion (w, x, y, z) of a rotation matrix."""
    x, y, z, w = pin.Quaternion(np.asarray(R, dtype=float)).normalized().coeffs()
    return np.array([w, x, y, z])


def relative_placement(design: Design, name: str) -> np.ndarray:
    """(4, 4) pose of a frame in its parent body (nearest joint or the base),
    ``T_parent^-1 T_frame``, as in :meth:`Design.to_model`."""
    parent = design.parent_joint(name)
    T_parent = design.placement(design.base_name if parent is None else parent)
    return np.linalg.solve(T_parent, design.placement(name))


def _body_name(design: Design, joint_or_none: str | None) -> str:
    return design.base_name if joint_or_none is None else joint_or_none


# ---------------------------------------------------------------- inertia
def mujoco_inertial(
    inertia: pin.Inertia,
    *,
    min_mass: float,
    min_inertia: float,
    label: str,
) -> tuple[float, np.ndarray, np.ndarray]:
    """MuJoCo inertial parameters of a Pinocchio inertia, padded if needed.

    Args:
        inertia: Spatial inertia in the body frame.
        min_mass: Smallest accepted mass [kg].
        min_inertia: Smallest accepted principal inertia and triangle slack
            ``A + B - C`` [kg m^2].
        label: Body name for error messages.

    Returns:
        ``(mass [kg], com (3,) [m], fullinertia (6,) [kg m^2])`` with
        fullinertia = ``(Ixx, Iyy, Izz, Ixy, Ixz, Iyz)`` about the centre of
        mass, in the body frame.

    Raises:
        DesignError: NaN values, a negative mass or principal inertia, or an
            inertia violating the triangle inequality by more than rounding.
    """
    mass = float(inertia.mass)
    com = np.array(inertia.lever, dtype=float)
    I_com = np.array(inertia.inertia, dtype=float)
    if not (np.isfinite(mass) and np.all(np.isfinite(com)) and np.all(np.isfinite(I_com))):
        raise DesignError(f"body '{label}': inertia holds NaN or inf")
    I_com = 0.5 * (I_com + I_com.T)
    moments = np.linalg.eigvalsh(I_com)  # ascending
    scale = max(float(moments[-1]), min_inertia, np.finfo(float).tiny)
    if mass < 0.0 or moments[0] < -_NON_PHYSICAL_TOLERANCE * scale:
        raise DesignError(f"body '{label}': negative mass ({mass:g} kg) or principal inertia ({moments[0]:g} kg m^2)")
    slack = moments[0] + moments[1] - moments[2]
    if slack < -_NON_PHYSICAL_TOLERANCE * scale:
        raise DesignError(
            f"body '{label}': principal inertias {moments.tolist()} kg m^2 violate A + B >= C "
            "(not a physical rigid body)"
        )
    required_slack = max(min_inertia, _TRIANGLE_MARGIN * float(moments[-1]))
    delta = max(0.0, min_inertia - moments[0], required_slack - slack)
    I_com = I_com + delta * np.eye(3)
    mass = max(mass, min_mass)
    full = np.array([I_com[0, 0], I_com[1, 1], I_com[2, 2], I_com[0, 1], I_com[0, 2], I_com[1, 2]])
    return mass, com, full


def _set_inertial(body: mujoco.MjsBody, inertia: pin.Inertia, settings: MujocoSettings, label: str) -> None:
    mass, com, full = mujoco_inertial(
        inertia, min_mass=settings.min_body_mass, min_inertia=settings.min_body_inertia, label=label
    )
    body.explicitinertial = True
    body.mass = mass
    body.ipos = com
    body.fullinertia = full


# ------------------------------------------------------------------ spec
def _configure(spec: mujoco.MjSpec, name: str, gravity: Sequence[float], settings: MujocoSettings) -> None:
    spec.modelname = name
    compiler = spec.compiler
    compiler.inertiafromgeom = mujoco.mjtInertiaFromGeom.mjINERTIAFROMGEOM_FALSE
    compiler.degree = False
    compiler.alignfree = False
    compiler.balanceinertia = False
    compiler.boundmass = 0.0
    compiler.boundinertia = 0.0
    compiler.fusestatic = False
    # Save the spec as written, every number exact (the default writes the
    # compiled model with 6 significant digits).
    compiler.savecompiled = False
    compiler.savecanonical = False
    option = spec.option
    option.timestep = settings.timestep
    option.integrator = INTEGRATORS[settings.integrator]
    option.cone = _CONES[settings.cone]
    option.gravity = np.asarray(gravity, dtype=float)


def _add_hinge(body: mujoco.MjsBody, name: str, armature: float = 0.0) -> None:
    """Undamped, unlimited hinge about the body's z axis at its origin, with a rotor inertia ``armature``
    [kg m^2] (the reflected ``N^2 J_m`` of a geared motor, :mod:`codesign_nlp.model.actuators`)."""
    joint = body.add_joint(
        name=name,
        type=mujoco.mjtJoint.mjJNT_HINGE,
        pos=[0.0, 0.0, 0.0],
        axis=[0.0, 0.0, 1.0],
        ref=0.0,
        limited=mujoco.mjtLimited.mjLIMITED_FALSE,
        armature=float(armature),
        frictionloss=0.0,
    )
    joint.damping = np.zeros_like(joint.damping)  # polynomial coefficients in MuJoCo 4
    joint.stiffness = np.zeros_like(joint.stiffness)


def _add_visual_capsule(body: mujoco.MjsBody, start: np.ndarray, end: np.ndarray, radius: float) -> None:
    if radius <= 0.0 or np.linalg.norm(end - start) < _MIN_VISUAL_LENGTH:
        return
    body.add_geom(
        type=mujoco.mjtGeom.mjGEOM_CAPSULE,
        fromto=np.concatenate([start, end]),
        size=[radius, 0.0, 0.0],
        contype=0,
        conaffinity=0,
        group=_VISUAL_GROUP,
        density=0.0,
        rgba=[0.5, 0.5, 0.6, 1.0],
    )


def _add_foot(body: mujoco.MjsBody, name: str, position: np.ndarray, radius: float, settings: MujocoSettings) -> None:
    body.add_geom(
        name=f"{name}_contact",
        type=mujoco.mjtGeom.mjGEOM_SPHERE,
        pos=position,
        size=[radius, 0.0, 0.0],
        contype=_FOOT_CONTYPE,
        conaffinity=0,
        condim=settings.condim,
        friction=[settings.friction, settings.torsional_friction, settings.rolling_friction],
        solref=list(settings.contact_solref),
        solimp=list(settings.contact_solimp),
        density=0.0,
        rgba=[0.2, 0.2, 0.2, 1.0],
    )


def _add_floor(spec: mujoco.MjSpec, settings: MujocoSettings) -> None:
    spec.worldbody.add_geom(
        name="floor",
        type=mujoco.mjtGeom.mjGEOM_PLANE,
        size=[0.0, 0.0, 0.05],  # infinite plane, 5 cm grid
        contype=0,
        conaffinity=_FLOOR_CONAFFINITY,
        condim=settings.condim,
        friction=[settings.friction, settings.torsional_friction, settings.rolling_friction],
        solref=list(settings.contact_solref),
        solimp=list(settings.contact_solimp),
        rgba=[0.8, 0.8, 0.8, 1.0],
    )


def _check_inertia_names(design: Design, joint_inertias: Mapping[str, pin.Inertia]) -> None:
    unknown = set(joint_inertias) - set(design.joint_names)
    if unknown:
        raise DesignError(f"inertias given for frames that are not joints: {sorted(unknown)}")


def build_mujoco_spec(
    design: Design,
    joint_inertias: Mapping[str, pin.Inertia] | None = None,
    *,
    floating_base: bool = False,
    base_inertia: pin.Inertia | None = None,
    gravity: Sequence[float] = (0.0, 0.0, -9.81),
    settings: MujocoSettings | None = None,
    foot_radius: float = 0.02,
    floor: bool = False,
    name: str = "codesign_design",
    armature: Mapping[str, float] | None = None,
) -> mujoco.MjSpec:
    """MuJoCo spec of a design (same dynamics as :meth:`Design.to_model`).

    Args:
        design: The design; its base frame is the world frame (fixed base) or
            the free body's frame, which starts at the world origin.
        joint_inertias: joint name -> inertia of the body the joint moves, in
            that joint's frame (missing joints get zero inertia, padded to
            ``settings.min_body_mass``/``min_body_inertia``).
        floating_base: Give the base a free joint.
        base_inertia: Inertia of the floating base in the base frame (ignored
            for a fixed base, as by Pinocchio).
        gravity: Gravity vector in the world [m/s^2].
        settings: Timestep, integrator, contact parameters (default
            :class:`MujocoSettings()`).
        foot_radius: Radius [m] of the contact sphere centred on each
            end-effector of a floating-base design (0: no spheres).
        floor: Add the plane ``z = 0`` (world frame) as ground.
        name: Model name.
        armature: joint name -> rotor inertia reflected through its gear,
            ``N^2 J_m`` [kg m^2] (missing joints: 0).

    Returns:
        An uncompiled spec; ``spec.compile()`` gives the model and
        ``spec.to_xml()`` an MJCF string with every number exact.

    Raises:
        DesignError: inertias for unknown joints, non-physical inertias.
        InputShapeError: a gravity vector that is not 3 finite numbers, a
            negative foot radius.
    """
    settings = MujocoSettings() if settings is None else settings
    joint_inertias = dict(joint_inertias or {})
    _check_inertia_names(design, joint_inertias)
    gravity = np.asarray(gravity, dtype=float)
    if gravity.shape != (3,) or not np.all(np.isfinite(gravity)):
        raise InputShapeError(f"gravity must be 3 finite numbers [m/s^2], got {gravity.tolist()}")
    if not (np.isfinite(foot_radius) and foot_radius >= 0.0):
        raise InputShapeError(f"foot_radius must be a finite number >= 0 [m], got {foot_radius}")
    spec = mujoco.MjSpec()
    _configure(spec, name, gravity, settings)
    base = spec.worldbody.add_body(name=design.base_name)
    if floating_base:
        base.add_freejoint(name=design.base_name, align=mujoco.mjtAlignFree.mjALIGNFREE_FALSE)
        _set_inertial(base, base_inertia if base_inertia is not None else pin.Inertia.Zero(), settings, design.base_name)
    bodies = {design.base_name: base}
    for joint in design.joint_names:
        T = relative_placement(design, joint)
        parent = bodies[_body_name(design, design.parent_joint(joint))]
        body = parent.add_body(name=joint, pos=T[:3, 3], quat=_quat_wxyz(T[:3, :3]))
        _add_hinge(body, joint, (armature or {}).get(joint, 0.0))
        _set_inertial(body, joint_inertias.get(joint, pin.Inertia.Zero()), settings, joint)
        _add_visual_capsule(parent, np.zeros(3), T[:3, 3], settings.visual_radius)
        bodies[joint] = body
    for ee in design.end_effector_names:
        T = relative_placement(design, ee)
        parent = bodies[_body_name(design, design.parent_joint(ee))]
        parent.add_site(name=ee, pos=T[:3, 3], quat=_quat_wxyz(T[:3, :3]))
        _add_visual_capsule(parent, np.zeros(3), T[:3, 3], settings.visual_radius)
        if floating_base and foot_radius > 0.0:
            _add_foot(parent, ee, T[:3, 3], foot_radius, settings)
    if floor:
        _add_floor(spec, settings)
    return spec


def mujoco_joint_names(model: mujoco.MjModel) -> tuple[str, ...]:
    """Joint names of a MuJoCo model in qpos/qvel order."""
    return tuple(model.joint(i).name for i in range(model.njnt))


def build_mujoco_model(
    design: Design, joint_inertias: Mapping[str, pin.Inertia] | None = None, **spec_options: Any
) -> mujoco.MjModel:
    """Compiled MuJoCo model of a design.

    Args:
        design: The design.
        joint_inertias: joint name -> inertia in that joint's frame.
        **spec_options: Keyword arguments of :func:`build_mujoco_spec`
            (``floating_base``, ``base_inertia``, ``gravity``, ``settings``,
            ``foot_radius``, ``floor``, ``name``).

    Returns:
        The model; its joints are (the free joint, named as the base, then)
        the design's joints in :attr:`Design.joint_names` order, i.e. the
        Pinocchio model's order (see the module docstring for the state
        layout).

    Raises:
        DesignError: as :func:`build_mujoco_spec`, or when MuJoCo rejects the
            model (the message is MuJoCo's).
    """
    spec = build_mujoco_spec(design, joint_inertias, **spec_options)
    return compile_spec(spec, design, floating_base=bool(spec_options.get("floating_base", False)))


def compile_spec(spec: mujoco.MjSpec, design: Design, *, floating_base: bool) -> mujoco.MjModel:
    """Compile a spec from :func:`build_mujoco_spec` and check its joint order.

    Raises:
        DesignError: MuJoCo rejects the spec, or orders joints unlike the
            design (which would break the state conversions).
    """
    try:
        model = spec.compile()
    except ValueError as error:
        raise DesignError(f"MuJoCo rejected the model of the design: {error}") from error
    expected = ((design.base_name,) if floating_base else ()) + design.joint_names
    if mujoco_joint_names(model) != expected:
        raise DesignError(f"MuJoCo joint order {mujoco_joint_names(model)} differs from the design's {expected}")
    return model


# --------------------------------------------------------- state conversion
def _split_state(q: np.ndarray, v: np.ndarray, what: str) -> bool:
    """True if ``(q, v)`` is a floating-base state (nq = nv + 1)."""
    if q.ndim != 1 or v.ndim != 1:
        raise InputShapeError(f"{what}: q and v must be 1-D, got shapes {q.shape} and {v.shape}")
    if not (np.all(np.isfinite(q)) and np.all(np.isfinite(v))):
        raise InputShapeError(f"{what}: state holds NaN or inf")
    if q.size == v.size:
        return False
    if q.size == v.size + 1 and v.size >= 6:
        return True
    raise InputShapeError(
        f"{what}: sizes nq={q.size}, nv={v.size} fit neither a fixed base (nq = nv) "
        "nor a free base (nq = nv + 1, nv >= 6)"
    )


def _rotation_xyzw(quat_xyzw: np.ndarray) -> np.ndarray:
    x, y, z, w = quat_xyzw
    return pin.Quaternion(w, x, y, z).normalized().matrix()


def pinocchio_to_mujoco_state(q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Convert a Pinocchio state of a design to MuJoCo's ``(qpos, qvel)``.

    Args:
        q: (nq,) Pinocchio configuration; with a free-flyer ``(p [m],
            quat (x, y, z, w), joint angles [rad])``.
        v: (nv,) Pinocchio velocity; with a free-flyer ``(v_body [m/s],
            w_body [rad/s], joint rates [rad/s])``, body twist of the base.

    Returns:
        ``(qpos, qvel)``: with a free joint ``qpos = (p, quat (w, x, y, z),
        angles)`` and ``qvel = (R v_body, w_body, rates)`` (linear velocity
        in the world frame); otherwise copies of ``q`` and ``v``.
    """
    q = np.asarray(q, dtype=float)
    v = np.asarray(v, dtype=float)
    qpos, qvel = q.copy(), v.copy()
    if _split_state(q, v, "pinocchio_to_mujoco_state"):
        qpos[3:7] = np.r_[q[6], q[3:6]]
        qvel[0:3] = _rotation_xyzw(q[3:7]) @ v[0:3]
    return qpos, qvel


def mujoco_to_pinocchio_state(qpos: np.ndarray, qvel: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Convert MuJoCo's ``(qpos, qvel)`` to a Pinocchio ``(q, v)``.

    Inverse of :func:`pinocchio_to_mujoco_state` (the quaternion is
    normalised).
    """
    qpos = np.asarray(qpos, dtype=float)
    qvel = np.asarray(qvel, dtype=float)
    q, v = qpos.copy(), qvel.copy()
    if _split_state(qpos, qvel, "mujoco_to_pinocchio_state"):
        w, x, y, z = qpos[3:7] / np.linalg.norm(qpos[3:7])
        q[3:7] = [x, y, z, w]
        v[0:3] = _rotation_xyzw(q[3:7]).T @ qvel[0:3]
    return q, v


def mujoco_to_pinocchio_velocity_map(q: np.ndarray, nv: int) -> np.ndarray:
    """Matrix S with ``v_pin = S qvel`` at configuration ``q``.

    Args:
        q: (nq,) Pinocchio configuration.
        nv: Number of velocity coordinates.

    Returns:
        (nv, nv) ``blockdiag(R^T, I)`` for a free base (R: base orientation),
        identity otherwise. Then ``M_mujoco = S^T M_pin S`` and generalised
        forces convert as ``qfrc_mujoco = S^T tau_pin``.
    """
    q = np.asarray(q, dtype=float)
    S = np.eye(nv)
    if _split_state(q, np.zeros(nv), "mujoco_to_pinocchio_velocity_map"):
        S[0:3, 0:3] = _rotation_xyzw(q[3:7]).T
    return S


def pinocchio_to_mujoco_force(q: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """Generalised force ``S^T tau``: free-base force in the world frame.

    Args:
        q: (nq,) Pinocchio configuration.
        tau: (nv,) Pinocchio generalised force (free-flyer part: body-frame
            force [N] and moment [N m]; joint torques [N m]).

    Returns:
        (nv,) the same force in MuJoCo's coordinates (``qfrc_*``): linear part
        ``R f_body`` in the world frame, moment in the body frame.
    """
    tau = np.asarray(tau, dtype=float)
    return mujoco_to_pinocchio_velocity_map(q, tau.size).T @ tau


def mujoco_to_pinocchio_acceleration(q: np.ndarray, v: np.ndarray, qacc: np.ndarray) -> np.ndarray:
    """Pinocchio acceleration ``dv/dt`` from MuJoCo's ``qacc``.

    Args:
        q: (nq,) Pinocchio configuration.
        v: (nv,) Pinocchio velocity.
        qacc: (nv,) MuJoCo acceleration (free joint: world-frame linear
            acceleration of the base origin, body-frame angular acceleration).

    Returns:
        (nv,) ``a = S qacc + dS/dt qvel``: for a free base ``a_lin = R^T
        qacc_lin - w_body x v_body``; the rest unchanged.
    """
    q = np.asarray(q, dtype=float)
    v = np.asarray(v, dtype=float)
    a = np.asarray(qacc, dtype=float).copy()
    if _split_state(q, v, "mujoco_to_pinocchio_acceleration"):
        a[0:3] = _rotation_xyzw(q[3:7]).T @ a[0:3] - np.cross(v[3:6], v[0:3])
    return a


def pinocchio_to_mujoco_acceleration(q: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
    """MuJoCo ``qacc`` from a Pinocchio acceleration; inverse of
    :func:`mujoco_to_pinocchio_acceleration` (``qacc_lin = R (a_lin + w x v)``)."""
    q = np.asarray(q, dtype=float)
    v = np.asarray(v, dtype=float)
    qacc = np.asarray(a, dtype=float).copy()
    if _split_state(q, v, "pinocchio_to_mujoco_acceleration"):
        qacc[0:3] = _rotation_xyzw(q[3:7]) @ (qacc[0:3] + np.cross(v[3:6], v[0:3]))
    return qacc
