"""Tests of the thesis's projected-gradient solver (Algorithm 2, eqs. 3.3.23-3.3.26)."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
import scipy.linalg
import scipy.sparse as sp
from finite_differences import central_difference, directional_difference
from small_problems import SMALL_2R, write_reduced_legs, write_small_2r

from codesign_nlp.problem.load import load_problem, load_solver_settings
from codesign_nlp.solvers.projected_gradient import (
    ProjectedGradientSolver,
    _project,
    project_forces,
    project_motion_into_bands,
    reproject_motion,
    smoothed_l1_penalty,
    smoothed_l1_penalty_derivative,
    tangent_basis,
)
from codesign_nlp.nlp.robot import CodesignNLP

WITH_JOINT_LIMITS = SMALL_2R.replace("[solver]", "[constraints]\njoint_limits = { joint2 = [-1.9, -1.35] }\n\n[solver]").replace(
    "initial_q = [0.6, -1.2]", "initial_q = [0.6, -1.5]")
"""Joint limits around the IK motion (its first sample has q2 = -1.571; two samples pass -1.35, so both
branches of the penalty are active); the IK seed is inside the limits and gives the same motion as SMALL_2R's."""


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    """The small 2-R problem: (path, nlp, x0, settings)."""
    path = write_small_2r(tmp_path_factory.mktemp("pg"))
    nlp = CodesignNLP(load_problem(path))
    return path, nlp, nlp.initial_guess(), load_solver_settings(path)


def _prepared(nlp, settings):
    solver = ProjectedGradientSolver(settings)
    solver._nlp = nlp
    solver._prepare(nlp)
    return solver


def test_penalty_matches_eq_3_3_23():
    """p_eps is the printed piecewise formula and continuous at t = 0."""
    eps = 0.01
    t = np.array([-0.05, -0.01, -1e-3, 0.0, 1e-3, 0.01, 0.05])
    expected = np.where(t <= 0, 1.5 * eps * np.exp(t / eps) - 2 * eps, t - 0.5 * eps * np.exp(-t / eps))
    np.testing.assert_allclose(smoothed_l1_penalty(t, eps), expected, rtol=0, atol=1e-15)
    left, right = smoothed_l1_penalty(np.array([-1e-12, 1e-12]), eps)
    assert left == pytest.approx(-eps / 2, abs=1e-10) and right == pytest.approx(-eps / 2, abs=1e-10)


def test_penalty_derivative_matches_eq_3_3_25_and_finite_differences():
    """dp_eps/dt is the printed derivative and the central difference of p_eps, 3/2 at t = 0."""
    eps = 0.01
    t = np.array([-0.05, -0.01, -2e-3, 2e-3, 0.01, 0.05])
    expected = np.where(t <= 0, 1.5 * np.exp(t / eps), 1.0 + 0.5 * np.exp(-t / eps))
    np.testing.assert_allclose(smoothed_l1_penalty_derivative(t, eps), expected, rtol=1e-14)
    h = 1e-7
    numeric = directional_difference(lambda s: smoothed_l1_penalty(s, eps), t, np.ones_like(t), h)
    np.testing.assert_allclose(smoothed_l1_penalty_derivative(t, eps), numeric, rtol=1e-6)
    np.testing.assert_allclose(smoothed_l1_penalty_derivative(np.array([-1e-14, 1e-14]), eps), 1.5, rtol=1e-10)


def test_penalty_does_not_overflow():
    """Far outside and far inside the feasible set the penalty stays finite."""
    with np.errstate(over="raise", invalid="raise", divide="raise"):
        values = smoothed_l1_penalty(np.array([-1e3, 1e3]), 1e-3)
        slopes = smoothed_l1_penalty_derivative(np.array([-1e3, 1e3]), 1e-3)
    np.testing.assert_allclose(values, [-2e-3, 1e3])
    np.testing.assert_allclose(slopes, [0.0, 1.0])


