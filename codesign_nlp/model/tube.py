"""Hollow circular links of a material density: the ``tube`` design rule.

The body moved by joint i holds, for every child frame c of joint i,

* a point mass at c (a motor, or a foot or tool mass; motors are point
  masses, as in :class:`~codesign_nlp.model.design_rules.PointMassRodRule`),
* a thick-walled tube from ``a = p_i`` to ``b = p_c`` of outer radius
  ``r_o``, wall thickness ``t`` (inner radius ``r_i = r_o - t``) and
  density ``rho`` [kg/m^3].

With ``d = b - a``, ``L = |d|``, ``u = d / L``, the section area ``A = pi
(r_o^2 - r_i^2) = pi t (2 r_o - t)`` and ``k = (r_o^2 + r_i^2) / 4``, the
tube's mass is ``m = rho A L`` and its second moment about the base origin is
``S = int x x^T dm = m (a a^T + (a d^T + d a^T)/2 + d d^T/3) + m k (1 - u
u^T)`` (the thin rod of linear density ``rho A``, plus the spread of the
cross-section: ``int rho rho^T dA / A = k (1 - u u^T)`` for the annulus), so
that ``I = tr(S) 1 - S`` is the exact thick-walled tube inertia (about its
centre: ``m (r_o^2 + r_i^2)/2`` about the axis, ``m (3 (r_o^2 + r_i^2) +
L^2)/12`` across it). phi is linear in ``rho A`` and ``rho A k``::

    phi = rho A phi_rod(a, b) + rho A k phi_section(a, b),
    phi_rod = (L, L (a + b)/2, rot(L (tr S_1 1 - S_1))),  S_1 = a a^T + (a d^T + d a^T)/2 + d d^T/3,
    phi_section = (0, 0, rot(tr C 1 - C)),                C = L 1 - d d^T / L,

hence ``dphi/dr_o = rho (A_r phi_rod + (A k)_r phi_section)`` with ``A_r =
2 pi t``, ``(A k)_r = A_r k + A (r_o + r_i)/2`` and ``dphi/dt = rho (A_t
phi_rod + (A k)_t phi_section)`` with ``A_t = 2 pi r_i``, ``(A k)_t = A_t
k - A r_i / 2``; the frame derivative goes through ``(a, b)`` as for the rod
(``dC = (u . dd) 1 - (dd d^T + d dd^T)/L + d d^T (u . dd)/L^2``).

The base body holds the trunk and the point masses on the base's children
(no tubes), as in the point-mass/rod rule.

Tubes are grouped (:class:`TubeGroup`): a group's links share ``r_o`` and
``t``, each fixed or a design variable with bounds (the rule's own
variables, :attr:`TubeRule.parameter_names`: ``<group>.outer_radius``,
``<group>.wall_thickness``, group order); links in no group have the rule's
default radius and thickness (fixed).

For the strength rows (:mod:`codesign_nlp.nlp.strength`) the rule gives the
bending factor ``s = c / I_area`` of every link (``c = r_o``, ``I_area =
pi/4 (r_o^4 - r_i^4)``) and its derivative (``ds/dr_o = 1/I - r_o pi (r_o^3
- r_i^3) / I^2``, ``ds/dt = -r_o pi r_i^3 / I^2``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np
import pinocchio as pin

from codesign_nlp.exceptions import DesignError
from codesign_nlp.model.design import Design
from codesign_nlp.model.design_rules import (
    N_PARAMETERS,
    DesignRule,
    PointMassRodRule,
    _position_twist_jacobian,
    _rod_parameters,
    _rod_position_jacobian,
    _rotational_parameters,
    _second_moment_to_inertia,
)

__all__ = [
    "TUBE_QUANTITIES",
    "TubeGroup",
    "TubeLink",
    "TubeRule",
]

TUBE_QUANTITIES = ("outer_radius", "wall_thickness")
"""The two section quantities of a tube [m], in the order of a group's variables."""

_ZERO_LENGTH = 1e-9  # [m]
_EYE3 = np.eye(3)
_DD = np.hstack([-_EYE3, _EYE3])  # (3, 6): dd = db - da for the columns (da, db)


