"""The thesis's projected-gradient method (Algorithm 2, thesis section 3.3).

The baseline the Ipopt NLP is compared with. One iteration at a feasible x:

1. Gradient of the penalised objective (eqs. 3.3.23 and 3.3.25)::

       F(x) = effort(x) + lambda sum_i p_eps(g_i(x)),
       grad = J_r^T r + lambda sum_i p_eps'(g_i) dg_i/dx,

   with ``effort = 1/2 r^T r`` (eq. 3.3.22, ``J_r^T r = dt tau^T S``) and
   g_i(x) <= 0 the inequality constraints: the joint limits of the samples,
   written as ``q - upper <= 0`` and ``lower - q <= 0``. The design bounds
   are not penalised: the design is clipped into its box (a projection onto
   the box, exact and free), and design variables at an active bound whose
   step points outwards are held fixed for the iteration.
2. Projection onto the null space of the linearised equality constraints
   (eq. 3.3.24, lines 3-5 of Algorithm 2), see :func:`tangent_basis`. The
   equalities are the task constraints ``p(t_j) = p_ref(t_j)`` on the
   tracked axes (eq. 3.2.17): the NLP's tracking bands with the band
   collapsed to zero.
3. Update (line 6): ``x <- x - alpha P grad``. The design lives on the group
   (``T <- exp(eta) T``, thesis 3.2.1); our reduced design variables xi
   parametrise ``eta = B (xi - xi0)`` linearly, so ``xi <- xi - alpha g_xi``
   *is* the group update through the parametrisation. The motion (B-spline
   control points) is updated additively.
4. Re-projection onto the constraint set with the design held fixed (line 7,
   eq. 3.3.26), :func:`reproject_motion`: IK at every sample on the new
   design, warm-started per sample from the current motion, then the
   least-squares B-spline fit of eq. 3.2.14 (as the thesis does for the 2-R
   arm, section 4.1.1); where the fit overshoots the tracking band (at
   polygon corners), the closest control points inside the band
   (:func:`project_motion_into_bands`: SQP, linearised band rows, dense
   qpOASES QPs through CasADi); for the legged NLP then the closest stance
   forces satisfying the trunk equation and the friction pyramid
   (:func:`project_forces`, per sample). Once an iterate is inside its
   bands, a trial whose re-projection cannot get back inside is rejected
   (the step shrinks), so the iterates stay feasible.

An NLP with a trunk equation (a legged robot) is handled
by the same iteration: its equalities are the foot tracking rows and the
trunk equation; the tangent basis adds, per sample, the force change that
keeps the linearised trunk equation and the force redistributions that leave
the trunk wrench unchanged (:func:`_add_force_columns`); the friction faces
are penalised inequalities.

The step size alpha follows a backtracking (Armijo) rule on F along the
projected-and-re-projected path; the next iteration starts from twice the
accepted step. Stopping: ``pg_max_iterations``, a relative decrease of F below
``pg_relative_decrease``, or a projected-gradient norm
``|P grad|_inf <= tolerance * max(1, |F|)`` (``tolerance`` is the Ipopt
tolerance of the same settings). A numerical failure (NaN, an unreachable
sample in the IK of a trial design) shrinks the step; a step that collapses
stops the run with status ``"step_size_collapsed"``. The solver never raises
for a numerical failure: it returns a :class:`SolveResult` with
``success=False``.

Cost per iteration: one ``nlp.residual_and_jacobian`` (at the accepted
iterate), one constraint Jacobian, per trial step one IK re-projection (plus
a band projection where the fit leaves the band) and one torque-only
evaluation (no derivatives).
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import sys
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np
import scipy.linalg as sl

from codesign_nlp.exceptions import CodesignError, NotSupportedError
from codesign_nlp.model.kinematics import track_positions
from codesign_nlp.solvers.base import (
    CompositeObserver,
    HistoryObserver,
    IterationRecord,
    SolveObserver,
    SolveResult,
    SolverRegistry,
    SolveStart,
)
from codesign_nlp.solvers.settings import SolverSettings

if TYPE_CHECKING:
    from codesign_nlp.nlp.base import NLP

__all__ = [
    "PROJECTED_GRADIENT_DESCRIPTION",
    "ProjectedGradientSolver",
    "project_forces",
    "project_motion_into_bands",
    "register_projected_gradient",
    "reproject_motion",
    "smoothed_l1_penalty",
    "smoothed_l1_penalty_derivative",
    "tangent_basis",
]

PROJECTED_GRADIENT_DESCRIPTION = "the thesis's projected gradient with IK re-projection, Algorithm 2"
_ARMIJO_C1 = 1e-4  # sufficient-decrease fraction of the predicted decrease
_BACKTRACK = 0.5  # step shrink factor
_GROW = 2.0  # next iteration's first trial = _GROW * accepted step
_MAX_BACKTRACKS = 60  # 0.5^60 ~ 1e-18: the step has collapsed
_SMALLEST_STEP = 1e-12  # the step has collapsed when alpha |P grad|_inf < this * max(1, |x|_inf)
_RANK_RCOND = 1e-8  # SVD rank cut of the motion block, relative to its largest singular value
_FEASIBILITY_TOL = 1e-9  # [m, rad] band violation always accepted after a re-projection
_BOUND_TOL = 1e-12  # [units of xi] a design variable this close to a bound is on it
# Failures of a trial point that shrink the step instead of stopping the solve:
# an unreachable sample (UnreachableTaskError), a degenerate design (DesignError),
# a singular linear algebra problem, a Pinocchio error.
_TRIAL_FAILURES = (CodesignError, np.linalg.LinAlgError, FloatingPointError, ValueError, RuntimeError)


# ------------------------------------------------------------------ penalty
def smoothed_l1_penalty(t: np.ndarray, epsilon: float) -> np.ndarray:
    """Smoothed l1 exact penalty p_eps(t) of a constraint value t <= 0 (eq. 3.3.23).

    ``p_eps(t) = 3/2 eps e^{t/eps} - 2 eps`` for t <= 0 and
    ``t - 1/2 eps e^{-t/eps}`` for t > 0 (as printed in the thesis; both
    branches give ``-eps/2`` at t = 0, so p_eps is continuous there).

    Args:
        t: Constraint values g_i(x) (feasible when <= 0), any shape.
        epsilon: Smoothing eps > 0, in the units of t.

    Returns:
        p_eps(t), same shape as t.
    """
    t = np.asarray(t, dtype=float)
    inside = 1.5 * epsilon * np.exp(np.minimum(t, 0.0) / epsilon) - 2.0 * epsilon
    outside = t - 0.5 * epsilon * np.exp(-np.maximum(t, 0.0) / epsilon)
    return np.where(t <= 0.0, inside, outside)


def smoothed_l1_penalty_derivative(t: np.ndarray, epsilon: float) -> np.ndarray:
    """dp_eps/dt (eq. 3.3.25): ``3/2 e^{t/eps}`` for t <= 0, ``1 + 1/2 e^{-t/eps}`` for t > 0.

    Both branches give 3/2 at t = 0 (p_eps is C^1). Note the printed penalty
    is concave for t > 0 (its slope falls from 3/2 to 1 outside the feasible
    set); it is implemented as printed.

    Args:
        t: Constraint values, any shape.
        epsilon: Smoothing eps > 0.

    Returns:
        The derivative, same shape as t [1].
    """
    t = np.asarray(t, dtype=float)
    inside = 1.5 * np.exp(np.minimum(t, 0.0) / epsilon)
    outside = 1.0 + 0.5 * np.exp(-np.maximum(t, 0.0) / epsilon)
    return np.where(t <= 0.0, inside, outside)


# --------------------------------------------------------------- projection
def tangent_basis(
    design_jacobian: np.ndarray,
    motion_blocks: list[tuple[np.ndarray, slice, np.ndarray]],
    n_variables: int,
    free_design: np.ndarray,
    rcond: float = _RANK_RCOND,
) -> np.ndarray:
    """Basis N of the (least-squares) null space of the linearised equalities (eq. 3.3.24).

    The equality Jacobian ``A = dh/dx`` of the tracking constraints is
    ``[A_xi | blockdiag_k A_k]``: every task's errors depend on the design and
    on that task's control points only. With 81 samples x 2 axes = 162 rows
    per task against 50 control-point entries, ``A_k`` is over-determined and
    A generically has no exact null space: the spline cannot follow the
    samples exactly, and the manifold that IK + fit keeps the iterates on is
    the *least-squares* one. Its tangent is spanned by

    * one column per free design variable: ``(e_xi, dc_k = -A_k^+ A_xi,k e_xi)``
      (the motion change that best compensates the design change), and
    * the exact null directions of each ``A_k`` (redundant chains), the right
      singular vectors of ``A_k`` beyond its numerical rank,

    where ``A_k^+`` is the pseudo-inverse by SVD with the rank cut
    ``s > rcond * s_max``. Then ``A N`` is the residual of the least-squares
    fit of ``A_xi`` by ``A_k`` (zero when ``A_k`` has full row rank), and the
    projection of eq. 3.3.24 is ``N (N^T N)^-1 N^T``.

    Args:
        design_jacobian: (n_eq, n_design) ``A_xi``, rows of all tasks stacked.
        motion_blocks: Per task ``(rows, columns, A_k)``: the task's row
            indices into ``design_jacobian``, its slice of x, and its dense
            (n_rows_k, n_motion_k) block.
        n_variables: Length of x.
        free_design: (n_design,) booleans, design variables allowed to move.
        rcond: Relative SVD rank cut.

    Returns:
        (n_variables, n_free + n_null) dense basis.
    """
    compensation, null = _motion_compensation(design_jacobian, motion_blocks, rcond)
    return _assemble_basis(compensation, null, motion_blocks, n_variables, free_design)


def _motion_compensation(design_jacobian, motion_blocks, rcond: float = _RANK_RCOND):
    """Per task ``-A_k^+ A_xi,k`` (n_motion_k, n_design) and the null vectors of A_k (SVD, rank cut)."""
    compensation, null = [], []
    for rows, _, block in motion_blocks:
        m, n = block.shape
        fast = _full_column_rank_solve(block, design_jacobian[rows]) if m >= n else None
        if fast is not None:  # the usual over-determined, well-conditioned block: no SVD needed
            compensation.append(-fast)
            null.append(np.zeros((n, 0)))
            continue
        U, s, Vt = np.linalg.svd(block, full_matrices=m < n)  # full V only when A_k has a null space
        rank = int(np.sum(s > rcond * s[0])) if s.size and s[0] > 0 else 0
        pinv = (Vt[:rank].T / s[:rank]) @ U[:, :rank].T  # (n_motion_k, n_rows_k)
        compensation.append(-pinv @ design_jacobian[rows])
        null.append(Vt[rank:].T)
    return compensation, null


_CHOLESKY_RCOND = 1e-10  # fast path only when min pivot^2 > this * max diagonal of A^T A (well inside full rank)


def _full_column_rank_solve(block: np.ndarray, rhs: np.ndarray) -> np.ndarray | None:
    """``block^+ rhs`` by Cholesky of the normal equations when block has clearly full column rank, else None.

    Same result as the SVD pseudo-inverse for a full-column-rank block; uses
    matrix products and one Cholesky only (LAPACK's SVD and QR are slow on a
    busy multi-threaded BLAS). A block near rank deficiency returns None
    and the caller takes the SVD path.
    """
    gram = block.T @ block
    scale = float(np.max(np.diag(gram), initial=0.0))
    if scale <= 0.0:
        return None
    try:
        L = sl.cholesky(gram, lower=True)
    except (np.linalg.LinAlgError, sl.LinAlgError):
        return None
    if float(np.min(np.diag(L))) ** 2 <= _CHOLESKY_RCOND * scale:
        return None
    return sl.cho_solve((L, True), block.T @ rhs)


def _assemble_basis(compensation, null, motion_blocks, n_variables: int, free_design: np.ndarray) -> np.ndarray:
    """N = [design columns of the free variables | motion null vectors] (see :func:`tangent_basis`)."""
    free = np.flatnonzero(free_design)
    design_columns = np.zeros((n_variables, free.size))
    design_columns[free, np.arange(free.size)] = 1.0
    null_columns = []
    for (_, columns, _), comp_k, null_k in zip(motion_blocks, compensation, null):
        design_columns[columns] = comp_k[:, free]
        if null_k.shape[1]:
            padded = np.zeros((n_variables, null_k.shape[1]))
            padded[columns] = null_k
            null_columns.append(padded)
    return np.hstack([design_columns] + null_columns)


def _force_compensation(trunk_jacobian, sample_columns: list[np.ndarray], rcond: float = _RANK_RCOND):
    """Per sample ``(pinv B_j, null B_j)`` of the trunk equation's force block B_j (6, 3 m_j) (SVD, rank cut)."""
    T = trunk_jacobian.tocsr()
    out = []
    for j, columns in enumerate(sample_columns):
        if columns.size == 0:
            out.append((np.zeros((0, 6)), np.zeros((0, 0))))
            continue
        Bj = T[6 * j : 6 * j + 6][:, columns].toarray()
        U, s, Vt = np.linalg.svd(Bj, full_matrices=True)
        rank = int(np.sum(s > rcond * s[0])) if s.size and s[0] > 0 else 0
        out.append(((Vt[:rank].T / s[:rank]) @ U[:, :rank].T, Vt[rank:].T))
    return out