def test_tangent_basis_is_exact_null_space_when_blocks_have_full_row_rank():
    """Under-determined motion blocks: A N = 0 and N spans the whole null space of A."""
    rng = np.random.default_rng(0)
    A_design = rng.standard_normal((6, 2))
    blocks = [(np.arange(0, 3), slice(2, 7), rng.standard_normal((3, 5))),
              (np.arange(3, 6), slice(7, 11), rng.standard_normal((3, 4)))]
    A = np.zeros((6, 11))
    A[:, :2] = A_design
    for rows, cols, block in blocks:
        A[np.ix_(rows, np.arange(11)[cols])] = block
    N = tangent_basis(A_design, blocks, 11, np.ones(2, dtype=bool))
    assert np.abs(A @ N).max() < 1e-12
    assert np.linalg.matrix_rank(N) == 11 - np.linalg.matrix_rank(A)


def test_tangent_basis_is_least_squares_null_space_when_over_determined():
    """Over-determined blocks: A N is orthogonal to every motion block's range (least squares)."""
    rng = np.random.default_rng(1)
    A_design = rng.standard_normal((10, 2))
    block = rng.standard_normal((10, 4))
    N = tangent_basis(A_design, [(np.arange(10), slice(2, 6), block)], 6, np.array([True, False]))
    assert N.shape == (6, 1)
    np.testing.assert_array_equal(N[:2, 0], [1.0, 0.0])
    residual = A_design @ N[:2] + block @ N[2:]
    assert np.abs(block.T @ residual).max() < 1e-12


def test_projected_step_keeps_linearised_tracking_to_first_order(small):
    """The projected step satisfies A step ~ 0 (up to the spline fit's residual)."""
    _, nlp, x0, settings = small
    solver = _prepared(nlp, settings)
    grad, G = solver._gradient(nlp, x0)
    step = -solver._projected_direction(nlp, x0, grad, G)
    A = G[solver._equality_rows].toarray()
    assert np.linalg.norm(step) > 0
    assert np.linalg.norm(A @ step) < 1e-3 * np.linalg.norm(A, 2) * np.linalg.norm(step)
    assert grad @ step < 0  # a descent direction


def test_reprojection_returns_to_the_constraint_manifold(small):
    """After a design change, IK + fit brings the tracking error back to the fit's level."""
    _, nlp, x0, _ = small
    fit_level = max(np.abs(nlp.tracking_errors(x0, t)).max() for t in nlp.tasks)
    moved = x0.copy()
    moved[0] += 0.05  # joint2.y [m]: the old motion no longer reaches the path
    before = max(np.abs(nlp.tracking_errors(moved, t)).max() for t in nlp.tasks)
    after_x = reproject_motion(nlp, moved)
    after = max(np.abs(nlp.tracking_errors(after_x, t)).max() for t in nlp.tasks)
    np.testing.assert_array_equal(after_x[: nlp.n_design], moved[: nlp.n_design])
    assert before > 10 * fit_level
    assert after < 2 * fit_level


def test_torque_only_effort_equals_nlp_effort(small):
    """The line search's derivative-free effort is the NLP's effort."""
    _, nlp, x0, settings = small
    solver = _prepared(nlp, settings)
    assert solver._effort(nlp, x0) == pytest.approx(nlp.effort(x0), rel=1e-12)


def test_penalised_gradient_matches_finite_differences(tmp_path):
    """grad = J^T r + lambda sum p'(g_i) dg_i/dx (eq. 3.3.25) is the gradient of eq. 3.3.23."""
    path = write_small_2r(tmp_path, WITH_JOINT_LIMITS)
    nlp = CodesignNLP(load_problem(path))
    x0 = nlp.initial_guess()
    settings = dataclasses.replace(load_solver_settings(path), penalty_weight=10.0, penalty_smoothing=0.05)
    solver = _prepared(nlp, settings)
    assert solver._inequality_rows.size == 2 * len(nlp.tasks[0].times)
    assert solver._penalty(x0) != 0.0
    grad, _ = solver._gradient(nlp, x0)
    numeric = central_difference(lambda x: solver._effort(nlp, x) + solver._penalty(x), x0, step=1e-6)[0]
    np.testing.assert_allclose(grad, numeric, rtol=1e-5, atol=1e-5 * np.abs(numeric).max())


