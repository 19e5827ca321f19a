"""Solver registry: names used by ``codesign solve --solver`` and ``compare``."""

from __future__ import annotations

import dataclasses

from codesign_nlp.exceptions import SolverError
from codesign_nlp.solvers.ipopt import IpoptSolver

__all__ = ["SOLVER_NAMES", "make_solver"]

SOLVER_NAMES = ("ipopt", "ipopt-lbfgs", "pg", "ipopt-fd", "ipopt-ad")


def make_solver(name: str, settings, nlp):
    """A solver object with a ``solve(nlp, x0)`` method.

    Args:
        name: One of :data:`SOLVER_NAMES`.
        settings: :class:`~codesign_nlp.solvers.settings.SolverSettings`.
        nlp: The transcribed problem (some solvers precompute from it).

    ``pg`` is the thesis's projected gradient (Algorithm 2,
    :mod:`codesign_nlp.solvers.projected_gradient`); ``ipopt-fd`` and ``ipopt-ad``
    are Ipopt with finite-difference and CasADi-AD torque Jacobians
    (:mod:`codesign_nlp.solvers.jacobian_providers`; the AD expression is built here).

    Raises:
        SolverError: an unknown solver name.
    """
    if name == "ipopt":
        return IpoptSolver(settings, name="ipopt")
    if name == "ipopt-lbfgs":
        return IpoptSolver(dataclasses.replace(settings, hessian="lbfgs"), name="ipopt-lbfgs")
    if name == "pg":
        from codesign_nlp.solvers.projected_gradient import ProjectedGradientSolver

        return ProjectedGradientSolver(settings, name="pg")
    if name in ("ipopt-fd", "ipopt-ad"):
        from codesign_nlp.solvers.jacobian_providers import (
            IpoptWithJacobianProvider,
            automatic_differentiation_jacobian,
            finite_difference_jacobian,
        )

        provider = finite_difference_jacobian(nlp) if name == "ipopt-fd" else automatic_differentiation_jacobian(nlp)
        return IpoptWithJacobianProvider(settings, name, provider)
    raise SolverError(f"unknown solver '{name}' (choose from {', '.join(SOLVER_NAMES)})")
