"""MuJoCo models of designs have Pinocchio's dynamics (mass matrix, bias forces)."""

from __future__ import annotations

import example_robot_data
import mujoco
import numpy as np
import pinocchio as pin
import pytest

from codesign_nlp.model.design import Design, Frame, design_from_pinocchio_model
from codesign_nlp.exceptions import DesignError, InputShapeError
from codesign_nlp.verify.mujoco_model import (
    MujocoSettings,
    build_mujoco_model,
    build_mujoco_spec,
    mujoco_inertial,
    mujoco_joint_names,
    mujoco_to_pinocchio_acceleration,
    mujoco_to_pinocchio_state,
    mujoco_to_pinocchio_velocity_map,
    pinocchio_to_mujoco_acceleration,
    pinocchio_to_mujoco_force,
    pinocchio_to_mujoco_state,
)

RTOL = 1e-8
LAIKAGO_FEET = ["FL_foot", "FR_foot", "RL_foot", "RR_foot"]


# ------------------------------------------------------------------ helpers
def random_rotation(rng: np.random.Generator) -> np.ndarray:
    return pin.exp3(rng.normal(size=3) * 2.0)


def random_pose(rng: np.random.Generator, scale: float = 0.3) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = random_rotation(rng)
    T[:3, 3] = rng.uniform(-scale, scale, 3)
    return T


def random_physical_inertia(rng: np.random.Generator) -> pin.Inertia:
    """A solid box of random size, mass and pose (satisfies A + B >= C)."""
    mass = rng.uniform(0.2, 3.0)
    a, b, c = rng.uniform(0.02, 0.3, 3)
    principal = mass / 12.0 * np.diag([b * b + c * c, a * a + c * c, a * a + b * b])
    R = random_rotation(rng)
    return pin.Inertia(mass, rng.uniform(-0.15, 0.15, 3), R @ principal @ R.T)


def random_design(rng: np.random.Generator, n_joints: int, branching: bool = False) -> Design:
    """Random chain (or tree) of joints with random axes and offsets, one
    end-effector on the last joint (and on the base)."""
    frames = [Frame("base", "base", None, np.eye(4))]
    placements = {"base": np.eye(4)}
    joints: list[str] = []
    for i in range(n_joints):
        parent = "base" if not joints else (str(rng.choice(["base"] + joints)) if branching else joints[-1])
        name = f"j{i}"
        placements[name] = placements[parent] @ random_pose(rng)
        frames.append(Frame(name, "joint", parent, placements[name]))
        joints.append(name)
    frames.append(Frame("tip", "end_effector", joints[-1], placements[joints[-1]] @ random_pose(rng)))
    frames.append(Frame("base_marker", "end_effector", "base", random_pose(rng)))
    return Design(frames)


def random_inertias(rng: np.random.Generator, design: Design) -> dict[str, pin.Inertia]:
    return {name: random_physical_inertia(rng) for name in design.joint_names}


def random_state(rng: np.random.Generator, model: pin.Model) -> tuple[np.ndarray, np.ndarray]:
    """Random Pinocchio (q, v); a free-flyer gets a random unit quaternion."""
    n_joints = model.nv - (6 if model.nq == model.nv + 1 else 0)
    joints = rng.uniform(-np.pi, np.pi, n_joints)
    if model.nq == model.nv + 1:
        quat = rng.normal(size=4)
        q = np.r_[rng.uniform(-1.0, 1.0, 3), quat / np.linalg.norm(quat), joints]
    else:
        q = joints
    return q, rng.normal(size=model.nv) * 2.0


def mujoco_dynamics(model: mujoco.MjModel, qpos: np.ndarray, qvel: np.ndarray):
    """(M, qfrc_bias, qacc with no applied force) of a MuJoCo model."""
    data = mujoco.MjData(model)
    data.qpos[:] = qpos
    data.qvel[:] = qvel
    mujoco.mj_forward(model, data)
    M = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, M)
    return M, data.qfrc_bias.copy(), data.qacc.copy()


def pinocchio_in_mujoco_coordinates(model: pin.Model, q: np.ndarray, v: np.ndarray):
    """(M, bias) of a Pinocchio model expressed in MuJoCo's velocity coordinates."""
    data = model.createData()
    M = pin.crba(model, data, q)
    M = np.triu(M) + np.triu(M, 1).T
    S = mujoco_to_pinocchio_velocity_map(q, model.nv)
    a_at_zero_qacc = mujoco_to_pinocchio_acceleration(q, v, np.zeros(model.nv))
    bias = pinocchio_to_mujoco_force(q, pin.rnea(model, data, q, v, a_at_zero_qacc))
    return S.T @ M @ S, bias


