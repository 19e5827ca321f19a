"""Tests of the energy objectives in slack form (codesign_nlp.nlp.energy) inside the NLP."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from codesign_nlp.app.pipeline import solve_file
from codesign_nlp.exceptions import NotSupportedError, ProblemFileError
from codesign_nlp.model.actuators import motor_catalogue
from codesign_nlp.nlp.energy import POWER_OBJECTIVES
from codesign_nlp.nlp.robot import CodesignNLP
from codesign_nlp.problem.load import load_problem
from codesign_nlp.problem.spec import ENERGY_OBJECTIVE_KINDS, OBJECTIVE_KINDS
from codesign_nlp.results.store import load_result
from codesign_nlp.solvers.ipopt import IpoptSolver
from codesign_nlp.solvers.projected_gradient import ProjectedGradientSolver
from codesign_nlp.solvers.settings import SolverSettings
from codesign_nlp.verify.report import verify_result
from finite_differences import central_difference, directional_difference, unit_vector
from small_problems import SHOULDER_GEAR_2R, write_reduced_actuated_legs, write_small_2r
from test_actuators import _arm_text

pytestmark = [
    pytest.mark.filterwarnings("ignore:the initial motion cannot be fitted inside the band"),
    pytest.mark.filterwarnings("ignore:.*leaves its tracking band between the samples"),
]

ROOT = Path(__file__).resolve().parents[1]
ELECTRICAL_FILE = ROOT / "problems" / "laikago_actuators_electrical.toml"


def _energy_text(kind: str, quadrature: str = "samples", regeneration: float | None = None,
                 torque_regularization: float | None = None) -> str:
    text = _arm_text(kind=kind, quadrature=quadrature)
    if regeneration is not None:
        text = text.replace(f'kind = "{kind}"', f'kind = "{kind}"\nregeneration_efficiency = {regeneration}')
    if torque_regularization is not None:
        text = text.replace(f'kind = "{kind}"', f'kind = "{kind}"\ntorque_regularization = {torque_regularization}')
    return text


@pytest.fixture(scope="module", params=[("positive_work", "samples", None, 1e-3), ("electrical", "gauss", 0.6, None),
                                        ("electrical", "samples", 0.0, 0.01)],
                ids=["work-samples-rho", "electrical-gauss-0.6", "electrical-samples-0-rho"])
def arm(request, tmp_path_factory):
    """The small 2-R arm with motors and variable gears, an energy objective (kind, quadrature, eta, rho_tau)."""
    kind, quadrature, eta, rho = request.param
    path = write_small_2r(tmp_path_factory.mktemp("e"), _energy_text(kind, quadrature, eta, rho))
    return CodesignNLP(load_problem(path))


def _point(nlp, seed, scale=0.01):
    rng = np.random.default_rng(seed)
    x = nlp.initial_guess()
    return x + scale * rng.normal(size=x.size)


def _powers_by_hand(nlp, x):
    """Per chain the (M, G) powers from the evaluation's torques and the catalogue data."""
    catalogue = motor_catalogue()
    motors = [catalogue["maxon_ec45_flat_70w_24v"], catalogue["maxon_ec90_flat_90w_24v"]]
    R = np.array([m.resistance for m in motors])
    kt = np.array([m.torque_constant for m in motors])
    N = x[2:4]
    out = []
    for k, task in enumerate(nlp.tasks):
        tau = nlp.evaluate(x).torques[k]
        dq = nlp.effort_motion(x, task)[1]
        if nlp.power.kind == "positive_work":
            out.append(tau * dq)
        else:
            out.append(np.sum(R * (tau / (kt * N)) ** 2 + tau * dq, axis=1, keepdims=True))
    return out


