"""URDF/MJCF export round trips and atomic file writers."""

from __future__ import annotations

import json
import os
import xml.etree.ElementTree as ET

import example_robot_data
import mujoco
import numpy as np
import pinocchio as pin
import pytest

from codesign_nlp import io as io_utils
from codesign_nlp.app import cli
from codesign_nlp.model.design import Design, Frame, design_from_pinocchio_model
from codesign_nlp.exceptions import CodesignError, DesignError
from codesign_nlp.export import design_to_mjcf, design_to_urdf, export_result_design, urdf_link_name
from codesign_nlp.io import write_json_atomic, write_npz_atomic, write_text_atomic
from codesign_nlp.verify.mujoco_model import (
    mujoco_to_pinocchio_acceleration,
    mujoco_to_pinocchio_velocity_map,
    pinocchio_to_mujoco_force,
    pinocchio_to_mujoco_state,
)
from codesign_nlp.results.store import load_result
from result_folders import pinocchio_model, write_two_r_result

RTOL = 1e-8
LAIKAGO_FEET = ["FL_foot", "FR_foot", "RL_foot", "RR_foot"]


# ------------------------------------------------------------------ helpers
def random_rotation(rng):
    return pin.exp3(rng.normal(size=3) * 2.0)


def random_pose(rng, scale=0.3):
    T = np.eye(4)
    T[:3, :3] = random_rotation(rng)
    T[:3, 3] = rng.uniform(-scale, scale, 3)
    return T


def random_physical_inertia(rng):
    mass = rng.uniform(0.2, 3.0)
    a, b, c = rng.uniform(0.02, 0.3, 3)
    principal = mass / 12.0 * np.diag([b * b + c * c, a * a + c * c, a * a + b * b])
    R = random_rotation(rng)
    return pin.Inertia(mass, rng.uniform(-0.15, 0.15, 3), R @ principal @ R.T)


def random_design(rng, names):
    """Serial chain of joints named ``names`` (parents as listed: a name
    ``"a<b"`` hangs on ``b``), random poses, a tip end-effector."""
    frames = [Frame("base", "base", None, np.eye(4))]
    placements = {"base": np.eye(4)}
    previous = "base"
    for entry in names:
        name, _, parent = entry.partition("<")
        parent = parent or previous
        placements[name] = placements[parent] @ random_pose(rng)
        frames.append(Frame(name, "joint", parent, placements[name]))
        previous = name
    frames.append(Frame("tip", "end_effector", previous, placements[previous] @ random_pose(rng)))
    return Design(frames)


def random_state(rng, model):
    floating = model.nq == model.nv + 1
    joints = rng.uniform(-np.pi, np.pi, model.nv - 6 * floating)
    if floating:
        quat = rng.normal(size=4)
        return np.r_[rng.uniform(-1, 1, 3), quat / np.linalg.norm(quat), joints], rng.normal(size=model.nv)
    return joints, rng.normal(size=model.nv)


def name_permutation(design: Design, loaded: pin.Model, floating: bool) -> np.ndarray:
    """Index of each design joint's velocity in the loaded model (by name)."""
    order = list(range(6)) if floating else []
    for name in design.joint_names:
        order.append(loaded.joints[loaded.getJointId(name)].idx_v)
    return np.array(order)


def assert_same_rnea(design, inertias, rng, *, floating_base=False, base_inertia=None, n_states=4):
    urdf = design_to_urdf(design, inertias, floating_base=floating_base, base_inertia=base_inertia)
    if floating_base:
        loaded = pin.buildModelFromXML(urdf, pin.JointModelFreeFlyer())
    else:
        loaded = pin.buildModelFromXML(urdf)
    reference = design.to_model(inertias, floating_base=floating_base, base_inertia=base_inertia)
    assert (loaded.nq, loaded.nv) == (reference.nq, reference.nv)
    assert all(j.shortname() == "JointModelRZ" for j in list(loaded.joints)[1 + floating_base :])
    perm = name_permutation(design, loaded, floating_base)
    q_perm = np.r_[np.arange(7), perm[6:] + 1] if floating_base else perm
    for _ in range(n_states):
        q, v = random_state(rng, reference)
        a = rng.normal(size=reference.nv)
        q_loaded, v_loaded, a_loaded = (np.empty_like(x) for x in (q, v, a))
        q_loaded[q_perm], v_loaded[perm], a_loaded[perm] = q, v, a
        tau_loaded = pin.rnea(loaded, loaded.createData(), q_loaded, v_loaded, a_loaded)
        tau_ref = pin.rnea(reference, reference.createData(), q, v, a)
        np.testing.assert_allclose(tau_loaded[perm], tau_ref, rtol=RTOL, atol=RTOL * np.abs(tau_ref).max())
    return loaded