def assert_close(actual: np.ndarray, expected: np.ndarray, rtol: float = RTOL) -> None:
    np.testing.assert_allclose(actual, expected, rtol=rtol, atol=rtol * max(1.0, np.abs(expected).max()))


def assert_same_dynamics(design, inertias, rng, *, floating_base=False, base_inertia=None, n_states=5, rtol=RTOL):
    model = build_mujoco_model(design, inertias, floating_base=floating_base, base_inertia=base_inertia)
    reference = design.to_model(inertias, floating_base=floating_base, base_inertia=base_inertia)
    assert (model.nq, model.nv) == (reference.nq, reference.nv)
    for _ in range(n_states):
        q, v = random_state(rng, reference)
        qpos, qvel = pinocchio_to_mujoco_state(q, v)
        M, bias, _ = mujoco_dynamics(model, qpos, qvel)
        M_ref, bias_ref = pinocchio_in_mujoco_coordinates(reference, q, v)
        assert_close(M, M_ref, rtol)
        assert_close(bias, bias_ref, rtol)


@pytest.fixture(scope="module")
def laikago():
    model = example_robot_data.load("laikago").model
    return design_from_pinocchio_model(model, LAIKAGO_FEET)


@pytest.fixture(scope="module")
def ur5():
    model = example_robot_data.load("ur5").model
    return design_from_pinocchio_model(model, ["tool0"])


# -------------------------------------------------------------------- tests
@pytest.mark.parametrize("seed", range(6))
def test_random_fixed_base_chain_matches_pinocchio(seed):
    """Random serial chains: MuJoCo M and qfrc_bias equal Pinocchio's crba and rnea."""
    rng = np.random.default_rng(seed)
    design = random_design(rng, n_joints=seed + 1)
    assert_same_dynamics(design, random_inertias(rng, design), rng)


@pytest.mark.parametrize("seed", range(3))
def test_random_tree_matches_pinocchio_fixed_and_floating(seed):
    """Random branching trees, fixed and free base, keep the design's joint order and dynamics."""
    rng = np.random.default_rng(100 + seed)
    design = random_design(rng, n_joints=6, branching=True)
    inertias = random_inertias(rng, design)
    assert mujoco_joint_names(build_mujoco_model(design, inertias)) == design.joint_names
    assert_same_dynamics(design, inertias, rng)
    assert_same_dynamics(design, inertias, rng, floating_base=True, base_inertia=random_physical_inertia(rng))


def test_nonzero_gravity_direction_is_used():
    """A tilted gravity vector gives the same bias forces as Pinocchio with that gravity."""
    rng = np.random.default_rng(7)
    design = random_design(rng, n_joints=3)
    inertias = random_inertias(rng, design)
    gravity = np.array([1.0, -2.0, -9.0])
    model = build_mujoco_model(design, inertias, gravity=gravity)
    reference = design.to_model(inertias)
    reference.gravity = pin.Motion(gravity, np.zeros(3))
    q, v = random_state(rng, reference)
    _, bias, _ = mujoco_dynamics(model, q, v)
    assert_close(bias, pin.nonLinearEffects(reference, reference.createData(), q, v))


def test_ur5_matches_pinocchio(ur5):
    """The UR5 design: MuJoCo M and bias equal the Pinocchio model of the design and of the robot."""
    design, inertias, _ = ur5
    rng = np.random.default_rng(1)
    assert_same_dynamics(design, inertias, rng)
    robot = example_robot_data.load("ur5").model
    model = build_mujoco_model(design, inertias)
    q, v = random_state(rng, robot)
    M, bias, _ = mujoco_dynamics(model, q, v)
    M_ref, bias_ref = pinocchio_in_mujoco_coordinates(robot, q, v)
    assert_close(M, M_ref)
    assert_close(bias, bias_ref)


def test_laikago_floating_base_matches_pinocchio(laikago):
    """Floating laikago: M and bias agree once Pinocchio is mapped to MuJoCo's free-joint coordinates."""
    design, inertias, base_inertia = laikago
    rng = np.random.default_rng(2)
    assert_same_dynamics(design, inertias, rng, floating_base=True, base_inertia=base_inertia, n_states=8)


def test_laikago_forward_dynamics_matches_aba(laikago):
    """Unforced qacc from mj_forward, mapped back, equals Pinocchio's aba (checks the dS/dt term)."""
    design, inertias, base_inertia = laikago
    model = build_mujoco_model(design, inertias, floating_base=True, base_inertia=base_inertia)
    reference = design.to_model(inertias, floating_base=True, base_inertia=base_inertia)
    rng = np.random.default_rng(3)
    for _ in range(4):
        q, v = random_state(rng, reference)
        qpos, qvel = pinocchio_to_mujoco_state(q, v)
        _, _, qacc = mujoco_dynamics(model, qpos, qvel)
        a_ref = pin.aba(reference, reference.createData(), q, v, np.zeros(reference.nv))
        assert_close(mujoco_to_pinocchio_acceleration(q, v, qacc), a_ref)
        assert_close(pinocchio_to_mujoco_acceleration(q, v, a_ref), qacc)


