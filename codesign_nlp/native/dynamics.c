/* The closed-form recursive differential dynamics, four samples at a time (C99 with GCC vector extensions).
 *
 * The equations of codesign_nlp/dynamics/chain.py's closed form (Algorithm 1
 * and Proposition 2.3.1 of the thesis, eqs. 2.3.30-2.3.34, in base-frame
 * coordinates; the regressor of eq. 2.2.26; the base wrench of eqs.
 * A.3.16-A.3.17), written on the spatial structure: poses as a rotation and
 * a translation, Ad(T) columns as (R x, p x R x), the link inertia moved to
 * base coordinates by its ten parameters, every ad(V) X and ad(V)^T F as
 * cross products. The structural zeros of the twist columns are neither
 * written nor read. See codesign_nlp/dynamics/compiled.py for the Python
 * entry points, the array layouts and the column order.
 *
 * Every per-sample quantity is a `real`: LANES samples side by side in one
 * SIMD vector (GCC's vector extensions; the arithmetic is lane by lane, so
 * each lane computes exactly the scalar recursion of its sample). The chain's
 * screws and inertial parameters are the same for all samples and stay
 * scalars. Inputs are gathered LANES samples at a time (the last block
 * repeats its last sample in the unused lanes) and outputs scattered back,
 * the unused lanes dropped.
 *
 * Conventions: twists and wrenches (linear, angular), Pinocchio's; every
 * array C-contiguous float64; n joints, T samples. Pointer arguments are
 * `restrict`: an output never shares memory with another argument (inputs
 * may share theirs: they are only read). Compiled with reassociation and
 * contraction allowed (no finite-math assumption: the callers check the
 * inputs finite); the NumPy kernel stays the reference.
 */
#include <math.h>
#include <stddef.h>
#include <stdlib.h>
#include <string.h>

#define LANES 4
typedef double real __attribute__((vector_size(LANES * sizeof(double)), aligned(sizeof(double))));

static inline real splat(double x)
{
    return (real){x, x, x, x};
}

#define ZERO splat(0.0)

/* The LANES samples from `first` of a per-sample array: x + lane * stride (the last valid sample repeated). */
static inline real gather(const double *restrict x, size_t stride, int valid)
{
    real r;
    for (int l = 0; l < LANES; ++l)
        r[l] = x[(size_t)(l < valid ? l : valid - 1) * stride];
    return r;
}

/* out + lane * stride = v[lane] for the valid lanes. */
static inline void scatter(double *restrict out, size_t stride, int valid, real v)
{
    for (int l = 0; l < valid; ++l)
        out[(size_t)l * stride] = v[l];
}

#define CROSS(a0, a1, a2, b0, b1, b2, c0, c1, c2) \
    do { __typeof__((a1) * (b2)) _x0 = (a1) * (b2) - (a2) * (b1), _x1 = (a2) * (b0) - (a0) * (b2), \
         _x2 = (a0) * (b1) - (a1) * (b0); (c0) = _x0; (c1) = _x1; (c2) = _x2; } while (0)

/* ad(V) X = (w x x_v + v x x_w, w x x_w) for V = (v, w), X = (x_v, x_w). */
static inline void ad_apply(const real *restrict V, const real *restrict X, real *restrict out)
{
    real a0, a1, a2, b0, b1, b2, c0, c1, c2;
    CROSS(V[3], V[4], V[5], X[0], X[1], X[2], a0, a1, a2);
    CROSS(V[0], V[1], V[2], X[3], X[4], X[5], b0, b1, b2);
    CROSS(V[3], V[4], V[5], X[3], X[4], X[5], c0, c1, c2);
    out[0] = a0 + b0; out[1] = a1 + b1; out[2] = a2 + b2;
    out[3] = c0; out[4] = c1; out[5] = c2;
}

/* ad(V)^T F = (-w x f, -v x f - w x m) = B(F) V for V = (v, w), F = (f, m). */
static inline void ad_transpose_apply(const real *restrict V, const real *restrict F, real *restrict out)
{
    real a0, a1, a2, b0, b1, b2, c0, c1, c2;
    CROSS(F[0], F[1], F[2], V[3], V[4], V[5], a0, a1, a2);
    CROSS(F[0], F[1], F[2], V[0], V[1], V[2], b0, b1, b2);
    CROSS(F[3], F[4], F[5], V[3], V[4], V[5], c0, c1, c2);
    out[0] = a0; out[1] = a1; out[2] = a2;
    out[3] = b0 + c0; out[4] = b1 + c1; out[5] = b2 + c2;
}

typedef struct {
    int n;
    real *R;     /* (n, 3, 3) rotations of T_{0,i} */
    real *p;     /* (n, 3) translations */
    real *Cinv;  /* (n + 1, 6, 6) Ad(T_{0,i-1}), Cinv[0] = 1 */
    real *Ah;    /* (n, 6) screws at q in base coordinates */
    real *V;     /* (n + 1, 6) twists */
    real *dV;    /* (n + 1, 6) accelerations */
    real *Gt;    /* (n, 6, 6) inertias in base coordinates */
    real *P;     /* (n, 6) momenta */
    real *Ft;    /* (n, 6) wrenches */
    real *q, *dq, *ddq;      /* (n,) the motion of the LANES samples */
    real *a0, *v0, *tip;     /* (6,) their base acceleration, base velocity and tip wrench */
    real *block; /* the allocation */
} Work;

static int work_alloc(Work *w, int n, size_t extra, real **extra_out)
{
    size_t size = (size_t)n * 9 + (size_t)n * 3 + (size_t)(n + 1) * 36 + (size_t)n * 6 + 2 * (size_t)(n + 1) * 6
                  + (size_t)n * 36 + 2 * (size_t)n * 6 + 3 * (size_t)n + 18 + extra;
    real *b = (real *)malloc((size ? size : 1) * sizeof(real));
    if (!b)
        return -1;
    w->n = n;
    w->block = b;
    w->R = b; b += (size_t)n * 9;
    w->p = b; b += (size_t)n * 3;
    w->Cinv = b; b += (size_t)(n + 1) * 36;
    w->Ah = b; b += (size_t)n * 6;
    w->V = b; b += (size_t)(n + 1) * 6;
    w->dV = b; b += (size_t)(n + 1) * 6;
    w->Gt = b; b += (size_t)n * 36;
    w->P = b; b += (size_t)n * 6;
    w->Ft = b; b += (size_t)n * 6;
    w->q = b; b += n;
    w->dq = b; b += n;
    w->ddq = b; b += n;
    w->a0 = b; b += 6;
    w->v0 = b; b += 6;
    w->tip = b; b += 6;
    if (extra_out)
        *extra_out = b;
    return 0;
}

