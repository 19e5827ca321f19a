"""One sweep point solved in a worker and written atomically to ``DIR/points/<hash>/``.

A worker receives a :class:`PointTask`: the base problem's TOML text, the
point's overrides and the solver name (plain data, pickled by Dask), rebuilds
the problem, its NLP and its solver itself (no CasADi or Pinocchio object
crosses a process boundary) and solves it with
:func:`codesign_nlp.app.pipeline.solve_file` under one BLAS thread
(threadpoolctl).

The point's problem text is written to ``DIR/problems/<hash>.toml`` (the
``problem.path`` of its ``result.json``); its results go into a temporary
folder ``DIR/points/.tmp-<hash>-<random>`` that is renamed to
``DIR/points/<hash>`` when complete, so a point folder is either complete or
absent. A folder that already exists is never rewritten (unless forced): a
point retried after its first attempt finished is solved once.

``point.json`` of a folder: hash, index, axis values, start, overrides,
solver, status (the solver's, or ``"error"`` when the problem could not be
solved at all, e.g. an unreachable task), success, message, worker,
point_time_s (load + transcription + solve) [s].
"""

from __future__ import annotations

import json
import os
import shutil
import socket
import time
import uuid
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import distributed
from threadpoolctl import threadpool_limits

from codesign_nlp.app.pipeline import solve_file
from codesign_nlp.app.sweep.spec import point_text
from codesign_nlp.exceptions import CodesignError, SolveInterrupted
from codesign_nlp.io import write_json_atomic, write_text_atomic

__all__ = [
    "POINT_FILE",
    "PointTask",
    "TEMPORARY_PREFIX",
    "point_folder",
    "read_point",
    "solve_point",
]

POINT_FILE = "point.json"
TEMPORARY_PREFIX = ".tmp-"


@dataclass(frozen=True)
class PointTask:
    """What a worker needs to solve one point (plain data).

    Attributes:
        hash: The point's content hash.
        index: Its index in the sweep.
        values: (axis key, value) pairs.
        start: Multi-start index or None.
        problem_text: The base problem file's text.
        overrides: (key path, value) pairs written into it.
        solver: Registered solver name.
        out: The sweep folder DIR.
        force: Replace an existing point folder.
        blas_threads: BLAS threads of the solve.
    """

    hash: str
    index: int
    values: tuple
    start: int | None
    problem_text: str
    overrides: tuple
    solver: str
    out: str
    force: bool = False
    blas_threads: int = 1


def point_folder(out: str | Path, digest: str) -> Path:
    """``DIR/points/<hash>``."""
    return Path(out) / "points" / digest


def read_point(folder: str | Path) -> dict[str, Any] | None:
    """``point.json`` of a finished point folder, or None when the point is not finished."""
    path = Path(folder) / POINT_FILE
    if not path.is_file():
        return None
    return json.loads(path.read_text())


def _worker_name() -> str:
    try:
        return distributed.get_worker().address
    except ValueError:  # not inside a Dask worker (e.g. a direct call)
        return f"{socket.gethostname()}:{os.getpid()}"


def _install(temporary: Path, final: Path, force: bool) -> bool:
    """Rename the complete temporary folder to its final name; False if another attempt got there first."""
    if final.exists() and force:
        trash = final.with_name(f"{TEMPORARY_PREFIX}old-{final.name}-{uuid.uuid4().hex[:8]}")
        os.rename(final, trash)
        shutil.rmtree(trash, ignore_errors=True)
    try:
        os.rename(temporary, final)
    except OSError:
        if not final.is_dir():
            raise
        shutil.rmtree(temporary, ignore_errors=True)
        return False
    return True


def solve_point(task: PointTask) -> dict[str, Any]:
    """Solve one point and install its folder (skipped when already finished and not forced).

    Returns:
        The point record (``point.json``), with ``"solved": False`` when the
        folder already existed and nothing was solved.

    Raises:
        Exception: anything but a :class:`~codesign_nlp.exceptions.CodesignError`
            (those are a point with status ``"error"``); Dask then retries the task.
    """
    out = Path(task.out)
    final = point_folder(out, task.hash)
    existing = read_point(final)
    if existing is not None and not task.force:
        return {**existing, "solved": False}
    start = time.perf_counter()
    text = point_text(task.problem_text, task.overrides)
    problems = out / "problems"
    problems.mkdir(parents=True, exist_ok=True)
    problem_path = write_text_atomic(problems / f"{task.hash}.toml", text)
    temporary = final.with_name(f"{TEMPORARY_PREFIX}{task.hash}-{uuid.uuid4().hex[:8]}")
    temporary.mkdir(parents=True)
    record: dict[str, Any] = {
        "hash": task.hash, "index": task.index, "values": [list(v) for v in task.values], "start": task.start,
        "overrides": [list(o) for o in task.overrides], "solver": task.solver, "worker": _worker_name(),
    }
    try:
        with threadpool_limits(limits=task.blas_threads):
            outcome = solve_file(problem_path, task.solver, out_dir=temporary)
        record.update(status=outcome.result.status, success=bool(outcome.result.success), message="")
    except SolveInterrupted:  # Ctrl-C stops the point, it is not a failed point
        shutil.rmtree(temporary, ignore_errors=True)
        raise
    except CodesignError as error:
        record.update(status="error", success=False, message=f"{type(error).__name__}: {error}")
    except BaseException:
        shutil.rmtree(temporary, ignore_errors=True)
        raise
    record["point_time_s"] = time.perf_counter() - start
    (temporary / "problem.toml").write_text(text)
    write_json_atomic(temporary / POINT_FILE, record)
    installed = _install(temporary, final, task.force)
    return {**(record if installed else read_point(final)), "solved": installed}
