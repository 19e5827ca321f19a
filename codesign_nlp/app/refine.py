"""Discretisation refinement: does the optimum belong to the problem or to its grid?

A solve's optimum depends on the discretisation the file chose: the knot
spans of the joint B-splines and the samples where torques, tracking bands,
forces and the trunk equation are evaluated. :func:`refined_problem` halves
both: every chain's B-spline gets ``2 (n_c - k)`` knot spans (``n_c' = 2 n_c -
k`` control points, nested knots, :meth:`~codesign_nlp.model.bspline.ClampedBSpline.refined`)
and every sample step halves (the old samples are among the new ones), so
each knot span keeps the file's number of samples -- the samples (and with
them the quadrature points and tracking points) keep resolving the spline.
An explicit ``tracking.check_step`` halves too; the Gauss rule's points
follow the knots by construction.

:func:`warm_start` carries an optimum to the finer level exactly: the design
variables are copied, every chain's control points are refined by knot
insertion (the same joint motion, to rounding; where the finer grid finds
the motion outside a tracking band between the coarse samples, at most
:data:`REPAIR_ITERATIONS` Levenberg-Marquardt steps move the control points
back inside, so the level starts feasible or nearly so: what remains is the
level's ``start_violation``), and stance forces are the
least-torque forces of that motion at every new sample
(:meth:`~codesign_nlp.nlp.robot.CodesignNLP.with_least_torque_forces`: the
trunk equation and the friction pyramid hold there; robots without a trunk
equation have no forces). Nothing here asks which kind of robot it refines.
A gait is planned on its samples (its trunk path keeps the CoM/ZMP margins
there), so a legged problem's finer level also has a slightly different
prescribed trunk motion: its warm start is exact in the joint motion but not
in the foot references, and the optimum moves by that too.

The finer levels are transcribed with :func:`refined_options` (the
tracking rows' curvature in the Hessian where the file's ``"auto"`` leaves
it out) and solved with :meth:`RefinementPlan.level_settings` (a small
barrier and bound push for a start near an optimum, a tolerance of 1e-3 of
the refinement tolerance).

:class:`RefinementPlan` says when to stop: two successive levels whose optimal
effort and every design variable differ by less than ``tolerance`` (relative,
see :func:`relative_changes`), or ``max_levels`` levels. The loop itself is
:func:`codesign_nlp.app.pipeline.solve_refined`.
"""

from __future__ import annotations

import dataclasses
import warnings
from dataclasses import dataclass

import numpy as np

from codesign_nlp.exceptions import TranscriptionError
from codesign_nlp.nlp.options import TranscriptionOptions
from codesign_nlp.problem.spec import Problem
from codesign_nlp.solvers.settings import RefinementSettings, SolverSettings

__all__ = [
    "CHECK_THRESHOLD",
    "DESIGN_SCALE_FLOOR",
    "LEVEL_TOLERANCE_FACTOR",
    "LevelChange",
    "LevelSummary",
    "REFINED_CURVATURE",
    "REPAIR_ITERATIONS",
    "REPAIR_TARGET",
    "RefinementPlan",
    "WARM_START_OVERRIDES",
    "level_summary",
    "refined_options",
    "refined_problem",
    "relative_changes",
    "warm_start",
]

CHECK_THRESHOLD = 1e-2
"""``--check-discretisation`` warns when the effort or a design variable moves by more than this (1 %)."""

DESIGN_SCALE_FLOOR = 1e-3
"""Smallest scale [m, rad] of a design variable's relative change (a variable near 0 is compared absolutely)."""

REPAIR_ITERATIONS = 10
"""Most Levenberg-Marquardt steps of the warm start's repair (:func:`warm_start`)."""

REPAIR_TARGET = 0.9
"""The repair pulls the rows outside ``0.9`` of their band back to it: the motion moves little (with
the initial guess's 0.5 the 2-R file's level-2 start effort rose from 151.3 to 161.1)."""

