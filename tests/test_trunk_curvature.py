"""Tests of the exact trunk-equation curvature (codesign_nlp.nlp.trunk_curvature)."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
import scipy.sparse as sp

from codesign_nlp.nlp.options import TranscriptionOptions
from codesign_nlp.nlp.robot import CodesignNLP
from codesign_nlp.nlp.trunk_curvature import base_wrench_casadi
from codesign_nlp.problem.load import load_problem
from finite_differences import directional_difference
from small_problems import write_reduced_free


@pytest.fixture(scope="module")
def reduced_free(tmp_path_factory):
    """The free-frame Laikago on a 2 s gait with the full constraint curvature, at a perturbed point."""
    nlp = CodesignNLP(load_problem(write_reduced_free(tmp_path_factory.mktemp("free"))), TranscriptionOptions("full"))
    x = nlp.initial_guess()
    rng = np.random.default_rng(3)
    x[: nlp.n_design] += 0.3 * rng.uniform(nlp.parametrization.lower, nlp.parametrization.upper)
    x[nlp.n_design :] += 1e-2 * rng.standard_normal(x.size - nlp.n_design)
    return nlp, x


def test_base_wrench_casadi_sums_to_the_trunk_equation(reduced_free):
    """The symbolic base wrenches of the legs plus the trunk's own terms equal equation (2) of the recursion."""
    nlp, x = reduced_free
    trunk = nlp.trunk_equations[0]
    xi, q, dq, ddq, f = (ca.SX.sym(name, size) for name, size in (("xi", nlp.n_design), ("q", 3), ("dq", 3),
                                                                 ("ddq", 3), ("f", 3)))
    a0, V, Rb = ca.SX.sym("a0", 6), ca.SX.sym("V", 6), ca.SX.sym("Rb", 3, 3)
    scenario = trunk.scenario
    h = trunk.trunk_terms(nlp.rule.base_inertia(nlp.design(x)))[0]
    for chain in trunk.chains:
        wrench = ca.Function("F0", [xi, q, dq, ddq, f, a0, V, Rb], [base_wrench_casadi(
            nlp.parametrization, nlp.design0, nlp.rule, chain, xi, q, dq, ddq, f, a0, V, Rb)])
        motion = nlp.motion(x, chain)
        forces = nlp.forces(x, chain)
        for j in range(trunk.n_samples):
            h[j] += np.asarray(wrench(x[: nlp.n_design], motion[0][j], motion[1][j], motion[2][j], forces[j],
                                      scenario.base_acceleration[j], scenario.base_velocity[j],
                                      scenario.base_rotation[j])).ravel()
    assert np.abs(h - nlp.base_equation(x)).max() < 1e-10 * (1.0 + np.abs(h).max())


def test_exact_curvature_equals_differences_of_the_analytic_jacobian(reduced_free):
    """The trunk curvature equals central differences of dh/dx^T lam_h along random directions
    (free design directions, motion, forces; the rows of fixed design variables are left out)."""
    nlp, x = reduced_free
    n, nk = nlp.n_variables, nlp.n_kinematic_rows
    lam_h = np.random.default_rng(4).standard_normal(nlp.constraint_lower.size - nk)
    keys = nlp._constraint_hessian_keys
    H = sp.csc_matrix((nlp.trunk_hessian_values(x, lam_h), (keys % n, keys // n)), shape=(n, n))
    H = H + sp.triu(H, 1).T
    fixed = np.flatnonzero(np.asarray(nlp.parametrization.lower) == np.asarray(nlp.parametrization.upper))
    assert fixed.size  # the foot rotations: left out of the curvature, as Ipopt fixes them
    for seed in range(3):
        v = np.random.default_rng(seed).standard_normal(n)
        v[fixed] = 0.0
        expected = directional_difference(lambda y: nlp.base_equation_jacobian(y).T @ lam_h, x, v, 1e-5)
        error = H @ v - expected
        error[fixed] = 0.0
        assert np.abs(error).max() < 1e-6 * np.abs(expected).max()


def test_full_curvature_is_the_kinematic_plus_the_trunk_part(reduced_free):
    """constraint_hessian_values with "full" is the kinematic Hessian plus the trunk curvature, on one sparsity."""
    nlp, x = reduced_free
    lam = np.random.default_rng(5).standard_normal(nlp.constraint_lower.size)
    total = nlp.constraint_hessian_values(x, lam)
    trunk = nlp.trunk_hessian_values(x, lam[nlp.n_kinematic_rows :])
    kinematic = np.zeros_like(total)
    kinematic[nlp._kinematic_targets] = nlp.kinematic_hessian_values(x, lam)
    np.testing.assert_allclose(total, kinematic + trunk, rtol=1e-12, atol=1e-12 * np.abs(total).max())
    H = nlp.constraint_hessian_function(x, lam)
    np.testing.assert_array_equal(np.asarray(H.nonzeros()), total)
