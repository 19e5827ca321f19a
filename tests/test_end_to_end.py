"""End-to-end runs of the shipped problem files (marked slow: ``pytest -m slow``)."""

import json
from pathlib import Path

import pytest

from codesign_nlp.app.cli import main

PROBLEMS = Path(__file__).resolve().parents[1] / "problems"
THESIS_FINAL_EFFORT = 789.453  # Table 4.1


@pytest.mark.slow
@pytest.mark.parametrize("name", ["planar_2r_three_tasks", "planar_2r_three_tasks_bounded"])
def test_planar_2r_reaches_thesis_optimum_and_verifies_in_mujoco(tmp_path, name):
    """The 2-R files solve below the thesis's final effort within 1e-4 m RMS, and MuJoCo agrees."""
    out = tmp_path / name
    assert main(["solve", str(PROBLEMS / f"{name}.toml"), "--out", str(out)]) == 0
    record = json.loads((out / "result.json").read_text())
    assert record["success"]
    assert record["effort_final"] <= THESIS_FINAL_EFFORT
    assert record["tracking_rms_m"] <= 1e-4
    assert main(["verify", str(out)]) == 0
