"""Contact forces at the feet: their tip wrench, its derivatives, the friction pyramid.

A chain with stance samples (:attr:`ChainTranscription.stance_samples`) has a
world ground reaction force ``f`` [N] on its end-effector (foot) at each of
them. On the chain's last link it is the tip wrench, in link frame {n}::

    f_n = R_n(q)^T R_b^T f,     F_tip = (f_n, p_ee x f_n)           (1)

with ``R_n(q)`` the rotation of link frame {n} in the base (trunk) frame,
``R_b`` the trunk's orientation in the world and ``p_ee`` the foot's position
in {n} (its position in the trunk frame at the zero configuration, a design
quantity). The torques are then ``tau = ID - J_n^T F_tip = ID - J_foot^T
R_b^T f`` (``J_foot`` the trunk-frame position Jacobian of the foot).

Derivatives of (1) (proved by finite differences in tests/test_contacts.py):
with ``S_n`` the body Jacobian of {n} (``tip_jacobian = -S_n^T``) and ``dw``
the body rotation increment of {n}: ``d f_n = [f_n] dw`` and ``d m = p_ee x d
f_n + d p_ee x f_n = [p_ee][f_n] dw - [f_n] d p_ee``, where ``dw = S_n[3:]
dq`` for the motion and, for the design twist ``eta_i`` of joint i, ``dw`` is
the angular part of ``(Ad(T_0n^-1 T_0,i-1) - Ad(T_0n^-1 T_0,i)) eta_i``
(thesis eq. A.3.15); the foot moves as ``d p_ee = v + w x p_ee``.

Friction pyramid (thesis eqs. 3.2.18, 4.2.1), linear in the forces:
``mu f_z - f_x >= 0``, ``mu f_z + f_x >= 0``, the same for y; ``f_z >= 0`` is
a variable bound.

Load ramp (``gait.force_ramp_duration`` T > 0): at a stance sample whose load
factor ``r = min(1, d / T) < 1`` (``d`` the time to the foot's nearest
lift-off or touchdown, :meth:`codesign_nlp.problem.gait.Gait.force_ramp`) the
normal force is bounded, ``f_z <= r W`` with ``W`` the robot's weight at the
initial design [N], a variable bound like ``f_z >= 0``; the pyramid then
takes the tangential force down with it. Where ``r = 0`` (the lift-off and
touchdown samples themselves) all three components are fixed at 0 by their
bounds and the sample has no pyramid rows (they would read ``0 >= 0``).
Between consecutive samples the bound changes by at most ``W dt / T``, and so
may the normal force itself: the linear rows ``|f_z(t_j+1) - f_z(t_j)| <= W
(t_j+1 - t_j) / T`` between consecutive stance samples of a foot
(:meth:`ContactForces.rate_rows`) keep the load that the other feet take over
at a lift-off or touchdown from jumping as well.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np
import scipy.sparse as sp

from codesign_nlp.dynamics.chain import chain_frames
from codesign_nlp.model.design import Design
from codesign_nlp.model.spatial import hat3
from codesign_nlp.nlp.base import ChainTranscription

__all__ = [
    "ContactForces",
    "FRICTION_FACE_LABELS",
    "TipWrench",
    "friction_faces",
    "tip_force_map",
    "tip_wrench",
]

FRICTION_FACE_LABELS = ("mu_fz-fx", "mu_fz+fx", "mu_fz-fy", "mu_fz+fy")
"""Names of the pyramid's faces, in row order."""


def friction_faces(mu: float) -> np.ndarray:
    """(4, 3) rows ``a`` of the pyramid faces ``a . f >= 0`` (order :data:`FRICTION_FACE_LABELS`)."""
    return np.array([[-1.0, 0.0, mu], [1.0, 0.0, mu], [0.0, -1.0, mu], [0.0, 1.0, mu]])


def tip_force_map(R_n: np.ndarray, p: np.ndarray, R_b: np.ndarray | None = None) -> np.ndarray:
    """(N, 6, 3) ``dF_tip / df`` of (1): ``[R_n^T; [p] R_n^T] R_b^T`` (identity trunk if R_b is None)."""
    Rt = np.swapaxes(R_n, -1, -2)
    out = np.concatenate([Rt, hat3(p) @ Rt], axis=-2)
    if R_b is not None:
        out = out @ np.swapaxes(R_b, -1, -2)
    return out


def tip_wrench(design: Design, chain: ChainTranscription, q: np.ndarray, forces: np.ndarray,
               base_rotation: np.ndarray | None) -> np.ndarray:
    """(N, 6) tip wrench (1) in link frame {n} of world foot forces (N, 3) [N, N m]."""
    frames = chain_frames(design.screws(chain.chain), q)
    M = tip_force_map(frames[:, -1, :3, :3], design[chain.end_effector].position, base_rotation)
    return (M @ forces[..., None])[..., 0]


