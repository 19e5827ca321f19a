"""SE(3) helpers written with CasADi symbols (Pinocchio's (linear, angular) order).

``pinocchio.casadi`` is not in the pip wheel of ``pin``, so the symbolic
kinematics used inside the NLP are written here with CasADi itself. They
mirror :mod:`codesign_nlp.model.spatial` (same conventions) and are tested against
it.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

__all__ = [
    "design_frames_casadi",
    "exp6_casadi",
    "hat3_casadi",
    "revolute_z_casadi",
]

_TAYLOR_THRESHOLD = 1e-4  # [rad] below this angle the series are used


def hat3_casadi(w):
    """Skew matrix [w] of a 3-vector (CasADi SX/MX)."""
    return ca.vertcat(
        ca.horzcat(0, -w[2], w[1]),
        ca.horzcat(w[2], 0, -w[0]),
        ca.horzcat(-w[1], w[0], 0),
    )


def exp6_casadi(eta):
    """exp([eta]) for eta = (v, w), as a 4x4 CasADi matrix (thesis eq. 2.1.6).

    ``R = I + a [w] + b [w]^2``, ``p = (I + b [w] + c [w]^2) v`` with
    ``a = sin t / t``, ``b = (1 - cos t) / t^2``, ``c = (t - sin t) / t^3``,
    ``t = |w|``. Both branches of the small-angle switch are finite
    everywhere, so derivatives of any order are free of NaN.
    """
    v = eta[0:3]
    w = eta[3:6]
    theta_sq = ca.dot(w, w)
    small = theta_sq < _TAYLOR_THRESHOLD**2
    theta = ca.sqrt(ca.if_else(small, 1.0, theta_sq))
    a_exact = ca.sin(theta) / theta
    b_exact = (1 - ca.cos(theta)) / theta**2
    c_exact = (theta - ca.sin(theta)) / theta**3
    a = ca.if_else(small, 1 - theta_sq / 6 + theta_sq**2 / 120, a_exact)
    b = ca.if_else(small, 0.5 - theta_sq / 24 + theta_sq**2 / 720, b_exact)
    c = ca.if_else(small, 1.0 / 6 - theta_sq / 120 + theta_sq**2 / 5040, c_exact)
    W = hat3_casadi(w)
    W2 = W @ W
    R = ca.DM.eye(3) + a * W + b * W2
    p = (ca.DM.eye(3) + b * W + c * W2) @ v
    return ca.vertcat(ca.horzcat(R, p), ca.DM([[0, 0, 0, 1]]))


def revolute_z_casadi(theta):
    """Homogeneous rotation about the local z axis by ``theta`` [rad]."""
    c = ca.cos(theta)
    s = ca.sin(theta)
    return ca.vertcat(
        ca.horzcat(c, -s, 0, 0),
        ca.horzcat(s, c, 0, 0),
        ca.DM([[0, 0, 1, 0], [0, 0, 0, 1]]),
    )


def design_frames_casadi(parametrization, design0, xi) -> dict:
    """Frame placements ``T_k(xi) = exp(eta_k) T_k0``, ``eta = B (xi - xi0)`` (eq. 3.2.7), symbolic.

    Args:
        parametrization: The :class:`~codesign_nlp.model.design_variables.DesignParametrization`
            (its ``B`` (6 n_frames, n_design) and ``initial`` xi0).
        design0: The initial :class:`~codesign_nlp.model.design.Design`.
        xi: (n_design,) CasADi SX/MX design variables.

    Returns:
        Frame name -> (4, 4) pose in the base frame at the zero configuration
        (:meth:`Design.placement`): a constant DM for a frame no variable
        moves, a pure shift for translation-only variables.
    """
    B = np.asarray(parametrization.B)
    eta = ca.mtimes(ca.DM(B), xi - ca.DM(np.asarray(parametrization.initial)))
    frames = {}
    for k, name in enumerate(design0.names):
        T0 = ca.DM(design0.placement(name))
        block = B[6 * k : 6 * k + 6]
        if not np.any(block):
            frames[name] = T0
        elif not np.any(block[3:]):  # translation only: exp(eta) is a pure shift
            shift = ca.vertcat(ca.horzcat(ca.DM.eye(3), eta[6 * k : 6 * k + 3]), ca.DM([[0, 0, 0, 1]]))
            frames[name] = shift @ T0
        else:
            frames[name] = exp6_casadi(eta[6 * k : 6 * k + 6]) @ T0
    return frames


def chain_point_casadi(frames: dict, chain, end_effector: str, q):
    """Position of ``end_effector`` in the base frame (eq. A.3.11), symbolic.

    ``p = (prod_i T_i Rz(q_i) T_i^-1) p_ee0`` over the joints of ``chain``
    (each joint frame's placement ``T_i`` from :func:`design_frames_casadi`
    composed with its parents', revolute about its local z axis).
    """
    T = ca.DM.eye(4)
    for a, name in enumerate(chain):
        Ti = frames[name]
        Ti_inv = ca.vertcat(ca.horzcat(Ti[:3, :3].T, -Ti[:3, :3].T @ Ti[:3, 3]), ca.DM([[0, 0, 0, 1]]))
        T = T @ Ti @ revolute_z_casadi(q[a]) @ Ti_inv
    return (T @ frames[end_effector][:, 3])[:3]
