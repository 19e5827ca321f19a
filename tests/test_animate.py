"""Tests of the animations of a solve (codesign_nlp.app.animate, codesign animate)."""

import imageio.v2 as imageio
import pytest

from codesign_nlp.app.animate import AnimationSettings, animate_result
from codesign_nlp.app.cli import EXIT_INVALID_INPUT, main
from codesign_nlp.exceptions import CodesignError
from result_folders import write_short_legged_result
from small_problems import write_small_2r


@pytest.fixture(scope="module")
def solved(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("animate")
    out = tmp / "out"
    assert main(["solve", str(write_small_2r(tmp)), "--out", str(out), "-q", "--no-plots"]) == 0
    return out


def test_animation_has_two_seconds_at_twenty_fps_per_design(solved, tmp_path):
    """The MP4 opens with imageio, runs >= 20 fps, holds >= 2 s per design side by side, at the set size."""
    settings = AnimationSettings(fps=20, height=120, width=160, min_duration_s=2.0)
    try:
        path = animate_result(solved, tmp_path / "a.mp4", side_by_side=True, settings=settings)
    except CodesignError as error:
        if "no OpenGL context" in str(error):
            pytest.skip(f"no OpenGL context here: {error}")
        raise
    reader = imageio.get_reader(str(path))
    frames = [frame for frame in reader]
    assert reader.get_meta_data()["fps"] >= 20
    assert len(frames) >= 2 * 20
    assert frames[0].shape == (120, 320, 3)
    assert frames[0].std() > 0  # something is drawn


def test_unknown_task_and_file_type_exit_one(solved, tmp_path, capsys):
    """An unknown task or a video name that is neither .mp4 nor .gif exits 1 naming it."""
    assert main(["animate", str(solved), "--task", "nope", "--out", str(tmp_path / "a.mp4")]) == EXIT_INVALID_INPUT
    assert "no task 'nope'" in capsys.readouterr().err
    assert main(["animate", str(solved), "--out", str(tmp_path / "a.avi")]) == EXIT_INVALID_INPUT
    assert "a.avi" in capsys.readouterr().err


@pytest.fixture(scope="module")
def legged(tmp_path_factory):
    return write_short_legged_result(tmp_path_factory.mktemp("animate_legged"))


def _render_or_skip(*args, **kwargs):
    try:
        return animate_result(*args, **kwargs)
    except CodesignError as error:
        if "no OpenGL context" in str(error):
            pytest.skip(f"no OpenGL context here: {error}")
        raise


def test_legged_gait_animation_has_two_seconds_at_twenty_fps_and_moves(legged, tmp_path):
    """A legged result's gait animates: >= 2 s at >= 20 fps at the set size, the picture changes over the gait."""
    settings = AnimationSettings(fps=20, height=80, width=100, min_duration_s=2.0, duration_s=1.0)
    path = _render_or_skip(legged, tmp_path / "legs.gif", settings=settings)
    reader = imageio.get_reader(str(path))
    frames = [frame[..., :3] for frame in reader]
    assert len(frames) >= 2 * 2 * 20  # initial, then optimised
    assert frames[0].shape == (80, 100, 3)
    assert frames[0].std() > 0
    assert abs(frames[0].astype(float) - frames[39].astype(float)).mean() > 0.1  # the gait is played, not a still


def test_legged_animation_accepts_only_the_gait_task_and_a_positive_duration(legged, tmp_path):
    """A legged result has the one task 'gait'; other names and a duration <= 0 are refused naming them."""
    with pytest.raises(CodesignError, match="no task 'walk'.*gait"):
        animate_result(legged, tmp_path / "a.mp4", task="walk")
    with pytest.raises(CodesignError, match="duration must be positive"):
        animate_result(legged, tmp_path / "a.mp4", settings=AnimationSettings(duration_s=0.0))
