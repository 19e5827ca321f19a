"""Tests of codesign_nlp.app.refine and the refinement loop of codesign_nlp.app.pipeline."""

import json

import numpy as np
import pytest

from codesign_nlp.app.pipeline import load_and_transcribe, solve_refined, write_outcome
from codesign_nlp.app.pipeline import apply_overrides
from codesign_nlp.app.refine import (
    DESIGN_SCALE_FLOOR,
    REFINED_CURVATURE,
    WARM_START_OVERRIDES,
    LevelSummary,
    RefinementPlan,
    refined_options,
    refined_problem,
    relative_changes,
    warm_start,
)
from codesign_nlp.exceptions import InputValueError, ProblemFileError
from codesign_nlp.nlp.options import TranscriptionOptions
from codesign_nlp.nlp.transcribe import transcribe
from codesign_nlp.problem.load import load_refinement_settings
from codesign_nlp.results.store import load_result
from codesign_nlp.solvers.ipopt import IpoptSolver
from codesign_nlp.solvers.settings import RefinementSettings, SolverSettings
from small_problems import SMALL_2R, write_reduced_legs, write_small_2r

# The small 2-R arm sampled finely enough that its optimum moves by ~1.3e-3 one level up.
RESOLVED_2R = SMALL_2R.replace("n_control = 8", "n_control = 14").replace("sample_step = 0.1", "sample_step = 0.05")


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    """The small 2-R problem transcribed (coarse) and its refined NLP."""
    path = write_small_2r(tmp_path_factory.mktemp("small"))
    transcribed = load_and_transcribe(path)
    return transcribed, transcribe(refined_problem(transcribed.problem), transcribed.nlp.options)


@pytest.fixture(scope="module")
def refined_run(tmp_path_factory):
    """solve_refined of the resolved small 2-R problem, converged to 5e-3 (one check level)."""
    path = write_small_2r(tmp_path_factory.mktemp("resolved"), RESOLVED_2R)
    transcribed = load_and_transcribe(path)
    return transcribed, solve_refined(transcribed, "ipopt", RefinementPlan(tolerance=5e-3, max_levels=4))


def test_refined_problem_halves_every_knot_span_and_sample_step(small):
    """One level up: 2 n_c - k control points, twice the sample intervals, the old samples among the new."""
    transcribed, fine = small
    coarse = transcribed.nlp
    for a, b in zip(coarse.tasks, fine.tasks):
        assert b.n_control == 2 * a.n_control - a.spline.degree
        assert len(b.times) - 1 == 2 * (len(a.times) - 1)
        np.testing.assert_array_equal(b.times[::2], a.times)
    assert fine.n_design == coarse.n_design
    assert transcribed.problem.tasks[0].motion.n_control == 8  # the file's problem is unchanged


def test_warm_start_is_the_same_design_and_motion_at_every_point(small):
    """The exact warm start copies the design and reproduces every joint motion to 1e-12 on a dense grid."""
    transcribed, fine = small
    coarse, x = transcribed.nlp, transcribed.x0
    y = warm_start(coarse, x, fine, repair=False)
    np.testing.assert_array_equal(y[: fine.n_design], x[: coarse.n_design])
    for a, b in zip(coarse.tasks, fine.tasks):
        times = np.linspace(0.0, a.times[-1], 2001)
        for d in range(3):
            before = a.spline.evaluate(coarse.control_points(x, a), times, d)
            after = b.spline.evaluate(fine.control_points(y, b), times, d)
            assert np.abs(after - before).max() <= 1e-12 * max(1.0, np.abs(before).max())


def test_warm_started_refined_solve_starts_feasible(refined_run):
    """Every finer level starts inside every band and bound (to Ipopt's bound relaxation) at the coarse effort."""
    transcribed, run = refined_run
    tolerance = 1e-7
    for coarse, fine in zip(run.levels, run.levels[1:]):
        assert fine.start_violation <= tolerance
        assert fine.effort_start == pytest.approx(coarse.effort, rel=2e-2)


def test_already_converged_problem_stops_after_one_check_level(refined_run):
    """A problem whose optimum moves by less than the tolerance one level up stops there: two levels, converged."""
    _, run = refined_run
    assert len(run.levels) == 2
    assert run.stop_reason == "converged" and run.converged
    assert run.changes[0].largest < 5e-3
    record = run.discretisation
    assert record["converged"] and record["effort_converged"] == run.levels[-1].effort
    assert [level["samples"]["circle"] for level in record["levels"]] == [21, 41]


def test_discretisation_record_is_written_and_read_back(refined_run, tmp_path):
    """result.json of a refinement is the file's level with the discretisation record (strict JSON, read back)."""
    _, run = refined_run
    write_outcome(run.outcome, tmp_path / "out")
    record = json.loads((tmp_path / "out" / "result.json").read_text())
    assert record["effort_final"] == pytest.approx(run.levels[0].effort)
    levels = record["discretisation"]["levels"]
    assert [level["level"] for level in levels] == [0, 1]
    for key in ("control_points", "samples", "iterations", "wall_time_s", "effort", "design", "solver_tolerance",
                "constraint_curvature"):
        assert key in levels[0]
    assert record["discretisation"]["wall_time_ratio"] > 1.0
    assert load_result(tmp_path / "out").discretisation["converged"] is True