def test_slacks_are_a_block_ending_x_with_their_bounds(arm):
    """One slack per power group (per joint for positive work, per point for electrical) ends x; bounded
    below by 0 only without regeneration."""
    power = arm.power
    groups = 2 if power.kind == "positive_work" else 1
    assert power.n_slacks == sum(t.n_effort_points for t in arm.tasks) * groups
    assert power.slack_offset + power.n_slacks == arm.n_variables
    assert power.n_rows == power.n_slacks * (2 if power.regeneration > 0.0 else 1)
    lower, upper = arm.bounds()
    assert np.all(lower[power.slack_offset :] == (0.0 if power.regeneration == 0.0 else -np.inf))
    assert np.all(np.isinf(upper[power.slack_offset :]))


def test_rows_are_slack_minus_power_and_the_start_is_tight(arm):
    """The rows are s - P (and s - eta P); at the initial guess s = max(P, eta P), so the objective equals
    the reported energy figure."""
    x = _point(arm, 0)
    powers = np.concatenate([p.ravel() for p in _powers_by_hand(arm, x)])
    s = x[arm.power.slack_offset :]
    rows = arm.constraints(x)[arm.constraint_lower.size - arm.power.n_rows :]
    expected = np.concatenate([s - c * powers for c in arm.power.coefficients])
    np.testing.assert_allclose(rows, expected, rtol=1e-10, atol=1e-10)
    x0 = arm.initial_guess()
    figure = "positive_work_j" if arm.power.kind == "positive_work" else "electrical_energy_j"
    metrics = arm.metrics(x0)
    assert arm.effort(x0) == pytest.approx(metrics[figure], rel=1e-10)
    assert arm.effort_only(x0) == pytest.approx(metrics[figure], rel=1e-10)
    rule = arm.problem.objective.quadrature
    assert arm.effort_by_rule(x0, rule) == pytest.approx(metrics[figure], rel=1e-10)
    assert np.all(arm.constraints(x0)[arm.constraint_lower.size - arm.power.n_rows :] >= -1e-12)


def test_solver_rows_are_the_constraints_in_their_order(arm):
    """The stacked rows the solvers see (kinematic, actuator-limit and energy rows) equal constraints(x) and
    constraint_jacobian(x), row for row."""
    nlp = arm
    x = _point(nlp, seed=12)
    np.testing.assert_allclose(nlp.constraint_rows.values(x), nlp.constraints(x), rtol=1e-13, atol=1e-10)
    difference = nlp.constraint_rows.jacobian(x) - nlp.constraint_jacobian(x)
    assert abs(difference).max() < 1e-9


def test_power_rows_jacobian_matches_finite_differences(arm):
    """d(s - c P)/dx (frames, gear ratios, control points, slacks) matches central differences."""
    x = _point(arm, 1)
    rows = slice(arm.constraint_lower.size - arm.power.n_rows, None)
    numeric = central_difference(lambda y: arm.constraints(y)[rows], x, step=1e-6)
    analytic = arm.constraint_jacobian(x).toarray()[rows]
    assert np.abs(analytic - numeric).max() <= 1e-6 * max(1.0, np.abs(numeric).max())


def test_objective_gradient_is_the_quadrature_weight_at_every_slack(arm):
    """effort() is c^T x with c = w w_q at each slack (zero elsewhere); the torque rows are sqrt(rho_tau w w_q) tau
    (objective.torque_regularization) and count in regularization_term, whose gradient J^T r matches central
    differences."""
    x = _point(arm, 2)
    c = arm.objective_linear
    assert np.all(c[: arm.power.slack_offset] == 0.0)
    numeric = central_difference(lambda y: np.array([arm.effort(y)]), x, step=1e-6).ravel()
    np.testing.assert_allclose(c, numeric, atol=1e-7)
    rho = arm.problem.objective.torque_regularization
    r, J = arm.residual_and_jacobian(x)
    torque = sum(0.5 * rho * t.weight * t.effort_rule.weights @ np.sum(arm.evaluate(x).torques[k] ** 2, axis=1)
                 for k, t in enumerate(arm.tasks))
    motion = 0.5 * float(r[arm.n_torque_residuals :] @ r[arm.n_torque_residuals :])
    assert arm.regularization_term(x) == pytest.approx(torque + motion, rel=1e-10, abs=1e-14)
    numeric = central_difference(lambda y: np.array([arm.regularization_term(y)]), x, step=1e-6).ravel()
    np.testing.assert_allclose(J.T @ r, numeric, atol=1e-7 * (1.0 + np.abs(numeric).max()))


