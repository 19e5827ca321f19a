"""Inverse dynamics of a serial chain and its analytic first derivatives.

The core of the thesis (sections 2.2-2.3): Algorithm 1 (recursive
Newton-Euler inverse dynamics in the Kwon-Choi-Park product-of-exponentials
form) and the forward-mode recursive differential dynamics of Proposition
2.3.1, re-derived here (the printed proposition has index slips), plus the
inertial-parameter regressor (eq. 2.2.26) and the wrench the chain exchanges
with its base (appendix A.3.2). Everything is batched over a leading sample
axis ``T`` (no Python loop over samples).

Conventions (identical in every function of this module; see also
``docs/conventions.md``):

* Twists ``V = (v, w)`` [m/s, rad/s], wrenches ``F = (f, m)`` [N, N m]
  (Pinocchio's order; the thesis writes (w, v) and (m, f)).
* Chain: ``n`` joints with screws ``A_i = (p_i x z_i, z_i)`` (unit ``z_i``)
  expressed in the chain's base frame {0} at the zero configuration. Link
  frame {i} coincides with {0} at ``q = 0`` and moves with link i:
  ``T_{i-1,i}(q_i) = exp([A_i] q_i)``, ``T_{0,i} = T_{0,1} ... T_{i-1,i}``.
* Inertial parameters of link i: Pinocchio's dynamic parameters
  ``phi_i = [m, m c_x, m c_y, m c_z, I_xx, I_xy, I_yy, I_xz, I_yz, I_zz]``
  (kg, kg m, kg m^2) expressed in link frame {i}, i.e. in {0} at the zero
  configuration, rotational inertia about the frame origin (not about the
  centre of mass). The spatial inertia is
  ``G_i = [[m 1, -[h]], [[h], I_o]]`` with ``h = m c``.
* Gravity enters as a base acceleration: ``base_acceleration = dV_0/dt -
  (R_0^T g, 0)`` with ``V_0`` the body twist of the base, ``R_0`` the base
  orientation in the world and ``g`` the gravity vector (a fixed base under
  ``g = (0, 0, -9.81)`` has ``base_acceleration = (0, 0, 9.81, 0, 0, 0)``).
* The tip wrench ``F_tip`` is the wrench the environment exerts on link n,
  expressed in link frame {n} (origin and axes of {n}, which is {0} moved by
  ``T_{0,n}(q)``, not an end-effector frame):
  ``tau = ID(q, dq, ddq) - J_n^T F_tip``.
* Design perturbation of joint i: ``A_i <- Ad(exp(eta_i)) A_i`` with
  ``eta_i = (v, w)`` in {0} [m, rad] (thesis eqs. 2.3.28, A.1.3), i.e. the
  joint frame moves by ``T_i <- exp(eta_i) T_i`` (eq. 3.2.7); the link
  inertias stay fixed in their link frames (hence in {0} at ``q = 0``).

Recursion (Algorithm 1), with ``X_i = Ad(T_{i-1,i}^{-1})`` and ``B(F)`` the
matrix with ``ad(V)^T F = B(F) V`` (:func:`codesign_nlp.model.spatial.ad_wrench`)::

    V_i  = X_i V_{i-1} + A_i dq_i
    dV_i = X_i dV_{i-1} + ad(V_i) A_i dq_i + A_i ddq_i
    F_i  = X_{i+1}^T F_{i+1} + G_i dV_i - ad(V_i)^T G_i V_i,  F_{n+1} = -F_tip
    tau_i = A_i^T F_i,      base wrench F_0 = X_1^T F_1 (in {0})

Differential recursion (Prop. 2.3.1, re-derived) for ``P_i = dV_i/dx``,
``Q_i = d(dV_i)/dx``, ``R_i = dF_i/dx``, with ``U_i = X_i V_{i-1}``,
``dU_i = X_i dV_{i-1}``, ``W_i = X_i^T F_i`` and only the non-zero columns
written (``[.]_{eta_i}`` = the 6 columns of ``eta_i``)::

    P_i = X_i P_{i-1} + [ad(U_i) X_i - ad(V_i)]_{eta_i} + [ad(U_i) A_i]_{q_i}
          + [A_i]_{dq_i}
    Q_i = X_i Q_{i-1} - dq_i ad(A_i) P_i
          + [ad(dU_i) X_i - ad(dV_i) - dq_i ad(A_i) ad(V_i)]_{eta_i}
          + [ad(dU_i) A_i]_{q_i} + [ad(V_i) A_i]_{dq_i} + [A_i]_{ddq_i}
    R_i = X_{i+1}^T R_{i+1} + G_i Q_i - (ad(V_i)^T G_i + B(G_i V_i)) P_i
          + [X_{i+1}^T B(F_{i+1}) - B(W_{i+1})]_{eta_{i+1}}
          + [-B(W_{i+1}) A_{i+1}]_{q_{i+1}}
    d tau_i = A_i^T R_i - [F_i^T ad(A_i)]_{eta_i},   d F_0 = R_0 (G_0 = 0)

(``ad(U_i) X_i - ad(V_i) = Ad_i^{-1} ad(V_{i-1}) (1 - Ad_i) - ad(A_i dq_i)``,
the first column block of the thesis's ``P_i^0``.) :func:`serial_chain_derivatives`
with ``method="recursive"`` runs exactly this recursion in the link frames.

The default ``method="closed_form"`` solves the same recursion in closed form
by writing it in base-frame coordinates: with ``C_i = Ad(T_{0,i}^{-1})``,
``Ahat_i = C_i^{-1} A_i`` (the joint screw at the current configuration),
``Vt_i = C_i^{-1} V_i``, ``dVt_i = C_i^{-1} dV_i`` (``Vt_0 = V_0``,
``dVt_0 = base_acceleration``) the recursion telescopes into cumulative sums
over the joints (no loop over joints except the products ``T_{0,i}``)::

    Vt_i = V_0 + sum_{j<=i} Ahat_j dq_j
    dVt_i = dV_0 + sum_{j<=i} (ad(Vt_j) Ahat_j dq_j + Ahat_j ddq_j)
    Ft_i = C_i^T F_i = sum_{k>=i} (Gt_k dVt_k - ad(Vt_k)^T Gt_k Vt_k) - C_n^T F_tip
    tau_i = Ahat_i^T Ft_i,   F_0 = Ft_1,   Gt_k = C_k^T G_k C_k

and, for the column block of joint j (``D_j = C_j^{-1} P_j^0``,
``E_j = C_j^{-1} Q_j^0 + ad(Vt_{j-1}) D_j``, ``K_k = ad(Vt_k)^T Gt_k +
B(Gt_k Vt_k) + Gt_k ad(Vt_k)``, ``Kc_m = sum_{k>=m} K_k``,
``Gc_m = sum_{k>=m} Gt_k``, ``m = max(i, j)``)::

    C_i^T R_i [block j] = -Kc_m D_j + Gc_m E_j + [j > i] Dw_j
    D_j = [ad(Vt_{j-1}) C_{j-1}^{-1} - ad(Vt_j) C_j^{-1},  ad(Vt_{j-1}) Ahat_j,  Ahat_j,  0]
    E_j = [Psi_{j-1} C_{j-1}^{-1} - Psi_j C_j^{-1},  Psi_{j-1} Ahat_j,  2 ad(Vt_{j-1}) Ahat_j,  Ahat_j]
    Dw_j = [B(Ft_j) (C_j^{-1} - C_{j-1}^{-1}),  -B(Ft_j) Ahat_j,  0,  0]
    Psi_k = ad(dVt_k) + ad(Vt_k)^2,   d tau_i = Ahat_i^T C_i^T R_i - [Ft_i^T ad(Ahat_i) C_i^{-1}]_{eta_i}

(``C_{j-1}^{-1} = 1`` and ``Vt_{j-1} = V_0`` for j = 1); the base-wrench
derivative is the row i = 0 of the first line (``m = j``, every ``Dw_j``).

Both methods agree to rounding (tested) and are checked against finite
differences of Pinocchio's ``rnea`` and against CasADi's AD.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import Mapping, Sequence

import numpy as np
import pinocchio as pin

from codesign_nlp.dynamics import compiled
from codesign_nlp.model.design import Design, Frame
from codesign_nlp.exceptions import DesignError, DynamicsError, InputShapeError, InputValueError
from codesign_nlp.model.inertia import inertia_from_parameters
from codesign_nlp.model.spatial import ad, ad_wrench, hat3

__all__ = [
    "ChainBodies",
    "ChainDerivatives",
    "METHODS",
    "auto_method",
    "base_frame_inertias",
    "chain_derivatives",
    "chain_frames",
    "chain_inverse_dynamics",
    "chain_model",
    "joint_frame_inertias",
    "pinocchio_chain_dynamics",
    "serial_chain_derivatives",
    "serial_chain_inverse_dynamics",
    "spatial_inertia_matrix",
]

METHODS = ("closed_form", "compiled", "recursive")

_UNIT_AXIS_TOLERANCE = 1e-6
_COLUMNS_PER_JOINT = 9  # internal layout per joint: eta (6), q, dq, ddq

# ad(V), ad_wrench(F) and hat3(x) are linear in their argument: evaluating them
# as one matrix product with these constant tensors is ~5x faster than
# filling arrays entry by entry (the recursion calls them ~30 times per joint).
_AD_BASIS = ad(np.eye(6)).reshape(6, 36)
_AD_WRENCH_BASIS = ad_wrench(np.eye(6)).reshape(6, 36)
_HAT_BASIS = hat3(np.eye(3)).reshape(3, 9)


def _ad(V: np.ndarray) -> np.ndarray:
    """Batched :func:`codesign_nlp.model.spatial.ad`: (T, 6) -> (T, 6, 6)."""
    return (V @ _AD_BASIS).reshape(V.shape[:-1] + (6, 6))


def _ad_wrench(F: np.ndarray) -> np.ndarray:
    """Batched :func:`codesign_nlp.model.spatial.ad_wrench`: (T, 6) -> (T, 6, 6)."""
    return (F @ _AD_WRENCH_BASIS).reshape(F.shape[:-1] + (6, 6))


def _hat(x: np.ndarray) -> np.ndarray:
    """Batched :func:`codesign_nlp.model.spatial.hat3`: (T, 3) -> (T, 3, 3)."""
    return (x @ _HAT_BASIS).reshape(x.shape[:-1] + (3, 3))


def _momentum_basis() -> np.ndarray:
    """(6, 60) tensor of the linear map V -> K(V) with ``G(phi) V = K(V) phi``.

    ``G V = (m v - h x w, h x v + I_o w)``; with ``I_o w`` written in the
    parameter order ``(I_xx, I_xy, I_yy, I_xz, I_yz, I_zz)``.
    """
    K = np.zeros((6, 6, 10))
    for k, V in enumerate(np.eye(6)):
        v, w = V[:3], V[3:]
        K[k, :3, 0] = v
        K[k, :3, 1:4] = hat3(w)  # -h x w = w x h
        K[k, 3:, 1:4] = -hat3(v)  # h x v = -v x h
        K[k, 3, [4, 5, 7]] = w
        K[k, 4, [5, 6, 8]] = w
        K[k, 5, [7, 8, 9]] = w
    return K.reshape(6, 60)


_MOMENTUM_BASIS = _momentum_basis()
_ROTATIONAL_INDEX = [4, 5, 7, 5, 6, 8, 7, 8, 9]  # phi entries of [[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]]


@dataclass(frozen=True)
class ChainDerivatives:
    """Inverse dynamics of a serial chain and its derivatives (T samples, n joints).

    Jacobian column order (``9n`` columns): ``[eta_1 (6), ..., eta_n (6),
    q_1..q_n, dq_1..dq_n, ddq_1..ddq_n]``; ``eta_i = (v, w)`` [m, rad] is the
    perturbation ``A_i <- Ad(exp(eta_i)) A_i`` in the base frame, at
    ``eta = 0``, inertias held fixed in the link (= base) frames.

    Attributes:
        tau: (T, n) joint torques [N m] (``tau = ID - J_n^T F_tip``).
        jacobian: (T, n, 9n) ``d tau / d(eta, q, dq, ddq)``.
        regressor: (T, n, 10n) ``Y`` with
            ``tau = Y @ inertias.ravel() + tip_jacobian @ F_tip``.
        tip_jacobian: (T, n, 6) ``d tau / d F_tip`` (``= -J_n^T``, body
            Jacobian of link frame {n}).
        base_wrench: (T, 6) wrench (f, m) the base exerts on link 1,
            expressed in the base frame {0} [N, N m]. A floating trunk
            receives ``-base_wrench`` from this chain.
        base_wrench_jacobian: (T, 6, 9n) ``d base_wrench / d(eta, q, dq, ddq)``.
        base_wrench_regressor: (T, 6, 10n) with
            ``base_wrench = Y0 @ inertias.ravel() + base_wrench_tip_jacobian @ F_tip``.
        base_wrench_tip_jacobian: (T, 6, 6) ``d base_wrench / d F_tip``.
    """

    tau: np.ndarray
    jacobian: np.ndarray
    regressor: np.ndarray
    tip_jacobian: np.ndarray
    base_wrench: np.ndarray
    base_wrench_jacobian: np.ndarray
    base_wrench_regressor: np.ndarray
    base_wrench_tip_jacobian: np.ndarray


# ---------------------------------------------------------------------------
# Input checking
# ---------------------------------------------------------------------------
def _finite(name: str, x: np.ndarray) -> np.ndarray:
    if not np.isfinite(x).all():
        raise InputShapeError(f"{name} holds NaN or inf values")
    return x


def _real(name: str, x) -> np.ndarray:
    """``x`` as a float array; strings, complex numbers and objects are refused (never silently cast)."""
    array = np.asarray(x)
    if array.dtype.kind not in "fiu":
        raise InputShapeError(f"{name} must hold real numbers, got dtype {array.dtype}")
    return array.astype(float, copy=False)


def _check_screws(screws, values: bool = True) -> np.ndarray:
    """(n, 6) float screws; with ``values`` also finite, unit axes, linear parts perpendicular to the axes."""
    screws = _real("screws", screws)
    if screws.ndim != 2 or screws.shape[1] != 6 or screws.shape[0] < 1:
        raise InputShapeError(f"screws has shape {screws.shape} but must be (n, 6) with n >= 1")
    return _check_screw_values(screws) if values else screws


def _check_screw_values(screws: np.ndarray) -> np.ndarray:
    _finite("screws", screws)
    norms = np.linalg.norm(screws[:, 3:], axis=1)
    bad = np.flatnonzero(np.abs(norms - 1.0) > _UNIT_AXIS_TOLERANCE)
    if bad.size:
        i = int(bad[0])
        raise InputShapeError(
            f"screws[{i}] has a rotational part of norm {norms[i]:.6g}; "
            "a revolute joint screw needs a unit axis"
        )
    # a revolute screw (v, w) = (-w x p, w): its linear part is perpendicular to its axis
    along = np.abs(np.einsum("ij,ij->i", screws[:, :3], screws[:, 3:]))
    bad = np.flatnonzero(along > _UNIT_AXIS_TOLERANCE * np.maximum(1.0, np.linalg.norm(screws[:, :3], axis=1)))
    if bad.size:
        i = int(bad[0])
        raise InputValueError(
            f"screws[{i}] (joint {i}): linear part {screws[i, :3].tolist()} is not perpendicular to the axis "
            f"{screws[i, 3:].tolist()} (v . w = {along[i]:.3g}); a revolute joint's screw is (-w x p, w)"
        )
    return screws


def _check_inertias(inertias, n: int, values: bool = True) -> np.ndarray:
    """(n, 10) float inertias; with ``values`` also finite and physical (:func:`_check_physical`)."""
    inertias = _real("inertias", inertias)
    if inertias.shape != (n, 10):
        raise InputShapeError(f"inertias has shape {inertias.shape} but screws imply ({n}, 10)")
    return _check_inertia_values(inertias) if values else inertias


def _check_inertia_values(inertias: np.ndarray) -> np.ndarray:
    _finite("inertias", inertias)
    bad = np.flatnonzero(~_physical(inertias))
    if bad.size:  # the first offending body raises its own message
        _check_physical(inertias[bad[0]], int(bad[0]))
    return inertias


def _physical(inertias: np.ndarray) -> np.ndarray:
    """(n,) True where a body passes :func:`_check_physical` (the same tests, batched over the bodies)."""
    mass, h = inertias[:, 0], inertias[:, 1:4]
    rotational = inertias[:, _ROTATIONAL_INDEX].reshape(-1, 3, 3)
    positive = mass > 0.0
    c = h * (positive / np.where(positive, mass, 1.0))[:, None]
    about_com = rotational + (mass * np.einsum("ij,ij->i", c, c))[:, None, None] * -np.eye(3)
    about_com += mass[:, None, None] * c[:, :, None] * c[:, None, :]
    scale = 1e-9 * np.maximum(1.0, np.abs(inertias[:, 4:]).max(axis=1))
    zero_mass_moment = (mass == 0.0) & np.any(h != 0.0, axis=1)
    return (mass >= 0.0) & ~zero_mass_moment & (np.linalg.eigvalsh(about_com)[:, 0] >= -scale)


def _check_physical(phi: np.ndarray, i: int) -> None:
    """Physical consistency of one body's 10 parameters (mass >= 0 with the zero-mass rule of
    :mod:`codesign_nlp.model.inertia`; rotational inertia about the centre of mass positive semi-definite,
    with a tolerance of 1e-9 of the inertia's scale). The triangle inequality is not required here: the
    dynamics is linear in the parameters, and regressor tests pass parameter sets that are not rigid bodies.

    Raises:
        InputValueError: naming ``inertias[i]`` and joint i.
    """
    where = f"inertias[{i}] (joint {i})"
    mass, h = phi[0], phi[1:4]
    if mass < 0.0:
        raise InputValueError(f"{where}: mass {mass:.6g} kg is negative")
    xx, xy, yy, xz, yz, zz = phi[4:]
    rotational = np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])
    if mass == 0.0:
        if np.any(h != 0.0):
            raise InputValueError(f"{where}: zero mass but a non-zero first moment {h.tolist()} kg m")
        about_com = rotational
    else:
        c = h / mass
        about_com = rotational - mass * (np.dot(c, c) * np.eye(3) - np.outer(c, c))  # parallel axis (eq. 2.2.24)
    eigenvalues = np.linalg.eigvalsh(about_com)
    scale = 1e-9 * max(1.0, float(np.abs(rotational).max()))
    if eigenvalues[0] < -scale:
        raise InputValueError(f"{where}: rotational inertia about the centre of mass is not positive semi-definite "
                              f"(eigenvalues {eigenvalues.tolist()} kg m^2)")


def _check_joint_array(name: str, x, n: int, samples: int | None, values: bool = True) -> np.ndarray:
    """(T, n) float joint values; with ``values`` also finite."""
    x = _real(name, x)
    if x.ndim == 1 and x.shape == (n,):
        raise InputShapeError(f"{name} has shape {x.shape}: samples are rows, so one sample of the {n} joints "
                              f"is shape (1, {n}) ({name}[None, :])")
    if x.ndim != 2 or x.shape[1] != n:
        raise InputShapeError(f"{name} has shape {x.shape} but screws imply n = {n} (expected (T, {n}))")
    if samples is not None and x.shape[0] != samples:
        raise InputShapeError(f"{name} has shape {x.shape} but q has {samples} samples (expected ({samples}, {n}))")
    return _finite(name, x) if values else x


def _check_six(name: str, x, samples: int, values: bool = True) -> np.ndarray:
    """(T, 6) float six-vectors (zeros for None, a (6,) vector repeated); with ``values`` also finite."""
    if x is None:
        return np.zeros((samples, 6))
    x = _real(name, x)
    if x.shape != (6,) and x.shape != (samples, 6):
        raise InputShapeError(f"{name} has shape {x.shape} but must be (6,) or ({samples}, 6) (q has {samples} samples)")
    if values:
        _finite(name, x)  # before broadcasting: one six-vector, not T copies
    return np.broadcast_to(x, (samples, 6)) if x.shape == (6,) else x


def _check_motion_inputs(n: int, q, dq, ddq, base_acceleration, base_velocity, tip_wrench, values: bool = True):
    """(T, n) q, dq, ddq and (T, 6) six-vectors of checked shapes; with ``values`` also finite."""
    q = _check_joint_array("q", q, n, None, values)
    samples = q.shape[0]
    dq = _check_joint_array("dq", dq, n, samples, values)
    ddq = _check_joint_array("ddq", ddq, n, samples, values)
    base_acceleration = _check_six("base_acceleration", base_acceleration, samples, values)
    base_velocity = _check_six("base_velocity", base_velocity, samples, values)
    tip_wrench = _check_six("tip_wrench", tip_wrench, samples, values)
    return q, dq, ddq, base_acceleration, base_velocity, tip_wrench


@dataclass(frozen=True, eq=False)
class ChainBodies:
    """A serial chain's joint screws and link inertias, checked once (:meth:`checked`).

    What the dynamics of one design needs apart from the motion: an NLP
    builds it once per design point and chain and evaluates every motion
    (its trial points, its Jacobians, the tasks that share the chain) with
    it, so that the screws' and inertias' checks (unit axes, physical
    consistency: an eigenvalue problem per body) and the spatial inertia
    matrices are not redone on every call (measured on
    planar_2r_three_tasks.toml: the checks took ~150 us of a ~290 us
    :func:`serial_chain_derivatives` call, ~450 calls per solve).

    Attributes:
        screws: (n, 6) joint screws ``A_i = (p_i x z_i, z_i)``, unit ``z_i``.
        inertias: (n, 10) link inertial parameters [kg, kg m, kg m^2]
            (conventions of :func:`serial_chain_derivatives`).
    """

    screws: np.ndarray
    inertias: np.ndarray

    @cached_property
    def spatial_inertias(self) -> np.ndarray:
        """(n, 6, 6) the inertias' :func:`spatial_inertia_matrix` (the NumPy kernels' input; the compiled
        kernel takes the parameters)."""
        return spatial_inertia_matrix(self.inertias)

    @property
    def n_joints(self) -> int:
        return self.screws.shape[0]

    @classmethod
    def checked(cls, screws, inertias) -> ChainBodies:
        """The bodies of screws and inertias that pass the checks of :func:`serial_chain_derivatives`.

        Raises:
            InputShapeError: shapes that do not match, NaN or inf, a screw
                whose rotational part is not unit.
            InputValueError: a screw whose linear part is not perpendicular
                to its axis; a body that is not physically consistent
                (negative mass, rotational inertia about the centre of mass
                not positive semi-definite), naming ``inertias[i]``.
        """
        screws = _check_screws(screws, values=False)
        inertias = _check_inertias(inertias, screws.shape[0], values=False)
        # the compiled pass first (passes clearly valid bodies only); the NumPy checks raise the named error
        if not (compiled.available() and compiled.bodies_clearly_valid(screws, inertias, _UNIT_AXIS_TOLERANCE)):
            _check_screw_values(screws)
            _check_inertia_values(inertias)
        return cls(screws, inertias)


def _check_chain_inputs(screws, inertias, q, dq, ddq, base_acceleration, base_velocity, tip_wrench):
    """The arguments as float arrays of checked shapes and values (the six-vectors as (T, 6)).

    Where the compiled kernel is available the shapes are checked here and the values (finite, unit and
    perpendicular screws, physical inertias) by one compiled pass, :func:`codesign_nlp.dynamics.compiled.inputs_clearly_valid`,
    whose tests are stricter than these by a margin; anything it does not pass gets the NumPy value checks,
    which raise the error naming the argument (or pass an input within the margin).
    """
    fast = compiled.available()
    screws = _check_screws(screws, values=not fast)
    inertias = _check_inertias(inertias, screws.shape[0], values=not fast)
    motion = _check_motion_inputs(screws.shape[0], q, dq, ddq, base_acceleration, base_velocity, tip_wrench,
                                  values=not fast)
    if not fast:
        return (screws, inertias, *motion)
    arrays = tuple(np.ascontiguousarray(a) for a in (screws, inertias, *motion))
    if not compiled.inputs_clearly_valid(*arrays, _UNIT_AXIS_TOLERANCE):
        _check_screw_values(arrays[0])
        _check_inertia_values(arrays[1])
        for name, x in zip(("q", "dq", "ddq", "base_acceleration", "base_velocity", "tip_wrench"), arrays[2:]):
            _finite(name, x)
    return arrays


# ---------------------------------------------------------------------------
# Spatial building blocks (batched)
# ---------------------------------------------------------------------------
def spatial_inertia_matrix(phi: np.ndarray) -> np.ndarray:
    """6x6 spatial inertia ``G`` of dynamic parameters, (v, w) order.

    Args:
        phi: (..., 10) ``[m, h_x, h_y, h_z, I_xx, I_xy, I_yy, I_xz, I_yz,
            I_zz]`` with ``h = m c`` [kg m] and the rotational inertia about
            the frame origin [kg m^2].

    Returns:
        (..., 6, 6) ``G = [[m 1, -[h]], [[h], I_o]]`` so that the momentum
        of a body with twist ``V`` is ``G V`` (thesis eq. 2.2.24, reordered;
        equals ``pin.Inertia.matrix()``).
    """
    phi = np.asarray(phi, dtype=float)
    G = np.zeros(phi.shape[:-1] + (6, 6))
    m = phi[..., 0]
    for k in range(3):
        G[..., k, k] = m
    H = hat3(phi[..., 1:4])
    G[..., :3, 3:] = -H
    G[..., 3:, :3] = H
    Ixx, Ixy, Iyy, Ixz, Iyz, Izz = (phi[..., 4 + k] for k in range(6))
    G[..., 3, 3], G[..., 3, 4], G[..., 3, 5] = Ixx, Ixy, Ixz
    G[..., 4, 3], G[..., 4, 4], G[..., 4, 5] = Ixy, Iyy, Iyz
    G[..., 5, 3], G[..., 5, 4], G[..., 5, 5] = Ixz, Iyz, Izz
    return G


def _momentum_regressor(V: np.ndarray) -> np.ndarray:
    """(..., 6, 10) matrix ``K(V)`` with ``G(phi) V = K(V) phi``."""
    return (V @ _MOMENTUM_BASIS).reshape(V.shape[:-1] + (6, 10))


def _body_regressor(V: np.ndarray, dV: np.ndarray) -> np.ndarray:
    """(..., 6, 10) ``Yb`` with ``G dV - ad(V)^T G V = Yb phi`` (eq. 2.2.20)."""
    return _momentum_regressor(dV) - np.swapaxes(_ad(V), -1, -2) @ _momentum_regressor(V)


def _joint_transforms(screws: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rotation (T, n, 3, 3) and translation (T, n, 3) of ``exp([A_i] q_i)``.

    Rodrigues for unit axes (thesis eq. 2.1.8): ``R = 1 + sin q [w] +
    (1 - cos q) [w]^2``, ``p = (q 1 + (1 - cos q) [w] + (q - sin q) [w]^2) v``.
    """
    v, w = screws[:, :3], screws[:, 3:]
    W = _hat(w)  # (n, 3, 3)
    W2 = W @ W
    s = np.sin(q)
    c = 1.0 - np.cos(q)
    R = np.eye(3) + s[..., None, None] * W + c[..., None, None] * W2
    Wv = np.einsum("nij,nj->ni", W, v)
    W2v = np.einsum("nij,nj->ni", W2, v)
    p = q[..., None] * v + c[..., None] * Wv + (q - s)[..., None] * W2v
    return R, p


