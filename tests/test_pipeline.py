"""Tests of the solve pipeline (codesign_nlp.app.pipeline) and of the observers the solvers tell."""

from __future__ import annotations

import json

import numpy as np
import pytest
from small_problems import write_small_2r

from codesign_nlp.app import pipeline
from codesign_nlp.app.cli import main
from codesign_nlp.exceptions import CodesignError, ResultWriteError, SolveInterrupted, SolverError
from codesign_nlp.results.store import load_result
from codesign_nlp.solvers.base import HistoryObserver, SolveObserver


@pytest.fixture(scope="module")
def problem_path(tmp_path_factory):
    return write_small_2r(tmp_path_factory.mktemp("pipeline"))


@pytest.fixture(scope="module")
def transcribed(problem_path):
    """The small 2-R problem, loaded and transcribed once, Ipopt silent."""
    return pipeline.load_and_transcribe(problem_path, {"print_level": 0})


class _StopAt(SolveObserver):
    """Raises at the given iteration (a user interrupt)."""

    def __init__(self, iteration: int):
        self.iteration = iteration
        self.seen = 0

    def on_iteration(self, record):
        self.seen += 1
        if record.iteration == self.iteration:
            raise KeyError(f"stop at {record.iteration}")


def test_solve_file_writes_what_codesign_solve_writes(problem_path, tmp_path):
    """solve_file and codesign solve give the same result.json numbers (one pipeline)."""
    outcome = pipeline.solve_file(problem_path, "ipopt", overrides={"print_level": 0}, out_dir=tmp_path / "lib")
    assert main(["solve", str(problem_path), "--out", str(tmp_path / "cli")]) == 0
    library, command = (json.loads((tmp_path / d / "result.json").read_text()) for d in ("lib", "cli"))
    for key in ("status", "iterations", "effort_initial", "effort_final", "design", "jacobian_evaluations"):
        assert library[key] == command[key], key
    assert outcome.record["effort_final"] == library["effort_final"]
    with np.load(tmp_path / "lib" / "solution.npz") as lib, np.load(tmp_path / "cli" / "solution.npz") as cli:
        np.testing.assert_array_equal(lib["x"], cli["x"])


def test_overrides_are_applied_and_validated(problem_path):
    """Settings overrides replace the file's values; an unknown key or a bad value is a SolverError."""
    loaded = pipeline.load_and_transcribe(problem_path, pipeline.iteration_limit_overrides(3))
    assert (loaded.settings.max_iterations, loaded.settings.pg_max_iterations) == (3, 3)
    assert pipeline.iteration_limit_overrides(None) == {}
    with pytest.raises(SolverError, match="max_iteration is not a solver setting"):
        pipeline.load_and_transcribe(problem_path, {"max_iteration": 3})
    with pytest.raises(SolverError, match="print_level must be in 0..12"):
        pipeline.load_and_transcribe(problem_path, {"print_level": 99})


def test_solvers_share_one_transcription_and_start(transcribed):
    """Several solvers run on one transcription from the same x0, which none of them changes."""
    x0 = transcribed.x0.copy()
    outcomes = [pipeline.solve_transcribed(transcribed, name) for name in ("ipopt", "ipopt-lbfgs")]
    np.testing.assert_array_equal(transcribed.x0, x0)
    assert all(o.x0 is transcribed.x0 and o.nlp is transcribed.nlp for o in outcomes)
    assert outcomes[0].record["effort_initial"] == outcomes[1].record["effort_initial"]
    assert [o.result.solver for o in outcomes] == ["ipopt", "ipopt-lbfgs"]
    assert outcomes[0].setup_time_s >= 0.0


def test_result_records_the_hessian_the_solver_used(transcribed):
    """result.json's solver_settings of ipopt-lbfgs say hessian = lbfgs (the file's gauss-newton is not used)."""
    assert transcribed.settings.hessian == "gauss-newton"
    outcome = pipeline.solve_transcribed(transcribed, "ipopt-lbfgs")
    assert outcome.record["solver_settings"]["hessian"] == "lbfgs"
    assert outcome.record["solver_settings"]["print_level"] == 0  # the overrides stay applied
    assert pipeline.solve_transcribed(transcribed, "pg").record["solver_settings"]["hessian"] == "gauss-newton"


def test_unknown_solver_is_a_solver_error(transcribed):
    """solve_transcribed with an unregistered name raises the registry's SolverError."""
    with pytest.raises(SolverError, match="unknown solver 'nope'"):
        pipeline.solve_transcribed(transcribed, "nope")


