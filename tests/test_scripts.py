"""Tests of the scripts: the derivative benchmark's exit status, the mutation runner, the Ipopt settings table."""

from __future__ import annotations

import dataclasses
import importlib.util
import subprocess
import sys
from pathlib import Path

import pytest
from small_problems import write_small_2r

ROOT = Path(__file__).resolve().parents[1]


def _load_script(name: str):
    """The module of scripts/<name>.py (the scripts are not a package; they import each other from scripts/)."""
    if str(ROOT / "scripts") not in sys.path:
        sys.path.insert(0, str(ROOT / "scripts"))
    spec = importlib.util.spec_from_file_location(f"script_{name}", ROOT / "scripts" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up by name
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def bench():
    """scripts/bench_derivatives.py as a module."""
    return _load_script("bench_derivatives")


@pytest.fixture(scope="module")
def mutation_check():
    """scripts/mutation_check.py as a module."""
    return _load_script("mutation_check")


# ------------------------------------------------------------------ bench_derivatives
def test_quick_benchmark_exits_zero_when_the_jacobians_agree(bench, capsys):
    """On the 2-R arm the three methods agree within the stated tolerances: exit status 0."""
    assert bench.main(["--quick", "--cases", "2r"]) == 0
    assert "disagree" not in capsys.readouterr().err


def test_quick_benchmark_exits_non_zero_when_the_analytic_jacobian_is_wrong(bench, monkeypatch, capsys):
    """A 0.1 % error in the closed-form Jacobian makes --quick exit 1, naming the chain and the methods."""
    exact = bench.serial_chain_derivatives

    def wrong(*args, method="closed_form", **kwargs):
        out = exact(*args, method=method, **kwargs)
        return dataclasses.replace(out, jacobian=out.jacobian * 1.001) if method == "closed_form" else out

    monkeypatch.setattr(bench, "serial_chain_derivatives", wrong)
    assert bench.main(["--quick", "--cases", "2r"]) == 1
    err = capsys.readouterr().err
    assert "2-R planar: (ii) finite differences vs (i) analytic differ" in err
    assert "2-R planar: (iii) AD vs (i) analytic differ" in err
    assert "2-R planar: (i') recursive vs (i) analytic differ" in err
    assert "(ii) finite differences vs (iii) AD" not in err  # those two still agree


def test_disagreements_compare_relative_differences_with_the_tolerances(bench):
    """A difference is judged relative to max|J|: just above the tolerance fails, at it passes; NaN fails."""
    row = {"case": "chain", "scale": 100.0, "fd_diff": 1e-4, "fd_ad_diff": 1e-4, "ad_diff": 1e-8, "loop_diff": 0.0}
    tolerances = bench.Tolerances(finite_differences=1e-6, exact=1e-10)
    assert bench.disagreements([row], tolerances) == []
    worse = dict(row, fd_diff=1.01e-4, loop_diff=float("nan"))
    messages = bench.disagreements([worse], tolerances)
    assert len(messages) == 2
    assert messages[0].startswith("chain: (ii) finite differences vs (i) analytic differ by 1.01e-04")
    assert messages[1].startswith("chain: (i') recursive vs (i) analytic differ")


def test_benchmark_command_exits_one_on_an_unmeetable_tolerance():
    """`bench_derivatives.py --quick --fd-rtol 1e-16` exits 1 from the command line, message on stderr."""
    done = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "bench_derivatives.py"), "--quick", "--cases", "2r", "--fd-rtol", "1e-16"],
        capture_output=True, text=True, timeout=300,
    )
    assert done.returncode == 1
    assert "Jacobians disagree: 2-R planar: (ii) finite differences vs (i) analytic" in done.stderr


# ------------------------------------------------------------------ mutation_check
def test_every_mutation_applies_to_the_current_sources(mutation_check):
    """Every snippet of the mutation list occurs exactly once in its file; names are unique; tests exist."""
    names = [m.name for m in mutation_check.MUTATIONS]
    assert len(names) == len(set(names))
    for m in mutation_check.MUTATIONS:
        text = (ROOT / m.path).read_text()
        assert text.count(m.original) == 1, m.name
        assert m.replacement != m.original, m.name
        for selection in m.tests:
            assert (ROOT / selection.split("::")[0]).is_file(), (m.name, selection)
    assert {"pg.projector-N-NT-g", "bspline.derivative-equal-to-degree-is-zero", "bspline.time-scaling-dropped"} <= set(names)


