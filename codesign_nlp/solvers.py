"""Solver registry: names used by ``codesign solve --solver`` and ``compare``."""

from __future__ import annotations

import dataclasses

from .exceptions import SolverError
from .ipopt_solver import IpoptSolver

__all__ = ["SOLVER_NAMES", "make_solver"]

SOLVER_NAMES = ("ipopt", "ipopt-lbfgs")


def make_solver(name: str, settings, nlp):
    """A solver object with a ``solve(nlp, x0)`` method.

    Args:
        name: One of :data:`SOLVER_NAMES`.
        settings: :class:`~codesign_nlp.solver_settings.SolverSettings`.
        nlp: The transcribed problem (some solvers precompute from it).

    Raises:
        SolverError: an unknown solver name.
    """
    if name == "ipopt":
        return IpoptSolver(settings, name="ipopt")
    if name == "ipopt-lbfgs":
        return IpoptSolver(dataclasses.replace(settings, hessian="lbfgs"), name="ipopt-lbfgs")
    raise SolverError(f"unknown solver '{name}' (choose from {', '.join(SOLVER_NAMES)})")
