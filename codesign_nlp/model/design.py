"""Robot kinematic designs: named SE(3) frames on a tree (thesis eq. 3.2.4).

A :class:`Design` is a set of frames expressed in the robot's base frame at
the zero configuration (every joint angle zero, base at the identity):

* exactly one ``base`` frame (no parent);
* ``joint`` frames: revolute joints whose axis is the frame's z axis;
* ``end_effector`` frames: operational points (feet, tools), leaves.

Each non-base frame names a parent (the base or a joint). A design change is
the left multiplication ``T <- exp(eta) T`` with ``eta = (v, w)`` in se(3)
expressed in the base frame (thesis eq. 3.2.7), applied to any subset of
frames; it changes the joint screw ``A <- Ad(exp(eta)) A`` (eq. A.1.3) and
leaves every other frame where it is.

Design -> Pinocchio: a revolute-z joint per joint frame with placement
``T_parent^-1 T_child`` (parent = nearest joint ancestor, or the base), an
optional free-flyer for the base, and an operational frame per end-effector.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Iterable, Mapping

import numpy as np
import pinocchio as pin

from codesign_nlp.exceptions import DesignError
from codesign_nlp.model.spatial import exp6, screw_from_frame

__all__ = [
    "Design",
    "Frame",
    "design_from_pinocchio_model",
]

FRAME_KINDS = ("base", "joint", "end_effector")
_ROTATION_TOLERANCE = 1e-6


@dataclass(frozen=True)
class Frame:
    """One named frame of a design.

    Attributes:
        name: Unique frame name.
        kind: ``"base"``, ``"joint"`` (z axis = joint axis) or
            ``"end_effector"``.
        parent: Name of the parent frame (None only for the base).
        placement: (4, 4) pose in the base frame at the zero configuration.
            Translation in [m].
    """

    name: str
    kind: str
    parent: str | None
    placement: np.ndarray = field(repr=False)

    @property
    def position(self) -> np.ndarray:
        """Frame origin in the base frame [m]."""
        return self.placement[:3, 3]

    @property
    def axis(self) -> np.ndarray:
        """Unit z axis of the frame (the joint axis for joints)."""
        return self.placement[:3, 2]


def _check_placement(name: str, T: np.ndarray) -> np.ndarray:
    T = np.asarray(T, dtype=float)
    if T.shape != (4, 4):
        raise DesignError(f"frame '{name}': placement must be 4x4, got shape {T.shape}")
    if not np.all(np.isfinite(T)):
        raise DesignError(f"frame '{name}': placement holds NaN or inf")
    R = T[:3, :3]
    gram = R.T @ R  # its diagonal: the squared axis norms
    norms = np.sqrt(np.diag(gram))
    off = np.abs(norms - 1.0) > _ROTATION_TOLERANCE
    if off.any():
        k = int(np.argmax(off))  # the first axis that is not unit
        axis_name = "xyz"[k]
        raise DesignError(
            f"frame '{name}': {axis_name} axis is not unit length (|{axis_name}| = {norms[k]:.6g})"
        )
    if np.abs(gram - np.eye(3)).max() > _ROTATION_TOLERANCE:
        raise DesignError(f"frame '{name}': rotation axes are not orthogonal")
    (a, b, c), (d, e, f), (g, h, i) = R.tolist()  # det R = +-1 here: its sign by the 3x3 rule, no LAPACK call
    if a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g) < 0.0:
        raise DesignError(f"frame '{name}': rotation is a reflection (left-handed axes, det = -1)")
    if T[3].tolist() != [0.0, 0.0, 0.0, 1.0]:
        raise DesignError(f"frame '{name}': last row must be [0, 0, 0, 1]")
    out = T.copy()
    out.setflags(write=False)
    return out


class Design:
    """An immutable tree of named frames (thesis eq. 3.2.4).

    Frames are kept in a topological order (every parent before its
    children, the base first); :attr:`joint_names` is the joint order used by
    the Pinocchio model, the dynamics and the design variables.

    Args:
        frames: The frames, in any order that lists parents before children
            or not: they are sorted topologically, keeping the given order
            among siblings.

    Raises:
        DesignError: duplicate or missing names, no base or several bases, a
            parent that does not exist, a cycle, an end-effector with
            children, a placement that is not a rigid transformation.
    """

    def __init__(self, frames: Iterable[Frame]):
        frames = list(frames)
        by_name: dict[str, Frame] = {}
        for frame in frames:
            if frame.kind not in FRAME_KINDS:
                raise DesignError(f"frame '{frame.name}': unknown kind '{frame.kind}' (expected one of {FRAME_KINDS})")
            if frame.name in by_name:
                raise DesignError(f"frame '{frame.name}' is defined twice")
            by_name[frame.name] = Frame(frame.name, frame.kind, frame.parent, _check_placement(frame.name, frame.placement))
        bases = [f.name for f in frames if f.kind == "base"]
        if len(bases) != 1:
            raise DesignError(f"a design needs exactly one base frame, got {bases}")
        for frame in by_name.values():
            if frame.kind == "base":
                if frame.parent is not None:
                    raise DesignError(f"base frame '{frame.name}' cannot have a parent")
                continue
            if frame.parent is None:
                raise DesignError(f"frame '{frame.name}' has no parent")
            if frame.parent not in by_name:
                raise DesignError(f"frame '{frame.name}': parent '{frame.parent}' does not exist")
            if by_name[frame.parent].kind == "end_effector":
                raise DesignError(f"frame '{frame.name}': parent '{frame.parent}' is an end-effector")
        # Topological order, siblings in the given order; detects cycles.
        children: dict[str, list[str]] = {name: [] for name in by_name}
        for frame in frames:
            if frame.parent is not None:
                children[frame.parent].append(frame.name)
        order: list[str] = []
        stack = [bases[0]]
        while stack:
            name = stack.pop()
            order.append(name)
            stack.extend(reversed(children[name]))
        if len(order) != len(by_name):
            orphans = sorted(set(by_name) - set(order))
            raise DesignError(f"frames {orphans} are not connected to the base (the parent structure is not a tree)")
        self._frames = {name: by_name[name] for name in order}
        self._children = children
        self._set_tree()

    def _set_tree(self) -> None:
        """The frame names, their positions in that order and the joint and end-effector names (fixed by the tree)."""
        self._names = tuple(self._frames)
        self._index = {name: i for i, name in enumerate(self._names)}
        self._joint_names = tuple(f.name for f in self._frames.values() if f.kind == "joint")
        self._end_effector_names = tuple(f.name for f in self._frames.values() if f.kind == "end_effector")

    # ----------------------------------------------------------------- access
    @property
    def frames(self) -> tuple[Frame, ...]:
        """All frames, base first, parents before children."""
        return tuple(self._frames.values())

    @property
    def names(self) -> tuple[str, ...]:
        """All frame names in topological order."""
        return self._names

    @property
    def base_name(self) -> str:
        """Name of the base frame."""
        return self.names[0]

    @property
    def joint_names(self) -> tuple[str, ...]:
        """Joint frame names in topological (model) order."""
        return self._joint_names

    @property
    def end_effector_names(self) -> tuple[str, ...]:
        """End-effector frame names in topological order."""
        return self._end_effector_names

    def __getitem__(self, name: str) -> Frame:
        try:
            return self._frames[name]
        except KeyError:
            raise DesignError(f"frame '{name}' does not exist (frames: {list(self._frames)})") from None

    def __contains__(self, name: object) -> bool:
        return name in self._frames

    def index(self, name: str) -> int:
        """Position of a frame in :attr:`names` (the eta vector's block order)."""
        self[name]
        return self._index[name]

    def placement(self, name: str) -> np.ndarray:
        """(4, 4) pose of a frame in the base frame at the zero configuration."""
        return self[name].placement

    def children(self, name: str) -> tuple[str, ...]:
        """Direct children of a frame."""
        self[name]
        return tuple(self._children[name])

    def descendants(self, name: str) -> tuple[str, ...]:
        """All frames below a frame (not including it), in topological order."""
        out: list[str] = []
        stack = list(reversed(self.children(name)))
        while stack:
            child = stack.pop()
            out.append(child)
            stack.extend(reversed(self._children[child]))
        return tuple(n for n in self.names if n in set(out))

    def chain(self, name: str) -> tuple[str, ...]:
        """Joint names from the base to a frame (inclusive if it is a joint)."""
        path = []
        frame = self[name]
        while frame.parent is not None:
            if frame.kind == "joint":
                path.append(frame.name)
            frame = self[frame.parent]
        return tuple(reversed(path))

    def parent_joint(self, name: str) -> str | None:
        """Nearest joint strictly above a frame, or None if it hangs on the base."""
        frame = self[name]
        while frame.parent is not None:
            frame = self[frame.parent]
            if frame.kind == "joint":
                return frame.name
        return None

    def screws(self, joint_names: Iterable[str] | None = None) -> np.ndarray:
        """Joint screws A_i = (p_i x z_i, z_i) in the base frame (eq. A.1.2).

        Args:
            joint_names: Joints to return (default: all, in model order).

        Returns:
            (n, 6) screws in (linear, angular) order.
        """
        names = self.joint_names if joint_names is None else tuple(joint_names)
        return np.array([screw_from_frame(self.placement(n)) for n in names]).reshape(len(names), 6)

    def link_lengths(self) -> dict[str, float]:
        """Distance from each joint to each of its child frames [m].

        Keys are ``"parent->child"``; links hanging on the base are left out
        (they are not moved by any joint).
        """
        out = {}
        for frame in self.frames:
            if frame.parent is None or self[frame.parent].kind != "joint":
                continue
            d = frame.position - self[frame.parent].position
            out[f"{frame.parent}->{frame.name}"] = float(np.linalg.norm(d))
        return out

    # ----------------------------------------------------------- modification
    def perturbed(self, etas: Mapping[str, np.ndarray]) -> "Design":
        """Design with ``T <- exp(eta) T`` for the named frames (eq. 3.2.7).

        Args:
            etas: frame name -> (6,) twist (v [m], w [rad]) in the base frame.

        Returns:
            A new Design; frames not named are unchanged.
        """
        placements = {}
        for frame in self.frames:
            if frame.name in etas:
                eta = np.asarray(etas[frame.name], dtype=float)
                if eta.shape != (6,):
                    raise DesignError(f"perturbation of frame '{frame.name}' must have shape (6,), got {eta.shape}")
                placements[frame.name] = exp6(eta) @ frame.placement
        unknown = set(etas) - set(self._frames)
        if unknown:
            raise DesignError(f"cannot perturb frames that do not exist: {sorted(unknown)}")
        return self._moved(placements)

    def with_placements(self, placements: Mapping[str, np.ndarray]) -> "Design":
        """Design with the named frames moved to new (4, 4) placements."""
        unknown = set(placements) - set(self._frames)
        if unknown:
            raise DesignError(f"cannot move frames that do not exist: {sorted(unknown)}")
        return self._moved(placements)

    def _moved(self, placements: Mapping[str, np.ndarray]) -> "Design":
        """This tree with the named (existing) frames at new placements, which are checked here.

        The tree (names, kinds, parents, order) and the other frames were
        checked when this design was built and are shared, not checked again
        (the same Design as ``Design(frames)`` would build: a design point of
        an NLP moves a few frames of a fixed tree).

        Raises:
            DesignError: a new placement that is not a rigid transformation.
        """
        moved = object.__new__(Design)
        moved._frames = {
            name: Frame(name, f.kind, f.parent, _check_placement(name, placements[name])) if name in placements else f
            for name, f in self._frames.items()
        }
        moved._children = self._children
        moved._names, moved._index = self._names, self._index
        moved._joint_names, moved._end_effector_names = self._joint_names, self._end_effector_names
        return moved

    def placements_array(self) -> np.ndarray:
        """(n_frames, 4, 4) stack of placements in :attr:`names` order."""
        return np.array([f.placement for f in self.frames])

    # ------------------------------------------------------------- Pinocchio
    def to_model(
        self,
        joint_inertias: Mapping[str, pin.Inertia] | None = None,
        *,
        floating_base: bool = False,
        base_inertia: pin.Inertia | None = None,
    ) -> pin.Model:
        """Build a Pinocchio model of this design.

        Args:
            joint_inertias: joint name -> inertia of the body the joint moves,
                expressed in that joint's frame (missing joints get zero
                inertia).
            floating_base: Put a free-flyer joint at the base.
            base_inertia: Inertia of the floating base body in the base frame.

        Returns:
            A model with one revolute-z joint per joint frame (placement
            ``T_parent^-1 T_child``), named as the frames, in
            :attr:`joint_names` order, and an operational frame per
            end-effector.
        """
        joint_inertias = dict(joint_inertias or {})
        unknown = set(joint_inertias) - set(self.joint_names)
        if unknown:
            raise DesignError(f"inertias given for frames that are not joints: {sorted(unknown)}")
        model = pin.Model()
        model.name = "codesign_design"
        ids: dict[str | None, int] = {None: 0}
        if floating_base:
            base_id = model.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), self.base_name)
            model.appendBodyToJoint(base_id, base_inertia if base_inertia is not None else pin.Inertia.Zero(), pin.SE3.Identity())
            ids[None] = base_id
        # The universe (or the free-flyer body) frame is the design's reference
        # frame: every placement is given in it, the base frame included.
        base_T = np.eye(4)
        for name in self.joint_names:
            parent = self.parent_joint(name)
            T_parent = base_T if parent is None else self.placement(parent)
            placement = pin.SE3(np.linalg.solve(T_parent, self.placement(name)))
            jid = model.addJoint(ids[parent], pin.JointModelRZ(), placement, name)
            ids[name] = jid
            model.appendBodyToJoint(jid, joint_inertias.get(name, pin.Inertia.Zero()), pin.SE3.Identity())
            model.addJointFrame(jid)
        for name in self.end_effector_names:
            parent = self.parent_joint(name)
            T_parent = base_T if parent is None else self.placement(parent)
            placement = pin.SE3(np.linalg.solve(T_parent, self.placement(name)))
            parent_frame = model.getFrameId(parent) if parent is not None else 0
            model.addFrame(pin.Frame(name, ids[parent], parent_frame, placement, pin.FrameType.OP_FRAME))
        return model