def _add_force_columns(N: np.ndarray, trunk_jacobian, forces, sample_columns: list[np.ndarray]) -> np.ndarray:
    """Legged NLP: complete a design/motion basis N with the forces that keep the linearised trunk equation.

    Every column of N gets the force change ``df_j = -B_j^+ (T N)_j`` per
    sample (T the trunk-equation Jacobian, B_j its force block at sample j,
    block-diagonal over the samples), and the null directions of every B_j
    (force redistributions that leave the trunk wrench unchanged) are
    appended: the tangent space of tracking + trunk equation (eq. 3.3.24).
    """
    N = N.copy()
    residual = trunk_jacobian @ N  # (6 N_s, n_columns), forces of N are still zero
    null_columns = []
    for j, (columns, (pinv, null)) in enumerate(zip(sample_columns, forces)):
        if columns.size == 0:
            continue
        N[columns] = -pinv @ residual[6 * j : 6 * j + 6]
        if null.shape[1]:
            padded = np.zeros((N.shape[0], null.shape[1]))
            padded[columns] = null
            null_columns.append(padded)
    return np.hstack([N] + null_columns)


def _project(N: np.ndarray, grad: np.ndarray) -> np.ndarray:
    """``N (N^T N)^-1 N^T grad`` (eq. 3.3.24); zero for an empty basis."""
    if N.shape[1] == 0:
        return np.zeros_like(grad)
    coefficients = _full_column_rank_solve(N, grad)
    if coefficients is None:
        coefficients, *_ = np.linalg.lstsq(N.T @ N, N.T @ grad, rcond=None)
    return N @ coefficients