def test_level_limit_stops_an_unconverged_refinement(small):
    """max_levels = 2 on a problem that is not converged: two levels, stop reason 'level limit'."""
    transcribed, _ = small
    run = solve_refined(transcribed, "ipopt", RefinementPlan(tolerance=1e-3, max_levels=2))
    assert len(run.levels) == 2 and run.stop_reason == "level limit" and not run.converged
    assert run.changes[0].effort > 0.5  # 8 control points bind this optimum: it moves by a factor ~3


def test_max_levels_one_is_the_plain_solve(small):
    """max_levels = 1 solves the file's discretisation only and records no change."""
    transcribed, _ = small
    run = solve_refined(transcribed, "ipopt", RefinementPlan(max_levels=1))
    assert len(run.levels) == 1 and run.changes == [] and not run.converged
    assert run.discretisation["change_last"] is None


def test_legged_warm_start_keeps_the_trunk_equation_and_friction_at_every_new_sample(tmp_path):
    """Legs: least-torque forces at the refined samples satisfy every trunk-equation and friction row."""
    transcribed = load_and_transcribe(write_reduced_legs(tmp_path))
    coarse = transcribed.nlp
    fine = transcribe(refined_problem(transcribed.problem), coarse.options)
    y = warm_start(coarse, transcribed.x0, fine, repair=False)
    g = fine.constraints(y)
    rows = np.array([name.startswith(("trunk_equation", *(f"{t.name}.friction" for t in fine.tasks)))
                     for name in fine.constraint_names])
    assert rows.sum() > 6 * (len(fine.scenarios[0].times) - 1)
    excess = np.maximum(fine.constraint_lower[rows] - g[rows], g[rows] - fine.constraint_upper[rows])
    assert excess.max() <= 1e-8
    assert all(len(b.stance_samples) > len(a.stance_samples) for a, b in zip(coarse.tasks, fine.tasks))


def test_relative_changes_are_relative_with_a_floor():
    """Effort change relative to the finer effort; design change relative to max(|a|, |b|, floor)."""
    def level(effort, design):
        return LevelSummary(0, {}, {}, 0, 0, "", True, 0.0, 0.0, 0.0, 0.0, effort, design, {}, "kinematic", 1e-8)
    change = relative_changes(level(100.0, {"a": 2.0, "b": 0.0}), level(99.0, {"a": 2.1, "b": 1e-4}))
    assert change.effort == pytest.approx(1.0 / 99.0)
    assert change.design["a"] == pytest.approx(0.1 / 2.1)
    assert change.design["b"] == pytest.approx(1e-4 / DESIGN_SCALE_FLOOR)
    assert change.largest == pytest.approx(0.1)


@pytest.mark.parametrize("tolerance, max_levels, match", [
    (0.0, 4, "refine_tolerance must be > 0"), (-1e-3, 4, "refine_tolerance must be > 0"),
    (float("nan"), 4, "refine_tolerance must be a number"), (1e-3, 0, "refine_max_levels must be >= 1"),
    (1e-3, 2.5, "refine_max_levels must be an integer"),
])
def test_plan_refuses_bad_values(tolerance, max_levels, match):
    """A tolerance <= 0 or a level limit < 1 is an InputValueError naming the setting."""
    with pytest.raises(InputValueError, match=match):
        RefinementPlan(tolerance, max_levels)


def test_problem_file_refinement_keys(tmp_path):
    """[solver] refine, refine_tolerance and refine_max_levels are read apart from the solver settings."""
    path = write_small_2r(tmp_path, SMALL_2R.replace(
        "[solver]\n", "[solver]\nrefine = true\nrefine_tolerance = 2e-3\nrefine_max_levels = 3\n"))
    assert load_refinement_settings(path) == RefinementSettings(True, 2e-3, 3)
    transcribed = load_and_transcribe(path)
    assert transcribed.refinement.refine and not hasattr(transcribed.problem, "refine")
    assert RefinementPlan.from_settings(transcribed.refinement, max_levels=2) == RefinementPlan(2e-3, 2)


@pytest.mark.parametrize("line, match", [
    ("refine_tolerance = 0.0", "solver.refine_tolerance must be > 0"),
    ("refine_max_levels = 0", "solver.refine_max_levels must be >= 1"),
    ("refine = 1", "solver.refine must be true or false"),
    ("refine_levels = 2", "solver.refine_levels is not a known key"),
])
def test_problem_file_refinement_keys_are_validated(tmp_path, line, match):
    """Bad refinement keys are a ProblemFileError naming the file and the key."""
    path = write_small_2r(tmp_path, SMALL_2R.replace("[solver]\n", f"[solver]\n{line}\n"))
    with pytest.raises(ProblemFileError, match=match):
        load_and_transcribe(path)


