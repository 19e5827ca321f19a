"""Tests of codesign_nlp.model.bspline (thesis eqs. 3.2.8-3.2.14)."""

import numpy as np
import pytest
from scipy.interpolate import BSpline

from codesign_nlp.model.bspline import ClampedBSpline, design_matrix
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


# ------------------------------------------------ every derivative order against independent references
DEGREES = [1, 2, 3, 4, 5]
DURATIONS = [1.0, 2.5, 0.4]


def _clamped_uniform_knots(degree: int, n_control: int, duration: float) -> np.ndarray:
    """degree + 1 knots at 0 and at the duration, uniform interior knots (written out, not from the module)."""
    n_intervals = n_control - degree
    interior = [duration * i / n_intervals for i in range(1, n_intervals)]
    return np.array([0.0] * (degree + 1) + interior + [duration] * (degree + 1))


def _cox_de_boor(knots: np.ndarray, degree: int, t: float, derivative: int) -> np.ndarray:
    """All basis functions' derivative of order ``derivative`` at t by the Cox-de Boor recursion (eq. 3.2.9).

    Degree 0: the indicator of the knot span holding t (right-continuous; at the
    last knot the last non-empty span, so the basis is continuous from the left
    there). Derivatives by ``N'_{i,k} = k N_{i,k-1} / (u_{i+k} - u_i) - k N_{i+1,k-1} / (u_{i+k+1} - u_{i+1})``
    (eq. 3.2.11), values by the usual convex-combination recursion, 0/0 = 0.
    Slow (one recursion per time); an independent reference for a few times.
    """
    u = np.asarray(knots, dtype=float)
    spans = [i for i in range(len(u) - 1) if u[i] < u[i + 1] and u[i] <= t]
    span = max(spans)

    def ratio(a: float, b: float) -> float:
        return 0.0 if b == 0.0 else a / b

    def basis(k: int, d: int) -> np.ndarray:
        n = len(u) - k - 1
        if k == 0:
            out = np.zeros(n)
            if d == 0:
                out[span] = 1.0
            return out
        lower = basis(k - 1, d - 1 if d > 0 else 0)
        out = np.zeros(n)
        for i in range(n):
            left, right = lower[i], lower[i + 1]
            if d > 0:
                out[i] = k * ratio(left, u[i + k] - u[i]) - k * ratio(right, u[i + k + 1] - u[i + 1])
            else:
                out[i] = (ratio((t - u[i]) * left, u[i + k] - u[i])
                          + ratio((u[i + k + 1] - t) * right, u[i + k + 1] - u[i + 1]))
        return out

    return basis(degree, derivative)


def _check_times(spline: ClampedBSpline, seed: int) -> np.ndarray:
    """End points, every distinct knot and random times strictly inside the knot spans [s]."""
    rng = np.random.default_rng(seed)
    knots = np.unique(spline.knots)
    inside = rng.uniform(knots[:-1], knots[1:])
    return np.concatenate([[0.0, spline.duration], knots, inside])


@pytest.mark.parametrize("duration", DURATIONS)
@pytest.mark.parametrize("degree", DEGREES)
def test_every_derivative_order_matches_cox_de_boor(degree, duration):
    """basis(t, d) equals the Cox-de Boor recursion for d = 0..degree at the ends, at every knot and inside."""
    n_control = degree + 5
    spline = ClampedBSpline(degree, n_control, duration)
    np.testing.assert_allclose(spline.knots, _clamped_uniform_knots(degree, n_control, duration), rtol=0,
                               atol=1e-14 * duration)
    knots = spline.knots  # the same up to rounding; the module's, so that t at a knot is on the same side of it
    times = _check_times(spline, seed=10 * degree)
    for d in range(degree + 1):
        expected = np.array([_cox_de_boor(knots, degree, t, d) for t in times])
        scale = np.abs(expected).max()
        assert scale > 0.0
        np.testing.assert_allclose(spline.basis(times, d), expected, rtol=0, atol=1e-10 * scale, err_msg=f"d = {d}")


