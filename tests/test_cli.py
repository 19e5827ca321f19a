"""Tests of the ``codesign`` command line (codesign_nlp.app.cli)."""

import json

import pytest

from codesign_nlp import __version__
from codesign_nlp.app.cli import EXIT_INVALID_INPUT, EXIT_SOLVER_FAILED, main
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