def mass_matrix_and_bias(model, qpos, qvel):
    data = mujoco.MjData(model)
    data.qpos[:], data.qvel[:] = qpos, qvel
    mujoco.mj_forward(model, data)
    M = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, M)
    return M, data.qfrc_bias.copy()


def assert_mjcf_matches(design, inertias, rng, *, floating_base=False, base_inertia=None):
    xml = design_to_mjcf(design, inertias, floating_base=floating_base, base_inertia=base_inertia, floor=True)
    model = mujoco.MjModel.from_xml_string(xml)
    reference = design.to_model(inertias, floating_base=floating_base, base_inertia=base_inertia)
    for _ in range(3):
        q, v = random_state(rng, reference)
        M, bias = mass_matrix_and_bias(model, *pinocchio_to_mujoco_state(q, v))
        data = reference.createData()
        M_ref = pin.crba(reference, data, q)
        M_ref = np.triu(M_ref) + np.triu(M_ref, 1).T
        S = mujoco_to_pinocchio_velocity_map(q, reference.nv)
        a0 = mujoco_to_pinocchio_acceleration(q, v, np.zeros(reference.nv))
        bias_ref = pinocchio_to_mujoco_force(q, pin.rnea(reference, data, q, v, a0))
        np.testing.assert_allclose(M, S.T @ M_ref @ S, rtol=RTOL, atol=RTOL * np.abs(M_ref).max())
        np.testing.assert_allclose(bias, bias_ref, rtol=RTOL, atol=RTOL * np.abs(bias_ref).max())


@pytest.fixture(scope="module")
def laikago():
    return design_from_pinocchio_model(example_robot_data.load("laikago").model, LAIKAGO_FEET)


@pytest.fixture(scope="module")
def ur5():
    return design_from_pinocchio_model(example_robot_data.load("ur5").model, ["tool0"])


# --------------------------------------------------------------- URDF tests
@pytest.mark.parametrize("seed", range(4))
def test_urdf_round_trip_random_chain(seed):
    """Pinocchio loads the URDF of a random chain back with the same rnea."""
    rng = np.random.default_rng(seed)
    design = random_design(rng, [f"j{i}" for i in range(seed + 2)])
    inertias = {name: random_physical_inertia(rng) for name in design.joint_names}
    assert_same_rnea(design, inertias, rng)


def test_urdf_round_trip_branching_tree_matches_by_name():
    """Siblings named against alphabetical order may be reordered by the parser; dynamics match by name."""
    rng = np.random.default_rng(10)
    design = random_design(rng, ["zeta", "zeta_child", "alpha<base", "mid<zeta"])
    inertias = {name: random_physical_inertia(rng) for name in design.joint_names}
    loaded = assert_same_rnea(design, inertias, rng)
    assert set(loaded.names[1:]) == set(design.joint_names)
    assert_same_rnea(design, inertias, rng, floating_base=True, base_inertia=random_physical_inertia(rng))


def test_urdf_round_trip_ur5(ur5):
    """The UR5 design's URDF loads with the same rnea and tool0 frame as Design.to_model."""
    design, inertias, _ = ur5
    rng = np.random.default_rng(1)
    loaded = assert_same_rnea(design, inertias, rng)
    reference = design.to_model(inertias)
    q, _ = random_state(rng, reference)
    loaded_data, ref_data = loaded.createData(), reference.createData()
    pin.framesForwardKinematics(loaded, loaded_data, q)
    pin.framesForwardKinematics(reference, ref_data, q)
    tool_loaded = loaded_data.oMf[loaded.getFrameId("tool0", pin.FrameType.BODY)]
    tool_ref = ref_data.oMf[reference.getFrameId("tool0")]
    np.testing.assert_allclose(tool_loaded.homogeneous, tool_ref.homogeneous, atol=1e-12)