/* The motion of samples t .. t + valid - 1 into the work arrays. */
static inline void gather_motion(const double *restrict q, const double *restrict dq, const double *restrict ddq,
                                 const double *restrict a0, const double *restrict v0, const double *restrict tip,
                                 size_t t, int valid, Work *w)
{
    const int n = w->n;
    for (int i = 0; i < n; ++i) {
        w->q[i] = gather(q + t * n + i, n, valid);
        w->dq[i] = gather(dq + t * n + i, n, valid);
        w->ddq[i] = gather(ddq + t * n + i, n, valid);
    }
    for (int k = 0; k < 6; ++k) {
        w->a0[k] = gather(a0 + 6 * t + k, 6, valid);
        w->v0[k] = gather(v0 + 6 * t + k, 6, valid);
        w->tip[k] = gather(tip + 6 * t + k, 6, valid);
    }
}

/* Poses T_{0,i} = (R[i], p[i]) (Rodrigues, eq. 2.1.8) and Cinv[i+1] = Ad(T_{0,i}). */
static inline void poses(const double *restrict A, Work *w)
{
    const int n = w->n;
    real *Cinv = w->Cinv;
    for (int k = 0; k < 36; ++k)
        Cinv[k] = ZERO;
    for (int k = 0; k < 6; ++k)
        Cinv[k * 6 + k] = splat(1.0);
    real r00 = splat(1.0), r01 = ZERO, r02 = ZERO, r10 = ZERO, r11 = splat(1.0), r12 = ZERO;
    real r20 = ZERO, r21 = ZERO, r22 = splat(1.0);
    real p0 = ZERO, p1 = ZERO, p2 = ZERO;
    for (int i = 0; i < n; ++i) {
        const double *a = A + 6 * i;
        const double v0 = a[0], v1 = a[1], v2 = a[2], w0 = a[3], w1 = a[4], w2 = a[5];
        const real qi = w->q[i];
        real s, c;
        for (int l = 0; l < LANES; ++l) {
            s[l] = sin(qi[l]);
            c[l] = 1.0 - cos(qi[l]);
        }
        /* exp([w] q) = 1 + s W + c W^2 (unit w), W^2 = w w^T - 1 */
        const real e00 = 1.0 + c * (w0 * w0 - 1.0), e11 = 1.0 + c * (w1 * w1 - 1.0), e22 = 1.0 + c * (w2 * w2 - 1.0);
        const real e01 = -s * w2 + c * (w0 * w1), e10 = s * w2 + c * (w0 * w1);
        const real e02 = s * w1 + c * (w0 * w2), e20 = -s * w1 + c * (w0 * w2);
        const real e12 = -s * w0 + c * (w1 * w2), e21 = s * w0 + c * (w1 * w2);
        /* translation q v + c (w x v) + (q - s) w x (w x v) */
        double a0, a1, a2, b0, b1, b2;
        CROSS(w0, w1, w2, v0, v1, v2, a0, a1, a2);
        CROSS(w0, w1, w2, a0, a1, a2, b0, b1, b2);
        const real d = qi - s;
        const real t0 = qi * v0 + c * a0 + d * b0, t1 = qi * v1 + c * a1 + d * b1, t2 = qi * v2 + c * a2 + d * b2;
        const real np0 = p0 + r00 * t0 + r01 * t1 + r02 * t2;
        const real np1 = p1 + r10 * t0 + r11 * t1 + r12 * t2;
        const real np2 = p2 + r20 * t0 + r21 * t1 + r22 * t2;
        p0 = np0; p1 = np1; p2 = np2;
        const real n00 = r00 * e00 + r01 * e10 + r02 * e20, n01 = r00 * e01 + r01 * e11 + r02 * e21,
                   n02 = r00 * e02 + r01 * e12 + r02 * e22;
        const real n10 = r10 * e00 + r11 * e10 + r12 * e20, n11 = r10 * e01 + r11 * e11 + r12 * e21,
                   n12 = r10 * e02 + r11 * e12 + r12 * e22;
        const real n20 = r20 * e00 + r21 * e10 + r22 * e20, n21 = r20 * e01 + r21 * e11 + r22 * e21,
                   n22 = r20 * e02 + r21 * e12 + r22 * e22;
        r00 = n00; r01 = n01; r02 = n02; r10 = n10; r11 = n11; r12 = n12; r20 = n20; r21 = n21; r22 = n22;
        real *R = w->R + 9 * i;
        R[0] = r00; R[1] = r01; R[2] = r02; R[3] = r10; R[4] = r11; R[5] = r12; R[6] = r20; R[7] = r21; R[8] = r22;
        real *pp = w->p + 3 * i;
        pp[0] = p0; pp[1] = p1; pp[2] = p2;
        real *C = Cinv + 36 * (i + 1);
        for (int k = 0; k < 3; ++k) { /* Ad(T) = [[R, [p] R], [0, R]] */
            const real x0 = R[k], x1 = R[3 + k], x2 = R[6 + k];
            real y0, y1, y2;
            CROSS(p0, p1, p2, x0, x1, x2, y0, y1, y2);
            C[0 * 6 + k] = x0; C[1 * 6 + k] = x1; C[2 * 6 + k] = x2;
            C[3 * 6 + k] = ZERO; C[4 * 6 + k] = ZERO; C[5 * 6 + k] = ZERO;
            C[0 * 6 + 3 + k] = y0; C[1 * 6 + 3 + k] = y1; C[2 * 6 + 3 + k] = y2;
            C[3 * 6 + 3 + k] = x0; C[4 * 6 + 3 + k] = x1; C[5 * 6 + 3 + k] = x2;
        }
    }
}

/* Screws at q Ah[i] = Ad(T_{0,i}) A_i and the twists and accelerations V, dV (n+1, 6), base coordinates. */
static inline void twists(const double *restrict A, Work *w)
{
    const int n = w->n;
    real *V = w->V, *dV = w->dV, *Ah = w->Ah;
    for (int k = 0; k < 6; ++k) {
        V[k] = w->v0[k];
        dV[k] = w->a0[k];
    }
    for (int i = 0; i < n; ++i) { /* Ad(T) (v, w) = (R v + p x R w, R w) */
        const real *C = w->Cinv + 36 * (i + 1);
        const double *a = A + 6 * i;
        real *h = Ah + 6 * i;
        const real x0 = C[0] * a[0] + C[1] * a[1] + C[2] * a[2];
        const real x1 = C[6] * a[0] + C[7] * a[1] + C[8] * a[2];
        const real x2 = C[12] * a[0] + C[13] * a[1] + C[14] * a[2];
        const real y0 = C[3] * a[3] + C[4] * a[4] + C[5] * a[5];
        const real y1 = C[9] * a[3] + C[10] * a[4] + C[11] * a[5];
        const real y2 = C[15] * a[3] + C[16] * a[4] + C[17] * a[5];
        h[0] = x0 + y0; h[1] = x1 + y1; h[2] = x2 + y2;
        h[3] = C[21] * a[3] + C[22] * a[4] + C[23] * a[5];
        h[4] = C[27] * a[3] + C[28] * a[4] + C[29] * a[5];
        h[5] = C[33] * a[3] + C[34] * a[4] + C[35] * a[5];
        const real dqi = w->dq[i], ddqi = w->ddq[i];
        real *Vn = V + 6 * (i + 1), *dVn = dV + 6 * (i + 1);
        for (int k = 0; k < 6; ++k)
            Vn[k] = V[6 * i + k] + h[k] * dqi;
        real x[6];
        ad_apply(Vn, h, x);
        for (int k = 0; k < 6; ++k)
            dVn[k] = dV[6 * i + k] + x[k] * dqi + h[k] * ddqi;
    }
}