def test_solve_decreases_effort_and_records_history(small):
    """A solve lowers the effort monotonically, stays on the tracking manifold and logs every iterate."""
    _, nlp, x0, settings = small
    result = ProjectedGradientSolver(settings).solve(nlp, x0)
    assert result.solver == "pg"
    assert result.status in ("converged_gradient", "converged_relative_decrease", "step_size_collapsed", "max_iterations")
    assert result.effort_final < 0.8 * result.effort_initial
    objective = [h["objective"] for h in result.history]
    assert all(b <= a for a, b in zip(objective, objective[1:]))
    assert [h["iteration"] for h in result.history] == list(range(result.iterations + 1))
    for key in ("iteration", "effort", "time_s", "constraint_violation", "step_size"):
        assert all(key in h for h in result.history)
    assert result.history[-1]["constraint_violation"] < 5e-3  # the fit's level on this coarse spline
    lower, upper = nlp.bounds()
    assert np.all(result.x[: nlp.n_design] >= lower[: nlp.n_design])
    assert np.all(result.x[: nlp.n_design] <= upper[: nlp.n_design])
    assert result.jacobian_evaluations in (result.iterations, result.iterations + 1)  # one per accepted iterate
    json.dumps(result.history)


def test_iteration_limit_is_reported(small):
    """pg_max_iterations stops the run with status max_iterations and success False."""
    _, nlp, x0, settings = small
    result = ProjectedGradientSolver(dataclasses.replace(settings, pg_max_iterations=1)).solve(nlp, x0)
    assert (result.status, result.success, result.iterations) == ("max_iterations", False, 1)


def test_unreachable_start_returns_failure_without_raising(small):
    """A start design that cannot reach the path gives status infeasible_start, no exception."""
    _, nlp, x0, settings = small
    x = x0.copy()
    lower, _ = nlp.bounds()
    x[: nlp.n_design] = lower[: nlp.n_design]  # links 0.5 m and 1.0 m: the circle is out of reach
    result = ProjectedGradientSolver(settings).solve(nlp, x)
    assert (result.status, result.success) == ("infeasible_start", False)


def test_collapsing_step_returns_failure(small, monkeypatch):
    """Trials that always fail (as an unreachable IK does) end with status step_size_collapsed."""
    _, nlp, x0, settings = small
    solver = ProjectedGradientSolver(settings)
    monkeypatch.setattr(solver, "_trial", lambda *args: None)
    result = solver.solve(nlp, x0)
    assert (result.status, result.success, result.iterations) == ("step_size_collapsed", False, 0)
    assert result.effort_final == pytest.approx(result.effort_initial)


# ------------------------------------------------- projection against independent projectors
def _orthogonal_projection_reference(N: np.ndarray, grad: np.ndarray) -> np.ndarray:
    """Q Q^T grad with Q an orthonormal basis of range(N) (scipy.linalg.orth, SVD rank cut)."""
    if N.shape[1] == 0:
        return np.zeros_like(grad)
    Q = scipy.linalg.orth(N)
    return Q @ (Q.T @ grad)


def _random_basis(rng, n_rows: int, n_columns: int, rank: int, column_scales: tuple[float, float]) -> np.ndarray:
    """(n_rows, n_columns) matrix of the given rank, columns scaled log-uniformly in column_scales."""
    N = rng.standard_normal((n_rows, rank)) @ rng.standard_normal((rank, n_columns))
    low, high = np.log10(column_scales[0]), np.log10(column_scales[1])
    return N * 10.0 ** rng.uniform(low, high, n_columns)