# ------------------------------------------------------------- re-projection
_BAND_MARGIN = 0.01  # the band projection aims at the band shrunk by this fraction of its half-width
_BAND_ITERATIONS = 8  # linearise-and-project rounds of the band projection


def _qp_solver(n_variables: int, n_rows: int, plugin: str = "qpoases"):
    """A fresh dense QP ``min 1/2 d^T H d + g^T d s.t. lba <= A d <= uba`` (CasADi conic).

    A new instance per solve: a reused qpOASES instance hot-starts from the
    previous QP's active set, and with a different constraint matrix its
    homotopy can stop early declaring a feasible QP infeasible.
    """
    options = {"error_on_fail": False}
    if plugin == "qpoases":
        options["printLevel"] = "none"
    return ca.conic(
        f"pg_projection_{n_variables}_{n_rows}", plugin,
        {"h": ca.Sparsity.dense(n_variables, n_variables), "a": ca.Sparsity.dense(n_rows, n_variables)}, options,
    )


@contextlib.contextmanager
def _quiet_stdout():
    """Silence the C-level stdout around a QP solve (qpOASES prints its banner once per QP instance)."""
    try:
        sys.stdout.flush()
        saved = os.dup(1)
    except (OSError, ValueError, AttributeError):
        yield
        return
    try:
        with open(os.devnull, "w") as devnull:
            os.dup2(devnull.fileno(), 1)
            yield
    finally:
        _flush_c_stdout()  # the banner sits in the C stdio buffer: flush it into /dev/null
        os.dup2(saved, 1)
        os.close(saved)


