"""Ipopt (through CasADi) on an NLP (:class:`~codesign_nlp.nlp.base.NLP`).

The torque residual ``r(x)`` and the constraint rows (``nlp.constraint_rows``)
with their analytic sparse Jacobians enter CasADi as ``casadi.Callback``
external functions with declared Jacobian sparsity
(:class:`codesign_nlp.nlp.callbacks.SparseFunction`). The objective gradient
``J_r^T r`` and the constraint Jacobian go to nlpsol as its ``grad_f`` and
``jac_g`` functions, one call each: CasADi's own differentiation of the
graph multiplies each callback's Jacobian by compressed seed matrices, which
on laikago_quasistatic_free.toml cost 34 ms a Jacobian against ~4 ms for the
blocks (Figure 4.10's solve: 55 s -> 44 s). The Hessian of the
Lagrangian passed through Ipopt's ``hess_lag`` is the Gauss-Newton
approximation of the effort plus the NLP's ``constraint_hessian_function``
(whatever the transcription option ``constraint_curvature`` selects:
:class:`~codesign_nlp.nlp.options.TranscriptionOptions`)::

    H = lam_f * J_r^T J_r + sum_i lam_g,i * d^2 g_i / dx^2

An energy objective (:mod:`codesign_nlp.nlp.energy`) adds the linear term
``c^T x`` (``nlp.objective_linear``) to ``f = 1/2 r^T r``; its curvature is
that of its constraint rows, in the second term.

(L-BFGS is available with ``hessian = "lbfgs"``).

Scaling. With ``constraint_scaling = "bounds"`` (the default) Ipopt sees
every constraint row divided by :func:`constraint_scales`, the half-width
``b_i = (upper_i - lower_i) / 2`` of its finite two-sided interval (1 for
equalities such as the trunk equation and for one-sided rows such as the
friction pyramid): a tracking row ``|p_a - p_ref,a| <= (1 - m) tol`` reads
``g / b`` in ``[-1, 1]``, a joint limit its angle over its half-range; an
orientation row ``1 - cos(theta)`` in ``[-1, 1 - cos(tol)]`` is divided by
about 0.5 (its value is quadratic in the angle: divided by ``1 - cos(tol)``
it made ur5_pick_place.toml run into its iteration limit). The multipliers
Ipopt hands to ``hess_lag`` belong to ``g / b``, so the NLP's curvature is
asked for ``lam / b``; the iteration observer sees ``g`` in its own units.
Ipopt's ``nlp_scaling_method = "gradient-based"`` then applies on top
(every function whose gradient at x0 exceeds 100 in max-norm is scaled down
to 100). Variables are not scaled: design variables [m] and control points
[rad] are O(0.1-1); the force variables [N] of legged problems are
O(body weight / feet) (not scaled either: laikago_quasistatic_legs.toml
converges in 36 iterations as it is). ``casadi`` 3.8's Ipopt interface does
not implement ``get_scaling_parameters``, so Ipopt's own
``nlp_scaling_method = "user-scaling"`` is not available; the scaling is
done in the formulation here. Callback objects are kept
alive as attributes for as long as the solver exists. The solve runs with one
BLAS thread (``threadpoolctl``): the dynamics work on 6x6 blocks, and
multi-threaded BLAS only contends on a loaded machine.

Ipopt's iteration callback tells the solve's
:class:`~codesign_nlp.solvers.base.SolveObserver` the effort and the largest
bound violation of every iterate (the history of the result is kept by a
:class:`~codesign_nlp.solvers.base.HistoryObserver`); an observer that
raises stops Ipopt and its exception leaves ``solve``. Registered as
``ipopt`` and ``ipopt-lbfgs`` (:func:`register_ipopt_solvers`).

Ctrl-C during the solve raises ``KeyboardInterrupt`` from ``solve`` once
Ipopt has stopped at the end of the iteration (the observer has seen that
iterate): :class:`_InterruptWatch` records the first SIGINT without raising,
since a ``KeyboardInterrupt`` raised inside an evaluation callback would be
taken by Ipopt for a failed evaluation (and a shorter step) or, in compiled
code, end Ipopt with ``NonIpopt_Exception_Thrown``; a second Ctrl-C raises
at once.
"""

from __future__ import annotations