WARM_START_OVERRIDES = {"mu_init": 1e-4, "bound_push": 1e-5, "mu_superlinear_decrease_power": 1.99}
"""Solver settings of the levels after the first: their start is near an optimum, so Ipopt's barrier
starts small and the start is barely pushed off the bounds. Measured on planar_2r_three_tasks.toml
(iterations of levels 1 / 3 with Ipopt's defaults ``mu_init = 0.1, bound_push = 0.01``: 34 / 30; with
these two: 29 / 27; smaller still, ``1e-6, 1e-8``: 41 / 27). Ipopt's monotone update ``mu <- max(tol / 11,
min(0.2 mu, mu^p))`` with its default ``p = 1.5`` goes 1e-4 -> 1e-6 -> tol / 11 (three barrier problems
at the level tolerance 1e-6); with ``p = 1.99`` 1e-4 -> tol / 11 (two), the same last barrier and
tolerance, so the same optimum: levels 1 / 2 / 3 of planar_2r_three_tasks.toml took 22 / 17 / 15
iterations instead of 24 / 19 / 18 (optimal efforts equal to 1e-7 relative), levels 1 / 2 of
laikago_quasistatic_legs.toml 28 / 26 instead of 31 / 29 (equal to 1e-7). From a start that is not an
optimum the quick decrease costs iterations: the reduced Laikago of the tests, one level up from a coarse
solve stopped at 100 iterations, took 159 instead of 114. :func:`~codesign_nlp.app.pipeline.solve_refined`
refines converged levels only."""


REFINED_CURVATURE = "kinematic-convex"
"""The constraint curvature of the finer levels where the file's ``"auto"`` resolves to ``"none"`` (robots
with a trunk equation; :func:`refined_options`). Measured on laikago_quasistatic_legs.toml, level 1 (321
samples, 239 control points per joint): with the pure Gauss-Newton Hessian Ipopt ran into its 500-iteration
limit from the warm start (effort 963.4, the stance forces swinging by several N from one iteration to the
next) and did not converge within 150 iterations from the level's own initial guess either; with the tracking
rows' curvature it converged from the warm start in 29 (``"kinematic"``), 31 (``"kinematic-convex"``) or 31
(``"full"``) iterations, all at 960.070. (planar_2r_three_tasks.toml's level 1 with ``"none"`` instead of its
``"kinematic"`` also runs into the 500 iterations.)"""


def refined_options(options: TranscriptionOptions, has_trunk_equation: bool) -> TranscriptionOptions:
    """The transcription options of a finer level: the file's, but ``"auto"`` curvature that resolves to
    ``"none"`` becomes :data:`REFINED_CURVATURE`.

    The finer levels need the tracking rows' curvature ``lam^T d^2 g /
    dx^2`` beside the effort's Gauss-Newton term (measured, see
    :data:`REFINED_CURVATURE`); its positive part keeps the Hessian
    positive semi-definite, as the Gauss-Newton term alone is. A curvature
    the file names explicitly is kept, and so is ``"auto"`` where it
    resolves to the tracking curvature already (no trunk equation).
    """
    if options.constraint_curvature == "auto" and options.resolved_curvature(has_trunk_equation) == "none":
        return dataclasses.replace(options, constraint_curvature=REFINED_CURVATURE)
    return options


LEVEL_TOLERANCE_FACTOR = 1e-3
"""The levels after the first are solved to Ipopt's ``tol = max(file's tol, factor * plan tolerance)``
(:meth:`RefinementPlan.level_settings`; 1e-6 for the default refinement tolerance 1e-3): a level's
optimum only has to be exact well within the tolerance the levels are compared with. Measured on
planar_2r_three_tasks.toml (levels 1 / 2 / 3): 32 / 26 / 25 iterations at the file's 1e-8, 24 / 19 / 18 at
1e-6, the optimal efforts 151.5998 / 151.1440 / 151.0127 and 151.6001 / 151.1445 / 151.0150 (at most 1.5e-5
relative apart, 1/60 of the tolerance), the last change 8.70e-4 and 8.58e-4."""


