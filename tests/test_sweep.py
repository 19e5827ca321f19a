"""Sweeps: key paths, sweep-file validation, and real runs on a LocalCluster of 2 worker processes."""

from __future__ import annotations

import os
import signal
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from codesign_nlp.app.cli import main
from codesign_nlp.app.console import format_value
from codesign_nlp.app.pipeline import solve_file
from codesign_nlp.app.sweep.keys import parse_key_path
from codesign_nlp.app.sweep.run import connect, run_sweep
from codesign_nlp.app.sweep.sensitivity import local_sensitivity
from codesign_nlp.app.sweep.spec import load_sweep, point_text
from codesign_nlp.app.sweep.table import format_summary, read_table
from codesign_nlp.exceptions import SweepError
from codesign_nlp.problem.load import load_problem_text
from small_problems import SMALL_2R, write_small_2r

MASS_LINE = "point_masses = { joint2 = 1.0, ee = 0.2 }"
MASSES = [0.5, 1.0, 2.0, 3.0]


def _write_sweep(folder: Path, body: str) -> Path:
    write_small_2r(folder)
    path = folder / "sweep.toml"
    path.write_text('problem = "small_2r.toml"\n' + body)
    return path


MASS_AXIS = f'''
[[axes]]
key = "robot.design_rule.point_masses.joint2"
values = {MASSES}
'''


@pytest.fixture(scope="module")
def client():
    with connect(n_workers=2, threads_per_worker=1) as dask_client:
        yield dask_client


# ------------------------------------------------------------- key paths
def test_key_path_reads_and_writes_tables_and_arrays():
    """A dotted path with indices reads the value it names and writes a new one in place."""
    document = {"tasks": [{"trajectory": {"center": [0.0, 1.4, 0.0]}}], "solver": {}}
    path = parse_key_path("tasks[0].trajectory.center[1]")
    assert path.get(document) == 1.4
    path.set(document, 2.0)
    assert document["tasks"][0]["trajectory"]["center"] == [0.0, 2.0, 0.0]
    parse_key_path("solver.hessian").set(document, "exact")  # a new last key of an existing table
    assert document["solver"] == {"hessian": "exact"}


def test_key_path_errors_name_the_missing_step():
    """A missing table key or an index out of range is a SweepError naming the step."""
    document = {"tasks": [{"duration": 1.0}]}
    with pytest.raises(SweepError, match=r"'task' does not exist in \(top level\)"):
        parse_key_path("task[0].duration").get(document)
    with pytest.raises(SweepError, match=r"tasks has 1 entries, no \[2\]"):
        parse_key_path("tasks[2].duration").set(document, 2.0)
    with pytest.raises(SweepError, match="malformed segment"):
        parse_key_path("tasks[x].duration")


# --------------------------------------------------------- sweep files
def test_sweep_points_of_product_zip_range_and_random(tmp_path):
    """Product multiplies the axes, zip pairs them; range is inclusive; random draws are seeded and in bounds."""
    body = '''
[[axes]]
key = "tasks[0].trajectory.diameter"
range = { start = 0.2, stop = 0.4, num = 3 }
[[axes]]
key = "robot.design_rule.linear_density"
random = { low = 0.05, high = 0.2, num = 3, seed = 7 }
'''
    product = load_sweep(_write_sweep(tmp_path, body))
    assert len(product.points) == 9
    assert [v for _, v in product.points[3].values][0] == pytest.approx(0.3)
    zipped = load_sweep(_write_sweep(tmp_path, 'combine = "zip"\n' + body))
    assert len(zipped.points) == 3
    densities = [p.values[1][1] for p in zipped.points]
    assert all(0.05 <= d <= 0.2 for d in densities)
    assert densities == [p.values[1][1] for p in load_sweep(tmp_path / "sweep.toml").points]
    assert len({p.hash for p in product.points}) == 9


def test_shipped_singularity_margin_sweep_validates_every_margin():
    """problems/sweeps/planar_2r_singularity_margin.toml: 6 margins, each point a valid problem file."""
    sweep = load_sweep(Path(__file__).resolve().parents[1] / "problems" / "sweeps" / "planar_2r_singularity_margin.toml")
    assert sweep.axis_keys == ("constraints.singularity.margin",)
    assert [p.values[0][1] for p in sweep.points] == [0.25, 0.5, 0.75, 1.0, 1.25, 1.5]


