"""MuJoCo verification of planned motions, and the verify/export commands."""

from __future__ import annotations

import json

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from codesign_nlp.app import cli
from codesign_nlp.model.bspline import ClampedBSpline
from codesign_nlp.model.design import Design, Frame
from codesign_nlp.model.design_rules import PointMassRodRule
from codesign_nlp.exceptions import CodesignError, InputShapeError
from codesign_nlp.io import write_json_atomic, write_npz_atomic
from codesign_nlp.verify.mujoco_model import MujocoSettings
from codesign_nlp.problem.load import load_problem
from codesign_nlp.verify.verification import (
    ComputedTorqueController,
    JointPlan,
    load_result,
    sampled_effort,
    simulate_plan,
    verify_result,
)

GRAVITY = (0.0, -9.81, 0.0)
RULE = PointMassRodRule({"joint2": 1.0, "ee": 0.0}, 0.1)

PROBLEM_TOML = """\
name = "verify_2r"
gravity = [0.0, -9.81, 0.0]

[robot]
[[robot.frames]]
name = "base"
kind = "base"
position = [0.0, 0.0, 0.0]

[[robot.frames]]
name = "joint1"
kind = "joint"
parent = "base"
position = [0.0, 0.0, 0.0]

[[robot.frames]]
name = "joint2"
kind = "joint"
parent = "joint1"
position = [0.0, 1.5, 0.0]

[[robot.frames]]
name = "ee"
kind = "end_effector"
parent = "joint2"
position = [0.0, 3.0, 0.0]

[robot.design_rule]
kind = "point_mass_rod"
linear_density = 0.1
point_masses = { joint1 = 1.0, joint2 = 1.0, ee = 0.0 }

[[design_variables]]
kind = "translation"
frame = "joint2"
axis = "y"
lower = 0.3
upper = 2.9

[[design_variables]]
kind = "translation"
frame = "ee"
axis = "y"
lower = 1.0
upper = 4.5

[[tasks]]
name = "circle"
end_effector = "ee"
duration = 2.0
sample_step = 0.05
[tasks.trajectory]
kind = "circle"
center = [0.0, 2.0, 0.0]
diameter = 1.0
normal = [0.0, 0.0, 1.0]
start_angle = 0.0
direction = "ccw"
time_law = "uniform"
[tasks.motion]
degree = 3
n_control = 10
[tasks.tracking]
axes = ["x", "y"]
tolerance = 1e-4
"""


# ------------------------------------------------------------------ helpers
def translation(p):
    T = np.eye(4)
    T[:3, 3] = p
    return T


def planar_2r(l1=1.5, l2=1.5):
    """The thesis's 2-R arm: links along +y, z axes."""
    return Design([
        Frame("base", "base", None, translation([0.0, 0.0, 0.0])),
        Frame("joint1", "joint", "base", translation([0.0, 0.0, 0.0])),
        Frame("joint2", "joint", "joint1", translation([0.0, l1, 0.0])),
        Frame("ee", "end_effector", "joint2", translation([0.0, l1 + l2, 0.0])),
    ])


def pinocchio_model(design):
    model = design.to_model(RULE.joint_inertias(design))
    model.gravity = pin.Motion(np.array([*GRAVITY, 0.0, 0.0, 0.0]))
    return model


def inverse_dynamics(model, q, dq, ddq):
    data = model.createData()
    return np.array([pin.rnea(model, data, a, b, c).copy() for a, b, c in zip(q, dq, ddq)])


def end_effector_positions(model, q):
    data = model.createData()
    frame = model.getFrameId("ee")
    out = []
    for angles in q:
        pin.framesForwardKinematics(model, data, angles)
        out.append(data.oMf[frame].translation.copy())
    return np.array(out)


def sinusoid_plan(duration=1.0, step=0.05):
    """q(t) = offset + A sin(2 pi t / duration + phase), sampled, with derivatives."""
    t = np.arange(round(duration / step) + 1) * step
    w = 2.0 * np.pi / duration
    amplitude, phase, offset = np.array([0.6, -0.8]), np.array([0.3, 1.0]), np.array([0.2, -1.0])
    angle = w * t[:, None] + phase
    return t, offset + amplitude * np.sin(angle), amplitude * w * np.cos(angle), -amplitude * w * w * np.sin(angle)