def _check_section(what: str, outer_radius: float, wall_thickness: float) -> None:
    if not (np.isfinite(outer_radius) and outer_radius > 0.0):
        raise DesignError(f"{what}: outer_radius must be > 0 m, got {outer_radius}")
    if not (np.isfinite(wall_thickness) and wall_thickness > 0.0):
        raise DesignError(f"{what}: wall_thickness must be > 0 m, got {wall_thickness}")
    if wall_thickness >= outer_radius:
        raise DesignError(f"{what}: wall_thickness {wall_thickness} m must be < outer_radius {outer_radius} m")


@dataclass(frozen=True)
class TubeGroup:
    """Links sharing one tube section.

    Attributes:
        name: Names the group's design variables.
        frames: The links, each named by its child frame (the link runs from
            that frame's parent joint to it).
        outer_radius, wall_thickness: Fixed values, or initial values of the
            variables [m] (``0 < t < r_o``).
        outer_radius_bounds, wall_thickness_bounds: ``(lower, upper)`` [m]
            making the quantity a design variable, or None (fixed).
    """

    name: str
    frames: tuple[str, ...]
    outer_radius: float
    wall_thickness: float
    outer_radius_bounds: tuple[float, float] | None = None
    wall_thickness_bounds: tuple[float, float] | None = None

    def bounds(self, quantity: str) -> tuple[float, float] | None:
        """The bounds of ``outer_radius`` or ``wall_thickness`` (None: fixed)."""
        return self.outer_radius_bounds if quantity == "outer_radius" else self.wall_thickness_bounds

    def value(self, quantity: str) -> float:
        """The given value of ``outer_radius`` or ``wall_thickness`` [m]."""
        return self.outer_radius if quantity == "outer_radius" else self.wall_thickness


@dataclass(frozen=True)
class TubeLink:
    """One tube of a design at the rule's current values.

    Attributes:
        joint: The joint whose body carries it (its root).
        child: Its end frame.
        outer_radius, wall_thickness: [m].
        variables: Indices in the rule's variables of (r_o, t), -1 where fixed.
    """

    joint: str
    child: str
    outer_radius: float
    wall_thickness: float
    variables: tuple[int, int]

    @property
    def inner_radius(self) -> float:
        """``r_i = r_o - t`` [m]."""
        return self.outer_radius - self.wall_thickness

    def area(self) -> tuple[float, float, float]:
        """``A = pi (r_o^2 - r_i^2)`` [m^2] and ``(dA/dr_o, dA/dt)``."""
        ro, ri = self.outer_radius, self.inner_radius
        return np.pi * (ro * ro - ri * ri), 2.0 * np.pi * self.wall_thickness, 2.0 * np.pi * ri

    def area_spread(self) -> tuple[float, float, float]:
        """``A k`` with ``k = (r_o^2 + r_i^2)/4`` [m^4] and its derivatives ``(d/dr_o, d/dt)``."""
        ro, ri = self.outer_radius, self.inner_radius
        A, A_r, A_t = self.area()
        k = 0.25 * (ro * ro + ri * ri)
        return A * k, A_r * k + A * 0.5 * (ro + ri), A_t * k - A * 0.5 * ri

    def bending_factor(self) -> tuple[float, float, float]:
        """``s = r_o / I_area`` [m^-3], ``I_area = pi/4 (r_o^4 - r_i^4)``, and ``(ds/dr_o, ds/dt)``."""
        ro, ri = self.outer_radius, self.inner_radius
        I = 0.25 * np.pi * (ro**4 - ri**4)
        I_r, I_t = np.pi * (ro**3 - ri**3), np.pi * ri**3
        return ro / I, 1.0 / I - ro * I_r / I**2, -ro * I_t / I**2

    def bending_factor_hessian(self) -> np.ndarray:
        """(2, 2) second derivatives of ``s = r_o / I_area`` in ``(r_o, t)`` [m^-5].

        With ``I_r = pi (r_o^3 - r_i^3)``, ``I_t = pi r_i^3``, ``I_rr = 3 pi (r_o^2 - r_i^2)``, ``I_rt = 3 pi
        r_i^2``, ``I_tt = -3 pi r_i^2``: ``s_rr = -2 I_r/I^2 + 2 r_o I_r^2/I^3 - r_o I_rr/I^2``, ``s_rt = -I_t/I^2 -
        r_o I_rt/I^2 + 2 r_o I_r I_t/I^3``, ``s_tt = -r_o I_tt/I^2 + 2 r_o I_t^2/I^3``.
        """
        ro, ri = self.outer_radius, self.inner_radius
        I = 0.25 * np.pi * (ro**4 - ri**4)
        I_r, I_t = np.pi * (ro**3 - ri**3), np.pi * ri**3
        I_rr, I_rt, I_tt = 3.0 * np.pi * (ro**2 - ri**2), 3.0 * np.pi * ri**2, -3.0 * np.pi * ri**2
        s_rr = -2.0 * I_r / I**2 + 2.0 * ro * I_r**2 / I**3 - ro * I_rr / I**2
        s_rt = -I_t / I**2 - ro * I_rt / I**2 + 2.0 * ro * I_r * I_t / I**3
        s_tt = -ro * I_tt / I**2 + 2.0 * ro * I_t**2 / I**3
        return np.array([[s_rr, s_rt], [s_rt, s_tt]])


