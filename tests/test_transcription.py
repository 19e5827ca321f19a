"""Tests of the B-spline NLP transcription (codesign_nlp.nlp.transcription)."""

import numpy as np
import pinocchio as pin
import pytest

from codesign_nlp.exceptions import InputShapeError, UnreachableTaskError
from codesign_nlp.problem.load import load_problem
from codesign_nlp.nlp.robot import CodesignNLP
from finite_differences import central_difference
from small_problems import SMALL_2R, write_small_2r


@pytest.fixture(scope="module")
def nlp(tmp_path_factory):
    return CodesignNLP(load_problem(write_small_2r(tmp_path_factory.mktemp("p"))))


def _random_point(nlp, seed=0):
    rng = np.random.default_rng(seed)
    x = nlp.initial_guess()
    return x + 0.01 * rng.normal(size=x.size)


def test_residual_jacobian_matches_finite_differences(nlp):
    """dr/dx (design and control points) matches central differences of r."""
    x = _random_point(nlp)
    _, J = nlp.residual_and_jacobian(x)
    numeric = central_difference(lambda y: nlp.residual_and_jacobian(y)[0], x, step=1e-6)
    assert np.abs(J.toarray() - numeric).max() <= 1e-6 * max(1.0, np.abs(numeric).max())


def test_objective_gradient_matches_finite_differences(nlp):
    """The effort's gradient J^T r matches central differences of the effort."""
    x = _random_point(nlp, seed=1)
    r, J = nlp.residual_and_jacobian(x)
    numeric = central_difference(lambda y: np.array([nlp.effort(y)]), x, step=1e-6).ravel()
    assert np.abs(J.T @ r - numeric).max() <= 1e-6 * max(1.0, np.abs(numeric).max())


def test_constraint_jacobian_matches_finite_differences(nlp):
    """dg/dx of the tracking constraints matches central differences of g."""
    x = _random_point(nlp, seed=2)
    numeric = central_difference(nlp.constraints, x, step=1e-6)
    assert np.abs(nlp.constraint_jacobian(x).toarray() - numeric).max() < 1e-7


def test_residual_is_scaled_torque_of_pinocchio_model(nlp):
    """r / sqrt(dt) equals pin.rnea of the design's model with gravity."""
    x = _random_point(nlp, seed=3)
    design = nlp.design(x)
    model = design.to_model(nlp.rule.joint_inertias(design))
    model.gravity = pin.Motion(np.r_[nlp.gravity, 0, 0, 0])
    data = model.createData()
    task = nlp.tasks[0]
    q, dq, ddq = nlp.motion(x, task)
    expected = np.array([pin.rnea(model, data, q[j], dq[j], ddq[j]) for j in range(len(q))])
    r, _ = nlp.residual_and_jacobian(x)
    assert np.allclose(r / np.sqrt(task.dt), expected.ravel(), atol=1e-10)


def test_kinematic_constraints_match_pinocchio(nlp):
    """The symbolic tracking constraints equal Pinocchio's forward kinematics."""
    x = _random_point(nlp, seed=4)
    errors = nlp.tracking_errors(x, nlp.tasks[0])[:, list(nlp.tasks[0].axes)]
    assert np.allclose(nlp.constraints(x), errors.ravel(), atol=1e-12)


def test_initial_guess_interpolates_ik_with_one_control_point_per_sample(tmp_path):
    """With as many control points as samples, IK + fit tracks the path exactly."""
    path = write_small_2r(tmp_path, SMALL_2R.replace("n_control = 8", "n_control = 11"))
    nlp = CodesignNLP(load_problem(path))
    assert nlp.tracking_rms(nlp.initial_guess()) < 1e-9


def test_wrong_shape_is_rejected(nlp):
    """An x of the wrong length raises InputShapeError naming x."""
    with pytest.raises(InputShapeError, match="x has 3 entries"):
        nlp.effort(np.zeros(3))


def test_unreachable_task_is_rejected(tmp_path):
    """A circle beyond the arm's reach raises UnreachableTaskError naming the task."""
    path = write_small_2r(tmp_path, SMALL_2R.replace("center = [0.0, 1.4, 0.0]", "center = [0.0, 2.5, 0.0]"))
    with pytest.raises(UnreachableTaskError, match="task 'circle': sample 0"):
        CodesignNLP(load_problem(path)).initial_guess()
