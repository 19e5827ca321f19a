"""Tests of scripts/calibrate_thesis.py and of the calibrated thesis files it writes (problems/thesis/)."""

from __future__ import annotations

import importlib.util
import sys
import warnings
from pathlib import Path

import pytest

from codesign_nlp.nlp.transcribe import transcribe
from codesign_nlp.problem.load import load_problem, load_transcription_options

ROOT = Path(__file__).resolve().parents[1]
THESIS = ROOT / "problems" / "thesis"
INITIAL = {  # file -> the thesis's initial effort [N^2 m^2 s] (Tables 4.1, 4.2)
    "planar_2r_calibrated.toml": 978.649,
    "laikago_legs_calibrated.toml": 4477.644,
    "laikago_legs_calibrated_bounded.toml": 4477.644,
    "laikago_free_calibrated.toml": 4477.644,
}


def _load_script():
    spec = importlib.util.spec_from_file_location("script_calibrate_thesis", ROOT / "scripts" / "calibrate_thesis.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up by name
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize("name", [  # the free file's transcription (trunk curvature colouring) takes ~10 s
    "planar_2r_calibrated.toml", "laikago_legs_calibrated.toml",
    pytest.param("laikago_legs_calibrated_bounded.toml", marks=pytest.mark.slow),
    pytest.param("laikago_free_calibrated.toml", marks=pytest.mark.slow),
])
def test_calibrated_file_starts_feasible_within_two_percent_of_the_thesis(name):
    """A calibrated file loads, its initial motion is inside its band and its initial effort is within 2 %."""
    path = THESIS / name
    nlp = transcribe(load_problem(path), load_transcription_options(path))
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)  # no 'cannot be fitted inside the band'
        x0 = nlp.initial_guess()
    assert nlp.constraint_violation(x0) <= 1e-9
    assert abs(nlp.effort(x0) / INITIAL[name] - 1.0) <= 0.02


def test_set_key_replaces_or_inserts_one_line():
    """set_key replaces a key's line (comment included) or inserts it after an anchor key."""
    script = _load_script()
    block = "a = 1  # old\nb = 2\n"
    assert script.set_key(block, "a", "3") == "a = 3  # calibrated (see the header)\nb = 2\n"
    assert script.set_key(block, "c", "[1, 2]", after="a").splitlines()[1].startswith("c = [1, 2]")
    with pytest.raises(ValueError, match="not in the block"):
        script.set_key(block, "c", "1")


@pytest.mark.slow
def test_quick_calibration_reruns_identically(tmp_path):
    """--quick with the same seed writes byte-identical files and log twice."""
    script = _load_script()
    first = script.run(True, 3, tmp_path / "a")
    second = script.run(True, 3, tmp_path / "b")
    names = sorted(p.name for p in (tmp_path / "a").iterdir())
    assert names == sorted(p.name for p in (tmp_path / "b").iterdir())
    assert {"planar_2r_calibrated.toml", "laikago_legs_calibrated.toml", "laikago_free_calibrated.toml",
            "calibration_log.csv", "calibration_log.md"} <= set(names)
    for name in names:
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes(), name
    assert set(first) == set(second)
    for path in first.values():
        load_problem(path)


def test_free_calibrated_file_uses_the_exact_objective_curvature():
    """The script gives the free design Newton's Hessian of the effort, and the shipped calibrated file has it."""
    script = _load_script()
    text = script.exact_objective_curvature('[transcription]\nconstraint_curvature = "full"\n')
    assert text.splitlines()[-1] == 'objective_curvature = "exact"'
    with pytest.raises(ValueError, match="constraint_curvature"):
        script.exact_objective_curvature("[transcription]\n")
    options = load_transcription_options(THESIS / "laikago_free_calibrated.toml")
    assert (options.constraint_curvature, options.objective_curvature) == ("full", "exact")
    assert load_transcription_options(THESIS / "laikago_legs_calibrated.toml").objective_curvature == "gauss-newton"