@pytest.mark.parametrize("duration", DURATIONS)
@pytest.mark.parametrize("degree", DEGREES)
def test_derivative_of_order_degree_plus_one_is_zero(degree, duration):
    """The (degree + 1)-th derivative (and higher) vanishes everywhere, ends and knots included."""
    spline = ClampedBSpline(degree, degree + 5, duration)
    times = _check_times(spline, seed=1)
    for d in (degree + 1, degree + 2):
        basis = spline.basis(times, d)
        assert basis.shape == (times.size, degree + 5)
        assert not basis.any()


@pytest.mark.parametrize("duration", DURATIONS)
@pytest.mark.parametrize("degree", DEGREES)
def test_spline_reproduces_polynomials_and_their_derivatives(degree, duration):
    """A polynomial of the spline's degree is fitted exactly; every derivative d <= degree is the polynomial's."""
    rng = np.random.default_rng(degree)
    spline = ClampedBSpline(degree, degree + 4, duration)
    polynomial = np.polynomial.Polynomial(rng.standard_normal(degree + 1), domain=[0.0, duration], window=[-1.0, 1.0])
    samples = np.linspace(0.0, duration, 4 * (degree + 4))
    control = spline.fit(samples, polynomial(samples))
    times = _check_times(spline, seed=2)
    for d in range(degree + 2):
        expected = polynomial.deriv(d)(times)
        scale = max(1.0, np.abs(polynomial.deriv(d)(samples)).max())
        np.testing.assert_allclose(spline.evaluate(control, times, d), expected, rtol=0, atol=1e-8 * scale,
                                   err_msg=f"d = {d}")


@pytest.mark.parametrize("duration", DURATIONS)
@pytest.mark.parametrize("degree", DEGREES)
def test_end_slopes_of_a_clamped_spline(degree, duration):
    """theta'(0) = k (c_2 - c_1) / u_{k+2} and theta'(T) = k (c_n - c_{n-1}) / (T - u_n), in 1/s."""
    rng = np.random.default_rng(3)
    n_control = degree + 3
    spline = ClampedBSpline(degree, n_control, duration)
    c = rng.standard_normal(n_control)
    first_interior = spline.knots[degree + 1]
    last_interior = spline.knots[n_control - 1]
    start, end = spline.evaluate(c, [0.0, duration], 1)
    assert start == pytest.approx(degree * (c[1] - c[0]) / first_interior, rel=1e-10)
    assert end == pytest.approx(degree * (c[-1] - c[-2]) / (duration - last_interior), rel=1e-10)


@pytest.mark.parametrize("duration", [2.5, 0.4])
@pytest.mark.parametrize("degree", DEGREES)
def test_time_scaling_of_derivatives(degree, duration):
    """On [0, T] the d-th derivative is the unit-duration one at t / T divided by T^d."""
    long, unit = ClampedBSpline(degree, degree + 6, duration), ClampedBSpline(degree, degree + 6, 1.0)
    knots = np.unique(long.knots)
    inside = np.random.default_rng(4).uniform(knots[:-1], knots[1:])  # off the knots: d = degree jumps there
    times = np.concatenate([[0.0, duration], inside])
    for d in range(degree + 1):
        expected = unit.basis(times / duration, d) / duration**d
        np.testing.assert_allclose(long.basis(times, d), expected, rtol=0, atol=1e-10 * np.abs(expected).max(),
                                   err_msg=f"d = {d}")


@pytest.mark.parametrize("degree", DEGREES)
def test_derivatives_match_time_differences_for_every_degree(degree):
    """On a 2.5 s spline, basis(t, d) is the central time difference of basis(t, d - 1) inside the spans."""
    spline = ClampedBSpline(degree, degree + 6, 2.5)
    knots = np.unique(spline.knots)
    rng = np.random.default_rng(5)
    times = rng.uniform(knots[:-1] + 0.01, knots[1:] - 0.01)
    h = 1e-6
    for d in range(1, degree + 1):
        numeric = (spline.basis(times + h, d - 1) - spline.basis(times - h, d - 1)) / (2 * h)
        scale = np.abs(numeric).max()
        np.testing.assert_allclose(spline.basis(times, d), numeric, rtol=0, atol=1e-5 * scale, err_msg=f"d = {d}")