/* Gt[i] = Ad(T_{0,i}^-1)^T G_i Ad(T_{0,i}^-1) (eq. 2.2.24) by the ten parameters: m stays, h' = R h + m p,
 * I' = R I R^T + (2 u.p + m p.p) 1 - (u p^T + p u^T + m p p^T), u = R h. */
static inline void inertias(const double *restrict phi, Work *w)
{
    const int n = w->n;
    for (int i = 0; i < n; ++i) {
        const double *f = phi + 10 * i;
        const double m = f[0], h0 = f[1], h1 = f[2], h2 = f[3];
        const double xx = f[4], xy = f[5], yy = f[6], xz = f[7], yz = f[8], zz = f[9];
        const real *R = w->R + 9 * i;
        const real u0 = R[0] * h0 + R[1] * h1 + R[2] * h2;
        const real u1 = R[3] * h0 + R[4] * h1 + R[5] * h2;
        const real u2 = R[6] * h0 + R[7] * h1 + R[8] * h2;
        const real p0 = w->p[3 * i], p1 = w->p[3 * i + 1], p2 = w->p[3 * i + 2];
        real *g = w->Gt + 36 * i;
        for (int c = 0; c < 3; ++c) { /* I R^T into the upper-left block (overwritten below) */
            const real r0 = R[3 * c], r1 = R[3 * c + 1], r2 = R[3 * c + 2];
            g[0 * 6 + c] = xx * r0 + xy * r1 + xz * r2;
            g[1 * 6 + c] = xy * r0 + yy * r1 + yz * r2;
            g[2 * 6 + c] = xz * r0 + yz * r1 + zz * r2;
        }
        for (int r = 0; r < 3; ++r) /* R I R^T into the lower-right block */
            for (int c = 0; c < 3; ++c)
                g[(3 + r) * 6 + 3 + c] = R[3 * r] * g[c] + R[3 * r + 1] * g[6 + c] + R[3 * r + 2] * g[12 + c];
        const real diag = 2.0 * (u0 * p0 + u1 * p1 + u2 * p2) + m * (p0 * p0 + p1 * p1 + p2 * p2);
        const real uu[3] = {u0, u1, u2}, pp[3] = {p0, p1, p2};
        for (int r = 0; r < 3; ++r) {
            for (int c = 0; c < 3; ++c)
                g[(3 + r) * 6 + 3 + c] -= uu[r] * pp[c] + pp[r] * uu[c] + m * pp[r] * pp[c];
            g[(3 + r) * 6 + 3 + r] += diag;
        }
        const real k0 = u0 + m * p0, k1 = u1 + m * p1, k2 = u2 + m * p2; /* h' */
        for (int r = 0; r < 3; ++r) {
            for (int c = 0; c < 3; ++c)
                g[r * 6 + c] = ZERO;
            g[r * 6 + r] = splat(m);
        }
        g[0 * 6 + 3] = ZERO; g[0 * 6 + 4] = k2; g[0 * 6 + 5] = -k1; /* -[h'] */
        g[1 * 6 + 3] = -k2; g[1 * 6 + 4] = ZERO; g[1 * 6 + 5] = k0;
        g[2 * 6 + 3] = k1; g[2 * 6 + 4] = -k0; g[2 * 6 + 5] = ZERO;
        g[3 * 6 + 0] = ZERO; g[3 * 6 + 1] = -k2; g[3 * 6 + 2] = k1; /* [h'] */
        g[4 * 6 + 0] = k2; g[4 * 6 + 1] = ZERO; g[4 * 6 + 2] = -k0;
        g[5 * 6 + 0] = -k1; g[5 * 6 + 1] = k0; g[5 * 6 + 2] = ZERO;
    }
}

/* out = g x for a spatial inertia g = [[m 1, -[h]], [[h], I]]: (m x_v - h x x_w, h x x_v + I x_w). */
static inline void inertia_apply(const real *restrict g, const real *restrict x, real *restrict out)
{
    const real m = g[0];
    const real h0 = g[5 * 6 + 1], h1 = g[3 * 6 + 2], h2 = g[4 * 6 + 0];
    real a0, a1, a2, b0, b1, b2;
    CROSS(h0, h1, h2, x[3], x[4], x[5], a0, a1, a2);
    CROSS(h0, h1, h2, x[0], x[1], x[2], b0, b1, b2);
    out[0] = m * x[0] - a0; out[1] = m * x[1] - a1; out[2] = m * x[2] - a2;
    out[3] = b0 + g[3 * 6 + 3] * x[3] + g[3 * 6 + 4] * x[4] + g[3 * 6 + 5] * x[5];
    out[4] = b1 + g[4 * 6 + 3] * x[3] + g[4 * 6 + 4] * x[4] + g[4 * 6 + 5] * x[5];
    out[5] = b2 + g[5 * 6 + 3] * x[3] + g[5 * 6 + 4] * x[4] + g[5 * 6 + 5] * x[5];
}

/* Momenta P[i] = Gt_i Vt_i and base-coordinate wrenches Ft (reverse cumulative sum, minus the tip). */
static inline void wrenches(Work *w)
{
    const int n = w->n;
    const real *tip_t = w->tip;
    real *Ft = w->Ft, *P = w->P;
    for (int i = 0; i < n; ++i) {
        const real *Vi = w->V + 6 * (i + 1);
        inertia_apply(w->Gt + 36 * i, Vi, P + 6 * i);
        inertia_apply(w->Gt + 36 * i, w->dV + 6 * (i + 1), Ft + 6 * i);
        real x[6];
        ad_transpose_apply(Vi, P + 6 * i, x);
        for (int k = 0; k < 6; ++k)
            Ft[6 * i + k] -= x[k];
    }
    for (int i = n - 2; i >= 0; --i)
        for (int k = 0; k < 6; ++k)
            Ft[6 * i + k] += Ft[6 * (i + 1) + k];
    /* Ad(T_{0,n}^-1)^T F_tip = (R f, p x R f + R m) */
    const real *R = w->R + 9 * (n - 1), *pe = w->p + 3 * (n - 1);
    const real f0 = R[0] * tip_t[0] + R[1] * tip_t[1] + R[2] * tip_t[2];
    const real f1 = R[3] * tip_t[0] + R[4] * tip_t[1] + R[5] * tip_t[2];
    const real f2 = R[6] * tip_t[0] + R[7] * tip_t[1] + R[8] * tip_t[2];
    real c0, c1, c2;
    CROSS(pe[0], pe[1], pe[2], f0, f1, f2, c0, c1, c2);
    const real m0 = c0 + R[0] * tip_t[3] + R[1] * tip_t[4] + R[2] * tip_t[5];
    const real m1 = c1 + R[3] * tip_t[3] + R[4] * tip_t[4] + R[5] * tip_t[5];
    const real m2 = c2 + R[6] * tip_t[3] + R[7] * tip_t[4] + R[8] * tip_t[5];
    for (int i = 0; i < n; ++i) {
        real *F = Ft + 6 * i;
        F[0] -= f0; F[1] -= f1; F[2] -= f2; F[3] -= m0; F[4] -= m1; F[5] -= m2;
    }
}

