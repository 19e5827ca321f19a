"""Tests of the effort quadrature rules (codesign_nlp.nlp.quadrature)."""

from __future__ import annotations

import numpy as np
import pytest

from codesign_nlp.model.bspline import ClampedBSpline
from codesign_nlp.nlp.quadrature import GAUSS_POINTS, dense_rule, gauss_rule, sample_rule


@pytest.mark.parametrize("n_points", [1, 2, 3, GAUSS_POINTS])
def test_gauss_rule_integrates_polynomials_of_degree_2n_minus_1_exactly(n_points):
    """On every knot span the rule is exact for polynomials of degree 2 n - 1 (piecewise, so over [0, T])."""
    knots = ClampedBSpline(3, 9, 2.5).knots
    rule = gauss_rule(knots, n_points)
    coefficients = np.random.default_rng(n_points).standard_normal(2 * n_points)
    poly = np.polynomial.Polynomial(coefficients)
    exact = poly.integ()(2.5) - poly.integ()(0.0)
    assert rule.integrate(poly(rule.times)) == pytest.approx(exact, rel=1e-12, abs=1e-12)


def test_gauss_rule_misses_degree_2n():
    """One degree more is not integrated exactly (the rule is not trivially exact)."""
    rule = gauss_rule(np.array([0.0, 1.0]), 2)
    assert abs(rule.integrate(rule.times**4) - 0.2) > 1e-3


def test_gauss_points_lie_inside_their_spans():
    """Every span holds exactly n points, all strictly inside it, and the weights sum to T."""
    knots = ClampedBSpline(3, 7, 4.0).knots
    breaks = np.unique(knots)
    rule = gauss_rule(knots, 3)
    counts = np.histogram(rule.times, bins=breaks)[0]
    assert np.all(counts == 3)
    assert not np.isin(rule.times, breaks).any()
    assert rule.weights.sum() == pytest.approx(4.0, rel=1e-14)


def test_sample_rule_is_the_thesis_sum():
    """The sample rule weighs every sample (both ends included) by Delta t (eq. 3.3.22)."""
    times = np.linspace(0.0, 1.0, 11)
    rule = sample_rule(times, 0.1)
    assert rule.integrate(np.ones(11)) == pytest.approx(1.1)


def test_dense_rule_is_the_trapezoid_on_dt_over_20():
    """The dense check has step dt / 20 and integrates linear functions exactly."""
    rule = dense_rule(2.0, 0.1)
    assert np.diff(rule.times) == pytest.approx(np.full(400, 0.005))
    assert rule.integrate(3.0 * rule.times + 1.0) == pytest.approx(8.0, rel=1e-13)
