"""`codesign verify`: one entry point checks arms and legged robots, writes verify.json (codesign_nlp.verify.report)."""

from __future__ import annotations

import json

import matplotlib.image
import numpy as np
import pytest

from codesign_nlp.app import cli
from codesign_nlp.exceptions import CodesignError
from codesign_nlp.io import write_json_atomic, write_npz_atomic
from codesign_nlp.results.store import load_result
from codesign_nlp.verify.legged_simulation import LeggedVerification
from codesign_nlp.verify.report import THESIS_TABLE_4_2, verify_result
from codesign_nlp.verify.thresholds import LeggedThresholds
from result_folders import write_short_legged_result, write_two_r_result

DESIGN_KEYS = {
    "planned_effort", "simulated_effort", "effort_relative_difference", "planned_effort_integral",
    "simulated_effort_integral", "effort_integral_relative_difference", "planner_reported_effort",
    "joint_tracking_rms_rad", "joint_tracking_max_rad", "foot_tracking_rms_m", "foot_tracking_max_m",
    "foot_force_error_rms_n", "trunk_position_error_final_m", "trunk_position_error_max_m",
    "trunk_tilt_max_rad", "trunk_height_min_m", "max_abs_torque_Nm", "initial_foot_height_max_m", "fell", "fell_at_s", "fall_reason",
    "diverged", "completed_fraction", "duration_s", "timestep_s", "n_steps", "leg_lengths_m", "checks", "passed",
}


@pytest.fixture(scope="module")
def result_dir(tmp_path_factory):
    """A synthetic `codesign solve` folder: exact circle motions of two 2-R designs."""
    return write_two_r_result(tmp_path_factory.mktemp("result"))


@pytest.fixture(scope="module")
def short_result(tmp_path_factory):
    """The short Laikago gait as a solve folder (initial = optimised)."""
    return write_short_legged_result(tmp_path_factory.mktemp("legged_short"))


def test_verify_result_writes_passing_report(result_dir):
    """verify_result simulates both designs and writes a passing verify.json."""
    report = verify_result(result_dir)
    on_disk = json.loads((result_dir / "verify.json").read_text())
    assert on_disk["passed"] is True and report["passed"] is True
    for label in ("initial", "optimised"):
        row = on_disk["designs"][label]["tasks"]["circle"]
        assert abs(row["effort_relative_difference"]) < 0.05
        assert row["end_effector_tracking_rms_m"] < 1e-3
        assert row["fell"] is False and row["interpolation"] == "quintic_hermite"
        assert row["checks"] == {"effort": True, "end_effector_tracking": True, "not_fallen": True, "not_diverged": True}
    initial, optimised = (on_disk["designs"][k]["planned_effort"] for k in ("initial", "optimised"))
    assert initial != pytest.approx(optimised)
    assert on_disk["problem"]["sha256_matches"] is True
    assert on_disk["controller"]["kp_per_s2"] == [100.0]


def test_verify_render_writes_frames_or_skips_with_the_reason(result_dir, capsys):
    """--render writes 4 non-blank, distinct PNG frames per design and task, or the test is skipped naming why."""
    report = verify_result(result_dir, render=True)
    rendered = report["render"]
    assert rendered["requested"] is True
    if rendered["skipped"] is not None:
        assert "rendering skipped" in capsys.readouterr().err
        pytest.skip(f"no OpenGL context for offscreen rendering (set MUJOCO_GL=osmesa or egl): {rendered['skipped']}")
    files = sorted(rendered["files"])
    tasks = [task for design in report["designs"].values() for task in design["tasks"]]
    assert len(files) == 4 * len(tasks) and all(path.endswith(".png") for path in files)
    images = [matplotlib.image.imread(path)[..., :3] for path in files]
    for path, image in zip(files, images):
        assert image.shape == (480, 640, 3) and image.std() > 0.01, f"{path} is blank"
    assert any(np.abs(images[0] - other).max() > 0.01 for other in images[1:4]), "frames of one motion are identical"


def test_cli_verify_exit_codes(result_dir, tmp_path, capsys):
    """`codesign verify` exits 0 on pass, 2 on a failed threshold, 1 without result.json."""
    assert cli.main(["verify", str(result_dir)]) == 0
    assert "optimised" in capsys.readouterr().out

    arrays = dict(np.load(result_dir / "solution.npz"))
    arrays["circle/tau"] = 1.2 * arrays["circle/tau"]  # torques that do not match the motion
    broken = tmp_path / "broken"
    broken.mkdir()
    write_npz_atomic(broken / "solution.npz", **arrays)
    (broken / "result.json").write_text((result_dir / "result.json").read_text())
    assert cli.main(["verify", str(broken)]) == 2
    assert json.loads((broken / "verify.json").read_text())["designs"]["initial"]["passed"] is True

    empty = tmp_path / "empty"
    empty.mkdir()
    capsys.readouterr()
    assert cli.main(["verify", str(empty)]) == 1
    assert "result.json" in capsys.readouterr().err
    with pytest.raises(CodesignError, match="result.json"):
        load_result(empty)