def test_free_joint_velocity_convention(laikago):
    """MuJoCo's free-joint qvel is (world linear, body angular): integration agrees with pin.integrate."""
    design, inertias, base_inertia = laikago
    model = build_mujoco_model(design, inertias, floating_base=True, base_inertia=base_inertia)
    reference = design.to_model(inertias, floating_base=True, base_inertia=base_inertia)
    rng = np.random.default_rng(4)
    q, v = random_state(rng, reference)
    qpos, qvel = pinocchio_to_mujoco_state(q, v)
    dt = 1e-6
    mujoco.mj_integratePos(model, qpos, qvel, dt)
    expected, _ = pinocchio_to_mujoco_state(pin.integrate(reference, q, v * dt), v)
    np.testing.assert_allclose(qpos, expected, atol=1e-12)


def test_state_conversion_round_trip():
    """pinocchio_to_mujoco_state and mujoco_to_pinocchio_state are inverse; fixed base is the identity."""
    rng = np.random.default_rng(5)
    quat = rng.normal(size=4)
    q = np.r_[1.0, 2.0, 3.0, quat / np.linalg.norm(quat), rng.normal(size=4)]
    v = rng.normal(size=10)
    qpos, qvel = pinocchio_to_mujoco_state(q, v)
    np.testing.assert_allclose(qpos[3:7], np.r_[q[6], q[3:6]])
    R = pin.Quaternion(q[6], *q[3:6]).matrix()
    np.testing.assert_allclose(qvel[:3], R @ v[:3])
    q_back, v_back = mujoco_to_pinocchio_state(qpos, qvel)
    np.testing.assert_allclose(q_back, q, atol=1e-15)
    np.testing.assert_allclose(v_back, v, atol=1e-15)
    q_fixed, v_fixed = rng.normal(size=3), rng.normal(size=3)
    for out, ref in zip(pinocchio_to_mujoco_state(q_fixed, v_fixed), (q_fixed, v_fixed)):
        np.testing.assert_array_equal(out, ref)
    with pytest.raises(InputShapeError):
        pinocchio_to_mujoco_state(np.zeros(5), np.zeros(3))


def test_model_contents(laikago):
    """Sites sit on the end-effectors; joints are undamped hinges; feet and floor are the only colliders."""
    design, inertias, base_inertia = laikago
    model = build_mujoco_model(design, inertias, floating_base=True, base_inertia=base_inertia, floor=True)
    reference = design.to_model(inertias, floating_base=True, base_inertia=base_inertia)
    assert mujoco_joint_names(model) == (design.base_name,) + design.joint_names
    assert np.all(model.dof_damping == 0.0) and np.all(model.dof_armature == 0.0)
    assert np.all(model.jnt_limited == 0) and np.all(model.dof_frictionloss == 0.0)
    assert np.all(model.jnt_type[1:] == mujoco.mjtJoint.mjJNT_HINGE)
    rng = np.random.default_rng(6)
    q, v = random_state(rng, reference)
    data = mujoco.MjData(model)
    data.qpos[:] = pinocchio_to_mujoco_state(q, v)[0]
    mujoco.mj_forward(model, data)
    pin_data = reference.createData()
    pin.framesForwardKinematics(reference, pin_data, q)
    for ee in design.end_effector_names:
        placement = pin_data.oMf[reference.getFrameId(ee)]
        np.testing.assert_allclose(data.site(ee).xpos, placement.translation, atol=1e-12)
        np.testing.assert_allclose(data.site(ee).xmat.reshape(3, 3), placement.rotation, atol=1e-12)
        np.testing.assert_allclose(data.geom(f"{ee}_contact").xpos, placement.translation, atol=1e-12)
    colliding = [model.geom(i).name for i in range(model.ngeom) if model.geom_contype[i] or model.geom_conaffinity[i]]
    assert sorted(colliding) == sorted([f"{ee}_contact" for ee in LAIKAGO_FEET] + ["floor"])
    total_mass = sum(i.mass for i in inertias.values()) + base_inertia.mass
    np.testing.assert_allclose(model.body_subtreemass[1], total_mass, rtol=1e-14)


