"""Tests of the solver interface pieces (codesign_nlp.solvers.base): records, observers, start checks."""

from __future__ import annotations

import numpy as np
import pytest
from small_problems import write_small_2r

from codesign_nlp.exceptions import InputShapeError
from codesign_nlp.nlp.robot import CodesignNLP
from codesign_nlp.problem.load import load_problem
from codesign_nlp.solvers.base import (
    CompositeObserver,
    HistoryObserver,
    IterationRecord,
    SolveObserver,
    SolveResult,
    SolveStart,
    checked_start,
    maximum_violation,
)


class _Log(SolveObserver):
    def __init__(self, name, calls):
        self.name, self.calls = name, calls

    def on_start(self, start):
        self.calls.append((self.name, "start"))

    def on_iteration(self, record):
        self.calls.append((self.name, record.iteration))

    def on_finish(self, result):
        self.calls.append((self.name, "finish"))


def _result() -> SolveResult:
    return SolveResult("s", "ok", True, 1, 0.1, np.zeros(3), 2.0, 1.0, 1)


def test_history_entry_keys():
    """A record becomes a result.json history entry; an unreported violation is left out, details follow."""
    record = IterationRecord(2, 1.5, 0.25, details={"step_size": 0.5})
    assert record.history_entry() == {"iteration": 2, "effort": 1.5, "time_s": 0.25, "step_size": 0.5}
    entry = IterationRecord(0, 3.0, 0.0, constraint_violation=1e-9).history_entry()
    assert list(entry) == ["iteration", "effort", "time_s", "constraint_violation"]


def test_composite_observer_fans_out_in_order():
    """The composite tells every observer (None skipped), in the order given."""
    calls = []
    composite = CompositeObserver([_Log("a", calls), None, _Log("b", calls)])
    composite.on_start(SolveStart("s", 3, 0, 2.0, 5))
    composite.on_iteration(IterationRecord(0, 2.0, 0.0))
    composite.on_finish(_result())
    assert calls == [("a", "start"), ("b", "start"), ("a", 0), ("b", 0), ("a", "finish"), ("b", "finish")]


def test_history_observer_keeps_start_records_and_result():
    """The history observer keeps the start, every record and the result."""
    history = HistoryObserver()
    start, result = SolveStart("s", 3, 0, 2.0, 5), _result()
    history.on_start(start)
    for k in range(3):
        history.on_iteration(IterationRecord(k, 2.0 - k, 0.1 * k))
    history.on_finish(result)
    assert history.start is start and history.result is result
    assert [h["effort"] for h in history.history()] == [2.0, 1.0, 0.0]


def test_history_observer_keeps_only_the_last_finite_iterate():
    """Records are kept without their iterate; ``last`` is the latest record whose x is finite, x included."""
    history = HistoryObserver()
    history.on_iteration(IterationRecord(0, 2.0, 0.0, x=np.array([1.0, 2.0])))
    history.on_iteration(IterationRecord(1, 1.0, 0.1, x=np.array([3.0, 4.0])))
    history.on_iteration(IterationRecord(2, np.nan, 0.2, x=np.array([np.nan, 4.0])))
    history.on_iteration(IterationRecord(3, 0.5, 0.3))
    assert all(r.x is None for r in history.records) and len(history.records) == 4
    assert history.last.iteration == 1
    np.testing.assert_array_equal(history.last.x, [3.0, 4.0])
    assert "x" not in history.last.history_entry()


def test_base_observer_does_nothing():
    """The base observer accepts every call and does nothing."""
    observer = SolveObserver()
    observer.on_start(SolveStart("s", 3, 0, 2.0, 5))
    observer.on_iteration(IterationRecord(0, 2.0, 0.0))
    observer.on_finish(_result())


def test_checked_start(tmp_path):
    """No x0 is the initial guess; x0 is a float vector of the NLP's length without NaN."""
    nlp = CodesignNLP(load_problem(write_small_2r(tmp_path)))
    np.testing.assert_array_equal(checked_start(nlp, None), nlp.initial_guess())
    n = nlp.n_variables
    assert checked_start(nlp, [list(range(n))]).dtype == float
    with pytest.raises(InputShapeError, match=f"x has 2 entries, the NLP has {n} variables"):
        checked_start(nlp, [1.0, 2.0])
    with pytest.raises(InputShapeError, match="NaN or inf"):
        checked_start(nlp, [1.0, np.nan] + [2.0] * (n - 2))


def test_maximum_violation():
    """The largest violation of the variable and constraint bounds, 0 inside them."""
    x, lower, upper = np.array([0.0, 2.0]), np.zeros(2), np.array([1.0, 1.5])
    g, g_lower, g_upper = np.array([0.5]), np.array([0.0]), np.array([1.0])
    assert maximum_violation(x, g, lower, upper, g_lower, g_upper) == 0.5
    assert maximum_violation(np.zeros(2), g, lower, upper, g_lower, g_upper) == 0.0
    assert maximum_violation(np.zeros(2), np.array([-3.0]), lower, upper, g_lower, g_upper) == 3.0
