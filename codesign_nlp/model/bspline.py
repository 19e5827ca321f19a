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
the first control point and ends at the last one. The basis functions come
from de Boor's triangular recursion (eq. 3.2.9; Piegl and Tiller, *The NURBS
Book*, algorithm A2.2), run on all times at once (:func:`design_matrix`), and
their derivatives from the derivative's coefficient map (eq. 3.2.11); the end
point ``t = duration`` is included. It gives the values of
:meth:`scipy.interpolate.BSpline.design_matrix` to rounding (tests), without
importing ``scipy.interpolate``: that package imports ``scipy.special`` and
``scipy.optimize``, ~0.3 s of every command's start-up (``codesign solve`` on
the 2-R file takes ~1.6 s in all).

Refinement (:meth:`ClampedBSpline.refined`, :meth:`ClampedBSpline.insert_knots`):
halving every knot span gives ``2 (n_c - k)`` spans and ``n_c' = 2 n_c - k``
control points; the old knot vector is a subset of the new one, so the old
curve is exactly a spline on the new knots. Its control points follow by
Boehm's knot insertion (one knot ``u*`` in span ``[u_l, u_{l+1})``: ``c'_i =
a_i c_i + (1 - a_i) c_{i-1}``, ``a_i = (u* - u_i) / (u_{i+k} - u_i)`` for ``l - k
+ 1 <= i <= l``). All the new knots are inserted at once by the Oslo algorithm:
new control point ``i`` is the blossom ``b(u'_{i+1}, ..., u'_{i+k})`` of the
polynomial piece on a nonempty new span ``[u'_l, u'_{l+1})``, ``i <= l <= i +
k`` (de Boor's recursion with the argument ``u'_{i+r}`` at its level ``r``).
Inserting the knots one by one with :meth:`scipy.interpolate.BSpline.insert_knot`
gives the same points to rounding (tests), but costs one scipy call, and one
new spline, per knot: 6.1 ms against 0.32 ms for one cubic 187 -> 371-point
refinement with two coordinates.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from codesign_nlp.exceptions import InputShapeError

__all__ = [
    "ClampedBSpline",
    "derivative_matrix",
    "design_matrix",
]

_TIME_TOLERANCE = 1e-9  # relative to the duration: times this close to [0, T] are clipped
_KNOT_TOLERANCE = 1e-9  # relative to the duration: knots this close are the same knot


def design_matrix(times: np.ndarray, knots: np.ndarray, degree: int) -> sp.csr_matrix:
    """``N_{i,k}(t_j)`` of a clamped knot vector as a CSR matrix, ``degree + 1`` entries a row (eq. 3.2.9).

    Time ``t`` lies in span ``s`` (``u_s <= t < u_{s+1}``, the last nonempty
    span for ``t = u_{n_c}``); the nonzero values ``N_{s-k,k} ... N_{s,k}`` follow
    from ``N_{s,0} = 1`` by the triangular recursion (Piegl and Tiller,
    algorithm A2.2)::

        N_{i,r}(t) = (t - u_i) / (u_{i+r} - u_i) N_{i,r-1}(t) + (u_{i+r+1} - t) / (u_{i+r+1} - u_{i+1}) N_{i+1,r-1}(t),

    one NumPy operation per (r, i) for all times.

    Args:
        times: (M,) times in ``[u_k, u_{n_c}]`` [s] (not checked).
        knots: (n_c + k + 1,) nondecreasing knots, the first and last k + 1
            equal (clamped) [s].
        degree: k >= 0.

    Returns:
        (M, n_c) matrix (the values at a knot keep their structural zeros).
    """
    t = np.asarray(times, dtype=float)
    n_control = knots.size - degree - 1
    span = np.clip(np.searchsorted(knots, t, side="right") - 1, degree, n_control - 1)
    values = np.zeros((t.size, degree + 1))
    values[:, 0] = 1.0
    left = np.empty((t.size, degree + 1))
    right = np.empty((t.size, degree + 1))
    for r in range(1, degree + 1):
        left[:, r] = t - knots[span + 1 - r]
        right[:, r] = knots[span + r] - t
        saved = np.zeros(t.size)
        for i in range(r):
            temp = values[:, i] / (right[:, i + 1] + left[:, r - i])
            values[:, i] = saved + right[:, i + 1] * temp
            saved = left[:, r - i] * temp
        values[:, r] = saved
    columns = span[:, None] - degree + np.arange(degree + 1)
    return sp.csr_matrix((values.ravel(), columns.ravel(), np.arange(0, values.size + 1, degree + 1)),
                         shape=(t.size, n_control))


