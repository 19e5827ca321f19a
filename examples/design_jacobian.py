"""The design Jacobian d tau / d eta of a serial chain, checked against central finite differences.

A 3-R spatial chain with random joint frames and link inertias moves through
a few random samples. ``serial_chain_derivatives`` gives the torques and
their analytic Jacobian (the recursive differential dynamics, thesis
Proposition 2.3.1). The design columns eta_i = (v, w) perturb joint i's screw
as A_i <- Ad(exp(eta_i)) A_i, link inertias held fixed in the link frames;
finite differences rebuild the perturbed screws and re-run the inverse
dynamics alone.
"""

import numpy as np

from codesign_nlp import serial_chain_derivatives, serial_chain_inverse_dynamics
from codesign_nlp.model.spatial import Ad, exp6, screw_from_frame

GRAVITY_AS_BASE_ACCELERATION = np.array([0.0, 0.0, 9.81, 0.0, 0.0, 0.0])  # [m/s^2, rad/s^2]


def random_chain(rng: np.random.Generator, n: int = 3) -> tuple[np.ndarray, np.ndarray]:
    """(n, 6) joint screws (p x z, z) and (n, 10) Pinocchio inertial parameters of a random chain."""
    screws = []
    for i in range(n):
        frame = exp6(np.concatenate([rng.normal(0.0, 0.3, 3) + (0.0, 0.0, 0.4 * i), rng.normal(0.0, 1.0, 3)]))
        screws.append(screw_from_frame(frame))
    inertias = []
    for _ in range(n):
        mass, com = rng.uniform(0.5, 2.0), rng.normal(0.0, 0.1, 3)
        inertia = 0.01 * np.eye(3) + mass * (com @ com * np.eye(3) - np.outer(com, com))  # about the origin
        inertias.append([mass, *(mass * com), inertia[0, 0], inertia[0, 1], inertia[1, 1], inertia[0, 2],
                         inertia[1, 2], inertia[2, 2]])
    return np.array(screws), np.array(inertias)


def finite_difference_design_jacobian(screws, inertias, q, dq, ddq, step: float = 1e-6) -> np.ndarray:
    """(T, n, 6n) central differences of tau in eta (perturbed screws A_i <- Ad(exp(eta_i)) A_i)."""
    n = screws.shape[0]
    columns = []
    for i in range(n):
        for k in range(6):
            eta = np.zeros(6)
            eta[k] = step
            plus, minus = screws.copy(), screws.copy()
            plus[i] = Ad(exp6(eta)) @ screws[i]
            minus[i] = Ad(exp6(-eta)) @ screws[i]
            tau_plus = serial_chain_inverse_dynamics(plus, inertias, q, dq, ddq, GRAVITY_AS_BASE_ACCELERATION)[0]
            tau_minus = serial_chain_inverse_dynamics(minus, inertias, q, dq, ddq, GRAVITY_AS_BASE_ACCELERATION)[0]
            columns.append((tau_plus - tau_minus) / (2.0 * step))
    return np.stack(columns, axis=-1)


def main(seed: int = 0, samples: int = 5) -> float:
    rng = np.random.default_rng(seed)
    screws, inertias = random_chain(rng)
    n = screws.shape[0]
    q, dq, ddq = (rng.normal(0.0, 1.0, (samples, n)) for _ in range(3))
    derivatives = serial_chain_derivatives(screws, inertias, q, dq, ddq, GRAVITY_AS_BASE_ACCELERATION)
    analytic = derivatives.jacobian[:, :, : 6 * n]  # columns [eta_1 (6), ..., eta_n (6)], then q, dq, ddq
    numeric = finite_difference_design_jacobian(screws, inertias, q, dq, ddq)
    error = float(np.max(np.abs(analytic - numeric)) / max(1.0, np.max(np.abs(analytic))))
    print(f"design Jacobian {analytic.shape}: largest |analytic - finite difference| / max|J| = {error:.1e}")
    return error


if __name__ == "__main__":
    main()
