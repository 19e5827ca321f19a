"""The design rules' inertias written with CasADi symbols (for second derivatives).

The same parameters as :mod:`codesign_nlp.model.design_rules` (Pinocchio
order ``[m, m c, I_xx, I_xy, I_yy, I_xz, I_yz, I_zz]``, base frame, about the
origin) as SX functions of the design frames of
:func:`~codesign_nlp.model.symbolic_spatial.design_frames_casadi`, so that
CasADi differentiates them to any order (the trunk equation's exact
curvature, :mod:`codesign_nlp.nlp.trunk_curvature`). One entry per rule type
in :data:`SYMBOLIC_RULES`; tests compare every entry with its rule.
"""

from __future__ import annotations

from typing import Callable, NamedTuple

import casadi as ca
import numpy as np
import pinocchio as pin

from codesign_nlp.exceptions import NotSupportedError
from codesign_nlp.model.design_rules import DesignRule, ModelInertiaRule, PointMassRodRule

__all__ = [
    "SYMBOLIC_RULES",
    "SymbolicRule",
    "base_inertia_casadi",
    "link_inertia_casadi",
]


def _rotational(S):
    """[I_xx, I_xy, I_yy, I_xz, I_yz, I_zz] of ``tr(S) 1 - S`` (S symmetric)."""
    I = ca.trace(S) * ca.DM.eye(3) - S
    return ca.vertcat(I[0, 0], I[0, 1], I[1, 1], I[0, 2], I[1, 2], I[2, 2])


def _point_mass(mass: float, p):
    """phi = (M, M p, M (|p|^2 1 - p p^T)) of a point mass (eq. A.2.5)."""
    return ca.vertcat(mass, mass * p, _rotational(mass * (p @ p.T)))


def _rod(density: float, a, b):
    """phi of a thin rod a -> b of linear density rho [kg/m] (eq. A.2.5)."""
    d = b - a
    mass = density * ca.sqrt(ca.dot(d, d))
    S = a @ a.T + 0.5 * (a @ d.T + d @ a.T) + (d @ d.T) / 3.0
    return ca.vertcat(mass, 0.5 * mass * (a + b), _rotational(mass * S))


def _carried(inertia: pin.Inertia, T):
    """phi of ``SE3(T).act(inertia)``: a body carried rigidly by the frame T."""
    R, p = T[0:3, 0:3], T[0:3, 3]
    m = float(inertia.mass)
    c = R @ ca.DM(np.asarray(inertia.lever)) + p
    I_o = R @ ca.DM(np.asarray(inertia.inertia)) @ R.T + m * (ca.dot(c, c) * ca.DM.eye(3) - c @ c.T)
    return ca.vertcat(m, m * c, I_o[0, 0], I_o[0, 1], I_o[1, 1], I_o[0, 2], I_o[1, 2], I_o[2, 2])


def _rod_link(rule: PointMassRodRule, design0, frames: dict, joint: str):
    """Point masses at the children of joint + rods joint -> child (PointMassRodRule.link_inertias)."""
    phi = ca.SX.zeros(10)
    a = frames[joint][0:3, 3]
    for child in design0.children(joint):
        b = frames[child][0:3, 3]
        mass = rule.point_masses.get(child, 0.0)
        if mass:
            phi += _point_mass(mass, b)
        if rule.linear_density:
            phi += _rod(rule.linear_density, a, b)
    return phi


def _rod_base(rule: PointMassRodRule, design0, frames: dict):
    """Trunk carried by the base frame + point masses of the base's children (PointMassRodRule.base_inertia)."""
    phi = ca.SX.zeros(10)
    if rule.trunk_inertia is not None:
        phi += _carried(rule.trunk_inertia, frames[design0.base_name])
    for child in design0.children(design0.base_name):
        mass = rule.point_masses.get(child, 0.0)
        if mass:
            phi += _point_mass(mass, frames[child][0:3, 3])
    return phi


def _model_link(rule: ModelInertiaRule, design0, frames: dict, joint: str):
    """The joint's own body carried by its frame (ModelInertiaRule.link_inertias)."""
    return _carried(rule.inertias[joint], frames[joint])


def _model_base(rule: ModelInertiaRule, design0, frames: dict):
    """The base body carried by the base frame, or zero (ModelInertiaRule.base_inertia)."""
    if rule.base_body is None:
        return ca.SX.zeros(10)
    return _carried(rule.base_body, frames[design0.base_name])


class SymbolicRule(NamedTuple):
    """The symbolic form of one design-rule type: ``link(rule, design0, frames, joint)``, ``base(rule,
    design0, frames)``, each an SX (10,) of the frames."""

    link: Callable
    base: Callable


SYMBOLIC_RULES: dict[type, SymbolicRule] = {
    PointMassRodRule: SymbolicRule(_rod_link, _rod_base),
    ModelInertiaRule: SymbolicRule(_model_link, _model_base),
}
"""Design-rule type -> its symbolic form (register a new rule here)."""


def _entry(rule: DesignRule) -> SymbolicRule:
    try:
        return SYMBOLIC_RULES[type(rule)]
    except KeyError:
        raise NotSupportedError(f"the design rule {type(rule).__name__} has no symbolic form "
                                "(codesign_nlp.model.symbolic_design_rules.SYMBOLIC_RULES)") from None


def link_inertia_casadi(rule: DesignRule, design0, frames: dict, joint: str):
    """(10,) SX parameters of the body joint moves, base frame, as a function of the frames."""
    return _entry(rule).link(rule, design0, frames, joint)


def base_inertia_casadi(rule: DesignRule, design0, frames: dict):
    """(10,) SX parameters of the base body, base frame, as a function of the frames."""
    return _entry(rule).base(rule, design0, frames)