def test_multistart_initial_designs_are_seeded_and_within_bounds(tmp_path):
    """Each start's problem has the drawn initial design inside the bounds; the draws repeat with the seed."""
    sweep = load_sweep(_write_sweep(tmp_path, "[multistart]\nstarts = 5\nseed = 3\n"))
    initials = []
    for point in sweep.points:
        problem = load_problem_text(point_text(sweep.problem_text, point.overrides), tmp_path / "small_2r.toml")
        xi = problem.build_parametrization()
        assert np.all(xi.lower <= xi.initial) and np.all(xi.initial <= xi.upper)
        initials.append(xi.initial)
    assert len({tuple(x) for x in initials}) == 5
    again = load_sweep(tmp_path / "sweep.toml")
    assert [p.hash for p in again.points] == [p.hash for p in sweep.points]


@pytest.mark.parametrize("body, message", [
    ('[[axes]]\nkey = "robot.design_rule.point_mass.joint2"\nvalues = [1.0]\n',
     r"axes\[0\] key 'robot.design_rule.point_mass.joint2': 'point_mass' does not exist in robot.design_rule"),
    ('[[axes]]\nkey = "robot.design_rule.point_masses.joint2"\nvalues = [1.0, "heavy"]\n',
     r"axes\[0\] value \[1\] 'heavy' for 'robot.design_rule.point_masses.joint2' is a string; the problem file "
     r"has a number"),
    ('[[axes]]\nkey = "tasks[0].trajectory.center"\nvalues = [[0.0, 1.4]]\n', r"has 2 entries; the problem file's has 3"),
    ('[[axes]]\nkey = "robot.design_rule.linear_density"\nvalues = []\n', r"axes\[0\].values is empty"),
    ('[[axes]]\nkey = "robot.design_rule.linear_density"\nrange = { start = 0.1, stop = 0.2, num = 0 }\n',
     r"axes\[0\].range.num must be >= 1"),
    ('combine = "zip"\n[[axes]]\nkey = "robot.design_rule.linear_density"\nvalues = [0.1, 0.2]\n'
     '[[axes]]\nkey = "tasks[0].duration"\nvalues = [1.0, 2.0, 3.0]\n',
     r"combine = 'zip' needs axes of equal length, got robot.design_rule.linear_density: 2, tasks\[0\].duration: 3"),
    ('[[axes]]\nkey = "robot.design_rule.point_masses.joint2"\nvalues = [1.0, -2.0]\n',
     r"point 1 \(robot.design_rule.point_masses.joint2 = -2.0\): .*small_2r.toml: "
     r"robot.design_rule.point_masses.joint2 must be >= 0, got -2.0"),
    ('[[axes]]\nkey = "solver.hessian"\nvalues = ["gauss-newton", "newton-ish"]\n',
     r"point 1 \(solver.hessian = 'newton-ish'\): .*solver.hessian"),
    ('solver = "nope"\n', r"solver 'nope' is not a registered solver"),
    ('axis = []\n', r"axis is not a sweep-file key here"),
])
def test_bad_sweep_files_are_clear_errors(tmp_path, body, message):
    """Unknown keys, wrong types, empty axes, unequal zips and points the loader rejects name the culprit."""
    with pytest.raises(SweepError, match=message):
        load_sweep(_write_sweep(tmp_path, body))


def test_unreachable_scheduler_fails_fast():
    """An address where no scheduler listens is a SweepError within 10 s, not a hang."""
    start = time.perf_counter()
    with pytest.raises(SweepError, match=r"cannot reach the Dask scheduler at 'tcp://127.0.0.1:9' within 2 s"):
        with connect("tcp://127.0.0.1:9", timeout_s=2.0):
            pass
    assert time.perf_counter() - start < 10.0


def test_cli_sweep_bad_input_exits_1(tmp_path, capsys):
    """`codesign sweep` on a bad sweep file prints the error and exits 1 before starting a cluster."""
    path = _write_sweep(tmp_path, '[[axes]]\nkey = "robot.nope"\nvalues = [1.0]\n')
    assert main(["sweep", str(path), "--out", str(tmp_path / "out")]) == 1
    assert "point 0 (robot.nope = 1.0)" in capsys.readouterr().err


