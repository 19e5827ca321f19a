"""Tests of the one NLP (codesign_nlp.nlp.robot): a fixed-base 2-R arm and the Laikago on its gait (thesis 4.1, 4.2).

Both robots go through the same CodesignNLP; the arm has three fixed-base
scenarios of one chain, the Laikago one gait scenario of four chains with
contact forces and the trunk equation.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import casadi as ca
import numpy as np
import pinocchio as pin
import pytest
import scipy.linalg
import scipy.sparse as sp
from scipy.interpolate import BSpline

from codesign_nlp.dynamics.chain import chain_frames
from codesign_nlp.exceptions import InputShapeError, UnreachableTaskError
from codesign_nlp.model.spatial import MIRROR_XZ
from codesign_nlp.nlp.options import TranscriptionOptions
from codesign_nlp.nlp.robot import CodesignNLP
from codesign_nlp.nlp.trunk import TrunkEquation
from codesign_nlp.problem.load import load_problem
from codesign_nlp.problem.trajectories import circle_trajectory
from finite_differences import central_difference, directional_difference, legged_columns, unit_vector
from codesign_nlp.problem.spec import DEFAULT_REGULARIZATION
from codesign_nlp.solvers.registry import SOLVERS
from codesign_nlp.solvers.settings import SolverSettings
from small_problems import ROLL_3R, SMALL_2R, SMALL_2R_DURATION_2_5, write_small_2r

ROOT = Path(__file__).resolve().parents[1]
LEGS = ROOT / "problems" / "laikago_quasistatic_legs.toml"
FREE = ROOT / "problems" / "laikago_quasistatic_free.toml"
SAMPLES = (0, 12, 30, 47, 80, 115, 160)  # includes a swing sample of every leg


@pytest.fixture(scope="module")
def nlp(tmp_path_factory):
    """The NLP of the small 2-R arm (three fixed-base scenarios of one chain)."""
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


def test_design_point_is_built_once_per_design(nlp):
    """The trial torques and the Jacobian at one x share one design point, whose chain bodies are the design's
    screws and link inertias; a point with other design variables (same motion) gets a new one."""
    x = _random_point(nlp, seed=6)
    nlp.torque_values(x)
    point = nlp._design_point(x)
    nlp.evaluate(x)
    assert nlp._design_point(x) is point
    design = nlp.design(x)
    phi = nlp.rule_at(x).link_inertias(design)
    for task in nlp.tasks:
        bodies = point.bodies[task.chain]
        np.testing.assert_array_equal(bodies.screws, design.screws(task.chain))
        np.testing.assert_array_equal(bodies.inertias, phi[list(task.joint_indices)])
    y = x.copy()
    y[0] += 1e-3
    moved = nlp._design_point(y)
    assert moved is not point and not np.array_equal(moved.phi_all, point.phi_all)


def test_kinematic_rows_callback_follows_x(nlp):
    """The solver's kinematic-rows function (its value kept for the last x) equals the rows at every x it is
    asked for, also when x changes back and forth."""
    xs = [_random_point(nlp, seed=s) for s in (7, 8)]
    for x in (xs[0], xs[0], xs[1], xs[0]):  # against the reference expression (the rows' own value is the kept one)
        np.testing.assert_allclose(nlp.constraint_rows.values(x)[:nlp.kinematic_rows.n_rows],
                                   nlp.kinematic_rows.values_function(x).full().ravel(), rtol=1e-13, atol=1e-13)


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



# ----------------------------------------------------------- a duration other than 1 s
@pytest.fixture(scope="module")
def nlp_2_5_s(tmp_path_factory):
    """The small 2-R arm on its circle over 2.5 s (21 samples, dt = 0.125 s)."""
    return CodesignNLP(load_problem(write_small_2r(tmp_path_factory.mktemp("p25"), SMALL_2R_DURATION_2_5)))


def _sampled_motion_by_scipy(nlp, x, task, degree=3, duration=2.5):
    """(q, dq, ddq) at the samples from scipy's BSpline on a clamped uniform knot vector written out here."""
    control = nlp.control_points(x, task)
    n_intervals = task.n_control - degree
    knots = np.concatenate([np.zeros(degree), np.linspace(0.0, duration, n_intervals + 1), np.full(degree, duration)])
    spline = BSpline(knots, control, degree)
    return spline(task.times), spline.derivative(1)(task.times), spline.derivative(2)(task.times)


def test_residual_is_scaled_torque_of_pinocchio_on_a_2_5_s_motion(nlp_2_5_s):
    """Over 2.5 s, r / sqrt(dt) equals pin.rnea on the motion sampled independently (dq, ddq in 1/s, 1/s^2)."""
    nlp = nlp_2_5_s
    task = nlp.tasks[0]
    assert task.times[-1] == pytest.approx(2.5) and task.dt == pytest.approx(0.125) and len(task.times) == 21
    x = _random_point(nlp, seed=11)
    design = nlp.design(x)
    model = design.to_model(nlp.rule.joint_inertias(design))
    model.gravity = pin.Motion(np.r_[nlp.gravity, 0, 0, 0])
    data = model.createData()
    q, dq, ddq = _sampled_motion_by_scipy(nlp, x, task)
    for mine, reference in zip(nlp.motion(x, task), (q, dq, ddq)):
        np.testing.assert_allclose(mine, reference, rtol=0, atol=1e-10 * (1 + np.abs(reference).max()))
    expected = np.array([pin.rnea(model, data, q[j], dq[j], ddq[j]) for j in range(len(q))])
    r, _ = nlp.residual_and_jacobian(x)
    np.testing.assert_allclose(r / np.sqrt(task.dt), expected.ravel(), rtol=0, atol=1e-10 * np.abs(expected).max())
    assert nlp.effort(x) == pytest.approx(0.5 * task.dt * np.sum(expected**2), rel=1e-12)


def test_residual_jacobian_matches_finite_differences_on_a_2_5_s_motion(nlp_2_5_s):
    """Over 2.5 s, dr/dx (design and control points) matches central differences of r."""
    nlp = nlp_2_5_s
    x = _random_point(nlp, seed=12)
    _, J = nlp.residual_and_jacobian(x)
    numeric = central_difference(lambda y: nlp.residual_and_jacobian(y)[0], x, step=1e-6)
    assert np.abs(J.toarray() - numeric).max() <= 1e-6 * max(1.0, np.abs(numeric).max())