/* Kinematics, inertias and wrenches of samples t .. t + valid - 1 into the work arrays. */
static inline void forward_terms(const double *restrict A, const double *restrict phi, const double *restrict q,
                                 const double *restrict dq, const double *restrict ddq, const double *restrict a0,
                                 const double *restrict v0, const double *restrict tip, size_t t, int valid, Work *w)
{
    gather_motion(q, dq, ddq, a0, v0, tip, t, valid, w);
    poses(A, w);
    twists(A, w);
    inertias(phi, w);
    wrenches(w);
}

/* tau_t = Ahat_i . Ft_i and base_t = Ft_0 of the valid lanes. */
static inline void torques_and_base(const Work *w, double *restrict tau_t, double *restrict base_t, int valid)
{
    const int n = w->n;
    for (int i = 0; i < n; ++i) {
        real s = ZERO;
        for (int k = 0; k < 6; ++k)
            s += w->Ah[6 * i + k] * w->Ft[6 * i + k];
        scatter(tau_t + i, n, valid, s);
    }
    for (int k = 0; k < 6; ++k)
        scatter(base_t + k, 6, valid, w->Ft[k]);
}

/* Joint torques tau (T, n) and base wrench base (T, 6) (Algorithm 1). Returns 0, or -1 when out of memory. */
int codesign_inverse_dynamics(int samples, int n, const double *restrict A, const double *restrict phi,
                              const double *restrict q, const double *restrict dq, const double *restrict ddq,
                              const double *restrict a0, const double *restrict v0, const double *restrict tip,
                              double *restrict tau, double *restrict base)
{
    Work w;
    if (n <= 0)
        return -2;
    if (work_alloc(&w, n, 0, NULL))
        return -1;
    for (size_t t = 0; t < (size_t)samples; t += LANES) {
        const int valid = (size_t)samples - t < LANES ? (int)((size_t)samples - t) : LANES;
        forward_terms(A, phi, q, dq, ddq, a0, v0, tip, t, valid, &w);
        torques_and_base(&w, tau + t * n, base + 6 * t, valid);
    }
    free(w.block);
    return 0;
}

/* The columns -[D_j; E_j] of every joint j into Zp (12, 9n) in the public column order (see compiled.py's
 * _twist_columns): eta_j, then q_j, dq_j, ddq_j; the zero rows 3-5 and 9-11 of the first three eta columns
 * and rows 0-5 of the ddq columns are not written. */
static void twist_columns(const Work *w, real *restrict Zp)
{
    const int n = w->n, m = 9 * n, e6 = 6 * n;
    for (int k = 0; k <= n; ++k) {
        const real *V = w->V + 6 * k, *dV = w->dV + 6 * k, *C = w->Cinv + 36 * k;
        const real w0 = V[3], w1 = V[4], w2 = V[5], b0 = dV[3], b1 = dV[4], b2 = dV[5];
        for (int c = 0; c < 3; ++c) {
            const real x0 = C[c], x1 = C[6 + c], x2 = C[12 + c];
            real y0, y1, y2, u0, u1, u2, z0, z1, z2;
            CROSS(w0, w1, w2, x0, x1, x2, y0, y1, y2);
            CROSS(w0, w1, w2, y0, y1, y2, u0, u1, u2);
            CROSS(b0, b1, b2, x0, x1, x2, z0, z1, z2);
            if (k > 0) {
                const int o = 6 * (k - 1) + c;
                Zp[0 * m + o] += y0; Zp[1 * m + o] += y1; Zp[2 * m + o] += y2;
                Zp[6 * m + o] += u0 + z0; Zp[7 * m + o] += u1 + z1; Zp[8 * m + o] += u2 + z2;
            }
            if (k < n) {
                const int o = 6 * k + c;
                Zp[0 * m + o] = -y0; Zp[1 * m + o] = -y1; Zp[2 * m + o] = -y2;
                Zp[6 * m + o] = -(u0 + z0); Zp[7 * m + o] = -(u1 + z1); Zp[8 * m + o] = -(u2 + z2);
            }
        }
        for (int c = 3; c < 6; ++c) {
            const real col[6] = {C[c], C[6 + c], C[12 + c], C[18 + c], C[24 + c], C[30 + c]};
            real x[6], y[6], z[6];
            ad_apply(V, col, x);
            ad_apply(V, x, y);
            ad_apply(dV, col, z);
            if (k > 0) {
                const int o = 6 * (k - 1) + c;
                for (int r = 0; r < 6; ++r) {
                    Zp[r * m + o] += x[r];
                    Zp[(6 + r) * m + o] += y[r] + z[r];
                }
            }
            if (k < n) {
                const int o = 6 * k + c;
                for (int r = 0; r < 6; ++r) {
                    Zp[r * m + o] = -x[r];
                    Zp[(6 + r) * m + o] = -(y[r] + z[r]);
                }
            }
        }
    }
    for (int j = 0; j < n; ++j) {
        const real *V = w->V + 6 * j, *dV = w->dV + 6 * j, *h = w->Ah + 6 * j;
        real x[6], y[6], z[6];
        ad_apply(V, h, x);
        ad_apply(V, x, y);
        ad_apply(dV, h, z);
        for (int r = 0; r < 6; ++r) {
            Zp[r * m + e6 + j] = -x[r];
            Zp[(6 + r) * m + e6 + j] = -(y[r] + z[r]);
            Zp[r * m + e6 + n + j] = -h[r];
            Zp[(6 + r) * m + e6 + n + j] = -2.0 * x[r];
            Zp[(6 + r) * m + e6 + 2 * n + j] = -h[r];
        }
    }
}

/* KG_i = [K_i, -Gt_i] + KG_{i+1} (reverse cumulative sum) with K = ad(Vt)^T Gt + B(Gt Vt) + Gt ad(Vt);
 * KG is (n, 6, 12). */