@dataclass(frozen=True)
class TipWrench:
    """The tip wrench (1) of one chain at its samples and its derivatives.

    Attributes:
        wrench: (N, 6) ``F_tip`` [N, N m], link frame {n}.
        d_force: (N, 6, 3) ``dF_tip/df``.
        d_eta: (N, 6, 6 n) ``dF_tip/d(eta_1..eta_n)`` (joint frame twists).
        d_foot: (N, 6, 6) ``dF_tip/d eta_foot`` (the end-effector frame's twist).
    """

    wrench: np.ndarray
    d_force: np.ndarray
    d_eta: np.ndarray
    d_foot: np.ndarray
    _force_hat: np.ndarray
    _foot_hat: np.ndarray

    def d_q(self, tip_jacobian: np.ndarray) -> np.ndarray:
        """(N, 6, n) ``dF_tip/dq`` from the chain's ``tip_jacobian = -S_n^T`` (N, n, 6)."""
        S = -np.swapaxes(tip_jacobian, -1, -2)  # (N, 6, n) body Jacobian of {n}
        return self._rotation_columns(S[:, 3:, :])

    def _rotation_columns(self, dw: np.ndarray) -> np.ndarray:
        """dw (N, 3, k) -> dF (N, 6, k): ``d f_n = [f_n] dw``, ``d m = [p] d f_n``."""
        df = self._force_hat @ dw
        return np.concatenate([df, self._foot_hat @ df], axis=-2)

    @classmethod
    def at(cls, design: Design, chain: ChainTranscription, q: np.ndarray, forces: np.ndarray,
           base_rotation: np.ndarray | None) -> "TipWrench":
        """The tip wrench of world foot forces (N, 3) at joint angles q (N, n) on a design."""
        screws = design.screws(chain.chain)
        frames = chain_frames(screws, q)  # (N, n, 4, 4) T_{0,i}
        T_n = frames[:, -1]
        p = design[chain.end_effector].position
        d_force = tip_force_map(T_n[:, :3, :3], p, base_rotation)
        wrench = (d_force @ forces[..., None])[..., 0]
        Hf = hat3(wrench[:, :3])  # (N, 3, 3)
        Hp = hat3(p)
        partial = cls(wrench, d_force, np.zeros(0), np.zeros(0), Hf, Hp)
        # d(eta_i) moves F_tip through the rotation of {n} only: the angular rows of Ad(T_n^-1 T_{i-1}) -
        # Ad(T_n^-1 T_i) are [0, R_n^T R_{i-1} - R_n^T R_i] (Ad(T) = [[R, [p] R], [0, R]], T_0 = 1)
        Rt = np.swapaxes(T_n[:, :3, :3], -1, -2)  # R_n^T
        relative = np.concatenate([Rt[:, None], Rt[:, None] @ frames[:, :, :3, :3]], axis=1)  # R_n^T R_i, i = 0..n
        dw = np.zeros((len(q), len(chain.chain), 3, 6))
        dw[..., 3:] = relative[:, :-1] - relative[:, 1:]
        blocks = [partial._rotation_columns(dw[:, i]) for i in range(len(chain.chain))]
        dp = np.hstack([np.eye(3), -Hp])  # (3, 6)
        d_foot = np.concatenate([np.zeros((len(q), 3, 6)), -Hf @ dp], axis=-2)
        return cls(wrench, d_force, np.concatenate(blocks, axis=-1), d_foot, Hf, Hp)


