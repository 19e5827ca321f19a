"""The closed-form recursive differential dynamics compiled by numba (one loop over samples).

The same equations as the default ``method="closed_form"`` of
:func:`codesign_nlp.dynamics.chain.serial_chain_derivatives` (see the module
docstring of :mod:`codesign_nlp.dynamics.chain` for the formulas: Algorithm 1
and Proposition 2.3.1 of the thesis, eqs. 2.3.30-2.3.34, solved in base-frame
coordinates; the regressor of eq. 2.2.26; the base wrench of eqs.
A.3.16-A.3.17), written sample by sample on 6x6 blocks so that numba compiles
the whole batch into machine code: no Python and no NumPy temporaries in the
per-sample path. The NumPy kernel stays the reference (tests compare to
1e-12).

Why numba (measured, ``scripts/bench_derivatives.py``): the JIT compiles
this module in about 10 s once and loads it from its on-disk cache
(``cache=True``, next to this file) in well under a second afterwards;
CasADi AD of the same torques compiled by gcc took 6-7 minutes to compile
and was slower than the NumPy kernel. numba is an ordinary dependency
(``pip install -e .``); where it cannot be imported, :data:`AVAILABLE` is
False and the chain functions fall back to the NumPy kernel.

Inputs are validated by the callers in :mod:`codesign_nlp.dynamics.chain`;
the kernels assume C-contiguous float64 arrays of consistent shapes.
"""

from __future__ import annotations

import math

import numpy as np

try:  # optional: without numba the NumPy kernel is used
    import numba
except ImportError:  # pragma: no cover - exercised only where numba is missing
    numba = None

__all__ = [
    "AVAILABLE",
    "chain_derivatives",
    "chain_inverse_dynamics",
]

AVAILABLE = numba is not None


def _jit(function):
    """``numba.njit(cache=True)`` where numba exists, else the plain function (never called then)."""
    if numba is None:  # pragma: no cover
        return function
    return numba.njit(cache=True, fastmath=False, error_model="numpy")(function)


@_jit
def _hat_into(x, out, r0, c0, scale):
    """``out[r0:r0+3, c0:c0+3] += scale * [x]`` (skew matrix of a 3-vector)."""
    out[r0 + 0, c0 + 1] -= scale * x[2]
    out[r0 + 0, c0 + 2] += scale * x[1]
    out[r0 + 1, c0 + 0] += scale * x[2]
    out[r0 + 1, c0 + 2] -= scale * x[0]
    out[r0 + 2, c0 + 0] -= scale * x[1]
    out[r0 + 2, c0 + 1] += scale * x[0]


@_jit
def _ad_into(V, out):
    """``out = ad(V) = [[[w], [v]], [0, [w]]]`` for V = (v, w)."""
    out[:, :] = 0.0
    _hat_into(V[3:], out, 0, 0, 1.0)
    _hat_into(V[3:], out, 3, 3, 1.0)
    _hat_into(V[:3], out, 0, 3, 1.0)


@_jit
def _ad_wrench_into(F, out):
    """``out = B(F) = [[0, [f]], [[f], [m]]]`` with ``ad(V)^T F = B(F) V``."""
    out[:, :] = 0.0
    _hat_into(F[:3], out, 0, 3, 1.0)
    _hat_into(F[:3], out, 3, 0, 1.0)
    _hat_into(F[3:], out, 3, 3, 1.0)


@_jit
def _momentum_regressor_into(V, out):
    """``out = K(V)`` (6x10) with ``G(phi) V = K(V) phi``."""
    out[:, :] = 0.0
    for k in range(3):
        out[k, 0] = V[k]
    _hat_into(V[3:], out, 0, 1, 1.0)
    _hat_into(V[:3], out, 3, 1, -1.0)
    w0, w1, w2 = V[3], V[4], V[5]
    out[3, 4], out[3, 5], out[3, 7] = w0, w1, w2
    out[4, 5], out[4, 6], out[4, 8] = w0, w1, w2
    out[5, 7], out[5, 8], out[5, 9] = w0, w1, w2