static void wrench_columns(const Work *w, real *restrict KG)
{
    const int n = w->n;
    for (int i = n - 1; i >= 0; --i) {
        const real *V = w->V + 6 * (i + 1), *G = w->Gt + 36 * i;
        real *K = KG + 72 * i;
        for (int c = 0; c < 6; ++c) {
            const real col[6] = {G[c], G[6 + c], G[12 + c], G[18 + c], G[24 + c], G[30 + c]};
            real x[6];
            ad_transpose_apply(V, col, x);
            for (int r = 0; r < 6; ++r)
                K[r * 12 + c] = x[r];
        }
        for (int r = 0; r < 6; ++r)
            for (int c = 0; c <= r; ++c) {
                const real s = K[r * 12 + c] + K[c * 12 + r];
                K[r * 12 + c] = s;
                K[c * 12 + r] = s;
            }
        const real *Pi = w->P + 6 * i;
        const real f0 = Pi[0], f1 = Pi[1], f2 = Pi[2], m0 = Pi[3], m1 = Pi[4], m2 = Pi[5];
        /* + B(P) = [[0, [f]], [[f], [m]]] */
        K[0 * 12 + 4] -= f2; K[0 * 12 + 5] += f1;
        K[1 * 12 + 3] += f2; K[1 * 12 + 5] -= f0;
        K[2 * 12 + 3] -= f1; K[2 * 12 + 4] += f0;
        K[3 * 12 + 1] -= f2; K[3 * 12 + 2] += f1;
        K[4 * 12 + 0] += f2; K[4 * 12 + 2] -= f0;
        K[5 * 12 + 0] -= f1; K[5 * 12 + 1] += f0;
        K[3 * 12 + 4] -= m2; K[3 * 12 + 5] += m1;
        K[4 * 12 + 3] += m2; K[4 * 12 + 5] -= m0;
        K[5 * 12 + 3] -= m1; K[5 * 12 + 4] += m0;
        if (i < n - 1) {
            const real *Kn = KG + 72 * (i + 1);
            for (int r = 0; r < 6; ++r)
                for (int c = 0; c < 6; ++c) {
                    K[r * 12 + c] += Kn[r * 12 + c];
                    K[r * 12 + 6 + c] = Kn[r * 12 + 6 + c] - G[r * 6 + c];
                }
        } else {
            for (int r = 0; r < 6; ++r)
                for (int c = 0; c < 6; ++c)
                    K[r * 12 + 6 + c] = -G[r * 6 + c];
        }
    }
}

/* dst = Ad(T^-1) src = (R^T (v - p x w), R^T w) for T = (R, p). */
static inline void body_twist(const real *restrict src, const real *restrict R, const real *restrict p,
                              real *restrict dst)
{
    real c0, c1, c2;
    CROSS(p[0], p[1], p[2], src[3], src[4], src[5], c0, c1, c2);
    const real x0 = src[0] - c0, x1 = src[1] - c1, x2 = src[2] - c2;
    for (int r = 0; r < 3; ++r) {
        dst[r] = R[r] * x0 + R[3 + r] * x1 + R[6 + r] * x2;
        dst[3 + r] = R[r] * src[3] + R[3 + r] * src[4] + R[6 + r] * src[5];
    }
}

/* Yb = K(dV) - ad(V)^T K(V) (6x10): G(phi) dV - ad(V)^T G(phi) V = Yb phi (eq. 2.2.26), by columns. */
static inline void regressor_body(const real *restrict V, const real *restrict dV, real *restrict Yb)
{
    const real v0 = V[0], v1 = V[1], v2 = V[2], w0 = V[3], w1 = V[4], w2 = V[5];
    const real a0 = dV[0], a1 = dV[1], a2 = dV[2], b0 = dV[3], b1 = dV[4], b2 = dV[5];
    real c0, c1, c2;
    CROSS(w0, w1, w2, v0, v1, v2, c0, c1, c2);
#define YB(r, c) Yb[(r) * 10 + (c)]
    YB(0, 0) = a0 + c0; YB(1, 0) = a1 + c1; YB(2, 0) = a2 + c2;
    YB(3, 0) = ZERO; YB(4, 0) = ZERO; YB(5, 0) = ZERO;
    const real ww = w0 * w0 + w1 * w1 + w2 * w2;
    YB(0, 1) = w0 * w0 - ww; YB(1, 1) = b2 + w0 * w1; YB(2, 1) = w0 * w2 - b1;
    YB(3, 1) = ZERO; YB(4, 1) = v0 * w1 - w0 * v1 - a2; YB(5, 1) = a1 + v0 * w2 - w0 * v2;
    YB(0, 2) = w1 * w0 - b2; YB(1, 2) = w1 * w1 - ww; YB(2, 2) = b0 + w1 * w2;
    YB(3, 2) = a2 + v1 * w0 - w1 * v0; YB(4, 2) = ZERO; YB(5, 2) = v1 * w2 - w1 * v2 - a0;
    YB(0, 3) = b1 + w2 * w0; YB(1, 3) = w2 * w1 - b0; YB(2, 3) = w2 * w2 - ww;
    YB(3, 3) = v2 * w0 - w2 * v0 - a1; YB(4, 3) = a0 + v2 * w1 - w2 * v1; YB(5, 3) = ZERO;
    YB(3, 4) = b0; YB(4, 4) = w0 * w2; YB(5, 4) = -w0 * w1;
    YB(3, 5) = b1 - w0 * w2; YB(4, 5) = b0 + w1 * w2; YB(5, 5) = w0 * w0 - w1 * w1;
    YB(3, 6) = -w1 * w2; YB(4, 6) = b1; YB(5, 6) = w0 * w1;
    YB(3, 7) = b2 + w0 * w1; YB(4, 7) = w2 * w2 - w0 * w0; YB(5, 7) = b0 - w1 * w2;
    YB(3, 8) = w1 * w1 - w2 * w2; YB(4, 8) = b2 - w0 * w1; YB(5, 8) = b1 + w0 * w2;
    YB(3, 9) = w1 * w2; YB(4, 9) = -w0 * w2; YB(5, 9) = b2;
    for (int c = 4; c < 10; ++c) {
        YB(0, c) = ZERO; YB(1, c) = ZERO; YB(2, c) = ZERO;
    }
#undef YB
}

