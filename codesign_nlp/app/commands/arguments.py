"""What the ``codesign`` subcommands share: exit codes, argparse types and the output flags."""

from __future__ import annotations

import argparse
import math

from codesign_nlp.solvers.settings import MAX_ITERATIONS

__all__ = [
    "EXIT_INTERRUPTED",
    "EXIT_INVALID_INPUT",
    "EXIT_SOLVER_FAILED",
    "add_output_flags",
    "finite_number",
    "iteration_limit",
    "level_count",
    "refine_tolerance",
    "time_limit",
]

EXIT_INVALID_INPUT = 1
EXIT_SOLVER_FAILED = 2
EXIT_INTERRUPTED = 130


def iteration_limit(text: str) -> int:
    """argparse type of ``--max-iterations``: an integer in 1..MAX_ITERATIONS."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer, got {text!r}") from None
    if not 1 <= value <= MAX_ITERATIONS:
        raise argparse.ArgumentTypeError(f"must be in 1..{MAX_ITERATIONS}, got {value}")
    return value


def finite_number(text: str) -> float:
    """argparse type of a finite number (``--kp``, ``--kd``, ``--kf``)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number, got {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be finite, got {text!r}")
    return value


def time_limit(text: str) -> float:
    """argparse type of ``--time-limit``: a finite number >= 0 [s]."""
    value = finite_number(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0 s, got {text!r}")
    return value


def refine_tolerance(text: str) -> float:
    """argparse type of ``--refine-tolerance``: a finite number > 0."""
    value = finite_number(text)
    if value <= 0:
        raise argparse.ArgumentTypeError(f"must be > 0, got {text!r}")
    return value


def level_count(text: str) -> int:
    """argparse type of ``--max-levels``: an integer >= 1."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {value}")
    return value


def add_output_flags(parser: argparse.ArgumentParser) -> None:
    """Add ``-q/--quiet`` (the summary only) and ``-v/--verbose`` (also the solver's own log) to a subcommand."""
    group = parser.add_mutually_exclusive_group()
    group.add_argument("-q", "--quiet", action="store_true", help="print only the summary")
    group.add_argument("-v", "--verbose", action="store_true", help="also print the solver's own log (Ipopt's)")
