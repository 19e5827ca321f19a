"""The serial-chain inverse dynamics of :mod:`codesign_nlp.dynamics.chain` in CasADi.

Algorithm 1 of the thesis (recursive Newton-Euler in the Kwon-Choi-Park
product-of-exponentials form) written with CasADi symbols for one sample, so
that CasADi's automatic differentiation gives a Jacobian independent of the
analytic recursion (used by tests, by ``scripts/bench_derivatives.py`` and by
an "ipopt-ad" solver). Conventions are exactly those of
:func:`codesign_nlp.dynamics.chain.serial_chain_derivatives`:

* twists (v, w), wrenches (f, m);
* ``screws`` stacks ``A_i = (p_i x z_i, z_i)`` (6 per joint) in the chain's
  base frame at q = 0; link frame {i} coincides with the base frame at
  q = 0 and ``T_{i-1,i} = exp([A_i(eta_i)] q_i)``;
* ``inertias`` stacks Pinocchio dynamic parameters ``[m, m c, I_xx, I_xy,
  I_yy, I_xz, I_yz, I_zz]`` (10 per link) in link frame {i}, about its
  origin;
* ``base_acceleration = dV_0/dt - (R_0^T g, 0)``, ``base_velocity = V_0``;
* ``tip_wrench``: wrench of the environment on link n, in link frame {n};
* ``eta`` stacks design perturbations ``eta_i = (v, w)`` (6 per joint) in the
  base frame: the screws used are ``A_i(eta_i) = Ad(exp(eta_i)) A_i``
  (thesis eq. 2.3.28), with the exact SE(3) exponential, valid for any eta
  (derivatives at eta = 0 are the design derivatives of the thesis).

Both exponentials (of ``eta_i`` and of ``A_i q_i``) use the general se(3)
exponential, so the function and its derivatives are also right for screws
whose rotational part is not unit.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from codesign_nlp.model.symbolic_spatial import exp6_casadi

__all__ = [
    "INPUT_NAMES",
    "casadi_chain_jacobian_function",
    "casadi_chain_torque_function",
    "chain_inverse_dynamics_symbolic",
    "chain_screws_casadi",
    "tip_wrench_casadi",
]

INPUT_NAMES = (
    "screws",
    "inertias",
    "q",
    "dq",
    "ddq",
    "base_acceleration",
    "base_velocity",
    "tip_wrench",
    "eta",
)


def chain_screws_casadi(frames: dict, joints) -> ca.SX:
    """(6n,) stacked screws ``A_i = (p_i x z_i, z_i)`` (eq. A.1.2) of the chain's joint frames (SX 4x4 each,
    base frame, z = joint axis)."""
    screws = []
    for joint in joints:
        T = frames[joint]
        z, p = T[0:3, 2], T[0:3, 3]
        screws.append(ca.vertcat(ca.cross(p, z), z))
    return ca.vertcat(*screws)


def tip_wrench_casadi(screws, q, foot, force, base_rotation):
    """Tip wrench ``(f_n, p_ee x f_n)``, ``f_n = R_n(q)^T R_b^T f`` of a world foot force (SX; contacts eq. 1).

    Args:
        screws: (6n,) stacked screws at q = 0 (base frame).
        q: (n,) joint angles [rad].
        foot: (3,) the foot's position in link frame {n} (= trunk frame at q = 0) [m].
        force: (3,) world ground reaction force [N].
        base_rotation: (3, 3) trunk orientation R_b in the world (array or symbol).
    """
    R_n = ca.DM.eye(3)
    for i in range(q.shape[0]):
        R_n = R_n @ exp6_casadi(screws[6 * i : 6 * i + 6] * q[i])[0:3, 0:3]  # T_0n = prod exp([A_i] q_i)
    R_b = ca.DM(base_rotation) if isinstance(base_rotation, np.ndarray) else base_rotation
    f_n = R_n.T @ (R_b.T @ force)
    return ca.vertcat(f_n, ca.cross(foot, f_n))


def _twist_to_child(R, p, V):
    """``Ad(T^-1) V`` for T = (R, p): ``(R^T (v - p x w), R^T w)``."""
    v, w = V[0:3], V[3:6]
    return ca.vertcat(R.T @ (v - ca.cross(p, w)), R.T @ w)


def _twist_to_parent(R, p, V):
    """``Ad(T) V`` for T = (R, p): ``(R v + p x R w, R w)``."""
    Rw = R @ V[3:6]
    return ca.vertcat(R @ V[0:3] + ca.cross(p, Rw), Rw)


def _wrench_to_parent(R, p, F):
    """``Ad(T^-1)^T F`` for T = (R, p): ``(R f, p x R f + R m)``."""
    Rf = R @ F[0:3]
    return ca.vertcat(Rf, ca.cross(p, Rf) + R @ F[3:6])


def _bracket(V, W):
    """Lie bracket ``ad(V) W = (w x w_v + v x w_w, w x w_w)``."""
    v, w = V[0:3], V[3:6]
    return ca.vertcat(ca.cross(w, W[0:3]) + ca.cross(v, W[3:6]), ca.cross(w, W[3:6]))


def _coadjoint(V, F):
    """``ad(V)^T F = (-w x f, -v x f - w x m)``."""
    v, w = V[0:3], V[3:6]
    f, m = F[0:3], F[3:6]
    return ca.vertcat(-ca.cross(w, f), -ca.cross(v, f) - ca.cross(w, m))


def _momentum(phi, V):
    """``G(phi) V = (m v - h x w, h x v + I_o w)``."""
    m, h = phi[0], phi[1:4]
    Ixx, Ixy, Iyy, Ixz, Iyz, Izz = (phi[4 + k] for k in range(6))
    I_o = ca.vertcat(ca.horzcat(Ixx, Ixy, Ixz), ca.horzcat(Ixy, Iyy, Iyz), ca.horzcat(Ixz, Iyz, Izz))
    v, w = V[0:3], V[3:6]
    return ca.vertcat(m * v - ca.cross(h, w), ca.cross(h, v) + I_o @ w)


def chain_inverse_dynamics_symbolic(screws, inertias, q, dq, ddq, base_acceleration, base_velocity, tip_wrench, eta):
    """Algorithm 1 on CasADi expressions (SX or MX), one sample.

    Args:
        screws: (6n,) stacked screws (v, w) in the base frame at q = 0.
        inertias: (10n,) stacked dynamic parameters of the links.
        q, dq, ddq: (n,) joint angles [rad], velocities, accelerations.
        base_acceleration: (6,) ``dV_0/dt - (R_0^T g, 0)``.
        base_velocity: (6,) body twist of the base.
        tip_wrench: (6,) environment wrench on link n, in link frame {n}.
        eta: (6n,) screw perturbations, ``A_i <- Ad(exp(eta_i)) A_i``.

    Returns:
        ``(tau, base_wrench)``: (n,) joint torques [N m] and (6,) wrench the
        base exerts on link 1 in the base frame.
    """
    n = q.shape[0]
    A, R, p, V, dV = [], [], [], [], []
    V_prev, dV_prev = base_velocity, base_acceleration
    for i in range(n):
        E = exp6_casadi(eta[6 * i : 6 * i + 6])
        A_i = _twist_to_parent(E[0:3, 0:3], E[0:3, 3], screws[6 * i : 6 * i + 6])
        T_i = exp6_casadi(A_i * q[i])
        R_i, p_i = T_i[0:3, 0:3], T_i[0:3, 3]
        V_i = _twist_to_child(R_i, p_i, V_prev) + A_i * dq[i]
        dV_i = _twist_to_child(R_i, p_i, dV_prev) + _bracket(V_i, A_i) * dq[i] + A_i * ddq[i]
        A.append(A_i)
        R.append(R_i)
        p.append(p_i)
        V.append(V_i)
        dV.append(dV_i)
        V_prev, dV_prev = V_i, dV_i
    F = -tip_wrench
    tau = [None] * n
    for i in range(n - 1, -1, -1):
        if i < n - 1:
            F = _wrench_to_parent(R[i + 1], p[i + 1], F)
        phi = inertias[10 * i : 10 * i + 10]
        F = F + _momentum(phi, dV[i]) - _coadjoint(V[i], _momentum(phi, V[i]))
        tau[i] = ca.dot(A[i], F)
    base_wrench = _wrench_to_parent(R[0], p[0], F)
    return ca.vertcat(*tau), base_wrench


def _symbols(n: int) -> list:
    sizes = {"screws": 6 * n, "inertias": 10 * n, "q": n, "dq": n, "ddq": n, "base_acceleration": 6,
             "base_velocity": 6, "tip_wrench": 6, "eta": 6 * n}
    return [ca.SX.sym(name, sizes[name]) for name in INPUT_NAMES]


def casadi_chain_torque_function(n: int) -> ca.Function:
    """CasADi SX Function of the inverse dynamics of an n-joint chain, one sample.

    Inputs (in this order, names as :data:`INPUT_NAMES`): ``screws`` (6n),
    ``inertias`` (10n), ``q`` (n), ``dq`` (n), ``ddq`` (n),
    ``base_acceleration`` (6), ``base_velocity`` (6), ``tip_wrench`` (6),
    ``eta`` (6n). Inputs left out of a keyword call are zero (CasADi's rule),
    so ``eta``, ``base_velocity`` and ``tip_wrench`` are optional there.

    Outputs: ``tau`` (n) and ``base_wrench`` (6).

    Args:
        n: Number of joints (>= 1).

    Returns:
        ``casadi.Function("chain_inverse_dynamics", ...)``; call ``.map(T)``
        to evaluate T samples (columns).
    """
    if n < 1:
        raise ValueError(f"n must be >= 1, got {n}")
    args = _symbols(n)
    tau, base_wrench = chain_inverse_dynamics_symbolic(*args)
    return ca.Function("chain_inverse_dynamics", args, [tau, base_wrench], list(INPUT_NAMES), ["tau", "base_wrench"])


def casadi_chain_jacobian_function(n: int) -> ca.Function:
    """CasADi AD Jacobians of the chain inverse dynamics, one sample.

    Same inputs as :func:`casadi_chain_torque_function`. Outputs ``tau`` (n),
    ``base_wrench`` (6), ``jacobian`` (n, 9n) and ``base_wrench_jacobian``
    (6, 9n), the derivatives w.r.t. ``[eta (6n), q, dq, ddq]`` (the column
    order of :class:`codesign_nlp.dynamics.chain.ChainDerivatives`), evaluated at
    the given eta (eta = 0: the design derivatives).

    Args:
        n: Number of joints (>= 1).

    Returns:
        ``casadi.Function("chain_inverse_dynamics_jacobian", ...)`` built by
        ``casadi.jacobian`` on SX expressions (evaluated in CasADi's SX
        virtual machine unless code-generated).
    """
    if n < 1:
        raise ValueError(f"n must be >= 1, got {n}")
    args = _symbols(n)
    named = dict(zip(INPUT_NAMES, args))
    tau, base_wrench = chain_inverse_dynamics_symbolic(*args)
    x = ca.vertcat(named["eta"], named["q"], named["dq"], named["ddq"])
    return ca.Function(
        "chain_inverse_dynamics_jacobian",
        args,
        [tau, base_wrench, ca.jacobian(tau, x), ca.jacobian(base_wrench, x)],
        list(INPUT_NAMES),
        ["tau", "base_wrench", "jacobian", "base_wrench_jacobian"],
    )
