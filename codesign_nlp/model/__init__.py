"""What a design is: frames, inertias from the design, design variables, B-splines.

:mod:`.spatial` (se(3)/SE(3), Pinocchio's (linear, angular) order) and
:mod:`.symbolic_spatial` (the same with CasADi symbols), :mod:`.design`
(named frames, Pinocchio models), :mod:`.inertia`, :mod:`.design_rules`
(link inertias from the design and their derivative D), :mod:`.design_variables`
(reduced variables xi), :mod:`.bspline`, :mod:`.kinematics` (IK seeding).
"""
