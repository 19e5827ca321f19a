"""Tests of the Ipopt solver on transcribed problems (codesign_nlp.solvers.ipopt)."""

import dataclasses
from pathlib import Path

import numpy as np
import pytest
import scipy.sparse as sp

from small_problems import write_small_2r

from codesign_nlp.exceptions import SolverError
from codesign_nlp.nlp.robot import CodesignNLP
from codesign_nlp.problem.load import load_problem, load_solver_settings
from codesign_nlp.solvers.base import HistoryObserver
from codesign_nlp.solvers.ipopt import IpoptSolver, constraint_scales


ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def problem_path(tmp_path_factory):
    return write_small_2r(tmp_path_factory.mktemp("p"))


def test_small_problem_solves_to_success(problem_path):
    """A small 2-R problem converges, lowers the effort and stays feasible."""
    nlp = CodesignNLP(load_problem(problem_path))
    result = IpoptSolver(load_solver_settings(problem_path)).solve(nlp)
    assert result.success, result.status
    assert result.effort_final < result.effort_initial
    assert nlp.constraint_violation(result.x) < 1e-6
    assert len(result.history) == result.iterations + 1


def test_jacobians_only_at_accepted_points(problem_path):
    """Line-search trial points compute torques only: at most one Jacobian per iterate (plus the start)."""
    nlp = CodesignNLP(load_problem(problem_path))
    result = IpoptSolver(load_solver_settings(problem_path)).solve(nlp)
    assert result.success, result.status
    assert result.jacobian_evaluations <= result.iterations + 2


def test_lbfgs_reaches_the_same_effort(problem_path):
    """Ipopt with L-BFGS reaches the Gauss-Newton solution's effort."""
    nlp = CodesignNLP(load_problem(problem_path))
    settings = load_solver_settings(problem_path)
    gauss_newton = IpoptSolver(settings).solve(nlp)
    lbfgs = IpoptSolver(dataclasses.replace(settings, hessian="lbfgs", max_iterations=1000)).solve(nlp)
    assert lbfgs.success, lbfgs.status
    assert np.isclose(lbfgs.effort_final, gauss_newton.effort_final, rtol=1e-3)


def test_hsl_linear_solver_is_refused(problem_path):
    """Requesting an HSL linear solver is an error, never a crash."""
    settings = load_solver_settings(problem_path)
    object.__setattr__(settings, "linear_solver", "ma97")
    with pytest.raises(SolverError, match="ma97"):
        IpoptSolver(settings)


def test_iteration_history_reports_the_violation(problem_path):
    """Every Ipopt iterate is recorded with its bound violation; the last one is the result's."""
    nlp = CodesignNLP(load_problem(problem_path))
    history = HistoryObserver()
    result = IpoptSolver(dataclasses.replace(load_solver_settings(problem_path), print_level=0)).solve(
        nlp, observer=history)
    assert history.history() == result.history and history.result is result
    assert history.records[0].constraint_violation == pytest.approx(nlp.constraint_violation(nlp.initial_guess()))
    assert history.records[-1].constraint_violation == pytest.approx(nlp.constraint_violation(result.x), abs=1e-12)
    assert set(result.history[0]) == {"iteration", "effort", "time_s", "constraint_violation"}


def test_constraint_scales_are_the_half_widths_of_two_sided_rows():
    """A band row scales by its half-width, a joint limit by its half-range, an orientation row [-1, c] by
    (1 + c) / 2; an equality 0 = 0 or a one-sided >= 0 row keeps 1."""
    lower = np.array([-9.5e-5, -1.0, -2.0, 0.0, 0.0])
    upper = np.array([9.5e-5, 1.5e-4, 3.0, 0.0, np.inf])
    np.testing.assert_allclose(constraint_scales(lower, upper), [9.5e-5, 0.500075, 2.5, 1.0, 1.0], rtol=1e-15)