def test_power_curvature_is_the_structured_product_of_finite_difference_jacobians(arm):
    """The Hessian approximation equals -sum c lam (T^T V + V^T T + 2 R U^T U) with T, V, U the central-
    difference Jacobians of the torques, joint rates and currents (second derivatives of the torques dropped)."""
    nlp = arm
    x = _point(nlp, 3)
    rng = np.random.default_rng(4)
    lam = -rng.uniform(0.1, 1.0, nlp.power.n_rows)
    H = nlp.power.hessian_matrix(x, nlp.evaluate(x).power_terms, lam, nlp.n_variables).toarray()
    joints = np.asarray(nlp.tasks[0].joint_indices)
    aset = nlp.actuator_set
    R, kt = aset.resistance[joints], aset.torque_constant[joints]
    joule = nlp.power.kind == "electrical"
    mu_all = -np.asarray(nlp.power.coefficients) @ lam.reshape(len(nlp.power.coefficients), -1)
    expected = np.zeros_like(H)
    for k, task in enumerate(nlp.tasks):
        M, n = task.n_effort_points, task.n_joints
        T = central_difference(lambda y: nlp._torques_at(y, task, task.effort_basis), x).reshape(M, n, -1)
        V = central_difference(lambda y: nlp.effort_motion(y, task)[1], x).reshape(M, n, -1)
        U = central_difference(
            lambda y: nlp._torques_at(y, task, task.effort_basis) / (kt * aset.ratios(y)[joints]), x
        ).reshape(M, n, -1)
        mu = mu_all[nlp.power.chain_offsets[k] : nlp.power.chain_offsets[k + 1]].reshape(M, -1)
        mu = np.broadcast_to(mu, (M, n))
        TV = np.einsum("mi,mik,mil->kl", mu, T, V)
        expected += TV + TV.T
        if joule:
            expected += np.einsum("mi,mik,mil->kl", 2.0 * R * mu, U, U)
    assert np.abs(H - expected).max() <= 1e-5 * max(1.0, np.abs(expected).max())


def test_curvature_lands_on_the_hessian_sparsity(arm):
    """constraint_hessian_values carries the power curvature on its declared sparsity (upper triangle)."""
    x = _point(arm, 5)
    lam = np.zeros(arm.constraint_lower.size)
    lam[-arm.power.n_rows :] = -1.0
    values = arm.constraint_hessian_values(x, lam)
    sparsity = arm.constraint_hessian_sparsity
    rows, cols = (np.asarray(v) for v in sparsity.get_triplet())
    upper = np.zeros((arm.n_variables,) * 2)
    upper[rows, cols] = values
    full = arm.power.hessian_matrix(x, arm.evaluate(x).power_terms, lam[-arm.power.n_rows :],
                                    arm.n_variables).toarray()
    assert np.all(rows <= cols)
    np.testing.assert_allclose(upper + np.triu(upper, 1).T, full, rtol=1e-12, atol=1e-12)


# ------------------------------------------------------------------ legs
@pytest.fixture(scope="module")
def legs(tmp_path_factory):
    """The reduced Laikago legs with six variable gear ratios and the electrical objective (eta 0.5)."""
    objective = 'kind = "electrical"\nregeneration_efficiency = 0.5'
    path = write_reduced_actuated_legs(tmp_path_factory.mktemp("l"), objective, ELECTRICAL_FILE, "reduced_electrical")
    nlp = CodesignNLP(load_problem(path))
    rng = np.random.default_rng(9)
    x = nlp.initial_guess()
    x = x + 1e-3 * rng.normal(size=x.size)
    return nlp, x


