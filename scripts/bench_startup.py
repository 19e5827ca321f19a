"""Where the wall time of one ``codesign solve`` goes: whole command and phases, code trees interleaved.

Every run is a fresh process, ``python -m codesign_nlp.app.cli solve FILE -q
--no-plots --out TMP`` from the temporary folder with ``OPENBLAS_NUM_THREADS=1``
and ``PYTHONPATH`` set to one code tree (``label=path``; several trees are run
in turn, ``--runs`` rounds, so that a change of load hits them alike). The
child is this script itself (``--child``): it times, with ``time.perf_counter``,

* ``imports``: importing the solve command's module (the garbage collector
  paused, as :func:`codesign_nlp.app.cli.run` does),
* ``setup``: loading the file, the transcription and the initial guess,
* ``solve``: building and running the solver
  (:func:`codesign_nlp.app.pipeline.solve_transcribed`); of it ``kernels``,
  loading the compiled kernels (:func:`codesign_nlp.native.library`: the
  cached C library, or its build on a machine's first run; in a tree from
  before the C kernels, numba's first calls: its one-time initialisation and
  the loading of every cached kernel), and ``ipopt``, Ipopt's own timer
  (``wall_time_s``, the iterations; it holds the first calls of the kernels
  used only inside),
* ``write``: the result record and files,
* ``other``: the rest of the command (parsing, the summary),

and the parent adds ``startup`` (process start to the child's first line:
interpreter, ``site``, a pyenv shim) and ``exit`` (the child's last line to
the process's end), so that the phases add up to ``total``, the wall time the
parent measured. Rows are the minimum and the median over the runs (seconds).
``uptime`` is printed before and after: say quiet or loaded when quoting.

With ``--bytecode`` the children may read and write ``__pycache__`` (default:
``PYTHONDONTWRITEBYTECODE`` is left as the environment sets it).

Usage::

    python scripts/bench_startup.py before=/path/to/old/tree after=. --runs 5
    python scripts/bench_startup.py after=. --runs 5 --bytecode
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Sequence

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_PROBLEM = ROOT / "problems" / "planar_2r_three_tasks.toml"
PHASES = ("startup", "imports", "setup", "solve", "kernels", "ipopt", "write", "other", "exit", "total")
"""The rows of the table, in the order of a run (``total`` is their sum, ``kernels`` and ``ipopt`` parts of
``solve``)."""
PARTS = ("kernels", "ipopt")


def _timed(timings: dict, label: str, function):
    """function, adding its wall time to ``timings[label]`` on every call."""
    def timed(*args, **kwargs):
        start = time.perf_counter()
        try:
            return function(*args, **kwargs)
        finally:
            timings[label] = timings.get(label, 0.0) + time.perf_counter() - start
    return timed


def _time_kernel_loading(timings: dict) -> None:
    """Add the loading of the compiled kernels to ``timings["kernels"]``: ``codesign_nlp.native.library``, or in
    a tree from before it, numba's dispatch of a first call (compilation or loading from its cache)."""
    try:
        import codesign_nlp.native as native
    except ImportError:  # a tree with numba kernels
        import numba.core.dispatcher

        dispatcher = numba.core.dispatcher._DispatcherBase
        dispatcher._compile_for_args = _timed(timings, "kernels", dispatcher._compile_for_args)
        return
    native.library = _timed(timings, "kernels", native.library)