def test_scaled_constraints_reach_the_same_solution_and_report_unscaled_violations(problem_path):
    """constraint_scaling = "bounds" ends at the unscaled solve's effort (within 1e-4: unscaled, Ipopt's
    bound_relax_factor 1e-8 lets the 1e-3 m band rows end 1e-8 m outside, which lowers the effort by ~1e-5; scaled,
    the relaxation is 1e-8 of the band); the observer sees violations in the constraints' own units (m, rad, N)."""
    nlp = CodesignNLP(load_problem(problem_path))
    settings = dataclasses.replace(load_solver_settings(problem_path), print_level=0)
    plain = IpoptSolver(dataclasses.replace(settings, constraint_scaling="none")).solve(nlp)
    history = HistoryObserver()
    scaled = IpoptSolver(dataclasses.replace(settings, constraint_scaling="bounds")).solve(nlp, observer=history)
    assert scaled.success and plain.success
    assert scaled.effort_final == pytest.approx(plain.effort_final, rel=1e-4)
    assert nlp.constraint_violation(scaled.x) <= max(nlp.constraint_violation(plain.x), 1e-10)
    assert history.records[0].constraint_violation == pytest.approx(nlp.constraint_violation(nlp.initial_guess()))
    assert history.records[-1].constraint_violation == pytest.approx(nlp.constraint_violation(scaled.x), abs=1e-12)


@pytest.mark.parametrize("scaling", ["bounds", "none"])
def test_result_multipliers_make_the_lagrangian_stationary(problem_path, scaling):
    """The result's multipliers are the NLP's own (not Ipopt's scaled rows'): grad f + J_g^T lam_g + lam_x = 0
    at the optimum to 1e-6 of |grad f|; a row's multiplier is > 0 only nearer its upper bound, < 0 nearer its lower."""
    nlp = CodesignNLP(load_problem(problem_path))
    settings = dataclasses.replace(load_solver_settings(problem_path), print_level=0, constraint_scaling=scaling)
    result = IpoptSolver(settings).solve(nlp)
    assert result.success, result.status
    lam = result.multipliers
    assert lam.constraints.shape == (len(nlp.constraint_names),) and lam.bounds.shape == (nlp.n_variables,)
    r, J = nlp.residual_and_jacobian(result.x)
    gradient = J.T @ r
    stationarity = gradient + nlp.constraint_jacobian(result.x).T @ lam.constraints + lam.bounds
    assert np.abs(stationarity).max() <= 1e-6 * np.abs(gradient).max()
    g = nlp.constraints(result.x)
    significant = np.abs(lam.constraints) > 1e-6 * np.abs(lam.constraints).max()
    side = np.sign(g - 0.5 * (nlp.constraint_lower + nlp.constraint_upper))  # the two-sided tracking rows
    assert significant.sum() >= 2
    np.testing.assert_array_equal(np.sign(lam.constraints[significant]), side[significant])


