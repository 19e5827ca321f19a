"""Solver settings, kept apart from the problem statement.

Like rockit, the :class:`~codesign_nlp.problem.spec.Problem` says *what* is
optimised and :class:`SolverSettings` says *how*: the same problem can be
solved with other settings without touching it. A problem file's
``[solver]`` table is read into a ``SolverSettings`` by
:func:`codesign_nlp.problem.load.load_solver_settings`; every key and its default
is in ``docs/problem-files.md``. How the problem is transcribed into an NLP
is not a solver setting: see :class:`codesign_nlp.nlp.options.TranscriptionOptions`.

Two solvers read these settings:

* the Ipopt NLP (``max_iterations``, ``tolerance``, ``hessian``,
  ``linear_solver``, ``print_level``), see :meth:`SolverSettings.ipopt_options`;
* the thesis's projected-gradient method (Algorithm 2, eqs. 3.3.23-3.3.25):
  ``penalty_weight`` (lambda), ``penalty_smoothing`` (epsilon),
  ``step_size``, ``pg_max_iterations``, ``pg_relative_decrease``.

Only the linear solvers shipped in the casadi wheel are accepted (MUMPS and
SPRAL); the HSL solvers (``ma27``, ``ma57``, ``ma77``, ``ma86``, ``ma97``) are
not in it, and asking Ipopt for ``ma97`` there crashes the process instead of
raising an error.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

from codesign_nlp.exceptions import InputValueError, SolverError

__all__ = [
    "CONSTRAINT_SCALINGS",
    "HESSIANS",
    "LINEAR_SOLVERS",
    "MAX_ITERATIONS",
    "MUMPS_ORDERINGS",
    "MU_STRATEGIES",
    "REFINEMENT_KEYS",
    "RefinementSettings",
    "SCALING_METHODS",
    "SolverSettings",
]

HESSIANS = ("gauss-newton", "lbfgs")
MAX_ITERATIONS = 10_000_000
"""Largest iteration limit (Ipopt's ``max_iter`` is a C int: larger values would wrap)."""
LINEAR_SOLVERS = ("mumps", "spral")
MU_STRATEGIES = ("monotone", "adaptive")
SCALING_METHODS = ("gradient-based", "none")
CONSTRAINT_SCALINGS = ("none", "bounds")
MUMPS_ORDERINGS = {"amd": 0, "amf": 2, "pord": 4, "metis": 5, "qamd": 6, "auto": 7}
"""``mumps_ordering`` -> Ipopt's ``mumps_pivot_order`` (MUMPS ``ICNTL(7)``; 3, SCOTCH, is not in the wheel)."""
_HSL_SOLVERS = ("ma27", "ma57", "ma77", "ma86", "ma97", "pardiso", "pardisomkl", "wsmp")


@dataclass(frozen=True)
class SolverSettings:
    """How to solve a problem (never part of the Problem itself).

    Attributes:
        max_iterations: Ipopt iteration limit (``max_iter``), 1..10^7.
        tolerance: Ipopt convergence tolerance (``tol``), > 0.
        hessian: ``"gauss-newton"`` (the NLP supplies the Gauss-Newton
            Hessian ``J^T J`` of the effort; Ipopt ``hessian_approximation =
            exact``) or ``"lbfgs"`` (Ipopt ``limited-memory``).
        linear_solver: Ipopt's sparse linear solver, ``"mumps"`` or
            ``"spral"`` (HSL solvers are refused: not in the casadi wheel).
        print_level: Ipopt verbosity 0-12.
        penalty_weight: Projected gradient: weight lambda > 0 of the smoothed
            exact penalty of the inequalities (eq. 3.3.23).
        penalty_smoothing: Projected gradient: smoothing epsilon > 0 of the
            penalty p_eps (eq. 3.3.23), in the units of the constraint.
        step_size: Projected gradient: initial step size > 0 (backtracked).
        pg_max_iterations: Projected gradient: iteration limit, 1..10^7.
        pg_relative_decrease: Projected gradient: stop when the objective
            decreases by less than this fraction in an iteration, >= 0.
        mu_strategy: Ipopt ``mu_strategy``, ``"monotone"`` (Ipopt's default,
            kept: see README for the measurement) or ``"adaptive"``.
        nlp_scaling_method: Ipopt ``nlp_scaling_method``,
            ``"gradient-based"`` (Ipopt's default: every function scaled so
            that its gradient at x0 is at most 100 in norm) or ``"none"``
            (``equilibration-based`` needs HSL's MC19, not in the wheel).
        bound_push: Ipopt ``bound_push`` > 0 (default 0.01): how far x0 is
            pushed inside the variable bounds.
        constraint_scaling: ``"bounds"`` (default) or ``"none"``: with
            ``"bounds"`` every constraint row ``g_i`` is handed to Ipopt as
            ``g_i / b_i`` with ``b_i`` the half-width of its finite two-sided
            interval (1 for equalities and one-sided rows), so that a
            tracking row of band ``(1 - m) tol`` reads +-1 (see
            :func:`codesign_nlp.solvers.ipopt.constraint_scales`). Chosen by
            measurement (README, "SE(3) paths and robust Ipopt"): on a helix with too few
            control points Ipopt then reports Infeasible_Problem_Detected
            instead of running into its iteration limit with the barrier
            parameter stuck; the thesis files pin ``"none"``.
        mu_init: Ipopt ``mu_init`` > 0 (default 0.1, Ipopt's): the first
            barrier parameter. A start near an optimum (a refinement level's
            warm start) keeps more of its progress with a small one.
        mu_superlinear_decrease_power: Ipopt ``mu_superlinear_decrease_power``
            in (1, 2) (default 1.5, Ipopt's): the monotone barrier update is
            ``mu <- max(tol / 11, min(0.2 mu, mu^power))``. The refinement's
            finer levels use 1.99: from their ``mu_init = 1e-4`` the barrier
            reaches its last value ``tol / 11`` in one update instead of two
            (the same final barrier, so the same accuracy; see
            :data:`codesign_nlp.app.refine.WARM_START_OVERRIDES`).
        mumps_ordering: The fill-reducing ordering MUMPS uses on Ipopt's KKT
            matrix (Ipopt ``mumps_pivot_order``, a key of
            :data:`MUMPS_ORDERINGS`): ``"amd"`` (default) or ``"auto"``
            (Ipopt's default, MUMPS's choice: METIS on these problems),
            ``"metis"``, ``"qamd"``, ``"amf"``, ``"pord"``. Measured (Ipopt's
            ``print_timing_statistics``, CPU of its linear solves):
            laikago_quasistatic_legs.toml 0.57 s against 0.93 s with
            ``"auto"``, laikago_quasistatic_free.toml 13.1 s in 282 iterations
            against 20.8-22.0 s in 270 (QAMD 15.0 s in 271); the same iteration
            counts and efforts on the other shipped files but
            ur5_se3_path.toml (49 -> 51 iterations) and
            panda_pose_circle.toml (191 -> 190). Ignored with SPRAL.

    Raises:
        SolverError: a value of the wrong type or out of range (message names
            the field).
    """

    max_iterations: int = 500
    tolerance: float = 1e-8
    hessian: str = "gauss-newton"
    linear_solver: str = "mumps"
    print_level: int = 5
    penalty_weight: float = 1e3
    penalty_smoothing: float = 1e-3
    step_size: float = 1.0
    pg_max_iterations: int = 200
    pg_relative_decrease: float = 1e-8
    mu_strategy: str = "monotone"
    nlp_scaling_method: str = "gradient-based"
    bound_push: float = 0.01
    constraint_scaling: str = "bounds"
    mu_init: float = 0.1
    mu_superlinear_decrease_power: float = 1.5
    mumps_ordering: str = "amd"

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            problem = self.check_value(f.name, value)
            if problem is not None:
                raise SolverError(f"SolverSettings.{f.name} {problem}")
            if f.type == "float" or f.type is float:
                object.__setattr__(self, f.name, float(value))

    @staticmethod
    def check_value(name: str, value: Any) -> str | None:
        """Why ``value`` is not valid for the setting ``name`` (None if it is).

        Args:
            name: A field name of :class:`SolverSettings`.
            value: Candidate value.

        Returns:
            A message fragment such as ``"must be > 0, got -1.0"``, or None.
        """
        rule = _RULES.get(name)
        if rule is None:
            return f"is not a solver setting (known: {sorted(_RULES)})"
        kind, check, text = rule
        if kind is int:
            if isinstance(value, bool) or not isinstance(value, int):
                return f"must be an integer, got {value!r} ({type(value).__name__})"
        elif kind is float:
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                return f"must be a number, got {value!r} ({type(value).__name__})"
            if value != value or value in (float("inf"), float("-inf")):
                return f"must be finite, got {value!r}"
        elif not isinstance(value, str):
            return f"must be a string, got {value!r} ({type(value).__name__})"
        if name == "linear_solver" and isinstance(value, str) and value.lower() in _HSL_SOLVERS:
            return (
                f"must be one of {list(LINEAR_SOLVERS)}, got {value!r}: the HSL/commercial solvers are not "
                "in the casadi wheel (asking Ipopt for ma97 there crashes the process)"
            )
        if not check(value):
            return f"{text}, got {value!r}"
        return None

    def ipopt_options(self) -> dict[str, Any]:
        """Ipopt options (names without casadi's ``ipopt.`` prefix).

        Returns:
            ``max_iter``, ``tol``, ``linear_solver``, ``print_level`` and
            ``hessian_approximation`` (``"exact"`` for Gauss-Newton, where the
            caller supplies the Gauss-Newton Hessian; ``"limited-memory"`` for
            L-BFGS), the barrier options and the linear solver's.
        """
        return {
            "max_iter": self.max_iterations,
            "tol": self.tolerance,
            "linear_solver": self.linear_solver,
            "print_level": self.print_level,
            "hessian_approximation": "exact" if self.hessian == "gauss-newton" else "limited-memory",
            **self.barrier_options(),
            **self.linear_solver_options(),
        }

    def linear_solver_options(self) -> dict[str, Any]:
        """``mumps_pivot_order`` from ``mumps_ordering`` with MUMPS; nothing with SPRAL."""
        if self.linear_solver != "mumps":
            return {}
        return {"mumps_pivot_order": MUMPS_ORDERINGS[self.mumps_ordering]}

    def barrier_options(self) -> dict[str, Any]:
        """``mu_strategy``, ``nlp_scaling_method``, ``bound_push``, ``mu_init`` and
        ``mu_superlinear_decrease_power`` as Ipopt options."""
        return {
            "mu_strategy": self.mu_strategy,
            "mu_init": self.mu_init,
            "mu_superlinear_decrease_power": self.mu_superlinear_decrease_power,
            "nlp_scaling_method": self.nlp_scaling_method,
            "bound_push": self.bound_push,
        }


_RULES: dict[str, tuple[type, Any, str]] = {
    "max_iterations": (int, lambda v: 1 <= v <= MAX_ITERATIONS, f"must be in 1..{MAX_ITERATIONS}"),
    "tolerance": (float, lambda v: v > 0, "must be > 0"),
    "hessian": (str, lambda v: v in HESSIANS, f"must be one of {list(HESSIANS)}"),
    "linear_solver": (str, lambda v: v in LINEAR_SOLVERS, f"must be one of {list(LINEAR_SOLVERS)}"),
    "print_level": (int, lambda v: 0 <= v <= 12, "must be in 0..12"),
    "penalty_weight": (float, lambda v: v > 0, "must be > 0"),
    "penalty_smoothing": (float, lambda v: v > 0, "must be > 0"),
    "step_size": (float, lambda v: v > 0, "must be > 0"),
    "pg_max_iterations": (int, lambda v: 1 <= v <= MAX_ITERATIONS, f"must be in 1..{MAX_ITERATIONS}"),
    "pg_relative_decrease": (float, lambda v: v >= 0, "must be >= 0"),
    "mu_strategy": (str, lambda v: v in MU_STRATEGIES, f"must be one of {list(MU_STRATEGIES)}"),
    "nlp_scaling_method": (str, lambda v: v in SCALING_METHODS, f"must be one of {list(SCALING_METHODS)}"),
    "bound_push": (float, lambda v: v > 0, "must be > 0"),
    "constraint_scaling": (str, lambda v: v in CONSTRAINT_SCALINGS, f"must be one of {list(CONSTRAINT_SCALINGS)}"),
    "mu_init": (float, lambda v: v > 0, "must be > 0"),
    "mu_superlinear_decrease_power": (float, lambda v: 1.0 < v < 2.0, "must be in (1, 2)"),
    "mumps_ordering": (str, lambda v: v in MUMPS_ORDERINGS, f"must be one of {list(MUMPS_ORDERINGS)}"),
}


@dataclass(frozen=True)
class RefinementSettings:
    """Whether and how far to refine the discretisation (``[solver] refine``; never part of the Problem).

    The refinement loop (:func:`codesign_nlp.app.pipeline.solve_refined`)
    solves the file's discretisation, then again warm-started with every
    B-spline knot span halved (and the samples doubled), until the optimal
    effort and every design variable change by less than ``tolerance``
    (relative) between two levels, or ``max_levels`` levels were solved.

    Attributes:
        refine: Refine after the file's solve (``[solver] refine``; ``codesign
            solve --refine``).
        tolerance: Relative change of the effort and of every design variable
            under which two levels agree, > 0 (``[solver] refine_tolerance``).
        max_levels: Most levels solved, the file's included, >= 1 (``[solver]
            refine_max_levels``).

    Raises:
        InputValueError: a value of the wrong type or out of range (message
            names the key).
    """

    refine: bool = False
    tolerance: float = 1e-3
    max_levels: int = 4

    def __post_init__(self) -> None:
        for key, value in (("refine", self.refine), ("refine_tolerance", self.tolerance),
                           ("refine_max_levels", self.max_levels)):
            problem = self.check_value(key, value)
            if problem is not None:
                raise InputValueError(f"{key} {problem}")
        object.__setattr__(self, "tolerance", float(self.tolerance))

    @staticmethod
    def check_value(key: str, value: Any) -> str | None:
        """Why ``value`` is not valid for the ``[solver]`` key ``key`` (one of :data:`REFINEMENT_KEYS`; None if it is)."""
        if key == "refine":
            return None if isinstance(value, bool) else f"must be true or false, got {value!r}"
        if key == "refine_tolerance":
            if isinstance(value, bool) or not isinstance(value, (int, float)) or value != value:
                return f"must be a number, got {value!r}"
            return None if 0.0 < value < float("inf") else f"must be > 0 and finite, got {value!r}"
        if key == "refine_max_levels":
            if isinstance(value, bool) or not isinstance(value, int):
                return f"must be an integer, got {value!r}"
            return None if value >= 1 else f"must be >= 1, got {value!r}"
        return f"is not a refinement setting (known: {list(REFINEMENT_KEYS)})"


REFINEMENT_KEYS = ("refine", "refine_tolerance", "refine_max_levels")
"""The ``[solver]`` keys read into :class:`RefinementSettings` (not into :class:`SolverSettings`)."""