def _section_parameters(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """phi_section (10,) of ``C = L 1 - d d^T / L`` (mass and first moment zero)."""
    d = b - a
    L = np.linalg.norm(d)
    out = np.zeros(N_PARAMETERS)
    out[4:] = _rotational_parameters(_second_moment_to_inertia(L * _EYE3 - np.outer(d, d) / L))
    return out


def _section_position_jacobian(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(10, 6) d phi_section / d(a, b): ``dC = (u . dd) 1 - (dd d^T + d dd^T)/L + d d^T (u . dd)/L^2``."""
    d = b - a
    L = np.linalg.norm(d)
    u = d / L
    du = u @ _DD  # (6,) u . dd per column
    M = _DD.T[:, :, None] * d[None, None, :]  # (6, 3, 3) dd d^T
    dC = du[:, None, None] * _EYE3 - (M + np.swapaxes(M, -1, -2)) / L + du[:, None, None] * np.outer(d, d) / L**2
    out = np.zeros((N_PARAMETERS, 6))
    out[4:] = _rotational_parameters(_second_moment_to_inertia(dC)).T
    return out


class TubeRule(DesignRule):
    """Point-mass motors and thick-walled tube links of a material density (module docstring).

    Args:
        point_masses: frame name -> mass [kg] at its origin (motors as point
            masses; frames left out carry none).
        density: Material density rho [kg/m^3] (> 0).
        outer_radius, wall_thickness: Section of every link in no group [m].
        groups: The :class:`TubeGroup` records (a link in at most one).
        base_inertia: Trunk inertia in the base frame (None: no trunk).
        values: The rule's variables (None: the groups' given values).

    Raises:
        DesignError: a non-positive density, radius or thickness, a thickness
            >= the radius (at a value or over the bounds), bounds that do not
            hold the value, a link in two groups, or (when evaluated) a group
            frame that does not exist or hangs on the base, or a zero-length
            tube.
    """

    def __init__(self, point_masses: Mapping[str, float], density: float, outer_radius: float,
                 wall_thickness: float, groups: Sequence[TubeGroup] = (), base_inertia: pin.Inertia | None = None,
                 values: np.ndarray | None = None):
        density = float(density)
        if not (np.isfinite(density) and density > 0.0):
            raise DesignError(f"density must be > 0 kg/m^3, got {density}")
        _check_section("tube default", float(outer_radius), float(wall_thickness))
        self.masses = PointMassRodRule(point_masses, 0.0, base_inertia)  # motors and trunk
        self.point_masses = self.masses.point_masses
        self.trunk_inertia = self.masses.trunk_inertia
        self.density = density
        self.outer_radius = float(outer_radius)
        self.wall_thickness = float(wall_thickness)
        self.groups = tuple(groups)
        self._group_of: dict[str, int] = {}
        names, lower, upper, initial, self._slots = [], [], [], [], []
        for g, group in enumerate(self.groups):
            _check_section(f"tube group '{group.name}'", group.outer_radius, group.wall_thickness)
            for frame in group.frames:
                if frame in self._group_of:
                    raise DesignError(f"link '{frame}' is in tube groups '{self.groups[self._group_of[frame]].name}' "
                                      f"and '{group.name}'")
                self._group_of[frame] = g
            for quantity in TUBE_QUANTITIES:
                bounds = group.bounds(quantity)
                if bounds is None:
                    continue
                lo, hi = float(bounds[0]), float(bounds[1])
                value = group.value(quantity)
                if not (0.0 < lo <= value <= hi and np.isfinite(hi)):
                    raise DesignError(f"tube group '{group.name}': {quantity} bounds must satisfy 0 < lower <= "
                                      f"{value} <= upper, got [{lo}, {hi}]")
                names.append(f"{group.name}.{quantity}")
                lower.append(lo)
                upper.append(hi)
                initial.append(value)
                self._slots.append((g, quantity))
            r_lo = group.outer_radius_bounds[0] if group.outer_radius_bounds else group.outer_radius
            t_hi = group.wall_thickness_bounds[1] if group.wall_thickness_bounds else group.wall_thickness
            if t_hi >= r_lo:
                raise DesignError(f"tube group '{group.name}': the largest wall_thickness {t_hi} m must be < the "
                                  f"smallest outer_radius {r_lo} m (an inner radius > 0 everywhere in the bounds)")
        self._names = tuple(names)
        self._lower = np.asarray(lower, dtype=float)
        self._upper = np.asarray(upper, dtype=float)
        self._values = np.asarray(initial if values is None else values, dtype=float).ravel()
        if self._values.size != len(names):
            raise DesignError(f"TubeRule has {len(names)} design variables, got {self._values.size} values")
        for (g, quantity), value in zip(self._slots, self._values):
            if not np.isfinite(value) or value <= 0.0:
                raise DesignError(f"tube group '{self.groups[g].name}': {quantity} must be > 0 m, got {value}")

    def __repr__(self) -> str:
        return (f"TubeRule(density={self.density}, groups={[g.name for g in self.groups]}, "
                f"values={dict(zip(self._names, self._values.tolist()))})")

    # --------------------------------------------------- own variables
    @property
    def parameter_names(self) -> tuple[str, ...]:
        """``<group>.outer_radius`` / ``<group>.wall_thickness`` of the variable quantities, group order."""
        return self._names

    @property
    def parameter_values(self) -> np.ndarray:
        """(n_parameters,) current values [m]."""
        return self._values.copy()

    @property
    def parameter_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """``(lower, upper)`` [m]."""
        return self._lower.copy(), self._upper.copy()

    def with_parameters(self, values: np.ndarray) -> "TubeRule":
        """The rule at other values of its variables (same groups, masses and density)."""
        values = np.asarray(values, dtype=float).ravel()
        if values.size != len(self._names):
            raise DesignError(f"TubeRule has {len(self._names)} design variables, got {values.size} values")
        return TubeRule(self.point_masses, self.density, self.outer_radius, self.wall_thickness, self.groups,
                        self.trunk_inertia, values)

    # ----------------------------------------------------------- links
    def _section(self, g: int) -> tuple[float, float, tuple[int, int]]:
        """(r_o, t, variable indices) of group g at the current values."""
        group = self.groups[g]
        out = {"outer_radius": (group.outer_radius, -1), "wall_thickness": (group.wall_thickness, -1)}
        for k, (slot_group, quantity) in enumerate(self._slots):
            if slot_group == g:
                out[quantity] = (float(self._values[k]), k)
        (ro, vr), (t, vt) = out["outer_radius"], out["wall_thickness"]
        _check_section(f"tube group '{group.name}'", ro, t)
        return ro, t, (vr, vt)

    def links(self, design: Design) -> tuple[TubeLink, ...]:
        """Every tube (joint -> child frame), in joint order then child order, at the current values."""
        for frame in self._group_of:
            if frame not in design:
                raise DesignError(f"tube group '{self.groups[self._group_of[frame]].name}': frame '{frame}' "
                                  f"does not exist (frames: {list(design.names)})")
            parent = design[frame].parent
            if parent is None or design[parent].kind != "joint":
                raise DesignError(f"tube group '{self.groups[self._group_of[frame]].name}': frame '{frame}' does "
                                  "not hang directly on a joint (tubes run from a joint to its child frames)")
        sections = [self._section(g) for g in range(len(self.groups))]
        out = []
        for joint in design.joint_names:
            for child in design.children(joint):
                g = self._group_of.get(child)
                ro, t, variables = (self.outer_radius, self.wall_thickness, (-1, -1)) if g is None else sections[g]
                if np.linalg.norm(design[child].position - design[joint].position) < _ZERO_LENGTH:
                    raise DesignError(f"tube '{joint}->{child}' has zero length (its mass rho A L has no derivative)")
                out.append(TubeLink(joint, child, ro, t, variables))
        return tuple(out)

    def link_masses(self, design: Design) -> dict[str, float]:
        """Child frame -> tube mass ``rho A L`` [kg]."""
        return {
            link.child: self.density * link.area()[0]
            * float(np.linalg.norm(design[link.child].position - design[link.joint].position))
            for link in self.links(design)
        }

    # ------------------------------------------------------ inertias
    def link_inertias(self, design: Design) -> np.ndarray:
        """(n_joints, 10) point masses at child frames + tubes, base frame (module docstring)."""
        out = self.masses.link_inertias(design)
        row = {name: i for i, name in enumerate(design.joint_names)}
        for link in self.links(design):
            a, b = design[link.joint].position, design[link.child].position
            A, Ak = link.area()[0], link.area_spread()[0]
            out[row[link.joint]] += _rod_parameters(self.density * A, a, b) + self.density * Ak * _section_parameters(a, b)
        return out

    def link_inertias_derivative(self, design: Design) -> np.ndarray:
        """(n_joints, 10, 6 n_frames) D = d phi / d eta through the tube end points (eq. A.2.10)."""
        D = self.masses.link_inertias_derivative(design)
        row = {name: i for i, name in enumerate(design.joint_names)}
        for link in self.links(design):
            i, j, c = row[link.joint], design.index(link.joint), design.index(link.child)
            a, b = design[link.joint].position, design[link.child].position
            A, Ak = link.area()[0], link.area_spread()[0]
            J = _rod_position_jacobian(self.density * A, a, b) + self.density * Ak * _section_position_jacobian(a, b)
            D[i, :, 6 * j : 6 * j + 6] += J[:, :3] @ _position_twist_jacobian(a)
            D[i, :, 6 * c : 6 * c + 6] += J[:, 3:] @ _position_twist_jacobian(b)
        return D

    def link_inertias_parameter_derivative(self, design: Design) -> np.ndarray:
        """(n_joints, 10, n_parameters) d phi / d(r_o, t) of the variable sections (module docstring)."""
        D = np.zeros((len(design.joint_names), N_PARAMETERS, len(self._names)))
        row = {name: i for i, name in enumerate(design.joint_names)}
        for link in self.links(design):
            a, b = design[link.joint].position, design[link.child].position
            rod, section = _rod_parameters(1.0, a, b), _section_parameters(a, b)
            _, *dA = link.area()
            _, *dAk = link.area_spread()
            for k in range(2):
                if link.variables[k] >= 0:
                    D[row[link.joint], :, link.variables[k]] += self.density * (dA[k] * rod + dAk[k] * section)
        return D

    def base_inertia(self, design: Design) -> np.ndarray:
        """(10,) trunk + point masses of the base's children (no tubes)."""
        return self.masses.base_inertia(design)

    def base_inertia_derivative(self, design: Design) -> np.ndarray:
        """(10, 6 n_frames) derivative of :meth:`base_inertia`."""
        return self.masses.base_inertia_derivative(design)

    # ------------------------------------------------------ strength
    def bending_factor_hessians(self, design: Design) -> np.ndarray:
        """(n_links, n_parameters, n_parameters) second derivatives of every tube's ``s`` in the rule's variables."""
        links = self.links(design)
        out = np.zeros((len(links), len(self._names), len(self._names)))
        for l, link in enumerate(links):
            H = link.bending_factor_hessian()
            for a in range(2):
                for b in range(2):
                    if link.variables[a] >= 0 and link.variables[b] >= 0:
                        out[l, link.variables[a], link.variables[b]] += H[a, b]
        return out

    def bending_factors(self, design: Design) -> tuple[np.ndarray, np.ndarray]:
        """``s = r_o / I_area`` per link of :meth:`links` (n_links,) [m^-3] and ds/dp (n_links, n_parameters)."""
        links = self.links(design)
        s = np.zeros(len(links))
        ds = np.zeros((len(links), len(self._names)))
        for l, link in enumerate(links):
            s[l], *d = link.bending_factor()
            for k in range(2):
                if link.variables[k] >= 0:
                    ds[l, link.variables[k]] += d[k]
        return s, ds
