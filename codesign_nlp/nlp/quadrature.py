"""Quadrature rules of the effort integral ``1/2 int_0^T tau^T tau dt``.

Every rule is a set of points ``t_q`` with weights ``w_q`` [s], so that
``int f dt ~ sum_q w_q f(t_q)``; the NLP evaluates the torques at the points
and stacks the residual ``r_q = sqrt(weight w_q) tau(t_q)``:

* ``"samples"``: the thesis's rule (eq. 3.3.22), the samples with ``w_q =
  Delta t`` (both end points counted in full);
* ``"gauss"``: Gauss-Legendre with :data:`GAUSS_POINTS` points on every knot
  span of the joint B-spline (the motion is a polynomial there, so the
  torques are smooth inside a span and the rule converges fast);
* the dense check: the trapezoid rule on the grid ``Delta t / 20``
  (:data:`DENSE_SUBDIVISIONS`), reported as ``effort_dense``.

How many Gauss points: on a knot span the joint motion is a polynomial but the
torque is not (sines and cosines of the angles, products of velocities), so
no rule is exact; measured relative error of ``int tau^T tau`` against 16
points per span (cubic splines)::

    points per span           1       2       3       4       5
    spatial_3r_helix optimum  5.4e-4  9.2e-7  7.1e-9  3.2e-11 4.2e-14
    planar_2r (3 tasks) x0    4.0e-3  2.9e-6  7.1e-11 1.6e-13 4.0e-16

Two points miss 1e-6 on the 2-R arm; three meet it with a margin of ~140;
:data:`GAUSS_POINTS` = 4 keeps a margin of ~3e4 (for iterates with larger
accelerations than these) and costs about as many dynamics evaluations as
the samples (4 x 22 spans = 88 points against 81 samples for a 2-R task).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = [
    "DENSE_SUBDIVISIONS",
    "GAUSS_POINTS",
    "QuadratureRule",
    "dense_rule",
    "gauss_rule",
    "sample_rule",
]

GAUSS_POINTS = 4
"""Gauss-Legendre points per knot span of the ``"gauss"`` rule."""

DENSE_SUBDIVISIONS = 20
"""The dense check's trapezoid step is ``Delta t / DENSE_SUBDIVISIONS``."""


@dataclass(frozen=True)
class QuadratureRule:
    """Points and weights of one quadrature of ``int_0^T f dt``.

    Attributes:
        name: ``"samples"``, ``"gauss"`` or ``"dense"``.
        times: (M,) points t_q [s], increasing.
        weights: (M,) weights w_q [s], summing to T.
    """

    name: str
    times: np.ndarray
    weights: np.ndarray

    def integrate(self, values: np.ndarray) -> float:
        """``sum_q w_q f_q`` of (M,) values f_q."""
        return float(np.asarray(values, dtype=float) @ self.weights)


def sample_rule(times: np.ndarray, dt: float) -> QuadratureRule:
    """The thesis's ``Delta t sum_j f(t_j)`` over the samples (eq. 3.3.22)."""
    times = np.asarray(times, dtype=float)
    return QuadratureRule("samples", times, np.full(times.size, float(dt)))


def gauss_rule(knots: np.ndarray, n_points: int = GAUSS_POINTS) -> QuadratureRule:
    """Gauss-Legendre with ``n_points`` points on every non-empty knot span.

    Exact for polynomials of degree ``2 n_points - 1`` on every span.

    Args:
        knots: The B-spline's knot vector [s] (repeated end knots allowed).
        n_points: Points per span, >= 1.
    """
    breaks = np.unique(np.asarray(knots, dtype=float))
    nodes, weights = np.polynomial.legendre.leggauss(int(n_points))
    lo, hi = breaks[:-1, None], breaks[1:, None]
    times = 0.5 * (lo + hi) + 0.5 * (hi - lo) * nodes[None, :]
    return QuadratureRule("gauss", times.ravel(), (0.5 * (hi - lo) * weights[None, :]).ravel())


def dense_rule(duration: float, dt: float, subdivisions: int = DENSE_SUBDIVISIONS) -> QuadratureRule:
    """The trapezoid rule on the grid of step ``dt / subdivisions`` over ``[0, duration]``."""
    n = int(round(duration / dt)) * int(subdivisions)
    times = np.linspace(0.0, float(duration), n + 1)
    weights = np.full(n + 1, duration / n)
    weights[[0, -1]] *= 0.5
    return QuadratureRule("dense", times, weights)