def _flush_c_stdout() -> None:
    """fflush(NULL) of the C library (no-op where it is not available)."""
    try:
        ctypes.CDLL(None).fflush(None)
    except (OSError, AttributeError):
        pass


def _closest_point_qp(target: np.ndarray, A: np.ndarray, lower: np.ndarray, upper: np.ndarray,
                      variable_lower: np.ndarray | None = None) -> np.ndarray | None:
    """argmin_d 1/2 |d - target|^2 s.t. lower <= A d <= upper (and d >= variable_lower); None if it fails."""
    n = target.size
    lbx = np.full(n, -np.inf) if variable_lower is None else variable_lower
    with _quiet_stdout():  # qpOASES prints its licence banner once per instance
        solver = _qp_solver(n, A.shape[0])
        solution = solver(h=np.eye(n), g=-target, a=A, lba=lower, uba=upper, lbx=lbx, ubx=np.full(n, np.inf))
    d = np.asarray(solution["x"]).ravel()
    if solver.stats().get("success", False) and np.all(np.isfinite(d)):
        return d
    return None  # an infeasible QP (a band the spline cannot meet) or a qpOASES failure


def _task_rows(nlp) -> list[np.ndarray]:
    """Per task, the constraint rows that depend on its motion only: tracking band and joint limits."""
    names = list(nlp.constraint_names)
    rows = []
    for task in nlp.tasks:
        prefixes = (f"{task.name}.tracking[", f"{task.name}.joint_limit[")
        rows.append(np.array([i for i, n in enumerate(names) if n.startswith(prefixes)], dtype=int))
    return rows


def project_motion_into_bands(nlp, x: np.ndarray, task_rows: list[np.ndarray] | None = None,
                              margin: float = _BAND_MARGIN, iterations: int = _BAND_ITERATIONS) -> np.ndarray:
    """Closest motion inside the tracking bands (and joint limits), design held fixed (eq. 3.3.26).

    The thesis's re-projection, ``min |h|^2 s.t. g <= 0`` over the motion
    only, written for our banded tracking: per task, ``min 1/2 |c - c_in|^2``
    over its control points c subject to its tracking band
    ``|p_a(t_j; xi, c) - p_ref,a(t_j)| <= tol`` (and joint limits), with
    ``c_in`` the motion of x (the IK + least-squares fit). Solved by SQP:
    the rows are linearised at the current c and the QP (qpOASES through
    CasADi's conic interface) aims at the band shrunk by ``margin`` of its half-width,
    repeated until the nonlinear rows are inside the true band (a few rounds;
    the first QP step is ~the fit's overshoot, 1e-5 rad, so the
    linearisation error is ~1e-10 m). A task already inside its band is left
    untouched (so on problems where the fit is feasible this is a no-op).

    Args:
        nlp: The NLP (fixed-base or legged): ``constraints``,
            ``constraint_jacobian``, ``constraint_lower/upper``, ``tasks``.
        x: (n_variables,) point; its design (and forces) are kept.
        task_rows: :func:`_task_rows` of nlp (computed if None).
        margin: Fraction of the band half-width aimed inside.
        iterations: Largest number of SQP rounds.

    Returns:
        x with the control points of violating tasks moved into their band
        (best effort: if a QP fails, the last iterate is returned).
    """
    x = np.array(x, dtype=float)
    task_rows = task_rows if task_rows is not None else _task_rows(nlp)
    lo_all, hi_all = nlp.constraint_lower, nlp.constraint_upper
    c_in = {k: x[t.offset : t.offset + t.n_variables].copy() for k, t in enumerate(nlp.tasks)}
    for _ in range(iterations):
        g = nlp.constraints(x)
        violated = [
            k for k, rows in enumerate(task_rows)
            if rows.size and np.max(np.maximum(lo_all[rows] - g[rows], g[rows] - hi_all[rows])) > 0.0
        ]
        if not violated:
            break
        G = nlp.constraint_jacobian(x)
        for k in violated:
            task, rows = nlp.tasks[k], task_rows[k]
            columns = slice(task.offset, task.offset + task.n_variables)
            A = G[rows][:, columns].toarray()
            lo, hi = lo_all[rows], hi_all[rows]
            width = np.where(np.isfinite(hi - lo), hi - lo, 0.0)
            lo_t = np.where(np.isfinite(lo), lo + 0.5 * margin * width, -np.inf)
            hi_t = np.where(np.isfinite(hi), hi - 0.5 * margin * width, np.inf)
            c = x[columns]
            # d = c_new - c: min 1/2 |c + d - c_in|^2 s.t. lo_t <= g + A d <= hi_t
            d = _closest_point_qp(c_in[k] - c, A, lo_t - g[rows], hi_t - g[rows])
            if d is None:
                return x
            x[columns] = c + d
    return x