def circle_motion(design, times, reference):
    """Exact joint motion (elbow q2 < 0) of a 2-R arm tracing the task's circle."""
    model = pinocchio_model(design)
    data = model.createData()
    frame = model.getFrameId("ee")
    l1 = design["joint2"].position[1]
    l2 = design["ee"].position[1] - l1
    center, radius = np.array([0.0, 2.0]), 0.5
    speed = 2.0 * np.pi / times[-1]
    q, dq, ddq = [], [], []
    for t, p in zip(times, reference[:, :2]):
        c2 = (p @ p - l1 * l1 - l2 * l2) / (2.0 * l1 * l2)
        q2 = -np.arccos(c2)
        q1 = np.arctan2(p[1], p[0]) - np.arctan2(l2 * np.sin(q2), l1 + l2 * np.cos(q2)) - np.pi / 2.0
        angles = np.array([q1, q2])
        offset = p - center
        velocity = speed * np.array([-offset[1], offset[0]])
        acceleration = -speed * speed * offset
        J = pin.computeFrameJacobian(model, data, angles, frame, pin.LOCAL_WORLD_ALIGNED)[:2]
        rates = np.linalg.solve(J, velocity)
        pin.forwardKinematics(model, data, angles, rates, np.zeros(2))
        drift = pin.getFrameClassicalAcceleration(model, data, frame, pin.LOCAL_WORLD_ALIGNED).linear[:2]
        q.append(angles)
        dq.append(rates)
        ddq.append(np.linalg.solve(J, acceleration - drift))
    q, dq, ddq = np.array(q), np.array(dq), np.array(ddq)
    return q, dq, ddq, inverse_dynamics(model, q, dq, ddq)


@pytest.fixture(scope="module")
def result_dir(tmp_path_factory):
    """A synthetic `codesign solve` folder: exact circle motions of two 2-R designs."""
    folder = tmp_path_factory.mktemp("result")
    problem_file = folder / "verify_2r.toml"
    problem_file.write_text(PROBLEM_TOML)
    problem = load_problem(problem_file)
    task = problem.tasks[0]
    times, reference = task.sample_times(), task.reference_positions()
    initial = problem.build_design()
    optimised = initial.with_placements({"joint2": translation([0.0, 1.3, 0.0]), "ee": translation([0.0, 2.9, 0.0])})
    arrays = {
        "frame_names": np.array(initial.names),
        "frames_initial": initial.placements_array(),
        "frames": optimised.placements_array(),
        "circle/times": times,
        "circle/reference": reference,
        "circle/joints": np.array(initial.chain("ee")),
        # Control points that do not reproduce the samples: ignored.
        "circle/control_points": np.zeros((task.motion.n_control, 2)),
    }
    for prefix, design in (("initial_", initial), ("", optimised)):
        for key, value in zip(("q", "dq", "ddq", "tau"), circle_motion(design, times, reference)):
            arrays[f"circle/{prefix}{key}"] = value
    write_npz_atomic(folder / "solution.npz", **arrays)
    write_json_atomic(folder / "result.json", {
        "problem": {"path": str(problem.path), "sha256": problem.sha256, "name": problem.name},
        "effort_initial": 1.0,
        "effort_final": 1.0,
    })
    return folder


# -------------------------------------------------------------------- tests
@pytest.mark.parametrize("feedforward", ["model", "plan"])
def test_feedforward_pd_tracks_exact_inverse_dynamics(feedforward):
    """Feed-forward + PD on the exact rnea torques: effort within 1 %, tiny tracking errors."""
    design = planar_2r()
    model = pinocchio_model(design)
    times, q, dq, ddq = sinusoid_plan()
    tau = inverse_dynamics(model, q, dq, ddq)
    simulation = simulate_plan(
        design, RULE.joint_inertias(design), GRAVITY, times, q, dq, ddq, tau,
        MujocoSettings(timestep=1e-3), ComputedTorqueController(kp=100.0, kd=20.0, feedforward=feedforward),
        end_effector="ee", reference=end_effector_positions(model, q), tracked_axes=(0, 1),
    )
    assert simulation.planned_effort == pytest.approx(sampled_effort(tau, 0.05))
    assert abs(simulation.effort_relative_difference) < 1e-2
    assert abs(simulation.effort_integral_relative_difference) < 1e-2
    assert simulation.joint_tracking_rms < 1e-4
    assert simulation.end_effector_tracking_rms < 1e-4
    assert simulation.times.size == 1001 and simulation.tau.shape == (1000, 2)
    assert not simulation.fell and not simulation.diverged


@pytest.mark.parametrize("feedforward", ["model", "plan"])
def test_feedforward_only_tracks_roughly_over_a_short_horizon(feedforward):
    """With zero gains the feed-forward alone keeps the arm near the plan for 0.5 s."""
    design = planar_2r()
    times, q, dq, ddq = sinusoid_plan()
    tau = inverse_dynamics(pinocchio_model(design), q, dq, ddq)
    short = slice(0, 11)  # 0 to 0.5 s
    simulation = simulate_plan(
        design, RULE.joint_inertias(design), GRAVITY, times[short], q[short], dq[short], ddq[short], tau[short],
        controller=ComputedTorqueController(kp=0.0, kd=0.0, feedforward=feedforward),
    )
    assert simulation.joint_tracking_max < 1e-2
    assert abs(simulation.effort_relative_difference) < 1e-3
    assert simulation.end_effector_tracking_rms is None