def test_constraint_jacobian_matches_finite_differences_on_a_2_5_s_motion(nlp_2_5_s):
    """Over 2.5 s, dg/dx of the tracking constraints matches central differences of g."""
    nlp = nlp_2_5_s
    x = _random_point(nlp, seed=13)
    numeric = central_difference(nlp.constraints, x, step=1e-6)
    assert np.abs(nlp.constraint_jacobian(x).toarray() - numeric).max() < 1e-7

def test_residual_alone_equals_the_full_evaluation_without_a_jacobian(nlp):
    """residual(x) is residual_and_jacobian(x)[0] and computes no Jacobian."""
    x = _random_point(nlp, seed=21)
    count = nlp.jacobian_evaluations
    r = nlp.residual(x)
    assert nlp.jacobian_evaluations == count
    assert np.array_equal(nlp.residual(x), r)  # cached for the last x
    assert np.allclose(r, nlp.residual_and_jacobian(x)[0], rtol=0.0, atol=1e-12)
    assert nlp.jacobian_evaluations == count + 1


# ------------------------------------------------------------------ legged robot
@pytest.fixture(scope="module")
def legs():
    """The leg-length problem and its initial guess."""
    nlp = CodesignNLP(load_problem(LEGS))
    return nlp, nlp.initial_guess()


@pytest.fixture(scope="module")
def free():
    """The free-frame problem and its initial guess."""
    nlp = CodesignNLP(load_problem(FREE))
    return nlp, nlp.initial_guess()


def _perturbed(nlp, x0, seed):
    """x0 with a random design inside half the bounds, noisy motion and noisy forces."""
    rng = np.random.default_rng(seed)
    lower, upper = nlp.bounds()
    x = x0.copy()
    nd = nlp.n_design
    lo, hi = lower[:nd], upper[:nd]
    x[:nd] = x0[:nd] + 0.5 * rng.uniform(lo - x0[:nd], hi - x0[:nd])
    first_force = nlp.tasks[0].force_offset
    x[nd:first_force] += 0.05 * rng.standard_normal(first_force - nd)
    x[first_force:] += 5.0 * rng.standard_normal(nlp.n_variables - first_force)
    return x


def _pinocchio_reference(nlp, x, samples):
    """(tau (S, 12) in leg order, h (S, 6)) from pin.rnea of the whole floating-base robot.

    The free-flyer follows the gait's trunk pose, body twist and acceleration,
    gravity is the problem's, and each foot force acts at the foot point as
    ``fext`` on the last joint of its leg.
    """
    design = nlp.design(x)
    rule = nlp.rule
    model = design.to_model(
        rule.joint_inertias(design), floating_base=True, base_inertia=rule.base_body_inertia(design)
    )
    model.gravity = pin.Motion(nlp.gravity, np.zeros(3))
    data = model.createData()
    n = len(design.joint_names)
    q, dq, ddq = (np.zeros((nlp.scenarios[0].n_samples, n)) for _ in range(3))
    forces = {}
    for task in nlp.tasks:
        for array, value in zip((q, dq, ddq), nlp.motion(x, task)):
            array[:, list(task.joint_indices)] = value
        forces[task.name] = nlp.forces(x, task)
    order = np.concatenate([list(t.joint_indices) for t in nlp.tasks])
    gait = nlp.gait
    taus, hs = [], []
    for j in samples:
        quaternion = pin.Quaternion(gait.trunk_rotation[j]).coeffs()
        q_full = np.concatenate([gait.trunk_position[j], quaternion, q[j]])
        v_full = np.concatenate([gait.trunk_velocity[j], dq[j]])
        a_full = np.concatenate([gait.trunk_acceleration[j], ddq[j]])
        pin.forwardKinematics(model, data, q_full)
        pin.updateFramePlacements(model, data)
        fext = [pin.Force.Zero() for _ in range(model.njoints)]
        for task in nlp.tasks:
            joint = model.getJointId(task.chain[-1])
            point = data.oMf[model.getFrameId(task.end_effector)].translation
            f = forces[task.name][j]
            fext[joint] = data.oMi[joint].actInv(pin.Force(f, np.cross(point, f)))
        out = pin.rnea(model, data, q_full, v_full, a_full, fext)
        hs.append(out[:6].copy())
        taus.append(out[6:][order])
    return np.array(taus), np.array(hs)


def _analytic(nlp, x, samples):
    """(tau (S, 12), h (S, 6), dtau/dx (S, 12, nx), dh/dx (S, 6, nx)) from the NLP."""
    r, J = nlp.residual_and_jacobian(x)
    J = J.toarray() / np.sqrt(nlp.tasks[0].dt)
    N = nlp.scenarios[0].n_samples
    tau = np.hstack([nlp.torques(x, t) for t in nlp.tasks])[list(samples)]
    dtau = np.concatenate(
        [J[row0 : row0 + N * t.n_joints].reshape(N, t.n_joints, -1) for row0, t in zip(nlp._chain_rows, nlp.tasks)],
        axis=1,
    )[list(samples)]
    h = nlp.base_equation(x)[list(samples)]
    dh = nlp.base_equation_jacobian(x).toarray().reshape(N, 6, -1)[list(samples)]
    return tau, h, dtau, dh


def _check_against_pinocchio_differences(nlp, x, columns, step=1e-6):
    """Central differences of the pin.rnea reference match the analytic columns."""
    _, _, dtau, dh = _analytic(nlp, x, SAMPLES)
    for c in columns:
        fd_tau, fd_h = directional_difference(
            lambda y: _pinocchio_reference(nlp, y, SAMPLES), x, unit_vector(x.size, c), step
        )
        np.testing.assert_allclose(
            dtau[:, :, c], fd_tau, atol=1e-6 * (1 + np.abs(fd_tau).max()), err_msg=f"tau col {c}"
        )
        np.testing.assert_allclose(dh[:, :, c], fd_h, atol=1e-6 * (1 + np.abs(fd_h).max()), err_msg=f"h col {c}")