BASIS_SHAPES = [  # (rows, columns, rank, column scales): tall, ill-scaled, rank-deficient, square, wide
    (12, 4, 4, (1.0, 1.0)),
    (12, 4, 4, (1e-3, 1e3)),
    (12, 5, 3, (1.0, 1.0)),
    (12, 5, 3, (1e-2, 1e2)),
    (7, 7, 7, (1.0, 1.0)),
    (7, 7, 4, (1.0, 1.0)),
    (5, 9, 5, (1.0, 1.0)),
    (5, 9, 2, (1.0, 1.0)),
    (6, 1, 1, (1e-4, 1e-4)),
]


@pytest.mark.parametrize("n_rows, n_columns, rank, scales", BASIS_SHAPES)
def test_projection_equals_orthogonal_projector_onto_the_basis_range(n_rows, n_columns, rank, scales):
    """_project(N, g) = N (N^T N)^-1 N^T g (eq. 3.3.24) equals Q Q^T g, Q = orth(N), for any rank and shape."""
    rng = np.random.default_rng(100 + 10 * n_rows + n_columns + rank)
    N = _random_basis(rng, n_rows, n_columns, rank, scales)
    for _ in range(3):
        grad = rng.standard_normal(n_rows) * 10.0 ** rng.uniform(-2, 2)
        projected = _project(N, grad)
        reference = _orthogonal_projection_reference(N, grad)
        np.testing.assert_allclose(projected, reference, rtol=0, atol=1e-9 * np.linalg.norm(grad))
        # the rest is orthogonal to range(N), the projection is idempotent
        assert np.abs(N.T @ (grad - projected)).max() <= 1e-9 * np.linalg.norm(grad) * np.abs(N).max()
        np.testing.assert_allclose(_project(N, projected), projected, rtol=0, atol=1e-9 * np.linalg.norm(grad))


def test_projection_depends_only_on_the_range_of_the_basis():
    """Replacing N by N C (C invertible) or appending dependent columns leaves N (N^T N)^-1 N^T g unchanged."""
    rng = np.random.default_rng(3)
    N = rng.standard_normal((10, 3))
    grad = rng.standard_normal(10)
    C = rng.standard_normal((3, 3)) + 3.0 * np.eye(3)
    dependent = np.hstack([N, N @ rng.standard_normal((3, 2))])
    expected = _project(N, grad)
    np.testing.assert_allclose(_project(N @ C, grad), expected, atol=1e-10)
    np.testing.assert_allclose(_project(dependent, grad), expected, atol=1e-10)
    np.testing.assert_allclose(_project(100.0 * N, grad), expected, atol=1e-10)


def test_projection_onto_null_space_of_equalities_matches_scipy_null_space():
    """With N = tangent_basis of an A with full row rank, P g equals g minus its least-squares part in range(A^T)."""
    rng = np.random.default_rng(4)
    A_design = rng.standard_normal((5, 2))
    blocks = [(np.arange(0, 2), slice(2, 6), rng.standard_normal((2, 4))),
              (np.arange(2, 5), slice(6, 11), rng.standard_normal((3, 5)))]
    A = np.zeros((5, 11))
    A[:, :2] = A_design
    for rows, cols, block in blocks:
        A[np.ix_(rows, np.arange(11)[cols])] = block
    N = tangent_basis(A_design, blocks, 11, np.ones(2, dtype=bool))
    null = scipy.linalg.null_space(A)
    grad = rng.standard_normal(11)
    by_null_space = null @ (null.T @ grad)
    by_least_squares = grad - A.T @ np.linalg.lstsq(A.T, grad, rcond=None)[0]
    np.testing.assert_allclose(_project(N, grad), by_null_space, atol=1e-12)
    np.testing.assert_allclose(_project(N, grad), by_least_squares, atol=1e-12)


def test_projection_of_an_empty_basis_is_zero():
    """No free direction: the projected gradient is zero."""
    np.testing.assert_array_equal(_project(np.zeros((4, 0)), np.ones(4)), np.zeros(4))


