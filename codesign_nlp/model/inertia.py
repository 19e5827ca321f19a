"""Rigid-body inertias from Pinocchio's 10 dynamic parameters.

The design rules (:mod:`codesign_nlp.model.design_rules`) and the chain
dynamics (:mod:`codesign_nlp.dynamics.chain`) write the inertia of a body as
Pinocchio's dynamic parameters::

    phi = [m, m c_x, m c_y, m c_z, I_xx, I_xy, I_yy, I_xz, I_yz, I_zz]

(kg, kg m, kg m^2; rotational inertia about the origin of the frame phi is
written in). :func:`inertia_from_parameters` turns them back into a
``pin.Inertia``, with one rule for bodies without mass.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from codesign_nlp.exceptions import DesignError

__all__ = [
    "inertia_from_parameters",
]


def inertia_from_parameters(phi: np.ndarray, what: str) -> pin.Inertia:
    """The ``pin.Inertia`` (in the frame phi is written in) of 10 dynamic parameters.

    Zero-mass rule: a body of zero mass has no centre of mass, so its first
    moment ``m c`` must be zero; its rotational inertia about the origin is
    kept (``pin.Inertia(0, 0, I_o)``; all-zero parameters give
    ``pin.Inertia.Zero()``). A body of positive mass is
    ``pin.Inertia.FromDynamicParameters(phi)``.

    Args:
        phi: (10,) ``[m, h_x, h_y, h_z, I_xx, I_xy, I_yy, I_xz, I_yz, I_zz]``
            [kg, kg m, kg m^2].
        what: The body, for error messages (e.g. ``"body of joint 'knee'"``).

    Returns:
        The inertia.

    Raises:
        DesignError: a negative mass, or zero mass with a non-zero first
            moment (not a physical rigid body; the message names ``what``).
    """
    phi = np.asarray(phi, dtype=float)
    mass = phi[0]
    if mass < 0.0:
        raise DesignError(f"{what} has mass {mass:.6g} kg: not a physical inertia")
    if mass != 0.0:
        return pin.Inertia.FromDynamicParameters(phi)
    if np.any(phi[1:4] != 0.0):
        raise DesignError(f"{what} has zero mass but a non-zero first moment {phi[1:4]} kg m: not a physical inertia")
    xx, xy, yy, xz, yz, zz = phi[4:]
    rotational = np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])
    return pin.Inertia(0.0, np.zeros(3), rotational)