class ContactForces:
    """The force variables of the chains that touch the ground.

    Args:
        chains: All chains of the NLP (those without stance samples are skipped).
        n_variables: Length of x.
        friction_coefficient: Coulomb coefficient mu of the pyramid.
        weight: ``W`` of the load ramp ``f_z <= r W`` [N] (the robot's
            weight; used only by chains with a :attr:`ChainTranscription.force_ramp`).
    """

    def __init__(self, chains: Sequence[ChainTranscription], n_variables: int, friction_coefficient: float,
                 weight: float = 0.0):
        self.chains = [c for c in chains if c.has_contact]
        self.n_variables = n_variables
        self.friction_coefficient = float(friction_coefficient)
        self.weight = float(weight)

    def normal_force_limit(self, chain: ChainTranscription) -> np.ndarray:
        """(S,) upper bound of ``f_z`` at the chain's stance samples [N]: ``r W`` where the ramp ``r < 1``, else inf."""
        limit = np.full(len(chain.stance_samples), np.inf)
        if chain.force_ramp is not None:
            ramped = chain.force_ramp < 1.0
            limit[ramped] = chain.force_ramp[ramped] * self.weight
        return limit

    def normal_force_limits(self, chain: ChainTranscription) -> np.ndarray:
        """(N,) :meth:`normal_force_limit` at every sample [N] (0 in swing)."""
        out = np.zeros(len(chain.times))
        out[chain.stance_samples] = self.normal_force_limit(chain)
        return out

    def stance_forces(self, x: np.ndarray, chain: ChainTranscription) -> np.ndarray:
        """(S, 3) world ground reaction forces at the chain's stance samples [N]."""
        return np.asarray(x)[chain.force_offset : chain.force_offset + chain.n_forces].reshape(-1, 3)

    def forces(self, x: np.ndarray, chain: ChainTranscription) -> np.ndarray:
        """(N, 3) world ground reaction force on the foot at every sample [N] (zero in swing)."""
        out = np.zeros((len(chain.times), 3))
        if chain.has_contact:
            out[chain.stance_samples] = self.stance_forces(x, chain)
        return out

    def apply_bounds(self, lower: np.ndarray, upper: np.ndarray) -> None:
        """``f_z >= 0`` (eq. 4.2.1) and the load ramp ``f_z <= r W`` in the variable bounds (in place); all
        three components fixed at 0 where ``r = 0``."""
        for chain in self.chains:
            block = slice(chain.force_offset, chain.force_offset + chain.n_forces)
            lo, hi = lower[block].reshape(-1, 3), upper[block].reshape(-1, 3)  # views
            limit = self.normal_force_limit(chain)
            lo[:, 2] = 0.0
            hi[:, 2] = limit
            lo[limit == 0.0] = 0.0
            hi[limit == 0.0] = 0.0

    def friction_rows(self) -> tuple[sp.csc_matrix, list[str]]:
        """The pyramid rows ``A x >= 0`` (chain, stance sample, face) and their names."""
        faces = friction_faces(self.friction_coefficient)
        rows, cols, vals, names = [], [], [], []
        row = 0
        for chain in self.chains:
            limit = self.normal_force_limit(chain)
            for k, j in enumerate(chain.stance_samples):
                if limit[k] == 0.0:  # forces fixed at zero by their bounds
                    continue
                for face, label in zip(faces, FRICTION_FACE_LABELS):
                    for axis in range(3):
                        if face[axis] != 0.0:
                            rows.append(row)
                            cols.append(chain.force_offset + 3 * k + axis)
                            vals.append(face[axis])
                    names.append(f"{chain.name}.friction[{j}].{label}")
                    row += 1
        return sp.csc_matrix((vals, (rows, cols)), shape=(row, self.n_variables)), names

    def rate_rows(self) -> tuple[sp.csc_matrix, list[str], np.ndarray]:
        """The rate rows ``-b <= f_z(t_j+1) - f_z(t_j) <= b``, ``b = W (t_j+1 - t_j) / T``, of the chains with a
        ramp (consecutive stance samples, not both fixed at zero): the matrix, the row names, and ``b`` [N]."""
        rows, cols, vals, names, limits = [], [], [], [], []
        for chain in self.chains:
            if chain.force_ramp is None or chain.force_ramp_duration <= 0.0:
                continue
            limit = self.normal_force_limit(chain)
            samples = chain.stance_samples
            for k in range(len(samples) - 1):
                j = samples[k]
                if samples[k + 1] != j + 1 or (limit[k] == 0.0 and limit[k + 1] == 0.0):
                    continue
                row = len(names)
                rows += [row, row]
                cols += [chain.force_offset + 3 * k + 2, chain.force_offset + 3 * (k + 1) + 2]
                vals += [-1.0, 1.0]
                names.append(f"{chain.name}.force_rate[{j}]")
                limits.append(self.weight * float(chain.times[j + 1] - chain.times[j]) / chain.force_ramp_duration)
        A = sp.csc_matrix((vals, (rows, cols)), shape=(len(names), self.n_variables))
        return A, names, np.array(limits)

    def force_jump(self, x: np.ndarray) -> float:
        """Largest change of a foot's force between consecutive samples [N], swing counted as zero force (so
        the jumps at lift-off and touch-down are included)."""
        jumps = [np.linalg.norm(np.diff(self.forces(x, chain), axis=0), axis=1).max(initial=0.0)
                 for chain in self.chains]
        return float(max(jumps, default=0.0))

    def friction_margin(self, x: np.ndarray) -> float:
        """Least of ``f_z`` and ``mu f_z - |f_x|``, ``mu f_z - |f_y|`` over all stance samples [N] (>= 0: inside)."""
        mu = self.friction_coefficient
        margins = []
        for chain in self.chains:
            f = self.stance_forces(x, chain)
            margins += [f[:, 2], mu * f[:, 2] - np.abs(f[:, 0]), mu * f[:, 2] - np.abs(f[:, 1])]
        return float(np.min(np.concatenate(margins)))
