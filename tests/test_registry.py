"""Tests of the solver registry (codesign_nlp.solvers.registry, SolverRegistry of codesign_nlp.solvers.base)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from small_problems import write_small_2r

from codesign_nlp.app.cli import main
from codesign_nlp.exceptions import SolverError
from codesign_nlp.solvers.base import SolveResult, SolverRegistry, SolveStart
from codesign_nlp.solvers.registry import SOLVERS, built_in_registry
from codesign_nlp.solvers.settings import SolverSettings


class ToySolver:
    """Returns its start point unchanged, with status "toy" (the smallest solver there is)."""

    name = "toy"
    description = "returns x0 unchanged"

    def __init__(self, settings, nlp):
        self.settings = settings

    def solve(self, nlp, x0=None, observer=None):
        x = nlp.initial_guess() if x0 is None else np.array(x0, dtype=float)
        effort = nlp.effort(x)
        if observer is not None:
            observer.on_start(SolveStart(self.name, nlp.n_variables, nlp.constraint_lower.size, effort, 0))
        result = SolveResult(solver=self.name, status="toy", success=True, iterations=0, wall_time_s=0.0, x=x,
                             effort_initial=effort, effort_final=effort, jacobian_evaluations=0)
        if observer is not None:
            observer.on_finish(result)
        return result


@pytest.fixture
def toy():
    """The toy solver registered in the package's registry for one test."""
    with SOLVERS.temporarily("toy", ToySolver.description, ToySolver) as entry:
        yield entry
    assert "toy" not in SOLVERS


def test_built_in_solvers_in_order():
    """The package's registry holds the five built-in solvers, each with a description."""
    assert SOLVERS.names() == ("ipopt", "ipopt-lbfgs", "pg", "ipopt-fd", "ipopt-ad")
    assert built_in_registry().names() == SOLVERS.names()
    assert all(entry.description for entry in SOLVERS.entries())


def test_unknown_name_lists_the_known_ones():
    """An unknown solver name is a SolverError naming it and every registered name."""
    with pytest.raises(SolverError, match=r"unknown solver 'nope' \(choose from ipopt, ipopt-lbfgs, pg, ipopt-fd, ipopt-ad\)"):
        SOLVERS.entry("nope")
    with pytest.raises(SolverError, match="unknown solver 'nope'"):
        SOLVERS.create("nope", None, None)


def test_register_refuses_duplicates_and_empty_names():
    """A name registers once; an empty name is refused."""
    registry = SolverRegistry()
    registry.register("toy", "a toy", ToySolver)
    with pytest.raises(SolverError, match="'toy' is already registered"):
        registry.register("toy", "again", ToySolver)
    with pytest.raises(SolverError, match="must not be empty"):
        registry.register(" ", "blank", ToySolver)
    assert registry.unregister("toy").description == "a toy"
    assert registry.names() == ()


def test_temporarily_restores_the_previous_entry_in_place():
    """A temporary registration replaces a solver of that name and restores it, order included."""
    registry = built_in_registry()
    original = registry.entry("pg")
    with registry.temporarily("pg", "stand-in", ToySolver) as entry:
        assert registry.entry("pg") is entry and entry.description == "stand-in"
    assert registry.entry("pg") is original
    assert registry.names() == SOLVERS.names()


def test_fixed_settings_replace_the_files_values_and_are_checked():
    """A solver's fixed settings are applied to the settings it is built with; an unknown field is refused."""
    registry = SolverRegistry()
    registry.register("toy", "a toy", ToySolver, fixed_settings={"hessian": "lbfgs"})
    assert registry.settings_for("toy", SolverSettings(hessian="gauss-newton")).hessian == "lbfgs"
    assert registry.settings_for("toy", None) is None
    with pytest.raises(SolverError, match="'bad': unknown fixed settings hesian"):
        registry.register("bad", "typo", ToySolver, fixed_settings={"hesian": "lbfgs"})


def test_create_checks_the_solver_name():
    """A factory whose solver carries another name is refused."""
    registry = SolverRegistry()
    registry.register("other", "misnamed", ToySolver)
    with pytest.raises(SolverError, match="built a solver named 'toy'"):
        registry.create("other", None, None)


def test_toy_solver_runs_through_codesign_solve(toy, tmp_path, capsys):
    """A solver registered from outside the package is a --solver choice of codesign solve and writes a result."""
    out = tmp_path / "out"
    assert main(["solve", str(write_small_2r(tmp_path)), "--solver", "toy", "--out", str(out)]) == 0
    record = json.loads((out / "result.json").read_text())
    assert record["solver"] == "toy" and record["status"] == "toy" and record["iterations"] == 0
    assert record["effort_final"] == record["effort_initial"]
    assert "converged (toy)" in capsys.readouterr().out


def test_help_lists_registered_solvers(toy, capsys):
    """codesign solve --help lists every registered solver with its description."""
    with pytest.raises(SystemExit):
        main(["solve", "--help"])
    help_text = "".join(capsys.readouterr().out.split())  # argparse wraps lines (also at hyphens)
    for entry in SOLVERS.entries():
        assert "".join(f"{entry.name}: {entry.description}".split()) in help_text
    assert "toy" in SOLVERS


def test_unregistered_solver_is_refused_by_the_command_line(tmp_path, capsys):
    """--solver with a name that is not registered is a usage error (exit 1); compare exits 1."""
    path = write_small_2r(tmp_path)
    assert main(["solve", str(path), "--solver", "toy"]) == 1
    assert "invalid choice: 'toy'" in capsys.readouterr().err
    assert main(["compare", str(path), "--solvers", "ipopt,toy", "--out", str(tmp_path / "c")]) == 1


def test_toy_solver_runs_through_compare(toy, tmp_path):
    """compare runs a registered toy solver next to a built-in one."""
    path = write_small_2r(tmp_path)
    assert main(["compare", str(path), "--solvers", "toy,pg", "--max-iterations", "1", "--out", str(tmp_path)]) == 0
    records = json.loads((tmp_path / "compare.json").read_text())
    assert [r["status"] for r in records][0] == "toy" and records[1]["solver"] == "pg"
