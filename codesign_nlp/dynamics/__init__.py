"""Torques and their derivatives: :mod:`.chain` (the recursive differential dynamics of
Kwon-Choi-Park, batched over samples) and :mod:`.symbolic` (the same inverse dynamics
written with CasADi symbols, for automatic differentiation)."""
