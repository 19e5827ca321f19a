"""The ``codesign sweep`` command's three modes: run a sweep file, summarise a folder, local sensitivity.

Exit codes (:mod:`codesign_nlp.app.cli`): 0 when every point has a result
(a solver that did not converge is a row with its status), 2 when a point was
recorded as failed (its worker died too often, or it raised), or the
sensitivity check found that the neighbours left the optimum.
"""

from __future__ import annotations

import sys
from pathlib import Path

from codesign_nlp.app.console import Verbosity, format_value
from codesign_nlp.app.sweep.run import connect, run_sweep
from codesign_nlp.app.sweep.sensitivity import local_sensitivity
from codesign_nlp.app.sweep.spec import load_sweep
from codesign_nlp.app.sweep.table import format_summary, read_table

__all__ = ["EXIT_POINTS_FAILED", "sensitivity_command", "summary_command", "sweep_command"]

EXIT_POINTS_FAILED = 2


def sweep_command(sweep_file: Path, out: Path | None, *, scheduler: str | None, workers: int | None,
                  threads_per_worker: int, force: bool, verbosity: Verbosity = Verbosity.NORMAL) -> int:
    """Load and validate a sweep file, run it on Dask, print the summary; the exit code.

    Output levels: :attr:`Verbosity.QUIET` prints the table (with its
    status counts and multi-start lines) only; NORMAL also a header line,
    the progress line (stderr), the run's counts and the files written.
    VERBOSE prints what NORMAL prints: the points' solver logs follow the
    sweep file's ``solver.print_level`` (a ``set`` override, part of every
    point's hash) and appear in the workers' output, not here.
    """
    sweep = load_sweep(sweep_file)
    out = Path(out) if out is not None else Path("results") / "sweeps" / sweep.path.stem
    talk = verbosity >= Verbosity.NORMAL
    if talk:
        print(f"codesign sweep: {sweep.path} -> {out}: {len(sweep.points)} points of {sweep.problem_path.name} "
              f"with {sweep.solver}", flush=True)
    with connect(scheduler, n_workers=workers, threads_per_worker=threads_per_worker,
                 retries=sweep.retries) as client:
        run = run_sweep(sweep, out, client, force=force, progress=sys.stderr if talk else None)
    rows, metadata = read_table(out)
    print(format_summary(rows, metadata))
    if talk:
        print(f"solved {run.solved}, skipped {run.skipped} finished, failed {run.failed}; "
              f"wall time {format_value(run.wall_time_s, 's', 3)}")
        for path in run.files:
            print(f"wrote {path}")
    if run.failed:
        print(f"codesign: error: {run.failed} point(s) failed (see the message column)", file=sys.stderr)
        return EXIT_POINTS_FAILED
    return 0


def summary_command(folder: Path) -> int:
    """Print the table of a sweep folder."""
    print(format_summary(*read_table(folder)))
    return 0


def sensitivity_command(problem: Path, key: str, step: float | None, solver: str, out: Path | None) -> int:
    """Central-difference sensitivity of the optimum of a problem file to one key; print it."""
    result = local_sensitivity(problem, key, step, solver=solver, out=out)
    print(f"codesign sweep --sensitivity {key}: p = {result.value:g}, h = {result.step:g}")
    print(f"  effort* = {result.effort:.8g}   d effort*/dp = {result.d_effort:.6g}")
    for name, value in result.design.items():
        print(f"  {name} = {value:.8g}   d {name}/dp = {result.d_design[name]:.6g}")
    for label, neighbour in result.neighbours.items():
        print(f"  p {'-' if label == 'minus' else '+'} h: {neighbour['status']}, {neighbour['iterations']} iterations "
              f"(warm start), effort {neighbour['effort']}")
    if out is not None:
        print(f"wrote {Path(out) / 'sensitivity.json'}")
    if not result.same_optimum:
        for reason in result.reasons:
            print(f"codesign: error: {reason}", file=sys.stderr)
        return EXIT_POINTS_FAILED
    print("  both neighbours converged to the same local optimum")
    return 0
