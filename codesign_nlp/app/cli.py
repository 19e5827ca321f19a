"""The ``codesign`` command line.

Subcommands:
    demo     Build the Table A.1 Laikago design and the 2-R design; print their
             frames and link lengths.
    solve    Solve a problem file and write result.json and solution.npz.
    compare  Run several solvers from one initial point; write compare.json
             and effort_history.png and print a table.
    verify   Replay a solve's motions in MuJoCo; write verify.json.
    export   Write a solve's initial or optimised design as URDF or MJCF.
    reproduce  Reproduce Tables 4.1, 4.2 and Figure 4.10 of the thesis; write
             report.md and figures (exit 2 if a step failed).
    sweep    Solve the points of a sweep file on Dask (sweep.parquet, sweep.csv,
             sweep.png; exit 2 if a point failed); --summary DIR prints a
             sweep's table; --sensitivity KEY differentiates an optimum.

Exit codes: 0 success, 1 invalid input or usage (problem file, arguments and
flag values -- including an unknown solver --, missing, incomplete or
mismatched result files, an output folder that cannot be written), 2 solver
failure (the result is still written, with ``success: false``; also a
non-finite objective or constraint value) or, for ``verify``, a threshold not
met (verify.json is still written), 130 interrupted (Ctrl-C; ``solve`` writes the
last iterate first, status ``interrupted``).
"""

from __future__ import annotations

import argparse
import contextlib
import io
import math
import sys
import time
from pathlib import Path

import numpy as np

from codesign_nlp.app.animate import AnimationSettings, animate_result
from codesign_nlp.app.console import (
    ProgressObserver,
    Verbosity,
    format_table,
    format_value,
    quiet_native_stderr,
    solve_summary,
    solver_output_overrides,
    status_line,
)
from codesign_nlp.app.comparison import DEFAULT_SOLVERS, compare_transcribed
from codesign_nlp.app.comparison import format_table as format_comparison_table
from codesign_nlp.app.figures import write_solve_figures
from codesign_nlp.app.pipeline import iteration_limit_overrides, load_and_transcribe, solve_transcribed, write_outcome
from codesign_nlp.app.reproduce import DEFAULT_TIME_LIMIT_S, TARGETS, run_reproduction
from codesign_nlp.app.reproduce import summary_rows as reproduce_summary_rows
from codesign_nlp.app.shipped import DEMO_PROBLEM, resolve_problem_path
from codesign_nlp.app.sweep.command import sensitivity_command, summary_command, sweep_command
from codesign_nlp.exceptions import CodesignError, SolveInterrupted, SolverError
from codesign_nlp.export import export_result_design
from codesign_nlp.problem.load import load_problem
from codesign_nlp.results.store import check_output_folder
from codesign_nlp.solvers.registry import SOLVERS
from codesign_nlp.solvers.settings import MAX_ITERATIONS
from codesign_nlp.verify.controllers import LeggedController
from codesign_nlp.verify.legged_simulation import LeggedVerification
from codesign_nlp.verify.report import verify_result
from codesign_nlp.version import __version__

__all__ = ["main"]

EXIT_INVALID_INPUT = 1
EXIT_SOLVER_FAILED = 2
EXIT_INTERRUPTED = 130