def test_urdf_round_trip_laikago_floating(laikago):
    """The laikago URDF with a free-flyer root has the same rnea and base inertia."""
    design, inertias, base_inertia = laikago
    rng = np.random.default_rng(2)
    loaded = assert_same_rnea(design, inertias, rng, floating_base=True, base_inertia=base_inertia)
    np.testing.assert_allclose(loaded.inertias[1].matrix(), base_inertia.matrix(), atol=1e-15)
    for foot in LAIKAGO_FEET:
        assert loaded.existFrame(foot, pin.FrameType.BODY)


def test_urdf_structure():
    """The URDF names links after joints, has revolute-z joints, fixed end-effector joints, large limits."""
    rng = np.random.default_rng(3)
    design = random_design(rng, ["j0", "j1"])
    root = ET.fromstring(design_to_urdf(design, {"j0": random_physical_inertia(rng)}, name="arm"))
    assert root.tag == "robot" and root.get("name") == "arm"
    joints = {j.get("name"): j for j in root.iter("joint")}
    assert {n: j.get("type") for n, j in joints.items()} == {"j0": "revolute", "j1": "revolute", "tip_fixed": "fixed"}
    assert joints["j1"].find("parent").get("link") == urdf_link_name(design, "j0") == "j0_link"
    assert joints["j0"].find("axis").get("xyz") == "0 0 1"
    assert float(joints["j0"].find("limit").get("effort")) >= 1e6
    links = {link.get("name"): link for link in root.iter("link")}
    assert set(links) == {"base", "j0_link", "j1_link", "tip"}
    assert links["j0_link"].find("inertial") is not None
    assert links["j1_link"].find("inertial") is None and links["tip"].find("inertial") is None


def test_urdf_rejects_bad_input():
    """Inertias of non-joints and clashing derived names raise DesignError."""
    rng = np.random.default_rng(4)
    design = random_design(rng, ["j0"])
    with pytest.raises(DesignError, match="not joints"):
        design_to_urdf(design, {"tip": random_physical_inertia(rng)})
    clash = Design(
        [
            Frame("base", "base", None, np.eye(4)),
            Frame("a", "joint", "base", np.eye(4)),
            Frame("a_link", "end_effector", "a", np.eye(4)),
        ]
    )
    with pytest.raises(DesignError, match="defined twice"):
        design_to_urdf(clash)


# --------------------------------------------------------------- MJCF tests
def test_mjcf_random_chain_loads_with_same_dynamics():
    """MJCF text of a random chain loads in MuJoCo with Pinocchio's mass matrix and bias."""
    rng = np.random.default_rng(5)
    design = random_design(rng, ["j0", "j1", "j2", "j3<j1"])
    inertias = {name: random_physical_inertia(rng) for name in design.joint_names}
    assert_mjcf_matches(design, inertias, rng)


def test_mjcf_laikago_and_ur5_load_with_same_dynamics(laikago, ur5):
    """MJCF of the floating laikago and the UR5 reproduce their mass matrices exactly."""
    rng = np.random.default_rng(6)
    design, inertias, base_inertia = laikago
    assert_mjcf_matches(design, inertias, rng, floating_base=True, base_inertia=base_inertia)
    design, inertias, _ = ur5
    assert_mjcf_matches(design, inertias, rng)


def test_mjcf_keeps_full_precision():
    """Numbers in the MJCF are exact (MuJoCo's compiled-model writer would round to 6 digits)."""
    rng = np.random.default_rng(7)
    design = random_design(rng, ["j0"])
    inertia = random_physical_inertia(rng)
    model = mujoco.MjModel.from_xml_string(design_to_mjcf(design, {"j0": inertia}))
    assert model.body("j0").mass[0] == inertia.mass
    np.testing.assert_array_equal(model.body("j0").ipos, inertia.lever)


# ---------------------------------------------------------- atomic writers
def leftover_temp_files(folder):
    return [name for name in os.listdir(folder) if name.endswith(".tmp")]


