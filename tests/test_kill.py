"""Result folders survive SIGKILL at any moment: never a mismatched or half-written pair (codesign_nlp.results.store)."""

from __future__ import annotations

import json
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from small_problems import SMALL_2R, write_small_2r

from codesign_nlp.app.pipeline import load_and_transcribe, solve_transcribed
from codesign_nlp.exceptions import CodesignError
from codesign_nlp.results.store import load_result, result_record, solution_arrays, write_result

ROOT = Path(__file__).resolve().parents[1]
KILLS = 20


def _check_folder(folder: Path) -> str:
    """What a killed run left: 'absent', 'consistent' (loads, one run id) or 'refused' (a clean CodesignError).

    Fails on a temporary file inside the folder or a pair that loads although its run ids differ.
    """
    if not folder.exists():
        return "absent"
    leftovers = [p.name for p in folder.iterdir() if p.name not in ("result.json", "solution.npz")]
    assert not leftovers, leftovers
    try:
        loaded = load_result(folder)
    except CodesignError as error:
        assert "incomplete result folder" in str(error) or "result file not found" in str(error), error
        return "refused"
    assert str(loaded.arrays["run_id"]) == loaded.record["run_id"]
    return "consistent"


def _stale_staging(parent: Path) -> list[str]:
    return [p.name for p in parent.iterdir() if ".writing-" in p.name]


def test_sigkill_while_writing_never_leaves_a_mismatched_pair(tmp_path):
    """20 SIGKILLs at random moments of a loop of write_result calls leave a consistent, absent or refused folder."""
    transcribed = load_and_transcribe(write_small_2r(tmp_path), {"max_iterations": 2})
    outcome = solve_transcribed(transcribed, "ipopt")
    record = result_record(transcribed.problem, transcribed.nlp, outcome.result, outcome.x0, transcribed.settings)
    arrays = solution_arrays(transcribed.nlp, outcome.result.x, outcome.x0)
    folder = tmp_path / "out"
    rng = random.Random(15)
    seen = set()
    for _ in range(KILLS):
        pid = os.fork()
        if pid == 0:  # the writer: rewrite the folder until killed
            try:
                while True:
                    write_result(folder, record, arrays)
            finally:
                os._exit(0)
        time.sleep(rng.uniform(0.0, 0.05))
        os.kill(pid, signal.SIGKILL)
        os.waitpid(pid, 0)
        seen.add(_check_folder(folder))
    assert seen <= {"absent", "consistent", "refused"} and "consistent" in seen
    write_result(folder, record, arrays)  # the next write removes what killed writers left beside the folder
    assert _stale_staging(tmp_path) == [] and _check_folder(folder) == "consistent"


@pytest.mark.slow
def test_sigkill_of_codesign_solve_never_leaves_a_mismatched_pair(tmp_path):
    """20 SIGKILLs at random moments of `codesign solve` (start, solve, writing) leave folders that load or are refused."""
    problem = write_small_2r(tmp_path, SMALL_2R.replace("max_iterations = 200", "max_iterations = 30"))
    folder = tmp_path / "out"
    env = {**os.environ, "PYTHONPATH": str(ROOT), "OPENBLAS_NUM_THREADS": "1"}
    command = [sys.executable, "-m", "codesign_nlp.app.cli", "solve", str(problem), "--out", str(folder), "--no-plots"]
    start = time.perf_counter()
    subprocess.run(command, env=env, cwd=tmp_path, check=True, capture_output=True)
    duration = time.perf_counter() - start
    rng = random.Random(15)
    outcomes = []
    for k in range(KILLS):
        process = subprocess.Popen(command, env=env, cwd=tmp_path, stdout=subprocess.DEVNULL,
                                   stderr=subprocess.DEVNULL)
        # half the kills near the end of the run (where the result is written), half anywhere
        delay = rng.uniform(0.8, 1.05) * duration if k % 2 else rng.uniform(0.0, duration)
        try:
            process.wait(timeout=delay)
        except subprocess.TimeoutExpired:
            process.send_signal(signal.SIGKILL)
            process.wait()
        outcomes.append(_check_folder(folder))
    assert set(outcomes) <= {"absent", "consistent", "refused"}
    record = json.loads((folder / "result.json").read_text()) if (folder / "result.json").exists() else None
    if record is not None:
        with np.load(folder / "solution.npz") as arrays:
            assert str(arrays["run_id"]) == record["run_id"]
