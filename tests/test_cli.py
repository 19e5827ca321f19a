"""Tests of the ``codesign`` command line (codesign_nlp.app.cli)."""

import dataclasses
import gc
import json
import os
import re
import signal
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest

from codesign_nlp import __version__
from codesign_nlp.app import cli
from codesign_nlp.app.commands import solve as solve_command
from codesign_nlp.app.cli import EXIT_INTERRUPTED, EXIT_INVALID_INPUT, EXIT_SOLVER_FAILED, main
from codesign_nlp.results.store import load_result
from codesign_nlp.solvers.settings import SolverSettings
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


def test_console_script_exits_with_the_commands_code_and_leaves_the_collector_on(tmp_path, monkeypatch):
    """The console script (pyproject's ``codesign`` = cli.run) exits with main's code (1 for a missing file);
    the garbage collector is enabled again after it."""
    scripts = tomllib.loads((Path(__file__).resolve().parents[1] / "pyproject.toml").read_text())["project"]["scripts"]
    assert scripts["codesign"] == "codesign_nlp.app.cli:run"
    monkeypatch.setattr(sys, "argv", ["codesign", "solve", str(tmp_path / "nope.toml")])
    try:
        with pytest.raises(SystemExit) as exit_info:
            cli.run()
    finally:
        gc.unfreeze()
    assert exit_info.value.code == EXIT_INVALID_INPUT
    assert gc.isenabled()


def test_missing_file_exits_one(tmp_path):
    """A problem path that does not exist gives exit code 1."""
    assert main(["solve", str(tmp_path / "nope.toml")]) == EXIT_INVALID_INPUT


REPO = Path(__file__).resolve().parents[1]
TWO_R = REPO / "problems" / "planar_2r_three_tasks.toml"


def test_default_output_is_short_and_ends_with_the_summary(tmp_path, capfd):
    """solve of the 2-R file in a non-terminal prints at most 15 lines, no Ipopt banner, and ends with the summary."""
    assert main(["solve", str(TWO_R), "--out", str(tmp_path / "out"), "--no-plots"]) == 0
    out, err = capfd.readouterr()
    lines = out.strip().splitlines()
    assert len(lines) <= 15, out
    assert lines[0].startswith("codesign solve: planar_2r_three_tasks with ipopt")
    assert "Ipopt" not in out.replace("(Solve_Succeeded)", "") and "EPL" not in out
    assert lines[-1].strip().startswith("files") and "result.json" in lines[-1]
    assert any(line.strip().startswith("effort") and "->" in line and "N^2 m^2 s" in line for line in lines)
    assert err == ""


def test_verbose_shows_ipopts_iteration_log(tmp_path, capfd):
    """-v shows Ipopt's own iteration log (its column header and EXIT line)."""
    assert main(["solve", str(write_small_2r(tmp_path)), "--out", str(tmp_path / "out"), "--no-plots", "-v"]) == 0
    out = capfd.readouterr().out
    assert "inf_pr" in out and "EXIT: Optimal Solution Found." in out


def test_quiet_prints_only_the_summary(tmp_path, capfd):
    """-q prints the summary table only: no header line, no progress lines, no Ipopt output."""
    assert main(["solve", str(write_small_2r(tmp_path)), "--out", str(tmp_path / "out"), "--no-plots", "-q"]) == 0
    lines = capfd.readouterr().out.strip().splitlines()
    assert lines[0] == "small_2r / ipopt"
    assert all(line.startswith("  ") for line in lines[1:])
    assert [line.split()[0] for line in lines[1:4]] == ["status", "iterations", "effort"]


def test_progress_lines_when_not_a_terminal(tmp_path, capfd):
    """The default level prints one progress line per 25 iterations when stdout is not a terminal."""
    assert main(["solve", str(TWO_R), "--out", str(tmp_path / "out"), "--no-plots"]) == 0
    progress = [line for line in capfd.readouterr().out.splitlines() if line.startswith("iter ")]
    record = json.loads((tmp_path / "out" / "result.json").read_text())
    assert len(progress) == (record["iterations"] - 1) // 25
    assert all("effort" in line and "violation" in line and "elapsed" in line for line in progress)


def test_stopped_solver_says_stopped_not_error(tmp_path, capfd):
    """An iteration limit is reported as 'stopped: iteration limit reached' (exit 2), never as 'error'."""
    code = main(["solve", str(write_small_2r(tmp_path)), "--out", str(tmp_path / "out"), "--no-plots",
                 "--max-iterations", "1"])
    out, err = capfd.readouterr()
    assert code == EXIT_SOLVER_FAILED
    assert "stopped: iteration limit reached" in out and "stopped: iteration limit reached" in err
    assert "error" not in (out + err).lower()


