"""se(3)/SE(3) helpers in Pinocchio's (linear, angular) order.

Conventions used throughout codesign_nlp:

* A twist is ``V = (v, w)``: linear part first, angular part second
  (Pinocchio's ``Motion`` order). The thesis writes ``(w, v)``; convert with
  :func:`swap_halves` only where a thesis formula is compared.
* A wrench is ``F = (f, m)``: force first, moment second (Pinocchio's
  ``Force`` order).
* ``T`` is a 4x4 homogeneous matrix ``[[R, p], [0, 1]]``.
* ``Ad(T)`` maps twists expressed in the child frame to the parent frame:
  ``V_parent = Ad(T_parent_child) V_child`` (thesis eq. 2.1.15, reordered).
* ``ad(V)`` is the Lie bracket ``ad(V) W = [V, W]`` (thesis eq. 2.1.17,
  reordered); ``ad_star(V) = ad(V).T`` acts on wrenches with a minus sign in
  the Newton-Euler equation ``F = G dV - ad(V).T G V`` (eq. 2.2.20).
* ``ad_wrench(F)`` is the matrix with ``ad(V).T F = ad_wrench(F) V`` (the
  thesis's ``[ad*_F]``, used by the recursive differential dynamics).

Every function accepts a leading batch axis where noted (``(..., 6)`` or
``(..., 4, 4)``) and is vectorised with numpy; Pinocchio's own ``exp6``/
``log6``/``SE3.action`` are used for single elements.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

__all__ = [
    "Ad",
    "Ad_inv",
    "ad",
    "ad_wrench",
    "exp6",
    "exp_revolute",
    "hat3",
    "log6",
    "mirror_twist",
    "screw_from_frame",
    "swap_halves",
]

MIRROR_XZ = np.diag([1.0, -1.0, 1.0])  # reflection y -> -y through the x-z plane


def hat3(w: np.ndarray) -> np.ndarray:
    """Skew matrix [w] with [w] x = w x x, batched over leading axes.

    Args:
        w: (..., 3) vectors.

    Returns:
        (..., 3, 3) skew-symmetric matrices (thesis eq. 2.1.3).
    """
    w = np.asarray(w, dtype=float)
    out = np.zeros(w.shape[:-1] + (3, 3))
    out[..., 0, 1] = -w[..., 2]
    out[..., 0, 2] = w[..., 1]
    out[..., 1, 0] = w[..., 2]
    out[..., 1, 2] = -w[..., 0]
    out[..., 2, 0] = -w[..., 1]
    out[..., 2, 1] = w[..., 0]
    return out


def exp6(eta: np.ndarray) -> np.ndarray:
    """SE(3) exponential of a twist eta = (v, w) (thesis eq. 2.1.6).

    Args:
        eta: (6,) twist in (linear, angular) order.

    Returns:
        (4, 4) homogeneous matrix exp([eta]).
    """
    return pin.exp6(pin.Motion(np.asarray(eta, dtype=float))).homogeneous


def log6(T: np.ndarray) -> np.ndarray:
    """Inverse of :func:`exp6`: the twist (v, w) with exp6(log6(T)) = T."""
    return pin.log6(pin.SE3(np.asarray(T, dtype=float))).vector


def Ad(T: np.ndarray) -> np.ndarray:
    """Adjoint matrix of T, batched: (..., 4, 4) -> (..., 6, 6).

    ``Ad(T) = [[R, [p] R], [0, R]]`` in (linear, angular) order.
    """
    T = np.asarray(T, dtype=float)
    R = T[..., :3, :3]
    p = T[..., :3, 3]
    out = np.zeros(T.shape[:-2] + (6, 6))
    out[..., :3, :3] = R
    out[..., 3:, 3:] = R
    out[..., :3, 3:] = hat3(p) @ R
    return out


def Ad_inv(T: np.ndarray) -> np.ndarray:
    """Adjoint of T^-1, batched: ``[[R^T, -R^T [p]], [0, R^T]]``."""
    T = np.asarray(T, dtype=float)
    Rt = np.swapaxes(T[..., :3, :3], -1, -2)
    p = T[..., :3, 3]
    out = np.zeros(T.shape[:-2] + (6, 6))
    out[..., :3, :3] = Rt
    out[..., 3:, 3:] = Rt
    out[..., :3, 3:] = -Rt @ hat3(p)
    return out


def ad(V: np.ndarray) -> np.ndarray:
    """Lie bracket matrix of a twist V = (v, w), batched: (..., 6) -> (..., 6, 6).

    ``ad(V) = [[[w], [v]], [0, [w]]]`` so that ``ad(V) W = V x W`` (motion
    cross product, Pinocchio's ``Motion.cross``).
    """
    V = np.asarray(V, dtype=float)
    out = np.zeros(V.shape[:-1] + (6, 6))
    W = hat3(V[..., 3:])
    out[..., :3, :3] = W
    out[..., 3:, 3:] = W
    out[..., :3, 3:] = hat3(V[..., :3])
    return out


def ad_wrench(F: np.ndarray) -> np.ndarray:
    """Matrix ``B(F)`` with ``ad(V).T F = B(F) V`` for all V, batched.

    For F = (f, m): ``ad(V).T F = (-[w] f, -[v] f - [w] m)`` which equals
    ``[[0, [f]], [[f], [m]]] V``.
    """
    F = np.asarray(F, dtype=float)
    out = np.zeros(F.shape[:-1] + (6, 6))
    f = hat3(F[..., :3])
    out[..., :3, 3:] = f
    out[..., 3:, :3] = f
    out[..., 3:, 3:] = hat3(F[..., 3:])
    return out


def exp_revolute(A: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """exp([A] theta) for unit-axis revolute screws, batched over theta.

    Args:
        A: (6,) screw (v, w) with |w| = 1.
        theta: (...,) joint angles [rad].

    Returns:
        (..., 4, 4) homogeneous matrices (Rodrigues, thesis eq. 2.1.8).
    """
    theta = np.asarray(theta, dtype=float)
    v, w = A[:3], A[3:]
    W = hat3(w)
    W2 = W @ W
    s = np.sin(theta)[..., None, None]
    c = (1.0 - np.cos(theta))[..., None, None]
    R = np.eye(3) + s * W + c * W2
    G = theta[..., None, None] * np.eye(3) + c * W + (theta[..., None, None] - s) * W2
    out = np.zeros(theta.shape + (4, 4))
    out[..., :3, :3] = R
    out[..., :3, 3] = G @ v
    out[..., 3, 3] = 1.0
    return out


def screw_from_frame(T: np.ndarray) -> np.ndarray:
    """Revolute screw A = (p x z, z) of the z axis of frame T (eq. A.1.2).

    The screw is expressed in the frame in which T is given (the base frame
    at the zero configuration for designs).
    """
    z = T[:3, 2]
    p = T[:3, 3]
    return np.concatenate([np.cross(p, z), z])


def mirror_twist(eta: np.ndarray) -> np.ndarray:
    """Twist whose exponential is M exp(eta) M, M the x-z plane reflection.

    Linear part reflects as a vector, angular part as an axial vector:
    ``(M v, -M w)``. Used to tie left-right mirrored design variables.
    """
    eta = np.asarray(eta, dtype=float)
    out = np.empty_like(eta)
    out[..., :3] = eta[..., :3] @ MIRROR_XZ
    out[..., 3:] = -(eta[..., 3:] @ MIRROR_XZ)
    return out


def swap_halves(x: np.ndarray) -> np.ndarray:
    """Swap (a, b) -> (b, a) halves of 6-vectors: Pinocchio <-> thesis order."""
    x = np.asarray(x)
    return np.concatenate([x[..., 3:], x[..., :3]], axis=-1)