def _joint_adjoints(screws: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``X_i = Ad(T_{i-1,i}^-1)`` and ``X_i^T``, each (T, n, 6, 6).

    With ``T_{i-1,i} = (R, p)``: ``X = [[R^T, ([p]R)^T], [0, R^T]]`` and
    ``X^T = [[R, 0], [[p]R, R]]`` (``X^T`` maps wrenches of {i} to {i-1}).
    """
    R, p = _joint_transforms(screws, q)
    PR = _hat(p) @ R
    Xt = np.zeros(R.shape[:-2] + (6, 6))
    Xt[..., :3, :3] = R
    Xt[..., 3:, 3:] = R
    Xt[..., 3:, :3] = PR
    return np.ascontiguousarray(np.swapaxes(Xt, -1, -2)), Xt


def _link_poses(screws: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rotation (T, n, 3, 3) and translation (T, n, 3) of ``T_{0,i}(q)``."""
    R, p = _joint_transforms(screws, q)
    R0, p0 = np.empty_like(R), np.empty_like(p)
    R0[:, 0], p0[:, 0] = R[:, 0], p[:, 0]
    for i in range(1, R.shape[1]):
        R0[:, i] = R0[:, i - 1] @ R[:, i]
        p0[:, i] = _matvec(R0[:, i - 1], p[:, i]) + p0[:, i - 1]
    return R0, p0


def chain_frames(screws: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Link poses ``T_{0,i}(q) = exp([A_1] q_1) ... exp([A_i] q_i)`` (eq. A.3.11).

    Args:
        screws: (n, 6) screws (v, w) in the base frame at q = 0, unit axes.
        q: (T, n) joint angles [rad].

    Returns:
        (T, n, 4, 4) pose of link frame {i} in the base frame {0}. The pose
        of a frame rigidly attached to link i with zero-configuration pose
        ``M`` (e.g. a joint frame or the tool) is ``T_{0,i}(q) @ M``.

    Raises:
        InputShapeError: bad shapes, NaN, non-unit screw axis.
    """
    screws = _check_screws(screws)
    q = _check_joint_array("q", q, screws.shape[0], None)
    R0, p0 = _link_poses(screws, q)
    out = np.zeros(R0.shape[:-2] + (4, 4))
    out[..., :3, :3] = R0
    out[..., :3, 3] = p0
    out[..., 3, 3] = 1.0
    return out


def _matvec(M: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Batched matrix-vector product ``M @ x`` over the leading axes."""
    return (M @ x[..., None])[..., 0]


def _reverse_cumsum(x: np.ndarray) -> np.ndarray:
    """In place: ``x[:, i] <- sum_{k >= i} x[:, k]`` along the joint axis 1."""
    for i in range(x.shape[1] - 2, -1, -1):
        x[:, i] += x[:, i + 1]
    return x


def _joint_blocks(x: np.ndarray) -> np.ndarray:
    """(T, n, r, c) per-joint column blocks -> (T, r, n c), joint-major columns."""
    samples, n, rows, cols = x.shape
    return x.transpose(0, 2, 1, 3).reshape(samples, rows, n * cols)


def _block_mask(n: int, cols: int, relation=np.less_equal) -> np.ndarray:
    """(n, n cols) boolean: row i is True on the column blocks of the joints j
    with ``relation(j, i)`` (default ``j <= i``)."""
    joints = np.arange(n)
    return np.repeat(relation(joints[None, :], joints[:, None]), cols, axis=1)


# ---------------------------------------------------------------------------
# Closed form in base-frame coordinates (default method)
# ---------------------------------------------------------------------------
@dataclass(frozen=True)
class _BaseFrameKinematics:
    """Kinematics in base-frame coordinates, all (T, n, ...) unless noted.

    ``Cinv = Ad(T_{0,i})``, ``Ct = Ad(T_{0,i}^-1)^T`` (maps wrenches of {i}
    to {0}), ``Ahat = Cinv A`` (screws at the current configuration),
    ``Vt = Cinv V``, ``dVt = Cinv dV``, ``adV = ad(Vt)``; ``*_ext`` arrays
    (T, n+1, ...) put the base (index 0, ``Cinv = 1``) in front of the links.
    """

    Cinv_ext: np.ndarray
    Ct: np.ndarray
    Ahat: np.ndarray
    V_ext: np.ndarray
    dV_ext: np.ndarray
    adV_ext: np.ndarray

    @property
    def Cinv(self) -> np.ndarray:
        return self.Cinv_ext[:, 1:]

    @property
    def Vt(self) -> np.ndarray:
        return self.V_ext[:, 1:]

    @property
    def dVt(self) -> np.ndarray:
        return self.dV_ext[:, 1:]


def _base_frame_kinematics(screws, q, dq, ddq, base_acceleration, base_velocity) -> _BaseFrameKinematics:
    """Link twists and accelerations by cumulative sums (Algorithm 1, lines 3-7)."""
    samples, n = q.shape
    R0, p0 = _link_poses(screws, q)
    PR = _hat(p0) @ R0
    Cinv_ext = np.zeros((samples, n + 1, 6, 6))
    Cinv_ext[:, 0] = np.eye(6)
    Cinv = Cinv_ext[:, 1:]
    Cinv[..., :3, :3] = R0
    Cinv[..., 3:, 3:] = R0
    Cinv[..., :3, 3:] = PR
    Ct = np.zeros((samples, n, 6, 6))
    Ct[..., :3, :3] = R0
    Ct[..., 3:, 3:] = R0
    Ct[..., 3:, :3] = PR
    Ahat = _matvec(Cinv, screws)
    V_ext = np.empty((samples, n + 1, 6))
    V_ext[:, 0] = base_velocity
    np.cumsum(Ahat * dq[..., None], axis=1, out=V_ext[:, 1:])
    V_ext[:, 1:] += base_velocity[:, None]
    adV_ext = _ad(V_ext)
    dV_ext = np.empty_like(V_ext)
    dV_ext[:, 0] = base_acceleration
    np.cumsum(_matvec(adV_ext[:, 1:], Ahat) * dq[..., None] + Ahat * ddq[..., None], axis=1, out=dV_ext[:, 1:])
    dV_ext[:, 1:] += base_acceleration[:, None]
    return _BaseFrameKinematics(Cinv_ext, Ct, Ahat, V_ext, dV_ext, adV_ext)


def _base_frame_wrenches(inertia_matrices, kin: _BaseFrameKinematics, tip_wrench):
    """Link wrenches in base coordinates (Algorithm 1, lines 9-12).

    Returns:
        ``(Gt, B_momentum, Ft)``: (T, n, 6, 6) inertias ``Gt = C^T G C`` in
        base coordinates, (T, n, 6, 6) ``B(Gt Vt)`` and (T, n, 6)
        ``Ft_i = C_i^T F_i`` (``Ft_1`` is the base wrench).
    """
    Gt = kin.Ct @ inertia_matrices @ np.swapaxes(kin.Ct, -1, -2)
    B_momentum = _ad_wrench(_matvec(Gt, kin.Vt))
    net = _matvec(Gt, kin.dVt) - _matvec(B_momentum, kin.Vt)  # ad(V)^T G V = B(G V) V
    Ft = _reverse_cumsum(net) - _matvec(kin.Ct[:, -1], tip_wrench)[:, None]
    return Gt, B_momentum, Ft


def _closed_form_twist_columns(kin: _BaseFrameKinematics) -> tuple[np.ndarray, np.ndarray]:
    """Blocks ``-[D_j; E_j]`` (module docstring) of every joint j.

    With ``S_k = [ad(Vt_k); Psi_k]`` (12 x 6, k = base, 1..n): eta columns
    ``S_j C_j^-1 - S_{j-1} C_{j-1}^-1``, q column ``-S_{j-1} Ahat_j``, dq column
    ``-[Ahat_j; 2 ad(Vt_{j-1}) Ahat_j]``, ddq column ``-[0; Ahat_j]``.

    Returns:
        ``(Z_eta, Z_motion)``: (T, n, 12, 6) eta columns and (T, n, 12, 3)
        (q, dq, ddq) columns.
    """
    samples, n = kin.Ahat.shape[:2]
    S = np.empty((samples, n + 1, 12, 6))
    adV = kin.adV_ext
    S[:, :, :6] = adV
    np.matmul(adV, adV, out=S[:, :, 6:])
    S[:, :, 6:] += _ad(kin.dV_ext)
    SC = S @ kin.Cinv_ext
    Z_eta = SC[:, 1:] - SC[:, :-1]
    Z_motion = np.empty((samples, n, 12, 3))
    np.negative((S[:, :-1] @ kin.Ahat[..., None])[..., 0], out=Z_motion[..., 0])
    np.negative(kin.Ahat, out=Z_motion[..., :6, 1])
    np.multiply(Z_motion[..., :6, 0], 2.0, out=Z_motion[..., 6:, 1])  # -2 ad(Vt_{j-1}) Ahat_j
    Z_motion[..., :6, 2] = 0.0
    np.negative(kin.Ahat, out=Z_motion[..., 6:, 2])
    return Z_eta, Z_motion


def _closed_form_jacobians(kin: _BaseFrameKinematics, Gt, B_momentum, Ft):
    """``d tau/dx`` (T, n, 9n) and ``d F_0/dx`` (T, 6, 9n), public column order.

    ``KG_m = [Kc_m, -Gc_m]`` (6 x 12) and ``Z_j = -[D_j; E_j]`` give
    ``C_m^T R_m [block j] = KG_m Z_j (+ Dw_j if j > m)`` with ``m = max(i, j)``:
    ``Gamma_j = KG_j Z_j + Dw_j`` is the base-wrench block j and
    ``Ahat_i^T Gamma_j`` the torque block (i, j > i); for ``j <= i`` the torque
    block is ``(Ahat_i^T KG_i) Z_j``.
    """
    samples, n = kin.Ahat.shape[:2]
    Z_eta, Z_motion = _closed_form_twist_columns(kin)
    adV = kin.adV_ext[:, 1:]
    KG = np.empty((samples, n, 6, 12))
    np.matmul(np.swapaxes(adV, -1, -2), Gt, out=KG[..., :6])
    KG[..., :6] += B_momentum
    KG[..., :6] += Gt @ adV
    np.negative(Gt, out=KG[..., 6:])
    KG = _reverse_cumsum(KG)
    BF = _ad_wrench(Ft)
    BF_Ahat = _matvec(BF, kin.Ahat)
    Gamma_eta = KG @ Z_eta
    Gamma_eta += BF @ kin.Cinv - BF @ kin.Cinv_ext[:, :-1]
    Gamma_motion = KG @ Z_motion
    Gamma_motion[..., 0] -= BF_Ahat
    # public column order: [eta_1 .. eta_n | q_1 .. q_n | dq_1 .. | ddq_1 ..]
    base_jac = np.concatenate(
        [
            Gamma_eta.transpose(0, 2, 1, 3).reshape(samples, 6, 6 * n),
            Gamma_motion.transpose(0, 2, 3, 1).reshape(samples, 6, 3 * n),
        ],
        axis=2,
    )
    Z_all = np.concatenate(
        [
            Z_eta.transpose(0, 2, 1, 3).reshape(samples, 12, 6 * n),
            Z_motion.transpose(0, 2, 3, 1).reshape(samples, 12, 3 * n),
        ],
        axis=2,
    )
    lower = (kin.Ahat[..., None, :] @ KG)[..., 0, :] @ Z_all  # rows i, columns of joints j <= i
    upper = kin.Ahat @ base_jac  # rows i, columns of joints j > i
    joints = np.arange(n)
    mask = joints[None, :] <= joints[:, None]
    tau_jac = np.where(np.concatenate([np.repeat(mask, 6, axis=1), np.tile(mask, 3)], axis=1), lower, upper)
    own_eta = (BF_Ahat[..., None, :] @ kin.Cinv)[..., 0, :]  # Ft_i^T ad(Ahat_i) C_i^-1
    tau_jac[:, :, : 6 * n].reshape(samples, n, n, 6)[:, joints, joints] -= own_eta
    return tau_jac, base_jac


# ---------------------------------------------------------------------------
# Link-frame recursion (Prop. 2.3.1 re-derived, method="recursive")
# ---------------------------------------------------------------------------
@dataclass(frozen=True)
class _Kinematics:
    """Quantities of the forward and backward recursions, all (T, n, ...).

    ``U_i = X_i V_{i-1}`` and ``dU_i = X_i dV_{i-1}`` are the parent's twist
    and acceleration seen in {i}; ``adV = ad(V_i)``; ``GV = G_i V_i``.
    """

    X: np.ndarray  # Ad(T_{i-1,i}^-1)
    Xt: np.ndarray  # Ad(T_{i-1,i}^-1)^T (maps wrenches of {i} to {i-1})
    U: np.ndarray
    dU: np.ndarray
    V: np.ndarray  # link twists
    dV: np.ndarray  # link accelerations, gravity included
    adV: np.ndarray
    GV: np.ndarray


def _forward_kinematics(screws, inertia_matrices, q, dq, ddq, base_acceleration, base_velocity) -> _Kinematics:
    """Forward recursion of Algorithm 1 (lines 3-7)."""
    X, Xt = _joint_adjoints(screws, q)
    samples, n = q.shape
    U, dU = np.empty((samples, n, 6)), np.empty((samples, n, 6))
    V_all, dV_all = np.empty((samples, n, 6)), np.empty((samples, n, 6))
    V, dV = base_velocity, base_acceleration
    adA_T = np.swapaxes(_ad(screws), -1, -2)
    for i, A in enumerate(screws):
        U[:, i] = _matvec(X[:, i], V)
        dU[:, i] = _matvec(X[:, i], dV)
        V = U[:, i] + dq[:, i, None] * A
        # ad(V_i) A_i dq_i = -ad(A_i) V_i dq_i
        dV = dU[:, i] - dq[:, i, None] * (V @ adA_T[i]) + ddq[:, i, None] * A
        V_all[:, i], dV_all[:, i] = V, dV
    GV = _matvec(inertia_matrices, V_all)
    return _Kinematics(X, Xt, U, dU, V_all, dV_all, _ad(V_all), GV)


def _backward_wrenches(screws, inertia_matrices, kin: _Kinematics, tip_wrench):
    """Backward recursion of Algorithm 1 (lines 9-12).

    Returns:
        ``(F, F_0)``: (T, n, 6) wrench on link i from link i-1 in {i}, and
        (T, 6) wrench on link 1 from the base in {0}.
    """
    n = len(screws)
    # G dV - ad(V)^T G V
    net = _matvec(inertia_matrices, kin.dV) - _matvec(np.swapaxes(kin.adV, -1, -2), kin.GV)
    F_all = np.empty_like(net)
    F = -tip_wrench
    for i in range(n - 1, -1, -1):
        if i < n - 1:
            F = _matvec(kin.Xt[:, i + 1], F)
        F = F + net[:, i]
        F_all[:, i] = F
    return F_all, _matvec(kin.Xt[:, 0], F_all[:, 0])


def _new_twist_columns(screws, dq, ddq, kin: _Kinematics) -> tuple[np.ndarray, np.ndarray]:
    """Columns of joint i in ``Z_i = [P_i; Q_i]`` and the propagators, all joints at once.

    Returns:
        ``(Z0, N)``: (T, n, 12, 9) blocks ``[P_i^0; Q_i^0 - dq_i ad(A_i)
        P_i^0]`` with per-joint columns ``eta_i (6), q_i, dq_i, ddq_i``
        (module docstring; ``ad(A_i) A_i = 0`` and ``ad(U) A = -ad(A) U``
        are used) and (T, n, 12, 12) ``N_i = [[X_i, 0], [-dq_i ad(A_i) X_i,
        X_i]]`` with ``Z_i = [N_i Z_{i-1}, Z0_i]``.
    """
    samples, n = dq.shape
    adA = _ad(screws)  # (n, 6, 6)
    A_col = screws[:, :, None]
    qd_adA = dq[..., None, None] * adA  # (T, n, 6, 6)
    X_minus_1 = kin.X - np.eye(6)
    adU = _ad(kin.U)
    # Q^0 - dq ad(A) P^0 uses ad(dU) - dq ad(A) ad(U) on the eta and q columns
    lower = _ad(kin.dU) - qd_adA @ adU
    Z0 = np.empty((samples, n, 12, _COLUMNS_PER_JOINT))
    np.subtract(adU @ X_minus_1, qd_adA, out=Z0[..., :6, :6])
    np.matmul(adU, A_col, out=Z0[..., :6, 6:7])
    Z0[..., :6, 7] = screws
    Z0[..., :6, 8] = 0.0
    Z0[..., 6:, :6] = lower @ X_minus_1 - (kin.adV - qd_adA) @ qd_adA - ddq[..., None, None] * adA
    np.matmul(lower, A_col, out=Z0[..., 6:, 6:7])
    np.matmul(kin.adV, A_col, out=Z0[..., 6:, 7:8])
    Z0[..., 6:, 8] = screws
    N = np.empty((samples, n, 12, 12))
    N[..., :6, :6] = kin.X
    N[..., 6:, 6:] = kin.X
    N[..., :6, 6:] = 0.0
    np.matmul(-qd_adA, kin.X, out=N[..., 6:, :6])
    return Z0, N


def _twist_derivatives(screws, dq, ddq, kin: _Kinematics) -> np.ndarray:
    """``Z_i = [P_i; Q_i] = d[V_i; dV_i]/dx`` for every link, (T, n, 12, 9n).

    Columns in per-joint layout ``[eta_j (6), q_j, dq_j, ddq_j]``; only the
    columns of joints ``j <= i`` of ``Z[:, i]`` are filled (the others are
    zero and left uninitialised): ``Z_i = [N_i Z_{i-1}, Z0_i]`` (see
    :func:`_new_twist_columns` and the module docstring).
    """
    samples, n = dq.shape
    c = _COLUMNS_PER_JOINT
    Z0, N = _new_twist_columns(screws, dq, ddq, kin)
    Z = np.empty((samples, n, 12, c * n))
    joints = np.arange(n)
    Z.reshape(samples, n, 12, n, c)[:, joints, :, joints, :] = np.moveaxis(Z0, 1, 0)
    for i in range(1, n):
        np.matmul(N[:, i], Z[:, i - 1, :, : c * i], out=Z[:, i, :, : c * i])
    return Z


def _wrench_design_columns(screws, kin: _Kinematics, F_all):
    """Derivatives of ``W_j = X_j^T F_j`` (link j's wrench seen from {j-1}).

    d W_j / d eta_j = ``B(W_j) (X_j^-1 - 1) = X_j^T B(F_j) - B(W_j)`` (by
    ``B(X^T F) = X^T B(F) X``), d W_j / d q_j = ``-B(W_j) A_j``.

    Returns:
        (T, n, 6, 7) columns ``[eta_j (6), q_j]`` of every joint j.
    """
    B_W = _ad_wrench(_matvec(kin.Xt, F_all))
    out = np.empty(B_W.shape[:-2] + (6, 7))
    np.subtract(kin.Xt @ _ad_wrench(F_all), B_W, out=out[..., :6])
    np.matmul(-B_W, screws[:, :, None], out=out[..., 6:])
    return out


def _wrench_derivatives(screws, inertia_matrices, kin: _Kinematics, Z, F_all):
    """Backward differential recursion ``R_i = dF_i/dx``.

    ``R_i = X_{i+1}^T R_{i+1} + [eta_{i+1}, q_{i+1} columns of W_{i+1}]
    + [-M_i, G_i] Z_i`` with ``M_i = ad(V_i)^T G_i + B(G_i V_i)``.

    Returns:
        ``(d tau/dx, dF_0/dx)``: (T, n, 9n) and (T, 6, 9n), per-joint layout.
    """
    samples, n = kin.V.shape[:2]
    c = _COLUMNS_PER_JOINT
    design_cols = _wrench_design_columns(screws, kin, F_all)
    H = np.empty((samples, n, 6, 12))  # [-M_i, G_i]
    np.negative(np.swapaxes(kin.adV, -1, -2) @ inertia_matrices + _ad_wrench(kin.GV), out=H[..., :6])
    H[..., 6:] = inertia_matrices
    eta_tau = -(F_all[..., None, :] @ _ad(screws))[..., 0, :]  # -F_i^T ad(A_i)
    tau_jac = np.empty((samples, n, c * n))
    R = np.zeros((samples, 6, c * n))
    for i in range(n - 1, -1, -1):
        width = c * (i + 1)
        if i < n - 1:
            R = kin.Xt[:, i + 1] @ R
            R[:, :, width : width + 7] += design_cols[:, i + 1]
        R[:, :, :width] += H[:, i] @ Z[:, i, :, :width]
        np.matmul(screws[i], R, out=tau_jac[:, i])
        tau_jac[:, i, c * i : c * i + 6] += eta_tau[:, i]
    base_jac = kin.Xt[:, 0] @ R
    base_jac[:, :, :7] += design_cols[:, 0]
    return tau_jac, base_jac


def _regressors(kin: _BaseFrameKinematics):
    """Regressors and tip Jacobians (eq. 2.2.26) from base-frame kinematics.

    With ``Yb_j`` the body regressor of link j (``G_j dV_j - ad(V_j)^T G_j
    V_j = Yb_j phi_j``, body-frame V) and ``Yt_j = C_j^T Yb_j``:
    ``tau_i = sum_{j>=i} Ahat_i^T Yt_j phi_j - Ahat_i^T C_n^T F_tip`` and
    ``F_0 = sum_j Yt_j phi_j - C_n^T F_tip``.

    Returns:
        ``(Y, tip_jacobian, Y_0, base_tip_jacobian)``: (T, n, 10n),
        (T, n, 6), (T, 6, 10n), (T, 6, 6).
    """
    n = kin.Ahat.shape[1]
    C = np.swapaxes(kin.Ct, -1, -2)
    Yt = kin.Ct @ _body_regressor(_matvec(C, kin.Vt), _matvec(C, kin.dVt))
    Y0 = _joint_blocks(Yt)
    Y = np.where(_block_mask(n, 10, np.greater_equal), kin.Ahat @ Y0, 0.0)
    Ct_tip = kin.Ct[:, -1]
    return Y, -(kin.Ahat @ Ct_tip), Y0, -Ct_tip


def _public_column_order(n: int) -> np.ndarray:
    """Index map from per-joint layout [eta_i, q_i, dq_i, ddq_i]_i to [eta, q, dq, ddq]."""
    c = _COLUMNS_PER_JOINT
    joints = np.arange(n) * c
    eta = (joints[:, None] + np.arange(6)).ravel()
    return np.concatenate([eta, joints + 6, joints + 7, joints + 8])


def serial_chain_inverse_dynamics(
    screws: np.ndarray,
    inertias: np.ndarray,
    q: np.ndarray,
    dq: np.ndarray,
    ddq: np.ndarray,
    base_acceleration: np.ndarray,
    base_velocity: np.ndarray | None = None,
    tip_wrench: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Joint torques and base wrench only (Algorithm 1), no derivatives.

    Same arguments, conventions and errors as :func:`serial_chain_derivatives`;
    runs the compiled kernel (:mod:`codesign_nlp.dynamics.compiled`) where
    it is available, else the NumPy closed form.

    Returns:
        ``(tau, base_wrench)``: (T, n) [N m] and (T, 6) [N, N m] (wrench the
        base exerts on link 1, in the base frame).
    """
    screws, inertias, q, dq, ddq, a0, v0, tip = _check_chain_inputs(
        screws, inertias, q, dq, ddq, base_acceleration, base_velocity, tip_wrench
    )
    return _inverse_dynamics(ChainBodies(screws, inertias), q, dq, ddq, a0, v0, tip)


def chain_inverse_dynamics(
    bodies: ChainBodies,
    q: np.ndarray,
    dq: np.ndarray,
    ddq: np.ndarray,
    base_acceleration: np.ndarray,
    base_velocity: np.ndarray | None = None,
    tip_wrench: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`serial_chain_inverse_dynamics` of checked bodies (only the motion arguments are checked here).

    Returns:
        ``(tau, base_wrench)``: (T, n) [N m] and (T, 6) [N, N m].
    """
    q, dq, ddq, a0, v0, tip = _check_motion_inputs(
        bodies.n_joints, q, dq, ddq, base_acceleration, base_velocity, tip_wrench
    )
    return _inverse_dynamics(bodies, q, dq, ddq, a0, v0, tip)


def _inverse_dynamics(bodies: ChainBodies, q, dq, ddq, a0, v0, tip) -> tuple[np.ndarray, np.ndarray]:
    """``(tau, base_wrench)`` of checked bodies and checked (T, n) / (T, 6) motion arrays."""
    if compiled.available():
        return compiled.chain_inverse_dynamics(bodies.screws, bodies.inertias, q, dq, ddq, a0, v0, tip)
    kin = _base_frame_kinematics(bodies.screws, q, dq, ddq, a0, v0)
    _, _, Ft = _base_frame_wrenches(bodies.spatial_inertias, kin, tip)
    return np.einsum("tni,tni->tn", kin.Ahat, Ft), Ft[:, 0].copy()


def serial_chain_derivatives(
    screws: np.ndarray,
    inertias: np.ndarray,
    q: np.ndarray,
    dq: np.ndarray,
    ddq: np.ndarray,
    base_acceleration: np.ndarray,
    base_velocity: np.ndarray | None = None,
    tip_wrench: np.ndarray | None = None,
    *,
    method: str = "auto",
) -> ChainDerivatives:
    """Inverse dynamics of a serial chain with analytic first derivatives.

    Algorithm 1 and Proposition 2.3.1 of the thesis (eqs. 2.3.30-2.3.34,
    re-derived; see the module docstring for both forms of the recursion),
    the regressor of eq. 2.2.26 and the base wrench of appendix A.3.2
    (eqs. A.3.16-A.3.17), batched over T samples.

    Conventions:
        * Twists (v, w) [m/s, rad/s], wrenches (f, m) [N, N m].
        * ``screws[i] = A_i = (p_i x z_i, z_i)``, unit ``z_i``, in the chain's
          base frame {0} at q = 0; link frame {i} coincides with {0} at q = 0
          and ``T_{i-1,i} = exp([A_i] q_i)``.
        * ``inertias[i]`` = Pinocchio dynamic parameters ``[m, m c_x, m c_y,
          m c_z, I_xx, I_xy, I_yy, I_xz, I_yz, I_zz]`` of link i in {i} (= {0}
          at q = 0), rotational inertia about the origin of {i}.
        * ``base_acceleration = dV_0/dt - (R_0^T g, 0)`` (gravity as a base
          acceleration; fixed base, g = (0, 0, -9.81): (0, 0, 9.81, 0, 0, 0)).
        * ``base_velocity = V_0`` body twist of the base in {0}.
        * ``tip_wrench`` = wrench (f, m) exerted by the environment on link n,
          expressed in link frame {n}: ``tau = ID - J_n^T F_tip``.
        * Jacobian columns ``[eta_1, ..., eta_n (6 each), q (n), dq (n),
          ddq (n)]``; ``eta_i`` = (v, w) in {0}, perturbation
          ``A_i <- Ad(exp(eta_i)) A_i`` (joint frame ``T_i <- exp(eta_i)
          T_i``) evaluated at eta = 0, inertias held fixed in {i}.

    Args:
        screws: (n, 6) joint screws.
        inertias: (n, 10) link inertial parameters [kg, kg m, kg m^2].
        q: (T, n) joint angles [rad].
        dq: (T, n) joint velocities [rad/s].
        ddq: (T, n) joint accelerations [rad/s^2].
        base_acceleration: (6,) or (T, 6) [m/s^2, rad/s^2].
        base_velocity: (6,) or (T, 6) [m/s, rad/s]; default zero.
        tip_wrench: (6,) or (T, 6) [N, N m]; default zero.
        method: ``"closed_form"`` (the differential recursion solved by
            cumulative sums in base coordinates, no loop over joints, batched
            NumPy: the reference), ``"compiled"`` (the same closed form
            compiled to C, :mod:`codesign_nlp.dynamics.compiled`),
            ``"recursive"`` (the link-frame recursion of Prop. 2.3.1, one loop
            over the joints) or ``"auto"`` (default: :func:`auto_method`,
            ``"compiled"`` where the C kernel is available, else ``"closed_form"``).
            Same results to rounding.

    Returns:
        A :class:`ChainDerivatives` (shapes documented there).

    Raises:
        InputShapeError: shapes that do not match (the message names the
            argument), NaN or inf, a screw whose rotational part is not unit.
        DynamicsError: unknown ``method``, or ``"compiled"`` without the C kernel.
    """
    method = _resolved_method(method)
    screws, inertias, q, dq, ddq, a0, v0, tip = _check_chain_inputs(
        screws, inertias, q, dq, ddq, base_acceleration, base_velocity, tip_wrench
    )
    return _derivatives(ChainBodies(screws, inertias), q, dq, ddq, a0, v0, tip, method)


def auto_method() -> str:
    """What ``method="auto"`` runs: ``"compiled"`` where the C kernel is available, else ``"closed_form"``."""
    return "compiled" if compiled.available() else "closed_form"


def _resolved_method(method: str) -> str:
    """``method`` with ``"auto"`` resolved (:func:`auto_method`); DynamicsError for an unknown or unavailable one."""
    method = auto_method() if method == "auto" else method
    if method not in METHODS:
        raise DynamicsError(f"method must be one of {METHODS + ('auto',)}, got {method!r}")
    if method == "compiled" and not compiled.available():
        raise DynamicsError("method 'compiled' needs the C kernel, which could not be built (a C compiler: see "
                            "codesign_nlp.native); use 'closed_form'")
    return method


def chain_derivatives(
    bodies: ChainBodies,
    q: np.ndarray,
    dq: np.ndarray,
    ddq: np.ndarray,
    base_acceleration: np.ndarray,
    base_velocity: np.ndarray | None = None,
    tip_wrench: np.ndarray | None = None,
    *,
    method: str = "auto",
) -> ChainDerivatives:
    """:func:`serial_chain_derivatives` of checked bodies (only the motion arguments are checked here).

    Returns:
        A :class:`ChainDerivatives`.

    Raises:
        InputShapeError: motion arrays that do not match the bodies, NaN or inf.
        DynamicsError: unknown ``method``, or ``"compiled"`` without the C kernel.
    """
    method = _resolved_method(method)
    q, dq, ddq, a0, v0, tip = _check_motion_inputs(
        bodies.n_joints, q, dq, ddq, base_acceleration, base_velocity, tip_wrench
    )
    return _derivatives(bodies, q, dq, ddq, a0, v0, tip, method)


def _derivatives(bodies: ChainBodies, q, dq, ddq, a0, v0, tip, method: str) -> ChainDerivatives:
    """The derivatives of checked bodies and checked (T, n) / (T, 6) motion arrays by a resolved method."""
    screws = bodies.screws
    n = screws.shape[0]
    if method == "compiled":
        return ChainDerivatives(*compiled.chain_derivatives(screws, bodies.inertias, q, dq, ddq, a0, v0, tip))
    G = bodies.spatial_inertias
    base_kin = _base_frame_kinematics(screws, q, dq, ddq, a0, v0)
    if method == "closed_form":
        Gt, B_momentum, Ft = _base_frame_wrenches(G, base_kin, tip)
        tau = np.einsum("tni,tni->tn", base_kin.Ahat, Ft)
        base = Ft[:, 0].copy()
        tau_jac, base_jac = _closed_form_jacobians(base_kin, Gt, B_momentum, Ft)
    else:
        kin = _forward_kinematics(screws, G, q, dq, ddq, a0, v0)
        F_all, base = _backward_wrenches(screws, G, kin, tip)
        tau = np.einsum("tni,ni->tn", F_all, screws)
        Z = _twist_derivatives(screws, dq, ddq, kin)
        tau_jac, base_jac = _wrench_derivatives(screws, G, kin, Z, F_all)
        order = _public_column_order(n)
        tau_jac, base_jac = tau_jac[:, :, order], base_jac[:, :, order]
    Y, tip_jac, Y0, base_tip_jac = _regressors(base_kin)
    return ChainDerivatives(
        tau=tau,
        jacobian=tau_jac,
        regressor=Y,
        tip_jacobian=tip_jac,
        base_wrench=base,
        base_wrench_jacobian=base_jac,
        base_wrench_regressor=Y0,
        base_wrench_tip_jacobian=base_tip_jac,
    )


# ---------------------------------------------------------------------------
# Pinocchio bridge: inertia frames, chain models, reference dynamics
# ---------------------------------------------------------------------------
def _chain_joint_names(design: Design, joint_names: Sequence[str] | None) -> tuple[str, ...]:
    names = design.joint_names if joint_names is None else tuple(joint_names)
    if not names:
        raise DesignError("a chain needs at least one joint")
    for k, name in enumerate(names):
        if design[name].kind != "joint":
            raise DesignError(f"frame '{name}' is not a joint")
        expected = None if k == 0 else names[k - 1]
        if design.parent_joint(name) != expected:
            raise DesignError(
                f"joints {list(names)} are not a serial chain from the base: the joint above '{name}' "
                f"is {design.parent_joint(name)!r}, expected {expected!r}"
            )
    return names


def base_frame_inertias(
    design: Design,
    joint_inertias: Mapping[str, pin.Inertia],
    joint_names: Sequence[str] | None = None,
) -> np.ndarray:
    """Link inertias in the base frame at q = 0 (the dynamics' view).

    Args:
        design: The design (its joint frames ``T_i`` at the zero configuration).
        joint_inertias: joint name -> inertia of the body it moves, in the
            joint frame (Pinocchio's view, as :meth:`Design.to_model` takes).
        joint_names: The chain (default: all joints of the design).

    Returns:
        (n, 10) dynamic parameters ``pin.SE3(T_i).act(I_i)`` in base-frame
        coordinates.
    """
    names = design.joint_names if joint_names is None else tuple(joint_names)
    return np.array(
        [pin.SE3(design.placement(nm)).act(joint_inertias[nm]).toDynamicParameters() for nm in names]
    ).reshape(len(names), 10)


def joint_frame_inertias(
    design: Design,
    inertias: np.ndarray,
    joint_names: Sequence[str] | None = None,
) -> dict[str, pin.Inertia]:
    """Inverse of :func:`base_frame_inertias`: base-frame parameters -> joint frames.

    Args:
        design: The design.
        inertias: (n, 10) dynamic parameters in the base frame.
        joint_names: The joints the rows belong to (default: all joints).

    Returns:
        joint name -> ``pin.SE3(T_i).actInv(Inertia(phi_i))`` (pass to
        :meth:`Design.to_model`); ``Inertia(phi_i)`` follows the zero-mass
        rule of :func:`codesign_nlp.model.inertia.inertia_from_parameters`.

    Raises:
        InputShapeError: ``inertias`` is not (n, 10).
        DesignError: a row is not a physical inertia (negative mass, or zero
            mass with a non-zero first moment).
    """
    names = design.joint_names if joint_names is None else tuple(joint_names)
    inertias = np.asarray(inertias, dtype=float)
    if inertias.shape != (len(names), 10):
        raise InputShapeError(f"inertias has shape {inertias.shape} but {len(names)} joints imply ({len(names)}, 10)")
    return {
        nm: pin.SE3(design.placement(nm)).actInv(inertia_from_parameters(phi, f"body of joint '{nm}'"))
        for nm, phi in zip(names, inertias)
    }


def chain_model(
    design: Design,
    inertias: np.ndarray,
    joint_names: Sequence[str] | None = None,
    *,
    floating_base: bool = False,
) -> pin.Model:
    """Pinocchio model of one serial chain of a design (base + its joints).

    Args:
        design: The design; only the base and ``joint_names`` are used.
        inertias: (n, 10) link inertias in the base frame (see
            :func:`serial_chain_derivatives`).
        joint_names: The serial chain, base to tip (default: all joints,
            which must then form one chain).
        floating_base: Put a massless free-flyer at the base.

    Returns:
        A model whose joints are the chain's, in order (joint ids 1..n, or
        2..n+1 after the free-flyer).

    Raises:
        DesignError: the joints are not a serial chain from the base.
    """
    names = _chain_joint_names(design, joint_names)
    base = design[design.base_name]
    frames = [base] + [
        Frame(nm, "joint", design.base_name if k == 0 else names[k - 1], design.placement(nm))
        for k, nm in enumerate(names)
    ]
    sub = Design(frames)
    return sub.to_model(joint_frame_inertias(design, inertias, names), floating_base=floating_base)


def pinocchio_chain_dynamics(
    design: Design,
    inertias: np.ndarray,
    q: np.ndarray,
    dq: np.ndarray,
    ddq: np.ndarray,
    base_acceleration: np.ndarray,
    base_velocity: np.ndarray | None = None,
    tip_wrench: np.ndarray | None = None,
    joint_names: Sequence[str] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Reference inverse dynamics by ``pin.rnea`` (independent of the recursion).

    Builds the chain's model with a free-flyer base at the identity, zero
    gravity and free-flyer acceleration ``base_acceleration`` (so gravity is
    the base acceleration, as in :func:`serial_chain_derivatives`), applies
    the tip wrench as ``fext`` of the last joint (converted from link frame
    {n} to the joint frame) and loops over the samples. Slow; for tests,
    finite differences and benchmarks.

    Args:
        design: The design holding the chain's joint frames.
        inertias, q, dq, ddq, base_acceleration, base_velocity, tip_wrench:
            as in :func:`serial_chain_derivatives`.
        joint_names: The chain (default: all joints of the design).

    Returns:
        ``(tau, base_wrench)`` (T, n) and (T, 6): the torques and
        ``liMi[1st joint].act(f[1st joint])``, the wrench the base exerts on
        link 1 in the base frame.
    """
    names = _chain_joint_names(design, joint_names)
    n = len(names)
    q = _check_joint_array("q", q, n, None)
    samples = q.shape[0]
    dq = _check_joint_array("dq", dq, n, samples)
    ddq = _check_joint_array("ddq", ddq, n, samples)
    a0 = _check_six("base_acceleration", base_acceleration, samples)
    v0 = _check_six("base_velocity", base_velocity, samples)
    tip = _check_six("tip_wrench", tip_wrench, samples)
    model = chain_model(design, inertias, names, floating_base=True)
    model.gravity = pin.Motion.Zero()
    data = model.createData()
    T_n = pin.SE3(design.placement(names[-1]))
    q_full = np.concatenate([pin.SE3ToXYZQUAT(pin.SE3.Identity()), np.zeros(n)])
    fext = [pin.Force.Zero() for _ in range(model.njoints)]
    tau = np.empty((samples, n))
    base = np.empty((samples, 6))
    for t in range(samples):
        q_full[7:] = q[t]
        fext[-1] = T_n.actInv(pin.Force(tip[t]))
        out = pin.rnea(model, data, q_full, np.concatenate([v0[t], dq[t]]), np.concatenate([a0[t], ddq[t]]), fext)
        tau[t] = out[6:]
        base[t] = data.liMi[2].act(data.f[2]).vector
    return tau, base