def _iteration_limit(text: str) -> int:
    """argparse type of ``--max-iterations``: an integer in 1..MAX_ITERATIONS."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer, got {text!r}") from None
    if not 1 <= value <= MAX_ITERATIONS:
        raise argparse.ArgumentTypeError(f"must be in 1..{MAX_ITERATIONS}, got {value}")
    return value


def _finite_number(text: str) -> float:
    """argparse type of a finite number (``--kp``, ``--kd``, ``--kf``)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number, got {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be finite, got {text!r}")
    return value


def _time_limit(text: str) -> float:
    """argparse type of ``--time-limit``: a finite number >= 0 [s]."""
    value = _finite_number(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0 s, got {text!r}")
    return value


def _print_design(title: str, design) -> None:
    print(f"== {title}")
    for frame in design.frames:
        p = np.round(frame.position, 4).tolist()
        z = np.round(frame.axis, 4).tolist()
        print(f"  {frame.name:<18} {frame.kind:<12} parent={str(frame.parent):<12} position={p} z_axis={z}")
    for name, length in design.link_lengths().items():
        print(f"  link {name:<34} {length:.4f} m")


def _command_demo(args: argparse.Namespace) -> int:
    """Print the designs of problem files (default the shipped 2-R file, found from any folder)."""
    for path in args.problems or [DEMO_PROBLEM]:
        path = resolve_problem_path(path)
        with quiet_native_stderr():
            problem = load_problem(path)
        _print_design(f"{problem.name} ({path})", problem.build_design())
    return 0


def _command_solve(args: argparse.Namespace) -> int:
    """Solve a problem file with one solver; exit 0 if it converged, 2 if not (the result is written)."""
    started = time.perf_counter()
    verbosity = Verbosity.from_flags(args.quiet, args.verbose)
    overrides = {**solver_output_overrides(verbosity), **iteration_limit_overrides(args.max_iterations)}
    with quiet_native_stderr(echo=verbosity >= Verbosity.VERBOSE):
        transcribed = load_and_transcribe(args.problem, overrides)
    out = check_output_folder(args.out if args.out else Path("results") / transcribed.problem.name / args.solver)
    nlp = transcribed.nlp
    if verbosity >= Verbosity.NORMAL:
        print(f"codesign solve: {transcribed.problem.name} with {args.solver}: {nlp.n_variables} variables, "
              f"{nlp.constraint_lower.size} constraints, {transcribed.n_residuals} torque residuals "
              f"(set up in {format_value(transcribed.transcription_time_s, 's', 2)})", flush=True)
    progress = ProgressObserver() if verbosity == Verbosity.NORMAL else None
    try:
        outcome = solve_transcribed(transcribed, args.solver, observer=progress)
    except SolveInterrupted as interrupt:  # Ctrl-C: save the last iterate, then exit 130
        write_outcome(interrupt.outcome, out)
        print(f"codesign: interrupted after {interrupt.outcome.result.iterations} iterations; "
              f"the last iterate was written to {out}", file=sys.stderr)
        return EXIT_INTERRUPTED
    result = outcome.result
    arrays = write_outcome(outcome, out)
    files = [out / "result.json", out / "solution.npz"]
    if args.plots:
        topology = {f.name: (f.parent, f.kind) for f in transcribed.nlp.design0.frames}
        weights = {task.name: task.weight for task in transcribed.nlp.tasks}
        files += write_solve_figures(arrays, outcome.record, topology, out, weights=weights)
    print(format_table(solve_summary(outcome.record, result, files, time.perf_counter() - started),
                       title=f"{transcribed.problem.name} / {args.solver}"))
    if not result.success:
        print(f"codesign: {status_line(result)}", file=sys.stderr)
        return EXIT_SOLVER_FAILED
    return 0


def _format_number(value, spec: str) -> str:
    return "n/a" if value is None else format(value, spec)


def _print_legged_verify(report: dict, result_dir: Path) -> int:
    """Table of a legged verify.json; exit 0 if both designs walked the gait (no fall, no
    divergence, trunk drift within the threshold), 2 otherwise."""
    designs = report["designs"]
    rows = [
        ("planned effort [N^2 m^2 s]", "planned_effort", "12.3f"),
        ("simulated effort (sampled)", "simulated_effort", "12.3f"),
        ("simulated effort (integral)", "simulated_effort_integral", "12.3f"),
        ("sim/planned - 1 [%]", "effort_relative_difference", "pct"),
        ("joint tracking RMS [rad]", "joint_tracking_rms_rad", "12.2e"),
        ("joint tracking max [rad]", "joint_tracking_max_rad", "12.2e"),
        ("foot tracking RMS [m]", "foot_tracking_rms_m", "12.2e"),
        ("foot tracking max [m]", "foot_tracking_max_m", "12.2e"),
        ("foot force error RMS [N]", "foot_force_error_rms_n", "12.2f"),
        ("trunk drift final [m]", "trunk_position_error_final_m", "12.2e"),
        ("trunk drift max [m]", "trunk_position_error_max_m", "12.2e"),
        ("trunk tilt max [rad]", "trunk_tilt_max_rad", "12.2e"),
        ("max |torque| [N m]", "max_abs_torque_Nm", "12.2f"),
    ]
    print(f"{'':<30} {'initial':>12} {'optimised':>12}")
    for title, key, spec in rows:
        cells = []
        for label in ("initial", "optimised"):
            value = designs[label][key]
            if spec == "pct":
                cells.append(_format_number(None if value is None else 100 * value, "+12.2f"))
            else:
                cells.append(_format_number(value, spec))
        print(f"{title:<30} {cells[0]:>12} {cells[1]:>12}")
    fell = ["yes, t = %.3f s: %s" % (designs[l]["fell_at_s"], designs[l]["fall_reason"]) if designs[l]["fell"] else "no"
            for l in ("initial", "optimised")]
    print(f"{'fell':<30} {fell[0]:>12} {fell[1]:>12}")
    passed = ["yes" if designs[l]["passed"] else "NO (" + ", ".join(k for k, ok in designs[l]["checks"].items() if not ok) + ")"
              for l in ("initial", "optimised")]
    print(f"{'passed':<30} {passed[0]:>12} {passed[1]:>12}")
    comparison = report["comparison"]
    thesis = comparison["thesis_table_4_2"]

    def pct(value):
        return _format_number(None if value is None else 100 * value, "+.1f") + "%"

    print(f"effort change optimised vs initial: planned {pct(comparison['planned_effort_change'])}, "
          f"simulated {pct(comparison['simulated_effort_change'])}; thesis Table 4.2: Matlab "
          f"{thesis['effort_matlab']['initial']} -> {thesis['effort_matlab']['optimised']} "
          f"({pct(thesis['effort_matlab_change'])}), MuJoCo {thesis['effort_mujoco']['initial']} -> "
          f"{thesis['effort_mujoco']['optimised']} ({pct(thesis['effort_mujoco_change'])})")
    controller, simulator = report["controller"], report["simulator"]
    print(f"controller: {controller['law']}; kp {controller['kp_Nm_per_rad']} N m/rad, kd {controller['kd_Nms_per_rad']} "
          f"N m s/rad, kf {controller['kf']}; MuJoCo {simulator['mujoco']}, step {simulator['timestep_s']} s, "
          f"{simulator['integrator']}, friction {simulator['friction']}")
    for warning in report["warnings"]:
        print(f"warning: {warning}", file=sys.stderr)
    print(f"wrote {Path(result_dir) / 'verify.json'}")
    if not report["passed"]:
        print("codesign: error: a design fell, diverged or drifted off the gait in the simulation", file=sys.stderr)
        return EXIT_SOLVER_FAILED
    return 0


def _command_verify(args: argparse.Namespace) -> int:
    """Simulate a solve in MuJoCo; exit 0 if every threshold passes, 2 if not."""
    defaults = LeggedController()
    legged = LeggedVerification(controller=LeggedController(
        kp=defaults.kp if args.kp is None else args.kp,
        kd=defaults.kd if args.kd is None else args.kd,
        kf=defaults.kf if args.kf is None else args.kf,
    ))
    report = verify_result(args.result_dir, render=args.render, legged=legged)
    print(f"codesign verify: {report['problem']['name']} ({args.result_dir})")
    if report.get("kind") == "legged":
        return _print_legged_verify(report, args.result_dir)
    header = (f"{'design':<10} {'task':<14} {'planned':>12} {'simulated':>12} {'rel.diff':>9} "
              f"{'joint RMS':>10} {'EE RMS':>10} {'pass':>5}")
    print(header)
    print("-" * len(header))
    for label, design in report["designs"].items():
        for task, row in design["tasks"].items():
            rel = row["effort_relative_difference"]
            print(f"{label:<10} {task:<14} {_format_number(row['planned_effort'], '12.3f')} "
                  f"{_format_number(row['simulated_effort'], '12.3f')} "
                  f"{_format_number(None if rel is None else 100 * rel, '+8.3f')}% "
                  f"{_format_number(row['joint_tracking_rms_rad'], '10.2e')} "
                  f"{_format_number(row['end_effector_tracking_rms_m'], '10.2e')} "
                  f"{'yes' if row['passed'] else 'NO':>5}")
        rel = design["effort_relative_difference"]
        print(f"{label:<10} {'(total)':<14} {_format_number(design['planned_effort'], '12.3f')} "
              f"{_format_number(design['simulated_effort'], '12.3f')} "
              f"{_format_number(None if rel is None else 100 * rel, '+8.3f')}% {'':>10} {'':>10} "
              f"{'yes' if design['passed'] else 'NO':>5}")
    print("efforts [N^2 m^2 s] sampled as the planner's 1/2 dt sum tau^T tau; joint RMS [rad]; EE RMS vs reference [m]")
    thresholds = report["thresholds"]
    print(f"thresholds: |rel.diff| <= {100 * thresholds['effort_relative_tolerance']:g}%, "
          f"EE RMS <= {thresholds['max_end_effector_rms_m']:g} m")
    for warning in report["warnings"]:
        print(f"warning: {warning}", file=sys.stderr)
    for path in report["render"]["files"]:
        print(f"wrote {path}")
    print(f"wrote {Path(args.result_dir) / 'verify.json'}")
    if not report["passed"]:
        print("codesign: error: the simulation does not meet the thresholds", file=sys.stderr)
        return EXIT_SOLVER_FAILED
    return 0


def _command_export(args: argparse.Namespace) -> int:
    """Write a design of a solve (with its design-rule inertias) as URDF or MJCF."""
    path = export_result_design(args.result_dir, args.format, args.design, args.output)
    print(f"wrote {path}")
    return 0


def _command_compare(args: argparse.Namespace) -> int:
    """Run several solvers from one initial point; exit 1 for an unknown solver name."""
    names = [n.strip() for n in args.solvers.split(",") if n.strip()]
    unknown = [n for n in names if n not in SOLVERS]
    if not names or unknown:
        print(f"codesign: error: unknown solver(s) {unknown} (choose from {', '.join(SOLVERS.names())})",
              file=sys.stderr)
        return EXIT_INVALID_INPUT
    verbosity = Verbosity.from_flags(args.quiet, args.verbose)
    overrides = {**solver_output_overrides(verbosity), **iteration_limit_overrides(args.max_iterations)}
    with quiet_native_stderr(echo=verbosity >= Verbosity.VERBOSE):
        transcribed = load_and_transcribe(args.problem, overrides)
    out = Path(args.out) if args.out else Path("results") / transcribed.problem.name / "compare"
    records = compare_transcribed(transcribed, names, out, log=print if verbosity >= Verbosity.NORMAL else None)
    print(format_comparison_table(records))
    print(f"wrote {out / 'compare.json'} and {out / 'effort_history.png'}")
    return 0


def _command_animate(args: argparse.Namespace) -> int:
    """Render the initial and optimised designs of a result folder into an MP4 or GIF."""
    settings = AnimationSettings(duration_s=args.duration)
    path = animate_result(args.result_dir, args.out, task=args.task, side_by_side=args.side_by_side, settings=settings)
    print(f"wrote {path}")
    return 0


def _command_reproduce(args: argparse.Namespace) -> int:
    """Reproduce chapter 4; exit 0 when every step ran, 2 when one failed."""
    argv = ["reproduce", *args.targets] + (["--out", str(args.out)] if args.out else []) + (["--quick"] if args.quick else [])
    out = args.out if args.out else Path("results") / "reproduce"
    verbosity = Verbosity.from_flags(args.quiet, args.verbose)
    with contextlib.redirect_stdout(io.StringIO()) if verbosity == Verbosity.QUIET else contextlib.nullcontext():
        run = run_reproduction(args.targets, out, quick=args.quick, argv=argv, time_limit_s=args.time_limit,
                               verbosity=verbosity, animate=not args.no_animations,
                               calibrated=not args.no_calibrated)
    print(format_table(reproduce_summary_rows(run), title="codesign reproduce" + (" (quick)" if args.quick else "")))
    for section in run.sections:
        for step in section.steps:
            if not step.ok:
                print(f"codesign: error: {section.target}: {step.name} failed: {step.error}", file=sys.stderr)
    return 0 if run.ok else EXIT_SOLVER_FAILED


def _command_sweep(args: argparse.Namespace) -> int:
    """Run a sweep file (default), print a sweep folder's table (--summary) or a local sensitivity (--sensitivity)."""
    if args.summary is not None:
        return summary_command(args.summary)
    if args.file is None:
        raise CodesignError("codesign sweep needs a sweep file (or --summary DIR, or a problem file with --sensitivity)")
    if args.sensitivity is not None:
        return sensitivity_command(args.file, args.sensitivity, args.step, args.solver, args.out)
    return sweep_command(args.file, args.out, scheduler=args.scheduler, workers=args.workers,
                         threads_per_worker=args.threads_per_worker, force=args.force,
                         verbosity=Verbosity.from_flags(args.quiet, args.verbose))


def add_output_flags(parser: argparse.ArgumentParser) -> None:
    """Add ``-q/--quiet`` (the summary only) and ``-v/--verbose`` (also the solver's own log) to a subcommand."""
    group = parser.add_mutually_exclusive_group()
    group.add_argument("-q", "--quiet", action="store_true", help="print only the summary")
    group.add_argument("-v", "--verbose", action="store_true", help="also print the solver's own log (Ipopt's)")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``codesign``."""
    parser = argparse.ArgumentParser(prog="codesign", description="Simultaneous design and motion optimization of robots.")
    parser.add_argument("--version", action="version", version=f"codesign_nlp {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    demo = sub.add_parser("demo", help="print the frames and link lengths of designs")
    demo.add_argument("problems", nargs="*", type=Path, default=[],
                      help=f"problem files or names of shipped ones (default {DEMO_PROBLEM})")
    demo.set_defaults(func=_command_demo)
    solve = sub.add_parser("solve", help="solve a problem file")
    solve.add_argument("problem", type=Path)
    solve.add_argument("--solver", default="ipopt", choices=SOLVERS.names(), metavar="SOLVER",
                       help=f"solver (default ipopt): {SOLVERS.help_text()}")
    solve.add_argument("--out", type=Path, default=None, help="output folder (default results/<problem>/<solver>)")
    solve.add_argument("--max-iterations", type=_iteration_limit, default=None,
                       help="override max_iterations and pg_max_iterations of the file")
    solve.add_argument("--plots", action=argparse.BooleanOptionalAction, default=True,
                       help="write figures beside result.json (default on)")
    add_output_flags(solve)
    solve.set_defaults(func=_command_solve)
    compare = sub.add_parser("compare", help="run several solvers from one initial point and tabulate them")
    compare.add_argument("problem", type=Path)
    compare.add_argument("--solvers", default=",".join(DEFAULT_SOLVERS),
                         help=f"comma-separated solver names (default {','.join(DEFAULT_SOLVERS)}); "
                              f"{SOLVERS.help_text()}")
    compare.add_argument("--out", type=Path, default=None, help="output folder (default results/<problem>/compare)")
    compare.add_argument("--max-iterations", type=_iteration_limit, default=None,
                         help="override max_iterations and pg_max_iterations of the file")
    add_output_flags(compare)
    compare.set_defaults(func=_command_compare)
    verify = sub.add_parser("verify", help="simulate a solve's motions in MuJoCo and write verify.json")
    verify.add_argument("result_dir", type=Path, help="folder with result.json and solution.npz")
    verify.add_argument("--render", action="store_true", help="also save PNG frames to DIR/frames (needs MUJOCO_GL)")
    verify.add_argument("--kp", type=_finite_number, default=None, help="legged: joint stiffness [N m/rad] (default 300)")
    verify.add_argument("--kd", type=_finite_number, default=None, help="legged: joint damping [N m s/rad] (default 3)")
    verify.add_argument("--kf", type=_finite_number, default=None, help="legged: foot-force feedback gain [-] (default 0.5)")
    verify.set_defaults(func=_command_verify)
    export = sub.add_parser("export", help="write a solve's design with its inertias as URDF or MJCF")
    export.add_argument("result_dir", type=Path, help="folder with result.json and solution.npz")
    export.add_argument("--format", required=True, choices=["urdf", "mjcf"])
    export.add_argument("--design", default="optimised", choices=["initial", "optimised"])
    export.add_argument("--output", type=Path, default=None, help="output file (default DIR/design_<design>.urdf or .xml)")
    export.set_defaults(func=_command_export)
    animate = sub.add_parser("animate", help="render the designs of a solve performing its tasks or gait (MP4 or GIF)")
    animate.add_argument("result_dir", type=Path, help="folder with result.json and solution.npz")
    animate.add_argument("--task", default=None, help="only this task (default every task)")
    animate.add_argument("--out", type=Path, default=None, help="video file .mp4 or .gif (default DIR/animation.mp4)")
    animate.add_argument("--side-by-side", action="store_true", help="initial and optimised design in one frame")
    animate.add_argument("--duration", type=float, default=None,
                         help="play only the first seconds of each motion [s] (default all of it)")
    animate.set_defaults(func=_command_animate)
    reproduce = sub.add_parser("reproduce", help="reproduce Tables 4.1, 4.2 and Figure 4.10 of the thesis")
    reproduce.add_argument("targets", nargs="*", default=["all"],
                           choices=["all", *TARGETS],
                           help="what to reproduce (default all)")
    reproduce.add_argument("--out", type=Path, default=None, help="output folder (default results/reproduce)")
    reproduce.add_argument("--quick", action="store_true",
                           help="reduced iteration limits, for CI (numbers not converged)")
    reproduce.add_argument("--time-limit", type=_time_limit, default=DEFAULT_TIME_LIMIT_S,
                           help=f"wall-time limit of every solve in s (default {DEFAULT_TIME_LIMIT_S:g}; 0: none)")
    reproduce.add_argument("--no-animations", action="store_true",
                           help="do not render the experiments' animations (they need an OpenGL context)")
    reproduce.add_argument("--no-calibrated", action="store_true",
                           help="skip the like-for-like rows of the calibrated files (problems/thesis/)")
    add_output_flags(reproduce)
    reproduce.set_defaults(func=_command_reproduce)
    sweep = sub.add_parser("sweep", help="solve a sweep file's points on Dask (docs/sweeps.md)")
    sweep.add_argument("file", nargs="?", type=Path, default=None,
                       help="sweep file (a problem file with --sensitivity)")
    sweep.add_argument("--out", type=Path, default=None, help="sweep folder (default results/sweeps/<sweep file>)")
    sweep.add_argument("--scheduler", default=None, metavar="ADDRESS",
                       help="Dask scheduler address, e.g. tcp://host:8786 (default: a local cluster)")
    sweep.add_argument("--workers", type=int, default=None, help="local cluster worker processes (default: cores)")
    sweep.add_argument("--threads-per-worker", type=int, default=1, help="local cluster threads per worker (default 1)")
    sweep.add_argument("--force", action="store_true", help="solve finished points again (default: resume)")
    sweep.add_argument("--summary", type=Path, default=None, metavar="DIR", help="print the table of a sweep folder")
    sweep.add_argument("--sensitivity", default=None, metavar="KEY",
                       help="central-difference sensitivity of the optimum to the number at KEY of the problem file")
    sweep.add_argument("--step", type=float, default=None, help="--sensitivity step h (default 1e-3 max(1, |p|))")
    sweep.add_argument("--solver", default="ipopt", choices=SOLVERS.names(), metavar="SOLVER",
                       help="--sensitivity solver (default ipopt)")
    add_output_flags(sweep)  # -v: as the default (the points' solver logs follow the file's solver.print_level)
    sweep.set_defaults(func=_command_sweep)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``codesign`` console script.

    Returns:
        The exit code: 0 success, 1 invalid input or usage (argparse's own
        usage errors, exit 2 there, are mapped to 1), 2 solver failure, 130
        interrupted (Ctrl-C). ``--help`` and ``--version`` exit 0 (SystemExit).
    """
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as error:
        if error.code in (0, None):
            raise
        return EXIT_INVALID_INPUT
    try:
        return args.func(args)
    except KeyboardInterrupt:
        print("codesign: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except SolverError as error:
        print(f"codesign: error: {error}", file=sys.stderr)
        return EXIT_SOLVER_FAILED
    except (CodesignError, OSError) as error:
        print(f"codesign: error: {error}", file=sys.stderr)
        return EXIT_INVALID_INPUT


if __name__ == "__main__":
    sys.exit(main())
