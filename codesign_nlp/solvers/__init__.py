"""Solvers of the design-and-motion NLP: Ipopt, the projected gradient, Ipopt with other Jacobians.

Their common interface, result, observers and registry are in
:mod:`codesign_nlp.solvers.base`; the registered solvers in
:data:`codesign_nlp.solvers.registry.SOLVERS`.
"""
