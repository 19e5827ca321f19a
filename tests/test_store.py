"""Result folders read back (codesign_nlp.results.store: LoadedResult, load_result)."""

from __future__ import annotations

import json

import numpy as np
import pytest

import codesign_nlp.results as results
from codesign_nlp.app.pipeline import solve_file
from codesign_nlp.exceptions import CodesignError
from codesign_nlp.io import write_json_atomic, write_npz_atomic
from codesign_nlp.results.store import DESIGN_LABELS, load_result
from result_folders import translation, write_two_r_result
from small_problems import write_small_2r


@pytest.fixture(scope="module")
def result_dir(tmp_path_factory):
    """A synthetic 2-R solve folder (optimised: links 1.3 m and 1.6 m)."""
    return write_two_r_result(tmp_path_factory.mktemp("result"))


def _copy(result_dir, folder, arrays=None, record=None):
    """A copy of the result folder with some arrays or result.json keys replaced."""
    folder.mkdir(exist_ok=True)
    write_npz_atomic(folder / "solution.npz", **(arrays or dict(np.load(result_dir / "solution.npz"))))
    write_json_atomic(folder / "result.json", record or json.loads((result_dir / "result.json").read_text()))
    return folder


def test_package_reexports_the_store():
    """codesign_nlp.results re-exports the store's public names, sorted."""
    assert results.__all__ == sorted(results.__all__)
    assert results.load_result is load_result and results.DESIGN_LABELS is DESIGN_LABELS


def test_load_result_rebuilds_both_designs(result_dir):
    """Both designs are the problem's design with the saved placements; arrays are named per design."""
    loaded = load_result(result_dir)
    assert set(loaded.designs) == set(DESIGN_LABELS) == {"initial", "optimised"}
    np.testing.assert_array_equal(loaded.designs["optimised"]["joint2"].placement, translation([0.0, 1.3, 0.0]))
    np.testing.assert_array_equal(loaded.designs["initial"]["joint2"].placement, translation([0.0, 1.5, 0.0]))
    assert loaded.design_key("circle", "initial", "tau") == "circle/initial_tau"
    assert loaded.design_key("circle", "optimised", "tau") == "circle/tau"
    np.testing.assert_array_equal(loaded.design_array("circle", "initial", "q"), loaded.arrays["circle/initial_q"])
    assert loaded.reported_effort("initial") == 1.0 and loaded.reported_effort("optimised") == 1.0
    assert loaded.recorded_leg_lengths("optimised") is None
    assert loaded.sha256_matches and loaded.warnings == ()
    assert loaded.result_file == result_dir / "result.json" and loaded.solution_file == result_dir / "solution.npz"


def test_missing_files_and_arrays_raise(result_dir, tmp_path):
    """A missing folder, file or array raises CodesignError naming it."""
    with pytest.raises(CodesignError, match="result folder not found"):
        load_result(tmp_path / "nowhere")
    (tmp_path / "empty").mkdir()
    with pytest.raises(CodesignError, match="result.json"):
        load_result(tmp_path / "empty")
    with pytest.raises(CodesignError, match="missing array 'circle/jerk'"):
        load_result(result_dir).array("circle/jerk")
    arrays = dict(np.load(result_dir / "solution.npz"))
    del arrays["frames"]
    with pytest.raises(CodesignError, match="missing array 'frames'"):
        load_result(_copy(result_dir, tmp_path / "no_frames", arrays=arrays))
    (tmp_path / "bad_npz").mkdir()
    (tmp_path / "bad_npz" / "solution.npz").write_text("not a zip")
    (tmp_path / "bad_npz" / "result.json").write_text((result_dir / "result.json").read_text())
    with pytest.raises(CodesignError, match="not a valid .npz"):
        load_result(tmp_path / "bad_npz")


def test_problem_path_and_changed_problem(result_dir, tmp_path):
    """A missing problem file raises; a changed one (other sha256) loads with a warning."""
    record = json.loads((result_dir / "result.json").read_text())
    with pytest.raises(CodesignError, match="does not exist"):
        load_result(_copy(result_dir, tmp_path / "gone", record=dict(record, problem={"path": "gone.toml"})))
    changed = dict(record, problem=dict(record["problem"], sha256="0" * 64))
    loaded = load_result(_copy(result_dir, tmp_path / "changed", record=changed))
    assert not loaded.sha256_matches and "changed since the solve" in loaded.warnings[0]


def test_placements_that_do_not_fit_raise(result_dir, tmp_path):
    """Saved frames of the wrong shape or other frame names are refused."""
    arrays = dict(np.load(result_dir / "solution.npz"))
    arrays["frames"] = arrays["frames"][:2]
    with pytest.raises(CodesignError, match="frames must have shape"):
        load_result(_copy(result_dir, tmp_path / "short_frames", arrays=arrays))
    arrays = dict(np.load(result_dir / "solution.npz"))
    arrays["frame_names"] = np.array(["base", "a", "b", "c"])
    with pytest.raises(CodesignError, match="differ from the problem's frames"):
        load_result(_copy(result_dir, tmp_path / "other_names", arrays=arrays))


def test_result_record_reports_every_quadrature_and_the_dense_tracking(tmp_path):
    """result.json has effort_samples (= effort_final on the sample rule), effort_gauss, effort_dense and the dense
    tracking error, equal to the NLP's own figures."""
    outcome = solve_file(write_small_2r(tmp_path), "ipopt", overrides={"print_level": 0})
    record, nlp, x = outcome.record, outcome.nlp, outcome.result.x
    assert record["effort_quadrature"] == "samples"
    assert record["effort_samples"] == pytest.approx(record["effort_final"], rel=1e-12)
    assert record["effort_gauss"] == pytest.approx(nlp.effort_by_rule(x, "gauss"), rel=1e-12)
    assert record["effort_dense"] == pytest.approx(record["effort_gauss"], rel=1e-3)
    assert record["tracking_max_dense_m"] == pytest.approx(nlp.tracking_max_dense(x)[0], rel=1e-12)
    assert record["regularization_final"] == 0.0 and record["orientation_max_dense_rad"] is None