@dataclass(frozen=True)
class RefinementPlan:
    """When the refinement loop stops.

    Attributes:
        tolerance: Two levels agree when the effort and every design variable
            change by less than this (relative), > 0.
        max_levels: Most levels solved, the file's included, >= 1.
        check: True for ``--check-discretisation``: one level up, a warning
            (not a failure) when the levels disagree.

    Raises:
        InputValueError: ``tolerance <= 0`` or ``max_levels < 1``.
    """

    tolerance: float = 1e-3
    max_levels: int = 4
    check: bool = False

    def __post_init__(self) -> None:
        RefinementSettings(refine=True, tolerance=self.tolerance, max_levels=self.max_levels)  # validates

    @classmethod
    def from_settings(cls, settings: RefinementSettings, tolerance: float | None = None,
                      max_levels: int | None = None) -> RefinementPlan:
        """The plan of a file's ``[solver]`` refinement keys, command-line values replacing them."""
        return cls(settings.tolerance if tolerance is None else tolerance,
                   settings.max_levels if max_levels is None else max_levels)

    def level_settings(self, settings: SolverSettings) -> SolverSettings:
        """The solver settings of a level after the first: ``settings`` with
        :data:`WARM_START_OVERRIDES` and the tolerance of :data:`LEVEL_TOLERANCE_FACTOR`."""
        tolerance = max(settings.tolerance, LEVEL_TOLERANCE_FACTOR * self.tolerance)
        return dataclasses.replace(settings, **WARM_START_OVERRIDES, tolerance=tolerance)

    @classmethod
    def discretisation_check(cls) -> RefinementPlan:
        """``--check-discretisation``: one warm-started level up, 1 % threshold (:data:`CHECK_THRESHOLD`)."""
        return cls(CHECK_THRESHOLD, 2, check=True)


def _refined_task(spec):
    spline = spec.build_spline().refined()
    tracking = spec.tracking
    if tracking.check_step is not None:
        tracking = dataclasses.replace(tracking, check_step=0.5 * tracking.check_step)
    return dataclasses.replace(spec, sample_step=0.5 * spec.sample_step, tracking=tracking,
                               motion=dataclasses.replace(spec.motion, n_control=spline.n_control))


def _refined_gait(gait):
    if gait is None:
        return None
    spline = gait.build_spline().refined()
    parameters = dataclasses.replace(gait.parameters, sample_step=0.5 * gait.parameters.sample_step)
    return dataclasses.replace(gait, parameters=parameters,
                               motion=dataclasses.replace(gait.motion, n_control=spline.n_control))


def refined_problem(problem: Problem) -> Problem:
    """The problem one level finer: every knot span and every sample step halved (module docstring).

    The statement is otherwise the same (robot, design variables, paths,
    bands, objective); the file's text and sha256 stay those of the file.
    """
    return dataclasses.replace(problem, tasks=tuple(_refined_task(t) for t in problem.tasks),
                               gait=_refined_gait(problem.gait))


def warm_start(coarse, x: np.ndarray, fine, *, repair: bool = True) -> np.ndarray:
    """x of ``coarse`` (an NLP) carried to ``fine``, the NLP of its :func:`refined_problem` (module docstring).

    Args:
        coarse: The coarser NLP.
        x: (coarse.n_variables,) its point (e.g. its optimum).
        fine: The finer NLP: the same design variables and chains, in the
            same order, on nested knots.
        repair: If the refined motion leaves a tracking band, orientation
            cone or joint limit at one of the new points (the coarse
            optimum is only held at its own samples), move its control
            points back inside (:meth:`~codesign_nlp.nlp.robot.CodesignNLP.fit_inside_band`,
            design and forces unchanged); False: the exact refinement.

    Returns:
        (fine.n_variables,) the same design and joint motions (knot
        insertion, exact to rounding; repaired where a new point left its
        band), least-torque stance forces (the trunk equation and friction
        pyramid hold at every sample).

    Raises:
        TranscriptionError: NLPs whose design variables or chains differ.
        InputShapeError: knot vectors that are not nested.
    """
    x = coarse.check_shape(x)
    if list(coarse.parametrization.names) != list(fine.parametrization.names):
        raise TranscriptionError("warm start: the two NLPs have different design variables")
    if [t.name for t in coarse.tasks] != [t.name for t in fine.tasks]:
        raise TranscriptionError("warm start: the two NLPs have different chains")
    y = np.zeros(fine.n_variables)
    y[: fine.n_design] = x[: coarse.n_design]
    for a, b in zip(coarse.tasks, fine.tasks):
        refined = a.spline.insert_knots(coarse.control_points(x, a), b.spline)
        y[b.offset : b.offset + b.n_variables] = refined.ravel()
    if repair:
        with warnings.catch_warnings():  # a row it cannot bring inside is reported as the level's start_violation
            warnings.simplefilter("ignore", RuntimeWarning)
            y = fine.fit_inside_band(y, REPAIR_ITERATIONS, REPAIR_TARGET, sparse=True)  # y itself if every row holds
    return fine.with_least_torque_forces(y)