@pytest.mark.parametrize("solver, limit", [("ipopt", 4), ("pg", 2)])
def test_history_observer_sees_every_iterate(problem_path, solver, limit):
    """An observer is told the start, every iterate (0 = start point) and the result; its history is the result's."""
    history = HistoryObserver()
    outcome = pipeline.solve_file(problem_path, solver, observer=history,
                                  overrides={"print_level": 0, **pipeline.iteration_limit_overrides(limit)})
    result = outcome.result
    assert history.start.solver == solver and history.start.iteration_limit == limit
    assert history.start.effort_initial == result.effort_initial
    assert [r.iteration for r in history.records] == list(range(result.iterations + 1))
    assert history.history() == result.history and history.result is result
    assert all(r.constraint_violation is not None and r.elapsed_s >= 0 for r in history.records)
    assert history.records[-1].effort == pytest.approx(result.effort_final, rel=1e-9)


@pytest.mark.parametrize("solver", ["ipopt", "pg"])
def test_raising_observer_stops_the_solve(transcribed, solver):
    """An exception raised by an observer stops the solver at that iterate and leaves solve unchanged."""
    stop = _StopAt(1)
    with pytest.raises(KeyError, match="stop at 1"):
        pipeline.solve_transcribed(transcribed, solver, observer=stop)
    assert stop.seen == 2


class _CtrlCAt(SolveObserver):
    """Raises KeyboardInterrupt at the given iteration (-1: at the start); keeps the iterates it saw."""

    def __init__(self, iteration: int):
        self.iteration = iteration
        self.iterates: list[np.ndarray] = []

    def on_start(self, start):
        if self.iteration < 0:
            raise KeyboardInterrupt

    def on_iteration(self, record):
        self.iterates.append(record.x.copy())
        if record.iteration == self.iteration:
            raise KeyboardInterrupt


@pytest.mark.parametrize("solver", ["ipopt", "pg"])
def test_ctrl_c_is_a_solve_interrupted_carrying_the_last_iterate(transcribed, solver, tmp_path):
    """Ctrl-C at iterate 2 raises SolveInterrupted whose outcome holds iterate 2, status interrupted, and writes."""
    stop = _CtrlCAt(2)
    with pytest.raises(SolveInterrupted, match=f"{solver} interrupted after 2 iterations") as raised:
        pipeline.solve_transcribed(transcribed, solver, observer=stop)
    assert isinstance(raised.value, KeyboardInterrupt) and isinstance(raised.value, CodesignError)
    result = raised.value.outcome.result
    assert (result.status, result.success, result.iterations, result.solver) == ("interrupted", False, 2, solver)
    assert len(stop.iterates) == 3 and not np.array_equal(stop.iterates[2], transcribed.x0)
    np.testing.assert_array_equal(result.x, stop.iterates[2])
    assert [h["iteration"] for h in result.history] == [0, 1, 2]
    assert result.effort_final == result.history[-1]["effort"]
    pipeline.write_outcome(raised.value.outcome, tmp_path / "out")
    loaded = load_result(tmp_path / "out")
    assert (loaded.record["status"], loaded.record["success"], loaded.record["iterations"]) == ("interrupted", False, 2)
    np.testing.assert_array_equal(loaded.arrays["x"], stop.iterates[2])


def test_ctrl_c_before_the_first_iterate_saves_the_start_point(transcribed):
    """Ctrl-C before any iterate gives an interrupted result at x0 with no history."""
    with pytest.raises(SolveInterrupted) as raised:
        pipeline.solve_transcribed(transcribed, "ipopt", observer=_CtrlCAt(-1))
    result = raised.value.outcome.result
    assert (result.status, result.iterations, result.history) == ("interrupted", 0, [])
    np.testing.assert_array_equal(result.x, transcribed.x0)


class _Started(SolveObserver):
    """Remembers whether a solve started."""

    started = False

    def on_start(self, start):
        self.started = True


def test_bad_output_folder_is_refused_before_the_solve(problem_path, tmp_path):
    """An --out that is an existing file is refused before the solver starts (nothing is lost)."""
    (tmp_path / "taken").write_text("a file")
    observer = _Started()
    with pytest.raises(CodesignError, match="exists and is not a folder"):
        pipeline.solve_file(problem_path, "ipopt", observer=observer, out_dir=tmp_path / "taken")
    assert not observer.started
    assert main(["solve", str(problem_path), "--out", str(tmp_path / "taken")]) == 1


def test_failed_write_after_the_solve_goes_to_a_fallback_folder(transcribed, tmp_path, monkeypatch):
    """When out_dir cannot be written after a solve, the result is written to a fallback folder that is named."""
    monkeypatch.chdir(tmp_path)
    outcome = pipeline.solve_transcribed(transcribed, "ipopt")
    (tmp_path / "blocker").write_text("a file where a folder should be")
    with pytest.raises(ResultWriteError, match="was written to .*codesign-unsaved-small_2r-ipopt-") as info:
        pipeline.write_outcome(outcome, tmp_path / "blocker" / "out")
    fallback = info.value.fallback
    assert fallback.parent.parent == tmp_path
    assert load_result(fallback).record["effort_final"] == outcome.record["effort_final"]
