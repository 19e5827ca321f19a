"""MuJoCo verification of a legged plan (thesis 4.2.1): `codesign verify` on a gait result."""

from __future__ import annotations

import json
import re
from pathlib import Path

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from codesign_nlp.app import cli
from codesign_nlp.nlp.robot import CodesignNLP
from codesign_nlp.nlp.options import TranscriptionOptions
from codesign_nlp.verify.legged_verification import (
    DEFAULT_LEGGED_SETTINGS,
    LeggedController,
    LeggedThresholds,
    _foot_forces,
    legged_mujoco_model,
    legged_plan_from_result,
    simulate_legged_plan,
    trunk_state_fell,
    verify_legged,
)
from codesign_nlp.verify.mujoco_model import pinocchio_to_mujoco_acceleration, pinocchio_to_mujoco_state
from codesign_nlp.problem.load import load_problem
from codesign_nlp.results.store import solution_arrays, write_result
from codesign_nlp.verify.verification import load_result, verify_result

ROOT = Path(__file__).resolve().parents[1]
LEGS = ROOT / "problems" / "laikago_quasistatic_legs.toml"

DESIGN_KEYS = {
    "planned_effort", "simulated_effort", "effort_relative_difference", "planned_effort_integral",
    "simulated_effort_integral", "effort_integral_relative_difference", "planner_reported_effort",
    "joint_tracking_rms_rad", "joint_tracking_max_rad", "foot_tracking_rms_m", "foot_tracking_max_m",
    "foot_force_error_rms_n", "trunk_position_error_final_m", "trunk_position_error_max_m",
    "trunk_tilt_max_rad", "trunk_height_min_m", "max_abs_torque_Nm", "initial_foot_height_max_m", "fell", "fell_at_s", "fall_reason",
    "diverged", "completed_fraction", "duration_s", "timestep_s", "n_steps", "leg_lengths_m", "checks", "passed",
}


@pytest.fixture(scope="module")
def short_result(tmp_path_factory):
    """A 4 s, one-cycle Laikago gait (81 samples, 61 control points): its initial guess
    (IK motion, least-torque forces satisfying the trunk equation) written as a solve folder,
    initial = optimised."""
    folder = tmp_path_factory.mktemp("legged_short")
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


def test_mujoco_model_reproduces_planned_torques(short_result):
    """The plan's torques are MuJoCo's floating-base inverse dynamics minus J_w^T f (the sign
    of the force feedback): at a swing sample of FR, the free rows vanish and the joint rows
    equal the planned torques."""
    loaded = load_result(short_result)
    design = loaded.designs["optimised"]
    plan = legged_plan_from_result(loaded, "optimised")
    model = legged_mujoco_model(
        design, loaded.rule.joint_inertias(design), loaded.rule.base_body_inertia(design),
        loaded.problem.gravity, DEFAULT_LEGGED_SETTINGS,
    )
    data = mujoco.MjData(model)
    j = 10  # 0.5 s: FR in swing
    assert not plan.legs[0].stance[j]
    q = np.zeros(model.nq)
    q[:3] = plan.trunk_position[j]
    q[3:7] = pin.Quaternion(plan.trunk_rotation[j]).coeffs()
    v, a = np.zeros(model.nv), np.zeros(model.nv)
    v[:6] = plan.trunk_velocity[j]
    gait = loaded.problem.build_gait(loaded.problem.build_design())
    a[:6] = gait.trunk_acceleration[j]
    for leg in plan.legs:
        for k, name in enumerate(leg.joints):
            q[model.joint(name).qposadr[0]] = leg.q[j, k]
            v[model.joint(name).dofadr[0]] = leg.dq[j, k]
            a[model.joint(name).dofadr[0]] = leg.ddq[j, k]
    data.qpos[:], data.qvel[:] = pinocchio_to_mujoco_state(q, v)
    data.qacc[:] = pinocchio_to_mujoco_acceleration(q, v, a)
    mujoco.mj_inverse(model, data)
    generalised = data.qfrc_inverse.copy()
    jac = np.zeros((3, model.nv))
    for leg in plan.legs:
        mujoco.mj_jacSite(model, data, jac, None, model.site(leg.foot).id)
        generalised -= jac.T @ leg.forces[j]
    np.testing.assert_allclose(generalised[:6], 0.0, atol=1e-8)
    for leg in plan.legs:
        dofs = [model.joint(name).dofadr[0] for name in leg.joints]
        np.testing.assert_allclose(generalised[dofs], leg.tau[j], atol=1e-8)