@_jit
def _matmul(A, B, out):
    """``out = A @ B`` (2-D)."""
    rows, inner = A.shape
    cols = B.shape[1]
    for i in range(rows):
        for j in range(cols):
            s = 0.0
            for k in range(inner):
                s += A[i, k] * B[k, j]
            out[i, j] = s


@_jit
def _matmul_tn(A, B, out):
    """``out = A.T @ B`` (2-D)."""
    inner, rows = A.shape
    cols = B.shape[1]
    for i in range(rows):
        for j in range(cols):
            s = 0.0
            for k in range(inner):
                s += A[k, i] * B[k, j]
            out[i, j] = s


@_jit
def _matvec(A, x, out):
    """``out = A @ x``."""
    rows, inner = A.shape
    for i in range(rows):
        s = 0.0
        for k in range(inner):
            s += A[i, k] * x[k]
        out[i] = s


@_jit
def _matvec_t(A, x, out):
    """``out = A.T @ x``."""
    inner, cols = A.shape
    for j in range(cols):
        s = 0.0
        for k in range(inner):
            s += A[k, j] * x[k]
        out[j] = s


@_jit
def _link_adjoints(A, q_t, Cinv_ext, Ct, m33, v3):
    """``Cinv_ext[i+1] = Ad(T_{0,i})``, ``Ct[i] = Ad(T_{0,i}^-1)^T`` of one sample (Rodrigues, eq. 2.1.8).

    ``m33`` (6, 3, 3) and ``v3`` (2, 3) are scratch space.
    """
    n = A.shape[0]
    W, W2, R, R0, R0_new, PR = m33[0], m33[1], m33[2], m33[3], m33[4], m33[5]
    p0, p = v3[0], v3[1]
    R0[:, :] = 0.0
    for k in range(3):
        R0[k, k] = 1.0
    p0[:] = 0.0
    Cinv_ext[0, :, :] = 0.0
    for k in range(6):
        Cinv_ext[0, k, k] = 1.0
    for i in range(n):
        W[:, :] = 0.0
        _hat_into(A[i, 3:], W, 0, 0, 1.0)
        _matmul(W, W, W2)
        s = math.sin(q_t[i])
        c = 1.0 - math.cos(q_t[i])
        for r in range(3):
            for k in range(3):
                R[r, k] = s * W[r, k] + c * W2[r, k]
            R[r, r] += 1.0
        for r in range(3):
            wv = 0.0
            w2v = 0.0
            for k in range(3):
                wv += W[r, k] * A[i, k]
                w2v += W2[r, k] * A[i, k]
            p[r] = q_t[i] * A[i, r] + c * wv + (q_t[i] - s) * w2v
        for r in range(3):  # p0 <- R0 p + p0, R0 <- R0 R
            for k in range(3):
                p0[r] += R0[r, k] * p[k]
        _matmul(R0, R, R0_new)
        R0[:, :] = R0_new
        for k in range(3):  # [p0] R0
            PR[0, k] = -p0[2] * R0[1, k] + p0[1] * R0[2, k]
            PR[1, k] = p0[2] * R0[0, k] - p0[0] * R0[2, k]
            PR[2, k] = -p0[1] * R0[0, k] + p0[0] * R0[1, k]
        C = Cinv_ext[i + 1]
        D = Ct[i]
        C[:, :] = 0.0
        D[:, :] = 0.0
        for r in range(3):
            for k in range(3):
                C[r, k] = R0[r, k]
                C[3 + r, 3 + k] = R0[r, k]
                C[r, 3 + k] = PR[r, k]
                D[r, k] = R0[r, k]
                D[3 + r, 3 + k] = R0[r, k]
                D[3 + r, k] = PR[r, k]


@_jit
def _twists(A, dq_t, ddq_t, a0_t, v0_t, Cinv_ext, Ahat, V_ext, dV_ext, adV_ext, tmp):
    """Screws at q, link twists and accelerations in base coordinates (cumulative sums); ``tmp`` (6,) scratch."""
    n = A.shape[0]
    V_ext[0, :] = v0_t
    dV_ext[0, :] = a0_t
    _ad_into(V_ext[0], adV_ext[0])
    for i in range(n):
        _matvec(Cinv_ext[i + 1], A[i], Ahat[i])
        for k in range(6):
            V_ext[i + 1, k] = V_ext[i, k] + Ahat[i, k] * dq_t[i]
        _ad_into(V_ext[i + 1], adV_ext[i + 1])
        _matvec(adV_ext[i + 1], Ahat[i], tmp)
        for k in range(6):
            dV_ext[i + 1, k] = dV_ext[i, k] + tmp[k] * dq_t[i] + Ahat[i, k] * ddq_t[i]


