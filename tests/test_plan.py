"""Planned motions read from a result folder (codesign_nlp.verify.plan)."""

from __future__ import annotations

import numpy as np
import pytest

from codesign_nlp.exceptions import CodesignError, InputShapeError
from codesign_nlp.io import write_npz_atomic
from codesign_nlp.model.bspline import ClampedBSpline
from codesign_nlp.results.store import load_result
from codesign_nlp.verify.plan import (
    JointPlan,
    interpolate_rows,
    legged_plan_from_result,
    task_plan_from_result,
    uniform_step,
)
from result_folders import sinusoid_plan, write_short_legged_result, write_two_r_result


@pytest.fixture(scope="module")
def two_r(tmp_path_factory):
    """The synthetic 2-R result folder, read back."""
    return load_result(write_two_r_result(tmp_path_factory.mktemp("two_r")))


@pytest.fixture(scope="module")
def short_legged(tmp_path_factory):
    """The short Laikago gait result folder, read back."""
    return load_result(write_short_legged_result(tmp_path_factory.mktemp("legged_short")))


def test_hermite_plan_reproduces_samples_and_checks_shapes():
    """The quintic Hermite plan passes through every sample; bad shapes are refused."""
    times, q, dq, ddq = sinusoid_plan()
    plan = JointPlan.from_samples(("a", "b"), times, q, dq, ddq, np.zeros_like(q))
    for got, want in zip(plan.evaluate(times)[:3], (q, dq, ddq)):
        np.testing.assert_allclose(got, want, atol=1e-12)
    with pytest.raises(InputShapeError, match="tau"):
        JointPlan.from_samples(("a", "b"), times, q, dq, ddq, np.zeros((3, 2)))


def test_torque_interpolation_cubic_or_linear():
    """Between samples the torque is a cubic spline or the straight line; both hit the samples."""
    times, q, dq, ddq = sinusoid_plan()
    tau = np.sin(3.0 * times)[:, None] * np.array([1.0, -2.0])
    mid = 0.5 * (times[:-1] + times[1:])
    cubic = JointPlan.from_samples(("a", "b"), times, q, dq, ddq, tau)
    linear = JointPlan.from_samples(("a", "b"), times, q, dq, ddq, tau, torque_interpolation="linear")
    np.testing.assert_allclose(cubic.evaluate(times)[3], tau, atol=1e-12)
    np.testing.assert_array_equal(linear.evaluate(times)[3], tau)
    np.testing.assert_allclose(linear.evaluate(mid)[3], 0.5 * (tau[:-1] + tau[1:]), atol=1e-15)
    assert np.abs(cubic.evaluate(mid)[3] - linear.evaluate(mid)[3]).max() > 1e-4
    with pytest.raises(InputShapeError, match="torque_interpolation"):
        JointPlan.from_samples(("a", "b"), times, q, dq, ddq, tau, torque_interpolation="quadratic")


def test_spline_must_span_the_samples():
    """Control points without a spline, or a spline over another interval, are refused."""
    times, q, dq, ddq = sinusoid_plan()
    spline = ClampedBSpline(3, 8, 2.0)
    with pytest.raises(InputShapeError, match="both spline and control_points"):
        JointPlan.from_samples(("a", "b"), times, q, dq, ddq, q, control_points=np.zeros((8, 2)))
    with pytest.raises(InputShapeError, match="spans"):
        JointPlan.from_samples(("a", "b"), times, q, dq, ddq, q, spline=spline, control_points=np.zeros((8, 2)))


def test_uniform_step_and_row_interpolation():
    """The sample step of uniform times; irregular times raise; rows interpolate in any shape."""
    assert uniform_step(np.linspace(0.0, 1.0, 11)) == pytest.approx(0.1)
    with pytest.raises(InputShapeError, match="uniformly spaced"):
        uniform_step(np.array([0.0, 0.1, 0.3]))
    grid = np.array([0.0, 1.0, 2.0])
    values = np.arange(12.0).reshape(3, 2, 2)
    out = interpolate_rows(grid, values, np.array([0.5, 2.0]))
    assert out.shape == (2, 2, 2)
    np.testing.assert_array_equal(out[0], 0.5 * (values[0] + values[1]))
    np.testing.assert_array_equal(out[1], values[2])


def test_task_plan_ignores_inconsistent_control_points(two_r):
    """The saved control points do not reproduce the samples: the plan is the Hermite interpolant."""
    task = two_r.problem.tasks[0]
    plan = task_plan_from_result(two_r, task, "optimised")
    assert plan.motion.interpolation == "quintic_hermite"
    assert plan.end_effector == "ee" and plan.tracked_axes == (0, 1)
    np.testing.assert_array_equal(plan.motion.q, two_r.arrays["circle/q"])
    np.testing.assert_array_equal(plan.reference, two_r.arrays["circle/reference"])
    initial = task_plan_from_result(two_r, task, "initial")
    np.testing.assert_array_equal(initial.motion.tau, two_r.arrays["circle/initial_tau"])


def test_task_plan_rejects_joints_off_the_chain(two_r, tmp_path):
    """Saved joints that are not the task's chain raise, naming the file."""
    arrays = dict(two_r.arrays)
    arrays["circle/joints"] = np.array(["joint2", "joint1"])
    write_npz_atomic(tmp_path / "solution.npz", **arrays)
    (tmp_path / "result.json").write_text(two_r.result_file.read_text())
    loaded = load_result(tmp_path)
    with pytest.raises(CodesignError, match="differ from the chain"):
        task_plan_from_result(loaded, loaded.problem.tasks[0], "optimised")


def test_legged_plan_follows_the_saved_splines(short_legged):
    """Every leg of the saved gait follows its consistent B-spline; torques and forces are linear."""
    plan = legged_plan_from_result(short_legged, "optimised")
    assert [leg.name for leg in plan.legs] == list(short_legged.problem.gait.feet)
    assert plan.sample_step == pytest.approx(0.05)
    assert all(leg.motion.interpolation == "bspline" for leg in plan.legs)
    assert all(leg.motion.torque_interpolation == "linear" for leg in plan.legs)
    n = sum(len(leg.joints) for leg in plan.legs)
    assert plan.joint_names == tuple(j for leg in plan.legs for j in leg.joints) and len(plan.joint_names) == n
    samples = plan.samples()
    assert samples.tau.shape == (plan.times.size, n) and samples.forces.shape == (plan.times.size, 4, 3)
    mid = 0.5 * (plan.times[:-1] + plan.times[1:])
    points = plan.evaluate(mid)
    np.testing.assert_allclose(points.forces, 0.5 * (samples.forces[:-1] + samples.forces[1:]), atol=1e-12)
    np.testing.assert_allclose(plan.evaluate(plan.times).q, samples.q, atol=1e-6)


def test_legged_plan_rejects_wrong_shapes(short_legged, tmp_path):
    """A leg array of the wrong shape raises, naming the array."""
    arrays = dict(short_legged.arrays)
    arrays["FR/tau"] = arrays["FR/tau"][:, :2]
    write_npz_atomic(tmp_path / "solution.npz", **arrays)
    (tmp_path / "result.json").write_text(short_legged.result_file.read_text())
    with pytest.raises(CodesignError, match="FR/tau has shape"):
        legged_plan_from_result(load_result(tmp_path), "optimised")