def test_solve_writes_the_figures(tmp_path):
    """solve writes torques.png, design.png and convergence.png beside result.json by default."""
    out = tmp_path / "out"
    assert main(["solve", str(write_small_2r(tmp_path)), "--out", str(out), "-q"]) == 0
    for name in ("torques.png", "design.png", "convergence.png"):
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_demo_finds_the_shipped_problem_from_any_folder(tmp_path, monkeypatch, capsys):
    """demo without arguments, run outside the repository, prints the shipped 2-R design."""
    monkeypatch.chdir(tmp_path)
    assert main(["demo"]) == 0
    out = capsys.readouterr().out
    assert "planar_2r_three_tasks" in out and "link joint1->joint2" in out


def test_result_records_every_solver_setting_with_overrides(tmp_path):
    """result.json holds solver_settings: every SolverSettings field, the command-line overrides applied."""
    out = tmp_path / "out"
    main(["solve", str(write_small_2r(tmp_path)), "--out", str(out), "--no-plots", "-q", "--max-iterations", "3"])
    settings = json.loads((out / "result.json").read_text())["solver_settings"]
    assert set(settings) == {f.name for f in dataclasses.fields(SolverSettings)}
    assert settings["max_iterations"] == 3 and settings["pg_max_iterations"] == 3 and settings["print_level"] == 0


@pytest.mark.parametrize("solver", ["ipopt", "pg"])
def test_non_finite_values_are_a_clean_solver_failure(tmp_path, capsys, solver):
    """linear_density = 1e300 ends as a solver failure: exit 2, a status row, null efforts, finite x saved."""
    path = write_small_2r(tmp_path, SMALL_2R.replace("linear_density = 0.1", "linear_density = 1e300"))
    out = tmp_path / solver
    assert main(["solve", str(path), "--solver", solver, "--out", str(out)]) == EXIT_SOLVER_FAILED
    captured = capsys.readouterr()
    assert re.search(r"effort\s+n/a -> n/a", captured.out) and "codesign: error:" in captured.err
    record = json.loads((out / "result.json").read_text())
    assert record["success"] is False and record["effort_final"] is None and record["status"]
    with np.load(out / "solution.npz") as arrays:
        assert np.all(np.isfinite(arrays["x"]))


@pytest.mark.parametrize("solver", ["ipopt", "pg"])
def test_non_finite_values_leak_no_warnings_to_stderr(tmp_path, solver):
    """On linear_density = 1e300 the CLI's stderr holds only its error line: no numpy RuntimeWarning, no CasADi warning."""
    text = SMALL_2R.replace("linear_density = 0.1", "linear_density = 1e300").replace(
        "tolerance = 1e-3", "tolerance = 1e-2")  # a band the start keeps between the samples: no tracking warning
    path = write_small_2r(tmp_path, text)
    run = subprocess.run(
        [sys.executable, "-m", "codesign_nlp.app.cli", "solve", str(path), "--solver", solver, "--out",
         str(tmp_path / "out"), "--no-plots"],
        capture_output=True, text=True, cwd=Path(__file__).resolve().parents[1],
        env={**os.environ, "OPENBLAS_NUM_THREADS": "1", "PYTHONWARNINGS": "default"}, timeout=120,
    )
    assert run.returncode == EXIT_SOLVER_FAILED
    assert "RuntimeWarning" not in run.stderr and "WARNING" not in run.stderr, run.stderr
    assert run.stderr.strip().startswith("codesign: error:"), run.stderr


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
        (["solve", "P", "--refine", "--refine-tolerance", "0"], "argument --refine-tolerance: must be > 0"),
        (["solve", "P", "--refine", "--refine-tolerance=-1e-3"], "argument --refine-tolerance: must be > 0"),
        (["solve", "P", "--refine", "--refine-tolerance", "inf"], "argument --refine-tolerance: must be finite"),
        (["solve", "P", "--refine", "--max-levels", "0"], "argument --max-levels: must be >= 1, got 0"),
        (["solve", "P", "--refine", "--max-levels", "two"], "argument --max-levels: must be an integer"),
        (["solve", "P", "--max-levels", "3"], "--max-levels need --refine"),
        (["solve", "P", "--refine", "--check-discretisation"], "exclude each other"),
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

    monkeypatch.setattr(solve_command, "solve_transcribed", interrupted)
    assert main(["solve", str(write_small_2r(tmp_path)), "--out", str(tmp_path / "out")]) == EXIT_INTERRUPTED
    assert capsys.readouterr().err.strip() == "codesign: interrupted"


