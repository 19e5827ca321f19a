"""Tests of the command line's printing helpers (codesign_nlp.app.console)."""

import io
import os

import numpy as np
import pytest

from codesign_nlp.app.console import (
    ProgressObserver,
    Verbosity,
    format_change,
    format_table,
    format_value,
    quiet_native_stderr,
    solve_summary,
    solver_output_overrides,
    status_line,
)
from codesign_nlp.solvers.base import IterationRecord, SolveResult, SolveStart


def _result(status: str, success: bool) -> SolveResult:
    return SolveResult("pg", status, success, 3, 0.1, np.zeros(1), 2.0, 1.0, 3)


@pytest.mark.parametrize("value, unit, text", [
    (8.137363486166248e-05, "m", "8.137e-05 m"),
    (1137.4531, "N^2 m^2 s", "1137 N^2 m^2 s"),
    (0.61022270, "m", "0.6102 m"),
    (0.0, "", "0"),
    (None, "m", "n/a"),
    (64, "", "64"),
    (float("nan"), "", "nan"),
    (123456.0, "", "1.235e+05"),
])
def test_format_value_rounds_to_significant_digits(value, unit, text):
    """Numbers are rounded to 4 significant digits, fixed point in [1e-3, 1e5), with their unit."""
    assert format_value(value, unit) == text


def test_format_change_gives_the_relative_change():
    """format_change shows before -> after with the unit once and the signed relative change."""
    assert format_change(1.5, 0.6102227, "m") == "1.500 -> 0.6102 m (-59.3 %)"
    assert format_change(None, 2.0, "m") == "n/a -> 2.000 m"


def test_format_table_aligns_the_values():
    """Every value of a table starts in the same column."""
    lines = format_table([("a", "1"), ("longer label", "2")], title="T").splitlines()
    assert lines[0] == "T" and lines[1].index("1") == lines[2].index("2")


@pytest.mark.parametrize("status, success, start", [
    ("Solve_Succeeded", True, "converged"),
    ("step_size_collapsed", False, "stopped: the step size collapsed"),
    ("max_iterations", False, "stopped: iteration limit reached"),
    ("Maximum_Iterations_Exceeded", False, "stopped: iteration limit reached"),
    ("numerical_failure", False, "error: numerical_failure"),
])
def test_status_line_separates_stops_from_errors(status, success, start):
    """Documented stopping criteria read 'stopped: <reason>', real failures 'error'."""
    assert status_line(_result(status, success)).startswith(start)


def test_verbosity_sets_ipopts_print_level():
    """Only -v gives Ipopt a print level above 0; -v wins over -q."""
    assert solver_output_overrides(Verbosity.from_flags(False, False)) == {"print_level": 0}
    assert solver_output_overrides(Verbosity.from_flags(True, False)) == {"print_level": 0}
    assert solver_output_overrides(Verbosity.from_flags(True, True))["print_level"] == 5


def test_progress_prints_every_n_iterations_off_a_terminal():
    """Off a terminal the observer prints iterations every, 2*every, ... and nothing else."""
    stream = io.StringIO()
    observer = ProgressObserver(stream=stream, every=10, label="ipopt")
    observer.on_start(SolveStart("ipopt", 4, 2, 1.0, 100))
    for k in range(35):
        observer.on_iteration(IterationRecord(k, 1.0 / (k + 1), 0.01 * k, 1e-3, {"step_size": 0.5}))
    observer.on_finish(_result("Solve_Succeeded", True))
    lines = stream.getvalue().splitlines()
    assert [line.split()[2] for line in lines] == ["10", "20", "30"]
    assert lines[0] == "ipopt: iter 10  effort 0.09091  violation 1.0e-03  step 0.50  elapsed 0.10 s"


def test_progress_bar_on_a_terminal():
    """With a live stream the observer draws a tqdm bar carrying the latest effort, and closes it."""
    stream = io.StringIO()
    observer = ProgressObserver(stream=stream, live=True)
    observer.on_start(SolveStart("ipopt", 4, 2, 1.0, 50))
    observer.on_iteration(IterationRecord(7, 12.345678, 0.2, 1e-4))
    observer.on_finish(_result("Solve_Succeeded", True))
    assert "effort 12.35" in stream.getvalue() and observer._bar is None


def test_quiet_native_stderr_captures_file_descriptor_two(capfd):
    """Text written to descriptor 2 inside the block is captured, not shown; numpy overflow does not warn."""
    with quiet_native_stderr() as captured:
        os.write(2, b"Error: urdfdom says hello\n")
        np.exp(np.array([1000.0]))
    assert captured == ["Error: urdfdom says hello"]
    assert capfd.readouterr().err == ""


@pytest.mark.parametrize("kind, label, unit", [("effort", "effort", "N^2 m^2 s"), ("joule", "Joule energy", "J")])
def test_summary_names_the_objective_and_its_unit(kind, label, unit):
    """The summary's objective row is labelled and united by objective.kind (effort or Joule energy)."""
    record = {"effort_initial": 100.0, "effort_final": 50.0, "objective_kind": kind}
    rows = dict(solve_summary(record, _result("Solve_Succeeded", True)))
    assert rows[label] == f"100.0 -> 50.00 {unit} (-50.0 %)"