def child(argv: Sequence[str]) -> int:
    """One instrumented ``solve`` (arguments as the command's); prints its phases as JSON on stderr's last line."""
    started_at = time.time()
    start = time.perf_counter()
    # the imports are what is timed here: they happen in the child, after its clock started
    import gc

    gc.disable()
    import codesign_nlp.app.commands.solve as command

    gc.freeze()
    gc.enable()
    imported = time.perf_counter()
    import codesign_nlp.solvers.ipopt as ipopt

    timings: dict[str, float] = {}
    _time_kernel_loading(timings)
    outcomes = []
    command.load_and_transcribe = _timed(timings, "setup", command.load_and_transcribe)
    command.write_outcome = _timed(timings, "write", command.write_outcome)
    solve_transcribed = command.solve_transcribed

    def solve_and_keep(*args, **kwargs):
        outcomes.append(solve_transcribed(*args, **kwargs))
        return outcomes[-1]

    command.solve_transcribed = _timed(timings, "solve", solve_and_keep)
    parser = argparse.ArgumentParser()
    command.add_arguments(parser)
    args = parser.parse_args(list(argv))
    code = command.run(args)
    finished = time.perf_counter()
    result = outcomes[-1].result
    phases = {
        "imports": imported - start,
        "setup": timings.get("setup", 0.0),
        "solve": timings.get("solve", 0.0),
        "write": timings.get("write", 0.0),
    }
    phases["other"] = (finished - start) - sum(phases.values())
    phases.update(kernels=timings.get("kernels", 0.0), ipopt=result.wall_time_s)
    record = {**phases, "started_at": started_at, "ended_at": time.time(), "code": code,
              "iterations": result.iterations, "effort": result.effort_final, "ipopt_module": ipopt.__file__}
    print(json.dumps(record), file=sys.stderr)
    gc.freeze()
    return code


def run_once(tree: Path, problem: Path, out: Path, bytecode: bool) -> dict:
    """One child process on one code tree: its phases with ``startup``, ``exit`` and ``total`` [s]."""
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", PYTHONPATH=str(tree))
    if bytecode:
        env.pop("PYTHONDONTWRITEBYTECODE", None)
    command = [sys.executable, str(Path(__file__).resolve()), "--child", str(problem), "-q", "--no-plots",
               "--out", str(out)]
    start = time.time()
    done = subprocess.run(command, env=env, cwd=tempfile.gettempdir(), capture_output=True, text=True)
    end = time.time()
    if done.returncode != 0:
        raise RuntimeError(f"{tree}: the solve exited {done.returncode}:\n{done.stderr[-2000:]}")
    record = json.loads(done.stderr.strip().splitlines()[-1])
    record["startup"] = record.pop("started_at") - start
    record["exit"] = end - record.pop("ended_at")
    record["total"] = end - start
    return record


def table(runs: dict[str, list[dict]]) -> str:
    """Markdown table: a row per phase, a column per tree with ``min / median`` [s]."""
    lines = ["| phase | " + " | ".join(f"{label} (min / median s)" for label in runs) + " |",
             "| --- |" + " --- |" * len(runs)]
    for phase in PHASES:
        cells = [f"{min(r[phase] for r in rs):.3f} / {statistics.median(r[phase] for r in rs):.3f}"
                 for rs in runs.values()]
        name = f"(of solve) {phase}" if phase in PARTS else phase
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def code_trees(parser: argparse.ArgumentParser, entries: Sequence[str]) -> dict[str, Path]:
    """``LABEL=PATH`` arguments as label -> resolved code tree (parser.error for an entry without ``=PATH``)."""
    trees = {}
    for entry in entries:
        label, _, path = entry.partition("=")
        if not path:
            parser.error(f"{entry!r}: expected LABEL=PATH")
        trees[label] = Path(path).resolve()
    return trees


def main(argv: Sequence[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv[:1] == ["--child"]:
        return child(argv[1:])
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("trees", nargs="+", metavar="LABEL=PATH", help="code trees to time (PYTHONPATH)")
    parser.add_argument("--problem", type=Path, default=DEFAULT_PROBLEM)
    parser.add_argument("--runs", type=int, default=5)
    parser.add_argument("--bytecode", action="store_true", help="let the children read and write __pycache__")
    args = parser.parse_args(argv)
    trees = code_trees(parser, args.trees)
    print(subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip())
    runs: dict[str, list[dict]] = {label: [] for label in trees}
    with tempfile.TemporaryDirectory() as folder:
        for _ in range(args.runs):
            for label, tree in trees.items():
                runs[label].append(run_once(tree, args.problem.resolve(), Path(folder) / label, args.bytecode))
    print(subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip())
    for label, rs in runs.items():
        walls = ", ".join(f"{r['total']:.2f}" for r in rs)
        print(f"{label}: {rs[0]['iterations']} iterations, effort {rs[0]['effort']:.6f}, total wall {walls} s")
    print(table(runs))
    return 0


if __name__ == "__main__":
    sys.exit(main())
