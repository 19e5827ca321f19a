"""The package's solver registry: the names of ``codesign solve --solver``, ``compare`` and ``reproduce``.

:data:`SOLVERS` is created once, here, with the built-in solvers, each
registered by its own module:

* ``ipopt``, ``ipopt-lbfgs`` -- :func:`codesign_nlp.solvers.ipopt.register_ipopt_solvers`;
* ``pg`` (the thesis's projected gradient, Algorithm 2) --
  :func:`codesign_nlp.solvers.projected_gradient.register_projected_gradient`;
* ``ipopt-fd``, ``ipopt-ad`` (Ipopt with finite-difference and CasADi-AD torque
  Jacobians) -- :func:`codesign_nlp.solvers.jacobian_providers.register_jacobian_provider_solvers`.

A new solver is a module with a class satisfying
:class:`~codesign_nlp.solvers.base.Solver` and a registration function added
to :data:`_BUILT_IN`; from outside the package (or a test),
``SOLVERS.register(name, description, factory)`` (or
``SOLVERS.temporarily(...)`` in a ``with`` block) adds one at run time.
"""

from __future__ import annotations

from typing import Callable

from codesign_nlp.solvers.base import SolverRegistry
from codesign_nlp.solvers.ipopt import register_ipopt_solvers
from codesign_nlp.solvers.jacobian_providers import register_jacobian_provider_solvers
from codesign_nlp.solvers.projected_gradient import register_projected_gradient

__all__ = ["SOLVERS", "built_in_registry"]

_BUILT_IN: tuple[Callable[[SolverRegistry], None], ...] = (
    register_ipopt_solvers,
    register_projected_gradient,
    register_jacobian_provider_solvers,
)


def built_in_registry() -> SolverRegistry:
    """A new registry holding the built-in solvers (ipopt, ipopt-lbfgs, pg, ipopt-fd, ipopt-ad)."""
    registry = SolverRegistry()
    for register in _BUILT_IN:
        register(registry)
    return registry


SOLVERS: SolverRegistry = built_in_registry()
"""The registry every command uses."""