import contextlib
import dataclasses
import signal
import threading
import time
from typing import TYPE_CHECKING, Protocol

import casadi as ca
import numpy as np
import scipy.sparse as sp
from threadpoolctl import threadpool_limits

from codesign_nlp.exceptions import SolverError
from codesign_nlp.nlp.callbacks import SparseFunction, buffer_input, write_buffer
from codesign_nlp.solvers.base import (
    CompositeObserver,
    HistoryObserver,
    IterationRecord,
    Multipliers,
    SolveObserver,
    SolveResult,
    SolverRegistry,
    SolveStart,
    checked_start,
    maximum_violation,
)
from codesign_nlp.solvers.gram import UpperGram
from codesign_nlp.solvers.settings import SolverSettings

if TYPE_CHECKING:
    from codesign_nlp.nlp.base import NLP

__all__ = [
    "IPOPT_DESCRIPTION",
    "IPOPT_LBFGS_DESCRIPTION",
    "IpoptSolver",
    "JacobianProvider",
    "constraint_scales",
    "register_ipopt_solvers",
]

_ALLOWED_LINEAR_SOLVERS = ("mumps", "spral")
IPOPT_DESCRIPTION = "Ipopt, analytic torque Jacobians, Gauss-Newton Hessian"
IPOPT_LBFGS_DESCRIPTION = "Ipopt, analytic torque Jacobians, L-BFGS Hessian approximation"