# ----------------------------------------------------------------- problem files
# ------------------------------------------------------------------ values
def test_initial_guess_matches_pinocchio(legs):
    """At x0 the torques equal pin.rnea's leg rows and the trunk equation and friction hold."""
    nlp, x0 = legs
    tau, h, _, _ = _analytic(nlp, x0, SAMPLES)
    tau_ref, h_ref = _pinocchio_reference(nlp, x0, SAMPLES)
    np.testing.assert_allclose(tau, tau_ref, atol=1e-10)
    np.testing.assert_allclose(h, h_ref, atol=1e-10)
    assert np.abs(nlp.base_equation(x0)).max() < 1e-8
    assert nlp.friction_margin(x0) >= -1e-9
    assert nlp.tracking_rms(x0) < 2e-4
    for task in nlp.tasks:
        assert np.all(nlp.forces(x0, task)[~task.stance] == 0.0)
        assert np.all(nlp.forces(x0, task)[task.stance, 2] > 0.0) or task.stance.sum() == 0


def test_values_match_pinocchio_free_flyer(free):
    """Away from x0 (frames moved and rotated), torques and the trunk equation equal pin.rnea (eq. A.3.16)."""
    nlp, x0 = free
    x = _perturbed(nlp, x0, seed=1)
    tau, h, _, _ = _analytic(nlp, x, SAMPLES)
    tau_ref, h_ref = _pinocchio_reference(nlp, x, SAMPLES)
    np.testing.assert_allclose(tau, tau_ref, atol=1e-10)
    np.testing.assert_allclose(h, h_ref, atol=1e-10)
    assert np.abs(h_ref).max() > 1.0  # the perturbed forces unbalance the trunk


def test_foot_kinematics_match_pinocchio(free):
    """The tracking rows equal the Pinocchio foot positions minus the trunk-frame reference."""
    nlp, x0 = free
    x = _perturbed(nlp, x0, seed=2)
    design = nlp.design(x)
    model = design.to_model()
    data = model.createData()
    g = nlp.constraints(x)
    N = nlp.scenarios[0].n_samples
    for k, task in enumerate(nlp.tasks):
        q, _, _ = nlp.motion(x, task)
        full = np.zeros(model.nq)
        for j in SAMPLES:
            full[list(task.joint_indices)] = q[j]
            pin.framesForwardKinematics(model, data, full)
            p = data.oMf[model.getFrameId(task.end_effector)].translation
            np.testing.assert_allclose(g[3 * N * k + 3 * j : 3 * N * k + 3 * j + 3], p - task.reference[j], atol=1e-12)



def test_trunk_terms_match_newton_euler_of_a_spinning_trunk(legs):
    """G_b a_0 - ad(V_b)^T G_b V_b equals Pinocchio's I a + v x* (I v) for rotating trunk twists.

    The gait's trunk only translates (ad(V)^T G V = 0 there), so random twists with
    an angular part are put into a copy of its scenario.
    """
    nlp, x0 = legs
    trunk = nlp.trunk_equations[0]
    rng = np.random.default_rng(21)
    V, a0 = rng.standard_normal((2, trunk.n_samples, 6))
    scenario = dataclasses.replace(trunk.scenario, base_velocity=V, base_acceleration=a0)
    spinning = TrunkEquation(scenario, trunk.chains, nlp.n_design, nlp.n_variables, trunk.windows)
    phi = nlp.rule.base_inertia(nlp.design(x0))
    h, Y = spinning.trunk_terms(phi)
    inertia = pin.Inertia.FromDynamicParameters(phi)
    expected = np.array(
        [(inertia * pin.Motion(a) + pin.Motion(v).cross(inertia * pin.Motion(v))).vector for v, a in zip(V, a0)]
    )
    np.testing.assert_allclose(h, expected, rtol=0, atol=1e-10 * np.abs(expected).max())
    np.testing.assert_allclose(Y @ phi, h, rtol=0, atol=1e-12 * np.abs(expected).max())