@_jit
def _wrenches(G, tip_t, Ct, V_ext, dV_ext, Gt, B_momentum, Ft, tmp66, v6):
    """``Gt = Ct G Ct^T``, ``B(Gt Vt)`` and the base-coordinate wrenches ``Ft`` (reverse cumulative sum).

    ``tmp66`` (6, 6) and ``v6`` (3, 6) are scratch space.
    """
    n = G.shape[0]
    GV, GdV, BV = v6[0], v6[1], v6[2]
    for i in range(n):
        _matmul(Ct[i], G[i], tmp66)
        for r in range(6):
            for k in range(6):
                s = 0.0
                for m in range(6):
                    s += tmp66[r, m] * Ct[i, k, m]
                Gt[i, r, k] = s
        _matvec(Gt[i], V_ext[i + 1], GV)
        _ad_wrench_into(GV, B_momentum[i])
        _matvec(Gt[i], dV_ext[i + 1], GdV)
        _matvec(B_momentum[i], V_ext[i + 1], BV)
        for k in range(6):
            Ft[i, k] = GdV[k] - BV[k]
    for i in range(n - 2, -1, -1):
        for k in range(6):
            Ft[i, k] += Ft[i + 1, k]
    _matvec(Ct[n - 1], tip_t, GV)
    for i in range(n):
        for k in range(6):
            Ft[i, k] -= GV[k]


@_jit
def _forward_terms(A, G, q_t, dq_t, ddq_t, a0_t, v0_t, tip_t, work):
    """Kinematics and wrenches of one sample into the work arrays."""
    Cinv_ext, Ct, Ahat, V_ext, dV_ext, adV_ext, Gt, B_momentum, Ft, m33, v3, v6, m66 = work
    _link_adjoints(A, q_t, Cinv_ext, Ct, m33, v3)
    _twists(A, dq_t, ddq_t, a0_t, v0_t, Cinv_ext, Ahat, V_ext, dV_ext, adV_ext, v6[0])
    _wrenches(G, tip_t, Ct, V_ext, dV_ext, Gt, B_momentum, Ft, m66, v6)


@_jit
def _work_arrays(n):
    return (
        np.empty((n + 1, 6, 6)), np.empty((n, 6, 6)), np.empty((n, 6)), np.empty((n + 1, 6)),
        np.empty((n + 1, 6)), np.empty((n + 1, 6, 6)), np.empty((n, 6, 6)), np.empty((n, 6, 6)),
        np.empty((n, 6)), np.empty((6, 3, 3)), np.empty((2, 3)), np.empty((3, 6)), np.empty((6, 6)),
    )


@_jit
def _inverse_dynamics_kernel(A, G, q, dq, ddq, a0, v0, tip, tau, base):
    samples, n = q.shape
    work = _work_arrays(n)
    Ahat, Ft = work[2], work[8]
    for t in range(samples):
        _forward_terms(A, G, q[t], dq[t], ddq[t], a0[t], v0[t], tip[t], work)
        for i in range(n):
            s = 0.0
            for k in range(6):
                s += Ahat[i, k] * Ft[i, k]
            tau[t, i] = s
        base[t, :] = Ft[0]