@pytest.mark.slow
def test_planar_2r_refinement_converges_to_the_resolved_optimum(tmp_path):
    """The shipped 2-R file: 217.26 at its own level, converged (< 1e-3) near 151 within four levels."""
    transcribed = load_and_transcribe("problems/planar_2r_three_tasks.toml", {"print_level": 0})
    run = solve_refined(transcribed, "ipopt", RefinementPlan(1e-3, 4))
    assert run.levels[0].effort == pytest.approx(217.260, abs=5e-3)
    assert run.converged and run.changes[-1].effort < 1e-3
    assert run.levels[-1].effort == pytest.approx(151.0, abs=0.3)
    assert all(level.success for level in run.levels)
    # the repair brings every start inside or within a quarter of the 7e-5 m band (measured: 0, 1.3e-5, 0)
    assert all(level.start_violation <= 0.25 * 7e-5 for level in run.levels[1:])



def test_warm_started_level_takes_fewer_iterations_than_a_cold_one(tmp_path):
    """One level up, the refined optimum with the level settings needs fewer Ipopt iterations than the level's own
    initial guess with the file's settings, and both reach the same optimum (measured: 24 and 31)."""
    transcribed = load_and_transcribe(write_small_2r(tmp_path, RESOLVED_2R), {"print_level": 0})
    coarse = IpoptSolver(transcribed.settings).solve(transcribed.nlp, transcribed.x0)
    fine = transcribe(refined_problem(transcribed.problem), transcribed.nlp.options)
    plan = RefinementPlan()
    warm = IpoptSolver(plan.level_settings(transcribed.settings)).solve(
        fine, warm_start(transcribed.nlp, coarse.x, fine))
    cold = IpoptSolver(transcribed.settings).solve(fine, fine.initial_guess())
    assert warm.success and cold.success
    assert warm.iterations < cold.iterations
    assert warm.effort_final == pytest.approx(cold.effort_final, rel=1e-5)


def test_level_settings_are_the_warm_start_overrides_and_a_tolerance_of_the_plans():
    """Finer levels: mu_init, bound_push and the barrier's decrease power of WARM_START_OVERRIDES (passed to
    Ipopt), Ipopt tol 1e-3 of the plan's (never below the file's); everything else as the file says."""
    settings = SolverSettings(tolerance=1e-8, max_iterations=321)
    level = RefinementPlan(tolerance=1e-3).level_settings(settings)
    assert level.tolerance == pytest.approx(1e-6) and level.max_iterations == 321
    assert level.mu_init == WARM_START_OVERRIDES["mu_init"] and level.bound_push == WARM_START_OVERRIDES["bound_push"]
    power = WARM_START_OVERRIDES["mu_superlinear_decrease_power"]
    assert level.mu_superlinear_decrease_power == power and settings.mu_superlinear_decrease_power == 1.5
    assert level.ipopt_options()["mu_superlinear_decrease_power"] == power
    assert RefinementPlan(tolerance=1e-3).level_settings(SolverSettings(tolerance=1e-4)).tolerance == 1e-4


def test_refined_levels_of_a_trunk_equation_use_the_tracking_curvature():
    """auto -> none (a trunk equation) becomes the tracking rows' convex curvature one level up; a curvature the
    file names, and auto without a trunk equation, are kept."""
    auto = TranscriptionOptions()
    assert refined_options(auto, True).constraint_curvature == REFINED_CURVATURE
    assert refined_options(auto, True).resolved_curvature(True) == "kinematic-convex"
    assert refined_options(auto, False) == auto
    explicit = TranscriptionOptions("none")
    assert refined_options(explicit, True) == explicit


@pytest.mark.slow
def test_refined_legged_level_converges_with_the_tracking_curvature_and_not_without(tmp_path):
    """Reduced legs, one level up from an approximate optimum: the pure Gauss-Newton Hessian runs into 200
    iterations, the tracking rows' curvature (refined_options) converges (measured: 159 iterations; it ran
    into Ipopt's 500 without)."""
    transcribed = load_and_transcribe(write_reduced_legs(tmp_path), {"print_level": 0})
    options = refined_options(transcribed.nlp.options, transcribed.nlp.has_trunk_equation)
    coarse_nlp = transcribe(transcribed.problem, options)
    coarse = IpoptSolver(apply_overrides(transcribed.settings, {"max_iterations": 100})).solve(
        coarse_nlp, transcribed.x0)
    settings = apply_overrides(RefinementPlan().level_settings(transcribed.settings), {"max_iterations": 200})
    runs = {}
    for curvature in (transcribed.nlp.options, options):
        fine = transcribe(refined_problem(transcribed.problem), curvature)
        runs[fine.constraint_curvature] = IpoptSolver(settings).solve(fine, warm_start(coarse_nlp, coarse.x, fine))
    assert not runs["none"].success and runs["none"].iterations == 200
    assert runs[REFINED_CURVATURE].success