def _sample_force_columns(nlp) -> list[np.ndarray]:
    """Per sample of a legged NLP, the x indices of the stance forces at that sample (leg order)."""
    trunk = nlp.trunk_equations[0]
    columns = [[] for _ in range(trunk.n_samples)]
    for task in trunk.chains:
        for i, j in enumerate(task.stance_samples):
            columns[j].extend(task.force_offset + 3 * i + np.arange(3))
    return [np.array(c, dtype=int) for c in columns]


def project_forces(nlp, x: np.ndarray, sample_columns: list[np.ndarray] | None = None) -> np.ndarray:
    """Closest stance forces satisfying the trunk equation and the friction pyramid, design and motion fixed.

    With the design and the motion held, the trunk equation (2) of every
    sample is affine in that sample's stance forces f_j:
    ``b_j(f) = b_j(f_j0) + B_j (f - f_j0)`` with ``B_j`` its (6, 3 m_j) block
    of ``nlp.base_equation_jacobian``. Per sample:
    ``min 1/2 |f - f_j0|^2 s.t. B_j f = B_j f_j0 - b_j(f_j0)``, friction
    faces ``mu f_z +- f_x, mu f_z +- f_y >= 0`` and ``f_z >= 0``: the
    minimum-norm correction first, a small QP (qpOASES) if it leaves the
    pyramid (eq. 3.3.26 for the force variables).

    Args:
        nlp: :class:`~codesign_nlp.nlp.robot.CodesignNLP`.
        x: (n_variables,) point.
        sample_columns: :func:`_sample_force_columns` of nlp.

    Returns:
        x with the stance forces replaced.

    Raises:
        np.linalg.LinAlgError: a sample whose QP fails.
    """
    x = np.array(x, dtype=float)
    sample_columns = sample_columns if sample_columns is not None else _sample_force_columns(nlp)
    b = nlp.base_equation(x)
    B = nlp.base_equation_jacobian(x).tocsr()
    mu = nlp.contacts.friction_coefficient
    face = np.array([[-1.0, 0.0, mu], [1.0, 0.0, mu], [0.0, -1.0, mu], [0.0, 1.0, mu], [0.0, 0.0, 1.0]])
    for j, columns in enumerate(sample_columns):
        if columns.size == 0:
            continue
        Bj = B[6 * j : 6 * j + 6][:, columns].toarray()
        f0 = x[columns]
        df = -np.linalg.lstsq(Bj, b[j], rcond=None)[0]  # min-norm correction onto the equation
        m = columns.size // 3
        C = np.kron(np.eye(m), face)
        if np.min(C @ (f0 + df)) < 0.0:
            A = np.vstack([Bj, C])
            lower = np.concatenate([-b[j], -C @ f0])
            upper = np.concatenate([-b[j], np.full(C.shape[0], np.inf)])
            d = _closest_point_qp(np.zeros(columns.size), A, lower, upper)
            if d is None:
                raise np.linalg.LinAlgError(f"force projection failed at sample {j}")
            df = d
        x[columns] = f0 + df
    return x


