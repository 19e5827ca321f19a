"""Tests of the ``codesign`` command line (codesign_nlp.app.cli)."""

import json
import re
from pathlib import Path

import numpy as np
import pytest

from codesign_nlp import __version__
from codesign_nlp.app import cli
from codesign_nlp.app.cli import EXIT_INTERRUPTED, EXIT_INVALID_INPUT, EXIT_SOLVER_FAILED, main
from small_problems import SMALL_2R, write_small_2r


def test_version(capsys):
    """--version prints the package version and exits 0."""
    with pytest.raises(SystemExit) as exit_info:
        main(["--version"])
    assert exit_info.value.code == 0
    assert __version__ in capsys.readouterr().out


def test_solve_writes_result_schema(tmp_path):
    """solve writes result.json with the documented keys and solution.npz."""
    out = tmp_path / "out"
    assert main(["solve", str(write_small_2r(tmp_path)), "--out", str(out)]) == 0
    record = json.loads((out / "result.json").read_text())
    for key in ("problem", "solver", "status", "success", "iterations", "wall_time_s", "effort_initial",
                "effort_final", "tracking_rms_m", "design", "link_lengths_m", "versions"):
        assert key in record
    assert record["success"] and record["problem"]["sha256"]
    assert (out / "solution.npz").exists()
    assert not list(out.glob("*.tmp*"))


def test_unknown_key_exits_with_one_line_reason(tmp_path, capsys):
    """A malformed problem file gives exit code 1 and names the key; nothing is written."""
    path = write_small_2r(tmp_path, SMALL_2R.replace("[solver]", "[solver]\nmax_iteration = 3"))
    out = tmp_path / "out"
    assert main(["solve", str(path), "--out", str(out)]) == EXIT_INVALID_INPUT
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "max_iteration" in err[0]
    assert not out.exists()


def test_unreachable_task_exits_nonzero(tmp_path, capsys):
    """An unreachable trajectory gives exit code 1 naming the task."""
    path = write_small_2r(tmp_path, SMALL_2R.replace("center = [0.0, 1.4, 0.0]", "center = [0.0, 2.5, 0.0]"))
    assert main(["solve", str(path), "--out", str(tmp_path / "out")]) == EXIT_INVALID_INPUT
    assert "task 'circle'" in capsys.readouterr().err


def test_solver_failure_exits_two_and_keeps_the_result(tmp_path):
    """An iteration limit gives exit code 2 and still writes result.json with success false."""
    out = tmp_path / "out"
    code = main(["solve", str(write_small_2r(tmp_path)), "--out", str(out), "--max-iterations", "1"])
    assert code == EXIT_SOLVER_FAILED
    assert json.loads((out / "result.json").read_text())["success"] is False


def test_missing_file_exits_one(tmp_path):
    """A problem path that does not exist gives exit code 1."""
    assert main(["solve", str(tmp_path / "nope.toml")]) == EXIT_INVALID_INPUT


@pytest.mark.parametrize("solver", ["ipopt", "pg"])
def test_non_finite_values_are_a_clean_solver_failure(tmp_path, capsys, solver):
    """linear_density = 1e300 ends as a solver failure: exit 2, a status row, null efforts, finite x saved."""
    path = write_small_2r(tmp_path, SMALL_2R.replace("linear_density = 0.1", "linear_density = 1e300"))
    out = tmp_path / solver
    assert main(["solve", str(path), "--solver", solver, "--out", str(out)]) == EXIT_SOLVER_FAILED
    captured = capsys.readouterr()
    assert "effort: n/a -> n/a" in captured.out and "did not converge" in captured.err
    record = json.loads((out / "result.json").read_text())
    assert record["success"] is False and record["effort_final"] is None and record["status"]
    with np.load(out / "solution.npz") as arrays:
        assert np.all(np.isfinite(arrays["x"]))


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["solve", "P", "--solver", "bogus"], "argument --solver: invalid choice: 'bogus'"),
        (["solve", "P", "--max-iterations", "0"], "argument --max-iterations: must be in 1..10000000, got 0"),
        (["solve", "P", "--max-iterations", str(2**70)], "argument --max-iterations: must be in 1..10000000"),
        (["solve", "P", "--max-iterations", "many"], "argument --max-iterations: must be an integer"),
        (["compare", "P", "--solvers", "ipopt,bogus"], "unknown solver"),
        (["verify", "P", "--kp", "nan"], "argument --kp: must be finite"),
        (["reproduce", "--time-limit", "-1"], "argument --time-limit: must be >= 0 s"),
        (["frobnicate"], "invalid choice: 'frobnicate'"),
    ],
)
def test_usage_errors_exit_one_naming_the_flag(tmp_path, capsys, argv, message):
    """Bad flag values, unknown solvers and unknown commands exit 1 with the flag's name."""
    argv = [str(write_small_2r(tmp_path)) if a == "P" else a for a in argv]
    assert main(argv) == EXIT_INVALID_INPUT
    assert message in capsys.readouterr().err


def test_interrupt_exits_130(tmp_path, capsys, monkeypatch):
    """Ctrl-C (KeyboardInterrupt) during a command exits 130 with one line."""

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(cli, "solve_transcribed", interrupted)
    assert main(["solve", str(write_small_2r(tmp_path)), "--out", str(tmp_path / "out")]) == EXIT_INTERRUPTED
    assert capsys.readouterr().err.strip() == "codesign: interrupted"


def test_readme_exit_code_table_matches_the_cli():
    """README's command-line exit codes are the CLI's constants."""
    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    for code, words in ((EXIT_INVALID_INPUT, "invalid input or usage"), (EXIT_SOLVER_FAILED, "solver failure"),
                        (EXIT_INTERRUPTED, "interrupted")):
        assert re.search(rf"\|\s*`?{code}`?\s*\|[^\n]*{words}", readme), (code, words)