@_jit
def _derivatives_kernel(A, G, q, dq, ddq, a0, v0, tip, tau, jac, Y, tip_jac, base, base_jac, Y0, base_tip):
    samples, n = q.shape
    work = _work_arrays(n)
    Cinv_ext, Ct, Ahat, V_ext, dV_ext, adV_ext, Gt, B_momentum, Ft = work[:9]
    S = np.empty((n + 1, 12, 6))
    SC = np.empty((n + 1, 12, 6))
    Z_eta = np.empty((n, 12, 6))
    Z_motion = np.empty((n, 12, 3))
    KG = np.empty((n, 6, 12))
    BF = np.empty((n, 6, 6))
    BF_Ahat = np.empty((n, 6))
    tmp66 = np.empty((6, 6))
    tmp66b = np.empty((6, 6))
    lower = np.empty(12)
    Vb = np.empty(6)
    dVb = np.empty(6)
    K_v = np.empty((6, 10))
    K_dv = np.empty((6, 10))
    Yb = np.empty((6, 10))
    Yt = np.empty((6, 10))
    e6 = 6 * n
    for t in range(samples):
        _forward_terms(A, G, q[t], dq[t], ddq[t], a0[t], v0[t], tip[t], work)
        for i in range(n):
            s = 0.0
            for k in range(6):
                s += Ahat[i, k] * Ft[i, k]
            tau[t, i] = s
        base[t, :] = Ft[0]
        # S_k = [ad(Vt_k); ad(Vt_k)^2 + ad(dVt_k)], SC_k = S_k Cinv_k (k = base, links)
        for k in range(n + 1):
            _ad_into(dV_ext[k], tmp66)
            _matmul(adV_ext[k], adV_ext[k], tmp66b)
            for r in range(6):
                for c in range(6):
                    S[k, r, c] = adV_ext[k, r, c]
                    S[k, 6 + r, c] = tmp66b[r, c] + tmp66[r, c]
            _matmul(S[k], Cinv_ext[k], SC[k])
        # twist columns -[D_j; E_j]
        for j in range(n):
            for r in range(12):
                for c in range(6):
                    Z_eta[j, r, c] = SC[j + 1, r, c] - SC[j, r, c]
            for r in range(12):
                s = 0.0
                for k in range(6):
                    s += S[j, r, k] * Ahat[j, k]
                Z_motion[j, r, 0] = -s
            for r in range(6):
                Z_motion[j, r, 1] = -Ahat[j, r]
                Z_motion[j, 6 + r, 1] = 2.0 * Z_motion[j, r, 0]
                Z_motion[j, r, 2] = 0.0
                Z_motion[j, 6 + r, 2] = -Ahat[j, r]
        # KG_i = [ad(Vt)^T Gt + B(Gt Vt) + Gt ad(Vt), -Gt], reverse cumulative sum
        for i in range(n):
            adV = adV_ext[i + 1]
            _matmul_tn(adV, Gt[i], tmp66)
            _matmul(Gt[i], adV, tmp66b)
            for r in range(6):
                for c in range(6):
                    KG[i, r, c] = tmp66[r, c] + B_momentum[i, r, c] + tmp66b[r, c]
                    KG[i, r, 6 + c] = -Gt[i, r, c]
        for i in range(n - 2, -1, -1):
            for r in range(6):
                for c in range(12):
                    KG[i, r, c] += KG[i + 1, r, c]
        for i in range(n):
            _ad_wrench_into(Ft[i], BF[i])
            _matvec(BF[i], Ahat[i], BF_Ahat[i])
        # base-wrench blocks Gamma_j (public column order) straight into base_jac
        for j in range(n):
            _matmul(BF[j], Cinv_ext[j + 1], tmp66)
            _matmul(BF[j], Cinv_ext[j], tmp66b)
            for r in range(6):
                for c in range(6):
                    s = tmp66[r, c] - tmp66b[r, c]
                    for k in range(12):
                        s += KG[j, r, k] * Z_eta[j, k, c]
                    base_jac[t, r, 6 * j + c] = s
                for d in range(3):
                    s = 0.0
                    for k in range(12):
                        s += KG[j, r, k] * Z_motion[j, k, d]
                    if d == 0:
                        s -= BF_Ahat[j, r]
                    base_jac[t, r, e6 + d * n + j] = s
        # torque rows: (Ahat_i^T KG_i) Z_j for j <= i, Ahat_i^T Gamma_j for j > i
        for i in range(n):
            for k in range(12):
                s = 0.0
                for r in range(6):
                    s += Ahat[i, r] * KG[i, r, k]
                lower[k] = s
            for j in range(i + 1):
                for c in range(6):
                    s = 0.0
                    for k in range(12):
                        s += lower[k] * Z_eta[j, k, c]
                    jac[t, i, 6 * j + c] = s
                for d in range(3):
                    s = 0.0
                    for k in range(12):
                        s += lower[k] * Z_motion[j, k, d]
                    jac[t, i, e6 + d * n + j] = s
            for j in range(i + 1, n):
                for c in range(6):
                    s = 0.0
                    for r in range(6):
                        s += Ahat[i, r] * base_jac[t, r, 6 * j + c]
                    jac[t, i, 6 * j + c] = s
                for d in range(3):
                    s = 0.0
                    for r in range(6):
                        s += Ahat[i, r] * base_jac[t, r, e6 + d * n + j]
                    jac[t, i, e6 + d * n + j] = s
            for c in range(6):  # - Ft_i^T ad(Ahat_i) C_i^-1
                s = 0.0
                for r in range(6):
                    s += BF_Ahat[i, r] * Cinv_ext[i + 1, r, c]
                jac[t, i, 6 * i + c] -= s
        # regressors (eq. 2.2.26): Yt_j = Ct_j Yb_j, Yb_j = K(dV_j) - ad(V_j)^T K(V_j) in body coordinates
        for j in range(n):
            _matvec_t(Ct[j], V_ext[j + 1], Vb)
            _matvec_t(Ct[j], dV_ext[j + 1], dVb)
            _momentum_regressor_into(Vb, K_v)
            _momentum_regressor_into(dVb, K_dv)
            _ad_into(Vb, tmp66)
            _matmul_tn(tmp66, K_v, Yb)
            for r in range(6):
                for c in range(10):
                    Yb[r, c] = K_dv[r, c] - Yb[r, c]
            _matmul(Ct[j], Yb, Yt)
            for r in range(6):
                for c in range(10):
                    Y0[t, r, 10 * j + c] = Yt[r, c]
            for i in range(n):
                for c in range(10):
                    if i <= j:
                        s = 0.0
                        for r in range(6):
                            s += Ahat[i, r] * Yt[r, c]
                        Y[t, i, 10 * j + c] = s
                    else:
                        Y[t, i, 10 * j + c] = 0.0
        last = Ct[n - 1]
        for i in range(n):
            for c in range(6):
                s = 0.0
                for r in range(6):
                    s += Ahat[i, r] * last[r, c]
                tip_jac[t, i, c] = -s
        for r in range(6):
            for c in range(6):
                base_tip[t, r, c] = -last[r, c]