/* out[:, joint j's 9 columns] = KG[j] @ Zp[:, those columns]; out is (6, 9n). */
static void block_times_columns(const real *restrict KG, int j, const real *restrict Zp, int n,
                                real *restrict out)
{
    const int m = 9 * n, e6 = 6 * n, c0 = 6 * j;
    const int cq = e6 + j, cd = e6 + n + j, ca = e6 + 2 * n + j;
    const real *K = KG + 72 * j;
    for (int r = 0; r < 6; ++r) {
        real s0 = ZERO, s1 = ZERO, s2 = ZERO, s3 = ZERO, s4 = ZERO, s5 = ZERO, s6 = ZERO, s7 = ZERO;
        for (int k = 0; k < 3; ++k) {
            const real a = K[r * 12 + k];
            s0 += a * Zp[k * m + c0];
            s1 += a * Zp[k * m + c0 + 1];
            s2 += a * Zp[k * m + c0 + 2];
        }
        for (int k = 0; k < 6; ++k) {
            const real a = K[r * 12 + k];
            s3 += a * Zp[k * m + c0 + 3];
            s4 += a * Zp[k * m + c0 + 4];
            s5 += a * Zp[k * m + c0 + 5];
            s6 += a * Zp[k * m + cq];
            s7 += a * Zp[k * m + cd];
        }
        real *o = out + r * m;
        o[c0] = s0; o[c0 + 1] = s1; o[c0 + 2] = s2; o[c0 + 3] = s3; o[c0 + 4] = s4; o[c0 + 5] = s5;
        o[cq] = s6; o[cd] = s7; o[ca] = ZERO;
    }
    /* -Gc = [[-M 1, [H]], [-[H], -I]] */
    const real mM = K[0 * 12 + 6];
    const real h0 = -K[1 * 12 + 11], h1 = K[0 * 12 + 11], h2 = -K[0 * 12 + 10];
    for (int c = 0; c < 3; ++c) {
        const int col = c0 + c;
        const real z0 = Zp[6 * m + col], z1 = Zp[7 * m + col], z2 = Zp[8 * m + col];
        real x0, x1, x2;
        CROSS(h0, h1, h2, z0, z1, z2, x0, x1, x2);
        out[0 * m + col] += mM * z0;
        out[1 * m + col] += mM * z1;
        out[2 * m + col] += mM * z2;
        out[3 * m + col] -= x0;
        out[4 * m + col] -= x1;
        out[5 * m + col] -= x2;
    }
    for (int k = 0; k < 6; ++k) { /* eta columns 3-5, q, dq, ddq */
        const int col = k < 3 ? c0 + 3 + k : (k == 3 ? cq : (k == 4 ? cd : ca));
        const real z0 = Zp[6 * m + col], z1 = Zp[7 * m + col], z2 = Zp[8 * m + col];
        const real z3 = Zp[9 * m + col], z4 = Zp[10 * m + col], z5 = Zp[11 * m + col];
        real x0, x1, x2, y0, y1, y2;
        CROSS(h0, h1, h2, z3, z4, z5, x0, x1, x2);
        CROSS(h0, h1, h2, z0, z1, z2, y0, y1, y2);
        out[0 * m + col] += mM * z0 + x0;
        out[1 * m + col] += mM * z1 + x1;
        out[2 * m + col] += mM * z2 + x2;
        out[3 * m + col] += K[3 * 12 + 9] * z3 + K[3 * 12 + 10] * z4 + K[3 * 12 + 11] * z5 - y0;
        out[4 * m + col] += K[4 * 12 + 9] * z3 + K[4 * 12 + 10] * z4 + K[4 * 12 + 11] * z5 - y1;
        out[5 * m + col] += K[5 * 12 + 9] * z3 + K[5 * 12 + 10] * z4 + K[5 * 12 + 11] * z5 - y2;
    }
}

/* out[joint j's 9 columns] = c[:12] @ Zp[:, those columns] (the zero rows skipped). */
static inline void row_times_block(const real *restrict c, const real *restrict Zp, int j, int n,
                                   real *restrict out)
{
    const int m = 9 * n, e6 = 6 * n, c0 = 6 * j;
    const int cq = e6 + j, cd = e6 + n + j, ca = e6 + 2 * n + j;
    real s0 = ZERO, s1 = ZERO, s2 = ZERO, s3 = ZERO, s4 = ZERO, s5 = ZERO, s6 = ZERO, s7 = ZERO, s8 = ZERO;
    for (int k = 0; k < 3; ++k) {
        const real a = c[k], b = c[6 + k];
        const real *z = Zp + k * m, *zb = Zp + (6 + k) * m;
        s0 += a * z[c0] + b * zb[c0];
        s1 += a * z[c0 + 1] + b * zb[c0 + 1];
        s2 += a * z[c0 + 2] + b * zb[c0 + 2];
    }
    for (int k = 0; k < 6; ++k) {
        const real a = c[k], b = c[6 + k];
        const real *z = Zp + k * m, *zb = Zp + (6 + k) * m;
        s3 += a * z[c0 + 3] + b * zb[c0 + 3];
        s4 += a * z[c0 + 4] + b * zb[c0 + 4];
        s5 += a * z[c0 + 5] + b * zb[c0 + 5];
        s6 += a * z[cq] + b * zb[cq];
        s7 += a * z[cd] + b * zb[cd];
        s8 += b * zb[ca];
    }
    out[c0] = s0; out[c0 + 1] = s1; out[c0 + 2] = s2; out[c0 + 3] = s3; out[c0 + 4] = s4; out[c0 + 5] = s5;
    out[cq] = s6; out[cd] = s7; out[ca] = s8;
}

/* out[:12] = x[:6] @ M[:6, :12]. */
static inline void row_times_matrix(const real *restrict x, const real *restrict M, real *restrict out)
{
    real s[12];
    for (int c = 0; c < 12; ++c)
        s[c] = ZERO;
    for (int r = 0; r < 6; ++r) {
        const real a = x[r];
        for (int c = 0; c < 12; ++c)
            s[c] += a * M[r * 12 + c];
    }
    memcpy(out, s, sizeof(s));
}

/* out[col] = c[:6] . M[:6, col] for lo <= col < hi; M is (6, stride). */
static inline void dot6_columns(real *restrict out, const real *restrict c, const real *restrict M, int stride,
                                int lo, int hi)
{
    const real c0 = c[0], c1 = c[1], c2 = c[2], c3 = c[3], c4 = c[4], c5 = c[5];
    for (int col = lo; col < hi; ++col)
        out[col] = c0 * M[col] + c1 * M[stride + col] + c2 * M[2 * stride + col] + c3 * M[3 * stride + col]
                   + c4 * M[4 * stride + col] + c5 * M[5 * stride + col];
}

/* out_first + lane * sample_stride + e = row[e][lane], e < count, for the valid lanes. */
static inline void scatter_row(double *restrict out_first, size_t sample_stride, int valid,
                               const real *restrict row, int count)
{
    for (int l = 0; l < valid; ++l) {
        double *out = out_first + (size_t)l * sample_stride;
        for (int e = 0; e < count; ++e)
            out[e] = row[e][l];
    }
}

/* Every output of ChainDerivatives (codesign_nlp/dynamics/chain.py): tau (T, n), jac (T, n, 9n), Y (T, n, 10n),
 * tip_jac (T, n, 6), base (T, 6), base_jac (T, 6, 9n), Y0 (T, 6, 10n), base_tip (T, 6, 6). Returns 0, -1 when
 * out of memory, -2 for n < 1. */