# ------------------------------------------------------ runs on Dask
def _snapshot(folder: Path) -> dict[str, tuple[int, int]]:
    return {str(p): (p.stat().st_ino, p.stat().st_mtime_ns) for p in folder.rglob("*") if p.is_file()}


def test_sweep_equals_separate_solves_and_rerun_solves_nothing(tmp_path, client):
    """4 points on 2 workers give the efforts and designs of 4 separate solve_file runs (1e-9); a rerun
    solves nothing and rewrites no file of a point."""
    sweep = load_sweep(_write_sweep(tmp_path, MASS_AXIS))
    out = tmp_path / "out"
    run = run_sweep(sweep, out, client, progress=None, plot=False)
    assert (run.solved, run.skipped, run.failed) == (4, 0, 0)
    assert len(list((out / "points").iterdir())) == 4
    for mass, row in zip(MASSES, run.rows):
        variant = tmp_path / f"mass_{mass}"
        variant.mkdir()
        assert SMALL_2R.count(MASS_LINE) == 1
        path = write_small_2r(variant, SMALL_2R.replace(MASS_LINE, MASS_LINE.replace("1.0", str(mass))))
        record = solve_file(path, "ipopt").record
        assert row["status"] == record["status"] and row["success"]
        assert row["effort_final"] == pytest.approx(record["effort_final"], rel=1e-9)
        for name, value in record["design"].items():
            assert row[f"design.{name}"] == pytest.approx(value, rel=1e-9)
    assert len({row["worker"] for row in run.rows}) == 2
    points = _snapshot(out / "points")
    again = run_sweep(load_sweep(tmp_path / "sweep.toml"), out, client, progress=None, plot=False)
    assert (again.solved, again.skipped) == (0, 4)
    assert _snapshot(out / "points") == points
    rows, metadata = read_table(out)
    assert [r["effort_final"] for r in rows] == [r["effort_final"] for r in run.rows]
    assert "4 points: 4 Solve_Succeeded" in format_summary(rows, metadata)


def test_failing_points_are_rows_with_their_status(tmp_path, client):
    """A point stopped by its iteration limit and one whose task is unreachable are rows, the sweep goes on."""
    body = '''
[[axes]]
key = "solver.max_iterations"
values = [2, 200]
[[axes]]
key = "tasks[0].trajectory.center"
values = [[0.0, 1.4, 0.0], [0.0, 9.0, 0.0]]
'''
    sweep = load_sweep(_write_sweep(tmp_path, body))
    run = run_sweep(sweep, tmp_path / "out", client, progress=None)
    statuses = [row["status"] for row in run.rows]
    assert statuses == ["Maximum_Iterations_Exceeded", "error", "Solve_Succeeded", "error"]
    assert "UnreachableTaskError" in run.rows[1]["message"]
    assert run.failed == 0 and (tmp_path / "out" / "sweep.png").stat().st_size > 0
    assert (tmp_path / "out" / "sweep.csv").read_text().count("\n") == 5


def test_cli_output_levels_and_rounded_summary(tmp_path, client, capsys):
    """Default: header, progress line, table with units, counts, files; -q: the table only; -v: as the default."""
    path = _write_sweep(tmp_path, '[[axes]]\nkey = "robot.design_rule.linear_density"\nvalues = [0.1, 0.2]\n')
    argv = ["sweep", str(path), "--out", str(tmp_path / "out"), "--scheduler", client.scheduler.address]
    assert main(argv) == 0
    default = capsys.readouterr()
    assert default.out.startswith("codesign sweep: ") and "wrote " in default.out
    assert "sweep: 2/2 done" in default.err and "[N^2 m^2 s]" in default.out and "[s]" in default.out
    rows, _ = read_table(tmp_path / "out")
    effort = rows[0]["effort_final"]
    assert repr(effort) not in default.out  # full precision only in the table files
    assert format_value(effort) in default.out
    assert main([*argv, "-q"]) == 0
    quiet = capsys.readouterr()
    assert quiet.err == "" and quiet.out.splitlines()[0].split()[0] == "index"
    assert quiet.out.rstrip().endswith("2 points: 2 Solve_Succeeded")
    assert main([*argv, "-v"]) == 0
    verbose = capsys.readouterr()
    assert verbose.out.startswith("codesign sweep: ") and "sweep: 2/2 done" in verbose.err


