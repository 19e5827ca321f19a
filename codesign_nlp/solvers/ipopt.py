"""Ipopt (through CasADi) on a :class:`~codesign_nlp.nlp.transcription.CodesignNLP`.

The torque residual ``r(x)`` and its analytic sparse Jacobian enter CasADi as
``casadi.Callback`` external functions with declared Jacobian sparsity
(:class:`codesign_nlp.nlp.callbacks.SparseFunction`). The Hessian of the
Lagrangian passed through Ipopt's ``hess_lag`` is the Gauss-Newton
approximation of the effort plus the NLP's ``constraint_hessian_function``
(for :class:`~codesign_nlp.nlp.transcription.CodesignNLP` the exact CasADi
Hessian of the kinematic constraints; for
:class:`~codesign_nlp.nlp.legged.LeggedCodesignNLP` whatever its
``constraint_curvature`` selects, by default nothing)::

    H = lam_f * J_r^T J_r + sum_i lam_g,i * d^2 g_i / dx^2

(L-BFGS is available with ``hessian = "lbfgs"``). Callback objects are kept
alive as attributes for as long as the solver exists.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import casadi as ca
import numpy as np
import scipy.sparse as sp

from codesign_nlp.nlp.callbacks import SparseFunction
from codesign_nlp.exceptions import SolverError

__all__ = [
    "IpoptSolver",
    "SolveResult",
]

_ALLOWED_LINEAR_SOLVERS = ("mumps", "spral")


@dataclass
class SolveResult:
    """Outcome of one solver run (the schema of ``result.json``).

    Attributes:
        solver: Solver name (``ipopt``, ``pg``, ``ipopt-fd``, ``ipopt-ad``).
        status: Solver's own return status.
        success: True when the solver reports convergence.
        iterations: Iterations taken.
        wall_time_s: Wall time of the solve [s].
        x: Final variables.
        effort_initial: Effort at the initial point [N^2 m^2 s].
        effort_final: Effort at the final point [N^2 m^2 s].
        jacobian_evaluations: Torque-Jacobian evaluations.
        history: Per-iteration records ``{"iteration", "effort", "time_s",
            "constraint_violation"}``.
    """

    solver: str
    status: str
    success: bool
    iterations: int
    wall_time_s: float
    x: np.ndarray
    effort_initial: float
    effort_final: float
    jacobian_evaluations: int
    history: list[dict] = field(default_factory=list)


class _GaussNewtonHessian(ca.Callback):
    """Upper triangle of lam_f J^T J + Hessian of lam_g^T g (hess_lag)."""

    def __init__(self, nlp, jacobian_of):
        ca.Callback.__init__(self)
        self.nlp = nlp
        self.jacobian_of = jacobian_of
        n = nlp.n_variables
        pattern_r = sp.csc_matrix(
            (np.ones(nlp.residual_sparsity.nnz()), nlp.residual_sparsity.row(), nlp.residual_sparsity.colind()),
            shape=(nlp.n_residuals, n),
        )
        gn = sp.triu(pattern_r.T @ pattern_r).tocoo()
        hc = nlp.constraint_hessian_function.sparsity_out(0)
        rows = np.concatenate([gn.row, np.asarray(hc.get_triplet()[0], dtype=np.int64)]).astype(np.int64)
        cols = np.concatenate([gn.col, np.asarray(hc.get_triplet()[1], dtype=np.int64)]).astype(np.int64)
        keys = np.unique(cols.astype(np.int64) * n + rows)
        self.keys = keys
        self.sparsity = ca.Sparsity.triplet(n, n, (keys % n).tolist(), (keys // n).tolist())
        self.n_constraints = nlp.constraint_lower.size
        self.construct("gauss_newton_hessian", {})

    def get_n_in(self):
        return 4

    def get_n_out(self):
        return 1

    def get_sparsity_in(self, i):
        return [
            ca.Sparsity.dense(self.nlp.n_variables, 1),
            ca.Sparsity(0, 1),
            ca.Sparsity.dense(1, 1),
            ca.Sparsity.dense(self.n_constraints, 1),
        ][i]

    def get_sparsity_out(self, i):
        return self.sparsity

    def eval(self, arg):
        n = self.nlp.n_variables
        x = np.asarray(arg[0]).ravel()
        lam_f = float(arg[2])
        J = self.jacobian_of(x)
        gn = sp.triu(J.T @ J).tocoo()
        Hc = self.nlp.constraint_hessian_function(x, arg[3])
        r_c, c_c = Hc.sparsity().get_triplet()
        values = np.zeros(self.keys.size)
        np.add.at(values, np.searchsorted(self.keys, gn.col.astype(np.int64) * n + gn.row), lam_f * gn.data)
        if Hc.nnz():
            np.add.at(
                values,
                np.searchsorted(self.keys, np.asarray(c_c, dtype=np.int64) * n + np.asarray(r_c, dtype=np.int64)),
                np.asarray(Hc.nonzeros()),
            )
        # CasADi's triplet sparsity is column-major sorted, as are the keys.
        return [ca.DM(self.sparsity, values)]


class _IterationRecorder(ca.Callback):
    """Records effort and constraint violation at every Ipopt iteration."""

    def __init__(self, nx, ng, start):
        ca.Callback.__init__(self)
        self.nx, self.ng, self.start = nx, ng, start
        self.history: list[dict] = []
        self.construct("iteration_recorder", {})

    def get_n_in(self):
        return ca.nlpsol_n_out()

    def get_n_out(self):
        return 1

    def get_name_in(self, i):
        return ca.nlpsol_out(i)

    def get_name_out(self, i):
        return "ret"

    def get_sparsity_in(self, i):
        name = ca.nlpsol_out(i)
        if name in ("f",):
            return ca.Sparsity.scalar()
        if name in ("x", "lam_x"):
            return ca.Sparsity.dense(self.nx)
        if name in ("g", "lam_g"):
            return ca.Sparsity.dense(self.ng)
        return ca.Sparsity(0, 0)

    def eval(self, arg):
        self.history.append(
            {"iteration": len(self.history), "effort": float(arg[1]), "time_s": time.perf_counter() - self.start}
        )
        return [0]


class IpoptSolver:
    """Ipopt with analytic torque Jacobians.

    Args:
        settings: :class:`codesign_nlp.solvers.settings.SolverSettings`.
        name: Name written to results.
        jacobian: ``"analytic"`` (default) or a callable ``x -> (r, J)``
            returning the residual and a CSC Jacobian with the NLP's
            residual sparsity (used by ``ipopt-fd`` and ``ipopt-ad``).
        extra_options: Further ``nlpsol`` options (e.g. ``{"ipopt.mu_strategy":
            "adaptive"}``), applied last.
    """

    def __init__(self, settings, name: str = "ipopt", residual_and_jacobian=None, extra_options=None):
        linear_solver = getattr(settings, "linear_solver", "mumps")
        if linear_solver not in _ALLOWED_LINEAR_SOLVERS:
            raise SolverError(
                f"linear solver '{linear_solver}' is not available (the casadi wheel has {_ALLOWED_LINEAR_SOLVERS})"
            )
        self.settings = settings
        self.name = name
        self.residual_and_jacobian = residual_and_jacobian
        self.extra_options = dict(extra_options or {})

    def solve(self, nlp, x0: np.ndarray | None = None) -> SolveResult:
        """Solve the NLP from x0 (default: ``nlp.initial_guess()``)."""
        evaluate = self.residual_and_jacobian or nlp.residual_and_jacobian
        x0 = nlp.initial_guess() if x0 is None else nlp.check_shape(x0)
        residual_of = lambda x: evaluate(x)[0]  # noqa: E731
        jacobian_of = lambda x: evaluate(x)[1]  # noqa: E731
        evaluations_before = nlp.jacobian_evaluations
        self._residual = SparseFunction(
            "torque_residual", nlp.n_variables, nlp.n_residuals, residual_of, jacobian_of, nlp.residual_sparsity
        )
        x = ca.MX.sym("x", nlp.n_variables)
        r = self._residual(x)
        f = 0.5 * ca.dot(r, r)
        g = nlp.constraint_function(x)
        s = self.settings
        options = {
            "ipopt.max_iter": int(s.max_iterations),
            "ipopt.tol": float(s.tolerance),
            "ipopt.print_level": int(s.print_level),
            "ipopt.linear_solver": s.linear_solver,
            "print_time": False,
        }
        options.update(self.extra_options)
        start = time.perf_counter()
        self._recorder = _IterationRecorder(nlp.n_variables, nlp.constraint_lower.size, start)
        options["iteration_callback"] = self._recorder
        if s.hessian == "gauss-newton":
            self._hessian = _GaussNewtonHessian(nlp, jacobian_of)
            options["hess_lag"] = self._hessian
        else:
            options["ipopt.hessian_approximation"] = "limited-memory"
        solver = ca.nlpsol("codesign", "ipopt", {"x": x, "f": f, "g": g}, options)
        lower, upper = nlp.bounds()
        effort_initial = nlp.effort(x0)
        start = time.perf_counter()
        self._recorder.start = start
        try:
            solution = solver(x0=x0, lbx=lower, ubx=upper, lbg=nlp.constraint_lower, ubg=nlp.constraint_upper)
        except RuntimeError as error:  # a failing callback surfaces here
            raise SolverError(f"Ipopt failed: {error}") from error
        wall = time.perf_counter() - start
        stats = solver.stats()
        x_final = np.asarray(solution["x"]).ravel()
        history = self._recorder.history
        return SolveResult(
            solver=self.name,
            status=str(stats.get("return_status", "unknown")),
            success=bool(stats.get("success", False)),
            iterations=int(stats.get("iter_count", len(history))),
            wall_time_s=wall,
            x=x_final,
            effort_initial=effort_initial,
            effort_final=nlp.effort(x_final) if np.all(np.isfinite(x_final)) else float("nan"),
            jacobian_evaluations=nlp.jacobian_evaluations - evaluations_before,
            history=history,
        )