def test_measured_foot_forces_carry_the_weight(short_result):
    """Standing on the plan's first pose: the measured ground reactions (world, on the feet)
    sum to the robot's weight, upwards."""
    loaded = load_result(short_result)
    design = loaded.designs["initial"]
    plan = legged_plan_from_result(loaded, "initial")
    result = simulate_legged_plan(
        design, loaded.rule.joint_inertias(design), loaded.rule.base_body_inertia(design),
        loaded.problem.gravity, plan, duration=0.15,
    )
    assert not result.fell
    weight = float(np.sum(result.model.body_mass)) * 9.81
    total = np.sum(result.foot_forces_steps[-100:], axis=1).mean(axis=0)  # last 25 ms
    assert total[2] == pytest.approx(weight, rel=0.05)
    assert abs(total[0]) < 0.05 * weight and abs(total[1]) < 0.05 * weight
    model = result.model
    data = mujoco.MjData(model)
    geom_leg = {model.geom(f"{leg.foot}_contact").id: k for k, leg in enumerate(plan.legs)}
    assert _foot_forces(model, data, geom_leg, 4).shape == (4, 3)


def test_verify_walks_the_short_gait(short_result, capsys):
    """`codesign verify` on a legged result: both designs walk the whole gait without falling,
    tracking to millimetres and the simulated effort within 10 % of the plan; verify.json has
    the documented keys; exit 0."""
    assert cli.main(["verify", str(short_result)]) == 0
    out = capsys.readouterr().out
    assert "fell" in out and "thesis Table 4.2" in out
    report = json.loads((short_result / "verify.json").read_text())
    assert report["kind"] == "legged" and report["passed"] is True
    assert set(report) >= {"problem", "simulator", "controller", "thresholds", "designs", "comparison", "warnings"}
    assert report["comparison"]["thesis_table_4_2"]["effort_mujoco"] == {"initial": 5599.212, "optimised": 4025.264}
    for label in ("initial", "optimised"):
        entry = report["designs"][label]
        assert set(entry) == DESIGN_KEYS
        assert entry["fell"] is False and entry["diverged"] is False and entry["completed_fraction"] == 1.0
        assert entry["checks"] == {"not_fallen": True, "not_diverged": True, "trunk_drift": True}
        assert entry["duration_s"] == pytest.approx(4.0)
        assert abs(entry["effort_relative_difference"]) < 0.10
        assert entry["joint_tracking_rms_rad"] < 0.01
        assert entry["foot_tracking_rms_m"] < 0.01
        assert entry["trunk_position_error_max_m"] < 0.02
        assert entry["trunk_tilt_max_rad"] < 0.05
        assert entry["initial_foot_height_max_m"] < 1e-3
    assert report["comparison"]["simulated_effort_change"] == pytest.approx(0.0, abs=1e-12)  # same design


def test_verify_feedforward_only_falls_exit_2(short_result, capsys):
    """Without feedback (kp = kd = kf = 0) the robot falls: reported with time and reason, exit 2."""
    assert cli.main(["verify", str(short_result), "--kp", "0", "--kd", "0", "--kf", "0"]) == 2
    report = json.loads((short_result / "verify.json").read_text())
    assert report["passed"] is False
    entry = report["designs"]["initial"]
    assert entry["fell"] is True and 0.0 < entry["fell_at_s"] < 4.0 and entry["fall_reason"]
    assert entry["simulated_effort"] is None and entry["completed_fraction"] < 1.0
    assert report["controller"]["kf"] == 0.0


def test_controller_rejects_bad_gains():
    with pytest.raises(Exception, match="kp"):
        LeggedController(kp=-1.0)
    with pytest.raises(Exception, match="kf"):
        LeggedController(kf=[0.1, 0.2])
    with pytest.raises(Exception, match="kd has 2 entries"):
        LeggedController(kd=[1.0, 2.0]).gains(12)


def test_drift_and_fall_criteria(short_result):
    """A trunk drift beyond the threshold fails the design (it stays up); fall reasons."""
    loaded = load_result(short_result)
    report = verify_legged(loaded, thresholds=LeggedThresholds(max_trunk_drift=1e-9), duration=0.3)
    entry = report["designs"]["initial"]
    assert entry["checks"] == {"not_fallen": True, "not_diverged": True, "trunk_drift": False}
    assert report["passed"] is False and entry["duration_s"] == pytest.approx(0.3)
    thresholds = LeggedThresholds()
    assert trunk_state_fell(0.436, 0.436, 0.1, -0.2, thresholds) is None
    assert "height" in trunk_state_fell(0.2, 0.436, 0.0, 0.0, thresholds)
    assert "roll" in trunk_state_fell(0.436, 0.436, 0.6, 0.0, thresholds)
    assert "pitch" in trunk_state_fell(0.436, 0.436, 0.0, -0.6, thresholds)
