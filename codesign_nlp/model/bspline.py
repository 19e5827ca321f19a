"""Clamped uniform B-splines for joint trajectories (thesis section 3.2.2).

A trajectory ``theta(t) in R^dof`` on ``[0, duration]`` is a weighted sum of
``n_control`` control points (thesis eq. 3.2.8)::

    theta(t) = sum_{i=1}^{n_c} N_{i,p}(t) c_i,

and its time derivatives use the derivatives of the basis functions
(eqs. 3.2.10-3.2.11), so that ``theta``, ``dtheta/dt`` and ``d2theta/dt2`` are
linear in the control points (eq. 3.2.12): ``delta theta(t) = N(t) delta c``.

Order versus degree: the thesis calls ``p = n_k - n_c`` the *order* (degree
``p - 1``; the basis is ``C^{p-2}``) in eqs. 3.2.8-3.2.9 but uses ``p`` as the
degree in the derivative formula 3.2.11. Here ``degree`` is always the
polynomial degree ``k`` (scipy's ``k``): a cubic spline has ``degree = 3``,
order 4, ``n_control + degree + 1`` knots and is ``C^{degree-1}`` at the
interior knots.

The knots are clamped and uniform: ``degree + 1`` knots at 0, equally spaced
interior knots, ``degree + 1`` knots at ``duration``, so the spline starts at
the first control point and ends at the last one. The basis functions and
their derivatives come from :class:`scipy.interpolate.BSpline` (de Boor's
recursion, eq. 3.2.9); the end point ``t = duration`` is included.

Refinement (:meth:`ClampedBSpline.refined`, :meth:`ClampedBSpline.insert_knots`):
halving every knot span gives ``2 (n_c - k)`` spans and ``n_c' = 2 n_c - k``
control points; the old knot vector is a subset of the new one, so the old
curve is exactly a spline on the new knots. Its control points follow by
Boehm's knot insertion (one knot ``u*`` in span ``[u_l, u_{l+1})``: ``c'_i =
a_i c_i + (1 - a_i) c_{i-1}``, ``a_i = (u* - u_i) / (u_{i+k} - u_i)`` for ``l - k
+ 1 <= i <= l``), here :meth:`scipy.interpolate.BSpline.insert_knot`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.interpolate import BSpline

from codesign_nlp.exceptions import InputShapeError

__all__ = [
    "ClampedBSpline",
]

_TIME_TOLERANCE = 1e-9  # relative to the duration: times this close to [0, T] are clipped
_KNOT_TOLERANCE = 1e-9  # relative to the duration: knots this close are the same knot


@dataclass(frozen=True)
class ClampedBSpline:
    """A clamped uniform B-spline basis on ``[0, duration]``.

    Attributes:
        degree: Polynomial degree k >= 1 (3 = cubic; the thesis's order is
            ``degree + 1``).
        n_control: Number of control points n_c >= degree + 1.
        duration: Length t_f of the time interval [s], > 0.

    Raises:
        InputShapeError: a non-integer or too small ``degree`` or
            ``n_control``, or a non-positive ``duration``.
    """

    degree: int
    n_control: int
    duration: float

    def __post_init__(self) -> None:
        if isinstance(self.degree, bool) or int(self.degree) != self.degree or self.degree < 1:
            raise InputShapeError(f"degree must be an integer >= 1, got {self.degree!r}")
        if isinstance(self.n_control, bool) or int(self.n_control) != self.n_control:
            raise InputShapeError(f"n_control must be an integer, got {self.n_control!r}")
        if self.n_control < self.degree + 1:
            raise InputShapeError(
                f"n_control = {self.n_control} is too small for degree {self.degree}: "
                f"a clamped B-spline needs n_control >= degree + 1 = {self.degree + 1}"
            )
        if not np.isfinite(self.duration) or self.duration <= 0.0:
            raise InputShapeError(f"duration must be a positive finite time [s], got {self.duration!r}")
        object.__setattr__(self, "degree", int(self.degree))
        object.__setattr__(self, "n_control", int(self.n_control))
        object.__setattr__(self, "duration", float(self.duration))

    # ------------------------------------------------------------------ knots
    @property
    def knots(self) -> np.ndarray:
        """Clamped uniform knot vector u_1..u_{n_k}, ``n_k = n_control + degree + 1`` [s]."""
        k = self.degree
        interior = np.linspace(0.0, self.duration, self.n_control - k + 1)
        return np.concatenate([np.zeros(k), interior, np.full(k, self.duration)])

    @property
    def greville_abscissae(self) -> np.ndarray:
        """(n_control,) times [s] 'belonging' to each control point.

        ``t_i = (u_{i+1} + ... + u_{i+k}) / k``; evaluating a function at these
        times gives a good initial guess for the control points.
        """
        u = self.knots
        k = self.degree
        return np.array([u[i + 1 : i + k + 1].mean() for i in range(self.n_control)])

    # ------------------------------------------------------------------ basis
    def _checked_times(self, times: np.ndarray) -> np.ndarray:
        t = np.asarray(times, dtype=float)
        if t.ndim == 0:
            t = t[None]
        if t.ndim != 1:
            raise InputShapeError(f"times must be a 1-D array [s], got shape {t.shape}")
        if not np.all(np.isfinite(t)):
            raise InputShapeError("times hold NaN or inf")
        tol = _TIME_TOLERANCE * self.duration
        if t.size and (t.min() < -tol or t.max() > self.duration + tol):
            raise InputShapeError(
                f"times must lie in [0, duration = {self.duration}] s, got [{t.min()}, {t.max()}]"
            )
        return np.clip(t, 0.0, self.duration)

    def basis(self, times: np.ndarray, derivative: int = 0) -> np.ndarray:
        """Dense basis matrix (eqs. 3.2.8, 3.2.10-3.2.12).

        Row j holds ``[N_1(t_j), ..., N_{n_c}(t_j)]`` (or its ``derivative``-th
        time derivative), so that ``theta(t_j) = basis[j] @ c``.

        Args:
            times: (n_t,) times in [0, duration] [s] (both ends included).
            derivative: 0 (position), 1 (velocity, [1/s]), 2 (acceleration,
                [1/s^2]), ... Derivatives above the degree are zero.

        Returns:
            (n_t, n_control) array.

        Raises:
            InputShapeError: times outside [0, duration], not 1-D, or a
                negative derivative order.
        """
        t = self._checked_times(times)
        if isinstance(derivative, bool) or int(derivative) != derivative or derivative < 0:
            raise InputShapeError(f"derivative must be an integer >= 0, got {derivative!r}")
        derivative = int(derivative)
        if derivative > self.degree:
            return np.zeros((t.size, self.n_control))
        if derivative == 0:
            return BSpline.design_matrix(t, self.knots, self.degree).toarray()
        # The spline with identity coefficients has the basis functions as its
        # components; scipy differentiates it exactly (eq. 3.2.11).
        spline = BSpline(self.knots, np.eye(self.n_control), self.degree).derivative(derivative)
        return np.asarray(spline(t)).reshape(t.size, self.n_control)

    def evaluate(self, control_points: np.ndarray, times: np.ndarray, derivative: int = 0) -> np.ndarray:
        """Trajectory (or a time derivative of it) at the given times (eq. 3.2.8, 3.2.10).

        Args:
            control_points: (n_control, dof) control points c_i (or (n_control,)
                for a scalar trajectory).
            times: (n_t,) times in [0, duration] [s].
            derivative: Order of the time derivative.

        Returns:
            (n_t, dof) values (or (n_t,) for 1-D control points).

        Raises:
            InputShapeError: control points with the wrong number of rows.
        """
        c = np.asarray(control_points, dtype=float)
        if c.ndim not in (1, 2) or c.shape[0] != self.n_control:
            raise InputShapeError(
                f"control_points must have shape (n_control = {self.n_control}, dof), got {c.shape}"
            )
        return self.basis(times, derivative) @ c

    def fit(self, times: np.ndarray, samples: np.ndarray) -> np.ndarray:
        """Least-squares control points of sampled values (eqs. 3.2.13-3.2.14).

        Minimises ``E(c) = 1/2 sum_j |sum_i N_i(t_j) c_i - theta(t_j)|^2``, whose
        solution is ``c = (A^T A)^-1 A^T theta`` with ``A = basis(times)``
        (computed with ``numpy.linalg.lstsq``).

        Args:
            times: (n_t,) sample times in [0, duration] [s].
            samples: (n_t, dof) or (n_t,) sampled values theta(t_j).

        Returns:
            (n_control, dof) (or (n_control,)) control points.

        Raises:
            InputShapeError: mismatched shapes, or samples too few / badly
                placed to determine every control point (A rank deficient).
        """
        A = self.basis(times)
        y = np.asarray(samples, dtype=float)
        if y.ndim not in (1, 2) or y.shape[0] != A.shape[0]:
            raise InputShapeError(f"samples must have shape (len(times) = {A.shape[0]}, dof), got {y.shape}")
        if not np.all(np.isfinite(y)):
            raise InputShapeError("samples hold NaN or inf")
        c, _, rank, _ = np.linalg.lstsq(A, y, rcond=None)
        if rank < self.n_control:
            raise InputShapeError(
                f"times determine only {rank} of the n_control = {self.n_control} control points: "
                "use more (or better spread) sample times"
            )
        return c

    # ------------------------------------------------------------ refinement
    def refined(self) -> ClampedBSpline:
        """The same degree and duration with every knot span halved: ``n_control' = 2 n_control - degree``.

        Its knot vector holds every knot of this one (nested), so every curve
        of this basis is exactly a curve of the refined one
        (:meth:`insert_knots`).
        """
        return ClampedBSpline(self.degree, 2 * self.n_control - self.degree, self.duration)

    def insert_knots(self, control_points: np.ndarray, target: ClampedBSpline) -> np.ndarray:
        """Control points of the same curve on a finer, nested basis (Boehm's knot insertion).

        Every knot of ``target`` that this basis lacks is inserted once with
        :meth:`scipy.interpolate.BSpline.insert_knot` (Boehm's algorithm, see
        the module docstring), so ``target.evaluate(result, t) ==
        self.evaluate(control_points, t)`` for every ``t`` up to rounding --
        no fit.

        Args:
            control_points: (n_control, dof) or (n_control,) control points.
            target: A basis of the same degree and duration whose knot vector
                contains this one's (e.g. :meth:`refined`).

        Returns:
            (target.n_control, dof) (or (target.n_control,)) control points.

        Raises:
            InputShapeError: control points of the wrong shape, or a target
                of another degree or duration, or whose knots do not contain
                this basis's knots.
        """
        c = np.asarray(control_points, dtype=float)
        if c.ndim not in (1, 2) or c.shape[0] != self.n_control:
            raise InputShapeError(
                f"control_points must have shape (n_control = {self.n_control}, dof), got {c.shape}"
            )
        tol = _KNOT_TOLERANCE * self.duration
        if target.degree != self.degree or abs(target.duration - self.duration) > tol:
            raise InputShapeError(
                f"knot insertion keeps the degree and duration: {self.degree}, {self.duration} s -> "
                f"{target.degree}, {target.duration} s"
            )
        old, new = self.knots, target.knots
        matched = np.zeros(new.size, dtype=bool)
        for u in old:  # each old knot must appear in the target (with its multiplicity)
            free = np.flatnonzero(~matched & (np.abs(new - u) <= tol))
            if free.size == 0:
                raise InputShapeError(
                    f"the target basis ({target.n_control} control points) does not contain the knot {u} s "
                    f"of this basis ({self.n_control} control points): the knot vectors are not nested"
                )
            matched[free[0]] = True
        spline = BSpline(old, c, self.degree)
        for u in new[~matched]:
            spline = spline.insert_knot(float(u))
        return np.asarray(spline.c, dtype=float)[: target.n_control]