# --------------------------------------- the projected step on linear equalities (closed form)
@dataclasses.dataclass(frozen=True)
class _LinearChain:
    """A chain of a linear-equality NLP: what the PG solver reads of a task."""

    name: str
    offset: int
    n_variables: int
    force_offset: int = 0
    stance_samples: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0, dtype=int))

    @property
    def basis(self) -> tuple[np.ndarray]:
        """A value basis for the solver's fit matrices (unused by the projection)."""
        return (np.eye(self.n_variables),)


@dataclasses.dataclass(frozen=True)
class _LinearTrunk:
    """The trunk equation of a linear-equality NLP: its samples and chains."""

    n_samples: int
    chains: tuple[_LinearChain, ...]


@dataclasses.dataclass
class _LinearEqualityNLP:
    """The part of the NLP interface the PG solver's _prepare and _projected_direction read, for equalities A x = 0.

    Rows named ``<task>.tracking[j]`` (the task's rows touch the design and that task's
    motion only) and, with a trunk, ``trunk_equation[j]`` (6 per sample).
    """

    n_design: int
    tasks: list[_LinearChain]
    constraint_names: list[str]
    lower: np.ndarray
    upper: np.ndarray
    trunk_equations: tuple[_LinearTrunk, ...] = ()

    @property
    def n_variables(self) -> int:
        return self.lower.size

    @property
    def has_trunk_equation(self) -> bool:
        return bool(self.trunk_equations)

    @property
    def constraint_lower(self) -> np.ndarray:
        return np.zeros(len(self.constraint_names))

    @property
    def constraint_upper(self) -> np.ndarray:
        return np.zeros(len(self.constraint_names))

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        return self.lower, self.upper


def _projected_step(nlp: _LinearEqualityNLP, A: np.ndarray, x: np.ndarray, grad: np.ndarray) -> np.ndarray:
    """ProjectedGradientSolver._projected_direction on the linear NLP with constraint Jacobian A."""
    solver = ProjectedGradientSolver(settings=None)
    solver._prepare(nlp)
    return solver._projected_direction(nlp, x, grad, sp.csc_matrix(A))


def test_projected_step_in_closed_form_on_one_linear_equality():
    """h(x) = xi + c1 + c2 = 0: P g = g - a (a.g)/|a|^2; with xi on its bound, the projection onto (0, 1, -1)."""
    chain = _LinearChain("t", offset=1, n_variables=2)
    nlp = _LinearEqualityNLP(1, [chain], ["t.tracking[0]"], lower=np.array([-1.0, -9, -9]), upper=np.array([1.0, 9, 9]))
    A = np.array([[1.0, 1.0, 1.0]])
    grad = np.array([1.0, 1.0, 0.0])
    np.testing.assert_allclose(_projected_step(nlp, A, np.zeros(3), grad), [1 / 3, 1 / 3, -2 / 3], atol=1e-14)
    # xi = -1 on its lower bound, the step -P g = -1/3 pushes it out: xi is held, only (0, 1, -1) is left
    np.testing.assert_allclose(_projected_step(nlp, A, np.array([-1.0, 0, 0]), grad), [0.0, 0.5, -0.5], atol=1e-14)
    # on its upper bound the same step points inside: nothing is held
    np.testing.assert_allclose(_projected_step(nlp, A, np.array([1.0, 0, 0]), grad), [1 / 3, 1 / 3, -2 / 3], atol=1e-14)


def _block_structured_equalities(rng, n_design, chains, tracking_rows, n_samples=0, n_forces=0):
    """Random (A, names): per chain tracking rows on the design and its motion; 6 trunk rows per sample on all."""
    n_motion = sum(c.n_variables for c in chains)
    n = n_design + n_motion + n_forces
    rows, names = [], []
    for chain, m in zip(chains, tracking_rows):
        block = np.zeros((m, n))
        block[:, :n_design] = rng.standard_normal((m, n_design))
        block[:, chain.offset : chain.offset + chain.n_variables] = rng.standard_normal((m, chain.n_variables))
        rows.append(block)
        names += [f"{chain.name}.tracking[{j}]" for j in range(m)]
    for j in range(n_samples):
        rows.append(rng.standard_normal((6, n)))
        names += [f"trunk_equation[{6 * j + i}]" for i in range(6)]
    return np.vstack(rows), names


