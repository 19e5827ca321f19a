"""Tests of the lookup of shipped problem files (codesign_nlp.app.shipped)."""

import pytest

from codesign_nlp.app.shipped import DEMO_PROBLEM, resolve_problem_path, shipped_problem_dirs
from codesign_nlp.exceptions import ProblemFileError


def test_shipped_folder_holds_the_demo_problem():
    """The first shipped folder holds the demo problem file."""
    assert (shipped_problem_dirs()[0] / DEMO_PROBLEM).is_file()


def test_existing_path_is_returned_as_given(tmp_path):
    """A path that exists is not replaced by a shipped file of the same name."""
    own = tmp_path / DEMO_PROBLEM
    own.write_text("name = 'mine'\n")
    assert resolve_problem_path(own) == own


def test_bare_name_resolves_to_the_shipped_file(tmp_path, monkeypatch):
    """A name that does not exist relative to the working folder resolves to the shipped file."""
    monkeypatch.chdir(tmp_path)
    assert resolve_problem_path(f"problems/{DEMO_PROBLEM}") == shipped_problem_dirs()[0] / DEMO_PROBLEM


def test_unknown_name_names_the_file_and_the_folders():
    """A file found nowhere raises ProblemFileError naming it."""
    with pytest.raises(ProblemFileError, match="no_such_problem.toml"):
        resolve_problem_path("no_such_problem.toml")
