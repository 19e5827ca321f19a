"""Tests of codesign_nlp.model.design: Design <-> Pinocchio model, perturbations, validation."""

import example_robot_data as erd
import numpy as np
import pinocchio as pin
import pytest

from codesign_nlp.model.design import Design, Frame, design_from_pinocchio_model
from codesign_nlp.exceptions import DesignError
from codesign_nlp.model.spatial import Ad, exp6

LAIKAGO_FEET = ("FL_foot", "FR_foot", "RL_foot", "RR_foot")


@pytest.fixture(scope="module")
def ur5():
    model = erd.load("ur5").model
    return model, *design_from_pinocchio_model(model, ["tool0"])


@pytest.fixture(scope="module")
def laikago():
    model = erd.load("laikago").model
    return model, *design_from_pinocchio_model(model, LAIKAGO_FEET)


def _random_state(model, rng):
    """Random (q, v, a) of a model with revolute joints and an optional free-flyer."""
    q = rng.uniform(-np.pi, np.pi, size=model.nq)
    if model.joints[1].shortname() == "JointModelFreeFlyer":
        q[:3] = rng.normal(size=3)
        quaternion = rng.normal(size=4)
        q[3:7] = quaternion / np.linalg.norm(quaternion)
    return q, rng.normal(size=model.nv), rng.normal(size=model.nv)


def _reorder(values, source, target, use_q):
    """Map a configuration/velocity vector of `source` to `target` by joint name."""
    out = np.zeros(target.nq if use_q else target.nv)
    for jid in range(1, target.njoints):
        src = source.joints[source.getJointId(target.names[jid])]
        dst = target.joints[jid]
        if use_q:
            out[dst.idx_q : dst.idx_q + dst.nq] = values[src.idx_q : src.idx_q + src.nq]
        else:
            out[dst.idx_v : dst.idx_v + dst.nv] = values[src.idx_v : src.idx_v + src.nv]
    return out


def _assert_same_design(a, b):
    assert a.names == b.names
    for fa, fb in zip(a.frames, b.frames):
        assert (fa.kind, fa.parent) == (fb.kind, fb.parent)
        np.testing.assert_allclose(fa.placement, fb.placement, atol=1e-12)


def test_round_trip_fixed_base(ur5):
    """design -> model -> design gives back the same frames (UR5)."""
    _, design, inertias, _ = ur5
    model = design.to_model(inertias)
    again, inertias_again, base = design_from_pinocchio_model(model, ["tool0"])
    _assert_same_design(design, again)
    assert base is None
    for name in design.joint_names:
        assert inertias_again[name].isApprox(inertias[name], 1e-12)


def test_round_trip_floating_base(laikago):
    """design -> model -> design gives back the same frames (Laikago, free-flyer)."""
    _, design, inertias, base = laikago
    model = design.to_model(inertias, floating_base=True, base_inertia=base)
    again, _, base_again = design_from_pinocchio_model(model, LAIKAGO_FEET)
    _assert_same_design(design, again)
    assert base_again.isApprox(base, 1e-12)


@pytest.mark.parametrize("robot", ["ur5", "laikago"])
def test_rnea_of_the_built_model_equals_the_urdf_model(robot, request):
    """Inverse dynamics of the rebuilt model equals that of the URDF model on random motions."""
    urdf, design, inertias, base = request.getfixturevalue(robot)
    built = design.to_model(inertias, floating_base=base is not None, base_inertia=base)
    d_urdf, d_built = urdf.createData(), built.createData()
    rng = np.random.default_rng(0)
    for _ in range(3):
        q, v, a = _random_state(urdf, rng)
        tau = pin.rnea(urdf, d_urdf, q, v, a)
        tau_built = pin.rnea(
            built, d_built, _reorder(q, urdf, built, True), _reorder(v, urdf, built, False), _reorder(a, urdf, built, False)
        )
        np.testing.assert_allclose(_reorder(tau_built, built, urdf, False), tau, atol=1e-9)


def test_end_effector_placements_match_the_urdf_model(laikago):
    """Feet of the rebuilt model sit where the URDF model puts them at random q."""
    urdf, design, inertias, base = laikago
    built = design.to_model(inertias, floating_base=True, base_inertia=base)
    d_urdf, d_built = urdf.createData(), built.createData()
    q, _, _ = _random_state(urdf, np.random.default_rng(1))
    pin.framesForwardKinematics(urdf, d_urdf, q)
    pin.framesForwardKinematics(built, d_built, _reorder(q, urdf, built, True))
    for foot in LAIKAGO_FEET:
        np.testing.assert_allclose(
            d_built.oMf[built.getFrameId(foot)].homogeneous, d_urdf.oMf[urdf.getFrameId(foot)].homogeneous, atol=1e-12
        )


def test_perturbing_a_joint_moves_only_its_screw(ur5):
    """T_i <- exp(eta) T_i turns A_i into Ad(exp(eta)) A_i and leaves every other frame unchanged."""
    _, design, _, _ = ur5
    rng = np.random.default_rng(2)
    joint = design.joint_names[2]
    eta = rng.normal(size=6) * 0.3
    moved = design.perturbed({joint: eta})
    i = design.joint_names.index(joint)
    np.testing.assert_allclose(moved.screws()[i], Ad(exp6(eta)) @ design.screws()[i], atol=1e-12)
    for name in design.names:
        if name != joint:
            np.testing.assert_array_equal(moved.placement(name), design.placement(name))


