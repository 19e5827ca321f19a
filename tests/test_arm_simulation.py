"""Fixed-base replay of planned motions in MuJoCo (codesign_nlp.verify.arm_simulation)."""

from __future__ import annotations

import numpy as np
import pytest

from codesign_nlp.exceptions import DesignError, InputShapeError
from codesign_nlp.model.bspline import ClampedBSpline
from codesign_nlp.verify.arm_simulation import simulate_plan, simulate_task
from codesign_nlp.verify.controllers import ComputedTorqueController
from codesign_nlp.verify.metrics import sampled_effort
from codesign_nlp.verify.mujoco_model import MujocoSettings
from codesign_nlp.verify.plan import JointPlan, TaskPlan
from result_folders import (
    GRAVITY,
    RULE,
    end_effector_positions,
    inverse_dynamics,
    pinocchio_model,
    planar_2r,
    sinusoid_plan,
)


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


def test_simulate_task_equals_simulate_plan():
    """A TaskPlan replays exactly as the same samples given to simulate_plan."""
    design = planar_2r()
    model = pinocchio_model(design)
    times, q, dq, ddq = sinusoid_plan(step=0.1)
    tau = inverse_dynamics(model, q, dq, ddq)
    reference = end_effector_positions(model, q)
    task = TaskPlan(JointPlan.from_samples(design.joint_names, times, q, dq, ddq, tau), "ee", reference, (0, 1))
    by_task = simulate_task(design, RULE.joint_inertias(design), GRAVITY, task)
    by_samples = simulate_plan(
        design, RULE.joint_inertias(design), GRAVITY, times, q, dq, ddq, tau,
        end_effector="ee", reference=reference, tracked_axes=(0, 1),
    )
    np.testing.assert_array_equal(by_task.tau, by_samples.tau)
    assert by_task.simulated_effort == by_samples.simulated_effort
    assert by_task.end_effector_plan_rms == by_samples.end_effector_plan_rms


def test_off_grid_step_ends_at_the_last_sample():
    """A step that does not divide the sample step: the grid still ends at the last sample
    and the law at the samples uses the interpolated state (effort still matches)."""
    design = planar_2r()
    times, q, dq, ddq = sinusoid_plan()
    tau = inverse_dynamics(pinocchio_model(design), q, dq, ddq)
    simulation = simulate_plan(
        design, RULE.joint_inertias(design), GRAVITY, times, q, dq, ddq, tau, MujocoSettings(timestep=7e-4),
    )
    assert simulation.times[-1] == times[-1]
    assert simulation.timestep <= 7e-4
    assert np.all(np.isfinite(simulation.tau_at_samples))
    assert abs(simulation.effort_relative_difference) < 1e-2


def test_bad_arguments_raise():
    """Unknown joints or end-effectors, a reference without an end-effector and bad axes are refused."""
    design = planar_2r()
    times, q, dq, ddq = sinusoid_plan()
    tau = np.zeros_like(q)
    inertias = RULE.joint_inertias(design)
    with pytest.raises(DesignError, match="not joints of the design"):
        simulate_plan(design, inertias, GRAVITY, times, q, dq, ddq, tau, joint_names=("joint1", "elbow"))
    with pytest.raises(DesignError, match="not an end-effector"):
        simulate_plan(design, inertias, GRAVITY, times, q, dq, ddq, tau, end_effector="hand")
    with pytest.raises(InputShapeError, match="reference needs an end_effector"):
        simulate_plan(design, inertias, GRAVITY, times, q, dq, ddq, tau, reference=np.zeros((times.size, 3)))
    with pytest.raises(InputShapeError, match="tracked_axes"):
        simulate_plan(design, inertias, GRAVITY, times, q, dq, ddq, tau, tracked_axes=(3,))