def reproject_motion(nlp, x: np.ndarray, fit_matrices: list[np.ndarray] | None = None, *,
                     task_rows: list[np.ndarray] | None = None,
                     force_columns: list[np.ndarray] | None = None) -> np.ndarray:
    """Back onto the constraint set with the design held fixed (line 7 of Algorithm 2, eq. 3.3.26).

    1. IK at every sample of every task on the design of x, each sample
       warm-started from x's own motion at that sample (so the IK branch is
       kept), then the B-spline least-squares fit (eq. 3.2.14), as the
       thesis does for the 2-R arm. For a legged NLP the tasks are the legs:
       the foot reference is in the trunk frame and the design's fixed-base
       model has the trunk as its base.
    2. If the fit leaves a task outside its tracking band (at the polygon
       corners the least-squares spline overshoots the band),
       :func:`project_motion_into_bands`: the closest control points inside
       the band (SQP with qpOASES QPs).
    3. Legged NLP only: :func:`project_forces`, the closest stance forces
       satisfying the trunk equation and the friction pyramid.

    Args:
        nlp: :class:`~codesign_nlp.nlp.robot.CodesignNLP` or
            :class:`~codesign_nlp.nlp.robot.CodesignNLP`.
        x: (n_variables,) point; its design is kept.
        fit_matrices: Per task the (n_control, N) pseudo-inverse of the value
            basis (computed if None).
        task_rows, force_columns: precomputed row and column sets
            (:func:`_task_rows`, :func:`_sample_force_columns`).

    Returns:
        x with every task's control points (and the forces) replaced.

    Raises:
        UnreachableTaskError: a sample the design cannot reach.
    """
    x = np.array(x, dtype=float)
    model = nlp.design(x).to_model()  # kinematics only: inertias do not move the end-effector
    for k, task in enumerate(nlp.tasks):
        idx = list(task.joint_indices)
        q_now, _, _ = nlp.motion(x, task)
        seed = np.zeros(model.nq)
        q_ik = np.empty_like(q_now)
        for j in range(len(task.times)):
            seed[idx] = q_now[j]
            q_ik[j] = track_positions(
                model, task.end_effector, task.reference[j : j + 1], seed, axes=task.axes,
                task_name=task.name, times=task.times[j : j + 1],
            )[0, idx]
        fit = fit_matrices[k] if fit_matrices is not None else np.linalg.pinv(task.basis[0])
        x[task.offset : task.offset + task.n_variables] = (fit @ q_ik).ravel()
    x = project_motion_into_bands(nlp, x, task_rows)
    if nlp.has_trunk_equation:
        x = project_forces(nlp, x, force_columns)
    return x


# ------------------------------------------------------------------- solver
@dataclass
class _Point:
    """An iterate with its objective pieces."""

    x: np.ndarray
    effort: float
    objective: float