def test_projected_step_is_the_null_space_projection_of_full_row_rank_tracking():
    """Under-determined motion blocks: the step is g - A^T (A A^T)^-1 A g for the tracking Jacobian A."""
    rng = np.random.default_rng(5)
    chains = [_LinearChain("a", offset=2, n_variables=5), _LinearChain("b", offset=7, n_variables=4)]
    A, names = _block_structured_equalities(rng, 2, chains, tracking_rows=[3, 2])
    nlp = _LinearEqualityNLP(2, chains, names, lower=np.full(11, -10.0), upper=np.full(11, 10.0))
    for _ in range(3):
        grad = rng.standard_normal(11)
        expected = grad - A.T @ np.linalg.solve(A @ A.T, A @ grad)
        np.testing.assert_allclose(_projected_step(nlp, A, np.zeros(11), grad), expected, atol=1e-12)


def test_projected_step_is_the_least_squares_tangent_projection_when_over_determined():
    """Over-determined motion blocks: the step projects g onto span{(e_i, -A_k^+ A_xi e_i)} (thesis 3.3.24)."""
    rng = np.random.default_rng(6)
    chains = [_LinearChain("a", offset=2, n_variables=3)]
    A, names = _block_structured_equalities(rng, 2, chains, tracking_rows=[8])
    nlp = _LinearEqualityNLP(2, chains, names, lower=np.full(5, -10.0), upper=np.full(5, 10.0))
    tangent = np.vstack([np.eye(2), -np.linalg.pinv(A[:, 2:]) @ A[:, :2]])
    grad = rng.standard_normal(5)
    expected = tangent @ np.linalg.solve(tangent.T @ tangent, tangent.T @ grad)
    np.testing.assert_allclose(_projected_step(nlp, A, np.zeros(5), grad), expected, atol=1e-12)


def test_projected_step_with_a_trunk_equation_is_the_null_space_projection():
    """Tracking and trunk rows (forces in the trunk rows only): the step is the projection onto null(A)."""
    rng = np.random.default_rng(7)
    chains = tuple(
        _LinearChain(f"leg{k}", offset=2 + 3 * k, n_variables=3, force_offset=11 + 3 * k,
                     stance_samples=np.array([0]))
        for k in range(3)
    )
    A, names = _block_structured_equalities(rng, 2, chains, tracking_rows=[2, 2, 2], n_samples=1, n_forces=9)
    nlp = _LinearEqualityNLP(
        2, list(chains), names, lower=np.full(20, -10.0), upper=np.full(20, 10.0),
        trunk_equations=(_LinearTrunk(1, chains),),
    )
    null = scipy.linalg.null_space(A)
    assert null.shape[1] == 20 - 12
    grad = rng.standard_normal(20)
    np.testing.assert_allclose(_projected_step(nlp, A, np.zeros(20), grad), null @ (null.T @ grad), atol=1e-12)


# ------------------------------------------------- feasibility of the re-projection
SMALL_2R_WIDER_BAND = SMALL_2R.replace("tolerance = 1e-3", "tolerance = 1.5e-3")


@pytest.fixture(scope="module")
def small_feasible(tmp_path_factory):
    """The small 2-R problem with a 1.5e-3 m band: its 8-point spline can be inside it, the fit alone is not."""
    path = write_small_2r(tmp_path_factory.mktemp("pg_band"), SMALL_2R_WIDER_BAND)
    nlp = CodesignNLP(load_problem(path))
    return nlp, nlp.initial_guess(), load_solver_settings(path)


