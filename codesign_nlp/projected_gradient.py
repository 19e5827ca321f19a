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
4. Re-projection onto the equalities with the design held fixed (line 7,
   eq. 3.3.26 replaced by inverse kinematics as the thesis does for the 2-R
   arm, section 4.1.1): IK at every sample on the new design, warm-started
   per sample from the current motion, then the least-squares B-spline fit of
   eq. 3.2.14. The tracking error after it is the fit's residual.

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
iterate), one constraint Jacobian, per trial step one IK re-projection and one
torque-only evaluation (no derivatives).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from .dynamics import serial_chain_inverse_dynamics
from .exceptions import CodesignError
from .inverse_kinematics import track_positions
from .ipopt_solver import SolveResult

__all__ = [
    "ProjectedGradientSolver",
    "reproject_motion",
    "smoothed_l1_penalty",
    "smoothed_l1_penalty_derivative",
    "tangent_basis",
]

_ARMIJO_C1 = 1e-4  # sufficient-decrease fraction of the predicted decrease
_BACKTRACK = 0.5  # step shrink factor
_GROW = 2.0  # next iteration's first trial = _GROW * accepted step
_MAX_BACKTRACKS = 60  # 0.5^60 ~ 1e-18: the step has collapsed
_SMALLEST_STEP = 1e-12  # the step has collapsed when alpha |P grad|_inf < this * max(1, |x|_inf)
_RANK_RCOND = 1e-8  # SVD rank cut of the motion block, relative to its largest singular value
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
        U, s, Vt = np.linalg.svd(block, full_matrices=m < n)  # full V only when A_k has a null space
        rank = int(np.sum(s > rcond * s[0])) if s.size and s[0] > 0 else 0
        pinv = (Vt[:rank].T / s[:rank]) @ U[:, :rank].T  # (n_motion_k, n_rows_k)
        compensation.append(-pinv @ design_jacobian[rows])
        null.append(Vt[rank:].T)
    return compensation, null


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


def _project(N: np.ndarray, grad: np.ndarray) -> np.ndarray:
    """``N (N^T N)^-1 N^T grad`` (eq. 3.3.24); zero for an empty basis."""
    if N.shape[1] == 0:
        return np.zeros_like(grad)
    coefficients, *_ = np.linalg.lstsq(N.T @ N, N.T @ grad, rcond=None)
    return N @ coefficients