LONG_LBFGS_2R = SMALL_2R.replace("max_iterations = 200", "max_iterations = 100000\ntolerance = 1e-16").replace(
    "sample_step = 0.1", "sample_step = 0.02").replace("n_control = 8", "n_control = 20")
"""The small 2-R arm on 51 samples, to a tolerance L-BFGS does not reach: ipopt-lbfgs runs for minutes."""


def test_sigint_during_a_solve_saves_the_last_iterate_and_exits_130(tmp_path):
    """SIGINT to `codesign solve` mid-solve: exit 130 and a loadable result folder, status interrupted, iterate >= 25."""
    problem, out = write_small_2r(tmp_path, LONG_LBFGS_2R), tmp_path / "out"
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1]), "OPENBLAS_NUM_THREADS": "1"}
    process = subprocess.Popen(
        [sys.executable, "-m", "codesign_nlp.app.cli", "solve", str(problem), "--solver", "ipopt-lbfgs",
         "--out", str(out), "--no-plots"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
    )
    try:
        lines = iter(process.stdout.readline, "")
        progress = next(line for line in lines if line.startswith("iter "))  # every 25 iterations, flushed
        process.send_signal(signal.SIGINT)
        _, stderr = process.communicate(timeout=60)
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()
    reached = int(progress.split()[1])
    assert process.returncode == EXIT_INTERRUPTED, stderr
    assert f"the last iterate was written to {out}" in stderr
    loaded = load_result(out)
    record = loaded.record
    assert (record["status"], record["success"], record["solver"]) == ("interrupted", False, "ipopt-lbfgs")
    assert record["iterations"] >= reached >= 25
    assert record["history"][-1]["iteration"] == record["iterations"]
    assert record["effort_final"] == pytest.approx(record["history"][-1]["effort"], rel=1e-9)
    assert np.all(np.isfinite(loaded.arrays["x"]))


def test_readme_exit_code_table_matches_the_cli():
    """README's command-line exit codes are the CLI's constants."""
    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    for code, words in ((EXIT_INVALID_INPUT, "invalid input or usage"), (EXIT_SOLVER_FAILED, "solver failure"),
                        (EXIT_INTERRUPTED, "interrupted")):
        assert re.search(rf"\|\s*`?{code}`?\s*\|[^\n]*{words}", readme), (code, words)


def test_solve_refine_writes_the_levels_and_their_figure(tmp_path, capsys):
    """--refine: result.json is the file's level with a discretisation record; refinement.png is written."""
    out = tmp_path / "out"
    assert main(["solve", str(write_small_2r(tmp_path)), "--out", str(out), "--refine", "--max-levels", "2",
                 "-q"]) == 0
    record = json.loads((out / "result.json").read_text())
    levels = record["discretisation"]["levels"]
    assert [level["samples"]["circle"] for level in levels] == [11, 21]
    assert record["effort_final"] == pytest.approx(levels[0]["effort"])
    assert record["discretisation"]["stop_reason"] == "level limit"
    assert (out / "refinement.png").stat().st_size > 0
    assert "level 1" in capsys.readouterr().out


def test_check_discretisation_warns_when_the_optimum_moves(tmp_path, capsys):
    """--check-discretisation solves one level up and warns on stderr when the optimum moves by > 1 %."""
    out = tmp_path / "out"
    assert main(["solve", str(write_small_2r(tmp_path)), "--out", str(out), "--check-discretisation", "-q",
                 "--no-plots"]) == 0
    record = json.loads((out / "result.json").read_text())
    assert record["discretisation"]["check"] and len(record["discretisation"]["levels"]) == 2
    assert "warning: one level finer" in capsys.readouterr().err


def test_solve_without_plots_imports_no_optional_dependency():
    """`codesign solve` (its command module) imports neither MuJoCo nor Matplotlib, Dask, PyArrow or imageio."""
    code = ("import sys; import codesign_nlp.app.commands.solve; heavy = ('mujoco', 'matplotlib', 'distributed', "
            "'dask', 'pyarrow', 'imageio'); print(sorted(m for m in heavy if m in sys.modules))")
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1])}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, env=env).stdout
    assert out.strip() == "[]"


def test_every_registered_command_has_arguments_and_a_runner():
    """Each entry of the command registry names a module with add_arguments and run; the full parser has them all."""
    for name, command in cli.COMMANDS.items():
        module = command.load()
        assert callable(module.add_arguments) and callable(module.run), name
    choices = cli.build_parser()._subparsers._group_actions[0].choices
    assert list(choices) == list(cli.COMMANDS)
