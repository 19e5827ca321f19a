"""Tests of the effort's residual curvature (codesign_nlp.nlp.effort_curvature)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import scipy.sparse as sp

from codesign_nlp.exceptions import ProblemFileError, TranscriptionError
from codesign_nlp.nlp.options import TranscriptionOptions
from codesign_nlp.nlp.robot import CodesignNLP
from codesign_nlp.problem.load import load_problem, load_transcription_options
from finite_differences import directional_difference
from small_problems import SMALL_2R, write_reduced_free, write_small_2r

ACTUATOR_FILE = Path(__file__).resolve().parents[1] / "problems" / "laikago_actuators_energy.toml"


def _perturbed(nlp: CodesignNLP, seed: int) -> np.ndarray:
    """The initial guess moved inside the design box and along the motion and forces."""
    x = nlp.initial_guess()
    rng = np.random.default_rng(seed)
    free = np.asarray(nlp.parametrization.lower) < np.asarray(nlp.parametrization.upper)
    x[: nlp.n_design] += 0.3 * free * rng.uniform(nlp.parametrization.lower, nlp.parametrization.upper)
    x[nlp.n_design :] += 1e-2 * rng.standard_normal(x.size - nlp.n_design)
    return x


def _exact_hessian(nlp: CodesignNLP, x: np.ndarray) -> sp.csc_matrix:
    """``J_r^T J_r`` plus the residual curvature, as a full symmetric sparse matrix."""
    n = nlp.n_variables
    keys = nlp._constraint_hessian_keys
    S = sp.csc_matrix((nlp.objective_curvature_values(x), (keys % n, keys // n)), shape=(n, n))
    J = nlp.residual_and_jacobian(x)[1]
    return J.T @ J + S + sp.triu(S, 1).T


def _check_against_gradient_differences(nlp: CodesignNLP, x: np.ndarray, fixed: np.ndarray) -> None:
    """H v equals central differences of the gradient J_r^T r along random directions."""
    H = _exact_hessian(nlp, x)

    def gradient(y):
        r, J = nlp.residual_and_jacobian(y)
        return J.T @ r

    for seed in range(3):
        v = np.random.default_rng(seed).standard_normal(nlp.n_variables)
        v[fixed] = 0.0
        expected = directional_difference(gradient, x, v, 1e-5)
        error = H @ v - expected
        error[fixed] = 0.0
        assert np.abs(error).max() < 1e-6 * np.abs(expected).max()


@pytest.fixture(scope="module")
def small_2r(tmp_path_factory):
    """The small 2-R problem with the exact objective curvature."""
    return CodesignNLP(load_problem(write_small_2r(tmp_path_factory.mktemp("2r"))),
                       TranscriptionOptions(objective_curvature="exact"))


def test_arm_hessian_equals_differences_of_the_gradient(small_2r):
    """On a fixed-base arm, Gauss-Newton plus the residual curvature is the effort's Hessian (central differences)."""
    _check_against_gradient_differences(small_2r, _perturbed(small_2r, 1), np.zeros(0, dtype=int))


def test_legged_hessian_equals_differences_of_the_gradient(tmp_path):
    """On the free-frame Laikago (design, motion and stance forces), the exact objective Hessian equals
    central differences of its gradient; fixed design variables are left out, as Ipopt fixes them."""
    nlp = CodesignNLP(load_problem(write_reduced_free(tmp_path)), TranscriptionOptions("full", "exact"))
    fixed = np.flatnonzero(np.asarray(nlp.parametrization.lower) == np.asarray(nlp.parametrization.upper))
    assert nlp.has_contacts and fixed.size
    _check_against_gradient_differences(nlp, _perturbed(nlp, 2), fixed)


def test_gauss_newton_has_no_objective_curvature(tmp_path):
    """With the default option the residual curvature is absent and its values are zero."""
    nlp = CodesignNLP(load_problem(write_small_2r(tmp_path)))
    assert not nlp.has_objective_curvature
    assert not np.any(nlp.objective_curvature_values(nlp.initial_guess()))


def test_curvature_is_nonzero_where_torques_are(small_2r):
    """The residual curvature is not identically zero at a point with nonzero torques (the option does something)."""
    x = _perturbed(small_2r, 3)
    assert np.abs(small_2r.objective_curvature_values(x)).max() > 1e-3


def test_exact_curvature_with_actuators_is_refused():
    """Actuator rows are not joint torques: the exact objective curvature is refused with a clear error."""
    with pytest.raises(TranscriptionError, match="objective_curvature.*actuators"):
        CodesignNLP(load_problem(ACTUATOR_FILE), TranscriptionOptions(objective_curvature="exact"))


def test_unknown_objective_curvature_names_the_key(tmp_path):
    """A problem file with an unknown objective_curvature fails naming the key."""
    path = write_small_2r(tmp_path, SMALL_2R + '\n[transcription]\nobjective_curvature = "newton"\n')
    with pytest.raises(ProblemFileError, match="objective_curvature"):
        load_transcription_options(path)
