"""Efforts, errors and their comparisons, for simulated and planned motions.

Efforts are ``1/2 h sum_k tau_k^T tau_k`` [N^2 m^2 s]: the planner's sampled
effort (thesis eq. 3.3.22, h = the sample step Delta t, over the N sample
times, both ends) or the rectangle rule of torques held over simulation steps
(h = the step dt).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = [
    "finite_or_none",
    "relative_change",
    "relative_difference",
    "rms",
    "row_rms",
    "sampled_effort",
    "sampled_joule_energy",
]


def sampled_effort(tau: np.ndarray, sample_step: float) -> float:
    """The effort ``1/2 h sum_j tau_j^T tau_j`` (eq. 3.3.22).

    Args:
        tau: (N, n) torques at the samples (or held over the steps) [N m].
        sample_step: h [s].

    Returns:
        The effort [N^2 m^2 s].
    """
    tau = np.asarray(tau, dtype=float)
    return 0.5 * float(sample_step) * float(np.sum(tau * tau))


def sampled_joule_energy(tau: np.ndarray, sample_step: float, ratios: np.ndarray, resistance: np.ndarray,
                         torque_constant: np.ndarray) -> float:
    """The motors' Joule losses ``h sum_j sum_i R_i (tau_ji / (k_t,i N_i))^2`` [J] (the planner's
    ``objective.kind = "joule"`` on the sample rule, :mod:`codesign_nlp.model.actuators`).

    Args:
        tau: (N, n) joint torques at the samples [N m].
        sample_step: h [s].
        ratios, resistance, torque_constant: (n,) gear ratio N [-], R [Ohm],
            k_t [N m/A] of every column (R = 0 for a joint without a motor).
    """
    current = np.asarray(tau, dtype=float) / (np.asarray(torque_constant) * np.asarray(ratios))
    return float(sample_step) * float(np.sum(np.asarray(resistance) * current * current))


def relative_difference(value: float, reference: float) -> float:
    """``(value - reference) / |reference|``; 0 or inf for a zero reference."""
    if reference == 0.0:
        return 0.0 if value == 0.0 else math.inf
    return (value - reference) / abs(reference)


def relative_change(value: float | None, reference: float | None) -> float | None:
    """:func:`relative_difference`, or None when either is missing, the value not finite or the reference 0."""
    if value is None or reference is None or not math.isfinite(value) or reference == 0.0:
        return None
    return relative_difference(value, reference)


def finite_or_none(value: float | None) -> float | None:
    """JSON-safe float: NaN and inf become None."""
    return None if value is None or not math.isfinite(value) else float(value)


def rms(values: np.ndarray) -> float:
    """Root mean square of every entry."""
    return float(np.sqrt(np.mean(values * values)))


def row_rms(vectors: np.ndarray) -> float:
    """``sqrt(mean over rows of |row|^2)``."""
    return float(np.sqrt(np.mean(np.sum(vectors * vectors, axis=1))))