@dataclass(frozen=True)
class LevelSummary:
    """One level of a refinement, as ``result.json`` records it.

    Attributes:
        level: 0 for the file's discretisation, then 1, 2, ...
        control_points: Chain name -> control points per joint.
        samples: Chain name -> samples.
        n_variables: Variables of the level's NLP.
        iterations: Solver iterations.
        status: The solver's status.
        success: Whether the solver converged.
        setup_time_s: Transcription and warm start [s].
        solve_time_s: The solve [s]: building the solver (for Ipopt its
            CasADi functions and Hessian pattern) and running it.
        effort_start: Effort of the level's start point [N^2 m^2 s].
        start_violation: Largest constraint violation there (m, rad, N).
        effort: Optimal effort [N^2 m^2 s].
        design: Design-variable name -> optimal value [m, rad].
        link_lengths_m: ``"parent->child"`` -> length at the optimum [m].
        constraint_curvature: The constraint curvature of the level's
            Hessian (resolved, :func:`refined_options`).
        solver_tolerance: The solver's convergence tolerance at this level
            (:meth:`RefinementPlan.level_settings`).
    """

    level: int
    control_points: dict[str, int]
    samples: dict[str, int]
    n_variables: int
    iterations: int
    status: str
    success: bool
    setup_time_s: float
    solve_time_s: float
    effort_start: float
    start_violation: float
    effort: float
    design: dict[str, float]
    link_lengths_m: dict[str, float]
    constraint_curvature: str
    solver_tolerance: float

    @property
    def wall_time_s(self) -> float:
        """Setup and solve [s]."""
        return self.setup_time_s + self.solve_time_s

    def as_record(self) -> dict:
        """The ``result.json`` entry (every attribute and ``wall_time_s``)."""
        return {**dataclasses.asdict(self), "wall_time_s": self.wall_time_s}


def level_summary(level: int, nlp, x0: np.ndarray, result, setup_time_s: float, solve_time_s: float,
                  solver_tolerance: float) -> LevelSummary:
    """The :class:`LevelSummary` of a level's NLP, start point, :class:`~codesign_nlp.solvers.base.SolveResult`,
    set-up and solve wall times [s] and solver tolerance."""
    names = list(nlp.parametrization.names)
    return LevelSummary(
        level=level, control_points={t.name: int(t.n_control) for t in nlp.tasks},
        samples={t.name: len(t.times) for t in nlp.tasks}, n_variables=int(nlp.n_variables),
        iterations=int(result.iterations), status=str(result.status), success=bool(result.success),
        setup_time_s=float(setup_time_s), solve_time_s=float(solve_time_s),
        effort_start=float(nlp.effort(x0)), start_violation=float(nlp.constraint_violation(x0)),
        effort=float(result.effort_final), design=dict(zip(names, map(float, nlp.design_values(result.x)))),
        link_lengths_m=nlp.design(result.x).link_lengths(), constraint_curvature=str(nlp.constraint_curvature),
        solver_tolerance=float(solver_tolerance),
    )


@dataclass(frozen=True)
class LevelChange:
    """How much the optimum moved from one level to the next.

    Attributes:
        effort: ``|E_fine - E_coarse| / |E_fine|`` [-].
        design: Variable name -> ``|xi_fine - xi_coarse| / max(|xi_fine|,
            |xi_coarse|, DESIGN_SCALE_FLOOR)`` [-].
    """

    effort: float
    design: dict[str, float]

    @property
    def largest(self) -> float:
        """The largest of the effort's and the design variables' changes."""
        return max([self.effort, *self.design.values()])

    def as_record(self) -> dict:
        return {"effort": self.effort, "design": dict(self.design), "largest": self.largest}


def relative_changes(coarse: LevelSummary, fine: LevelSummary) -> LevelChange:
    """The relative change of the optimal effort and of every design variable between two levels."""
    effort = abs(fine.effort - coarse.effort) / max(abs(fine.effort), np.finfo(float).tiny)
    design = {
        name: abs(value - coarse.design[name]) / max(abs(value), abs(coarse.design[name]), DESIGN_SCALE_FLOOR)
        for name, value in fine.design.items()
    }
    return LevelChange(float(effort), {k: float(v) for k, v in design.items()})

