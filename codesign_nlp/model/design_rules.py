"""Design rules: link inertias as functions of the design (thesis 3.2.4, A.2).

A *design rule* says how the inertial parameters of the bodies change when the
design frames move. In the Kwon-Choi-Park view used by the dynamics (see
``docs/conventions.md``) the inertia of the body moved by joint i is written
in the base frame at the zero configuration, as Pinocchio's 10 dynamic
parameters (thesis eq. A.2.4, reordered)::

    phi_i = [m, m c_x, m c_y, m c_z, I_xx, I_xy, I_yy, I_xz, I_yz, I_zz]

(units kg, kg m, kg m^2; rotational inertia about the base origin). Every
rule gives ``Phi = (phi_1, ..., phi_n)`` in ``Design.joint_names`` order and
its derivative ``D = dPhi/deta`` (thesis eq. 3.2.20), where ``eta`` stacks a
twist ``(v, w)`` (base frame) per frame in ``Design.names`` order and moves the
frames by ``T <- exp(eta) T`` (eq. 3.2.7); a point p attached to a frame
moves by ``dp = v + w x p`` (eq. A.2.10, reordered).

Two rules:

* :class:`PointMassRodRule` (thesis appendix A.2): point masses (motors) at
  frames plus thin rods between a joint and its child frames.
* :class:`ModelInertiaRule`: the inertias of an existing model, carried
  rigidly by their joint frames.
"""

from __future__ import annotations

import abc
from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np
import pinocchio as pin

from codesign_nlp.model.design import Design
from codesign_nlp.exceptions import DesignError
from codesign_nlp.model.inertia import inertia_from_parameters
from codesign_nlp.model.spatial import hat3

__all__ = [
    "DesignRule",
    "ModelInertiaRule",
    "PointMassRodRule",
]

N_PARAMETERS = 10
_ZERO_LENGTH = 1e-9  # [m]: rods shorter than this have no derivative of their length
_SYM_INDEX = ((0, 0), (0, 1), (1, 1), (0, 2), (1, 2), (2, 2))  # Pinocchio's I_xx, I_xy, I_yy, I_xz, I_yz, I_zz
_SYM_ROWS = np.array([i for i, _ in _SYM_INDEX])
_SYM_COLS = np.array([j for _, j in _SYM_INDEX])
_SYM_FLAT = 3 * _SYM_ROWS + _SYM_COLS  # the same entries of the row-major flattened 3 x 3 matrix
_EYE3 = np.eye(3)
_ROD_DA = np.vstack([_EYE3, np.zeros((3, 3))])  # (6, 3) da of the columns (a, b) of the rod derivative
_ROD_DB = np.vstack([np.zeros((3, 3)), _EYE3])
_ROD_DD = _ROD_DB - _ROD_DA


# ------------------------------------------------------------------ helpers
def _rotational_parameters(inertia: np.ndarray) -> np.ndarray:
    """(..., 3, 3) symmetric matrices -> (..., 6) [I_xx, I_xy, I_yy, I_xz, I_yz, I_zz]."""
    inertia = np.asarray(inertia)
    return inertia.reshape(inertia.shape[:-2] + (9,))[..., _SYM_FLAT]


def _second_moment_to_inertia(S: np.ndarray) -> np.ndarray:
    """Rotational inertia ``tr(S) 1 - S`` of a second moment ``S = sum m x x^T``."""
    trace = S[..., 0, 0] + S[..., 1, 1] + S[..., 2, 2]  # np.trace's sum, in its order, without its dispatch
    return np.asarray(trace)[..., None, None] * _EYE3 - S


