"""Result folders and plans shared by the store, plan, simulation, report and export tests.

* :func:`write_two_r_result`: a synthetic 2-R `codesign solve` folder (exact
  circle motions of two designs, inconsistent control points);
* :func:`write_short_legged_result`: a 4 s Laikago gait (its initial guess);
* the 2-R helpers: :func:`planar_2r`, its Pinocchio model and inverse
  dynamics, a sampled sinusoid plan.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pinocchio as pin

from codesign_nlp.io import write_json_atomic, write_npz_atomic
from codesign_nlp.model.design import Design, Frame
from codesign_nlp.model.design_rules import PointMassRodRule
from codesign_nlp.nlp.robot import CodesignNLP
from codesign_nlp.problem.load import load_problem
from codesign_nlp.results.store import solution_arrays, write_result

ROOT = Path(__file__).resolve().parents[1]
LEGS = ROOT / "problems" / "laikago_quasistatic_legs.toml"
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
    center = np.array([0.0, 2.0])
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


def write_two_r_result(folder: Path) -> Path:
    """A synthetic `codesign solve` folder: exact circle motions of two 2-R designs (returns the folder)."""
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


def write_short_legged_result(folder: Path) -> Path:
    """A 4 s, one-cycle Laikago gait (81 samples, 61 control points): its initial guess
    (IK motion, least-torque forces satisfying the trunk equation) written as a solve folder,
    initial = optimised (returns the result folder)."""
    text = LEGS.read_text()
    for key, value in (("duration", "4.0"), ("n_cycles", "1"), ("n_control", "61")):
        text, count = re.subn(rf"^{key} = \S+", f"{key} = {value}", text, flags=re.MULTILINE)
        assert count == 1, key
    path = folder / "short.toml"
    path.write_text(text)
    problem = load_problem(path)
    nlp = CodesignNLP(problem)
    x0 = nlp.initial_guess()
    assert nlp.friction_margin(x0) > 0.0 and np.abs(nlp.base_equation(x0)).max() < 1e-8
    effort = nlp.effort(x0)
    record = {
        "problem": {"path": str(path), "sha256": problem.sha256, "name": problem.name},
        "effort_initial": effort,
        "effort_final": effort,
    }
    out = folder / "result"
    write_result(out, record, solution_arrays(nlp, x0, x0))
    return out
