"""SE(3) helpers written with CasADi symbols (Pinocchio's (linear, angular) order).

``pinocchio.casadi`` is not in the pip wheel of ``pin``, so the symbolic
kinematics used inside the NLP are written here with CasADi itself. They
mirror :mod:`codesign_nlp.model.spatial` (same conventions) and are tested against
it.
"""

from __future__ import annotations

import casadi as ca

__all__ = [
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
