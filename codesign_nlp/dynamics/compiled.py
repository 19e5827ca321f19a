"""The closed-form recursive differential dynamics compiled by numba (one loop over samples).

The same equations as the default ``method="closed_form"`` of
:func:`codesign_nlp.dynamics.chain.serial_chain_derivatives` (see the module
docstring of :mod:`codesign_nlp.dynamics.chain` for the formulas: Algorithm 1
and Proposition 2.3.1 of the thesis, eqs. 2.3.30-2.3.34, solved in base-frame
coordinates; the regressor of eq. 2.2.26; the base wrench of eqs.
A.3.16-A.3.17), written sample by sample so that numba compiles the whole
batch into machine code: no Python and no NumPy temporaries in the
per-sample path. The kernel works on the spatial structure instead of 6x6
products: poses as a rotation and a translation, ``Ad(T)`` columns as
``(R x, p x R x)``, the link inertia moved to base coordinates by its ten
parameters (``h' = R h + m p``, ``I'`` by parallel axes), and every
``ad(V) X``, ``ad(V)^T F = B(F) V`` as cross products (double cross products
expanded where they have a short form). The twist columns ``-[D_j; E_j]`` of
all joints go into one (12, 9n) block in the public column order, and the
structural zeros are neither written nor multiplied: the first three columns
of ``Ad(T)`` are ``(R e_c, 0)`` (half of the rows of their eta columns are
zero), the ddq columns have no upper half, the ``-Gc`` half of the base-wrench
blocks is applied by the structure of an inertia, the rotational-inertia
columns of the regressor have no force part. Each Jacobian entry is stored
once (no zero-filling then accumulating); the contractions use independent
scalar accumulators. The forward kinematics parts are inlined into one
function (numba ``inline="always"``), and so are the body regressor's parts; the
Jacobian blocks stay calls (measured: inlining them into the sample loop made
the torque rows slower).
Floating-point reassociation and contraction are allowed (``fastmath``
without ``nnan``/``ninf``: inputs are checked finite by the callers). The
NumPy kernel stays the reference (tests compare to 1e-12).

:func:`inputs_clearly_valid` is the compiled fast path of the callers' value
checks (finite arrays, unit and perpendicular screws, physical inertias): it
passes only inputs that pass those checks by a margin, and anything else
goes to the NumPy checks, which raise the error.

Why numba (measured, ``scripts/bench_derivatives.py``, ``scripts/bench_scaling.py``):
the JIT compiles this module in about 13 s CPU once (load average 3 on 2 cores)
and loads it from its on-disk cache (``cache=True``, next to this file) in about
0.5 s afterwards;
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
    "inputs_clearly_valid",
]

AVAILABLE = numba is not None


def _jit(function=None, *, inline: str = "never"):
    """``numba.njit(cache=True)`` where numba exists, else the plain function (never called then).

    ``inline="always"`` inlines the function into its callers at numba's IR level (used for the forward
    kinematics parts, which are faster merged into one function; the Jacobian blocks are faster as calls).
    """
    if function is None:
        return lambda f: _jit(f, inline=inline)
    if numba is None:  # pragma: no cover
        return function
    return numba.njit(cache=True, inline=inline, fastmath={"reassoc", "contract", "nsz", "arcp"},
                      error_model="numpy")(function)


@_jit
def _cross(a0, a1, a2, b0, b1, b2):
    """``a x b`` of two 3-vectors given as scalars."""
    return a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0


@_jit
def _ad_apply(v0, v1, v2, w0, w1, w2, x0, x1, x2, x3, x4, x5):
    """``ad(V) X = (w x x_v + v x x_w, w x x_w)`` for V = (v, w), X = (x_v, x_w)."""
    a0, a1, a2 = _cross(w0, w1, w2, x0, x1, x2)
    b0, b1, b2 = _cross(v0, v1, v2, x3, x4, x5)
    c0, c1, c2 = _cross(w0, w1, w2, x3, x4, x5)
    return a0 + b0, a1 + b1, a2 + b2, c0, c1, c2


@_jit
def _ad_transpose_apply(v0, v1, v2, w0, w1, w2, f0, f1, f2, m0, m1, m2):
    """``ad(V)^T F = (-w x f, -v x f - w x m) = B(F) V`` for V = (v, w), F = (f, m)."""
    a0, a1, a2 = _cross(f0, f1, f2, w0, w1, w2)
    b0, b1, b2 = _cross(f0, f1, f2, v0, v1, v2)
    c0, c1, c2 = _cross(m0, m1, m2, w0, w1, w2)
    return a0, a1, a2, b0 + c0, b1 + c1, b2 + c2


@_jit(inline="always")
def _poses(A, q, t, R, p, Cinv):
    """Poses ``T_{0,i} = (R[i], p[i])`` (Rodrigues, eq. 2.1.8) and ``Cinv[i+1] = Ad(T_{0,i})`` (6x6, ``Cinv[0] = 1``)."""
    n = A.shape[0]
    Cinv[0, :, :] = 0.0
    for k in range(6):
        Cinv[0, k, k] = 1.0
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0
    p0, p1, p2 = 0.0, 0.0, 0.0
    for i in range(n):
        v0, v1, v2, w0, w1, w2 = A[i, 0], A[i, 1], A[i, 2], A[i, 3], A[i, 4], A[i, 5]
        qi = q[t, i]
        s = math.sin(qi)
        c = 1.0 - math.cos(qi)
        # exp([w] q) = 1 + s W + c W^2 (unit w), W^2 = w w^T - 1
        e00 = 1.0 + c * (w0 * w0 - 1.0)
        e11 = 1.0 + c * (w1 * w1 - 1.0)
        e22 = 1.0 + c * (w2 * w2 - 1.0)
        e01 = -s * w2 + c * w0 * w1
        e10 = s * w2 + c * w0 * w1
        e02 = s * w1 + c * w0 * w2
        e20 = -s * w1 + c * w0 * w2
        e12 = -s * w0 + c * w1 * w2
        e21 = s * w0 + c * w1 * w2
        # translation q v + c (w x v) + (q - s) w x (w x v)
        a0, a1, a2 = _cross(w0, w1, w2, v0, v1, v2)
        b0, b1, b2 = _cross(w0, w1, w2, a0, a1, a2)
        d = qi - s
        t0 = qi * v0 + c * a0 + d * b0
        t1 = qi * v1 + c * a1 + d * b1
        t2 = qi * v2 + c * a2 + d * b2
        p0, p1, p2 = (p0 + r00 * t0 + r01 * t1 + r02 * t2, p1 + r10 * t0 + r11 * t1 + r12 * t2,
                      p2 + r20 * t0 + r21 * t1 + r22 * t2)
        r00, r01, r02, r10, r11, r12, r20, r21, r22 = (
            r00 * e00 + r01 * e10 + r02 * e20, r00 * e01 + r01 * e11 + r02 * e21, r00 * e02 + r01 * e12 + r02 * e22,
            r10 * e00 + r11 * e10 + r12 * e20, r10 * e01 + r11 * e11 + r12 * e21, r10 * e02 + r11 * e12 + r12 * e22,
            r20 * e00 + r21 * e10 + r22 * e20, r20 * e01 + r21 * e11 + r22 * e21, r20 * e02 + r21 * e12 + r22 * e22,
        )
        R[i, 0, 0], R[i, 0, 1], R[i, 0, 2] = r00, r01, r02
        R[i, 1, 0], R[i, 1, 1], R[i, 1, 2] = r10, r11, r12
        R[i, 2, 0], R[i, 2, 1], R[i, 2, 2] = r20, r21, r22
        p[i, 0], p[i, 1], p[i, 2] = p0, p1, p2
        c = i + 1
        for k in range(3):  # Ad(T) = [[R, [p] R], [0, R]]
            x0, x1, x2 = R[i, 0, k], R[i, 1, k], R[i, 2, k]
            y0, y1, y2 = _cross(p0, p1, p2, x0, x1, x2)
            Cinv[c, 0, k], Cinv[c, 1, k], Cinv[c, 2, k] = x0, x1, x2
            Cinv[c, 3, k], Cinv[c, 4, k], Cinv[c, 5, k] = 0.0, 0.0, 0.0
            Cinv[c, 0, 3 + k], Cinv[c, 1, 3 + k], Cinv[c, 2, 3 + k] = y0, y1, y2
            Cinv[c, 3, 3 + k], Cinv[c, 4, 3 + k], Cinv[c, 5, 3 + k] = x0, x1, x2


@_jit(inline="always")
def _twists(A, dq, ddq, a0, v0, t, Cinv, Ah, V, dV):
    """Screws at q ``Ah[i] = Ad(T_{0,i}) A_i`` and the twists and accelerations ``V, dV`` (n+1, 6) in base coordinates
    (sample t)."""
    n = A.shape[0]
    for k in range(6):
        V[0, k] = v0[t, k]
        dV[0, k] = a0[t, k]
    for i in range(n):  # Ad(T) (v, w) = (R v + p x R w, R w)
        c = i + 1
        x0 = Cinv[c, 0, 0] * A[i, 0] + Cinv[c, 0, 1] * A[i, 1] + Cinv[c, 0, 2] * A[i, 2]
        x1 = Cinv[c, 1, 0] * A[i, 0] + Cinv[c, 1, 1] * A[i, 1] + Cinv[c, 1, 2] * A[i, 2]
        x2 = Cinv[c, 2, 0] * A[i, 0] + Cinv[c, 2, 1] * A[i, 1] + Cinv[c, 2, 2] * A[i, 2]
        y0 = Cinv[c, 0, 3] * A[i, 3] + Cinv[c, 0, 4] * A[i, 4] + Cinv[c, 0, 5] * A[i, 5]
        y1 = Cinv[c, 1, 3] * A[i, 3] + Cinv[c, 1, 4] * A[i, 4] + Cinv[c, 1, 5] * A[i, 5]
        y2 = Cinv[c, 2, 3] * A[i, 3] + Cinv[c, 2, 4] * A[i, 4] + Cinv[c, 2, 5] * A[i, 5]
        Ah[i, 0], Ah[i, 1], Ah[i, 2] = x0 + y0, x1 + y1, x2 + y2
        Ah[i, 3] = Cinv[c, 3, 3] * A[i, 3] + Cinv[c, 3, 4] * A[i, 4] + Cinv[c, 3, 5] * A[i, 5]
        Ah[i, 4] = Cinv[c, 4, 3] * A[i, 3] + Cinv[c, 4, 4] * A[i, 4] + Cinv[c, 4, 5] * A[i, 5]
        Ah[i, 5] = Cinv[c, 5, 3] * A[i, 3] + Cinv[c, 5, 4] * A[i, 4] + Cinv[c, 5, 5] * A[i, 5]
        dqi, ddqi = dq[t, i], ddq[t, i]
        for k in range(6):
            V[i + 1, k] = V[i, k] + Ah[i, k] * dqi
        x = _ad_apply(V[i + 1, 0], V[i + 1, 1], V[i + 1, 2], V[i + 1, 3], V[i + 1, 4], V[i + 1, 5],
                      Ah[i, 0], Ah[i, 1], Ah[i, 2], Ah[i, 3], Ah[i, 4], Ah[i, 5])
        for k in range(6):
            dV[i + 1, k] = dV[i, k] + x[k] * dqi + Ah[i, k] * ddqi


@_jit(inline="always")
def _inertias(phi, R, p, Gt):
    """``Gt[i] = Ad(T_{0,i}^-1)^T G_i Ad(T_{0,i}^-1)``: the link inertia in base coordinates (eq. 2.2.24).

    By its parameters: ``m`` stays, ``h' = R h + m p``, ``I' = R I R^T + (2 u.p + m p.p) 1 - (u p^T + p u^T
    + m p p^T)`` with ``u = R h`` (parallel axes, no division by the mass).
    """
    n = phi.shape[0]
    for i in range(n):
        m = phi[i, 0]
        h0, h1, h2 = phi[i, 1], phi[i, 2], phi[i, 3]
        xx, xy, yy, xz, yz, zz = phi[i, 4], phi[i, 5], phi[i, 6], phi[i, 7], phi[i, 8], phi[i, 9]
        u0 = R[i, 0, 0] * h0 + R[i, 0, 1] * h1 + R[i, 0, 2] * h2
        u1 = R[i, 1, 0] * h0 + R[i, 1, 1] * h1 + R[i, 1, 2] * h2
        u2 = R[i, 2, 0] * h0 + R[i, 2, 1] * h1 + R[i, 2, 2] * h2
        p0, p1, p2 = p[i, 0], p[i, 1], p[i, 2]
        g = Gt[i]
        for c in range(3):  # I R^T into the upper-left block (overwritten below)
            r0, r1, r2 = R[i, c, 0], R[i, c, 1], R[i, c, 2]
            g[0, c] = xx * r0 + xy * r1 + xz * r2
            g[1, c] = xy * r0 + yy * r1 + yz * r2
            g[2, c] = xz * r0 + yz * r1 + zz * r2
        for r in range(3):  # R I R^T into the lower-right block
            for c in range(3):
                g[3 + r, 3 + c] = R[i, r, 0] * g[0, c] + R[i, r, 1] * g[1, c] + R[i, r, 2] * g[2, c]
        diag = 2.0 * (u0 * p0 + u1 * p1 + u2 * p2) + m * (p0 * p0 + p1 * p1 + p2 * p2)
        uu = (u0, u1, u2)
        pp = (p0, p1, p2)
        for r in range(3):
            for c in range(3):
                g[3 + r, 3 + c] -= uu[r] * pp[c] + pp[r] * uu[c] + m * pp[r] * pp[c]
            g[3 + r, 3 + r] += diag
        k0, k1, k2 = u0 + m * p0, u1 + m * p1, u2 + m * p2  # h'
        for r in range(3):
            for c in range(3):
                g[r, c] = 0.0
            g[r, r] = m
        g[0, 3], g[0, 4], g[0, 5] = 0.0, k2, -k1  # -[h']
        g[1, 3], g[1, 4], g[1, 5] = -k2, 0.0, k0
        g[2, 3], g[2, 4], g[2, 5] = k1, -k0, 0.0
        g[3, 0], g[3, 1], g[3, 2] = 0.0, -k2, k1  # [h']
        g[4, 0], g[4, 1], g[4, 2] = k2, 0.0, -k0
        g[5, 0], g[5, 1], g[5, 2] = -k1, k0, 0.0


@_jit
def _inertia_apply(g, x, out):
    """``out = g x`` for a spatial inertia ``g = [[m 1, -[h]], [[h], I]]``: ``(m x_v - h x x_w, h x x_v + I x_w)``."""
    m = g[0, 0]
    h0, h1, h2 = g[5, 1], g[3, 2], g[4, 0]
    x0, x1, x2, x3, x4, x5 = x[0], x[1], x[2], x[3], x[4], x[5]
    a0, a1, a2 = _cross(h0, h1, h2, x3, x4, x5)
    b0, b1, b2 = _cross(h0, h1, h2, x0, x1, x2)
    out[0], out[1], out[2] = m * x0 - a0, m * x1 - a1, m * x2 - a2
    out[3] = b0 + g[3, 3] * x3 + g[3, 4] * x4 + g[3, 5] * x5
    out[4] = b1 + g[4, 3] * x3 + g[4, 4] * x4 + g[4, 5] * x5
    out[5] = b2 + g[5, 3] * x3 + g[5, 4] * x4 + g[5, 5] * x5


@_jit(inline="always")
def _wrenches(Gt, R, p, V, dV, tip, t, P, Ft):
    """Momenta ``P[i] = Gt_i Vt_i`` and base-coordinate wrenches ``Ft`` (reverse cumulative sum, minus the tip)."""
    n = Gt.shape[0]
    for i in range(n):
        _inertia_apply(Gt[i], V[i + 1], P[i])
        _inertia_apply(Gt[i], dV[i + 1], Ft[i])
        x = _ad_transpose_apply(V[i + 1, 0], V[i + 1, 1], V[i + 1, 2], V[i + 1, 3], V[i + 1, 4], V[i + 1, 5],
                                P[i, 0], P[i, 1], P[i, 2], P[i, 3], P[i, 4], P[i, 5])
        for k in range(6):
            Ft[i, k] -= x[k]
    for i in range(n - 2, -1, -1):
        for k in range(6):
            Ft[i, k] += Ft[i + 1, k]
    # Ad(T_{0,n}^-1)^T F_tip = (R f, p x R f + R m)
    e = n - 1
    tip_t = tip[t]
    f0 = R[e, 0, 0] * tip_t[0] + R[e, 0, 1] * tip_t[1] + R[e, 0, 2] * tip_t[2]
    f1 = R[e, 1, 0] * tip_t[0] + R[e, 1, 1] * tip_t[1] + R[e, 1, 2] * tip_t[2]
    f2 = R[e, 2, 0] * tip_t[0] + R[e, 2, 1] * tip_t[1] + R[e, 2, 2] * tip_t[2]
    c0, c1, c2 = _cross(p[e, 0], p[e, 1], p[e, 2], f0, f1, f2)
    m0 = c0 + R[e, 0, 0] * tip_t[3] + R[e, 0, 1] * tip_t[4] + R[e, 0, 2] * tip_t[5]
    m1 = c1 + R[e, 1, 0] * tip_t[3] + R[e, 1, 1] * tip_t[4] + R[e, 1, 2] * tip_t[5]
    m2 = c2 + R[e, 2, 0] * tip_t[3] + R[e, 2, 1] * tip_t[4] + R[e, 2, 2] * tip_t[5]
    for i in range(n):
        Ft[i, 0] -= f0
        Ft[i, 1] -= f1
        Ft[i, 2] -= f2
        Ft[i, 3] -= m0
        Ft[i, 4] -= m1
        Ft[i, 5] -= m2


@_jit
def _forward_terms(A, phi, q, dq, ddq, a0, v0, tip, t, work):
    """Kinematics, inertias and wrenches of sample t into the work arrays."""
    R, p, Cinv, Ah, V, dV, Gt, P, Ft = work
    _poses(A, q, t, R, p, Cinv)
    _twists(A, dq, ddq, a0, v0, t, Cinv, Ah, V, dV)
    _inertias(phi, R, p, Gt)
    _wrenches(Gt, R, p, V, dV, tip, t, P, Ft)


@_jit
def _work_arrays(n):
    return (
        np.empty((n, 3, 3)), np.empty((n, 3)), np.empty((n + 1, 6, 6)), np.empty((n, 6)), np.empty((n + 1, 6)),
        np.empty((n + 1, 6)), np.empty((n, 6, 6)), np.empty((n, 6)), np.empty((n, 6)),
    )


@_jit
def _inverse_dynamics_kernel(A, phi, q, dq, ddq, a0, v0, tip, tau, base):
    samples, n = q.shape
    work = _work_arrays(n)
    Ah, Ft = work[3], work[8]
    for t in range(samples):
        _forward_terms(A, phi, q, dq, ddq, a0, v0, tip, t, work)
        for i in range(n):
            s = 0.0
            for k in range(6):
                s += Ah[i, k] * Ft[i, k]
            tau[t, i] = s
        for k in range(6):
            base[t, k] = Ft[0, k]


@_jit
def _twist_columns(Cinv, Ah, V, dV, Zp):
    """The columns ``-[D_j; E_j]`` of every joint j into ``Zp`` (12, 9n) in the public column order.

    eta_j (columns 6j..6j+5): ``SC_{j+1} - SC_j`` (0-based, frame 0 the base) with ``SC_k = S_k Cinv_k``,
    ``S_k = [ad(Vt_k); ad(Vt_k)^2 + ad(dVt_k)]``, column by column (cross products); then the motion
    columns q_j, dq_j, ddq_j (columns 6n + j, 7n + j, 8n + j): ``-S_j Ahat_j``, ``-[Ahat_j; 2 ad(Vt_j)
    Ahat_j]``, ``-[0; Ahat_j]``. The first three columns of ``Cinv = Ad(T)`` are ``(R e_c, 0)``, so there
    ``ad(V) X = (w x x, 0)``, ``ad(V)^2 X = (w x (w x x), 0)``, ``ad(dV) X = (dw x x, 0)``: rows 3-5 and 9-11
    of those eta columns are zero, and rows 0-5 of the ddq columns; these zeros are not written (the readers,
    :func:`_block_times_columns` and :func:`_row_times_block`, skip them).
    """
    n = Ah.shape[0]
    e6 = 6 * n
    for k in range(n + 1):
        v0, v1, v2, w0, w1, w2 = V[k, 0], V[k, 1], V[k, 2], V[k, 3], V[k, 4], V[k, 5]
        a0, a1, a2, b0, b1, b2 = dV[k, 0], dV[k, 1], dV[k, 2], dV[k, 3], dV[k, 4], dV[k, 5]
        for c in range(3):
            x0, x1, x2 = Cinv[k, 0, c], Cinv[k, 1, c], Cinv[k, 2, c]
            y0, y1, y2 = _cross(w0, w1, w2, x0, x1, x2)
            u0, u1, u2 = _cross(w0, w1, w2, y0, y1, y2)
            z0, z1, z2 = _cross(b0, b1, b2, x0, x1, x2)
            if k > 0:
                o = 6 * (k - 1) + c
                Zp[0, o] += y0
                Zp[1, o] += y1
                Zp[2, o] += y2
                Zp[6, o] += u0 + z0
                Zp[7, o] += u1 + z1
                Zp[8, o] += u2 + z2
            if k < n:
                o = 6 * k + c
                Zp[0, o], Zp[1, o], Zp[2, o] = -y0, -y1, -y2
                Zp[6, o], Zp[7, o], Zp[8, o] = -(u0 + z0), -(u1 + z1), -(u2 + z2)
        for c in range(3, 6):
            x = _ad_apply(v0, v1, v2, w0, w1, w2, Cinv[k, 0, c], Cinv[k, 1, c], Cinv[k, 2, c],
                          Cinv[k, 3, c], Cinv[k, 4, c], Cinv[k, 5, c])
            y = _ad_apply(v0, v1, v2, w0, w1, w2, x[0], x[1], x[2], x[3], x[4], x[5])
            z = _ad_apply(a0, a1, a2, b0, b1, b2, Cinv[k, 0, c], Cinv[k, 1, c], Cinv[k, 2, c],
                          Cinv[k, 3, c], Cinv[k, 4, c], Cinv[k, 5, c])
            if k > 0:
                o = 6 * (k - 1) + c
                for r in range(6):
                    Zp[r, o] += x[r]
                    Zp[6 + r, o] += y[r] + z[r]
            if k < n:
                o = 6 * k + c
                for r in range(6):
                    Zp[r, o] = -x[r]
                    Zp[6 + r, o] = -(y[r] + z[r])
    for j in range(n):
        v0, v1, v2, w0, w1, w2 = V[j, 0], V[j, 1], V[j, 2], V[j, 3], V[j, 4], V[j, 5]
        x = _ad_apply(v0, v1, v2, w0, w1, w2, Ah[j, 0], Ah[j, 1], Ah[j, 2], Ah[j, 3], Ah[j, 4], Ah[j, 5])
        y = _ad_apply(v0, v1, v2, w0, w1, w2, x[0], x[1], x[2], x[3], x[4], x[5])
        z = _ad_apply(dV[j, 0], dV[j, 1], dV[j, 2], dV[j, 3], dV[j, 4], dV[j, 5],
                      Ah[j, 0], Ah[j, 1], Ah[j, 2], Ah[j, 3], Ah[j, 4], Ah[j, 5])
        for r in range(6):
            Zp[r, e6 + j] = -x[r]
            Zp[6 + r, e6 + j] = -(y[r] + z[r])
            Zp[r, e6 + n + j] = -Ah[j, r]
            Zp[6 + r, e6 + n + j] = -2.0 * x[r]
            Zp[6 + r, e6 + 2 * n + j] = -Ah[j, r]


@_jit
def _wrench_columns(Gt, V, P, KG):
    """``KG_i = [K_i, -Gt_i] + KG_{i+1}`` (the reverse cumulative sum over the links) with
    ``K = ad(Vt)^T Gt + B(Gt Vt) + Gt ad(Vt)``; ``Gt ad(Vt) = (ad(Vt)^T Gt)^T`` since ``Gt`` is symmetric.
    """
    n = Gt.shape[0]
    for i in range(n - 1, -1, -1):
        v0, v1, v2, w0, w1, w2 = V[i + 1, 0], V[i + 1, 1], V[i + 1, 2], V[i + 1, 3], V[i + 1, 4], V[i + 1, 5]
        for c in range(6):
            x = _ad_transpose_apply(v0, v1, v2, w0, w1, w2, Gt[i, 0, c], Gt[i, 1, c], Gt[i, 2, c], Gt[i, 3, c],
                                    Gt[i, 4, c], Gt[i, 5, c])
            for r in range(6):
                KG[i, r, c] = x[r]
        for r in range(6):
            for c in range(r + 1):
                s = KG[i, r, c] + KG[i, c, r]
                KG[i, r, c] = s
                KG[i, c, r] = s
        f0, f1, f2, m0, m1, m2 = P[i, 0], P[i, 1], P[i, 2], P[i, 3], P[i, 4], P[i, 5]
        # + B(P) = [[0, [f]], [[f], [m]]]
        KG[i, 0, 4] -= f2
        KG[i, 0, 5] += f1
        KG[i, 1, 3] += f2
        KG[i, 1, 5] -= f0
        KG[i, 2, 3] -= f1
        KG[i, 2, 4] += f0
        KG[i, 3, 1] -= f2
        KG[i, 3, 2] += f1
        KG[i, 4, 0] += f2
        KG[i, 4, 2] -= f0
        KG[i, 5, 0] -= f1
        KG[i, 5, 1] += f0
        KG[i, 3, 4] -= m2
        KG[i, 3, 5] += m1
        KG[i, 4, 3] += m2
        KG[i, 4, 5] -= m0
        KG[i, 5, 3] -= m1
        KG[i, 5, 4] += m0
        if i < n - 1:
            for r in range(6):
                for c in range(6):
                    KG[i, r, c] += KG[i + 1, r, c]
                    KG[i, r, 6 + c] = KG[i + 1, r, 6 + c] - Gt[i, r, c]
        else:
            for r in range(6):
                for c in range(6):
                    KG[i, r, 6 + c] = -Gt[i, r, c]


@_jit(inline="always")
def _body_twist(src, k, Rj, p0, p1, p2, dst):
    """``dst = Ad(T^-1) src[k] = (R^T (v - p x w), R^T w)`` for ``T = (Rj, p)``."""
    c0, c1, c2 = _cross(p0, p1, p2, src[k, 3], src[k, 4], src[k, 5])
    x0, x1, x2 = src[k, 0] - c0, src[k, 1] - c1, src[k, 2] - c2
    for r in range(3):
        dst[r] = Rj[0, r] * x0 + Rj[1, r] * x1 + Rj[2, r] * x2
        dst[3 + r] = Rj[0, r] * src[k, 3] + Rj[1, r] * src[k, 4] + Rj[2, r] * src[k, 5]


@_jit(inline="always")
def _regressor_body(V, dV, Yb):
    """``Yb = K(dV) - ad(V)^T K(V)`` (6x10): ``G(phi) dV - ad(V)^T G(phi) V = Yb phi`` (eq. 2.2.26).

    By columns (``G(phi) V = (m v - h x w, h x v + I w)``, ``ad(V)^T (f, m) = (-w x f, -v x f - w x m)``,
    ``V = (v, w)``, ``dV = (a, b)``), with the double cross products expanded: mass ``(a + w x v, 0)``;
    ``h_k``: ``(b x e_k + w_k w - |w|^2 e_k, e_k x a + v_k w - w_k v)``; the six ``I`` entries, with ``dI``
    the derivative of ``I`` by the entry: ``(0, dI b + w x (dI w))``.
    """
    v0, v1, v2, w0, w1, w2 = V[0], V[1], V[2], V[3], V[4], V[5]
    a0, a1, a2, b0, b1, b2 = dV[0], dV[1], dV[2], dV[3], dV[4], dV[5]
    c0, c1, c2 = _cross(w0, w1, w2, v0, v1, v2)
    Yb[0, 0], Yb[1, 0], Yb[2, 0] = a0 + c0, a1 + c1, a2 + c2
    Yb[3, 0], Yb[4, 0], Yb[5, 0] = 0.0, 0.0, 0.0
    ww = w0 * w0 + w1 * w1 + w2 * w2
    # h_x, h_y, h_z
    Yb[0, 1], Yb[1, 1], Yb[2, 1] = w0 * w0 - ww, b2 + w0 * w1, w0 * w2 - b1
    Yb[3, 1], Yb[4, 1], Yb[5, 1] = 0.0, v0 * w1 - w0 * v1 - a2, a1 + v0 * w2 - w0 * v2
    Yb[0, 2], Yb[1, 2], Yb[2, 2] = w1 * w0 - b2, w1 * w1 - ww, b0 + w1 * w2
    Yb[3, 2], Yb[4, 2], Yb[5, 2] = a2 + v1 * w0 - w1 * v0, 0.0, v1 * w2 - w1 * v2 - a0
    Yb[0, 3], Yb[1, 3], Yb[2, 3] = b1 + w2 * w0, w2 * w1 - b0, w2 * w2 - ww
    Yb[3, 3], Yb[4, 3], Yb[5, 3] = v2 * w0 - w2 * v0 - a1, a0 + v2 * w1 - w2 * v1, 0.0
    # I_xx, I_xy, I_yy, I_xz, I_yz, I_zz
    Yb[3, 4], Yb[4, 4], Yb[5, 4] = b0, w0 * w2, -w0 * w1
    Yb[3, 5], Yb[4, 5], Yb[5, 5] = b1 - w0 * w2, b0 + w1 * w2, w0 * w0 - w1 * w1
    Yb[3, 6], Yb[4, 6], Yb[5, 6] = -w1 * w2, b1, w0 * w1
    Yb[3, 7], Yb[4, 7], Yb[5, 7] = b2 + w0 * w1, w2 * w2 - w0 * w0, b0 - w1 * w2
    Yb[3, 8], Yb[4, 8], Yb[5, 8] = w1 * w1 - w2 * w2, b2 - w0 * w1, b1 + w0 * w2
    Yb[3, 9], Yb[4, 9], Yb[5, 9] = w1 * w2, -w0 * w2, b2
    for c in range(4, 10):
        Yb[0, c], Yb[1, c], Yb[2, c] = 0.0, 0.0, 0.0


@_jit
def _block_times_columns(KG, j, Zp, n, out):
    """``out[:, joint j's 9 columns] = KG[j] @ Zp[:, those columns]`` (eta_j, q_j, dq_j, ddq_j of the public order).

    ``KG_j = [Kc_j, -Gc_j]``: the ``Kc_j`` half row by row with scalar accumulators over the non-zero rows 0-5
    of ``Zp`` (rows 0-2 in the first three eta columns, none in the ddq column); the ``-Gc_j`` half column by
    column by the structure of an inertia, ``Gc (z_v, z_w) = (M z_v - H x z_w, H x z_v + I z_w)``
    (``z_w = 0`` in the first three eta columns).
    """
    e6 = 6 * n
    c0 = 6 * j
    cq, cd, ca = e6 + j, e6 + n + j, e6 + 2 * n + j
    for r in range(6):
        s0 = s1 = s2 = s3 = s4 = s5 = s6 = s7 = 0.0
        for k in range(3):
            a = KG[j, r, k]
            s0 += a * Zp[k, c0]
            s1 += a * Zp[k, c0 + 1]
            s2 += a * Zp[k, c0 + 2]
        for k in range(6):
            a = KG[j, r, k]
            s3 += a * Zp[k, c0 + 3]
            s4 += a * Zp[k, c0 + 4]
            s5 += a * Zp[k, c0 + 5]
            s6 += a * Zp[k, cq]
            s7 += a * Zp[k, cd]
        o = out[r]
        o[c0], o[c0 + 1], o[c0 + 2], o[c0 + 3], o[c0 + 4], o[c0 + 5] = s0, s1, s2, s3, s4, s5
        o[cq], o[cd], o[ca] = s6, s7, 0.0
    # -Gc = [[-M 1, [H]], [-[H], -I]]
    mM = KG[j, 0, 6]
    h0, h1, h2 = -KG[j, 1, 11], KG[j, 0, 11], -KG[j, 0, 10]
    for c in range(3):
        col = c0 + c
        z0, z1, z2 = Zp[6, col], Zp[7, col], Zp[8, col]
        x0, x1, x2 = _cross(h0, h1, h2, z0, z1, z2)
        out[0, col] += mM * z0
        out[1, col] += mM * z1
        out[2, col] += mM * z2
        out[3, col] -= x0
        out[4, col] -= x1
        out[5, col] -= x2
    for m in range(6):  # eta columns 3-5, q, dq, ddq
        if m < 3:
            col = c0 + 3 + m
        elif m == 3:
            col = cq
        elif m == 4:
            col = cd
        else:
            col = ca
        z0, z1, z2, z3, z4, z5 = Zp[6, col], Zp[7, col], Zp[8, col], Zp[9, col], Zp[10, col], Zp[11, col]
        x0, x1, x2 = _cross(h0, h1, h2, z3, z4, z5)
        y0, y1, y2 = _cross(h0, h1, h2, z0, z1, z2)
        out[0, col] += mM * z0 + x0
        out[1, col] += mM * z1 + x1
        out[2, col] += mM * z2 + x2
        out[3, col] += KG[j, 3, 9] * z3 + KG[j, 3, 10] * z4 + KG[j, 3, 11] * z5 - y0
        out[4, col] += KG[j, 4, 9] * z3 + KG[j, 4, 10] * z4 + KG[j, 4, 11] * z5 - y1
        out[5, col] += KG[j, 5, 9] * z3 + KG[j, 5, 10] * z4 + KG[j, 5, 11] * z5 - y2


@_jit
def _row_times_block(c, Zp, j, n, out):
    """``out[joint j's 9 columns] = c[:12] @ Zp[:, those columns]`` (the zero rows of ``Zp`` skipped as in
    :func:`_block_times_columns`)."""
    e6 = 6 * n
    c0 = 6 * j
    cq, cd, ca = e6 + j, e6 + n + j, e6 + 2 * n + j
    s0 = s1 = s2 = s3 = s4 = s5 = s6 = s7 = s8 = 0.0
    for k in range(3):
        a = c[k]
        b = c[6 + k]
        s0 += a * Zp[k, c0] + b * Zp[6 + k, c0]
        s1 += a * Zp[k, c0 + 1] + b * Zp[6 + k, c0 + 1]
        s2 += a * Zp[k, c0 + 2] + b * Zp[6 + k, c0 + 2]
    for k in range(6):
        a = c[k]
        b = c[6 + k]
        s3 += a * Zp[k, c0 + 3] + b * Zp[6 + k, c0 + 3]
        s4 += a * Zp[k, c0 + 4] + b * Zp[6 + k, c0 + 4]
        s5 += a * Zp[k, c0 + 5] + b * Zp[6 + k, c0 + 5]
        s6 += a * Zp[k, cq] + b * Zp[6 + k, cq]
        s7 += a * Zp[k, cd] + b * Zp[6 + k, cd]
        s8 += b * Zp[6 + k, ca]
    out[c0], out[c0 + 1], out[c0 + 2], out[c0 + 3], out[c0 + 4], out[c0 + 5] = s0, s1, s2, s3, s4, s5
    out[cq], out[cd], out[ca] = s6, s7, s8


@_jit
def _row_times_matrix(x, i, M, m, out):
    """``out[:12] = x[i, :6] @ M[m, :6, :12]`` with twelve independent accumulators."""
    s0 = s1 = s2 = s3 = s4 = s5 = s6 = s7 = s8 = s9 = s10 = s11 = 0.0
    for r in range(6):
        a = x[i, r]
        s0 += a * M[m, r, 0]
        s1 += a * M[m, r, 1]
        s2 += a * M[m, r, 2]
        s3 += a * M[m, r, 3]
        s4 += a * M[m, r, 4]
        s5 += a * M[m, r, 5]
        s6 += a * M[m, r, 6]
        s7 += a * M[m, r, 7]
        s8 += a * M[m, r, 8]
        s9 += a * M[m, r, 9]
        s10 += a * M[m, r, 10]
        s11 += a * M[m, r, 11]
    out[0], out[1], out[2], out[3], out[4], out[5] = s0, s1, s2, s3, s4, s5
    out[6], out[7], out[8], out[9], out[10], out[11] = s6, s7, s8, s9, s10, s11


@_jit
def _dot6_columns(out, c, M, lo, hi):
    """``out[col] = c[:6] . M[:6, col]`` for ``lo <= col < hi`` (one store a column)."""
    c0, c1, c2, c3, c4, c5 = c[0], c[1], c[2], c[3], c[4], c[5]
    for col in range(lo, hi):
        out[col] = (c0 * M[0, col] + c1 * M[1, col] + c2 * M[2, col] + c3 * M[3, col] + c4 * M[4, col]
                    + c5 * M[5, col])


@_jit
def _derivatives_kernel(A, phi, q, dq, ddq, a0, v0, tip, tau, jac, Y, tip_jac, base, base_jac, Y0, base_tip):
    samples, n = q.shape
    work = _work_arrays(n)
    R, p, Cinv, Ah, V, dV, Gt, P, Ft = work
    Zp = np.empty((12, 9 * n))
    KG = np.empty((n, 6, 12))
    BF_Ah = np.empty((n, 6))
    lower_row = np.empty(12)
    Yb = np.empty((6, 10))
    vb = np.empty(6)
    ab = np.empty(6)
    tip_ct = np.empty((6, 6))
    e6 = 6 * n
    for t in range(samples):
        _forward_terms(A, phi, q, dq, ddq, a0, v0, tip, t, work)
        for i in range(n):
            s = 0.0
            for k in range(6):
                s += Ah[i, k] * Ft[i, k]
            tau[t, i] = s
        for k in range(6):
            base[t, k] = Ft[0, k]
        _twist_columns(Cinv, Ah, V, dV, Zp)
        _wrench_columns(Gt, V, P, KG)
        for i in range(n):  # B(Ft_i) Ahat_i = ad(Ahat_i)^T Ft_i
            x = _ad_transpose_apply(Ah[i, 0], Ah[i, 1], Ah[i, 2], Ah[i, 3], Ah[i, 4], Ah[i, 5],
                                    Ft[i, 0], Ft[i, 1], Ft[i, 2], Ft[i, 3], Ft[i, 4], Ft[i, 5])
            for k in range(6):
                BF_Ah[i, k] = x[k]
        # base-wrench blocks Gamma_j = KG_j Z_j + Dw_j (public column order) straight into base_jac
        bj = base_jac[t]
        for j in range(n):
            _block_times_columns(KG, j, Zp, n, bj)
            f0, f1, f2, m0, m1, m2 = Ft[j, 0], Ft[j, 1], Ft[j, 2], Ft[j, 3], Ft[j, 4], Ft[j, 5]
            for c in range(3):  # Dw_j: B(Ft_j) (C_j^-1 - C_{j-1}^-1); columns (x, 0) here: B(F) (x, 0) = (0, f x x)
                d = _cross(f0, f1, f2, Cinv[j + 1, 0, c] - Cinv[j, 0, c], Cinv[j + 1, 1, c] - Cinv[j, 1, c],
                           Cinv[j + 1, 2, c] - Cinv[j, 2, c])
                bj[3, 6 * j + c] += d[0]
                bj[4, 6 * j + c] += d[1]
                bj[5, 6 * j + c] += d[2]
            for c in range(3, 6):
                d = _ad_transpose_apply(
                    Cinv[j + 1, 0, c] - Cinv[j, 0, c], Cinv[j + 1, 1, c] - Cinv[j, 1, c],
                    Cinv[j + 1, 2, c] - Cinv[j, 2, c], Cinv[j + 1, 3, c] - Cinv[j, 3, c],
                    Cinv[j + 1, 4, c] - Cinv[j, 4, c], Cinv[j + 1, 5, c] - Cinv[j, 5, c],
                    f0, f1, f2, m0, m1, m2)
                for r in range(6):
                    bj[r, 6 * j + c] += d[r]
            for r in range(6):
                bj[r, e6 + j] -= BF_Ah[j, r]
        # torque rows: (Ahat_i^T KG_i) Z_j for j <= i, Ahat_i^T Gamma_j for j > i
        jt = jac[t]
        for i in range(n):
            _row_times_matrix(Ah, i, KG, i, lower_row)
            row = jt[i]
            a = Ah[i]
            for j in range(i + 1):
                _row_times_block(lower_row, Zp, j, n, row)
            _dot6_columns(row, a, bj, 6 * (i + 1), e6)
            for d in range(3):
                lo = e6 + d * n
                _dot6_columns(row, a, bj, lo + i + 1, lo + n)
            # - Ft_i^T ad(Ahat_i) C_i^-1 = -(B(Ft_i) Ahat_i)^T Ad(T_{0,i}) = -(R^T x_f, R^T (x_m - p x x_f))^T
            x0, x1, x2 = BF_Ah[i, 0], BF_Ah[i, 1], BF_Ah[i, 2]
            c0, c1, c2 = _cross(p[i, 0], p[i, 1], p[i, 2], x0, x1, x2)
            y0, y1, y2 = BF_Ah[i, 3] - c0, BF_Ah[i, 4] - c1, BF_Ah[i, 5] - c2
            for c in range(3):
                row[6 * i + c] -= R[i, 0, c] * x0 + R[i, 1, c] * x1 + R[i, 2, c] * x2
                row[6 * i + 3 + c] -= R[i, 0, c] * y0 + R[i, 1, c] * y1 + R[i, 2, c] * y2
        # regressors (eq. 2.2.26): Yt_j = Ct_j Yb_j, Yb_j = K(dV_j) - ad(V_j)^T K(V_j) in body coordinates
        y0 = Y0[t]
        for j in range(n):
            Rj = R[j]
            p0, p1, p2 = p[j, 0], p[j, 1], p[j, 2]
            _body_twist(V, j + 1, Rj, p0, p1, p2, vb)
            _body_twist(dV, j + 1, Rj, p0, p1, p2, ab)
            _regressor_body(vb, ab, Yb)
            for c in range(4):  # Ct (f, m) = (R f, p x R f + R m); m = 0 in column 0
                f0 = Rj[0, 0] * Yb[0, c] + Rj[0, 1] * Yb[1, c] + Rj[0, 2] * Yb[2, c]
                f1 = Rj[1, 0] * Yb[0, c] + Rj[1, 1] * Yb[1, c] + Rj[1, 2] * Yb[2, c]
                f2 = Rj[2, 0] * Yb[0, c] + Rj[2, 1] * Yb[1, c] + Rj[2, 2] * Yb[2, c]
                c0, c1, c2 = _cross(p0, p1, p2, f0, f1, f2)
                col = 10 * j + c
                y0[0, col], y0[1, col], y0[2, col] = f0, f1, f2
                if c == 0:
                    y0[3, col], y0[4, col], y0[5, col] = c0, c1, c2
                else:
                    y0[3, col] = c0 + Rj[0, 0] * Yb[3, c] + Rj[0, 1] * Yb[4, c] + Rj[0, 2] * Yb[5, c]
                    y0[4, col] = c1 + Rj[1, 0] * Yb[3, c] + Rj[1, 1] * Yb[4, c] + Rj[1, 2] * Yb[5, c]
                    y0[5, col] = c2 + Rj[2, 0] * Yb[3, c] + Rj[2, 1] * Yb[4, c] + Rj[2, 2] * Yb[5, c]
            for c in range(4, 10):  # f = 0 in the rotational-inertia columns
                col = 10 * j + c
                y0[0, col], y0[1, col], y0[2, col] = 0.0, 0.0, 0.0
                y0[3, col] = Rj[0, 0] * Yb[3, c] + Rj[0, 1] * Yb[4, c] + Rj[0, 2] * Yb[5, c]
                y0[4, col] = Rj[1, 0] * Yb[3, c] + Rj[1, 1] * Yb[4, c] + Rj[1, 2] * Yb[5, c]
                y0[5, col] = Rj[2, 0] * Yb[3, c] + Rj[2, 1] * Yb[4, c] + Rj[2, 2] * Yb[5, c]
        for i in range(n):  # Y_i = Ahat_i^T Yt_j for j >= i, zero below
            y = Y[t, i]
            for col in range(10 * i):
                y[col] = 0.0
            x0, x1, x2, x3, x4, x5 = Ah[i, 0], Ah[i, 1], Ah[i, 2], Ah[i, 3], Ah[i, 4], Ah[i, 5]
            for j in range(i, n):
                for col in range(10 * j, 10 * j + 4):
                    y[col] = (x0 * y0[0, col] + x1 * y0[1, col] + x2 * y0[2, col] + x3 * y0[3, col]
                              + x4 * y0[4, col] + x5 * y0[5, col])
                for col in range(10 * j + 4, 10 * j + 10):
                    y[col] = x3 * y0[3, col] + x4 * y0[4, col] + x5 * y0[5, col]
        e = n - 1
        Ct = tip_ct
        for r in range(3):  # Ct_n = Ad(T_{0,n}^-1)^T = [[R, 0], [[p] R, R]]
            for c in range(3):
                Ct[r, c] = R[e, r, c]
                Ct[3 + r, 3 + c] = R[e, r, c]
                Ct[r, 3 + c] = 0.0
        for c in range(3):
            x = _cross(p[e, 0], p[e, 1], p[e, 2], R[e, 0, c], R[e, 1, c], R[e, 2, c])
            Ct[3, c], Ct[4, c], Ct[5, c] = x[0], x[1], x[2]
        for i in range(n):
            for c in range(6):
                s = 0.0
                for r in range(6):
                    s += Ah[i, r] * Ct[r, c]
                tip_jac[t, i, c] = -s
        for r in range(6):
            for c in range(6):
                base_tip[t, r, c] = -Ct[r, c]


@_jit
def _all_finite(x):
    """True when every entry of the 2-D array ``x`` is finite."""
    for i in range(x.shape[0]):
        for j in range(x.shape[1]):
            if not math.isfinite(x[i, j]):
                return False
    return True


@_jit
def _clearly_physical(phi):
    """True when one body's parameters pass :func:`codesign_nlp.dynamics.chain._check_physical` by a margin.

    Mass > 0, or mass 0 with a zero first moment; the rotational inertia about the centre of mass plus half
    the tolerance ``1e-9 max(1, max|I|)`` is positive definite (pivots of its LDL^T factorization), which
    implies the smallest eigenvalue is above minus the tolerance.
    """
    m = phi[0]
    h0, h1, h2 = phi[1], phi[2], phi[3]
    xx, xy, yy, xz, yz, zz = phi[4], phi[5], phi[6], phi[7], phi[8], phi[9]
    if m < 0.0:
        return False
    if m == 0.0:
        if h0 != 0.0 or h1 != 0.0 or h2 != 0.0:
            return False
    else:  # I_c = I_o - m (c.c 1 - c c^T), c = h / m
        c0, c1, c2 = h0 / m, h1 / m, h2 / m
        cc = c0 * c0 + c1 * c1 + c2 * c2
        xx, yy, zz = xx - m * (cc - c0 * c0), yy - m * (cc - c1 * c1), zz - m * (cc - c2 * c2)
        xy, xz, yz = xy + m * c0 * c1, xz + m * c0 * c2, yz + m * c1 * c2
    scale = 1.0
    for k in range(4, 10):
        scale = max(scale, abs(phi[k]))
    shift = 0.5e-9 * scale
    d0 = xx + shift
    if not d0 > 0.0:
        return False
    l10, l20 = xy / d0, xz / d0
    d1 = yy + shift - l10 * xy
    if not d1 > 0.0:
        return False
    l21 = (yz - l20 * xy) / d1
    d2 = zz + shift - l20 * xz - l21 * l21 * d1
    return d2 > 0.0


@_jit
def inputs_clearly_valid(screws, inertias, q, dq, ddq, a0, v0, tip, tolerance):
    """True when the chain inputs pass the value checks of :mod:`codesign_nlp.dynamics.chain` by a margin.

    Every array finite; every screw axis of norm within ``tolerance / 2`` of 1 and ``|v . w| <= tolerance / 2
    max(1, |v|)``; every body :func:`_clearly_physical`. False means "not shown valid": the caller runs its
    NumPy checks, which raise the error (or accept an input within the margin). Shapes are the caller's.
    """
    if not (_all_finite(q) and _all_finite(dq) and _all_finite(ddq) and _all_finite(a0) and _all_finite(v0)
            and _all_finite(tip) and _all_finite(screws) and _all_finite(inertias)):
        return False
    margin = 0.5 * tolerance
    for i in range(screws.shape[0]):
        v0_, v1_, v2_, w0, w1, w2 = screws[i, 0], screws[i, 1], screws[i, 2], screws[i, 3], screws[i, 4], screws[i, 5]
        if abs(math.sqrt(w0 * w0 + w1 * w1 + w2 * w2) - 1.0) > margin:
            return False
        along = abs(v0_ * w0 + v1_ * w1 + v2_ * w2)
        if along > margin * max(1.0, math.sqrt(v0_ * v0_ + v1_ * v1_ + v2_ * v2_)):
            return False
        if not _clearly_physical(inertias[i]):
            return False
    return True


def chain_inverse_dynamics(screws, inertias, q, dq, ddq, base_acceleration, base_velocity, tip_wrench):
    """Joint torques (T, n) [N m] and base wrench (T, 6) [N, N m] by the compiled kernel (Algorithm 1).

    Args are the checked arrays of :func:`codesign_nlp.dynamics.chain.serial_chain_inverse_dynamics`:
    ``inertias`` (n, 10) dynamic parameters, the six-vectors as (T, 6).
    """
    samples, n = q.shape
    tau = np.empty((samples, n))
    base = np.empty((samples, 6))
    args = [np.ascontiguousarray(a, dtype=float) for a in
            (screws, inertias, q, dq, ddq, base_acceleration, base_velocity, tip_wrench)]
    _inverse_dynamics_kernel(*args, tau, base)
    return tau, base


def chain_derivatives(screws, inertias, q, dq, ddq, base_acceleration, base_velocity, tip_wrench):
    """All outputs of :class:`codesign_nlp.dynamics.chain.ChainDerivatives` by the compiled kernel.

    Args are the checked arrays of :func:`codesign_nlp.dynamics.chain.serial_chain_derivatives`:
    ``inertias`` (n, 10) dynamic parameters, the six-vectors as (T, 6).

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
            (screws, inertias, q, dq, ddq, base_acceleration, base_velocity, tip_wrench)]
    _derivatives_kernel(*args, *out)
    return out