int codesign_derivatives(int samples, int n, const double *restrict A, const double *restrict phi,
                         const double *restrict q, const double *restrict dq, const double *restrict ddq,
                         const double *restrict a0, const double *restrict v0, const double *restrict tip,
                         double *restrict tau, double *restrict jac, double *restrict Y, double *restrict tip_jac,
                         double *restrict base, double *restrict base_jac, double *restrict Y0,
                         double *restrict base_tip)
{
    if (n <= 0)
        return -2;
    const int m = 9 * n, e6 = 6 * n, ny = 10 * n;
    real *extra;
    Work w;
    const size_t zp_size = 12 * (size_t)m, kg_size = 72 * (size_t)n, bj_size = 6 * (size_t)m;
    const size_t y0_size = 6 * (size_t)ny;
    if (work_alloc(&w, n, zp_size + kg_size + bj_size + y0_size + (size_t)m + (size_t)ny + 6 * (size_t)n + 12 + 60
                              + 6 + 6 + 36, &extra))
        return -1;
    real *Zp = extra, *KG = Zp + zp_size, *bj = KG + kg_size, *y0t = bj + bj_size, *row = y0t + y0_size;
    real *yrow = row + m, *BF_Ah = yrow + ny, *lower_row = BF_Ah + 6 * (size_t)n;
    real *Yb = lower_row + 12, *vb = Yb + 60, *ab = vb + 6, *Ct = ab + 6;
    for (size_t t = 0; t < (size_t)samples; t += LANES) {
        const int valid = (size_t)samples - t < LANES ? (int)((size_t)samples - t) : LANES;
        forward_terms(A, phi, q, dq, ddq, a0, v0, tip, t, valid, &w);
        torques_and_base(&w, tau + t * n, base + 6 * t, valid);
        twist_columns(&w, Zp);
        wrench_columns(&w, KG);
        for (int i = 0; i < n; ++i) /* B(Ft_i) Ahat_i = ad(Ahat_i)^T Ft_i */
            ad_transpose_apply(w.Ah + 6 * i, w.Ft + 6 * i, BF_Ah + 6 * i);
        /* base-wrench blocks Gamma_j = KG_j Z_j + Dw_j (public column order) into bj */
        for (int j = 0; j < n; ++j) {
            block_times_columns(KG, j, Zp, n, bj);
            const real *F = w.Ft + 6 * j;
            const real *Cn = w.Cinv + 36 * (j + 1), *Cp = w.Cinv + 36 * j;
            for (int c = 0; c < 3; ++c) { /* Dw_j: B(Ft_j) (C_j^-1 - C_{j-1}^-1); columns (x, 0): (0, f x x) */
                real d0, d1, d2;
                CROSS(F[0], F[1], F[2], Cn[c] - Cp[c], Cn[6 + c] - Cp[6 + c], Cn[12 + c] - Cp[12 + c], d0, d1, d2);
                bj[3 * m + 6 * j + c] += d0;
                bj[4 * m + 6 * j + c] += d1;
                bj[5 * m + 6 * j + c] += d2;
            }
            for (int c = 3; c < 6; ++c) {
                real diff[6], d[6];
                for (int r = 0; r < 6; ++r)
                    diff[r] = Cn[6 * r + c] - Cp[6 * r + c];
                ad_transpose_apply(diff, F, d);
                for (int r = 0; r < 6; ++r)
                    bj[r * m + 6 * j + c] += d[r];
            }
            for (int r = 0; r < 6; ++r)
                bj[r * m + e6 + j] -= BF_Ah[6 * j + r];
        }
        for (int r = 0; r < 6; ++r)
            scatter_row(base_jac + (t * 6 + r) * m, 6 * (size_t)m, valid, bj + r * m, m);
        /* torque rows: (Ahat_i^T KG_i) Z_j for j <= i, Ahat_i^T Gamma_j for j > i */
        for (int i = 0; i < n; ++i) {
            const real *a = w.Ah + 6 * i;
            row_times_matrix(a, KG + 72 * i, lower_row);
            for (int j = 0; j <= i; ++j)
                row_times_block(lower_row, Zp, j, n, row);
            dot6_columns(row, a, bj, m, 6 * (i + 1), e6);
            for (int d = 0; d < 3; ++d) {
                const int lo = e6 + d * n;
                dot6_columns(row, a, bj, m, lo + i + 1, lo + n);
            }
            /* - Ft_i^T ad(Ahat_i) C_i^-1 = -(R^T x_f, R^T (x_m - p x x_f))^T */
            const real x0 = BF_Ah[6 * i], x1 = BF_Ah[6 * i + 1], x2 = BF_Ah[6 * i + 2];
            const real *pi = w.p + 3 * i, *R = w.R + 9 * i;
            real c0, c1, c2;
            CROSS(pi[0], pi[1], pi[2], x0, x1, x2, c0, c1, c2);
            const real y0 = BF_Ah[6 * i + 3] - c0, y1 = BF_Ah[6 * i + 4] - c1, y2 = BF_Ah[6 * i + 5] - c2;
            for (int c = 0; c < 3; ++c) {
                row[6 * i + c] -= R[c] * x0 + R[3 + c] * x1 + R[6 + c] * x2;
                row[6 * i + 3 + c] -= R[c] * y0 + R[3 + c] * y1 + R[6 + c] * y2;
            }
            scatter_row(jac + (t * n + i) * m, (size_t)n * m, valid, row, m);
        }
        /* regressors (eq. 2.2.26): Yt_j = Ct_j Yb_j, Yb_j = K(dV_j) - ad(V_j)^T K(V_j) in body coordinates */
        for (int j = 0; j < n; ++j) {
            const real *R = w.R + 9 * j, *pj = w.p + 3 * j;
            body_twist(w.V + 6 * (j + 1), R, pj, vb);
            body_twist(w.dV + 6 * (j + 1), R, pj, ab);
            regressor_body(vb, ab, Yb);
            for (int c = 0; c < 4; ++c) { /* Ct (f, m) = (R f, p x R f + R m); m = 0 in column 0 */
                const real f0 = R[0] * Yb[c] + R[1] * Yb[10 + c] + R[2] * Yb[20 + c];
                const real f1 = R[3] * Yb[c] + R[4] * Yb[10 + c] + R[5] * Yb[20 + c];
                const real f2 = R[6] * Yb[c] + R[7] * Yb[10 + c] + R[8] * Yb[20 + c];
                real c0, c1, c2;
                CROSS(pj[0], pj[1], pj[2], f0, f1, f2, c0, c1, c2);
                const int col = 10 * j + c;
                y0t[col] = f0; y0t[ny + col] = f1; y0t[2 * ny + col] = f2;
                if (c == 0) {
                    y0t[3 * ny + col] = c0; y0t[4 * ny + col] = c1; y0t[5 * ny + col] = c2;
                } else {
                    y0t[3 * ny + col] = c0 + R[0] * Yb[30 + c] + R[1] * Yb[40 + c] + R[2] * Yb[50 + c];
                    y0t[4 * ny + col] = c1 + R[3] * Yb[30 + c] + R[4] * Yb[40 + c] + R[5] * Yb[50 + c];
                    y0t[5 * ny + col] = c2 + R[6] * Yb[30 + c] + R[7] * Yb[40 + c] + R[8] * Yb[50 + c];
                }
            }
            for (int c = 4; c < 10; ++c) { /* f = 0 in the rotational-inertia columns */
                const int col = 10 * j + c;
                y0t[col] = ZERO; y0t[ny + col] = ZERO; y0t[2 * ny + col] = ZERO;
                y0t[3 * ny + col] = R[0] * Yb[30 + c] + R[1] * Yb[40 + c] + R[2] * Yb[50 + c];
                y0t[4 * ny + col] = R[3] * Yb[30 + c] + R[4] * Yb[40 + c] + R[5] * Yb[50 + c];
                y0t[5 * ny + col] = R[6] * Yb[30 + c] + R[7] * Yb[40 + c] + R[8] * Yb[50 + c];
            }
        }
        for (int r = 0; r < 6; ++r)
            scatter_row(Y0 + (t * 6 + r) * ny, 6 * (size_t)ny, valid, y0t + r * ny, ny);
        for (int i = 0; i < n; ++i) { /* Y_i = Ahat_i^T Yt_j for j >= i, zero below */
            for (int col = 0; col < 10 * i; ++col)
                yrow[col] = ZERO;
            const real *a = w.Ah + 6 * i;
            const real x0 = a[0], x1 = a[1], x2 = a[2], x3 = a[3], x4 = a[4], x5 = a[5];
            for (int j = i; j < n; ++j) {
                for (int col = 10 * j; col < 10 * j + 4; ++col)
                    yrow[col] = x0 * y0t[col] + x1 * y0t[ny + col] + x2 * y0t[2 * ny + col]
                                + x3 * y0t[3 * ny + col] + x4 * y0t[4 * ny + col] + x5 * y0t[5 * ny + col];
                for (int col = 10 * j + 4; col < 10 * j + 10; ++col)
                    yrow[col] = x3 * y0t[3 * ny + col] + x4 * y0t[4 * ny + col] + x5 * y0t[5 * ny + col];
            }
            scatter_row(Y + (t * n + i) * ny, (size_t)n * ny, valid, yrow, ny);
        }
        const real *Re = w.R + 9 * (n - 1), *pe = w.p + 3 * (n - 1);
        for (int r = 0; r < 3; ++r) /* Ct_n = Ad(T_{0,n}^-1)^T = [[R, 0], [[p] R, R]] */
            for (int c = 0; c < 3; ++c) {
                Ct[r * 6 + c] = Re[3 * r + c];
                Ct[(3 + r) * 6 + 3 + c] = Re[3 * r + c];
                Ct[r * 6 + 3 + c] = ZERO;
            }
        for (int c = 0; c < 3; ++c) {
            real x0, x1, x2;
            CROSS(pe[0], pe[1], pe[2], Re[c], Re[3 + c], Re[6 + c], x0, x1, x2);
            Ct[3 * 6 + c] = x0; Ct[4 * 6 + c] = x1; Ct[5 * 6 + c] = x2;
        }
        for (int i = 0; i < n; ++i)
            for (int c = 0; c < 6; ++c) {
                real s = ZERO;
                for (int r = 0; r < 6; ++r)
                    s += w.Ah[6 * i + r] * Ct[r * 6 + c];
                scatter(tip_jac + (t * n + i) * 6 + c, (size_t)n * 6, valid, -s);
            }
        for (int k = 0; k < 36; ++k)
            scatter(base_tip + t * 36 + k, 36, valid, -Ct[k]);
    }
    free(w.block);
    return 0;
}

