"""End-to-end runs of the shipped problem files (marked slow: ``pytest -m slow``)."""

import json
from pathlib import Path

import numpy as np
import pytest

from codesign_nlp.app.cli import main
from codesign_nlp.problem.load import load_problem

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


@pytest.mark.slow
def test_planar_2r_singularity_margin_converges_off_the_bounds_with_every_margin_held(tmp_path):
    """planar_2r_singularity_margin converges with no design variable on a bound and every sample's
    manipulability >= the requested margin (up to Ipopt's constraint tolerance), below the bounded file's effort."""
    path = PROBLEMS / "planar_2r_singularity_margin.toml"
    out = tmp_path / "margin"
    assert main(["solve", str(path), "--out", str(out), "--no-plots", "-q"]) == 0
    record = json.loads((out / "result.json").read_text())
    assert record["success"]
    problem = load_problem(path)
    assert record["singularity_margin_min"] >= problem.constraints.singularity.margin * (1.0 - 1e-7)
    for variable in problem.design_variables:
        value = record["design"][variable.name]
        assert variable.lower + 1e-3 < value < variable.upper - 1e-3
    assert record["effort_final"] < 537.821  # planar_2r_three_tasks_bounded's optimum


@pytest.mark.slow
def test_go1_legs_solve_with_the_forces_ramped_at_the_transitions(tmp_path):
    """The Go1 file solves by default; forces are 0 at lift-off and touchdown and f_z steps <= W dt / T."""
    out = tmp_path / "go1"
    assert main(["solve", str(PROBLEMS / "go1_quasistatic_legs.toml"), "--out", str(out), "-q"]) == 0
    record = json.loads((out / "result.json").read_text())
    assert record["status"] == "Solve_Succeeded"
    assert record["effort_final"] < record["effort_initial"]
    assert record["base_equation_residual_max"] < 1e-8
    assert record["friction_margin_min_n"] > -1e-6
    weight = 9.81 * 13.100529  # N, example-robot-data's Go1
    ramp, dt = 0.3, 0.05
    arrays = np.load(out / "solution.npz")
    for leg in ("FR", "FL", "RR", "RL"):
        forces, stance = arrays[f"{leg}/forces"], arrays[f"{leg}/stance"]
        lift_off_or_touchdown = stance & ~(np.roll(stance, 1) & np.roll(stance, -1))
        lift_off_or_touchdown[[0, -1]] = False
        assert np.all(forces[lift_off_or_touchdown] == 0.0)
        assert np.abs(np.diff(forces[:, 2])).max() <= weight * dt / ramp + 1e-6


@pytest.mark.slow
def test_laikago_tube_legs_converge_on_the_stress_limit(tmp_path):
    """laikago_tube_legs converges with every tube's bending stress within the limit, and some tube sized by it."""
    path = PROBLEMS / "laikago_tube_legs.toml"
    out = tmp_path / "tube"
    assert main(["solve", str(path), "--out", str(out), "--no-plots", "-q"]) == 0
    record = json.loads((out / "result.json").read_text())
    assert record["status"] == "Solve_Succeeded"
    assert record["effort_final"] < record["effort_initial"]
    assert record["stress_ratio_max_initial"] < 1.0
    assert 1.0 - 1e-4 < record["stress_ratio_max"] <= 1.0 + 1e-6
    radii = [section[0] for section in record["tube_sections_m"].values()]
    assert min(radii) < 0.010 - 1e-4  # a radius inside its bounds, held by the stress limit