def test_laikago_stands_on_floor(laikago):
    """Dropped 5 cm with weak joint PD, laikago comes to rest on its four foot spheres."""
    design, inertias, base_inertia = laikago
    settings = MujocoSettings(integrator="implicitfast")
    model = build_mujoco_model(
        design, inertias, floating_base=True, base_inertia=base_inertia, floor=True, settings=settings
    )
    assert model.opt.timestep == 1e-3 and model.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    radius = 0.02
    lowest_foot = min(data.site(ee).xpos[2] for ee in LAIKAGO_FEET)
    data.qpos[2] = 0.05 + radius - lowest_foot
    for _ in range(400):
        data.qfrc_applied[6:] = -50.0 * data.qpos[7:] - 0.5 * data.qvel[6:]  # hold the legs straight
        mujoco.mj_step(model, data)
    feet_heights = np.array([data.site(ee).xpos[2] for ee in LAIKAGO_FEET])
    assert data.ncon == 4
    assert np.all(np.abs(feet_heights - radius) < 0.005)  # sphere centres one radius up, soft contact
    assert np.abs(data.qvel).max() < 0.05


def test_massless_bodies_are_padded_with_tiny_error():
    """Joints without inertia get MuJoCo's minimum mass/inertia; M changes by < 1e-10."""
    rng = np.random.default_rng(8)
    design = random_design(rng, n_joints=4)
    inertias = random_inertias(rng, design)
    del inertias["j0"], inertias["j2"]  # massless intermediate links
    model = build_mujoco_model(design, inertias)
    reference = design.to_model(inertias)
    q, v = random_state(rng, reference)
    M, bias, _ = mujoco_dynamics(model, q, v)
    M_ref, bias_ref = pinocchio_in_mujoco_coordinates(reference, q, v)
    np.testing.assert_allclose(M, M_ref, atol=1e-10)
    np.testing.assert_allclose(bias, bias_ref, atol=1e-9)


def test_flat_plate_inertia_is_accepted_and_nonphysical_rejected():
    """A flat plate (A + B = C exactly) compiles; an inertia with A + B < C raises DesignError."""
    rng = np.random.default_rng(9)
    design = random_design(rng, n_joints=2)
    R = random_rotation(rng)
    plate = pin.Inertia(1.0, np.zeros(3), R @ np.diag([0.1, 0.3, 0.4]) @ R.T)
    inertias = {"j0": plate, "j1": plate}
    assert_same_dynamics(design, inertias, rng, n_states=2)
    mass, _, full = mujoco_inertial(plate, min_mass=1e-12, min_inertia=1e-12, label="plate")
    assert mass == 1.0 and np.abs(full[:3] - np.diag(plate.inertia)).max() < 1e-10 * 0.4 + 1e-15
    nonphysical = pin.Inertia(1.0, np.zeros(3), np.diag([0.1, 0.1, 0.5]))
    with pytest.raises(DesignError, match="A \\+ B >= C"):
        build_mujoco_model(design, {"j0": nonphysical})


def test_invalid_arguments_raise():
    """Unknown inertia names, bad settings and bad gravity raise package errors."""
    rng = np.random.default_rng(10)
    design = random_design(rng, n_joints=2)
    with pytest.raises(DesignError, match="not joints"):
        build_mujoco_spec(design, {"tip": random_physical_inertia(rng)})
    with pytest.raises(InputShapeError, match="integrator"):
        MujocoSettings(integrator="leapfrog")
    with pytest.raises(InputShapeError, match="timestep"):
        MujocoSettings(timestep=0.0)
    with pytest.raises(InputShapeError, match="gravity"):
        build_mujoco_spec(design, gravity=(0.0, -9.81))


def test_armature_adds_the_reflected_rotor_inertia_to_the_joint_diagonal():
    """Joint armature N^2 J_m enters MuJoCo's inverse dynamics as armature * ddq on that joint only."""
    rng = np.random.default_rng(11)
    design = random_design(rng, 3)
    inertias = {name: random_physical_inertia(rng) for name in design.joint_names}
    armature = {design.joint_names[1]: 0.25}
    plain = build_mujoco_model(design, inertias)
    geared = build_mujoco_model(design, inertias, armature=armature)
    np.testing.assert_allclose(geared.dof_armature, [0.0, 0.25, 0.0])
    q, v, a = rng.normal(size=3), rng.normal(size=3), rng.normal(size=3)
    out = []
    for model in (plain, geared):
        data = mujoco.MjData(model)
        data.qpos[:], data.qvel[:], data.qacc[:] = q, v, a
        mujoco.mj_inverse(model, data)
        out.append(data.qfrc_inverse.copy())
    np.testing.assert_allclose(out[1] - out[0], [0.0, 0.25 * a[1], 0.0], atol=1e-10)
