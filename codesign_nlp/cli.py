"""The ``codesign`` command line.

Subcommands:
    demo     Build the Table A.1 Laikago design and the 2-R design; print their
             frames and link lengths.
    solve    Solve a problem file and write result.json and solution.npz.

Exit codes: 0 success, 1 invalid input (problem file, arguments), 2 solver
failure (the result is still written, with ``success: false``).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

import numpy as np

from . import __version__
from .exceptions import CodesignError, SolverError

__all__ = ["main"]

EXIT_INVALID_INPUT = 1
EXIT_SOLVER_FAILED = 2


def _print_design(title: str, design) -> None:
    print(f"== {title}")
    for frame in design.frames:
        p = np.round(frame.position, 4).tolist()
        z = np.round(frame.axis, 4).tolist()
        print(f"  {frame.name:<18} {frame.kind:<12} parent={str(frame.parent):<12} position={p} z_axis={z}")
    for name, length in design.link_lengths().items():
        print(f"  link {name:<34} {length:.4f} m")


def _command_demo(args: argparse.Namespace) -> int:
    from .problem import load_problem

    for path in args.problems:
        problem = load_problem(path)
        _print_design(f"{problem.name} ({path})", problem.build_design())
    return 0


def _command_solve(args: argparse.Namespace) -> int:
    from .problem import load_problem, load_solver_settings
    from .solvers import make_solver
    from .transcription import CodesignNLP
    from .results import result_record, solution_arrays, write_result

    problem = load_problem(args.problem)
    settings = load_solver_settings(args.problem)
    if args.max_iterations is not None:
        settings = dataclasses.replace(settings, max_iterations=args.max_iterations)
    nlp = CodesignNLP(problem)
    x0 = nlp.initial_guess()
    solver = make_solver(args.solver, settings, nlp)
    print(f"codesign solve: {problem.name} with {args.solver} ({nlp.n_variables} variables, "
          f"{nlp.constraint_lower.size} constraints, {nlp.n_residuals} torque residuals)", flush=True)
    result = solver.solve(nlp, x0)
    record = result_record(problem, nlp, result, x0)
    out = Path(args.out) if args.out else Path("results") / problem.name / args.solver
    write_result(out, record, solution_arrays(nlp, result.x, x0))
    print(f"status: {result.status}  iterations: {result.iterations}  wall time: {result.wall_time_s:.2f} s")
    print(f"effort: {record['effort_initial']:.3f} -> {record['effort_final']:.3f}")
    print(f"tracking RMS: {record['tracking_rms_m']} m  max violation: {record['max_constraint_violation']}")
    for name, value in (record["link_lengths_m"] or {}).items():
        print(f"  link {name}: {record['link_lengths_initial_m'][name]:.4f} -> {value:.4f} m")
    print(f"wrote {out / 'result.json'} and {out / 'solution.npz'}")
    if not result.success:
        print(f"codesign: error: solver {args.solver} did not converge: {result.status}", file=sys.stderr)
        return EXIT_SOLVER_FAILED
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``codesign``."""
    parser = argparse.ArgumentParser(prog="codesign", description="Simultaneous design and motion optimization of robots.")
    parser.add_argument("--version", action="version", version=f"codesign_nlp {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    demo = sub.add_parser("demo", help="print the frames and link lengths of designs")
    demo.add_argument("problems", nargs="*", type=Path, default=[Path("problems/planar_2r_three_tasks.toml")])
    demo.set_defaults(func=_command_demo)
    solve = sub.add_parser("solve", help="solve a problem file")
    solve.add_argument("problem", type=Path)
    solve.add_argument("--solver", default="ipopt", help="ipopt (default), ipopt-lbfgs, pg, ipopt-fd, ipopt-ad")
    solve.add_argument("--out", type=Path, default=None, help="output folder (default results/<problem>/<solver>)")
    solve.add_argument("--max-iterations", type=int, default=None, help="override the file's max_iterations")
    solve.set_defaults(func=_command_solve)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``codesign`` console script."""
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except SolverError as error:
        print(f"codesign: error: {error}", file=sys.stderr)
        return EXIT_SOLVER_FAILED
    except (CodesignError, OSError) as error:
        print(f"codesign: error: {error}", file=sys.stderr)
        return EXIT_INVALID_INPUT


if __name__ == "__main__":
    sys.exit(main())