def test_atomic_writers_write_and_leave_no_temp_files(tmp_path):
    """Text, JSON (with numpy values) and npz are written whole, with no temp files left."""
    write_text_atomic(tmp_path / "a.txt", "hello\n")
    write_json_atomic(tmp_path / "b.json", {"x": np.arange(3), "y": np.float64(1.5), "z": [1, "two"]})
    write_npz_atomic(tmp_path / "c.data", q=np.ones((2, 3)), names=np.array(["a", "b"]))
    assert (tmp_path / "a.txt").read_text() == "hello\n"
    assert json.loads((tmp_path / "b.json").read_text()) == {"x": [0, 1, 2], "y": 1.5, "z": [1, "two"]}
    with np.load(tmp_path / "c.data") as npz:
        np.testing.assert_array_equal(npz["q"], np.ones((2, 3)))
        assert list(npz["names"]) == ["a", "b"]
    assert sorted(os.listdir(tmp_path)) == ["a.txt", "b.json", "c.data"]
    assert (os.stat(tmp_path / "a.txt").st_mode & 0o777) == 0o644


def test_failed_json_keeps_old_file(tmp_path):
    """A non-serialisable object leaves the old JSON file intact and no temp file."""
    path = tmp_path / "result.json"
    write_json_atomic(path, {"ok": 1})
    with pytest.raises(TypeError):
        write_json_atomic(path, {"ok": 2, "bad": object()})
    assert json.loads(path.read_text()) == {"ok": 1}
    assert leftover_temp_files(tmp_path) == []


def test_failure_mid_write_keeps_old_file(tmp_path, monkeypatch):
    """A crash after the temp file is written (fsync/rename fails) keeps the old file and cleans up."""
    path = tmp_path / "result.txt"
    write_text_atomic(path, "old")
    os.chmod(path, 0o600)

    def broken(*_args, **_kwargs):
        raise OSError("disk full")

    for target in ("fsync", "replace"):
        with monkeypatch.context() as patch:
            patch.setattr(io_utils.os, target, broken)
            with pytest.raises(OSError, match="disk full"):
                write_text_atomic(path, "new " * 1000)
        assert path.read_text() == "old"
        assert leftover_temp_files(tmp_path) == []
    write_text_atomic(path, "new")
    assert path.read_text() == "new" and (os.stat(path).st_mode & 0o777) == 0o600


def test_npz_refuses_object_arrays(tmp_path):
    """Object arrays (which would need pickle to load) are refused before writing."""
    path = tmp_path / "arrays.npz"
    write_npz_atomic(path, a=np.zeros(2))
    with pytest.raises(TypeError, match="dtype object"):
        write_npz_atomic(path, a=np.array([{"x": 1}], dtype=object))
    with np.load(path) as npz:
        np.testing.assert_array_equal(npz["a"], np.zeros(2))
    assert leftover_temp_files(tmp_path) == []


@pytest.fixture(scope="module")
def result_dir(tmp_path_factory):
    """A synthetic 2-R solve folder."""
    return write_two_r_result(tmp_path_factory.mktemp("result"))


def test_cli_export_urdf_matches_design_dynamics(result_dir, tmp_path):
    """`codesign export --format urdf` writes a URDF whose rnea equals the design's."""
    assert cli.main(["export", str(result_dir), "--format", "urdf"]) == 0
    design = load_result(result_dir).designs["optimised"]
    expected = pinocchio_model(design)
    loaded = pin.buildModelFromXML((result_dir / "design_optimised.urdf").read_text())
    loaded.gravity = expected.gravity
    rng = np.random.default_rng(1)
    for _ in range(5):
        q, dq, ddq = rng.standard_normal((3, 2))
        np.testing.assert_allclose(
            pin.rnea(loaded, loaded.createData(), q, dq, ddq),
            pin.rnea(expected, expected.createData(), q, dq, ddq),
            rtol=1e-10, atol=1e-10,
        )

    output = tmp_path / "initial.xml"
    assert cli.main(["export", str(result_dir), "--format", "mjcf", "--design", "initial", "--output", str(output)]) == 0
    model = mujoco.MjModel.from_xml_string(output.read_text())
    assert model.nv == 2 and model.opt.gravity[1] == pytest.approx(-9.81)


def test_export_result_design_rejects_unknown_format_and_design(result_dir):
    """Unknown formats and design labels raise CodesignError naming the choices."""
    with pytest.raises(CodesignError, match="unknown export format 'sdf'"):
        export_result_design(result_dir, "sdf")
    with pytest.raises(CodesignError, match="unknown design 'final'"):
        export_result_design(result_dir, "urdf", "final")
    assert export_result_design(result_dir, "mjcf").name == "design_optimised.xml"