def _frames(**overrides):
    """A small valid chain base -> j1 -> j2 -> tip, with frames replaced by keyword."""
    def at_y(y):
        T = np.eye(4)
        T[1, 3] = y
        return T

    frames = {
        "base": Frame("base", "base", None, np.eye(4)),
        "j1": Frame("j1", "joint", "base", at_y(0.0)),
        "j2": Frame("j2", "joint", "j1", at_y(1.0)),
        "tip": Frame("tip", "end_effector", "j2", at_y(2.0)),
    }
    frames.update(overrides)
    return list(frames.values())


def test_valid_chain_builds():
    """The helper chain is a valid design."""
    design = Design(_frames())
    assert design.joint_names == ("j1", "j2")


def test_joint_axis_not_unit_length_raises():
    """A joint whose z axis is not unit length raises DesignError naming it."""
    T = np.eye(4)
    T[2, 2] = 1.1
    with pytest.raises(DesignError, match=r"frame 'j2'.*z axis is not unit length"):
        Design(_frames(j2=Frame("j2", "joint", "j1", T)))


def test_missing_parent_raises():
    """A parent that does not exist raises DesignError naming both frames."""
    with pytest.raises(DesignError, match=r"frame 'j2': parent 'elbow' does not exist"):
        Design(_frames(j2=Frame("j2", "joint", "elbow", np.eye(4))))


def test_cycle_raises():
    """Frames whose parents form a cycle are not connected to the base."""
    frames = _frames(j1=Frame("j1", "joint", "j2", np.eye(4)))
    with pytest.raises(DesignError, match=r"\['j1', 'j2', 'tip'\] are not connected to the base"):
        Design(frames)


def test_self_parent_raises():
    """A frame that is its own parent is disconnected from the tree."""
    with pytest.raises(DesignError, match=r"\['j2', 'tip'\] are not connected"):
        Design(_frames(j2=Frame("j2", "joint", "j2", np.eye(4))))


def test_two_bases_raise():
    """A second base (a disconnected tree) raises DesignError naming both."""
    frames = _frames() + [Frame("base2", "base", None, np.eye(4))]
    with pytest.raises(DesignError, match=r"exactly one base frame, got \['base', 'base2'\]"):
        Design(frames)


def test_end_effector_parent_raises():
    """A frame hanging on an end-effector raises DesignError."""
    frames = _frames() + [Frame("extra", "joint", "tip", np.eye(4))]
    with pytest.raises(DesignError, match=r"frame 'extra': parent 'tip' is an end-effector"):
        Design(frames)


@pytest.mark.parametrize(
    "placement, match",
    [
        (np.diag([1.2, 1.0, 1.0, 1.0]), r"frame 'j2': x axis is not unit length \(\|x\| = 1\.2\)"),
        (np.array([[1.0, 0, 0, 0], [0, 0.6, 0.8, 0], [0, 0.8, 0.6, 0], [0, 0, 0, 1]]),
         r"frame 'j2': rotation axes are not orthogonal"),
        (np.diag([1.0, 1.0, -1.0, 1.0]), r"frame 'j2': rotation is a reflection \(left-handed axes, det = -1\)"),
        (np.array([[1.0, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0.5, 1]]),
         r"frame 'j2': last row must be \[0, 0, 0, 1\]"),
        (np.full((4, 4), np.nan), r"frame 'j2': placement holds NaN or inf"),
    ],
)
def test_placement_that_is_not_rigid_raises(placement, match):
    """A placement that is not a rigid transformation raises DesignError naming the frame and what is wrong,
    when the design is built and when a design's frame is moved to it."""
    with pytest.raises(DesignError, match=match):
        Design(_frames(j2=Frame("j2", "joint", "j1", placement)))
    with pytest.raises(DesignError, match=match):
        Design(_frames()).with_placements({"j2": placement})


def test_perturbed_design_equals_the_design_built_from_its_frames(ur5):
    """A perturbed design has the tree, names, joint order and frame indices of a Design built from its
    frames, and the perturbed placements are read-only like every other."""
    _, design, _, _ = ur5
    rng = np.random.default_rng(5)
    etas = {name: rng.normal(size=6) * 0.2 for name in design.joint_names[1:4]}
    moved = design.perturbed(etas)
    rebuilt = Design(moved.frames)
    _assert_same_design(moved, rebuilt)
    assert moved.joint_names == rebuilt.joint_names and moved.end_effector_names == rebuilt.end_effector_names
    assert [moved.index(n) for n in moved.names] == list(range(len(moved.names)))
    assert moved.children(design.joint_names[1]) == rebuilt.children(design.joint_names[1])
    for name in etas:
        assert not moved.placement(name).flags.writeable
        np.testing.assert_allclose(moved.placement(name), exp6(etas[name]) @ design.placement(name), atol=1e-14)