class ProjectedGradientSolver:
    """Algorithm 2 of the thesis: projected gradient with IK re-projection.

    Args:
        settings: :class:`~codesign_nlp.solvers.settings.SolverSettings`; reads
            ``penalty_weight`` (lambda), ``penalty_smoothing`` (eps),
            ``step_size`` (first trial step), ``pg_max_iterations``,
            ``pg_relative_decrease`` and ``tolerance`` (projected-gradient
            stop).
        name: Solver name written to results.
        description: One line for the help text.

    ``solve`` returns a :class:`~codesign_nlp.solvers.base.SolveResult`
    whose history has one record per iterate, iterate 0 being the start:
    ``{"iteration", "effort", "objective", "time_s", "constraint_violation",
    "step_size", "projected_gradient_norm"}`` (Figure 4.2); the observer of
    the solve is told every iterate.
    """

    def __init__(self, settings: SolverSettings, name: str = "pg",
                 description: str = PROJECTED_GRADIENT_DESCRIPTION):
        self.settings = settings
        self.name = name
        self.description = description

    # -------------------------------------------------------------- pieces
    def _prepare(self, nlp) -> None:
        """Row sets and fit matrices of the NLP (once per solve)."""
        names = list(nlp.constraint_names)
        tracking = np.array([".tracking[" in n for n in names], dtype=bool)
        self._legged = nlp.has_trunk_equation  # stance forces projected onto the trunk equation
        trunk = np.array([n.startswith("trunk_equation[") for n in names], dtype=bool)
        self._tracking_rows = np.flatnonzero(tracking)
        self._trunk_rows = np.flatnonzero(trunk)
        equality = tracking | trunk
        self._equality_rows = np.flatnonzero(equality)  # tracking (bands collapsed) and trunk equation rows
        self._task_equality_rows = []  # per task, positions in self._tracking_rows
        position = {row: i for i, row in enumerate(self._tracking_rows)}
        for task in nlp.tasks:
            prefix = f"{task.name}.tracking["
            rows = [position[r] for r in self._tracking_rows if names[r].startswith(prefix)]
            self._task_equality_rows.append(np.array(rows, dtype=int))
        self._task_rows = _task_rows(nlp)
        self._force_columns = _sample_force_columns(nlp) if self._legged else None
        # inequalities g_i(x) <= 0: sign * (g_row - bound) for every finite bound of a non-tracking row
        rows, signs, bounds = [], [], []
        for r in np.flatnonzero(~equality):
            for sign, bound in ((1.0, nlp.constraint_upper[r]), (-1.0, nlp.constraint_lower[r])):
                if np.isfinite(bound):
                    rows.append(r)
                    signs.append(sign)
                    bounds.append(bound)
        self._inequality_rows = np.array(rows, dtype=int)
        self._inequality_signs = np.array(signs)
        self._inequality_bounds = np.array(bounds)
        self._fit = [np.linalg.pinv(task.basis[0]) for task in nlp.tasks]
        self._lower, self._upper = nlp.bounds()

    def _inequalities(self, g: np.ndarray) -> np.ndarray:
        """Inequality values g_i(x) (<= 0 when satisfied) from the NLP's g."""
        return self._inequality_signs * (g[self._inequality_rows] - self._inequality_bounds)

    def _penalty(self, x: np.ndarray) -> float:
        """lambda sum_i p_eps(g_i(x)) (eq. 3.3.23); 0 without inequalities."""
        if self._inequality_rows.size == 0:
            return 0.0
        s = self.settings
        values = self._inequalities(self._nlp.constraints(x))
        return float(s.penalty_weight * np.sum(smoothed_l1_penalty(values, s.penalty_smoothing)))

    def _effort(self, nlp, x: np.ndarray) -> float:
        """Effort without derivatives (:meth:`CodesignNLP.effort_only`)."""
        return nlp.effort_only(x)

    def _evaluate(self, nlp, x: np.ndarray) -> _Point | None:
        """Effort and penalised objective at x, None if not finite."""
        effort = self._effort(nlp, x)
        objective = effort + self._penalty(x)
        if not (np.isfinite(effort) and np.isfinite(objective)):
            return None
        return _Point(x, effort, objective)

    def _gradient(self, nlp, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Gradient of F (eq. 3.3.25) and the constraint Jacobian at x."""
        s = self.settings
        r, J = nlp.residual_and_jacobian(x)
        grad = J.T @ r
        G = nlp.constraint_jacobian(x)
        if self._inequality_rows.size:
            values = self._inequalities(nlp.constraints(x))
            weights = s.penalty_weight * smoothed_l1_penalty_derivative(values, s.penalty_smoothing)
            grad = grad + G[self._inequality_rows].T @ (weights * self._inequality_signs)
        return np.asarray(grad).ravel(), G

    def _projected_direction(self, nlp, x: np.ndarray, grad: np.ndarray, G) -> np.ndarray:
        """P grad with design variables at active bounds (pushing out) held fixed."""
        A = G[self._tracking_rows]
        A_design = A[:, : nlp.n_design].toarray()
        blocks = []
        for task, rows in zip(nlp.tasks, self._task_equality_rows):
            columns = slice(task.offset, task.offset + task.n_variables)
            blocks.append((rows, columns, A[rows][:, columns].toarray()))
        compensation, null = _motion_compensation(A_design, blocks)
        forces = _force_compensation(G[self._trunk_rows], self._force_columns) if self._legged else None
        free = np.ones(nlp.n_design, dtype=bool)
        xi = x[: nlp.n_design]
        while True:
            N = _assemble_basis(compensation, null, blocks, nlp.n_variables, free)
            if forces is not None:
                N = _add_force_columns(N, G[self._trunk_rows], forces, self._force_columns)
            projected = _project(N, grad)
            step_xi = -projected[: nlp.n_design]
            blocked = free & (
                ((xi <= self._lower[: nlp.n_design] + _BOUND_TOL) & (step_xi < 0))
                | ((xi >= self._upper[: nlp.n_design] - _BOUND_TOL) & (step_xi > 0))
            )
            if not blocked.any():
                return projected
            free &= ~blocked

    def _band_violation(self, x: np.ndarray) -> float:
        """Largest violation of the tracking bands (and joint limits) at x [m, rad]."""
        rows = np.concatenate(self._task_rows) if self._task_rows else np.zeros(0, dtype=int)
        if rows.size == 0:
            return 0.0
        g = self._nlp.constraints(x)[rows]
        lo, hi = self._nlp.constraint_lower[rows], self._nlp.constraint_upper[rows]
        return float(np.max(np.maximum(lo - g, g - hi), initial=0.0))

    def _reprojection_feasible(self, x: np.ndarray) -> bool:
        """True if the re-projected x is inside the bands (always True while the current iterate is not).

        Once an iterate is inside its bands, a trial design on which the
        spline cannot follow the path inside the band (the band projection's
        QP is infeasible) is rejected like an unreachable sample: the step
        shrinks and the iterates stay feasible. A start that no spline of the
        file can bring inside the band (too few control points) is not
        frozen: until an iterate is feasible the trials are not filtered
        (the iterates then sit at the fit's level, as before the band
        projection existed).
        """
        return self._band_violation(x) <= self._band_limit

    def _trial(self, nlp, x: np.ndarray, direction: np.ndarray, alpha: float) -> tuple[np.ndarray, _Point] | None:
        """(linear step, evaluated re-projected point) for step alpha; None if it fails or is not finite."""
        linear = x - alpha * direction
        n = nlp.n_design
        linear[:n] = np.clip(linear[:n], self._lower[:n], self._upper[:n])
        try:
            projected = reproject_motion(
                nlp, linear, self._fit, task_rows=self._task_rows, force_columns=self._force_columns,
            )
            if not np.all(np.isfinite(projected)) or not self._reprojection_feasible(projected):
                return None
            point = self._evaluate(nlp, projected)
        except _TRIAL_FAILURES:
            return None
        return None if point is None else (linear, point)

    # --------------------------------------------------------------- solve
    def solve(self, nlp: NLP, x0: np.ndarray | None = None, observer: SolveObserver | None = None) -> SolveResult:
        """Run Algorithm 2 from x0 (default ``nlp.initial_guess()``).

        Args:
            nlp: The :class:`~codesign_nlp.nlp.robot.CodesignNLP`.
            x0: (n_variables,) start; it is re-projected onto the task
                constraints first (a no-op for ``nlp.initial_guess()``).
            observer: Told the start, every iterate and the result (an
                exception it raises leaves ``solve``).

        Returns:
            A :class:`SolveResult`; status ``"converged_gradient"``,
            ``"converged_relative_decrease"`` (success), ``"max_iterations"``,
            ``"step_size_collapsed"``, ``"infeasible_start"`` or
            ``"numerical_failure"`` (no success).

        Raises:
            NotSupportedError: an energy objective (``nlp.objective_linear``: positive work, electrical).
        """
        if nlp.objective_linear is not None:
            raise NotSupportedError(
                f"the projected gradient minimises least-squares objectives only; objective.kind = "
                f"'{nlp.problem.objective.kind}' (slack form with its own constraint rows) needs an Ipopt solver"
            )
        s = self.settings
        start = time.perf_counter()
        self._nlp = nlp
        x0 = nlp.initial_guess() if x0 is None else nlp.check_shape(x0)
        evaluations_before = nlp.jacobian_evaluations
        self._prepare(nlp)
        history = HistoryObserver()
        observers = CompositeObserver([history, observer])
        try:
            effort_initial = self._effort(nlp, x0)
        except _TRIAL_FAILURES:
            effort_initial = float("nan")
        observers.on_start(SolveStart(self.name, nlp.n_variables, nlp.constraint_lower.size, effort_initial,
                                      int(s.pg_max_iterations)))

        def result(status: str, success: bool, point_x: np.ndarray, effort: float, iterations: int) -> SolveResult:
            outcome = SolveResult(
                solver=self.name, status=status, success=success, iterations=iterations,
                wall_time_s=time.perf_counter() - start, x=point_x, effort_initial=effort_initial,
                effort_final=effort, jacobian_evaluations=nlp.jacobian_evaluations - evaluations_before,
                history=history.history(),
            )
            observers.on_finish(outcome)
            return outcome

        x_start = x0.copy()
        n = nlp.n_design
        x_start[:n] = np.clip(x_start[:n], self._lower[:n], self._upper[:n])
        try:
            x_start = reproject_motion(
                nlp, x_start, self._fit, task_rows=self._task_rows, force_columns=self._force_columns,
            )
        except _TRIAL_FAILURES:
            return result("infeasible_start", False, x0, effort_initial, 0)
        try:
            point = self._evaluate(nlp, x_start)
        except _TRIAL_FAILURES:
            point = None
        if point is None:
            return result("numerical_failure", False, x0, effort_initial, 0)
        self._band_limit = _FEASIBILITY_TOL if self._band_violation(point.x) <= _FEASIBILITY_TOL else np.inf

        def record(iteration: int, p: _Point, alpha: float, gradient_norm: float | None) -> None:
            observers.on_iteration(IterationRecord(
                iteration=iteration,
                effort=p.effort,
                elapsed_s=time.perf_counter() - start,
                constraint_violation=nlp.constraint_violation(p.x),
                details={"objective": p.objective, "step_size": alpha, "projected_gradient_norm": gradient_norm},
                x=p.x.copy(),
            ))

        alpha = float(s.step_size)
        last_step = 0.0  # the step that reached the current iterate
        iteration = 0
        while True:
            try:
                grad, G = self._gradient(nlp, point.x)
                direction = self._projected_direction(nlp, point.x, grad, G)
            except _TRIAL_FAILURES:
                record(iteration, point, last_step, None)
                return result("numerical_failure", False, point.x, point.effort, iteration)
            gradient_norm = float(np.max(np.abs(direction), initial=0.0))
            record(iteration, point, last_step, gradient_norm)
            if not np.all(np.isfinite(direction)):
                return result("numerical_failure", False, point.x, point.effort, iteration)
            if gradient_norm <= s.tolerance * max(1.0, abs(point.objective)):
                return result("converged_gradient", True, point.x, point.effort, iteration)
            if iteration >= s.pg_max_iterations:
                return result("max_iterations", False, point.x, point.effort, iteration)
            accepted = None
            smallest_step = _SMALLEST_STEP * max(1.0, float(np.max(np.abs(point.x))))
            for _ in range(_MAX_BACKTRACKS):
                if alpha * gradient_norm < smallest_step:
                    break
                trial = self._trial(nlp, point.x, direction, alpha)
                if trial is not None:
                    linear, candidate = trial
                    predicted = float(grad @ (linear - point.x))  # < 0 along a descent direction
                    if candidate.objective <= point.objective + _ARMIJO_C1 * predicted:
                        accepted = candidate
                        break
                alpha *= _BACKTRACK
            if accepted is None:
                return result("step_size_collapsed", False, point.x, point.effort, iteration)
            previous = point
            point = accepted
            self._band_limit = _FEASIBILITY_TOL if self._band_violation(point.x) <= _FEASIBILITY_TOL else np.inf
            last_step = alpha
            iteration += 1
            decrease = previous.objective - point.objective
            if decrease <= s.pg_relative_decrease * max(abs(previous.objective), 1e-300):
                record(iteration, point, last_step, None)
                return result("converged_relative_decrease", True, point.x, point.effort, iteration)
            alpha *= _GROW


def _make_projected_gradient(settings: SolverSettings, nlp: NLP) -> ProjectedGradientSolver:
    return ProjectedGradientSolver(settings, name="pg")


def register_projected_gradient(registry: SolverRegistry) -> None:
    """Register ``pg``."""
    registry.register("pg", PROJECTED_GRADIENT_DESCRIPTION, _make_projected_gradient)