def test_force_reruns_finished_points(tmp_path, client):
    """--force solves every point again and replaces its folder."""
    sweep = load_sweep(_write_sweep(tmp_path, '[[axes]]\nkey = "robot.design_rule.linear_density"\nvalues = [0.1, 0.2]\n'))
    run_sweep(sweep, tmp_path / "out", client, progress=None, plot=False)
    forced = run_sweep(sweep, tmp_path / "out", client, progress=None, plot=False, force=True)
    assert (forced.solved, forced.skipped) == (2, 0)
    assert sorted(p.name for p in (tmp_path / "out" / "points").iterdir()) == sorted(p.hash for p in sweep.points)


def test_sensitivity_matches_a_wider_central_difference(tmp_path):
    """d effort*/dp from h = 1e-3 agrees with h = 1e-2 and both neighbours stay on the optimum."""
    path = write_small_2r(tmp_path)
    fine = local_sensitivity(path, "robot.design_rule.point_masses.joint2", 1e-3)
    coarse = local_sensitivity(path, "robot.design_rule.point_masses.joint2", 1e-2)
    assert fine.same_optimum and coarse.same_optimum
    assert fine.d_effort == pytest.approx(coarse.d_effort, rel=1e-3)
    with pytest.raises(SweepError, match="is a string"):
        local_sensitivity(path, "name")


# ------------------------------------------------- worker death (slow)
SLOW_EDITS = [("sample_step = 0.1", "sample_step = 0.01"), ("n_control = 8", "n_control = 40")]


@pytest.mark.slow
def test_killed_worker_point_completes_exactly_once(tmp_path):
    """Killing the worker process that solves a point mid-sweep still gives every point one folder and a
    converged row (Dask retries the point on another worker)."""
    text = SMALL_2R
    for old, new in SLOW_EDITS:
        text = text.replace(old, new)
    write_small_2r(tmp_path, text)
    (tmp_path / "sweep.toml").write_text('problem = "small_2r.toml"\n' + MASS_AXIS)
    sweep = load_sweep(tmp_path / "sweep.toml")
    out = tmp_path / "out"
    with connect(n_workers=2, retries=2) as dask_client:
        pids = dask_client.run(os.getpid)
        result = {}
        thread = threading.Thread(target=lambda: result.update(run=run_sweep(sweep, out, dask_client,
                                                                             progress=None, plot=False)))
        thread.start()
        busy = []
        while not busy and thread.is_alive():
            busy = [worker for worker, keys in dask_client.processing().items() if keys]
            time.sleep(0.05)
        time.sleep(0.3)
        os.kill(pids[busy[0]], signal.SIGKILL)
        thread.join(timeout=300)
    run = result["run"]
    assert run.failed == 0 and all(row["success"] for row in run.rows)
    assert sorted(p.name for p in (out / "points").iterdir()) == sorted(p.hash for p in sweep.points)
    assert busy[0] not in {row["worker"] for row in run.rows}


@pytest.mark.slow
def test_point_whose_worker_dies_too_often_is_a_failed_row(tmp_path):
    """With retries = 0, a point whose worker is killed is a row 'worker_failed' with the reason; the others finish."""
    text = SMALL_2R
    for old, new in SLOW_EDITS:
        text = text.replace(old, new)
    write_small_2r(tmp_path, text)
    (tmp_path / "sweep.toml").write_text('problem = "small_2r.toml"\nretries = 0\n' + MASS_AXIS)
    sweep = load_sweep(tmp_path / "sweep.toml")
    with connect(n_workers=2, retries=0) as dask_client:
        pids = dask_client.run(os.getpid)
        result = {}
        thread = threading.Thread(target=lambda: result.update(run=run_sweep(sweep, tmp_path / "out", dask_client,
                                                                             progress=None, plot=False)))
        thread.start()
        busy = []
        while not busy and thread.is_alive():
            busy = [worker for worker, keys in dask_client.processing().items() if keys]
            time.sleep(0.05)
        time.sleep(0.3)
        os.kill(pids[busy[0]], signal.SIGKILL)
        thread.join(timeout=300)
    run = result["run"]
    failed = [row for row in run.rows if row["status"] == "worker_failed"]
    assert run.failed == len(failed) >= 1
    assert all("KilledWorker" in row["message"] for row in failed)
    assert sum(row["success"] for row in run.rows) == len(run.rows) - len(failed)
