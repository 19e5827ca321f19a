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

Each subcommand is a module of :mod:`codesign_nlp.app.commands` with
``add_arguments(parser)`` and ``run(args)``; :data:`COMMANDS` (name -> help,
module) is the registry. The top-level parser lists every command from the
registry, and only the chosen command's module is imported (with
``importlib.import_module``, the plug-in pattern of entry points), so that a
command pays only for its own dependencies: ``codesign solve`` never imports
MuJoCo, Dask, Matplotlib's animation writers or the reproduction.
"""

from __future__ import annotations

import argparse
import gc
import importlib
import sys
from dataclasses import dataclass
from types import ModuleType

from codesign_nlp.app.commands.arguments import EXIT_INTERRUPTED, EXIT_INVALID_INPUT, EXIT_SOLVER_FAILED
from codesign_nlp.exceptions import CodesignError, SolverError
from codesign_nlp.version import __version__

__all__ = [
    "COMMANDS", "Command", "EXIT_INTERRUPTED", "EXIT_INVALID_INPUT", "EXIT_SOLVER_FAILED", "build_parser", "main", "run",
]


@dataclass(frozen=True)
class Command:
    """A subcommand: its one-line help and the module that defines ``add_arguments`` and ``run``."""

    help: str
    module: str

    def load(self) -> ModuleType:
        """The command's module (imported on first use)."""
        return importlib.import_module(self.module)


COMMANDS: dict[str, Command] = {
    "demo": Command("print the frames and link lengths of designs", "codesign_nlp.app.commands.demo"),
    "solve": Command("solve a problem file", "codesign_nlp.app.commands.solve"),
    "compare": Command("run several solvers from one initial point and tabulate them", "codesign_nlp.app.commands.compare"),
    "verify": Command("simulate a solve's motions in MuJoCo and write verify.json", "codesign_nlp.app.commands.verify"),
    "export": Command("write a solve's design with its inertias as URDF or MJCF", "codesign_nlp.app.commands.export"),
    "animate": Command("render the designs of a solve performing its tasks or gait (MP4 or GIF)",
                       "codesign_nlp.app.commands.animate"),
    "reproduce": Command("reproduce Tables 4.1, 4.2 and Figure 4.10 of the thesis", "codesign_nlp.app.commands.reproduce"),
    "sweep": Command("solve a sweep file's points on Dask (docs/sweeps.md)", "codesign_nlp.app.commands.sweep"),
}
"""Subcommand name -> :class:`Command` (the order of ``codesign --help``)."""


def _chosen_command(argv: list[str]) -> str | None:
    """The subcommand named on the command line: its first word that is not an option (None if none)."""
    for word in argv:
        if not word.startswith("-"):
            return word if word in COMMANDS else None
    return None


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The argument parser of ``codesign``, with the arguments of ``command`` (default: of every command).

    Only the modules of the commands whose arguments are added are imported.
    """
    parser = argparse.ArgumentParser(prog="codesign", description="Simultaneous design and motion optimization of robots.")
    parser.add_argument("--version", action="version", version=f"codesign_nlp {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    for name, entry in COMMANDS.items():
        subparser = sub.add_parser(name, help=entry.help)
        if command is None or name == command:
            module = entry.load()
            module.add_arguments(subparser)
            subparser.set_defaults(func=module.run)
    return parser


def _parse(argv: list[str]) -> argparse.Namespace | int:
    """The parsed arguments (importing the chosen command's module), or the exit code of a usage error."""
    try:
        return build_parser(_chosen_command(argv) or "").parse_args(argv)
    except SystemExit as error:
        if error.code in (0, None):
            raise
        return EXIT_INVALID_INPUT


def _dispatch(args: argparse.Namespace) -> int:
    """Run the parsed command; its errors become exit codes (see :func:`main`)."""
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


def main(argv: list[str] | None = None) -> int:
    """Entry point of the command line (also called in-process, e.g. by the tests).

    Returns:
        The exit code: 0 success, 1 invalid input or usage (argparse's own
        usage errors, exit 2 there, are mapped to 1), 2 solver failure, 130
        interrupted (Ctrl-C). ``--help`` and ``--version`` exit 0 (SystemExit).
    """
    args = _parse(sys.argv[1:] if argv is None else list(argv))
    return args if isinstance(args, int) else _dispatch(args)


def run() -> None:
    """The ``codesign`` console script: :func:`main` in a process of its own, then ``sys.exit``.

    The command's imports (SciPy, CasADi, Pinocchio: ~1000 modules)
    leave many long-lived objects that Python's cyclic garbage collector
    would otherwise traverse in full collections during the imports and once
    more at interpreter exit (measured on planar_2r_three_tasks.toml at load
    5-8 on 2 cores: two full collections of ~0.15 s each during the imports,
    and 0.2-0.3 s less CPU for the whole ``solve -q --no-plots`` with the
    objects frozen before exit). Here the collector is paused while the
    command's module is imported and those objects are then moved to its
    permanent generation (``gc.freeze``), as everything is again before exit;
    collections during the command itself run as usual.
    """
    gc.disable()
    try:
        args = _parse(sys.argv[1:])
    finally:
        gc.freeze()
        gc.enable()
    code = args if isinstance(args, int) else _dispatch(args)
    gc.freeze()
    sys.exit(code)


if __name__ == "__main__":
    run()