def _fit_only(nlp, x):
    """IK + least-squares fit without the band projection (bands opened while it runs)."""
    lower, upper = nlp.constraint_lower.copy(), nlp.constraint_upper.copy()
    try:
        nlp.constraint_lower[:], nlp.constraint_upper[:] = -np.inf, np.inf
        return reproject_motion(nlp, x)
    finally:
        nlp.constraint_lower[:], nlp.constraint_upper[:] = lower, upper


def test_solve_ends_feasible(small_feasible):
    """PG starts outside the band (the fit's overshoot) and ends inside it at every iterate (eq. 3.3.26)."""
    nlp, x0, settings = small_feasible
    assert nlp.constraint_violation(x0) > 1e-5
    result = ProjectedGradientSolver(settings).solve(nlp, x0)
    assert result.iterations > 0
    assert result.effort_final < result.effort_initial
    assert nlp.constraint_violation(result.x) <= 1e-6
    assert all(h["constraint_violation"] <= 1e-6 for h in result.history)


def test_band_projection_returns_inside_the_band(small_feasible):
    """After a design change, IK + fit leaves the band; the band projection brings it back, design unchanged."""
    nlp, x0, _ = small_feasible
    moved = x0.copy()
    moved[0] -= 0.05  # joint2.y [m]
    fit_only = _fit_only(nlp, moved)
    assert nlp.constraint_violation(fit_only) > 1e-5
    projected = project_motion_into_bands(nlp, fit_only)
    np.testing.assert_array_equal(projected[: nlp.n_design], moved[: nlp.n_design])
    assert nlp.constraint_violation(projected) <= 1e-9
    # the full re-projection does the same from the moved point
    assert nlp.constraint_violation(reproject_motion(nlp, moved)) <= 1e-9
    # a small correction: the control points move by far less than their own size
    assert np.abs(projected - fit_only).max() < 0.05 * np.abs(fit_only[nlp.n_design :]).max()


# ------------------------------------------------------------- legged NLP
@pytest.fixture(scope="module")
def reduced_legs(tmp_path_factory):
    """A 2 s, one-cycle Laikago gait with 31 control points and a 1e-3 m band: (nlp, x0, settings)."""
    from codesign_nlp.nlp.transcribe import transcribe

    path = write_reduced_legs(tmp_path_factory.mktemp("legs"))
    nlp = transcribe(load_problem(path))
    return nlp, nlp.initial_guess(), dataclasses.replace(load_solver_settings(path), pg_max_iterations=2)


def test_force_projection_solves_the_trunk_equation(reduced_legs):
    """With design and motion fixed, the projected forces satisfy the trunk equation and the pyramid."""
    nlp, x0, _ = reduced_legs
    x = x0.copy()
    for task in nlp.tasks:
        x[task.force_offset : task.force_offset + task.n_forces] *= 1.2  # off the trunk equation
    assert np.abs(nlp.base_equation(x)).max() > 1.0
    projected = project_forces(nlp, x)
    n_motion_end = min(t.force_offset for t in nlp.tasks)
    np.testing.assert_array_equal(projected[:n_motion_end], x[:n_motion_end])
    assert np.abs(nlp.base_equation(projected)).max() < 1e-8
    assert nlp.friction_margin(projected) > -1e-8


def test_pg_runs_on_the_legged_nlp(reduced_legs):
    """Two PG iterations on the legged NLP lower the effort and keep every constraint (trunk equation too)."""
    nlp, x0, settings = reduced_legs
    result = ProjectedGradientSolver(settings).solve(nlp, x0)
    assert result.status == "max_iterations" and result.iterations == 2
    assert result.effort_final < result.effort_initial
    assert np.abs(nlp.base_equation(result.x)).max() < 1e-8
    assert nlp.constraint_violation(result.x) <= 1e-6
    assert nlp.friction_margin(result.x) > -1e-8
    assert not np.array_equal(result.x[: nlp.n_design], x0[: nlp.n_design])