def _outer(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """(..., 3, 3) outer products ``u v^T``, batched over leading axes."""
    return u[..., :, None] * v[..., None, :]


def _point_mass_parameters(mass, p: np.ndarray) -> np.ndarray:
    """phi of point masses M [kg] at p [m]: (M, M p, M (|p|^2 1 - p p^T)), batched.

    Args:
        mass: Scalar or (...,) masses.
        p: (..., 3) positions.

    Returns:
        (..., 10).
    """
    p = np.asarray(p, dtype=float)
    mass = np.broadcast_to(np.asarray(mass, dtype=float), p.shape[:-1])
    out = np.zeros(p.shape[:-1] + (N_PARAMETERS,))
    out[..., 0] = mass
    out[..., 1:4] = mass[..., None] * p
    out[..., 4:] = _rotational_parameters(_second_moment_to_inertia(mass[..., None, None] * _outer(p, p)))
    return out


def _point_mass_position_jacobian(mass, p: np.ndarray) -> np.ndarray:
    """(..., 10, 3) d phi / d p of point masses: dh = M dp, dS = M (dp p^T + p dp^T)."""
    p = np.asarray(p, dtype=float)
    mass = np.broadcast_to(np.asarray(mass, dtype=float), p.shape[:-1])
    out = np.zeros(p.shape[:-1] + (N_PARAMETERS, 3))
    out[..., 1:4, :] = mass[..., None, None] * _EYE3
    M = mass[..., None, None, None] * _EYE3[:, :, None] * p[..., None, None, :]  # [..., k] = M e_k p^T
    out[..., 4:, :] = np.swapaxes(_rotational_parameters(_second_moment_to_inertia(M + np.swapaxes(M, -1, -2))),
                                  -1, -2)
    return out


def _rod_second_moment(a: np.ndarray, d: np.ndarray) -> np.ndarray:
    """``int_0^1 (a + s d)(a + s d)^T ds = a a^T + (a d^T + d a^T)/2 + d d^T/3``, batched (..., 3, 3)."""
    ad = _outer(a, d)
    return _outer(a, a) + 0.5 * (ad + np.swapaxes(ad, -1, -2)) + _outer(d, d) / 3.0


def _rod_parameters(density: float, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """phi of thin rods of linear density rho [kg/m] from a to b (thesis eq. A.2.5), batched (..., 10).

    With d = b - a and L = |d|: m = rho L, h = rho L (a + b)/2 and
    ``I = int_0^1 (|x|^2 1 - x x^T) rho L ds`` with x = a + s d, i.e.
    ``I = rho L (tr(S) 1 - S)``, S the rod's second moment per unit mass
    (the thesis writes each entry as rho L (a^T Q b + ...) with a matrix Q).
    """
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    d = b - a
    mass = density * np.linalg.norm(d, axis=-1)
    out = np.zeros(d.shape[:-1] + (N_PARAMETERS,))
    out[..., 0] = mass
    out[..., 1:4] = 0.5 * mass[..., None] * (a + b)
    out[..., 4:] = _rotational_parameters(_second_moment_to_inertia(mass[..., None, None] * _rod_second_moment(a, d)))
    return out


def _rod_position_jacobian(density: float, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(..., 10, 6) d phi / d(a, b) of thin rods (replaces the garbled eqs. A.2.7-A.2.9), batched.

    With ``dL = d^T (db - da) / L``:
    ``dm = rho dL``, ``dh = rho dL (a + b)/2 + rho L (da + db)/2`` and
    ``dI = rho dL (tr S 1 - S) + rho L (tr dS 1 - dS)`` where
    ``dS = da a^T + a da^T + (da d^T + a dd^T + dd a^T + d da^T)/2 + (dd d^T + d dd^T)/3
    = M + M^T`` with ``M = da (a + d/2)^T + dd (a/2 + d/3)^T``; all six
    columns (da, db) = unit vectors at once.
    """
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    d = b - a
    length = np.linalg.norm(d, axis=-1)
    u = d / length[..., None]
    inertia_per_mass = _rotational_parameters(_second_moment_to_inertia(_rod_second_moment(a, d)))  # (..., 6)
    dL = u @ _ROD_DD.T  # (..., 6)
    M = (_ROD_DA[:, :, None] * (a + 0.5 * d)[..., None, None, :]
         + _ROD_DD[:, :, None] * (0.5 * a + d / 3.0)[..., None, None, :])  # (..., 6, 3, 3)
    dS = M + np.swapaxes(M, -1, -2)
    out = np.empty(d.shape[:-1] + (N_PARAMETERS, 6))
    out[..., 0, :] = density * dL
    out[..., 1:4, :] = 0.5 * density * (_outer(a + b, dL) + length[..., None, None] * (_ROD_DA + _ROD_DB).T)
    out[..., 4:, :] = np.swapaxes(
        density * dL[..., :, None] * inertia_per_mass[..., None, :]
        + density * length[..., None, None] * _rotational_parameters(_second_moment_to_inertia(dS)),
        -1, -2,
    )
    return out


def _position_twist_jacobian(p: np.ndarray) -> np.ndarray:
    """(..., 3, 6) dp/deta = [1, -[p]] for points of frames moved by exp(eta) (eq. A.2.10), batched."""
    p = np.asarray(p, dtype=float)
    return np.concatenate([np.broadcast_to(_EYE3, p.shape[:-1] + (3, 3)), -hat3(p)], axis=-1)


def _rigid_motion_jacobian(phi: np.ndarray) -> np.ndarray:
    """(10, 6) d phi / d eta of a body carried by ``T <- exp(eta) T``.

    Every particle moves by dx = v + w x x, so ``dm = 0``,
    ``dh = m v + w x h`` and ``dI = 2 (h . v) 1 - v h^T - h v^T + [w] I - I [w]``
    (I about the origin).
    """
    m, h = phi[0], phi[1:4]
    I = np.zeros((3, 3))
    for k, (i, j) in enumerate(_SYM_INDEX):
        I[i, j] = I[j, i] = phi[4 + k]
    out = np.zeros((N_PARAMETERS, 6))
    out[1:4, :3] = m * np.eye(3)
    out[1:4, 3:] = -hat3(h)
    E = np.eye(3)
    for k in range(3):
        dI_v = 2.0 * h[k] * np.eye(3) - np.outer(E[k], h) - np.outer(h, E[k])
        W = hat3(E[k])
        dI_w = W @ I - I @ W
        out[4:, k] = _rotational_parameters(dI_v)
        out[4:, 3 + k] = _rotational_parameters(dI_w)
    return out


@dataclass(frozen=True)
class _Links:
    """The (joint, child) links of a design as arrays (K links).

    Attributes:
        rows: (K,) the joint's row in the (n_joints, ...) inertia arrays.
        starts: (K,) the joint frame's index in the design (its eta block).
        ends: (K,) the child frame's index.
        masses: (K,) the child's point mass [kg].
        a: (K, 3) the joint frame's position [m].
        b: (K, 3) the child frame's position [m].
    """

    rows: np.ndarray
    starts: np.ndarray
    ends: np.ndarray
    masses: np.ndarray
    a: np.ndarray
    b: np.ndarray


def _positions(design: Design, frames: Sequence[str]) -> np.ndarray:
    """(K, 3) the positions of some frames of a design [m]."""
    return np.array([design[frame].position for frame in frames], dtype=float).reshape(len(frames), 3)


def _add_blocks(D: np.ndarray, rows: np.ndarray, frames: np.ndarray, blocks: np.ndarray) -> None:
    """``D[rows[k], :, 6 frames[k] : 6 frames[k] + 6] += blocks[k]`` for every k (repeated targets add up)."""
    columns = 6 * frames[:, None, None] + np.arange(6)[None, None, :]
    np.add.at(D, (rows[:, None, None], np.arange(N_PARAMETERS)[None, :, None], columns), blocks)


def _check_inertia(name: str, inertia: object) -> pin.Inertia:
    if not isinstance(inertia, pin.Inertia):
        raise DesignError(f"inertia of '{name}' must be a pinocchio.Inertia, got {type(inertia).__name__}")
    return pin.Inertia(inertia)


# --------------------------------------------------------------------- rules
class DesignRule(abc.ABC):
    """Link inertias as a function of the design (thesis eq. 3.2.20).

    Subclasses give the parameters ``Phi`` of the body moved by each joint and
    of the (floating) base body in the base frame at the zero configuration,
    and their derivatives with respect to the design twists ``eta``.
    """

    @abc.abstractmethod
    def link_inertias(self, design: Design) -> np.ndarray:
        """(n_joints, 10) parameters phi_i of the body joint i moves, base frame."""

    @abc.abstractmethod
    def link_inertias_derivative(self, design: Design) -> np.ndarray:
        """(n_joints, 10, 6 n_frames) D = d phi_i / d eta (eq. 3.2.20)."""

    @abc.abstractmethod
    def base_inertia(self, design: Design) -> np.ndarray:
        """(10,) parameters of the base body (floating bases), base frame."""

    @abc.abstractmethod
    def base_inertia_derivative(self, design: Design) -> np.ndarray:
        """(10, 6 n_frames) derivative of :meth:`base_inertia` with respect to eta."""

    # Rules with their own design variables (e.g. the tube's radii and wall thicknesses) override these; their
    # variables form the block of x after the frame variables, and the base body never depends on them.
    @property
    def parameter_names(self) -> tuple[str, ...]:
        """Names of the rule's own design variables (none for a rule of the frames alone)."""
        return ()

    @property
    def parameter_values(self) -> np.ndarray:
        """(n_parameters,) current values of the rule's own variables."""
        return np.zeros(0)

    @property
    def parameter_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """``(lower, upper)`` (n_parameters,) bounds of the rule's own variables."""
        return np.zeros(0), np.zeros(0)

    def with_parameters(self, values: np.ndarray) -> "DesignRule":
        """The same rule with its own variables at ``values`` (this rule when it has none).

        Raises:
            DesignError: values of the wrong length.
        """
        values = np.asarray(values, dtype=float).ravel()
        if values.size != 0:
            raise DesignError(f"{type(self).__name__} has no design variables of its own, got {values.size} values")
        return self

    def link_inertias_parameter_derivative(self, design: Design) -> np.ndarray:
        """(n_joints, 10, n_parameters) d phi_i / d p of the rule's own variables (empty here)."""
        return np.zeros((len(design.joint_names), N_PARAMETERS, 0))

    def joint_inertias(self, design: Design) -> dict[str, pin.Inertia]:
        """Joint name -> inertia of its body in that joint's frame (for ``Design.to_model``).

        ``pin.SE3(T_i).act(joint_inertias[i])`` has the parameters
        ``link_inertias(design)[i]``.
        """
        phis = self.link_inertias(design)
        out = {}
        for name, phi in zip(design.joint_names, phis):
            inertia = inertia_from_parameters(phi, f"body of joint '{name}'")
            out[name] = pin.SE3(design.placement(name)).actInv(inertia)
        return out

    def base_body_inertia(self, design: Design) -> pin.Inertia:
        """Inertia of the base body for ``Design.to_model``.

        Expressed in the design's reference frame, which is the free-flyer
        body frame of the built model (and the base frame itself while the
        base frame is not perturbed).
        """
        return inertia_from_parameters(self.base_inertia(design), f"base body '{design.base_name}'")

    def build_model(self, design: Design, *, floating_base: bool = False) -> pin.Model:
        """Pinocchio model of the design with this rule's inertias."""
        return design.to_model(
            self.joint_inertias(design),
            floating_base=floating_base,
            base_inertia=self.base_body_inertia(design) if floating_base else None,
        )


class PointMassRodRule(DesignRule):
    """Point-mass motors and thin-rod links (thesis appendix A.2, eq. A.2.5).

    The body moved by joint i holds

    * a point mass at every child frame c of joint i (a joint: its motor; an
      end-effector: a tool or foot mass, possibly zero), and
    * a thin rod of linear density rho_L from p_i to every child's p_c, of
      mass ``rho_L |p_c - p_i|``.

    The base body holds the given trunk inertia (attached to the base frame)
    plus the point masses at the frames hanging directly on the base (e.g. hip
    motors); no rods.

    Args:
        point_masses: frame name -> mass [kg] of the point at that frame's
            origin. Frames left out have no point mass. The base frame
            cannot carry one (use ``base_inertia``).
        linear_density: rho_L [kg/m] of every rod (thesis: 0.1 kg/m).
        base_inertia: Trunk inertia in the base frame (None: no trunk).

    Raises:
        DesignError: a negative mass or density, or (when evaluated) a
            frame that does not exist, a mass on the base frame, or a
            zero-length link with a non-zero density.
    """

    def __init__(
        self,
        point_masses: Mapping[str, float],
        linear_density: float,
        base_inertia: pin.Inertia | None = None,
    ):
        masses = {}
        for name, mass in dict(point_masses).items():
            mass = float(mass)
            if not np.isfinite(mass) or mass < 0.0:
                raise DesignError(f"point mass at frame '{name}' must be >= 0 kg, got {mass}")
            masses[name] = mass
        density = float(linear_density)
        if not np.isfinite(density) or density < 0.0:
            raise DesignError(f"linear_density must be >= 0 kg/m, got {linear_density}")
        self.point_masses: dict[str, float] = masses
        self.linear_density = density
        self.trunk_inertia = None if base_inertia is None else _check_inertia("base", base_inertia)

    def __repr__(self) -> str:
        return f"PointMassRodRule(point_masses={self.point_masses}, linear_density={self.linear_density})"

    def _check(self, design: Design) -> None:
        unknown = sorted(set(self.point_masses) - set(design.names))
        if unknown:
            raise DesignError(f"point masses given at frames that do not exist: {unknown}")
        if design.base_name in self.point_masses:
            raise DesignError(
                f"point mass at the base frame '{design.base_name}': give the trunk as base_inertia instead"
            )

    def _links(self, design: Design) -> _Links:
        """Every (joint, child) link of the design, in joint order (the rods' end points and the child's mass).

        Raises:
            DesignError: a link of zero length while the rods have mass (its rod mass has no derivative).
        """
        pairs = [(i, joint, child) for i, joint in enumerate(design.joint_names) for child in design.children(joint)]
        joints, children = tuple(pair[1] for pair in pairs), tuple(pair[2] for pair in pairs)
        links = _Links(
            np.array([pair[0] for pair in pairs], dtype=np.int64),
            np.array([design.index(joint) for joint in joints], dtype=np.int64),
            np.array([design.index(child) for child in children], dtype=np.int64),
            self._masses(children), _positions(design, joints), _positions(design, children),
        )
        if self.linear_density != 0.0:
            short = np.flatnonzero(np.linalg.norm(links.b - links.a, axis=-1) < _ZERO_LENGTH)
            if short.size:
                _, joint, child = pairs[int(short[0])]
                raise DesignError(
                    f"link '{joint}->{child}' has zero length: its rod mass rho_L |d| has no derivative "
                    "(move the frames apart or use linear_density = 0)"
                )
        return links

    def link_inertias(self, design: Design) -> np.ndarray:
        """(n_joints, 10) point masses at child frames + rods (eq. A.2.5), base frame."""
        self._check(design)
        links = self._links(design)
        out = np.zeros((len(design.joint_names), N_PARAMETERS))
        phi = _point_mass_parameters(links.masses, links.b)
        if self.linear_density != 0.0:
            phi = phi + _rod_parameters(self.linear_density, links.a, links.b)
        np.add.at(out, links.rows, phi)
        return out

    def link_inertias_derivative(self, design: Design) -> np.ndarray:
        """(n_joints, 10, 6 n_frames) D (eq. 3.2.20): chain rule through the positions.

        ``D_i = sum_frames d phi_i / d p_k [1, -[p_k]]`` (eq. A.2.10), nonzero
        only in the blocks of joint i and of its children.
        """
        self._check(design)
        links = self._links(design)
        D = np.zeros((len(design.joint_names), N_PARAMETERS, 6 * len(design.names)))
        at_end = _point_mass_position_jacobian(links.masses, links.b) @ _position_twist_jacobian(links.b)
        if self.linear_density != 0.0:
            J = _rod_position_jacobian(self.linear_density, links.a, links.b)  # (K, 10, 6): d/da, d/db
            at_end = at_end + J[..., 3:] @ _position_twist_jacobian(links.b)
            _add_blocks(D, links.rows, links.starts, J[..., :3] @ _position_twist_jacobian(links.a))
        _add_blocks(D, links.rows, links.ends, at_end)
        return D

    def base_inertia(self, design: Design) -> np.ndarray:
        """(10,) trunk (carried by the base frame) + point masses of the base's children."""
        self._check(design)
        out = np.zeros(N_PARAMETERS)
        if self.trunk_inertia is not None:
            out += pin.SE3(design.placement(design.base_name)).act(self.trunk_inertia).toDynamicParameters()
        children = design.children(design.base_name)
        if children:
            # one by one: the sum's order as before
            for phi in _point_mass_parameters(self._masses(children), _positions(design, children)):
                out += phi
        return out

    def base_inertia_derivative(self, design: Design) -> np.ndarray:
        """(10, 6 n_frames) derivative of :meth:`base_inertia`."""
        self._check(design)
        D = np.zeros((N_PARAMETERS, 6 * len(design.names)))
        if self.trunk_inertia is not None:
            phi = pin.SE3(design.placement(design.base_name)).act(self.trunk_inertia).toDynamicParameters()
            D[:, :6] += _rigid_motion_jacobian(phi)
        children = design.children(design.base_name)
        if children:
            p = _positions(design, children)
            blocks = _point_mass_position_jacobian(self._masses(children), p) @ _position_twist_jacobian(p)  # K, 10, 6
            for child, block in zip(children, blocks):
                c = design.index(child)
                D[:, 6 * c : 6 * c + 6] += block
        return D

    def _masses(self, frames: Sequence[str]) -> np.ndarray:
        """(K,) the point masses at some frames [kg] (0 where none is given)."""
        return np.array([self.point_masses.get(frame, 0.0) for frame in frames], dtype=float)


class ModelInertiaRule(DesignRule):
    """The model's own inertias, carried rigidly by their joint frames.

    ``phi_i = params(pin.SE3(T_i).act(I_i))``: when joint i's frame moves by
    ``exp(eta_i)``, its body moves with it; moving any other frame leaves it
    unchanged. The base body moves with the base frame.

    Args:
        joint_inertias: joint name -> inertia of its body in that joint's
            frame (e.g. the second output of
            :func:`codesign_nlp.model.design.design_from_pinocchio_model`).
        base_inertia: Base body inertia in the base frame (None: zero).

    Raises:
        DesignError: an inertia that is not a ``pinocchio.Inertia``, or (when
            evaluated) joints of the design without an inertia or inertias of
            joints the design does not have.
    """

    def __init__(self, joint_inertias: Mapping[str, pin.Inertia], base_inertia: pin.Inertia | None = None):
        self.inertias: dict[str, pin.Inertia] = {
            name: _check_inertia(name, inertia) for name, inertia in dict(joint_inertias).items()
        }
        self.base_body = None if base_inertia is None else _check_inertia("base", base_inertia)

    def __repr__(self) -> str:
        return f"ModelInertiaRule(joints={sorted(self.inertias)})"

    def _phis(self, design: Design) -> np.ndarray:
        missing = [n for n in design.joint_names if n not in self.inertias]
        if missing:
            raise DesignError(f"ModelInertiaRule has no inertia for joints {missing}")
        unknown = sorted(set(self.inertias) - set(design.joint_names))
        if unknown:
            raise DesignError(f"ModelInertiaRule has inertias of frames that are not joints of the design: {unknown}")
        return np.array(
            [pin.SE3(design.placement(n)).act(self.inertias[n]).toDynamicParameters() for n in design.joint_names]
        ).reshape(len(design.joint_names), N_PARAMETERS)

    def link_inertias(self, design: Design) -> np.ndarray:
        """(n_joints, 10) parameters of ``pin.SE3(T_i).act(I_i)``."""
        return self._phis(design)

    def link_inertias_derivative(self, design: Design) -> np.ndarray:
        """(n_joints, 10, 6 n_frames): rigid-motion derivative in joint i's own block."""
        phis = self._phis(design)
        D = np.zeros((len(design.joint_names), N_PARAMETERS, 6 * len(design.names)))
        for i, name in enumerate(design.joint_names):
            j = design.index(name)
            D[i, :, 6 * j : 6 * j + 6] = _rigid_motion_jacobian(phis[i])
        return D

    def base_inertia(self, design: Design) -> np.ndarray:
        """(10,) parameters of the base body carried by the base frame (zero if none)."""
        if self.base_body is None:
            return np.zeros(N_PARAMETERS)
        return pin.SE3(design.placement(design.base_name)).act(self.base_body).toDynamicParameters()

    def base_inertia_derivative(self, design: Design) -> np.ndarray:
        """(10, 6 n_frames): rigid-motion derivative in the base frame's block."""
        D = np.zeros((N_PARAMETERS, 6 * len(design.names)))
        D[:, :6] = _rigid_motion_jacobian(self.base_inertia(design))
        return D