def test_legged_power_jacobian_matches_finite_differences(legs):
    """d(s - c P)/dx of the legs (leg lengths, gear ratios, control points, stance forces, slacks) matches
    central differences."""
    nlp, x = legs
    assert nlp.n_design == 10 and nlp.power.n_rows == 2 * nlp.power.n_slacks
    rng = np.random.default_rng(10)
    first_force = nlp.tasks[0].force_offset
    columns = np.concatenate([
        np.arange(nlp.n_design),
        rng.choice(np.arange(nlp.n_design, first_force), 6, replace=False),
        rng.choice(np.arange(first_force, nlp.power.slack_offset), 6, replace=False),
        rng.choice(np.arange(nlp.power.slack_offset, nlp.n_variables), 3, replace=False),
    ])
    rows = slice(nlp.constraint_lower.size - nlp.power.n_rows, None)
    G = nlp.constraint_jacobian(x)[rows]
    for c in columns:
        fd = directional_difference(lambda y: nlp.constraints(y)[rows], x, unit_vector(x.size, c), 1e-6)
        np.testing.assert_allclose(G[:, c].toarray().ravel(), fd, atol=1e-6 * (1 + np.abs(fd).max()),
                                   err_msg=f"power column {c}")


def test_legged_trial_point_rows_equal_the_evaluation(legs):
    """power_rows at a trial point (torques only) equals the evaluation's rows."""
    nlp, x = legs
    y = x + 1e-4
    values = nlp.power_rows(y).copy()
    np.testing.assert_allclose(values, nlp.evaluate(y).power_rows, rtol=1e-12, atol=1e-10)


# ---------------------------------------------------------------- solves
@pytest.mark.parametrize("kind, eta, hessian", [("positive_work", None, "gauss-newton"),
                                                ("electrical", 0.6, "lbfgs")])
def test_arm_solve_converges_with_tight_slacks(tmp_path, kind, eta, hessian):
    """Ipopt converges on the arm; the objective then equals the reported energy (every slack tight) and is
    below the start's."""
    nlp = CodesignNLP(load_problem(write_small_2r(tmp_path, _energy_text(kind, "samples", eta))))
    result = IpoptSolver(SolverSettings(max_iterations=300, print_level=0, hessian=hessian)).solve(nlp)
    assert result.success, result.status
    figure = "positive_work_j" if kind == "positive_work" else "electrical_energy_j"
    assert result.effort_final == pytest.approx(nlp.metrics(result.x)[figure], rel=1e-5)
    assert result.effort_final < result.effort_initial
    assert nlp.constraint_violation(result.x) < 1e-6


def test_projected_gradient_refuses_an_energy_objective(arm):
    """The projected gradient (least squares only) refuses the slack-form objectives naming the kind."""
    with pytest.raises(NotSupportedError, match=rf"objective\.kind = '{arm.power.kind}'"):
        ProjectedGradientSolver(SolverSettings()).solve(arm)


# ------------------------------------------------------------- bad input
@pytest.mark.parametrize("kind", ["positive_work", "electrical"])
def test_energy_kinds_without_a_motor_on_every_joint_are_refused(tmp_path, kind):
    """positive_work / electrical with an undriven chain joint (or no [[actuators]]) name objective.kind."""
    one = SHOULDER_GEAR_2R
    for actuators, missing in ((one, "joint2"), ("", "joint1")):
        text = _arm_text(kind=kind, actuators=actuators)
        with pytest.raises(ProblemFileError, match=rf'objective\.kind = "{kind}" needs a motor .*{missing}'):
            load_problem(write_small_2r(tmp_path, text))


@pytest.mark.parametrize("kind", ["effort", "joule"])
def test_torque_regularization_outside_the_energy_kinds_is_refused(tmp_path, kind):
    """objective.torque_regularization with kind effort or joule names the key."""
    text = _energy_text(kind, "samples", None, 0.1)
    with pytest.raises(ProblemFileError, match=r"objective\.torque_regularization applies to kind"):
        load_problem(write_small_2r(tmp_path, text))