def constraint_scales(lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """Scale ``b_i`` of every constraint row: the half-width ``(upper_i - lower_i) / 2`` of a finite two-sided
    interval, 1 for an equality or a one-sided row.

    A tracking row ``|p_a - p_ref,a| <= (1 - m) tol`` gets ``b = (1 - m) tol``
    (Ipopt sees the band as +-1), a joint limit ``[lo, hi]`` its half-range,
    an orientation row ``[-1, 1 - cos(tol)]`` about 0.5 (essentially
    unscaled: its value ``1 - cos(theta)`` is quadratic in the angle, and
    scaling it by ``1 - cos(tol)`` made ur5_pick_place.toml run into its
    iteration limit), an equality ``0 = 0`` (trunk equation) or a ``>= 0``
    row (friction) 1.

    Args:
        lower, upper: (m,) row bounds (``-inf``/``inf`` where absent).

    Returns:
        (m,) positive scales; Ipopt sees ``g_i / b_i`` within ``[lower_i / b_i, upper_i / b_i]``.
    """
    lower, upper = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
    half_width = 0.5 * (upper - lower)
    usable = np.isfinite(half_width) & (half_width > 0.0)
    return np.where(usable, half_width, 1.0)


class JacobianProvider(Protocol):
    """Another source of the torque residual and its Jacobian: ``provider(x) -> (r, J)``.

    J is a ``scipy.sparse.csc_matrix`` with exactly the NLP's residual
    sparsity; ``jacobian_evaluations`` counts the Jacobians computed;
    ``residual(x)`` is r alone (line-search trial points).
    """

    jacobian_evaluations: int

    def __call__(self, x: np.ndarray) -> tuple[np.ndarray, sp.csc_matrix]: ...

    def residual(self, x: np.ndarray) -> np.ndarray: ...


class _GaussNewtonHessian(ca.Callback):
    """Upper triangle of lam_f J^T J + Hessian of lam_g^T g (hess_lag)."""

    def __init__(self, nlp: NLP, jacobian_of, row_scales: np.ndarray):
        ca.Callback.__init__(self)
        self.nlp = nlp
        self.jacobian_of = jacobian_of
        self.row_scales = row_scales  # Ipopt's multipliers belong to g / b: the NLP's are lam / b
        n = nlp.n_variables
        sparsity = nlp.residual_sparsity
        self.gram = UpperGram(np.asarray(sparsity.colind()), np.asarray(sparsity.row()), sparsity.size1())
        gn_keys = self.gram.cols * n + self.gram.rows
        hc = nlp.constraint_hessian_function.sparsity_out(0)
        hc_rows, hc_cols = (np.asarray(v, dtype=np.int64) for v in hc.get_triplet())
        hc_keys = hc_cols * n + hc_rows  # column-major, as the values
        keys = np.unique(np.concatenate([gn_keys, hc_keys]))
        self.keys = keys
        self._gram_targets = np.searchsorted(keys, gn_keys)
        self._constraint_targets = np.searchsorted(keys, hc_keys)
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

    def _values(self, x: np.ndarray, lam_f: float, lam_g: np.ndarray) -> np.ndarray:
        """The nonzeros of :attr:`sparsity` (column-major, as the keys)."""
        J = self.jacobian_of(x)
        values = np.zeros(self.keys.size)
        values[self._gram_targets] += lam_f * self.gram.values(J.data)
        if self._constraint_targets.size:
            values[self._constraint_targets] += self.nlp.constraint_hessian_values(x, lam_g / self.row_scales)
        if self.nlp.has_objective_curvature and lam_f != 0.0:
            values[self._constraint_targets] += lam_f * self.nlp.objective_curvature_values(x)
        return values

    def eval(self, arg):
        values = self._values(np.asarray(arg[0]).ravel(), float(arg[2]), np.asarray(arg[3]).ravel())
        return [ca.DM(self.sparsity, values)]

    def has_eval_buffer(self):
        return True

    def eval_buffer(self, arg, res):
        values = self._values(buffer_input(arg[0]), float(buffer_input(arg[2])[0]),
                              buffer_input(arg[3]))
        write_buffer(res[0], values)
        return 0


class _PointFunction(ca.Callback):
    """``(x, p) -> (value, derivative)`` for nlpsol's ``grad_f`` and ``jac_g`` options.

    Given these, CasADi evaluates the objective gradient and the constraint
    Jacobian by one call each, instead of differentiating its graph of
    external functions (a forward sweep with compressed seeds, which
    multiplies the callback's Jacobian by the seed matrices: 34 ms against
    ~4 ms for the Jacobian itself on laikago_quasistatic_free.toml).

    Args:
        name: Function name.
        n: Length of x.
        names: Output names (nlpsol's, e.g. ``("g", "jac_g_x")``).
        sparsities: Output sparsities.
        evaluate: ``x -> (value nonzeros, derivative nonzeros)`` (column-major).
    """

    def __init__(self, name: str, n: int, names: tuple[str, str], sparsities: tuple, evaluate):
        ca.Callback.__init__(self)
        self.n = int(n)
        self.names = names
        self.sparsities = sparsities
        self.evaluate = evaluate
        self.construct(name, {})

    def get_n_in(self):
        return 2

    def get_n_out(self):
        return 2

    def get_name_in(self, i):
        return ("x", "p")[i]

    def get_name_out(self, i):
        return self.names[i]

    def get_sparsity_in(self, i):
        return ca.Sparsity.dense(self.n, 1) if i == 0 else ca.Sparsity(0, 1)

    def get_sparsity_out(self, i):
        return self.sparsities[i]

    def eval(self, arg):
        values = self.evaluate(np.asarray(arg[0]).ravel())
        return [ca.DM(sparsity, np.asarray(v, dtype=float).ravel()) for sparsity, v in zip(self.sparsities, values)]

    def has_eval_buffer(self):
        return True

    def eval_buffer(self, arg, res):
        for out, values in zip(res, self.evaluate(buffer_input(arg[0]))):
            write_buffer(out, values)
        return 0


class _NlpFunctions:
    """The NLP as CasADi functions for nlpsol: ``f = 1/2 r^T r (+ c^T x)``, ``g / b``, and their derivatives.

    The torque residual and the rows are external functions (Callbacks,
    kept alive here: CasADi holds them weakly). The objective gradient
    ``J^T r (+ c)`` and the scaled constraint Jacobian ``diag(1/b) dg/dx``
    are given to nlpsol as ``grad_f`` and ``jac_g`` (:class:`_PointFunction`).

    Args:
        nlp: The NLP.
        residual_of: ``x -> r`` (torques only: line-search trial points).
        evaluate: ``x -> (r, J)`` (the NLP's or a provider's, cached by x).
        row_scales: (m,) the constraint rows' scales b (Ipopt sees ``g / b``).
    """

    def __init__(self, nlp: NLP, residual_of, evaluate, row_scales: np.ndarray):
        self.evaluate = evaluate
        n, rows = nlp.n_variables, nlp.constraint_rows
        self.residual = SparseFunction(
            "torque_residual", n, nlp.residual_sparsity.size1(), residual_of, self.jacobian_of, nlp.residual_sparsity,
        )
        entry_scales = 1.0 / row_scales[np.asarray(rows.sparsity.row(), dtype=np.int64)]  # of dg/dx's nonzeros

        def scaled_values(y: np.ndarray) -> np.ndarray:
            return rows.values(y) / row_scales

        def scaled_jacobian(y: np.ndarray) -> sp.csc_matrix:
            J = rows.jacobian(y)
            with np.errstate(over="ignore", invalid="ignore"):  # overflow: inf, which Ipopt reports as a failure
                return sp.csc_matrix((J.data * entry_scales, J.indices, J.indptr), shape=J.shape)

        linear = nlp.objective_linear  # an energy objective's c^T x (slack form, zero Hessian)

        def objective_and_gradient(y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            residual, J = evaluate(y)
            with np.errstate(over="ignore", invalid="ignore"):  # overflow: inf, which Ipopt reports as a failure
                value, gradient = 0.5 * float(residual @ residual), J.T @ residual
            if linear is not None:
                value, gradient = value + float(linear @ y), gradient + linear
            return np.array([value]), gradient

        self.constraints = SparseFunction(
            "constraint_rows", n, rows.n_rows, scaled_values, scaled_jacobian, rows.sparsity
        )
        self.constraint_jacobian = _PointFunction(
            "constraint_jacobian", n, ("g", "jac_g_x"), (ca.Sparsity.dense(rows.n_rows, 1), rows.sparsity),
            lambda y: (scaled_values(y), scaled_jacobian(y).data),
        )
        self.objective_gradient = _PointFunction(
            "objective_gradient", n, ("f", "grad_f_x"), (ca.Sparsity.dense(1, 1), ca.Sparsity.dense(n, 1)),
            objective_and_gradient,
        )
        x = ca.MX.sym("x", n)
        r = self.residual(x)
        f = 0.5 * ca.dot(r, r)
        if linear is not None:
            f = f + ca.dot(ca.DM(linear), x)
        self.problem = {"x": x, "f": f, "g": self.constraints(x)}

    def jacobian_of(self, x: np.ndarray) -> sp.csc_matrix:
        """The torque residual's Jacobian ``J_r`` at x (of ``evaluate``, cached by x there)."""
        return self.evaluate(x)[1]

    @property
    def derivative_options(self) -> dict:
        """nlpsol's ``grad_f`` and ``jac_g`` options."""
        return {"grad_f": self.objective_gradient, "jac_g": self.constraint_jacobian}


class _IterationCallback(ca.Callback):
    """Ipopt's iteration callback: tells the observer the effort and violation of every iterate.

    An exception raised by the observer is kept in :attr:`error` and asks
    Ipopt to stop (return value 1); the solver raises it once Ipopt has
    returned. Ipopt is also asked to stop once :attr:`interrupt` (the
    solve's :class:`_InterruptWatch`) has seen Ctrl-C.
    """

    def __init__(self, observer: SolveObserver, lower, upper, g_lower, g_upper, row_scales):
        ca.Callback.__init__(self)
        self.observer = observer
        self.row_scales = np.asarray(row_scales, dtype=float)  # Ipopt's g is g / b
        self.bounds = (np.asarray(lower, dtype=float), np.asarray(upper, dtype=float),
                       np.asarray(g_lower, dtype=float), np.asarray(g_upper, dtype=float))
        self.nx, self.ng = self.bounds[0].size, self.bounds[2].size
        self.start = time.perf_counter()
        self.iterations = 0
        self.error: BaseException | None = None
        self.interrupt: _InterruptWatch | None = None
        self.last_finite_x: np.ndarray | None = None  # the last iterate whose x, f and g are all finite
        self._x, self._f, self._g = (ca.nlpsol_out().index(name) for name in ("x", "f", "g"))
        self.construct("iteration_callback", {})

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
        x, g = np.asarray(arg[self._x]).ravel(), np.asarray(arg[self._g]).ravel() * self.row_scales
        if np.all(np.isfinite(x)) and np.all(np.isfinite(g)) and np.isfinite(float(arg[self._f])):
            self.last_finite_x = x.copy()
        record = IterationRecord(
            iteration=self.iterations,
            effort=float(arg[self._f]),
            elapsed_s=time.perf_counter() - self.start,
            constraint_violation=maximum_violation(x, g, *self.bounds),
            x=x.copy(),
        )
        self.iterations += 1
        try:
            self.observer.on_iteration(record)
        except (Exception, KeyboardInterrupt) as error:  # noqa: BLE001 - re-raised by IpoptSolver.solve after Ipopt stops
            self.error = error
            return [1]
        return [1] if self.interrupt is not None and self.interrupt.interrupted else [0]


class _InterruptWatch:
    """Records whether SIGINT arrived during a ``with`` block; a second SIGINT goes to the previous handler.

    Only in the main thread (the only one Python delivers signals to) and
    when SIGINT has a Python handler; elsewhere :attr:`interrupted` stays
    False and nothing is installed.
    """

    def __init__(self) -> None:
        self.interrupted = False
        self._previous = None

    def _handler(self, signum, frame) -> None:
        if self.interrupted:
            self._previous(signum, frame)
        self.interrupted = True

    def __enter__(self) -> _InterruptWatch:
        if threading.current_thread() is threading.main_thread():
            previous = signal.getsignal(signal.SIGINT)
            if callable(previous):
                self._previous = previous
                signal.signal(signal.SIGINT, self._handler)
        return self

    def __exit__(self, *exc_info) -> None:
        if self._previous is not None:
            signal.signal(signal.SIGINT, self._previous)


class IpoptSolver:
    """Ipopt with analytic torque Jacobians (or those of a provider).

    Args:
        settings: :class:`codesign_nlp.solvers.settings.SolverSettings`.
        name: Name written to results.
        residual_and_jacobian: None (default: the NLP's analytic
            ``residual_and_jacobian``) or a :class:`JacobianProvider`
            returning the residual and a CSC Jacobian with the NLP's
            residual sparsity, whose own count is then reported (used by
            ``ipopt-fd`` and ``ipopt-ad``).
        extra_options: Further ``nlpsol`` options (e.g. ``{"ipopt.mu_strategy":
            "adaptive"}``), applied last.
        description: One line for the help text.
    """

    def __init__(
        self,
        settings: SolverSettings,
        name: str = "ipopt",
        residual_and_jacobian: JacobianProvider | None = None,
        extra_options: dict | None = None,
        description: str = IPOPT_DESCRIPTION,
    ):
        if settings.linear_solver not in _ALLOWED_LINEAR_SOLVERS:
            raise SolverError(
                f"linear solver '{settings.linear_solver}' is not available "
                f"(the casadi wheel has {_ALLOWED_LINEAR_SOLVERS})"
            )
        self.settings = settings
        self.name = name
        self.description = description
        self.residual_and_jacobian = residual_and_jacobian
        self.extra_options = dict(extra_options or {})

    def _jacobian_evaluations(self, nlp: NLP) -> int:
        """The running count of torque-Jacobian evaluations (the provider's, else the NLP's)."""
        if self.residual_and_jacobian is not None:
            return self.residual_and_jacobian.jacobian_evaluations
        return nlp.jacobian_evaluations

    def solve(self, nlp: NLP, x0: np.ndarray | None = None, observer: SolveObserver | None = None) -> SolveResult:
        """Solve the NLP from x0 (default: ``nlp.initial_guess()``), telling observer every iteration.

        The result carries the final point's multipliers in the NLP's units
        (Ipopt's rows are ``g / b``: ``lam = lam_Ipopt / b``).

        Raises:
            SolverError: Ipopt failed (e.g. a callback raised).
            Exception: whatever the observer raised (Ipopt is stopped first).
        """
        provider = self.residual_and_jacobian
        x0 = checked_start(nlp, x0)
        # trial points: torques only; the Jacobian when Ipopt asks for it
        residual_of = nlp.residual if provider is None else provider.residual
        evaluate = nlp.residual_and_jacobian if provider is None else provider
        evaluations_before = self._jacobian_evaluations(nlp)
        s = self.settings
        row_scales = (constraint_scales(nlp.constraint_lower, nlp.constraint_upper)
                      if s.constraint_scaling == "bounds" else np.ones(nlp.constraint_lower.size))
        self._functions = _NlpFunctions(nlp, residual_of, evaluate, row_scales)
        options = {
            "ipopt.max_iter": int(s.max_iterations),
            "ipopt.tol": float(s.tolerance),
            "ipopt.print_level": int(s.print_level),
            "ipopt.linear_solver": s.linear_solver,
            "print_time": False,
            **{f"ipopt.{key}": value for key, value in {**s.barrier_options(), **s.linear_solver_options()}.items()},
            **self._functions.derivative_options,
        }
        if s.print_level == 0:
            options["ipopt.sb"] = "yes"  # print_level 0 still prints Ipopt's banner; "sb" hides it
            options["show_eval_warnings"] = False  # "NaN detected": Ipopt already stops on it (Invalid_Number_Detected)
        options.update(self.extra_options)
        lower, upper = nlp.bounds()
        history = HistoryObserver()
        observers = CompositeObserver([history, observer])
        self._callback = _IterationCallback(observers, lower, upper, nlp.constraint_lower, nlp.constraint_upper,
                                            row_scales)
        options["iteration_callback"] = self._callback
        if s.hessian == "gauss-newton":
            self._hessian = _GaussNewtonHessian(nlp, self._functions.jacobian_of, row_scales)
            options["hess_lag"] = self._hessian
        else:
            options["ipopt.hessian_approximation"] = "limited-memory"
        solver = ca.nlpsol("codesign", "ipopt", self._functions.problem, options)
        effort_initial = nlp.effort(x0)
        observers.on_start(SolveStart(self.name, nlp.n_variables, nlp.constraint_lower.size, effort_initial,
                                      int(s.max_iterations)))
        start = time.perf_counter()
        self._callback.start = start
        watch = _InterruptWatch()
        self._callback.interrupt = watch
        try:
            with watch, threadpool_limits(limits=1, user_api="blas"):  # 6x6 blocks: BLAS threads only contend
                solution = solver(x0=x0, lbx=lower, ubx=upper, lbg=nlp.constraint_lower / row_scales,
                                  ubg=nlp.constraint_upper / row_scales)
        except RuntimeError as error:  # a failing callback surfaces here
            if watch.interrupted or "KeyboardInterrupt" in str(error):  # Ctrl-C inside a callback, wrapped by CasADi
                raise KeyboardInterrupt(str(error)) from error
            raise SolverError(f"Ipopt failed: {error}") from error
        if watch.interrupted:  # Ctrl-C: Ipopt stopped at the end of the iteration
            raise KeyboardInterrupt("Ipopt interrupted")
        if self._callback.error is not None:
            raise self._callback.error
        wall = time.perf_counter() - start
        stats = solver.stats()
        x_final = np.asarray(solution["x"]).ravel()
        status = str(stats.get("return_status", "unknown"))
        if not np.all(np.isfinite(x_final)):  # a non-finite iterate: keep the last finite one (or the start)
            x_final = x0.copy() if self._callback.last_finite_x is None else self._callback.last_finite_x
            status = f"{status} (non-finite iterate; the last finite one is kept)"
        result = SolveResult(
            solver=self.name,
            status=status,
            success=bool(stats.get("success", False)),
            iterations=int(stats.get("iter_count", len(history.records))),
            wall_time_s=wall,
            x=x_final,
            effort_initial=effort_initial,
            effort_final=nlp.effort(x_final),
            jacobian_evaluations=self._jacobian_evaluations(nlp) - evaluations_before,
            history=history.history(),
            multipliers=Multipliers(np.asarray(solution["lam_g"]).ravel() / row_scales,
                                    np.asarray(solution["lam_x"]).ravel()),
        )
        observers.on_finish(result)
        return result


def _make_ipopt(settings: SolverSettings, nlp: NLP) -> IpoptSolver:
    return IpoptSolver(settings, name="ipopt", description=IPOPT_DESCRIPTION)


def _make_ipopt_lbfgs(settings: SolverSettings, nlp: NLP) -> IpoptSolver:
    return IpoptSolver(settings, name="ipopt-lbfgs", description=IPOPT_LBFGS_DESCRIPTION)


def register_ipopt_solvers(registry: SolverRegistry) -> None:
    """Register ``ipopt`` and ``ipopt-lbfgs``."""
    registry.register("ipopt", IPOPT_DESCRIPTION, _make_ipopt)
    registry.register("ipopt-lbfgs", IPOPT_LBFGS_DESCRIPTION, _make_ipopt_lbfgs, fixed_settings={"hessian": "lbfgs"})
