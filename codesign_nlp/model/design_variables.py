"""Reduced design variables xi mapped linearly to frame perturbations.

The full design change is a twist ``eta_k = (v, w)`` (base frame) per frame,
``T_k <- exp(eta_k) T_k`` (thesis eq. 3.2.7). Problems optimise only a few
named quantities xi (a coordinate of a motor, a link length, a whole frame),
tied left-right where the robot is symmetric. Each variable contributes a
fixed twist per unit change to the frames it moves, so that::

    eta = B (xi - xi0),    T_k(xi) = exp(eta_k) T_k(design0),

with ``B`` of shape (6 n_frames, n_xi) (rows stacked 6 per frame in
``Design.names`` order). The map is exact, not only to first order: a
translation variable moves its frames by exactly ``xi - xi0`` metres, a
link-length variable makes its link exactly ``xi`` long (as long as no other
variable moves the same frames differently).

Mirror ties use the reflection M through the base's x-z plane (y -> -y): the
mirror frame gets ``mirror_twist(eta)`` (so that its new pose is
``M exp(eta) M T'``) and a design symmetric under M stays symmetric.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Iterable, Sequence

import numpy as np
import pinocchio as pin

from codesign_nlp.model.design import Design
from codesign_nlp.exceptions import DesignError, InputShapeError
from codesign_nlp.model.spatial import MIRROR_XZ, Ad, exp6, mirror_twist

__all__ = [
    "DesignParametrization",
    "DesignVariable",
    "FramePerturbation",
    "FrameTranslation",
    "LinkLength",
]

AXES = ("x", "y", "z")
TWIST_COMPONENTS = ("vx", "vy", "vz", "wx", "wy", "wz")
_MIRROR_TOLERANCE = 1e-6  # [m] and [-]: how close a mirror frame must be to the reflected frame


@dataclass(frozen=True)
class _Column:
    """One scalar design variable: its name, value, bounds and twist per unit."""

    name: str
    initial: float
    lower: float
    upper: float
    twists: dict  # frame name -> (6,) twist per unit of xi


class DesignVariable:
    """Base class of the design-variable kinds.

    Subclasses are frozen dataclasses that expand, on a given initial design,
    into one or more scalar variables (:meth:`columns`).
    """

    def columns(self, design: Design) -> list[_Column]:  # pragma: no cover - interface
        """Scalar variables (name, initial value, bounds, twists per unit) on ``design``."""
        raise NotImplementedError

    @property
    def label(self) -> str:  # pragma: no cover - interface
        """Name used in error messages."""
        raise NotImplementedError


def _frame_or_error(design: Design, name: str, what: str) -> None:
    if name not in design:
        raise DesignError(f"{what}: frame '{name}' does not exist (frames: {list(design.names)})")


def _check_mirror_frame(design: Design, frame: str, mirror: str, what: str) -> None:
    """The mirror frame must exist and be the reflection of ``frame`` through the x-z plane.

    Positions: ``p' = M p``. Joint axes: ``z'`` parallel to ``M z`` (either
    sign: the sign only fixes the meaning of the joint angle).
    """
    if mirror not in design:
        raise DesignError(f"{what}: mirror frame '{mirror}' does not exist")
    if mirror == frame:
        raise DesignError(f"{what}: frame '{frame}' cannot be its own mirror")
    f, m = design[frame], design[mirror]
    if f.kind != m.kind:
        raise DesignError(f"{what}: mirror frame '{mirror}' is of kind '{m.kind}', '{frame}' of kind '{f.kind}'")
    gap = np.linalg.norm(m.position - MIRROR_XZ @ f.position)
    if gap > _MIRROR_TOLERANCE:
        raise DesignError(
            f"{what}: frame '{mirror}' is not the mirror image of '{frame}' "
            f"(position {m.position} vs reflected {MIRROR_XZ @ f.position})"
        )
    if f.kind == "joint" and np.linalg.norm(np.cross(m.axis, MIRROR_XZ @ f.axis)) > _MIRROR_TOLERANCE:
        raise DesignError(
            f"{what}: joint '{mirror}' is not the mirror image of '{frame}' "
            f"(axis {m.axis} vs reflected {MIRROR_XZ @ f.axis})"
        )


def _check_mirror_subtree(design: Design, frame: str, mirror: str, what: str) -> None:
    """The frames below ``mirror`` must be the reflections of those below ``frame``."""
    ours = [design[n].position for n in design.descendants(frame)]
    theirs = [design[n].position for n in design.descendants(mirror)]
    if len(ours) != len(theirs):
        raise DesignError(f"{what}: '{mirror}' has {len(theirs)} frames below it, '{frame}' has {len(ours)}")
    for p in ours:
        if not any(np.linalg.norm(q - MIRROR_XZ @ p) <= _MIRROR_TOLERANCE for q in theirs):
            raise DesignError(f"{what}: the frames below '{mirror}' are not the mirror image of those below '{frame}'")


def _scalar_bound(value: float, what: str, which: str) -> float:
    try:
        out = float(value)
    except (TypeError, ValueError):
        raise DesignError(f"{what}: {which} bound must be a number, got {value!r}") from None
    if np.isnan(out):
        raise DesignError(f"{what}: {which} bound is NaN")
    return out


@dataclass(frozen=True)
class FrameTranslation(DesignVariable):
    """One coordinate of a frame's origin along a base-frame axis.

    The value is the coordinate p[axis] [m] of ``frame``; changing it by dxi
    translates the frame (and, with ``move_descendants``, every frame below
    it) by ``dxi e_axis``: twist ``(e_axis, 0)`` per unit. The mirror frame
    (and its descendants) translates by the reflection ``M e_axis``.

    Attributes:
        frame: Frame to move.
        axis: ``"x"``, ``"y"`` or ``"z"`` of the base frame.
        lower: Lower bound of the coordinate [m].
        upper: Upper bound of the coordinate [m].
        mirror: Frame tied by the x-z plane reflection (or None).
        move_descendants: Move the frames below ``frame`` as well.
        name: Variable name (default ``"position_<axis>:<frame>"``).
    """

    frame: str
    axis: str
    lower: float
    upper: float
    mirror: str | None = None
    move_descendants: bool = False
    name: str | None = None

    @property
    def label(self) -> str:
        return self.name or f"position_{self.axis}:{self.frame}"

    def columns(self, design: Design) -> list[_Column]:
        what = f"design variable '{self.label}'"
        _frame_or_error(design, self.frame, what)
        if self.axis not in AXES:
            raise DesignError(f"{what}: axis must be one of {AXES}, got {self.axis!r}")
        k = AXES.index(self.axis)
        twist = np.zeros(6)
        twist[k] = 1.0
        moved = [self.frame] + (list(design.descendants(self.frame)) if self.move_descendants else [])
        twists = {f: twist for f in moved}
        if self.mirror is not None:
            _check_mirror_frame(design, self.frame, self.mirror, what)
            mirrored = [self.mirror]
            if self.move_descendants:
                _check_mirror_subtree(design, self.frame, self.mirror, what)
                mirrored += list(design.descendants(self.mirror))
            overlap = set(moved) & set(mirrored)
            if overlap:
                raise DesignError(f"{what}: frames {sorted(overlap)} would be moved both directly and as mirror")
            twists.update({f: mirror_twist(twist) for f in mirrored})
        initial = float(design[self.frame].position[k])
        return [_Column(self.label, initial, _scalar_bound(self.lower, what, "lower"),
                        _scalar_bound(self.upper, what, "upper"), twists)]


@dataclass(frozen=True)
class LinkLength(DesignVariable):
    """Length of the link from ``parent`` to its direct child ``child`` [m].

    The value is ``|p_child - p_parent|``; changing it by dxi translates
    ``child`` and every frame below it by ``dxi u`` along the initial link
    direction ``u = (p_child - p_parent) / |p_child - p_parent|``, so the link
    length changes by exactly dxi. A mirror link ``(parent', child')`` moves
    along ``M u``.

    Attributes:
        parent: Frame at the start of the link (a joint or the base).
        child: Frame at the end (its parent must be ``parent``).
        lower: Lower bound of the length [m], > 0.
        upper: Upper bound of the length [m].
        mirror: ``(parent', child')`` of the tied mirror link (or None).
        name: Variable name (default ``"length:<parent>-><child>"``).
    """

    parent: str
    child: str
    lower: float
    upper: float
    mirror: tuple[str, str] | None = None
    name: str | None = None

    @property
    def label(self) -> str:
        return self.name or f"length:{self.parent}->{self.child}"

    @staticmethod
    def _direction(design: Design, parent: str, child: str, what: str) -> tuple[float, np.ndarray]:
        _frame_or_error(design, parent, what)
        _frame_or_error(design, child, what)
        if design[child].parent != parent:
            raise DesignError(
                f"{what}: frame '{child}' hangs on '{design[child].parent}', not on '{parent}' "
                "(a link joins a frame to its direct parent)"
            )
        d = design[child].position - design[parent].position
        length = float(np.linalg.norm(d))
        if length < _MIRROR_TOLERANCE:
            raise DesignError(f"{what}: link '{parent}->{child}' has zero length, so no direction to stretch along")
        return length, d / length

    def columns(self, design: Design) -> list[_Column]:
        what = f"design variable '{self.label}'"
        length, u = self._direction(design, self.parent, self.child, what)
        lower = _scalar_bound(self.lower, what, "lower")
        upper = _scalar_bound(self.upper, what, "upper")
        if lower <= 0.0:
            raise DesignError(f"{what}: lower bound of a length must be > 0 m, got {lower}")
        twist = np.concatenate([u, np.zeros(3)])
        moved = [self.child, *design.descendants(self.child)]
        twists = {f: twist for f in moved}
        if self.mirror is not None:
            if len(self.mirror) != 2:
                raise DesignError(f"{what}: mirror must be a (parent, child) pair, got {self.mirror!r}")
            mirror_parent, mirror_child = self.mirror
            for ours, theirs in ((self.parent, mirror_parent), (self.child, mirror_child)):
                if ours != theirs:
                    _check_mirror_frame(design, ours, theirs, what)
            self._direction(design, mirror_parent, mirror_child, what)
            _check_mirror_subtree(design, self.child, mirror_child, what)
            mirrored = [mirror_child, *design.descendants(mirror_child)]
            overlap = set(moved) & set(mirrored)
            if overlap:
                raise DesignError(f"{what}: frames {sorted(overlap)} would be moved both directly and as mirror")
            twists.update({f: mirror_twist(twist) for f in mirrored})
        return [_Column(self.label, length, lower, upper, twists)]


@dataclass(frozen=True)
class FramePerturbation(DesignVariable):
    """The full twist eta = (v, w) of one frame: six variables, starting at 0.

    Attributes:
        frame: Frame to move (alone: its children stay where they are).
        lower: Lower bounds of (v [m], w [rad]): a scalar or a 6-vector, <= 0.
        upper: Upper bounds: a scalar or a 6-vector, >= 0.
        mirror: Frame moved by ``mirror_twist(eta)`` (or None).
        name: Prefix of the six names (default ``"eta:<frame>"``); the
            variables are ``"<name>[vx]"``, ..., ``"<name>[wz]"``.
    """

    frame: str
    lower: float | Sequence[float]
    upper: float | Sequence[float]
    mirror: str | None = None
    name: str | None = None

    @property
    def label(self) -> str:
        return self.name or f"eta:{self.frame}"

    def columns(self, design: Design) -> list[_Column]:
        what = f"design variable '{self.label}'"
        _frame_or_error(design, self.frame, what)
        bounds = []
        for which, value in (("lower", self.lower), ("upper", self.upper)):
            try:
                b = np.broadcast_to(np.asarray(value, dtype=float), (6,)).copy()
            except (TypeError, ValueError):
                raise DesignError(f"{what}: {which} bound must be a scalar or a 6-vector, got {value!r}") from None
            if np.isnan(b).any():
                raise DesignError(f"{what}: {which} bound holds NaN")
            bounds.append(b)
        if self.mirror is not None:
            _check_mirror_frame(design, self.frame, self.mirror, what)
        out = []
        for k, component in enumerate(TWIST_COMPONENTS):
            twist = np.zeros(6)
            twist[k] = 1.0
            twists = {self.frame: twist}
            if self.mirror is not None:
                twists[self.mirror] = mirror_twist(twist)
            out.append(_Column(f"{self.label}[{component}]", 0.0, bounds[0][k], bounds[1][k], twists))
        return out


class DesignParametrization:
    """Named design variables xi with bounds and the linear map eta = B (xi - xi0).

    Args:
        design0: The initial design (defines xi0 and B).
        variables: Design variables (:class:`FrameTranslation`,
            :class:`LinkLength`, :class:`FramePerturbation`).

    Raises:
        DesignError: a frame that does not exist, lower > upper, an initial
            value outside its bounds, a mirror frame that does not exist or is
            not a mirror image, or two variables with the same name (the
            message names the variable).
    """

    def __init__(self, design0: Design, variables: Iterable[DesignVariable]):
        self.design0 = design0
        self.variables: tuple[DesignVariable, ...] = tuple(variables)
        columns: list[_Column] = []
        for variable in self.variables:
            if not isinstance(variable, DesignVariable):
                raise DesignError(f"not a design variable: {variable!r}")
            columns.extend(variable.columns(design0))
        seen = set()
        for column in columns:
            if column.name in seen:
                raise DesignError(f"design variable '{column.name}' is defined twice")
            seen.add(column.name)
            if column.lower > column.upper:
                raise DesignError(
                    f"design variable '{column.name}': lower bound {column.lower} > upper bound {column.upper}"
                )
            if not column.lower <= column.initial <= column.upper:
                raise DesignError(
                    f"design variable '{column.name}': initial value {column.initial:.6g} is outside "
                    f"its bounds [{column.lower}, {column.upper}]"
                )
        n_frames = len(design0.names)
        B = np.zeros((6 * n_frames, len(columns)))
        for j, column in enumerate(columns):
            for frame, twist in column.twists.items():
                k = design0.index(frame)
                B[6 * k : 6 * k + 6, j] += twist
        self._B = B
        self._names = tuple(c.name for c in columns)
        self._initial = np.array([c.initial for c in columns], dtype=float)
        self._lower = np.array([c.lower for c in columns], dtype=float)
        self._upper = np.array([c.upper for c in columns], dtype=float)
        self._moved_frames = tuple(
            k for k in range(n_frames) if np.abs(B[6 * k : 6 * k + 6]).max(initial=0.0) > 0.0
        )
        for array in (self._B, self._initial, self._lower, self._upper):
            array.setflags(write=False)

    def __repr__(self) -> str:
        return f"DesignParametrization(n_variables={self.n_variables}, names={list(self._names)})"

    # ------------------------------------------------------------- attributes
    @property
    def names(self) -> tuple[str, ...]:
        """Variable names, in xi order."""
        return self._names

    @property
    def n_variables(self) -> int:
        """Number of scalar design variables n_xi."""
        return len(self._names)

    @property
    def initial(self) -> np.ndarray:
        """(n_xi,) values xi0 on the initial design ([m] for positions and lengths)."""
        return self._initial

    @property
    def lower(self) -> np.ndarray:
        """(n_xi,) lower bounds."""
        return self._lower

    @property
    def upper(self) -> np.ndarray:
        """(n_xi,) upper bounds."""
        return self._upper

    @property
    def B(self) -> np.ndarray:
        """(6 n_frames, n_xi) twist per unit of each variable, rows in ``Design.names`` order."""
        return self._B

    def index(self, name: str) -> int:
        """Position of a variable in xi."""
        try:
            return self._names.index(name)
        except ValueError:
            raise DesignError(f"design variable '{name}' does not exist (variables: {list(self._names)})") from None

    # ---------------------------------------------------------------- mapping
    def _checked(self, xi: np.ndarray) -> np.ndarray:
        xi = np.asarray(xi, dtype=float)
        if xi.shape != (self.n_variables,):
            raise InputShapeError(f"xi must have shape ({self.n_variables},), got {xi.shape}")
        if not np.all(np.isfinite(xi)):
            raise InputShapeError("xi holds NaN or inf")
        return xi

    def eta(self, xi: np.ndarray) -> np.ndarray:
        """(6 n_frames,) stacked twists ``eta = B (xi - xi0)`` [m, rad]."""
        return self._B @ (self._checked(xi) - self._initial)

    def design(self, xi: np.ndarray) -> Design:
        """The design ``T_k(xi) = exp(eta_k) T_k(design0)`` (exact, eq. 3.2.7)."""
        eta = self.eta(xi)
        names = self.design0.names
        return self.design0.perturbed({names[k]: eta[6 * k : 6 * k + 6] for k in self._moved_frames})

    def eta_jacobian(self, xi: np.ndarray) -> np.ndarray:
        """(6 n_frames, n_xi) left-trivialised derivative ``(dT_k/dxi) T_k^-1``.

        Per frame: ``Ad(exp(eta_k)) Jr(eta_k) B_k`` with Jr = ``pin.Jexp6`` the
        right Jacobian of exp (``exp(eta + d) = exp(eta) exp(Jr d + o(d))``), so
        that ``T_k(xi + dxi) = exp(J_k dxi) T_k(xi)`` to first order. Equal to
        B at xi0, and to B everywhere for translation-only variables.
        """
        eta = self.eta(xi)
        J = np.zeros_like(self._B)
        for k in self._moved_frames:
            block = slice(6 * k, 6 * k + 6)
            eta_k = eta[block]
            left_jacobian = Ad(exp6(eta_k)) @ pin.Jexp6(pin.Motion(eta_k))
            J[block] = left_jacobian @ self._B[block]
        return J
