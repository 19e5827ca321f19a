"""Tests of the Jacobian providers (FD, AD) and of ``codesign compare``."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from small_problems import write_reduced_legs, write_small_2r

from codesign_nlp.app import comparison
from codesign_nlp.app.cli import main
from codesign_nlp.app.pipeline import load_and_transcribe
from codesign_nlp.exceptions import SolveInterrupted
from codesign_nlp.nlp.transcribe import transcribe
from codesign_nlp.nlp.robot import CodesignNLP
from codesign_nlp.problem.load import load_problem, load_solver_settings
from codesign_nlp.solvers.jacobian_providers import (
    GenericFiniteDifferenceJacobian,
    IpoptWithJacobianProvider,
    automatic_differentiation_jacobian,
    finite_difference_jacobian,
)
from codesign_nlp.solvers.registry import SOLVERS


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    """The small 2-R problem: (path, nlp, a point near x0)."""
    path = write_small_2r(tmp_path_factory.mktemp("compare"))
    nlp = CodesignNLP(load_problem(path))
    x0 = nlp.initial_guess()
    x = x0 + 0.01 * np.random.default_rng(3).standard_normal(x0.size)
    return path, nlp, x


@pytest.mark.parametrize("make_provider, tolerance", [
    (finite_difference_jacobian, 1e-6),
    (automatic_differentiation_jacobian, 1e-11),
])
def test_providers_agree_with_the_analytic_jacobian(small, make_provider, tolerance):
    """FD and AD residuals (with and without the Jacobian) and Jacobians match the analytic ones."""
    _, nlp, x = small
    r, J = nlp.residual_and_jacobian(x)
    provider = make_provider(nlp)
    np.testing.assert_allclose(provider.residual(x), r, rtol=0, atol=1e-12 * np.abs(r).max())
    assert provider.jacobian_evaluations == 0
    r_p, J_p = provider(x)
    np.testing.assert_array_equal(J_p.indptr, J.indptr)
    np.testing.assert_array_equal(J_p.indices, J.indices)
    np.testing.assert_allclose(r_p, r, rtol=0, atol=1e-12 * np.abs(r).max())
    np.testing.assert_allclose(J_p.data, J.data, rtol=0, atol=tolerance * np.abs(J.data).max())


def test_providers_cache_and_count(small):
    """A provider evaluates once per distinct x and counts its Jacobians."""
    _, nlp, x = small
    provider = finite_difference_jacobian(nlp)
    first = provider(x)
    assert provider(x.copy()) is first
    provider(x + 1e-3)
    assert provider.jacobian_evaluations == 2


def test_registry_builds_every_solver(small):
    """The registry builds pg, ipopt-fd and ipopt-ad under their names."""
    path, nlp, _ = small
    settings = load_solver_settings(path)
    assert SOLVERS.create("pg", settings, nlp).name == "pg"
    for name in ("ipopt-fd", "ipopt-ad"):
        solver = SOLVERS.create(name, settings, nlp)
        assert isinstance(solver, IpoptWithJacobianProvider) and solver.name == name


def test_compare_writes_all_rows_and_the_plot(small, tmp_path, capsys):
    """A compare run gives one successful row per solver, compare.json and effort_history.png."""
    path, _, _ = small
    solvers = ["ipopt", "pg", "ipopt-fd", "ipopt-ad"]
    assert main(["compare", str(path), "--out", str(tmp_path), "--solvers", ",".join(solvers)]) == 0
    records = json.loads((tmp_path / "compare.json").read_text())
    assert [r["solver"] for r in records] == solvers
    png = (tmp_path / "effort_history.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 10_000
    ipopt = {r["solver"]: r for r in records if r["solver"].startswith("ipopt")}
    for r in ipopt.values():
        assert r["success"] and r["jacobian_evaluations"] > 0
        assert r["effort_final"] == pytest.approx(ipopt["ipopt"]["effort_final"], rel=1e-6)
    pg = records[1]
    assert pg["effort_final"] < pg["effort_initial"] and pg["history"][0]["step_size"] == 0.0
    table = capsys.readouterr().out
    for name in solvers:
        assert name in table
    assert "tracking RMS" in table and "jac evals" in table


def test_failing_solver_is_a_row_not_a_crash(small, tmp_path):
    """A solver that raises, and one that hits its iteration limit, are rows with their status."""
    path, _, _ = small

    class Exploding:
        name = "pg"
        description = "raises"

        def solve(self, nlp, x0=None, observer=None):
            raise RuntimeError("boom")

    with SOLVERS.temporarily("pg", "raises", lambda settings, nlp: Exploding()):
        records = comparison.run_comparison(path, ["pg", "ipopt"], tmp_path, max_iterations=1, log=None)
    assert [r["solver"] for r in records] == ["pg", "ipopt"]
    assert records[0]["status"] == "error: RuntimeError: boom" and records[0]["success"] is False
    assert records[0]["effort_final"] is None and records[0]["effort_initial"] > 0
    assert records[1]["status"] == "Maximum_Iterations_Exceeded" and records[1]["success"] is False
    json.loads((tmp_path / "compare.json").read_text())  # strict JSON: NaN written as null
    assert "NaN" not in (tmp_path / "compare.json").read_text()
    assert (tmp_path / "effort_history.png").exists()
    assert "boom" in comparison.format_table(records)


def test_ctrl_c_stops_the_comparison_instead_of_becoming_a_row(small, tmp_path):
    """Ctrl-C in one solver of a comparison leaves run_comparison as SolveInterrupted; no later solver runs."""
    path, _, _ = small

    class Interrupted:
        name = "pg"
        description = "Ctrl-C"

        def solve(self, nlp, x0=None, observer=None):
            raise KeyboardInterrupt

    with SOLVERS.temporarily("pg", "Ctrl-C", lambda settings, nlp: Interrupted()):
        with pytest.raises(SolveInterrupted, match="pg interrupted after 0 iterations"):
            comparison.run_comparison(path, ["pg", "ipopt"], tmp_path, max_iterations=1, log=None)
    assert not (tmp_path / "compare.json").exists()


def test_compare_rejects_unknown_solver(small, tmp_path):
    """An unknown solver name is invalid input (exit 1), nothing is run."""
    path, _, _ = small
    assert main(["compare", str(path), "--solvers", "ipopt,nope", "--out", str(tmp_path)]) == 1
    assert not (tmp_path / "compare.json").exists()


def test_solve_with_pg_writes_result_schema_and_history(small, tmp_path):
    """codesign solve --solver pg writes result.json with the common keys and the iteration history."""
    path, _, _ = small
    code = main(["solve", str(path), "--solver", "pg", "--out", str(tmp_path)])
    record = json.loads((tmp_path / "result.json").read_text())
    assert code == (0 if record["success"] else 2)
    assert record["solver"] == "pg" and record["iterations"] >= 1
    assert record["effort_final"] < record["effort_initial"]
    assert {"effort", "time_s", "constraint_violation", "step_size"} <= set(record["history"][0])


# ------------------------------------------------------------- legged NLP
@pytest.fixture(scope="module")
def reduced_legs(tmp_path_factory):
    """A 2 s, one-cycle Laikago gait (31 control points): (path, nlp, x0)."""
    path = write_reduced_legs(tmp_path_factory.mktemp("compare_legs"))
    nlp = transcribe(load_problem(path))
    return path, nlp, nlp.initial_guess()


def test_generic_finite_differences_on_the_legged_nlp(reduced_legs):
    """ipopt-fd's provider on the legged NLP: coloured central differences equal the analytic Jacobian."""
    _, nlp, x0 = reduced_legs
    provider = finite_difference_jacobian(nlp)
    assert len(provider.groups) < nlp.n_variables / 5  # the colouring groups many columns per evaluation
    r, J = provider(x0)
    r_ref, J_ref = nlp.residual_and_jacobian(x0)
    np.testing.assert_allclose(r, r_ref, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(J.indptr, J_ref.indptr)
    np.testing.assert_array_equal(J.indices, J_ref.indices)
    assert np.abs(J.data - J_ref.data).max() < 1e-6 * np.abs(J_ref.data).max()


def test_automatic_differentiation_on_the_legged_nlp(reduced_legs):
    """ipopt-ad's provider on the legged NLP (moving trunk, foot forces): AD equals the analytic Jacobian."""
    _, nlp, x0 = reduced_legs
    x = x0 + 1e-3 * np.random.default_rng(5).standard_normal(x0.size)
    r, J = automatic_differentiation_jacobian(nlp)(x)
    r_ref, J_ref = nlp.residual_and_jacobian(x)
    np.testing.assert_allclose(r, r_ref, rtol=0, atol=1e-11 * np.abs(r_ref).max())
    np.testing.assert_array_equal(J.indptr, J_ref.indptr)
    np.testing.assert_array_equal(J.indices, J_ref.indices)
    np.testing.assert_allclose(J.data, J_ref.data, rtol=0, atol=1e-10 * np.abs(J_ref.data).max())


def test_providers_on_a_gauss_rule_file(tmp_path):
    """On a Gauss-rule file with regularisation rows the FD provider differences the NLP's own residual and AD
    builds the same rows: both match the analytic residual and Jacobian."""
    nlp = CodesignNLP(load_problem(Path(__file__).resolve().parents[1] / "problems" / "spatial_3r_helix.toml"))
    assert nlp.regularization > 0.0 and nlp.n_residuals > nlp.n_torque_residuals
    x = nlp.initial_guess() + 1e-3 * np.random.default_rng(11).standard_normal(nlp.n_variables)
    r0, J0 = nlp.residual_and_jacobian(x)
    provider = finite_difference_jacobian(nlp)
    assert isinstance(provider, GenericFiniteDifferenceJacobian)
    r, J = provider(x)
    np.testing.assert_allclose(r, r0, rtol=1e-12, atol=1e-12)
    assert abs(J - J0).max() < 1e-5 * abs(J0).max()
    r_ad, J_ad = automatic_differentiation_jacobian(nlp)(x)
    np.testing.assert_allclose(r_ad, r0, rtol=0, atol=1e-11 * np.abs(r0).max())
    np.testing.assert_array_equal(J_ad.indices, J0.indices)
    np.testing.assert_allclose(J_ad.data, J0.data, rtol=0, atol=1e-10 * np.abs(J0.data).max())


def test_table_shows_setup_and_whole_solve_time():
    """The table's whole column is setup + solve wall time; a record without a setup time shows '-' there."""
    records = [
        {"solver": "ipopt", "status": "Solve_Succeeded", "iterations": 10, "wall_time_s": 0.5, "setup_time_s": 0.25,
         "jacobian_evaluations": 11, "effort_final": 1.0, "tracking_rms_m": 1e-5, "max_constraint_violation": 1e-9},
        {"solver": "ipopt-ad", "status": "Solve_Succeeded", "iterations": 10, "wall_time_s": 0.5},
    ]
    lines = comparison.format_table(records).splitlines()
    header = lines[0].split()
    assert header[3:7] == ["wall", "[s]", "setup", "[s]"] and "whole" in header
    assert lines[2].split()[3:6] == ["0.50", "0.25", "0.75"]
    assert lines[3].split()[3:6] == ["0.50", "-", "-"]
