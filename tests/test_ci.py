"""Tests of the CI script .ci/run: it stops at the first failing step (no real install or test run).

The script runs under ``bash`` with a PATH holding only fake commands
(``pip``, ``python``, ``codesign``: they log their arguments and exit with a
chosen code) and the two utilities it needs (``dirname``, ``mktemp``); any
other command (the system set-up: ``ldconfig``, ``apt-get``, ...) is logged as
unknown and succeeds (``command_not_found_handle`` through ``BASH_ENV``), so
nothing real is installed or run; the checks read the project's own steps.
"""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
CI_SCRIPT = ROOT / ".ci" / "run"
README_TEST_COMMAND = 'pip install -e ".[test]" && python -m pytest -q'
FAKES = ("pip", "python", "codesign")
UTILITIES = ("dirname", "mktemp")


def _run_ci(tmp_path: Path, exit_codes: dict[str, int]) -> tuple[int, list[str]]:
    """(exit status of .ci/run, the logged calls) with fake commands exiting as given (default 0)."""
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    log = tmp_path / "calls.log"
    log.touch()
    for name in FAKES:
        fake = bin_dir / name
        fake.write_text(f'#!/bin/sh\necho "{name} $*" >> "{log}"\nexit {exit_codes.get(name, 0)}\n')
        fake.chmod(0o755)
    for name in UTILITIES:
        (bin_dir / name).symlink_to(shutil.which(name))
    handler = tmp_path / "bash_env"
    handler.write_text(f'command_not_found_handle() {{ echo "unknown $*" >> "{log}"; return 0; }}\n')
    env = {"PATH": str(bin_dir), "BASH_ENV": str(handler), "HOME": str(tmp_path), "TMPDIR": str(tmp_path)}
    done = subprocess.run([shutil.which("bash"), str(CI_SCRIPT)], env=env, capture_output=True, text=True, timeout=60)
    calls = log.read_text().splitlines()
    return done.returncode, [call for call in calls if not call.startswith("unknown ")]  # system set-up commands


@pytest.mark.skipif(shutil.which("bash") is None, reason="bash is needed to run .ci/run")
def test_ci_stops_when_the_install_fails(tmp_path):
    """A failing `pip install` makes .ci/run exit non-zero before anything else runs."""
    status, calls = _run_ci(tmp_path, {"pip": 1})
    assert status != 0
    assert calls == ["pip install -e .[test]"]


@pytest.mark.skipif(shutil.which("bash") is None, reason="bash is needed to run .ci/run")
def test_ci_stops_when_the_default_tests_fail(tmp_path):
    """A failing default test run makes .ci/run exit non-zero; the slow tests and scripts do not run."""
    status, calls = _run_ci(tmp_path, {"python": 1})
    assert status != 0
    assert calls == ["pip install -e .[test]", "python -m pytest -q"]


@pytest.mark.skipif(shutil.which("bash") is None, reason="bash is needed to run .ci/run")
def test_ci_runs_every_step_when_they_succeed(tmp_path):
    """With every step succeeding, .ci/run exits 0 after the install, the default and the slow tests."""
    status, calls = _run_ci(tmp_path, {})
    assert status == 0
    assert calls[:3] == ["pip install -e .[test]", "python -m pytest -q", "python -m pytest -q -m slow"]
    assert "python scripts/bench_derivatives.py --quick" in calls


def test_ci_runs_the_readme_test_command_as_written():
    """The install-and-test line of .ci/run is README's command, character for character."""
    assert README_TEST_COMMAND in (ROOT / "README.md").read_text()
    lines = [line for line in CI_SCRIPT.read_text().splitlines() if README_TEST_COMMAND in line]
    assert lines == [f"( {README_TEST_COMMAND} )"]
