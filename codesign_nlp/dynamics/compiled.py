"""The closed-form recursive differential dynamics compiled to machine code (one loop over samples, in C).

The same equations as the default ``method="closed_form"`` of
:func:`codesign_nlp.dynamics.chain.serial_chain_derivatives` (see the module
docstring of :mod:`codesign_nlp.dynamics.chain` for the formulas: Algorithm 1
and Proposition 2.3.1 of the thesis, eqs. 2.3.30-2.3.34, solved in base-frame
coordinates; the regressor of eq. 2.2.26; the base wrench of eqs.
A.3.16-A.3.17), written in ``codesign_nlp/native/dynamics.c`` and built by
:mod:`codesign_nlp.native`: no Python and no NumPy temporaries in the
per-sample path, and four samples at a time, one in each lane of a SIMD
vector (GCC's vector extensions: each lane runs exactly the scalar recursion
of its sample; the chain's screws and inertial parameters stay scalars). The kernel works on the spatial structure instead of 6x6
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
scalar accumulators. Floating-point reassociation and contraction are
allowed (:data:`codesign_nlp.native.FAST_FLAGS`, no finite-math assumption:
inputs are checked finite by the callers). The NumPy kernel stays the
reference (tests compare to 1e-12).

:func:`inputs_clearly_valid` is the compiled fast path of the callers' value
checks (finite arrays, unit and perpendicular screws, physical inertias): it
passes only inputs that pass those checks by a margin, and anything else
goes to the NumPy checks, which raise the error.

Why C (measured, ``scripts/bench_scaling.py``, ``scripts/bench_startup.py``):
the C kernel is built once in about 3 s and loaded from its cache in about a
millisecond, where numba (the earlier route) cost ~0.5 s of every process's
start-up; the four-lane kernel takes about half the time of the scalar one
(the numba kernel's speed); CasADi AD of the same torques compiled by gcc took 6-7 minutes to
compile and was slower than the NumPy kernel. Where no C compiler exists,
:func:`available` is False and the chain functions fall back to the NumPy
kernel.

Inputs are validated by the callers in :mod:`codesign_nlp.dynamics.chain`;
the functions here take arrays of consistent shapes (made C-contiguous float64).
"""

from __future__ import annotations

import numpy as np

from codesign_nlp import native
from codesign_nlp.exceptions import DynamicsError

__all__ = [
    "available",
    "bodies_clearly_valid",
    "chain_derivatives",
    "chain_inverse_dynamics",
    "inputs_clearly_valid",
]


def available() -> bool:
    """True when the C kernels are built and loaded (:func:`codesign_nlp.native.library`)."""
    return native.library() is not None


def _kernel() -> native.NativeLibrary:
    """The loaded C kernels (the callers checked :func:`available`)."""
    loaded = native.library()
    if loaded is None:
        raise DynamicsError("the compiled kernel is not available (codesign_nlp.native.library() is None)")
    return loaded


def _check_status(status: int, n: int) -> None:
    """The C kernels' return codes: 0 done, -1 out of memory, -2 no joints."""
    if status == -1:
        raise MemoryError(f"the compiled kernel could not allocate its work arrays ({n} joints)")
    if status != 0:
        raise DynamicsError(f"the compiled kernel needs at least one joint, got {n}")


def _inputs(screws, inertias, q, dq, ddq, base_acceleration, base_velocity, tip_wrench) -> list[np.ndarray]:
    """The inputs as C-contiguous float64 arrays (kept alive by the caller during the call)."""
    return [np.ascontiguousarray(a, dtype=float) for a in
            (screws, inertias, q, dq, ddq, base_acceleration, base_velocity, tip_wrench)]


def bodies_clearly_valid(screws, inertias, tolerance) -> bool:
    """:func:`inputs_clearly_valid` of a chain's bodies alone (screws (n, 6), inertias (n, 10); no samples)."""
    screws, inertias = (np.ascontiguousarray(a, dtype=float) for a in (screws, inertias))
    return bool(_kernel().inputs_clearly_valid(0, screws.shape[0], screws.ctypes.data, inertias.ctypes.data,
                                               None, None, None, None, None, None, float(tolerance)))


def inputs_clearly_valid(screws, inertias, q, dq, ddq, a0, v0, tip, tolerance) -> bool:
    """True when the chain inputs pass the value checks of :mod:`codesign_nlp.dynamics.chain` by a margin.

    Every array finite; every screw axis of norm within ``tolerance / 2`` of 1 and ``|v . w| <= tolerance / 2
    max(1, |v|)``; every body's inertia clearly physical (mass > 0, or 0 with a zero first moment; the
    rotational inertia about the centre of mass plus ``0.5e-9 max(1, max|I|)`` positive definite). False
    means "not shown valid": the caller runs its NumPy checks, which raise the error (or accept an input
    within the margin). Shapes are the caller's: screws (n, 6), inertias (n, 10), q/dq/ddq (T, n), the
    six-vectors (T, 6).
    """
    arrays = _inputs(screws, inertias, q, dq, ddq, a0, v0, tip)
    samples, n = arrays[2].shape
    return bool(_kernel().inputs_clearly_valid(samples, n, *(a.ctypes.data for a in arrays), float(tolerance)))


def chain_inverse_dynamics(screws, inertias, q, dq, ddq, base_acceleration, base_velocity, tip_wrench):
    """Joint torques (T, n) [N m] and base wrench (T, 6) [N, N m] by the compiled kernel (Algorithm 1).

    Args are the checked arrays of :func:`codesign_nlp.dynamics.chain.serial_chain_inverse_dynamics`:
    ``inertias`` (n, 10) dynamic parameters, the six-vectors as (T, 6).
    """
    arrays = _inputs(screws, inertias, q, dq, ddq, base_acceleration, base_velocity, tip_wrench)
    samples, n = arrays[2].shape
    tau = np.empty((samples, n))
    base = np.empty((samples, 6))
    _check_status(_kernel().inverse_dynamics(samples, n, *(a.ctypes.data for a in (*arrays, tau, base))), n)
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
    arrays = _inputs(screws, inertias, q, dq, ddq, base_acceleration, base_velocity, tip_wrench)
    samples, n = arrays[2].shape
    out = (
        np.empty((samples, n)), np.empty((samples, n, 9 * n)), np.empty((samples, n, 10 * n)),
        np.empty((samples, n, 6)), np.empty((samples, 6)), np.empty((samples, 6, 9 * n)),
        np.empty((samples, 6, 10 * n)), np.empty((samples, 6, 6)),
    )
    _check_status(_kernel().derivatives(samples, n, *(a.ctypes.data for a in (*arrays, *out))), n)
    return out