def test_gauss_newton_hessian_values_are_the_upper_triangle_of_the_lagrangian_hessian(problem_path):
    """hess_lag's values are triu(lam_f J^T J + sum lam_i / b_i d2 g_i) at two points (the kept product pattern)."""
    from codesign_nlp.solvers.ipopt import _GaussNewtonHessian
    nlp = CodesignNLP(load_problem(problem_path))
    scales = constraint_scales(nlp.constraint_lower, nlp.constraint_upper)
    hessian = _GaussNewtonHessian(nlp, lambda y: nlp.residual_and_jacobian(y)[1], scales)
    rng = np.random.default_rng(3)
    n, keys = nlp.n_variables, hessian.keys
    for x in (nlp.initial_guess(), nlp.initial_guess() + 1e-2 * rng.standard_normal(n)):
        lam = rng.standard_normal(scales.size)
        J = nlp.residual_and_jacobian(x)[1].toarray()
        expected = 0.7 * J.T @ J
        pattern = nlp.constraint_hessian_function.sparsity_out(0)
        rows, cols = (np.asarray(v) for v in pattern.get_triplet())
        np.add.at(expected, (rows, cols), nlp.constraint_hessian_values(x, lam / scales))
        np.testing.assert_allclose(hessian._values(x, 0.7, lam), expected[keys % n, keys // n], rtol=1e-12, atol=1e-9)


def test_nlpsol_gets_the_scaled_constraint_jacobian_and_the_objective_gradient(problem_path):
    """The functions given to nlpsol as jac_g and grad_f are (g / b, diag(1/b) dg/dx) and (1/2 r^T r, J^T r)
    of the NLP at a point."""
    nlp = CodesignNLP(load_problem(problem_path))
    settings = dataclasses.replace(load_solver_settings(problem_path), print_level=0, max_iterations=1)
    solver = IpoptSolver(settings)
    solver.solve(nlp)
    x = nlp.initial_guess() + 1e-3 * np.random.default_rng(5).standard_normal(nlp.n_variables)
    scales = constraint_scales(nlp.constraint_lower, nlp.constraint_upper)
    g, J = solver._functions.constraint_jacobian(x, [])
    np.testing.assert_allclose(np.asarray(g).ravel(), nlp.constraints(x) / scales, rtol=1e-13, atol=1e-12)
    expected = sp.diags(1.0 / scales) @ nlp.constraint_jacobian(x)
    np.testing.assert_allclose(J.sparse().toarray(), expected.toarray(), rtol=1e-12, atol=1e-10)
    f, gradient = solver._functions.objective_gradient(x, [])
    r, Jr = nlp.residual_and_jacobian(x)
    assert float(f) == pytest.approx(0.5 * r @ r, rel=1e-14)
    np.testing.assert_allclose(np.asarray(gradient).ravel(), Jr.T @ r, rtol=1e-13, atol=1e-10)


def _helix_41(tmp_path, tolerance: str = "1e-4"):
    """spatial_3r_helix.toml with 41 control points, the band at the samples only (the fragile case of issue 12)."""
    text = (ROOT / "problems" / "spatial_3r_helix.toml").read_text()
    text = text.replace("n_control = 61", "n_control = 41").replace(
        "tolerance = 1e-4 ", f"tolerance = {tolerance} ") + '\n[objective]\nquadrature = "samples"\n'
    path = tmp_path / "helix_41.toml"
    path.write_text(text)
    nlp = CodesignNLP(load_problem(path))
    x0 = nlp.initial_guess()
    return nlp, x0, dataclasses.replace(load_solver_settings(path), print_level=0, max_iterations=300)


@pytest.mark.slow
def test_helix_with_too_few_control_points_is_reported_infeasible_instead_of_diverging(tmp_path):
    """With 41 control points no motion keeps the 1e-4 m band (a pure feasibility solve stops 1.18e-5 m outside):
    with the rows scaled by their band (the default) Ipopt reports Infeasible_Problem_Detected at the least
    violation, while unscaled it runs into its iteration limit no closer to the band."""
    nlp, x0, settings = _helix_41(tmp_path)
    assert 4e-5 < nlp.constraint_violation(x0) < 5e-5  # nearly feasible start
    scaled = IpoptSolver(dataclasses.replace(settings, constraint_scaling="bounds")).solve(nlp, x0)
    assert scaled.status == "Infeasible_Problem_Detected" and scaled.iterations < 300
    assert nlp.constraint_violation(scaled.x) < 1.3e-5
    plain = IpoptSolver(dataclasses.replace(settings, constraint_scaling="none")).solve(nlp, x0)
    assert plain.status == "Maximum_Iterations_Exceeded"
    assert nlp.constraint_violation(plain.x) >= nlp.constraint_violation(scaled.x)


@pytest.mark.slow
def test_helix_from_a_start_just_outside_a_feasible_band_converges(tmp_path):
    """With a 1.2e-4 m band the 41-point helix is feasible and its start 2.6e-5 m outside: Solve_Succeeded."""
    nlp, x0, settings = _helix_41(tmp_path, "1.2e-4")
    result = IpoptSolver(settings).solve(nlp, x0)
    assert result.status == "Solve_Succeeded" and nlp.constraint_violation(result.x) < 1e-7