@pytest.mark.parametrize("degree", [1, 2, 3, 5])
@pytest.mark.parametrize("n_control, duration", [(8, 1.0), (25, 4.0), (121, 8.0)])
def test_knot_insertion_reproduces_the_spline_exactly(degree, n_control, duration):
    """Knot insertion onto the refined basis gives the same curve and derivatives (1e-12 relative) at every point."""
    if n_control < degree + 1:
        pytest.skip("too few control points")
    coarse = ClampedBSpline(degree, n_control, duration)
    fine = coarse.refined()
    assert fine.n_control == 2 * n_control - degree
    assert np.setdiff1d(np.round(coarse.knots, 12), np.round(fine.knots, 12)).size == 0  # nested
    c = np.random.default_rng(degree + n_control).normal(size=(n_control, 3))
    refined = coarse.insert_knots(c, fine)
    times = np.concatenate([np.linspace(0.0, duration, 4001), fine.knots, coarse.greville_abscissae])
    for derivative in range(degree + 1):
        before, after = coarse.evaluate(c, times, derivative), fine.evaluate(refined, times, derivative)
        scale = max(1.0, np.abs(before).max())
        assert np.abs(after - before).max() <= 1e-12 * scale, derivative


@pytest.mark.parametrize("degree", [1, 2, 3, 4, 5])
@pytest.mark.parametrize("n_control", [6, 7, 30])
def test_knot_insertion_equals_one_knot_at_a_time(degree, n_control):
    """The all-at-once insertion gives scipy's one-knot-at-a-time (Boehm) control points to 1e-13, twice refined."""
    coarse = ClampedBSpline(degree, n_control, 2.5)
    target = coarse.refined().refined()
    c = np.random.default_rng(degree * n_control).normal(size=(n_control, 2))
    spline = BSpline(coarse.knots, c, degree)
    new = ~np.isclose(target.knots[:, None], coarse.knots[None, :], rtol=0, atol=1e-9).any(axis=1)
    for u in target.knots[new]:
        spline = spline.insert_knot(float(u))
    np.testing.assert_allclose(coarse.insert_knots(c, target), spline.c[: target.n_control], rtol=0, atol=1e-13)


def test_knot_insertion_over_several_levels_and_one_dimensional_control_points():
    """Refining twice in a row is exact too, and (n_control,) control points keep their shape."""
    coarse = ClampedBSpline(3, 9, 2.0)
    c = np.random.default_rng(3).normal(size=9)
    once = coarse.refined()
    twice = once.refined()
    refined = once.insert_knots(coarse.insert_knots(c, once), twice)
    assert refined.shape == (twice.n_control,)
    times = np.linspace(0.0, 2.0, 1001)
    np.testing.assert_allclose(twice.evaluate(refined, times), coarse.evaluate(c, times), rtol=0, atol=1e-12)


def test_knot_insertion_refuses_a_target_that_is_not_nested():
    """A target basis whose knots do not contain the spline's, or of another degree, is an InputShapeError."""
    coarse = ClampedBSpline(3, 8, 1.0)
    c = np.zeros((8, 2))
    with pytest.raises(InputShapeError, match="not nested"):
        coarse.insert_knots(c, ClampedBSpline(3, 10, 1.0))
    with pytest.raises(InputShapeError, match="keeps the degree and duration"):
        coarse.insert_knots(c, ClampedBSpline(2, 13, 1.0))
    with pytest.raises(InputShapeError, match="control_points must have shape"):
        coarse.insert_knots(np.zeros((7, 2)), coarse.refined())


@pytest.mark.parametrize("degree", [0, 1, 2, 3, 5])
@pytest.mark.parametrize("n_control", [6, 7, 41])
def test_design_matrix_equals_scipy(degree, n_control):
    """The vectorised de Boor recursion gives scipy's BSpline.design_matrix to 1e-15 (knots and both ends too)."""
    if n_control < degree + 1:
        pytest.skip("too few control points")
    knots = np.concatenate([np.zeros(degree), np.linspace(0.0, 3.0, n_control - degree + 1), np.full(degree, 3.0)])
    times = np.concatenate([np.random.default_rng(n_control).uniform(0.0, 3.0, 200), knots])
    ours = design_matrix(times, knots, degree)
    assert ours.shape == (times.size, n_control) and ours.getnnz(axis=1).max() == degree + 1
    np.testing.assert_allclose(ours.toarray(), BSpline.design_matrix(times, knots, degree).toarray(), rtol=0,
                               atol=1e-15)
