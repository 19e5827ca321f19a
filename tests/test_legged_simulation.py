"""Walking a legged plan in MuJoCo (codesign_nlp.verify.legged_simulation, thesis 4.2.1)."""

from __future__ import annotations

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from codesign_nlp.results.store import load_result
from codesign_nlp.verify.controllers import LeggedController
from codesign_nlp.verify.legged_simulation import (
    DEFAULT_LEGGED_SETTINGS,
    LeggedVerification,
    legged_mujoco_model,
    simulate_legged_plan,
    simulate_result_design,
)
from codesign_nlp.verify.mujoco_model import pinocchio_to_mujoco_acceleration, pinocchio_to_mujoco_state
from codesign_nlp.verify.plan import legged_plan_from_result
from result_folders import write_short_legged_result


@pytest.fixture(scope="module")
def short_result(tmp_path_factory):
    """The short Laikago gait as a solve folder."""
    return write_short_legged_result(tmp_path_factory.mktemp("legged_short"))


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
    assert result.foot_forces_steps.shape == (result.times.size, 4, 3)


def test_feedforward_only_falls_and_stops(short_result):
    """Without feedback the robot falls: the walk stops there, with time and reason, no effort."""
    loaded = load_result(short_result)
    options = LeggedVerification(controller=LeggedController(kp=0.0, kd=0.0, kf=0.0))
    plan, result = simulate_result_design(loaded, "initial", options)
    assert result.fell and not result.diverged and 0.0 < result.fell_at < plan.times[-1] and result.fall_reason
    assert 0.0 < result.completed_fraction < 1.0 and np.isnan(result.simulated_effort)
    stopped = int(round(result.fell_at / result.timestep))
    assert np.all(np.isfinite(result.q[: stopped + 1])) and np.all(np.isnan(result.q[stopped + 1 :]))


def test_partial_walk_samples_only_what_it_walked(short_result):
    """A 0.3 s walk: the law and the feet are sampled at the 7 samples walked, the rest is NaN."""
    loaded = load_result(short_result)
    _, result = simulate_result_design(loaded, "optimised", LeggedVerification(duration=0.3))
    assert not result.fell and result.completed_fraction == 1.0
    assert result.times[-1] == pytest.approx(0.3) and result.timestep == DEFAULT_LEGGED_SETTINGS.timestep
    walked = np.all(np.isfinite(result.tau_at_samples), axis=1)
    assert walked.sum() == 7 and walked[:7].all()
    assert np.all(np.isfinite(result.foot_positions[:7])) and np.all(np.isnan(result.foot_positions[7:]))
    np.testing.assert_array_less(np.abs(result.initial_foot_heights), 1e-3)
