"""Tests of codesign_nlp.model.bspline (thesis eqs. 3.2.8-3.2.14)."""

import numpy as np
import pytest

from codesign_nlp.model.bspline import ClampedBSpline
from codesign_nlp.exceptions import InputShapeError
from finite_differences import central_difference


@pytest.mark.parametrize("degree", [1, 2, 3, 5])
def test_basis_sums_to_one(degree):
    """The basis is a partition of unity on [0, T], end points included."""
    spline = ClampedBSpline(degree, degree + 7, 2.5)
    times = np.concatenate([np.linspace(0.0, 2.5, 101), [2.5]])
    N = spline.basis(times)
    assert N.shape == (102, degree + 7)
    np.testing.assert_allclose(N.sum(axis=1), 1.0, atol=1e-12)
    assert np.all(N >= -1e-15)


def test_clamped_end_points():
    """The spline starts at the first control point and ends at the last one."""
    rng = np.random.default_rng(0)
    spline = ClampedBSpline(3, 9, 4.0)
    c = rng.normal(size=(9, 2))
    values = spline.evaluate(c, [0.0, 4.0])
    np.testing.assert_allclose(values, c[[0, -1]], atol=1e-12)


@pytest.mark.parametrize("derivative", [1, 2, 3])
def test_derivatives_match_finite_differences(derivative):
    """basis(t, d) equals the central difference of basis(t, d - 1) at interior times."""
    spline = ClampedBSpline(4, 10, 3.0)
    rng = np.random.default_rng(1)
    times = rng.uniform(0.05, 2.95, size=7)
    for t in times:
        fd = central_difference(lambda x: spline.basis(x, derivative - 1), np.array([t]), 1e-6)
        np.testing.assert_allclose(spline.basis([t], derivative)[0], fd[:, 0], rtol=1e-5, atol=1e-5)


def test_derivative_above_degree_is_zero():
    """Derivatives of order higher than the degree vanish."""
    spline = ClampedBSpline(2, 5, 1.0)
    assert not spline.basis(np.linspace(0, 1, 5), derivative=3).any()


def test_fit_reproduces_a_spline_exactly():
    """Least squares on samples of a spline returns its control points (eq. 3.2.14)."""
    rng = np.random.default_rng(2)
    spline = ClampedBSpline(3, 12, 4.0)
    c = rng.normal(size=(12, 3))
    times = np.linspace(0.0, 4.0, 81)
    samples = spline.evaluate(c, times)
    np.testing.assert_allclose(spline.fit(times, samples), c, atol=1e-10)
    np.testing.assert_allclose(spline.fit(times, samples[:, 0]), c[:, 0], atol=1e-10)


def test_knots_and_greville():
    """Knots are clamped and uniform; Greville abscissae span [0, T]."""
    spline = ClampedBSpline(3, 7, 2.0)
    np.testing.assert_allclose(spline.knots, [0, 0, 0, 0, 0.5, 1.0, 1.5, 2, 2, 2, 2])
    g = spline.greville_abscissae
    assert g[0] == 0.0 and g[-1] == 2.0 and np.all(np.diff(g) > 0)


def test_too_few_control_points_raise():
    """n_control < degree + 1 raises InputShapeError naming n_control."""
    with pytest.raises(InputShapeError, match="n_control"):
        ClampedBSpline(3, 3, 1.0)


def test_bad_duration_and_times_raise():
    """A non-positive duration or times outside [0, T] raise InputShapeError."""
    with pytest.raises(InputShapeError, match="duration"):
        ClampedBSpline(3, 5, 0.0)
    spline = ClampedBSpline(3, 5, 1.0)
    with pytest.raises(InputShapeError, match="times"):
        spline.basis([1.5])


def test_fit_with_too_few_samples_raises():
    """Fewer samples than control points cannot determine the fit."""
    spline = ClampedBSpline(3, 8, 1.0)
    with pytest.raises(InputShapeError, match="control points"):
        spline.fit(np.linspace(0, 1, 4), np.zeros(4))


def test_evaluate_checks_control_point_rows():
    """Control points with the wrong number of rows raise InputShapeError."""
    spline = ClampedBSpline(3, 8, 1.0)
    with pytest.raises(InputShapeError, match="control_points"):
        spline.evaluate(np.zeros((7, 2)), [0.5])