# ------------------------------------------------------------- re-projection
def reproject_motion(nlp, x: np.ndarray, fit_matrices: list[np.ndarray] | None = None) -> np.ndarray:
    """Back onto the task constraints with the design held fixed (line 7 of Algorithm 2).

    IK at every sample of every task on the design of x, each sample
    warm-started from x's own motion at that sample (so the IK branch is
    kept), then the B-spline least-squares fit (eq. 3.2.14). Replaces
    eq. 3.3.26 as the thesis does for the 2-R arm.

    Args:
        nlp: The :class:`~codesign_nlp.transcription.CodesignNLP`.
        x: (n_variables,) point; its design is kept.
        fit_matrices: Per task the (n_control, N) pseudo-inverse of the value
            basis (computed if None).

    Returns:
        x with every task's control points replaced.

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
        settings: :class:`~codesign_nlp.solver_settings.SolverSettings`; reads
            ``penalty_weight`` (lambda), ``penalty_smoothing`` (eps),
            ``step_size`` (first trial step), ``pg_max_iterations``,
            ``pg_relative_decrease`` and ``tolerance`` (projected-gradient
            stop).
        name: Solver name written to results.

    ``solve`` returns a :class:`~codesign_nlp.ipopt_solver.SolveResult`
    whose history has one record per iterate, iterate 0 being the start:
    ``{"iteration", "effort", "objective", "time_s", "constraint_violation",
    "step_size", "projected_gradient_norm"}`` (Figure 4.2).
    """

    def __init__(self, settings, name: str = "pg"):
        self.settings = settings
        self.name = name

    # -------------------------------------------------------------- pieces
    def _prepare(self, nlp) -> None:
        """Row sets and fit matrices of the NLP (once per solve)."""
        names = list(nlp.constraint_names)
        tracking = np.array([".tracking[" in n for n in names], dtype=bool)
        self._equality_rows = np.flatnonzero(tracking)
        self._task_equality_rows = []
        position = {row: i for i, row in enumerate(self._equality_rows)}
        for task in nlp.tasks:
            prefix = f"{task.name}.tracking["
            rows = [position[r] for r in self._equality_rows if names[r].startswith(prefix)]
            self._task_equality_rows.append(np.array(rows, dtype=int))
        # inequalities g_i(x) <= 0: sign * (g_row - bound) for every finite bound of a non-tracking row
        rows, signs, bounds = [], [], []
        for r in np.flatnonzero(~tracking):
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
        """Effort without derivatives (the same recursion as the NLP's residual)."""
        design = nlp.design(x)
        phi = nlp.rule.link_inertias(design)
        total = 0.0
        for task in nlp.tasks:
            q, dq, ddq = nlp.motion(x, task)
            tau, _ = serial_chain_inverse_dynamics(
                design.screws(task.chain), phi[list(task.joint_indices)], q, dq, ddq, nlp.base_acceleration,
            )
            total += 0.5 * task.weight * task.dt * float(np.sum(tau * tau))
        return total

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
        A = G[self._equality_rows]
        A_design = A[:, : nlp.n_design].toarray()
        blocks = []
        for task, rows in zip(nlp.tasks, self._task_equality_rows):
            columns = slice(task.offset, task.offset + task.n_variables)
            blocks.append((rows, columns, A[rows][:, columns].toarray()))
        compensation, null = _motion_compensation(A_design, blocks)
        free = np.ones(nlp.n_design, dtype=bool)
        xi = x[: nlp.n_design]
        while True:
            N = _assemble_basis(compensation, null, blocks, nlp.n_variables, free)
            projected = _project(N, grad)
            step_xi = -projected[: nlp.n_design]
            blocked = free & (
                ((xi <= self._lower[: nlp.n_design] + _BOUND_TOL) & (step_xi < 0))
                | ((xi >= self._upper[: nlp.n_design] - _BOUND_TOL) & (step_xi > 0))
            )
            if not blocked.any():
                return projected
            free &= ~blocked

    def _trial(self, nlp, x: np.ndarray, direction: np.ndarray, alpha: float) -> tuple[np.ndarray, _Point] | None:
        """(linear step, evaluated re-projected point) for step alpha; None if it fails or is not finite."""
        linear = x - alpha * direction
        n = nlp.n_design
        linear[:n] = np.clip(linear[:n], self._lower[:n], self._upper[:n])
        try:
            projected = reproject_motion(nlp, linear, self._fit)
            if not np.all(np.isfinite(projected)):
                return None
            point = self._evaluate(nlp, projected)
        except _TRIAL_FAILURES:
            return None
        return None if point is None else (linear, point)

    # --------------------------------------------------------------- solve
    def solve(self, nlp, x0: np.ndarray | None = None) -> SolveResult:
        """Run Algorithm 2 from x0 (default ``nlp.initial_guess()``).

        Args:
            nlp: The :class:`~codesign_nlp.transcription.CodesignNLP`.
            x0: (n_variables,) start; it is re-projected onto the task
                constraints first (a no-op for ``nlp.initial_guess()``).

        Returns:
            A :class:`SolveResult`; status ``"converged_gradient"``,
            ``"converged_relative_decrease"`` (success), ``"max_iterations"``,
            ``"step_size_collapsed"``, ``"infeasible_start"`` or
            ``"numerical_failure"`` (no success).
        """
        s = self.settings
        start = time.perf_counter()
        self._nlp = nlp
        x0 = nlp.initial_guess() if x0 is None else nlp.check_shape(x0)
        evaluations_before = nlp.jacobian_evaluations
        self._prepare(nlp)
        history: list[dict] = []
        try:
            effort_initial = self._effort(nlp, x0)
        except _TRIAL_FAILURES:
            effort_initial = float("nan")

        def result(status: str, success: bool, point_x: np.ndarray, effort: float, iterations: int) -> SolveResult:
            return SolveResult(
                solver=self.name, status=status, success=success, iterations=iterations,
                wall_time_s=time.perf_counter() - start, x=point_x, effort_initial=effort_initial,
                effort_final=effort, jacobian_evaluations=nlp.jacobian_evaluations - evaluations_before,
                history=history,
            )

        x_start = x0.copy()
        n = nlp.n_design
        x_start[:n] = np.clip(x_start[:n], self._lower[:n], self._upper[:n])
        try:
            x_start = reproject_motion(nlp, x_start, self._fit)
        except _TRIAL_FAILURES:
            return result("infeasible_start", False, x0, effort_initial, 0)
        try:
            point = self._evaluate(nlp, x_start)
        except _TRIAL_FAILURES:
            point = None
        if point is None:
            return result("numerical_failure", False, x0, effort_initial, 0)

        def record(iteration: int, p: _Point, alpha: float, gradient_norm: float | None) -> None:
            history.append({
                "iteration": iteration,
                "effort": p.effort,
                "objective": p.objective,
                "time_s": time.perf_counter() - start,
                "constraint_violation": nlp.constraint_violation(p.x),
                "step_size": alpha,
                "projected_gradient_norm": gradient_norm,
            })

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
            last_step = alpha
            iteration += 1
            decrease = previous.objective - point.objective
            if decrease <= s.pg_relative_decrease * max(abs(previous.objective), 1e-300):
                record(iteration, point, last_step, None)
                return result("converged_relative_decrease", True, point.x, point.effort, iteration)
            alpha *= _GROW