def _axis_alignment(axis: np.ndarray) -> np.ndarray:
    """A rotation whose z column is the unit ``axis`` (the x column is chosen
    as close as possible to the parent's x, then y, axis)."""
    z = axis / np.linalg.norm(axis)
    for guess in (np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0])):
        x = guess - z * (guess @ z)
        if np.linalg.norm(x) > 1e-6:
            break
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(z, x), z])


def design_from_pinocchio_model(
    model: pin.Model,
    end_effectors: Iterable[str] = (),
    reference_q: Mapping[str, float] | None = None,
) -> tuple[Design, dict[str, pin.Inertia], pin.Inertia | None]:
    """Extract a design (and its inertias) from a Pinocchio model.

    The model must have only 1-DoF revolute joints (RX, RY, RZ or unaligned
    revolute), optionally below one free-flyer root joint. Each joint frame is
    the model's joint frame at the reference configuration (the neutral one,
    with the joints of ``reference_q`` turned to their angles; the base at the
    identity), rotated about its origin so that its z axis is the joint axis
    (the joint angle keeps its sign; it is measured from the reference
    configuration: design angle ``q = q_model - reference_q``). Inertias are
    re-expressed in those frames (bodies move rigidly with their joints, so
    the reference configuration does not change them).

    Args:
        model: The Pinocchio model (e.g. ``example_robot_data.load("ur5").model``).
        end_effectors: Names of model frames to keep as end-effectors.
        reference_q: Joint name -> angle [rad] of the configuration the design
            is taken at (joints not named: the neutral angle, 0).

    Returns:
        ``(design, joint_inertias, base_inertia)``: the design, joint name ->
        inertia in the design's joint frame (pass to :meth:`Design.to_model`),
        and the free-flyer body's inertia (None for a fixed base).

    Raises:
        DesignError: an unsupported joint type, an unknown frame name or a
            ``reference_q`` joint that is not a revolute joint of the model.
    """
    data = model.createData()
    q0 = pin.neutral(model)
    for name, angle in (reference_q or {}).items():
        jid = model.getJointId(name) if model.existJointName(name) else 0
        if jid == 0 or model.joints[jid].nq != 1:
            raise DesignError(f"reference_q: '{name}' is not a one-angle joint of model '{model.name}'")
        q0[model.joints[jid].idx_q] = float(angle)
    pin.forwardKinematics(model, data, q0)
    pin.updateFramePlacements(model, data)
    frames: list[Frame] = []
    inertias: dict[str, pin.Inertia] = {}
    base_inertia = None
    base_name = "base"
    first = 1
    if model.njoints > 1 and model.joints[1].shortname() == "JointModelFreeFlyer":
        base_name = model.names[1]
        base_inertia = model.inertias[1]
        first = 2
    frames.append(Frame(base_name, "base", None, np.eye(4)))
    design_joint_of = {0: base_name, 1: base_name} if first == 2 else {0: base_name}
    for jid in range(first, model.njoints):
        joint = model.joints[jid]
        short = joint.shortname()
        if short in ("JointModelRX", "JointModelRY", "JointModelRZ"):
            axis = np.eye(3)["XYZ".index(short[-1])]
        elif short == "JointModelRevoluteUnaligned":
            axis = np.asarray(joint.extract().axis, dtype=float).ravel()
        else:
            raise DesignError(f"joint '{model.names[jid]}' has type {short}; only revolute joints are supported")
        R_align = _axis_alignment(axis)
        T_joint = data.oMi[jid].homogeneous.copy()
        T_joint[:3, :3] = T_joint[:3, :3] @ R_align
        name = model.names[jid]
        frames.append(Frame(name, "joint", design_joint_of[model.parents[jid]], T_joint))
        design_joint_of[jid] = name
        inertias[name] = pin.SE3(R_align, np.zeros(3)).actInv(model.inertias[jid])
    for ee in end_effectors:
        if not model.existFrame(ee):
            raise DesignError(f"end-effector '{ee}' is not a frame of model '{model.name}'")
        fid = model.getFrameId(ee)
        frames.append(Frame(ee, "end_effector", design_joint_of[model.frames[fid].parentJoint], data.oMf[fid].homogeneous.copy()))
    return Design(frames), inertias, base_inertia