def test_negative_torque_regularization_is_refused(tmp_path):
    """objective.torque_regularization < 0 names the key."""
    with pytest.raises(ProblemFileError, match=r"objective\.torque_regularization"):
        load_problem(write_small_2r(tmp_path, _energy_text("positive_work", "samples", None, -1.0)))


def test_energy_kinds_of_the_loader_are_the_registry():
    """The loader's energy kinds are the keys of POWER_OBJECTIVES and kinds of OBJECTIVE_KINDS."""
    assert set(ENERGY_OBJECTIVE_KINDS) == set(POWER_OBJECTIVES) <= set(OBJECTIVE_KINDS)


@pytest.mark.parametrize("value", ["1.5", "-0.1"])
def test_regeneration_outside_zero_one_is_refused(tmp_path, value):
    """objective.regeneration_efficiency outside [0, 1] names the key."""
    text = _energy_text("electrical", "samples", value)
    with pytest.raises(ProblemFileError, match=r"objective\.regeneration_efficiency"):
        load_problem(write_small_2r(tmp_path, text))


def test_shipped_electrical_problem_declares_the_electrical_objective():
    """problems/laikago_actuators_electrical.toml loads: electrical objective with regeneration, twelve motors,
    six variable gear ratios, peak-torque and speed rows."""
    problem = load_problem(ELECTRICAL_FILE)
    assert problem.objective.kind == "electrical"
    assert 0.0 < problem.objective.regeneration_efficiency <= 1.0
    assert problem.constraints.peak_torque and problem.constraints.motor_speed
    assert sum(len(a.joints) for a in problem.actuators) == 12
    assert [a.is_variable for a in problem.actuators] == [True] * 6


def test_verify_reports_planned_and_simulated_electrical_energy(tmp_path):
    """A solved arm with the electrical objective walks through `codesign verify`: the planned electrical energy
    and positive work are the planner's figures on the samples, the simulated within 5 %."""
    text = _energy_text("electrical", "samples", 0.6).replace("max_iterations = 200", "max_iterations = 60")
    path = write_small_2r(tmp_path, text)
    solve_file(path, "ipopt-lbfgs", out_dir=tmp_path / "out")
    report = verify_result(tmp_path / "out")
    loaded = load_result(tmp_path / "out")
    nlp = CodesignNLP(loaded.problem)
    for label in ("initial", "optimised"):
        entry = report["designs"][label]
        x = nlp.initial_guess() if label == "initial" else None
        if x is not None:
            metrics = nlp.metrics(x)
            assert entry["planned_electrical_energy_j"] == pytest.approx(metrics["electrical_energy_j"], rel=1e-6)
            assert entry["planned_positive_work_j"] == pytest.approx(metrics["positive_work_j"], rel=1e-6)
        for name in ("joule", "electrical", "positive_work"):
            assert abs(entry[f"{name}_relative_difference"]) < 0.05, (label, name, entry)


@pytest.mark.slow
def test_shipped_electrical_file_solves_and_verifies_within_five_percent(tmp_path):
    """laikago_actuators_electrical.toml converges, lowers the electrical energy, keeps every motor torque within
    its peak, and MuJoCo (armature N^2 J_m) gives its electrical energy within 5 % of the plan."""
    out = tmp_path / "electrical"
    solve_file(ELECTRICAL_FILE, "ipopt", out_dir=out)
    record = load_result(out).record
    assert record["status"] == "Solve_Succeeded"
    assert record["electrical_energy_j"] < record["effort_initial"]
    assert record["effort_final"] == pytest.approx(record["electrical_energy_j"], rel=1e-5)
    assert record["peak_torque_ratio_max"] <= 1.0 + 1e-6
    assert record["motor_speed_ratio_max"] <= 1.0 + 1e-6
    report = verify_result(out)
    for label in ("initial", "optimised"):
        assert abs(report["designs"][label]["electrical_relative_difference"]) < 0.05
