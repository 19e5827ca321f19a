"""Result folders read back (codesign_nlp.results.store: LoadedResult, load_result)."""

from __future__ import annotations

import json
import os
import shutil

import numpy as np
import pytest

import codesign_nlp.results as results
from codesign_nlp.app.pipeline import solve_file
from codesign_nlp.exceptions import CodesignError
from codesign_nlp.io import write_json_atomic, write_npz_atomic
from codesign_nlp.export import export_result_design
from codesign_nlp.results.store import DESIGN_LABELS, check_output_folder, load_result, write_result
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


# ------------------------------------------------------- written as a unit
def _solved_folder(tmp_path, name="solved"):
    """A small 2-R result folder written by the pipeline (solve limited to 3 iterations)."""
    problem = write_small_2r(tmp_path)
    solve_file(problem, "ipopt", overrides={"max_iterations": 3}, out_dir=tmp_path / name)
    return problem, tmp_path / name


@pytest.fixture(scope="module")
def solved(tmp_path_factory):
    """A pipeline-written small 2-R result folder (read only)."""
    return _solved_folder(tmp_path_factory.mktemp("solved"))[1]


def test_both_files_carry_one_run_id_and_no_temporary_file_remains(solved):
    """write_result gives result.json and solution.npz the same run id and leaves no staging folder."""
    record = json.loads((solved / "result.json").read_text())
    with np.load(solved / "solution.npz") as arrays:
        assert str(arrays["run_id"]) == record["run_id"] and len(record["run_id"]) == 32
    assert sorted(p.name for p in solved.parent.iterdir()) == ["small_2r.toml", "solved"]
    assert sorted(p.name for p in solved.iterdir()) == ["result.json", "solution.npz"]


def test_rewriting_a_folder_replaces_the_pair(solved, tmp_path):
    """Writing into an existing folder replaces both files with a new run id, nothing left over."""
    folder = _copy(solved, tmp_path / "again")
    old = json.loads((folder / "result.json").read_text())["run_id"]
    record = json.loads((solved / "result.json").read_text())
    write_result(folder, record, dict(np.load(solved / "solution.npz")))
    new = json.loads((folder / "result.json").read_text())["run_id"]
    assert new != old and load_result(folder).record["run_id"] == new
    assert sorted(p.name for p in tmp_path.iterdir()) == ["again"]


def test_mismatched_or_incomplete_pair_is_refused(solved, tmp_path):
    """A result.json and a solution.npz of different runs, or an npz alone, are refused naming why."""
    record = json.loads((solved / "result.json").read_text())
    with pytest.raises(CodesignError, match="are from different solves"):
        load_result(_copy(solved, tmp_path / "mixed", record=dict(record, run_id="0" * 32)))
    arrays = dict(np.load(solved / "solution.npz"))
    del arrays["run_id"]
    with pytest.raises(CodesignError, match="are from different solves"):
        load_result(_copy(solved, tmp_path / "no_id", arrays=arrays))
    alone = _copy(solved, tmp_path / "alone")
    (alone / "result.json").unlink()
    with pytest.raises(CodesignError, match="incomplete result folder"):
        load_result(alone)


def test_stale_staging_folder_of_a_dead_writer_is_removed(result_dir, tmp_path):
    """A staging folder left by a killed process (pid gone) is removed by the next write beside it."""
    stale = tmp_path / ".out.writing-999999999-deadbeef"
    stale.mkdir()
    (stale / "solution.npz").write_bytes(b"partial")
    record = json.loads((result_dir / "result.json").read_text())
    write_result(tmp_path / "out", record, dict(np.load(result_dir / "solution.npz")))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]


def test_moved_folder_without_problem_file_loads(tmp_path):
    """A result folder moved elsewhere, its problem file deleted, is rebuilt from the embedded text."""
    problem, folder = _solved_folder(tmp_path)
    record = json.loads((folder / "result.json").read_text())
    assert record["problem"]["text"] == problem.read_text()
    assert record["solver_settings"]["max_iterations"] == 3 and record["solver_settings"]["print_level"] == 0
    moved = tmp_path / "elsewhere" / "moved"
    moved.parent.mkdir()
    shutil.move(folder, moved)
    problem.unlink()
    loaded = load_result(moved)
    assert loaded.problem.name == "small_2r" and loaded.warnings == () and loaded.sha256_matches
    export = export_result_design(moved, "urdf", "optimised", None)
    assert export.is_file()
    problem.write_text(problem_text := record["problem"]["text"].replace("0.4", "0.3"))
    assert "differs from the problem this result was solved for" in load_result(moved).warnings[0]
    assert problem_text != record["problem"]["text"]


def test_edited_embedded_text_is_refused(tmp_path):
    """An embedded problem text that does not match its sha256 is refused."""
    _, folder = _solved_folder(tmp_path)
    record = json.loads((folder / "result.json").read_text())
    record["problem"]["text"] = record["problem"]["text"].replace("0.4", "0.3")
    write_json_atomic(folder / "result.json", record)
    with pytest.raises(CodesignError, match="does not match its sha256"):
        load_result(folder)


def test_check_output_folder(tmp_path):
    """The output folder is created; an existing file or an unwritable folder is refused naming it."""
    assert check_output_folder(tmp_path / "a" / "b").is_dir()
    (tmp_path / "file").write_text("x")
    with pytest.raises(CodesignError, match="exists and is not a folder"):
        check_output_folder(tmp_path / "file")
    with pytest.raises(CodesignError, match="cannot create the output folder"):
        check_output_folder(tmp_path / "file" / "below")
    locked = tmp_path / "locked"
    locked.mkdir(mode=0o500)
    if os.access(locked, os.W_OK):  # running as root: permissions are not enforced
        pytest.skip("permissions are not enforced for this user (root)")
    with pytest.raises(CodesignError, match="not writable"):
        check_output_folder(locked / "out")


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
