"""What a refinement costs against its first level: ``codesign solve FILE --refine``, code trees interleaved.

Every run is a fresh process, ``python -m codesign_nlp.app.cli solve FILE
--refine -q --no-plots --out TMP`` from the temporary folder with
``OPENBLAS_NUM_THREADS=1`` and ``PYTHONPATH`` set to one code tree
(``label=path``; the trees are run in turn, ``--runs`` rounds, so that a change
of load hits them alike). Each run's ``result.json`` gives, per level, the
iterations, the set-up (refined problem, transcription, warm start) and the
solve call (building the solver and running it), and the ratio of all levels'
wall time to the first level's (``wall_time_ratio``).

The first level of a process also pays its one-time costs (numba's start-up at
the first kernel call, first calls of everything). Every round therefore also
runs, per tree, a process that loads the file and solves its own level
``--repeats`` times: the fastest repeat after the first, plus the
transcription, is the first level without them ("steady", the median over the
rounds), and ``(steady + finer) / steady`` the ratio against it (finer = the
median of the runs' finer levels).

Rows: per level ``iterations`` and ``set-up + solve`` (median s), then the
finer levels in all, the first level, the ratio (min / median / max over the
runs) and the steady ratio. ``uptime`` is printed before and after: say quiet
or loaded when quoting.

Usage::

    python scripts/bench_refinement.py before=/path/to/old/tree after=. --runs 7
    python scripts/bench_refinement.py here=. --problem problems/laikago_quasistatic_legs.toml --runs 1
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Sequence

from bench_startup import code_trees

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_PROBLEM = ROOT / "problems" / "planar_2r_three_tasks.toml"


def _environment(tree: Path) -> dict:
    return dict(os.environ, OPENBLAS_NUM_THREADS="1", PYTHONPATH=str(tree))


def refine_once(tree: Path, problem: Path, out: Path, max_levels: int | None) -> dict:
    """One ``solve --refine`` process on one code tree: its ``discretisation`` record."""
    command = [sys.executable, "-m", "codesign_nlp.app.cli", "solve", str(problem), "--refine", "-q", "--no-plots",
               "--out", str(out)]
    if max_levels is not None:
        command += ["--max-levels", str(max_levels)]
    done = subprocess.run(command, env=_environment(tree), cwd=tempfile.gettempdir(), capture_output=True, text=True)
    if done.returncode != 0:
        raise RuntimeError(f"{tree}: the refinement exited {done.returncode}:\n{done.stderr[-2000:]}")
    return json.loads((out / "result.json").read_text())["discretisation"]


_STEADY_CHILD = """
import json, sys, time
from codesign_nlp.app.pipeline import load_and_transcribe, solve_transcribed
transcribed = load_and_transcribe(sys.argv[1], {"print_level": 0})
solves = []
for _ in range(int(sys.argv[2])):
    start = time.perf_counter()
    solve_transcribed(transcribed, "ipopt")
    solves.append(time.perf_counter() - start)
print(json.dumps({"setup": transcribed.transcription_time_s, "solves": solves}))
"""


def steady_first_level(tree: Path, problem: Path, repeats: int) -> float:
    """The file's level without a process's one-time costs: transcription + the fastest repeated solve [s]."""
    done = subprocess.run([sys.executable, "-c", _STEADY_CHILD, str(problem), str(repeats)], env=_environment(tree),
                          cwd=tempfile.gettempdir(), capture_output=True, text=True)
    if done.returncode != 0:
        raise RuntimeError(f"{tree}: the repeated solve exited {done.returncode}:\n{done.stderr[-2000:]}")
    record = json.loads(done.stdout.strip().splitlines()[-1])
    return record["setup"] + min(record["solves"][1:])


def summary(records: list[dict], steady: float) -> dict:
    """Medians per level, the finer levels' and first level's wall times and the ratios of one tree's runs."""
    n_levels = min(len(r["levels"]) for r in records)
    levels = []
    for k in range(n_levels):
        rows = [r["levels"][k] for r in records]
        levels.append({
            "iterations": statistics.median(row["iterations"] for row in rows),
            "setup": statistics.median(row["setup_time_s"] for row in rows),
            "solve": statistics.median(row["solve_time_s"] for row in rows),
        })
    finer = [sum(level["wall_time_s"] for level in r["levels"][1:]) for r in records]
    ratios = [r["wall_time_ratio"] for r in records]
    return {
        "levels": levels,
        "finer": statistics.median(finer),
        "first": statistics.median(r["levels"][0]["wall_time_s"] for r in records),
        "ratios": (min(ratios), statistics.median(ratios), max(ratios)),
        "steady": steady,
        "steady_ratio": (steady + statistics.median(finer)) / steady,
        "converged": all(r["converged"] for r in records),
    }


def table(summaries: dict[str, dict]) -> str:
    """Markdown table: a row per level and per total, a column per tree."""
    labels = list(summaries)
    lines = ["| row | " + " | ".join(labels) + " |", "| --- |" + " --- |" * len(labels)]
    n_levels = min(len(s["levels"]) for s in summaries.values())
    for k in range(n_levels):
        cells = [f"{s['levels'][k]['iterations']:g} it, {s['levels'][k]['setup']:.3f} + {s['levels'][k]['solve']:.3f}"
                 for s in summaries.values()]
        lines.append(f"| level {k} (median s) | " + " | ".join(cells) + " |")
    rows = {
        "finer levels (median s)": lambda s: f"{s['finer']:.3f}",
        "first level (median s)": lambda s: f"{s['first']:.3f}",
        "ratio (min / median / max)": lambda s: " / ".join(f"{r:.2f}" for r in s["ratios"]),
        "steady first level (s)": lambda s: f"{s['steady']:.3f}",
        "ratio against it": lambda s: f"{s['steady_ratio']:.2f}",
        "converged": lambda s: "yes" if s["converged"] else "no",
    }
    for name, cell in rows.items():
        lines.append(f"| {name} | " + " | ".join(cell(s) for s in summaries.values()) + " |")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("trees", nargs="+", metavar="LABEL=PATH", help="code trees to time (PYTHONPATH)")
    parser.add_argument("--problem", type=Path, default=DEFAULT_PROBLEM)
    parser.add_argument("--runs", type=int, default=5)
    parser.add_argument("--repeats", type=int, default=4, help="solves of the file's level in the steady process")
    parser.add_argument("--max-levels", type=int, default=None, help="passed to --refine (default: the file's)")
    args = parser.parse_args(argv)
    if args.runs < 1 or args.repeats < 2:
        parser.error("--runs must be >= 1 and --repeats >= 2")
    trees = code_trees(parser, args.trees)
    problem = args.problem.resolve()
    print(subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip())
    records: dict[str, list[dict]] = {label: [] for label in trees}
    steady: dict[str, list[float]] = {label: [] for label in trees}
    with tempfile.TemporaryDirectory() as folder:
        for _ in range(args.runs):
            for label, tree in trees.items():
                records[label].append(refine_once(tree, problem, Path(folder) / label, args.max_levels))
                steady[label].append(steady_first_level(tree, problem, args.repeats))
    print(subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip())
    print(table({label: summary(rs, statistics.median(steady[label])) for label, rs in records.items()}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