def derivative_matrix(times: np.ndarray, knots: np.ndarray, degree: int, derivative: int) -> sp.csr_matrix:
    """``d^m/dt^m N_{i,k}(t_j)`` of a clamped knot vector as a CSR matrix (eq. 3.2.11; zero for m > k).

    The design matrix of degree ``k - m`` on the knots without their ``m``
    outer ones at each end (:func:`design_matrix`) times ``m`` coefficient maps
    ``c'_i = k (c_{i+1} - c_i) / (u_{i+k+1} - u_{i+1})`` (the coefficients of
    :meth:`scipy.interpolate.BSpline.derivative`).

    Args:
        times: (M,) times in the knots' range [s] (not checked).
        knots: (n_c + k + 1,) clamped knots [s].
        degree: k >= 0.
        derivative: m >= 0.

    Returns:
        (M, n_c) matrix [1/s^m].
    """
    n_control = knots.size - degree - 1
    if derivative > degree:
        return sp.csr_matrix((np.size(times), n_control))
    coefficients = sp.identity(n_control, format="csr")
    for _ in range(derivative):
        scale = degree / (knots[degree + 1 : -1] - knots[1 : -degree - 1])
        difference = sp.diags([-scale, scale], [0, 1], shape=(scale.size, scale.size + 1), format="csr")
        coefficients = difference @ coefficients
        knots, degree = knots[1:-1], degree - 1
    return (design_matrix(times, knots, degree) @ coefficients).tocsr()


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
        """Dense basis matrix (eqs. 3.2.8, 3.2.10-3.2.12): :meth:`sparse_basis` as an array.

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
        return self.sparse_basis(times, derivative).toarray()

    def sparse_basis(self, times: np.ndarray, derivative: int = 0) -> sp.csr_matrix:
        """The basis matrix of :meth:`basis` in CSR form, at most ``degree + 1`` nonzeros a row.

        :func:`derivative_matrix` of this basis's knots (:func:`design_matrix`
        for the values), with the structural zeros (a basis function that
        vanishes at a sample) dropped; the first derivative (eq. 3.2.11)::

            d/dt N_{i,k}(t) = k N_{i,k-1}(t) / (u_{i+k} - u_i) - k N_{i+1,k-1}(t) / (u_{i+k+1} - u_{i+1}).

        Raises:
            InputShapeError: as :meth:`basis`.
        """
        t = self._checked_times(times)
        if isinstance(derivative, bool) or int(derivative) != derivative or derivative < 0:
            raise InputShapeError(f"derivative must be an integer >= 0, got {derivative!r}")
        result = derivative_matrix(t, self.knots, self.degree, int(derivative))
        result.eliminate_zeros()
        result.sort_indices()
        return result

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

        Every knot of ``target`` that this basis lacks is inserted once, all
        at once (the Oslo algorithm, see the module docstring; the same points
        as Boehm's one-knot insertion), so ``target.evaluate(result, t) ==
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
        # each old knot must appear in the target with its multiplicity: the r-th copy of u is the
        # r-th target knot within tol of u (knots sorted); the matched target knots take u's exact value
        first = np.flatnonzero(np.concatenate([[True], np.diff(old) > tol]))
        copy = np.arange(old.size) - first[np.cumsum(np.concatenate([[True], np.diff(old) > tol])) - 1]
        slot = np.searchsorted(new, old - tol, side="left") + copy
        inside = slot < new.size
        found = inside & (np.abs(new[np.minimum(slot, new.size - 1)] - old) <= tol)
        if not np.all(found):
            u = old[np.flatnonzero(~found)[0]]
            raise InputShapeError(
                f"the target basis ({target.n_control} control points) does not contain the knot {u} s "
                f"of this basis ({self.n_control} control points): the knot vectors are not nested"
            )
        tau = new.copy()
        tau[slot] = old
        k = self.degree
        points = c.reshape(self.n_control, -1)
        rows = np.arange(target.n_control)
        # new point i is the blossom b(tau_{i+1}, ..., tau_{i+k}) of the piece on a nonempty target span
        # [tau_l, tau_{l+1}), i <= l <= i + k, which lies in the old span mu (de Boor's recursion with the
        # argument tau_{i+r} at its level r: the Oslo algorithm, all points at once)
        spans = rows[:, None] + np.arange(k + 1)
        l = rows + np.argmax(tau[spans] < tau[spans + 1], axis=1)
        mu = np.clip(np.searchsorted(old, tau[l], side="right") - 1, k, self.n_control - 1)
        d = points[mu[:, None] - k + np.arange(k + 1)]  # (m, k + 1, dof): c_{mu-k} ... c_mu
        for r in range(1, k + 1):
            j = mu[:, None] - k + np.arange(r, k + 1)  # mu - k + r ... mu
            alpha = ((tau[rows + r][:, None] - old[j]) / (old[j + k + 1 - r] - old[j]))[..., None]
            d = (1.0 - alpha) * d[:, :-1] + alpha * d[:, 1:]
        return d[:, 0].reshape((target.n_control,) + c.shape[1:])