def test_verify_walks_the_short_gait(short_result, capsys):
    """`codesign verify` on a legged result: both designs walk the whole gait without falling,
    tracking to millimetres and the simulated effort within 10 % of the plan; verify.json has
    the documented keys; exit 0."""
    assert cli.main(["verify", str(short_result)]) == 0
    out = capsys.readouterr().out
    assert "fell" in out and "thesis Table 4.2" in out
    report = json.loads((short_result / "verify.json").read_text())
    assert report["kind"] == "legged" and report["passed"] is True
    assert set(report) >= {"problem", "simulator", "controller", "thresholds", "designs", "comparison", "warnings"}
    assert report["comparison"]["thesis_table_4_2"]["effort_mujoco"] == {"initial": 5599.212, "optimised": 4025.264}
    for label in ("initial", "optimised"):
        entry = report["designs"][label]
        assert set(entry) == DESIGN_KEYS
        assert entry["fell"] is False and entry["diverged"] is False and entry["completed_fraction"] == 1.0
        assert entry["checks"] == {"not_fallen": True, "not_diverged": True, "trunk_drift": True}
        assert entry["duration_s"] == pytest.approx(4.0)
        assert abs(entry["effort_relative_difference"]) < 0.10
        assert entry["joint_tracking_rms_rad"] < 0.01
        assert entry["foot_tracking_rms_m"] < 0.01
        assert entry["trunk_position_error_max_m"] < 0.02
        assert entry["trunk_tilt_max_rad"] < 0.05
        assert entry["initial_foot_height_max_m"] < 1e-3
    assert report["comparison"]["simulated_effort_change"] == pytest.approx(0.0, abs=1e-12)  # same design


def test_verify_feedforward_only_falls_exit_2(short_result, capsys):
    """Without feedback (kp = kd = kf = 0) the robot falls: reported with time and reason, exit 2."""
    assert cli.main(["verify", str(short_result), "--kp", "0", "--kd", "0", "--kf", "0"]) == 2
    report = json.loads((short_result / "verify.json").read_text())
    assert report["passed"] is False
    entry = report["designs"]["initial"]
    assert entry["fell"] is True and 0.0 < entry["fell_at_s"] < 4.0 and entry["fall_reason"]
    assert entry["simulated_effort"] is None and entry["completed_fraction"] < 1.0
    assert report["controller"]["kf"] == 0.0


def test_drift_fails_a_design_that_stays_up(short_result):
    """A trunk drift beyond the threshold fails the design (it stays up)."""
    report = verify_result(
        short_result, legged=LeggedVerification(thresholds=LeggedThresholds(max_trunk_drift=1e-9), duration=0.3)
    )
    entry = report["designs"]["initial"]
    assert entry["checks"] == {"not_fallen": True, "not_diverged": True, "trunk_drift": False}
    assert report["passed"] is False and entry["duration_s"] == pytest.approx(0.3)


def test_floating_base_without_gait_is_refused(result_dir, tmp_path):
    """A floating-base problem without a [gait] cannot be verified (the problem file is refused)."""
    problem = tmp_path / "floating.toml"
    problem.write_text((result_dir / "verify_2r.toml").read_text().replace(
        '[robot]\n', '[robot]\nfloating_base = true\n', 1))
    arrays = dict(np.load(result_dir / "solution.npz"))
    write_npz_atomic(tmp_path / "solution.npz", **arrays)
    write_json_atomic(tmp_path / "result.json", {"problem": {"path": str(problem)}})
    with pytest.raises(CodesignError, match="floating base .* need a \\[gait\\]"):
        verify_result(tmp_path)


def test_legged_render_is_skipped(short_result, capsys):
    """--render on a legged result is reported as skipped, the walk still runs."""
    report = verify_result(short_result, render=True, legged=LeggedVerification(duration=0.1))
    assert report["render"] == {"requested": True, "files": [], "skipped": "not supported for legged results"}
    assert "not supported for legged results" in capsys.readouterr().err
    assert json.loads((short_result / "verify.json").read_text())["render"]["requested"] is True
    assert report["comparison"]["thesis_table_4_2"]["effort_matlab"] == THESIS_TABLE_4_2["effort_matlab"]