def test_kept_kinematic_jacobian_follows_the_point(nlp):
    """The kinematic rows' Jacobian kept for the last point is not returned at another point: it equals
    CasADi's Jacobian of the rows at each of x, y, x in turn."""
    x, y = _random_point(nlp, 0), _random_point(nlp, 1)
    for point in (x, y, x):
        got = nlp.kinematic_rows.jacobian(nlp.tasks, point).toarray()
        expected = nlp.constraint_jacobian(point).toarray()
        np.testing.assert_allclose(got, expected, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("fixture", ["nlp", "legs"])
def test_kinematic_values_equal_the_reference_expression(fixture, request):
    """The kinematic rows the solver sees (per chain on all points at once) equal the reference MX expression
    (end-effector function mapped over the points, joint-limit rows) at two random points."""
    nlp = request.getfixturevalue(fixture)
    nlp = nlp[0] if isinstance(nlp, tuple) else nlp
    for seed in (0, 1):
        x = _random_point(nlp, seed)
        expected = nlp.kinematic_rows.values_function(x).full().ravel()
        np.testing.assert_allclose(nlp.kinematic_rows.values(x), expected, rtol=1e-13, atol=1e-13)


def test_kinematic_values_with_joint_limit_rows_equal_the_reference_expression(tmp_path):
    """With joint-limit rows after the tracking rows, the solver's kinematic rows equal the reference expression."""
    text = SMALL_2R.replace("[solver]", "[constraints]\njoint_limits = { joint2 = [-1.9, -1.35] }\n\n[solver]")
    text = text.replace("initial_q = [0.6, -1.2]", "initial_q = [0.6, -1.5]")  # the IK seed inside the limits
    nlp = CodesignNLP(load_problem(write_small_2r(tmp_path, text)))
    assert any(".joint_limit[" in name for name in nlp.constraint_names)
    x = _random_point(nlp, 3)
    expected = nlp.kinematic_rows.values_function(x).full().ravel()
    np.testing.assert_allclose(nlp.kinematic_rows.values(x), expected, rtol=1e-13, atol=1e-13)


def test_torque_values_equal_the_full_evaluation(legs):
    """torque_values gives the residual and the trunk equation of evaluate, without derivatives."""
    nlp, x0 = legs
    x = _perturbed(nlp, x0, seed=31)
    count = nlp.jacobian_evaluations
    r, trunk, limits = nlp.torque_values(x)
    assert limits.size == 0
    assert nlp.jacobian_evaluations == count
    e = nlp.evaluate(x)
    assert np.allclose(r, e.residual, rtol=0.0, atol=1e-10)
    assert np.allclose(trunk[0], e.trunk[0], rtol=0.0, atol=1e-10)
    assert np.allclose(nlp.constraint_rows.values(x)[nlp.n_kinematic_rows :], e.trunk[0], atol=1e-10)


def test_friction_margin_is_the_least_face_of_the_pyramid(legs):
    """friction_margin = min over stance forces of f_z, mu f_z - |f_x|, mu f_z - |f_y| [N]."""
    nlp, x0 = legs
    mu = nlp.contacts.friction_coefficient
    task = nlp.tasks[0]
    x = x0.copy()
    for t in nlp.tasks:
        x[t.force_offset : t.force_offset + t.n_forces] = np.tile([0.0, 0.0, 100.0], t.n_forces // 3)
    assert nlp.friction_margin(x) == pytest.approx(100.0 * mu)
    for force, margin in (([10.0, 0.0, 20.0], 20.0 * mu - 10.0), ([0.0, -11.0, 20.0], 20.0 * mu - 11.0),
                          ([0.5, 0.5, -1.0], -1.0 * mu - 0.5)):
        y = x.copy()
        y[task.force_offset + 3 : task.force_offset + 6] = force  # the chain's second stance sample
        assert nlp.friction_margin(y) == pytest.approx(margin, abs=1e-12)


def test_initial_forces_are_least_torque_on_the_trunk_equation(legs):
    """At x0, where the stance forces are inside the pyramid, grad_f of 1/2 sum |tau|^2 (+ 1e-6/2 |f|^2)
    is orthogonal to the trunk equation's force null space: the forces are the least-torque ones."""
    nlp, x0 = legs
    r, J = nlp.residual_and_jacobian(x0)
    dt = nlp.tasks[0].dt
    tau, dtau = r / np.sqrt(dt), J.tocsr() / np.sqrt(dt)
    B = nlp.base_equation_jacobian(x0).tocsr()
    mu = nlp.contacts.friction_coefficient
    checked = 0
    for j in range(nlp.trunk_equations[0].n_samples):
        rows, columns = [], []
        for row0, task in zip(nlp._chain_rows, nlp.tasks):
            stance = np.flatnonzero(task.stance_samples == j)
            rows.append(row0 + j * task.n_joints + np.arange(task.n_joints))
            if stance.size:
                columns.append(task.force_offset + 3 * stance[0] + np.arange(3))
        rows, columns = np.concatenate(rows), np.concatenate(columns)
        f = x0[columns].reshape(-1, 3)
        if min(f[:, 2].min(), (mu * f[:, 2] - np.abs(f[:, :2]).max(axis=1)).min()) < 1e-3:
            continue  # a face of the pyramid is active: the equality-constrained optimum does not apply
        gradient = dtau[rows][:, columns].toarray().T @ tau[rows] + 1e-6 * x0[columns]
        null = scipy.linalg.null_space(B[6 * j : 6 * j + 6][:, columns].toarray())
        scale = np.abs(dtau[rows][:, columns].toarray().T @ tau[rows]).max()
        assert np.abs(null.T @ gradient).max() <= 1e-6 * scale, f"sample {j}"
        checked += 1
    assert checked >= 100  # 159 of the 161 samples

# ------------------------------------------------------------- derivatives
def test_derivatives_match_pinocchio_differences_legs(legs):
    """dtau/dx and dh/dx (leg lengths, control points, forces) match differences of pin.rnea."""
    nlp, x0 = legs
    x = _perturbed(nlp, x0, seed=3)
    _check_against_pinocchio_differences(nlp, x, legged_columns(nlp, seed=3))


def test_derivatives_match_pinocchio_differences_free(free):
    """dtau/dx and dh/dx (frame twists incl. rotations, motion, forces) match differences of pin.rnea."""
    nlp, x0 = free
    x = _perturbed(nlp, x0, seed=4)
    _check_against_pinocchio_differences(nlp, x, legged_columns(nlp, seed=4, n_design=20, n_motion=4, n_force=4))


def test_jacobians_match_own_differences_all_rows(legs):
    """Every row of dr/dx and dh/dx matches central differences of r and h (pattern assembly)."""
    nlp, x0 = legs
    x = _perturbed(nlp, x0, seed=5)
    _, J = nlp.residual_and_jacobian(x)
    Jb = nlp.base_equation_jacobian(x)
    step = 1e-6
    for c in legged_columns(nlp, seed=5, n_motion=10, n_force=10):
        fd_r, fd_h = directional_difference(
            lambda y: (nlp.residual_and_jacobian(y)[0], nlp.base_equation(y).ravel()), x, unit_vector(x.size, c), step
        )
        np.testing.assert_allclose(J[:, c].toarray().ravel(), fd_r, atol=1e-6 * (1 + np.abs(fd_r).max()))
        np.testing.assert_allclose(Jb[:, c].toarray().ravel(), fd_h, atol=1e-6 * (1 + np.abs(fd_h).max()))


def test_jacobian_patterns_are_fixed(legs):
    """dr/dx and dh/dx keep their sparsity pattern from point to point (equal to the CasADi sparsity)."""
    nlp, x0 = legs
    J0, J1 = nlp.residual_and_jacobian(x0)[1], nlp.residual_and_jacobian(_perturbed(nlp, x0, seed=6))[1]
    assert np.array_equal(J0.indices, J1.indices) and np.array_equal(J0.indptr, J1.indptr)
    assert np.array_equal(J0.indptr, np.asarray(nlp.residual_sparsity.colind()))
    Jb = nlp.base_equation_jacobian(x0)
    assert np.array_equal(Jb.indices, np.asarray(nlp.trunk_equations[0].sparsity.row()))


def test_constraint_rows_and_hessian(legs):
    """The solvers' stacked constraint rows equal constraints and constraint_jacobian, with the declared
    sparsity; the default constraint Hessian is zero (pure Gauss-Newton hess_lag) but for design_damping on
    the design diagonal."""
    nlp, x0 = legs
    x = _perturbed(nlp, x0, seed=7)
    rows = nlp.constraint_rows
    np.testing.assert_allclose(rows.values(x), nlp.constraints(x), rtol=1e-13, atol=1e-10)
    J = rows.jacobian(x)
    assert np.array_equal(J.indptr, np.asarray(rows.sparsity.colind()))
    assert np.array_equal(J.indices, np.asarray(rows.sparsity.row()))
    difference = J - nlp.constraint_jacobian(x)
    assert abs(difference).max() < 1e-10
    lam = np.random.default_rng(7).standard_normal(nlp.constraint_lower.size)
    assert nlp.constraint_curvature == "none" and nlp.design_damping == 0.0
    H = nlp.constraint_hessian_function(x, lam)
    assert H.nnz() == nlp.n_design and np.all(np.asarray(H.nonzeros()) == 0.0)  # the design diagonal only
    nlp.design_damping = 2.5
    try:
        H = nlp.constraint_hessian_function(x, lam).sparse()
    finally:
        nlp.design_damping = 0.0
    assert np.array_equal(H.diagonal()[: nlp.n_design], np.full(nlp.n_design, 2.5)) and H.nnz == nlp.n_design


@pytest.fixture(scope="module")
def legs_full(legs):
    """The leg-length problem with the full constraint curvature (kinematic + exact trunk curvature)."""
    return CodesignNLP(load_problem(LEGS), TranscriptionOptions("full")), legs[1]


def test_constraint_hessian_full(legs_full):
    """constraint_curvature="full": the kinematic part equals CasADi's Hessian of the kinematic rows,
    and the trunk part equals central differences of dh/dx^T lam_h along random directions."""
    nlp, x0 = legs_full
    x = _perturbed(nlp, x0, seed=7)
    rng = np.random.default_rng(7)
    lam = rng.standard_normal(nlp.constraint_lower.size)
    n, nk = nlp.n_variables, nlp.n_kinematic_rows
    xs = ca.MX.sym("x", n)
    ls = ca.MX.sym("lam", nk)
    hess = ca.Function(
        "kinematic_hess", [xs, ls], [ca.triu(ca.hessian(ca.dot(ls, nlp.kinematic_constraint_function(xs)), xs)[0])]
    )
    expected_kin = hess(x, lam[:nk]).sparse()
    keys = nlp.kinematic_rows.keys
    got_kin = sp.csc_matrix((nlp.kinematic_hessian_values(x, lam), (keys % n, keys // n)), shape=(n, n))
    assert abs(expected_kin - got_kin).max() < 1e-10 * (1 + abs(expected_kin).max())
    count = nlp.jacobian_evaluations
    H = nlp.constraint_hessian_function(x, lam).sparse()
    assert nlp.jacobian_evaluations == count  # the curvature needs no Jacobian evaluation
    H = H + sp.triu(H, 1).T
    lam_h = lam[nk:]
    step = 1e-5
    for seed in range(2):
        v = np.random.default_rng(seed).standard_normal(n)
        Hv = directional_difference(lambda y: nlp.base_equation_jacobian(y).T @ lam_h, x, v, step)
        full = (expected_kin + sp.triu(expected_kin, 1).T) @ v + Hv
        assert np.abs(H @ v - full).max() < 1e-5 * np.abs(full).max()


def test_convexified_kinematic_hessian(legs_full):
    """convex=True keeps the positive part of every per-sample Hessian: the sum is positive
    semi-definite, and equal to the exact one when that is already so (lam = 0)."""
    nlp, x0 = legs_full
    x = _perturbed(nlp, x0, seed=9)
    n = nlp.n_variables
    keys = nlp.kinematic_rows.keys
    lam = np.random.default_rng(9).standard_normal(nlp.constraint_lower.size)

    def matrix(values):
        H = sp.csc_matrix((values, (keys % n, keys // n)), shape=(n, n))
        return H + sp.triu(H, 1).T

    exact = matrix(nlp.kinematic_hessian_values(x, lam))
    convex = matrix(nlp.kinematic_hessian_values(x, lam, convex=True))
    scale = abs(exact).max()
    rng = np.random.default_rng(10)
    quadratic = [v @ (exact @ v) for v in rng.standard_normal((20, n))]
    assert min(quadratic) < 0.0  # the exact curvature is indefinite
    for v in rng.standard_normal((20, n)):
        assert v @ (convex @ v) >= -1e-9 * scale * (v @ v)
    assert abs(matrix(nlp.kinematic_hessian_values(x, 0 * lam, convex=True))).max() == 0.0


# ---------------------------------------------------------------- symmetry
@pytest.mark.parametrize("which", ["legs", "free"])
def test_mirrored_designs_stay_symmetric(which, legs, free):
    """Any design of the mirrored variables is left-right symmetric (positions and joint axes)."""
    nlp, x0 = legs if which == "legs" else free
    design = nlp.design(_perturbed(nlp, x0, seed=8))
    for right, left in (("FR", "FL"), ("RR", "RL")):
        for frame in ("T1", "T2", "T3", "foot"):
            r, l = design[f"{right}_{frame}"], design[f"{left}_{frame}"]
            np.testing.assert_allclose(l.position, MIRROR_XZ @ r.position, atol=1e-12)
            if frame != "foot":
                assert np.linalg.norm(np.cross(l.axis, MIRROR_XZ @ r.axis)) < 1e-12
    assert design.link_lengths()["FR_T2->FR_T3"] == pytest.approx(design.link_lengths()["FL_T2->FL_T3"])


# ------------------------------------------------- quadrature, band, regularisation
GAUSS_2R = SMALL_2R.replace('quadrature = "samples"\nregularization = 0.0', 'regularization = 1e-3')


@pytest.fixture(scope="module")
def gauss_nlp(tmp_path_factory):
    """The small 2-R arm with the default Gauss rule, band grid and a (large) regularisation."""
    return CodesignNLP(load_problem(write_small_2r(tmp_path_factory.mktemp("g"), GAUSS_2R)))


def test_gauss_residual_and_regularisation_jacobian_match_finite_differences(gauss_nlp):
    """dr/dx of the Gauss torque rows and of the regularisation rows matches central differences of r."""
    x = _random_point(gauss_nlp, seed=11)
    r, J = gauss_nlp.residual_and_jacobian(x)
    assert r.size > gauss_nlp.n_torque_residuals
    numeric = central_difference(lambda y: gauss_nlp.residual_and_jacobian(y)[0], x, step=1e-6)
    assert np.abs(J.toarray() - numeric).max() <= 1e-6 * max(1.0, np.abs(numeric).max())


def test_gauss_residual_is_weighted_torque_of_pinocchio(gauss_nlp):
    """The Gauss torque rows are sqrt(w_q) pin.rnea at the Gauss points of the spline motion."""
    x = _random_point(gauss_nlp, seed=12)
    design = gauss_nlp.design(x)
    model = design.to_model(gauss_nlp.rule.joint_inertias(design))
    model.gravity = pin.Motion(np.r_[gauss_nlp.gravity, 0, 0, 0])
    data = model.createData()
    task = gauss_nlp.tasks[0]
    rule = task.effort_rule
    c = gauss_nlp.control_points(x, task)
    q, dq, ddq = (task.spline.evaluate(c, rule.times, d) for d in range(3))
    expected = np.array([pin.rnea(model, data, q[j], dq[j], ddq[j]) for j in range(len(q))])
    r = gauss_nlp.residual_and_jacobian(x)[0][: gauss_nlp.n_torque_residuals]
    assert np.allclose(r, (np.sqrt(rule.weights)[:, None] * expected).ravel(), atol=1e-10)
    assert gauss_nlp.effort(x) == pytest.approx(gauss_nlp.effort_by_rule(x, "gauss"), rel=1e-12)
    assert gauss_nlp.effort_only(x) == pytest.approx(gauss_nlp.effort(x), rel=1e-12)


def test_regularisation_term_is_the_integral_of_squared_rates(gauss_nlp):
    """The regularisation equals 1/2 rho int |dq|^2 + |ddq|^2 dt on the dense trapezoid (to 1e-4)."""
    x = _random_point(gauss_nlp, seed=13)
    task = gauss_nlp.tasks[0]
    t = np.linspace(0.0, 1.0, 20001)
    c = gauss_nlp.control_points(x, task)
    f = sum(np.sum(task.spline.evaluate(c, t, d) ** 2, axis=1) for d in (1, 2))
    expected = 0.5 * 1e-3 * np.trapezoid(f, t)
    assert gauss_nlp.regularization_term(x) == pytest.approx(expected, rel=1e-4)


def test_effort_rules_agree_on_a_smooth_motion(gauss_nlp):
    """Gauss and the dense trapezoid (step 5 ms, O(h^2)) agree to 5e-4; the sample sum differs by more."""
    x = gauss_nlp.initial_guess()
    gauss, dense = gauss_nlp.effort_by_rule(x, "gauss"), gauss_nlp.effort_by_rule(x, "dense")
    assert dense == pytest.approx(gauss, rel=5e-4)
    assert abs(gauss_nlp.effort_by_rule(x, "samples") - gauss) > 1e-3 * gauss


def test_band_rows_hold_between_samples_and_match_kinematics(gauss_nlp):
    """The tracking rows between samples are the end-effector errors at the band times, narrowed by the margin."""
    x = _random_point(gauss_nlp, seed=14)
    task = gauss_nlp.tasks[0]
    assert task.band_basis is not None and task.band_basis.shape[0] == 3 * (len(task.times) - 1)
    names = gauss_nlp.constraint_names
    rows = [i for i, n in enumerate(names) if ".tracking_between[" in n]
    g = gauss_nlp.constraints(x)[rows].reshape(-1, len(task.axes))
    design = gauss_nlp.design(x)
    frames = chain_frames(design.screws(task.chain), task.band_basis @ gauss_nlp.control_points(x, task))
    p = (frames[:, -1] @ np.append(design[task.end_effector].position, 1.0))[:, :3]
    expected = (p - task.band_reference)[:, list(task.axes)]
    assert np.allclose(g, expected, atol=1e-12)
    assert gauss_nlp.constraint_upper[rows] == pytest.approx(0.95 * task.tolerance)
    numeric = central_difference(gauss_nlp.constraints, x, step=1e-6)
    assert np.abs(gauss_nlp.constraint_jacobian(x).toarray() - numeric).max() < 1e-7


def test_dense_tracking_error_is_measured_between_samples(gauss_nlp):
    """The dense tracking error at the initial fit equals the largest error of an independent dense evaluation."""
    x = gauss_nlp.initial_guess()
    task = gauss_nlp.tasks[0]
    t = np.linspace(0.0, 1.0, 201)
    q = task.spline.evaluate(gauss_nlp.control_points(x, task), t)
    design = gauss_nlp.design(x)
    frames = chain_frames(design.screws(task.chain), q)
    p = (frames[:, -1] @ np.append(design[task.end_effector].position, 1.0))[:, :3]
    reference = gauss_nlp.problem.tasks[0].trajectory.positions(t, 1.0)
    expected = np.abs((p - reference)[:, list(task.axes)]).max()
    worst, inside = gauss_nlp.tracking_max_dense(x)
    assert worst == pytest.approx(expected, rel=1e-9)
    assert inside == (worst <= task.tolerance)


def test_legged_problems_report_no_gauss_or_dense_effort(legs):
    """Legged chains keep the sample rule; Gauss and dense efforts are None there."""
    nlp, x = legs
    assert nlp.effort_by_rule(x, "samples") == pytest.approx(nlp.effort(x), rel=1e-12)
    assert nlp.effort_by_rule(x, "gauss") is None and nlp.effort_by_rule(x, "dense") is None
    assert nlp.tracking_max_dense(x) == (None, None)


def _roll_arm_solve(tmp_path, regularization: str, max_iterations: int):
    """Solve the roll-joint arm from its fit with a 0.02 rad wiggle on the roll joint; the roll angle's range."""
    text = ROLL_3R.replace("regularization = 0.0", f"regularization = {regularization}")
    nlp = CodesignNLP(load_problem(write_small_2r(tmp_path, text)))
    with pytest.warns(RuntimeWarning, match="joint 'roll' does not move the tracked frame 'ee'"):
        x0 = nlp.initial_guess()
    task = nlp.tasks[0]
    c = nlp.control_points(x0, task).copy()
    c[:, 2] += 0.02 * np.sin(np.arange(task.n_control))
    x0[task.offset : task.offset + task.n_variables] = c.ravel()
    solver = SOLVERS.create("ipopt", SolverSettings(print_level=0, max_iterations=max_iterations), nlp)
    result = solver.solve(nlp, x0, None)
    roll = nlp.effort_motion(result.x, task)[0][:, 2]
    return result, float(roll.max() - roll.min())


def test_regularisation_keeps_a_joint_that_cannot_move_the_tool_still(tmp_path):
    """Without regularisation the roll joint (axis through the tool) drifts; with the default it stays within 1e-3 rad."""
    _, drift = _roll_arm_solve(tmp_path, "0.0", 40)
    result, still = _roll_arm_solve(tmp_path, str(DEFAULT_REGULARIZATION), 200)
    assert drift > 1.0
    assert result.status == "Solve_Succeeded" and still < 1e-3


ORIENTED_3R = ROLL_3R.replace("[objective]", "[tasks.orientation]\nkeep = \"initial\"\ntolerance = 0.5\n\n[objective]")


def test_orientation_rows_and_jacobian_match_an_independent_rotation(tmp_path):
    """The orientation row is 1 - cos(angle of R_ref^T R) of the numeric tool rotation; dg/dx matches differences."""
    nlp = CodesignNLP(load_problem(write_small_2r(tmp_path, ORIENTED_3R)))
    task = nlp.tasks[0]
    design0 = nlp.design0
    seed = np.array([[0.6, -1.2, 0.0]])
    expected_target = (chain_frames(design0.screws(task.chain), seed)[0, -1] @ design0.placement("ee"))[:3, :3]
    assert np.allclose(task.orientation, expected_target, atol=1e-12)
    x = _random_point(nlp, seed=21)
    x[task.offset : task.offset + task.n_variables] += 0.3 * np.random.default_rng(2).standard_normal(task.n_variables)
    rows = [i for i, n in enumerate(nlp.constraint_names) if n.endswith(".orientation")]
    assert len(rows) == len(task.times)
    design = nlp.design(x)
    q, _, _ = nlp.motion(x, task)
    R = (chain_frames(design.screws(task.chain), q)[:, -1] @ design.placement("ee"))[:, :3, :3]
    relative = np.einsum("nji,njk->nik", task.orientation, R)
    angle = np.arccos(np.clip((np.trace(relative, axis1=1, axis2=2) - 1.0) / 2.0, -1.0, 1.0))
    assert np.allclose(nlp.constraints(x)[rows], 1.0 - np.cos(angle), atol=1e-12)
    assert nlp.constraint_upper[rows] == pytest.approx(1.0 - np.cos(0.5))
    numeric = central_difference(nlp.constraints, x, step=1e-6)
    assert np.abs(nlp.constraint_jacobian(x).toarray() - numeric).max() < 1e-7
    n, nk = nlp.n_variables, nlp.n_kinematic_rows
    lam = np.random.default_rng(3).standard_normal(nk)
    keys = nlp.kinematic_rows.keys
    H = sp.csc_matrix((nlp.kinematic_hessian_values(x, lam), (keys % n, keys // n)), shape=(n, n)).toarray()
    H = H + np.triu(H, 1).T
    v = np.random.default_rng(4).standard_normal(n)
    Hv = directional_difference(lambda y: nlp.constraint_jacobian(y).T @ lam, x, v, 1e-5)
    assert np.abs(H @ v - Hv).max() < 1e-5 * max(1.0, np.abs(Hv).max())


def _pose_path_3r(tmp_path):
    """The roll arm on an SE(3) path file whose rows (every 0.05 s) hold R_ref(t) = exp([0.3 t, -0.2 t, 0.6 t]^)
    R_0; samples every 0.1 s and band points every 0.05 s fall on rows. Returns the NLP and R_ref(t)."""
    times = np.round(np.arange(21) * 0.05, 10)
    positions = circle_trajectory(times, center=(0.0, 1.4, 0.0), diameter=0.4, duration=1.0)
    R0 = pin.exp3(np.array([0.0, 0.0, 0.4]))

    def target(t):
        return np.array([pin.exp3(np.array([0.3, -0.2, 0.6]) * ti) @ R0 for ti in np.atleast_1d(t)])

    rows = ["t,x,y,z,qw,qx,qy,qz"]
    for t, p, R in zip(times, positions, target(times)):
        x, y, z, w = pin.Quaternion(R).coeffs()
        rows.append(",".join(f"{v:.15f}" for v in (t, *p, w, x, y, z)))
    (tmp_path / "pose.csv").write_text("\n".join(rows) + "\n")
    text = ROLL_3R.replace('kind = "circle"\ncenter = [0.0, 1.4, 0.0]\ndiameter = 0.4', 'kind = "pose_csv"\npath = "pose.csv"')
    text = text.replace("tolerance = 1e-3\n", "tolerance = 1e-3\ncheck_step = 0.05\n").replace(
        "[objective]", '[tasks.orientation]\nkeep = "trajectory"\ntolerance = 0.5\n\n[objective]')
    return CodesignNLP(load_problem(write_small_2r(tmp_path, text))), target


@pytest.mark.filterwarnings("ignore::RuntimeWarning")
def test_time_varying_orientation_rows_and_derivatives_match_differences(tmp_path):
    """Along an SE(3) path the orientation rows are 1 - cos(angle of R_ref(t)^T R) at the samples and band points
    with R_ref(t) of the file's rows; dg/dx and the rows' Hessian match finite differences."""
    nlp, target = _pose_path_3r(tmp_path)
    task = nlp.tasks[0]
    assert np.allclose(task.orientation, target(task.times), atol=1e-12)
    x = _random_point(nlp, seed=41)
    x[task.offset : task.offset + task.n_variables] += 0.3 * np.random.default_rng(5).standard_normal(task.n_variables)
    design = nlp.design(x)
    band_times = np.round(np.arange(1, 20, 2) * 0.05, 10)
    times = np.concatenate([task.times, band_times])
    q = task.spline.evaluate(nlp.control_points(x, task), times)
    R = (chain_frames(design.screws(task.chain), q)[:, -1] @ design.placement("ee"))[:, :3, :3]
    relative = np.einsum("nji,njk->nik", target(times), R)
    angle = np.arccos(np.clip((np.trace(relative, axis1=1, axis2=2) - 1.0) / 2.0, -1.0, 1.0))
    rows = [i for i, n in enumerate(nlp.constraint_names) if n.endswith(".orientation")]
    assert len(rows) == len(times)
    assert np.allclose(nlp.constraints(x)[rows], 1.0 - np.cos(angle), atol=1e-10)
    solver_rows = nlp.kinematic_rows.values(x)  # what Ipopt sees: per-point R_ref as a batched parameter
    np.testing.assert_allclose(solver_rows, nlp.constraints(x)[: nlp.kinematic_rows.n_rows], rtol=0, atol=1e-13)
    numeric = central_difference(nlp.constraints, x, step=1e-6)
    assert np.abs(nlp.constraint_jacobian(x).toarray() - numeric).max() < 1e-7
    n, nk = nlp.n_variables, nlp.n_kinematic_rows
    lam = np.random.default_rng(6).standard_normal(nk)
    keys = nlp.kinematic_rows.keys
    H = sp.csc_matrix((nlp.kinematic_hessian_values(x, lam), (keys % n, keys // n)), shape=(n, n)).toarray()
    H = H + np.triu(H, 1).T
    v = np.random.default_rng(7).standard_normal(n)
    Hv = directional_difference(lambda y: nlp.constraint_jacobian(y).T @ lam, x, v, 1e-5)
    assert np.abs(H @ v - Hv).max() < 1e-5 * max(1.0, np.abs(Hv).max())
    assert nlp.orientation_max_dense(x) >= float(angle.max()) - 1e-9


def _gauss_small_2r(tmp_path, tolerance: str, n_control: str):
    text = SMALL_2R.replace('quadrature = "samples"\n', "").replace("tolerance = 1e-3", f"tolerance = {tolerance}")
    return CodesignNLP(load_problem(write_small_2r(tmp_path, text.replace("n_control = 8", f"n_control = {n_control}"))))


def test_feasible_start_fits_the_motion_inside_the_band(tmp_path):
    """On a Gauss-rule file whose least-squares fit leaves the band, the refined start satisfies every row."""
    nlp = _gauss_small_2r(tmp_path, "3e-3", "8")
    nlp.feasible_start = False
    raw = nlp.initial_guess()
    nlp.feasible_start = True
    fitted = nlp.initial_guess()
    assert nlp.constraint_violation(raw) > 1e-4
    assert nlp.constraint_violation(fitted) == 0.0
    assert np.array_equal(nlp.design_values(fitted), nlp.design_values(raw))


def test_feasible_start_names_the_rows_it_cannot_fit(tmp_path):
    """A band too narrow for the control points warns with the missing rows and a suggested n_control."""
    nlp = _gauss_small_2r(tmp_path, "1e-4", "8")
    with pytest.warns(RuntimeWarning, match=r"cannot be fitted inside the band: \d+ rows miss \(circle\.tracking.*"
                                            r"n_control: \{'circle': 11\}"):
        nlp.initial_guess()


def test_dense_orientation_error_is_the_largest_angle(tmp_path):
    """orientation_max_dense is the arccos of the orientation row's largest value at the band points and samples or
    above it (the dense grid holds them all)."""
    nlp = CodesignNLP(load_problem(write_small_2r(tmp_path, ORIENTED_3R)))
    x = _random_point(nlp, seed=31)
    rows = [i for i, n in enumerate(nlp.constraint_names) if n.endswith(".orientation")]
    at_samples = float(np.arccos(1.0 - nlp.constraints(x)[rows].max()))
    assert nlp.orientation_max_dense(x) >= at_samples - 1e-9
    plain = CodesignNLP(load_problem(write_small_2r(tmp_path, SMALL_2R)))
    assert plain.orientation_max_dense(plain.initial_guess()) is None


def test_torques_only_residual_equals_the_full_evaluation_on_a_gauss_rule_file():
    """residual(x) (trial points) equals residual_and_jacobian(x)[0] with the Gauss rule and regularisation rows."""
    nlp = CodesignNLP(load_problem(ROOT / "problems" / "spatial_3r_helix.toml"))
    assert nlp.problem.objective.quadrature == "gauss" and nlp.regularization > 0.0
    x = nlp.initial_guess() + 1e-3 * np.random.default_rng(11).standard_normal(nlp.n_variables)
    alone = nlp.residual(x).copy()
    np.testing.assert_allclose(alone, nlp.residual_and_jacobian(x)[0], rtol=1e-12, atol=1e-12)
    assert nlp.effort_only(x) == pytest.approx(nlp.effort(x), rel=1e-12)


def test_fix_design_pins_the_bounds_and_starts_inside_the_band(nlp):
    """fix_design sets lower = upper = the values on the design entries and returns a start at that design."""
    values = nlp.parametrization.initial + 0.01
    x = nlp.fix_design(values)
    lower, upper = nlp.bounds()
    np.testing.assert_array_equal(lower[: nlp.n_design], values)
    np.testing.assert_array_equal(upper[: nlp.n_design], values)
    np.testing.assert_array_equal(x[: nlp.n_design], values)
    assert np.isfinite(nlp.effort(x))


def test_fix_design_rejects_values_outside_the_bounds(tmp_path):
    """Design values outside the problem's bounds (or of the wrong length) are an InputShapeError."""
    nlp = CodesignNLP(load_problem(write_small_2r(tmp_path)))
    with pytest.raises(InputShapeError, match="outside the design bounds"):
        nlp.fix_design(nlp.parametrization.upper + 1.0)
    with pytest.raises(InputShapeError, match="finite design values"):
        nlp.fix_design(np.zeros(nlp.n_design + 1))