def test_mutation_runner_reports_killed_and_survived_and_restores_files(mutation_check, tmp_path):
    """On a toy repository: a caught bug is killed, an uncaught one survives, the source is left unchanged."""
    repo = tmp_path / "toy"
    (repo / "codesign_nlp").mkdir(parents=True)
    (repo / "tests").mkdir()
    (repo / "codesign_nlp" / "__init__.py").write_text("")
    source = "def add(a, b):\n    return a + b\n\n\ndef unused(a):\n    return a * 2\n"
    (repo / "codesign_nlp" / "calc.py").write_text(source)
    (repo / "tests" / "test_calc.py").write_text(
        "from codesign_nlp.calc import add\n\n\ndef test_add():\n    assert add(2, 3) == 5\n"
    )
    Mutation = mutation_check.Mutation
    mutations = (
        Mutation("calc.add-sign", "codesign_nlp/calc.py", "a + b", "a - b", ("tests/test_calc.py",)),
        Mutation("calc.unused-factor", "codesign_nlp/calc.py", "a * 2", "a * 3", ("tests/test_calc.py",)),
    )
    outcomes = mutation_check.run(mutations, source=repo, timeout=120)
    assert [o.status for o in outcomes] == ["killed", "survived"]
    assert outcomes[0].detail == "FAILED tests/test_calc.py::test_add"
    assert mutation_check.score(outcomes) == (1, 2)
    assert (repo / "codesign_nlp" / "calc.py").read_text() == source
    missing = (Mutation("calc.missing", "codesign_nlp/calc.py", "a / b", "a * b", ("tests/test_calc.py",)),)
    with pytest.raises(mutation_check.MutationSetupError, match="calc.missing: the snippet occurs 0 times"):
        mutation_check.run(missing, source=repo, timeout=120)


# ------------------------------------------------------------------ bench_ipopt_settings
def test_ipopt_settings_benchmark_prints_one_row_per_file_and_variant(tmp_path, capsys):
    """On the small 2-R file, two variants give two table rows with status, iterations and effort; the helix
    variants are copies of the shipped file with n_control replaced, with the Gauss and the sample rule."""
    bench_ipopt = _load_script("bench_ipopt_settings")
    path = write_small_2r(tmp_path)
    assert bench_ipopt.main(["--files", str(path), "--helix-controls", "--variants", "none", "bounds"]) == 0
    table = capsys.readouterr().out.splitlines()
    rows = [line for line in table if line.startswith("| small_2r.toml")]
    assert len(rows) == 2 and all("| Solve_Succeeded |" in row for row in rows)
    assert rows[0].split("|")[2].strip() == "none" and rows[1].split("|")[2].strip() == "bounds"
    paths = bench_ipopt.helix_variants([25], tmp_path)
    assert [p.name for p in paths] == ["spatial_3r_helix_n25_gauss.toml", "spatial_3r_helix_n25_samples.toml"]
    assert "n_control = 25" in paths[0].read_text() and 'quadrature = "samples"' in paths[1].read_text()


# ------------------------------------------------------------------ bench_startup
def test_startup_benchmark_phases_add_up_to_the_whole_command(tmp_path, capsys):
    """One timed run of the small 2-R file on this tree: its phases (the parts of the solve apart) add up to
    the wall time measured around the process, and the table has a row per phase."""
    bench_startup = _load_script("bench_startup")
    path = write_small_2r(tmp_path)
    record = bench_startup.run_once(ROOT, path, tmp_path / "out", bytecode=False)
    summed = sum(record[p] for p in bench_startup.PHASES if p not in bench_startup.PARTS + ("total",))
    assert abs(summed - record["total"]) < 1e-3 and record["code"] == 0  # two clocks: time.time and perf_counter and record["iterations"] > 0
    assert 0.0 < record["kernels"] <= record["solve"] and 0.0 < record["ipopt"] <= record["solve"]  # they overlap
    assert bench_startup.main([f"here={ROOT}", "--problem", str(path), "--runs", "1"]) == 0
    rows = [line for line in capsys.readouterr().out.splitlines() if line.startswith("| ")]
    assert len(rows) == 2 + len(bench_startup.PHASES) and rows[-1].startswith("| total | ")  # header, rule, phases


# ------------------------------------------------------------------ bench_refinement
def test_refinement_benchmark_prints_levels_and_ratios(tmp_path, capsys):
    """Two levels of the small 2-R on this tree: a row per level, the ratio row, and ratios above 1."""
    bench_refinement = _load_script("bench_refinement")
    path = write_small_2r(tmp_path)
    assert bench_refinement.main([f"here={ROOT}", "--problem", str(path), "--runs", "1", "--repeats", "2",
                                  "--max-levels", "2"]) == 0
    rows = [line for line in capsys.readouterr().out.splitlines() if line.startswith("| ")]
    assert [r.split("|")[1].strip() for r in rows[2:4]] == ["level 0 (median s)", "level 1 (median s)"]
    ratio = next(r for r in rows if r.startswith("| ratio (min"))
    low, median, high = (float(v) for v in ratio.split("|")[2].split("/"))
    assert 1.0 < low <= median <= high
    assert float(next(r for r in rows if r.startswith("| ratio against it")).split("|")[2]) > 1.0


def test_refinement_benchmark_refuses_a_single_repeat():
    """--repeats 1 leaves no repeated solve to take the steady first level from: a usage error."""
    bench_refinement = _load_script("bench_refinement")
    with pytest.raises(SystemExit):
        bench_refinement.main([f"here={ROOT}", "--repeats", "1"])