def test_bspline_plan_follows_control_points():
    """With control points the plan is the planner's B-spline between samples."""
    rng = np.random.default_rng(0)
    spline = ClampedBSpline(3, 8, 1.0)
    points = np.array([0.2, -1.0]) + 0.3 * rng.standard_normal((8, 2))
    times = np.linspace(0.0, 1.0, 21)
    q, dq, ddq = (spline.evaluate(points, times, derivative=d) for d in range(3))
    design = planar_2r()
    tau = inverse_dynamics(pinocchio_model(design), q, dq, ddq)
    plan = JointPlan.from_samples(design.joint_names, times, q, dq, ddq, tau, spline=spline, control_points=points)
    fine = np.linspace(0.0, 1.0, 77)
    assert plan.interpolation == "bspline"
    np.testing.assert_allclose(plan.evaluate(fine)[1], spline.evaluate(points, fine, derivative=1), atol=1e-12)
    simulation = simulate_plan(
        design, RULE.joint_inertias(design), GRAVITY, times, q, dq, ddq, tau, spline=spline, control_points=points,
    )
    assert abs(simulation.effort_relative_difference) < 1e-3
    assert simulation.joint_tracking_rms < 1e-4


def test_hermite_plan_reproduces_samples_and_checks_shapes():
    """The quintic Hermite plan passes through every sample; bad shapes are refused."""
    times, q, dq, ddq = sinusoid_plan()
    plan = JointPlan.from_samples(("a", "b"), times, q, dq, ddq, np.zeros_like(q))
    for got, want in zip(plan.evaluate(times)[:3], (q, dq, ddq)):
        np.testing.assert_allclose(got, want, atol=1e-12)
    with pytest.raises(InputShapeError, match="tau"):
        JointPlan.from_samples(("a", "b"), times, q, dq, ddq, np.zeros((3, 2)))
    with pytest.raises(InputShapeError, match="kp"):
        ComputedTorqueController(kp=-1.0)
    with pytest.raises(InputShapeError, match="feedforward"):
        ComputedTorqueController(feedforward="torque")


def test_verify_result_writes_passing_report(result_dir):
    """verify_result simulates both designs and writes a passing verify.json."""
    report = verify_result(result_dir)
    on_disk = json.loads((result_dir / "verify.json").read_text())
    assert on_disk["passed"] is True and report["passed"] is True
    for label in ("initial", "optimised"):
        row = on_disk["designs"][label]["tasks"]["circle"]
        assert abs(row["effort_relative_difference"]) < 0.05
        assert row["end_effector_tracking_rms_m"] < 1e-3
        assert row["fell"] is False and row["interpolation"] == "quintic_hermite"
        assert row["checks"] == {"effort": True, "end_effector_tracking": True, "not_fallen": True, "not_diverged": True}
    initial, optimised = (on_disk["designs"][k]["planned_effort"] for k in ("initial", "optimised"))
    assert initial != pytest.approx(optimised)
    assert on_disk["problem"]["sha256_matches"] is True
    assert on_disk["controller"]["kp_per_s2"] == [100.0]


def test_verify_render_never_crashes(result_dir, capsys):
    """--render writes PNG frames or skips with a message when there is no OpenGL context."""
    report = verify_result(result_dir, render=True)
    rendered = report["render"]
    assert rendered["requested"] is True
    if rendered["skipped"] is None:
        assert rendered["files"] and all(path.endswith(".png") for path in rendered["files"])
    else:
        assert "rendering skipped" in capsys.readouterr().err


def test_cli_verify_exit_codes(result_dir, tmp_path, capsys):
    """`codesign verify` exits 0 on pass, 2 on a failed threshold, 1 without result.json."""
    assert cli.main(["verify", str(result_dir)]) == 0
    assert "optimised" in capsys.readouterr().out

    arrays = dict(np.load(result_dir / "solution.npz"))
    arrays["circle/tau"] = 1.2 * arrays["circle/tau"]  # torques that do not match the motion
    broken = tmp_path / "broken"
    broken.mkdir()
    write_npz_atomic(broken / "solution.npz", **arrays)
    (broken / "result.json").write_text((result_dir / "result.json").read_text())
    assert cli.main(["verify", str(broken)]) == 2
    assert json.loads((broken / "verify.json").read_text())["designs"]["initial"]["passed"] is True

    empty = tmp_path / "empty"
    empty.mkdir()
    capsys.readouterr()
    assert cli.main(["verify", str(empty)]) == 1
    assert "result.json" in capsys.readouterr().err
    with pytest.raises(CodesignError, match="result.json"):
        load_result(empty)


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
