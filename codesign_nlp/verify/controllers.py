"""Feed-forward + feedback controllers that replay a plan in MuJoCo (plug-ins of :mod:`.simulate`).

A controller is a :class:`Controller`: it turns the plan into feed-forward
torques (:meth:`Controller.feedforward_torques`, once per plan point) and, at
every simulation step, the measured state and the plan's :class:`Target` into joint
torques (:meth:`Controller.torque`). The simulated joints and feet of the
MuJoCo model are an :class:`Actuation`; what the loop measures at each state
(joint angles and rates, ground reactions on the feet) is a
:class:`Measurement`. A new controller is a new subclass.

:class:`ComputedTorqueController` (fixed-base arms): feed-forward along the
plan plus a PD correction scaled by the current mass matrix::

    tau = tau_ff(t) + M(q) (Kp (q_plan(t) - q) + Kd (dq_plan(t) - dq))

To first order in the error ``e = q_plan - q`` the closed loop is ``e'' + Kd
e' + Kp e = 0`` (natural frequency ``sqrt(Kp)``, damping ratio ``Kd / (2
sqrt(Kp))``; defaults 10 rad/s and 1): the computed-torque law with the
inverse dynamics evaluated along the plan instead of at the measured state.
The feed-forward ``tau_ff`` is either

* ``"model"`` (default): MuJoCo's own inverse dynamics of the planned motion,
  ``mj_inverse(q_plan, dq_plan, ddq_plan)``. The simulator then certifies the
  planner's torques independently: if they were wrong, the motion is still
  tracked but the simulated effort differs from the planned one. No torque
  needs interpolating between samples; or
* ``"plan"``: the planner's sampled torques, interpolated. Wrong planned
  torques then show as tracking errors and PD effort.

Joints outside the plan (branches of a tree) are held at zero by the same
law (feed-forward: the inverse dynamics holding them at rest, or none with
``"plan"``).

:class:`LeggedController` (legged robots; thesis 4.2.1: "the inverse
dynamics control scheme in [23] (Mistry 2009) which utilizes the PD signal of
the joint trajectories and P signal of the external foot forces"), for every
leg::

    tau = tau_plan(t) + kp (q_plan(t) - q) + kd (dq_plan(t) - dq)
          - J_w(q)^T kf (f_plan(t) - f_meas)

* ``tau_plan``: the planner's joint torques, floating-base inverse dynamics
  of the planned motion with the planned ground reactions (``tau = ID -
  J_foot^T R_b^T f``), i.e. the feed-forward of the inverse-dynamics scheme;
* PD on the planned joint trajectories (gains in N m/rad and N m s/rad); the
  damping part is handed to MuJoCo as joint damping under an implicit
  integrator (:meth:`Controller.implicit_damping`);
* P on the foot forces: ``f`` is the ground reaction on the foot in the
  world (the planner's variable), ``f_meas`` the sum of MuJoCo's contact
  forces on the foot sphere, ``J_w = d p_foot / d q_leg`` the world-frame
  translational Jacobian of the foot with respect to the leg's joints. Sign:
  a ground reaction ``f`` on the foot costs the torques ``-J_w^T f`` (the
  statics of the leg), so the torques that add the missing reaction ``f_plan
  - f_meas`` are ``-J_w^T (f_plan - f_meas)``, scaled by ``kf`` (0: no force
  feedback, 1: the whole difference). Swing legs (f_plan = 0) are pushed off
  an unplanned contact.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any, Sequence

import mujoco
import numpy as np

from codesign_nlp.exceptions import InputShapeError
from codesign_nlp.verify.plan import PlanPoints

__all__ = [
    "Actuation",
    "ComputedTorqueController",
    "Controller",
    "FEEDFORWARD_SOURCES",
    "Foot",
    "LeggedController",
    "Measurement",
    "Target",
]

FEEDFORWARD_SOURCES = ("model", "plan")


# ================================================================ interface
@dataclass(frozen=True, eq=False)
class Foot:
    """A foot of a simulated leg.

    Attributes:
        name: Foot end-effector (MuJoCo site) name.
        site: Its site id.
        geom: Id of its contact sphere (``"<name>_contact"``).
        columns: The leg's joints among the :class:`Actuation` joints.
        dofs: Their ``qvel`` addresses.
    """

    name: str
    site: int
    geom: int
    columns: slice
    dofs: np.ndarray = field(repr=False)


@dataclass(frozen=True, eq=False)
class Actuation:
    """The joints a controller drives (and the feet it stands on) in a MuJoCo model.

    Torques act as ideal motors through ``data.qfrc_applied`` on ``dofs``;
    other dofs (a free trunk) get none.

    Attributes:
        joint_names: n driven joints: the columns of joint arrays.
        qpos: (n,) their ``qpos`` addresses.
        dofs: (n,) their ``qvel`` addresses.
        feet: Feet, each on a contiguous run of the joints (none for arms).
    """

    joint_names: tuple[str, ...]
    qpos: np.ndarray = field(repr=False)
    dofs: np.ndarray = field(repr=False)
    feet: tuple[Foot, ...] = ()

    @classmethod
    def of_joints(cls, model: mujoco.MjModel, joint_names: Sequence[str]) -> "Actuation":
        """The given joints of a model, no feet."""
        names = tuple(joint_names)
        return cls(
            names,
            np.array([model.joint(name).qposadr[0] for name in names], dtype=int),
            np.array([model.joint(name).dofadr[0] for name in names], dtype=int),
        )

    @classmethod
    def of_legs(cls, model: mujoco.MjModel, legs: Sequence[tuple[str, Sequence[str]]]) -> "Actuation":
        """Every leg's joints, in leg order, with the leg's foot.

        Args:
            model: A model with a site and a ``"<foot>_contact"`` geom per foot.
            legs: ``(foot site, joints from the trunk to the foot)`` per leg.
        """
        plain = cls.of_joints(model, [joint for _, joints in legs for joint in joints])
        feet, start = [], 0
        for foot, joints in legs:
            columns = slice(start, start + len(joints))
            feet.append(Foot(foot, model.site(foot).id, model.geom(f"{foot}_contact").id, columns, plain.dofs[columns]))
            start += len(joints)
        return cls(plain.joint_names, plain.qpos, plain.dofs, tuple(feet))

    @property
    def n_joints(self) -> int:
        """Number of driven joints n."""
        return len(self.joint_names)

    @cached_property
    def _foot_of_geom(self) -> dict[int, int]:
        return {foot.geom: index for index, foot in enumerate(self.feet)}

    def foot_forces(self, model: mujoco.MjModel, data: mujoco.MjData) -> np.ndarray:
        """(n_feet, 3) world contact force on every foot sphere [N] (the ground reaction on the foot)."""
        out = np.zeros((len(self.feet), 3))
        wrench = np.zeros(6)
        for i in range(data.ncon):
            contact = data.contact[i]
            for geom, sign in ((contact.geom2, 1.0), (contact.geom1, -1.0)):
                foot = self._foot_of_geom.get(int(geom))
                if foot is None:
                    continue
                mujoco.mj_contactForce(model, data, i, wrench)
                # contact frame rows: normal (geom1 -> geom2), tangents; the force acts on geom2
                out[foot] += sign * (contact.frame.reshape(3, 3).T @ wrench[:3])
        return out

    def measure(self, model: mujoco.MjModel, data: mujoco.MjData) -> "Measurement":
        """The driven joints' state and the feet's ground reactions (after ``mj_forward``)."""
        return Measurement(data.qpos[self.qpos].copy(), data.qvel[self.dofs].copy(), self.foot_forces(model, data))


@dataclass(frozen=True, eq=False)
class Measurement:
    """What the simulation measured at one state.

    Attributes:
        q: (n,) driven joints' angles [rad].
        dq: (n,) their rates [rad/s].
        foot_forces: (n_feet, 3) ground reactions on the feet, world [N].
    """

    q: np.ndarray
    dq: np.ndarray
    foot_forces: np.ndarray


@dataclass(frozen=True, eq=False)
class Target:
    """What the plan asks for at one instant.

    Attributes:
        q: (n,) planned angles of the driven joints [rad].
        dq: (n,) planned rates [rad/s].
        tau: (n,) feed-forward torques [N m] (:meth:`Controller.feedforward_torques`).
        forces: (n_feet, 3) planned ground reactions on the feet, world [N],
            or None.
    """

    q: np.ndarray
    dq: np.ndarray
    tau: np.ndarray
    forces: np.ndarray | None = None


class Controller(ABC):
    """A feed-forward + feedback law driving an :class:`Actuation`."""

    @abstractmethod
    def feedforward_torques(self, model: mujoco.MjModel, actuation: Actuation, points: PlanPoints) -> np.ndarray:
        """(m, n) feed-forward torques [N m] at m plan points (columns: the driven joints)."""

    @abstractmethod
    def torque(
        self, model: mujoco.MjModel, data: mujoco.MjData, actuation: Actuation, state: Measurement, target: Target
    ) -> np.ndarray:
        """(n,) joint torques [N m] of the law.

        Args:
            model: The simulated model.
            data: Its data at the measured state (after ``mj_forward``).
            actuation: The driven joints and feet.
            state: The measured state.
            target: The plan's target.
        """

    def implicit_damping(self, n: int) -> np.ndarray | None:
        """(n,) rate gains [N m s/rad] MuJoCo may integrate as joint damping, or None.

        Under an implicit integrator the simulation then leaves the part
        ``-damping dq`` of the torque to MuJoCo's joint damping, integrated
        implicitly (:func:`~codesign_nlp.verify.simulate.run_simulation`).
        """
        return None

    @abstractmethod
    def as_dict(self) -> dict:
        """JSON description of the law and its gains (``verify.json``)."""


def _gains(name: str, value: Any) -> np.ndarray:
    array = np.atleast_1d(np.asarray(value, dtype=float))
    if array.ndim != 1 or not np.all(np.isfinite(array)) or np.any(array < 0.0):
        raise InputShapeError(f"{name} must be a finite number >= 0 or a 1-D array of them, got {value!r}")
    return array


def _fitting(name: str, gain: np.ndarray, n: int, what: str) -> np.ndarray:
    """The gains (one, or one per joint) if they fit n joints."""
    if gain.size not in (1, n):
        raise InputShapeError(f"{name} has {gain.size} entries for {n} {what}")
    return gain


# ================================================================ fixed base
@dataclass(frozen=True)
class ComputedTorqueController(Controller):
    """Feed-forward plus mass-matrix-scaled PD (module docstring)::

        tau = tau_ff + M(q) (kp (q_plan - q) + kd (dq_plan - dq))

    For fixed-base models (every dof a driven joint).

    Attributes:
        kp: Position gain [1/s^2]: a scalar or one per joint (default 100,
            i.e. a 10 rad/s natural frequency).
        kd: Rate gain [1/s]: a scalar or one per joint (default 20, critical
            damping with the default kp). ``kp = kd = 0`` is feed-forward
            only.
        feedforward: ``"model"`` (MuJoCo inverse dynamics of the planned
            motion, default) or ``"plan"`` (the planner's torques).

    Raises:
        InputShapeError: negative or non-finite gains, an unknown
            feed-forward source.
    """

    kp: float | Sequence[float] = 100.0
    kd: float | Sequence[float] = 20.0
    feedforward: str = "model"

    def __post_init__(self):
        _gains("kp", self.kp)
        _gains("kd", self.kd)
        if self.feedforward not in FEEDFORWARD_SOURCES:
            raise InputShapeError(f"feedforward must be one of {FEEDFORWARD_SOURCES}, got {self.feedforward!r}")

    @cached_property
    def _gain_arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """(kp, kd) as checked 1-D arrays."""
        return _gains("kp", self.kp), _gains("kd", self.kd)

    def feedforward_torques(self, model: mujoco.MjModel, actuation: Actuation, points: PlanPoints) -> np.ndarray:
        """MuJoCo inverse dynamics of the planned motion (``"model"``) or the planned torques."""
        if self.feedforward == "plan":
            return np.array(points.tau, dtype=float)
        data = mujoco.MjData(model)
        out = np.zeros((points.q.shape[0], actuation.n_joints))
        for k in range(points.q.shape[0]):
            data.qpos[:], data.qvel[:], data.qacc[:] = 0.0, 0.0, 0.0
            data.qpos[actuation.qpos], data.qvel[actuation.dofs], data.qacc[actuation.dofs] = (
                points.q[k], points.dq[k], points.ddq[k]
            )
            mujoco.mj_inverse(model, data)
            out[k] = data.qfrc_inverse[actuation.dofs]
        return out

    def torque(
        self, model: mujoco.MjModel, data: mujoco.MjData, actuation: Actuation, state: Measurement, target: Target
    ) -> np.ndarray:
        """``tau_ff + M(q) (kp e + kd de)`` with the mass matrix of ``data``.

        Raises:
            InputShapeError: per-joint gains whose length is not n.
        """
        n = state.q.size
        kp, kd = (_fitting(name, gain, n, "joints") for name, gain in zip(("kp", "kd"), self._gain_arrays))
        mass_matrix = np.zeros((model.nv, model.nv))
        mujoco.mj_fullM(model, data, mass_matrix)
        correction = kp * (target.q - state.q) + kd * (target.dq - state.dq)
        return target.tau + mass_matrix[np.ix_(actuation.dofs, actuation.dofs)] @ correction

    def as_dict(self) -> dict:
        """JSON description of the law, its gains and feed-forward source."""
        return {
            "law": "tau = tau_ff + M(q) (kp (q_plan - q) + kd (dq_plan - dq))",
            "kp_per_s2": _gains("kp", self.kp).tolist(),
            "kd_per_s": _gains("kd", self.kd).tolist(),
            "feedforward": self.feedforward,
        }


# ==================================================================== legged
@dataclass(frozen=True)
class LeggedController(Controller):
    """Inverse-dynamics feed-forward + joint PD + foot-force P (module docstring).

    Attributes:
        kp: Joint stiffness [N m/rad], scalar or one per leg joint (in leg
            order, joints within a leg).
        kd: Joint damping [N m s/rad], same shapes.
        kf: Foot-force gain [-] (0: no force feedback).
    """

    kp: float | Sequence[float] = 300.0
    kd: float | Sequence[float] = 3.0
    kf: float = 0.5

    def __post_init__(self):
        _gains("kp", self.kp)
        _gains("kd", self.kd)
        if _gains("kf", self.kf).size != 1:
            raise InputShapeError(f"kf must be one number, got {self.kf!r}")

    @cached_property
    def _gain_arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """(kp, kd) as checked 1-D arrays."""
        return _gains("kp", self.kp), _gains("kd", self.kd)

    def _fitting_gains(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        """(kp, kd), one or n entries each."""
        return tuple(_fitting(name, gain, n, "leg joints") for name, gain in zip(("kp", "kd"), self._gain_arrays))

    def gains(self, n: int) -> tuple[np.ndarray, np.ndarray, float]:
        """(kp, kd) broadcast to n joints and kf.

        Raises:
            InputShapeError: per-joint gains whose length is not n.
        """
        kp, kd = (np.broadcast_to(gain, (n,)).copy() for gain in self._fitting_gains(n))
        return kp, kd, float(self.kf)

    def feedforward_torques(self, model: mujoco.MjModel, actuation: Actuation, points: PlanPoints) -> np.ndarray:
        """The planner's torques (they hold the planned ground reactions)."""
        return points.tau

    def torque(
        self, model: mujoco.MjModel, data: mujoco.MjData, actuation: Actuation, state: Measurement, target: Target
    ) -> np.ndarray:
        """The law at the measured state, with the feet's Jacobians of ``data``."""
        kp, kd = self._fitting_gains(state.q.size)
        kf = float(self.kf)
        tau = target.tau + kp * (target.q - state.q) + kd * (target.dq - state.dq)
        jacobian = np.zeros((3, model.nv))
        for index, foot in enumerate(actuation.feet):
            mujoco.mj_jacSite(model, data, jacobian, None, foot.site)
            leg = np.ascontiguousarray(jacobian[:, foot.dofs])  # (3, m) d p_foot / d q_leg
            tau[foot.columns] -= leg.T @ (kf * (target.forces[index] - state.foot_forces[index]))
        return tau

    def implicit_damping(self, n: int) -> np.ndarray:
        """kd: the joint damping is MuJoCo's, integrated implicitly under an implicit integrator."""
        return self.gains(n)[1]

    def as_dict(self) -> dict:
        """JSON description of the law and its gains."""
        return {
            "law": "tau = tau_plan + kp (q_plan - q) + kd (dq_plan - dq) - J_foot_world^T kf (f_plan - f_meas)",
            "feedforward": "plan (floating-base inverse dynamics with the planned foot forces)",
            "kp_Nm_per_rad": _gains("kp", self.kp).tolist(),
            "kd_Nms_per_rad": _gains("kd", self.kd).tolist(),
            "kf": float(self.kf),
        }