static int all_finite(const double *restrict x, size_t size)
{
    for (size_t k = 0; k < size; ++k)
        if (!isfinite(x[k]))
            return 0;
    return 1;
}

/* 1 when one body's parameters pass chain.py's _check_physical by a margin: mass > 0 (or 0 with a zero first
 * moment) and the rotational inertia about the centre of mass plus half the tolerance 1e-9 max(1, max|I|)
 * positive definite (pivots of its LDL^T factorization). */
static int clearly_physical(const double *restrict phi)
{
    const double m = phi[0], h0 = phi[1], h1 = phi[2], h2 = phi[3];
    double xx = phi[4], xy = phi[5], yy = phi[6], xz = phi[7], yz = phi[8], zz = phi[9];
    if (m < 0.0)
        return 0;
    if (m == 0.0) {
        if (h0 != 0.0 || h1 != 0.0 || h2 != 0.0)
            return 0;
    } else { /* I_c = I_o - m (c.c 1 - c c^T), c = h / m */
        const double c0 = h0 / m, c1 = h1 / m, c2 = h2 / m;
        const double cc = c0 * c0 + c1 * c1 + c2 * c2;
        xx = xx - m * (cc - c0 * c0);
        yy = yy - m * (cc - c1 * c1);
        zz = zz - m * (cc - c2 * c2);
        xy = xy + m * c0 * c1;
        xz = xz + m * c0 * c2;
        yz = yz + m * c1 * c2;
    }
    double scale = 1.0;
    for (int k = 4; k < 10; ++k)
        scale = fmax(scale, fabs(phi[k]));
    const double shift = 0.5e-9 * scale;
    const double d0 = xx + shift;
    if (!(d0 > 0.0))
        return 0;
    const double l10 = xy / d0, l20 = xz / d0;
    const double d1 = yy + shift - l10 * xy;
    if (!(d1 > 0.0))
        return 0;
    const double l21 = (yz - l20 * xy) / d1;
    const double d2 = zz + shift - l20 * xz - l21 * l21 * d1;
    return d2 > 0.0;
}

/* 1 when the chain inputs pass chain.py's value checks by a margin: every array finite, every screw axis of norm
 * within tolerance / 2 of 1 and |v . w| <= tolerance / 2 max(1, |v|), every body clearly physical. 0 means "not
 * shown valid" (the caller runs its NumPy checks). */
int codesign_inputs_clearly_valid(int samples, int n, const double *restrict A, const double *restrict phi,
                                  const double *restrict q, const double *restrict dq, const double *restrict ddq,
                                  const double *restrict a0, const double *restrict v0, const double *restrict tip,
                                  double tolerance)
{
    const size_t joints = (size_t)samples * n, six = (size_t)samples * 6;
    if (!(all_finite(q, joints) && all_finite(dq, joints) && all_finite(ddq, joints) && all_finite(a0, six)
          && all_finite(v0, six) && all_finite(tip, six) && all_finite(A, 6 * (size_t)n)
          && all_finite(phi, 10 * (size_t)n)))
        return 0;
    const double margin = 0.5 * tolerance;
    for (int i = 0; i < n; ++i) {
        const double *s = A + 6 * i;
        if (fabs(sqrt(s[3] * s[3] + s[4] * s[4] + s[5] * s[5]) - 1.0) > margin)
            return 0;
        const double along = fabs(s[0] * s[3] + s[1] * s[4] + s[2] * s[5]);
        if (along > margin * fmax(1.0, sqrt(s[0] * s[0] + s[1] * s[1] + s[2] * s[2])))
            return 0;
        if (!clearly_physical(phi + 10 * i))
            return 0;
    }
    return 1;
}