def chain_inverse_dynamics(screws, inertia_matrices, q, dq, ddq, base_acceleration, base_velocity, tip_wrench):
    """Joint torques (T, n) [N m] and base wrench (T, 6) [N, N m] by the compiled kernel (Algorithm 1).

    Args are the checked arrays of :func:`codesign_nlp.dynamics.chain.serial_chain_inverse_dynamics`
    with ``inertia_matrices`` (n, 6, 6) spatial inertias and the six-vectors as (T, 6).
    """
    samples, n = q.shape
    tau = np.empty((samples, n))
    base = np.empty((samples, 6))
    args = [np.ascontiguousarray(a, dtype=float) for a in
            (screws, inertia_matrices, q, dq, ddq, base_acceleration, base_velocity, tip_wrench)]
    _inverse_dynamics_kernel(*args, tau, base)
    return tau, base


def chain_derivatives(screws, inertia_matrices, q, dq, ddq, base_acceleration, base_velocity, tip_wrench):
    """All outputs of :class:`codesign_nlp.dynamics.chain.ChainDerivatives` by the compiled kernel.

    Returns:
        ``(tau, jacobian, regressor, tip_jacobian, base_wrench,
        base_wrench_jacobian, base_wrench_regressor, base_wrench_tip_jacobian)``
        with the shapes and the public column order documented there.
    """
    samples, n = q.shape
    out = (
        np.empty((samples, n)), np.empty((samples, n, 9 * n)), np.empty((samples, n, 10 * n)),
        np.empty((samples, n, 6)), np.empty((samples, 6)), np.empty((samples, 6, 9 * n)),
        np.empty((samples, 6, 10 * n)), np.empty((samples, 6, 6)),
    )
    args = [np.ascontiguousarray(a, dtype=float) for a in
            (screws, inertia_matrices, q, dq, ddq, base_acceleration, base_velocity, tip_wrench)]
    _derivatives_kernel(*args, *out)
    return out
