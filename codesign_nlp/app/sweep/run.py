"""Running a sweep on Dask: a local cluster of worker processes, or any scheduler.

:func:`connect` gives a :class:`distributed.Client`: without an address, of a
:class:`distributed.LocalCluster` of ``n_workers`` worker processes
(``threads_per_worker`` threads each, BLAS limited to one thread by the
workers' environment) whose scheduler lets a point survive ``retries`` worker
deaths (``distributed.scheduler.allowed-failures``); with an address
(``tcp://host:8786``), of that scheduler (its own ``allowed-failures``
applies), failing within ``timeout_s`` when it cannot be reached.

:func:`run_sweep` submits every point that has no finished folder (all of
them with ``force``), shows a progress line, records the points whose worker
died too often (Dask's ``KilledWorker``) or that raised as failed rows, and
writes the table (``sweep.parquet``, ``sweep.csv``) and ``sweep.png``.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import sys
import time
import uuid
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterator, TextIO

import dask
import distributed

from codesign_nlp.app.sweep.figures import plot_sweep
from codesign_nlp.app.sweep.points import TEMPORARY_PREFIX, PointTask, point_folder, read_point, solve_point
from codesign_nlp.app.sweep.spec import Sweep
from codesign_nlp.app.sweep.table import sweep_rows, write_table
from codesign_nlp.exceptions import SweepError

__all__ = [
    "CONNECT_TIMEOUT_S",
    "ProgressLine",
    "SweepRun",
    "connect",
    "run_sweep",
]

CONNECT_TIMEOUT_S = 5.0
_ONE_THREAD = {name: "1" for name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")}
_POLL_S = 1.0


@contextlib.contextmanager
def connect(
    scheduler: str | None = None,
    *,
    n_workers: int | None = None,
    threads_per_worker: int = 1,
    retries: int = 2,
    timeout_s: float = CONNECT_TIMEOUT_S,
) -> Iterator[distributed.Client]:
    """A Dask client of a new local cluster, or of the scheduler at an address.

    Args:
        scheduler: Scheduler address (None: a LocalCluster).
        n_workers: Worker processes of the local cluster (default: the cores).
        threads_per_worker: Threads per worker process.
        retries: Worker deaths a point may survive (local cluster).
        timeout_s: Connection timeout [s].

    Raises:
        SweepError: an unreachable or malformed scheduler address.
    """
    if scheduler is not None:
        try:
            client = distributed.Client(scheduler, timeout=timeout_s)
        except (OSError, TimeoutError, ValueError) as error:
            raise SweepError(f"cannot reach the Dask scheduler at {scheduler!r} within {timeout_s:g} s: "
                             f"{error}") from None
        with client:
            yield client
        return
    with dask.config.set({"distributed.scheduler.allowed-failures": retries}):
        cluster = distributed.LocalCluster(
            n_workers=n_workers or os.cpu_count() or 1, threads_per_worker=threads_per_worker, processes=True,
            dashboard_address=":0", env=dict(_ONE_THREAD),
        )
    with cluster, distributed.Client(cluster) as client:
        yield client


class ProgressLine:
    """Points done / failed / running and the estimated time left, on one line.

    Rewritten in place (carriage return) on a terminal; printed when it
    changes otherwise.
    """

    def __init__(self, total: int, skipped: int, stream: TextIO | None):
        self.total, self.skipped, self.stream = total, skipped, stream
        self.start = time.perf_counter()
        self._last = ""

    def update(self, done: int, failed: int, running: int) -> None:
        if self.stream is None:
            return
        finished = done + failed
        remaining = self.total - self.skipped - finished
        elapsed = time.perf_counter() - self.start
        eta = "--" if finished == 0 else f"{elapsed / finished * remaining:.0f} s"
        line = (f"sweep: {self.skipped + done}/{self.total} done ({self.skipped} already), {failed} failed, "
                f"{running} running, {elapsed:.0f} s elapsed, ETA {eta}")
        tty = self.stream.isatty()
        if tty:
            self.stream.write("\r" + line.ljust(len(self._last)))
            self.stream.flush()
        elif line.split(", ")[:3] != self._last.split(", ")[:3]:
            print(line, file=self.stream, flush=True)
        self._last = line

    def close(self) -> None:
        if self.stream is not None and self.stream.isatty():
            self.stream.write("\n")
            self.stream.flush()


@dataclass
class SweepRun:
    """What one run of a sweep did.

    Attributes:
        rows: The table, one row per point.
        solved: Points solved by this run.
        skipped: Points already finished (not solved, not rewritten).
        failed: Points recorded as failed (worker deaths, exceptions).
        wall_time_s: Wall time of the run [s].
        dashboard: The Dask dashboard link, if any.
        files: Files written (table, figure).
    """

    rows: list[dict[str, Any]]
    solved: int
    skipped: int
    failed: int
    wall_time_s: float
    dashboard: str | None = None
    files: list[Path] = field(default_factory=list)


def _running(client: distributed.Client, keys: set[str]) -> int:
    try:
        return sum(1 for tasks in client.processing().values() for key in tasks if key in keys)
    except (OSError, TimeoutError):  # pragma: no cover - scheduler hiccup: the count is cosmetic
        return 0


def run_sweep(
    sweep: Sweep,
    out: str | Path,
    client: distributed.Client,
    *,
    force: bool = False,
    progress: TextIO | None = sys.stderr,
    plot: bool = True,
) -> SweepRun:
    """Solve the unfinished points of a sweep on a Dask client; write the table and figure.

    Args:
        sweep: From :func:`~codesign_nlp.app.sweep.spec.load_sweep`.
        out: The sweep folder DIR (points under ``DIR/points/<hash>``).
        client: Dask client (:func:`connect`).
        force: Solve every point again (replacing its folder).
        progress: Stream of the progress line (None: silent).
        plot: Write ``sweep.png``.

    Returns:
        The :class:`SweepRun`.
    """
    start = time.perf_counter()
    out = Path(out)
    (out / "points").mkdir(parents=True, exist_ok=True)
    todo = [p for p in sweep.points if force or read_point(point_folder(out, p.hash)) is None]
    dashboard = getattr(client, "dashboard_link", None)
    if progress is not None and dashboard:
        print(f"sweep: Dask dashboard {dashboard}", file=progress, flush=True)
    line = ProgressLine(len(sweep.points), len(sweep.points) - len(todo), progress)
    run_id = uuid.uuid4().hex[:8]
    futures = {}
    for point in todo:
        task = PointTask(point.hash, point.index, point.values, point.start, sweep.problem_text, point.overrides,
                         sweep.solver, str(out.resolve()), force)
        future = client.submit(solve_point, task, key=f"sweep-point-{point.index}-{point.hash}-{run_id}",
                               retries=sweep.retries, pure=False)
        futures[future] = point
    failures: dict[str, dict[str, Any]] = {}
    solved = 0
    pending = set(futures)
    line.update(0, 0, _running(client, {f.key for f in pending}))
    while pending:
        try:
            finished, pending = distributed.wait(pending, timeout=_POLL_S, return_when="FIRST_COMPLETED")
        except TimeoutError:
            finished = set()
        for future in finished:
            point = futures[future]
            if future.status == "finished":
                solved += bool(future.result().get("solved"))
            else:
                error = future.exception()
                status = "worker_failed" if isinstance(error, distributed.KilledWorker) else "failed"
                failures[point.hash] = {"status": status, "message": f"{type(error).__name__}: {error}"}
        line.update(len(futures) - len(pending) - len(failures), len(failures),
                    _running(client, {f.key for f in pending}))
    line.close()
    for orphan in (out / "points").glob(f"{TEMPORARY_PREFIX}*"):  # attempts whose worker died
        shutil.rmtree(orphan, ignore_errors=True)
    rows = sweep_rows(sweep, out, failures)
    files = write_table(rows, out, sweep)
    if plot:
        files.append(plot_sweep(rows, sweep, out / "sweep.png"))
    return SweepRun(rows, solved, len(sweep.points) - len(todo), len(failures),
                    time.perf_counter() - start, dashboard, files)
