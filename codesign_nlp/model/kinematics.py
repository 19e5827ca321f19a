"""Position inverse kinematics along a sampled end-effector path.

Used to build the initial motion of every task (IK at each sample, then the
B-spline least-squares fit, thesis eqs. 3.2.13-3.2.14) and by the
projected-gradient solver's re-projection step (thesis eq. 3.3.26).
"""

from __future__ import annotations

from typing import Sequence

import numpy as np
import pinocchio as pin

from codesign_nlp.exceptions import UnreachableTaskError

__all__ = ["track_positions"]


def track_positions(
    model: pin.Model,
    frame_name: str,
    targets: np.ndarray,
    q_seed: np.ndarray,
    *,
    axes: Sequence[int] = (0, 1, 2),
    tolerance: float = 1e-10,
    max_iterations: int = 100,
    damping: float = 1e-10,
    task_name: str = "task",
    times: np.ndarray | None = None,
) -> np.ndarray:
    """Solve position IK at every target, warm-starting from the previous one.

    Damped Gauss-Newton on ``p(q) - p_target`` (tracked axes only), with the
    frame's world-aligned Jacobian (``pin.LOCAL_WORLD_ALIGNED``).

    Args:
        model: Fixed-base Pinocchio model (revolute joints, nq == nv).
        frame_name: Operational frame to place.
        targets: (N, 3) target positions in the model's world frame [m].
        q_seed: (nq,) initial guess for the first target; it picks the
            IK branch (e.g. elbow up or down) kept along the path.
        axes: Tracked position components (0 = x, 1 = y, 2 = z).
        tolerance: Largest accepted residual [m].
        max_iterations: Newton iterations per target.
        damping: Levenberg-Marquardt damping [m^2].
        task_name: Name used in error messages.
        times: (N,) sample times, used in error messages [s].

    Returns:
        (N, nq) joint angles [rad].

    Raises:
        UnreachableTaskError: a target the IK cannot reach, naming the task,
            the sample and its time.
    """
    data = model.createData()
    fid = model.getFrameId(frame_name)
    axes = list(axes)
    q = np.array(q_seed, dtype=float)
    if q.shape != (model.nq,) or not np.all(np.isfinite(q)):
        raise UnreachableTaskError(f"task '{task_name}': the IK seed (initial_q) must be {model.nq} finite angles, "
                                   f"got {np.asarray(q_seed).tolist()}")
    out = np.empty((len(targets), model.nq))
    accepted = max(tolerance, 1e-8)
    for j, target in enumerate(np.asarray(targets, dtype=float)):
        q, residual = _newton(model, data, fid, axes, target, q, tolerance, max_iterations, damping)
        if residual >= accepted:
            when = f" (t = {times[j]:.3f} s)" if times is not None else ""
            closest = _closest_distance(model, data, fid, axes, target, tolerance, max_iterations, damping)
            where = f"task '{task_name}': sample {j}{when} at {np.round(target, 4).tolist()} m"
            if closest < accepted:
                raise UnreachableTaskError(
                    f"{where}: the IK from the seed did not converge (residual {residual:.3g} m), although the "
                    f"target is reachable by '{frame_name}' from other seeds: change initial_q"
                )
            raise UnreachableTaskError(
                f"{where} is not reachable by '{frame_name}' (closest distance {closest:.3g} m)"
            )
        out[j] = q
    return out


def _newton(model, data, fid, axes, target, q, tolerance, max_iterations, damping) -> tuple[np.ndarray, float]:
    """Damped Gauss-Newton from q; the last iterate and its residual [m]."""
    residual = np.inf
    for _ in range(max_iterations):
        pin.framesForwardKinematics(model, data, q)
        error = (data.oMf[fid].translation - target)[axes]
        residual = float(np.linalg.norm(error))
        if residual < tolerance:
            break
        J = pin.computeFrameJacobian(model, data, q, fid, pin.LOCAL_WORLD_ALIGNED)[:3][axes]
        step = np.linalg.solve(J.T @ J + damping * np.eye(model.nv), J.T @ error)
        # Limit the step to keep Newton in its basin on far targets.
        norm = np.linalg.norm(step)
        if norm > 0.5:
            step *= 0.5 / norm
        q = q - step
    pin.framesForwardKinematics(model, data, q)
    return q, float(np.linalg.norm((data.oMf[fid].translation - target)[axes]))


def _closest_distance(model, data, fid, axes, target, tolerance, max_iterations, damping, seeds: int = 32) -> float:
    """The smallest distance [m] from target to the frame found by Gauss-Newton (a local minimiser of the
    distance) from a grid of deterministic seeds over [-pi, pi]^nq (the geometric closest distance, not the
    residual of one failed run)."""
    rng = np.random.default_rng(0)
    best = np.inf
    for seed in rng.uniform(-np.pi, np.pi, size=(seeds, model.nq)):
        best = min(best, _newton(model, data, fid, axes, target, seed, tolerance, 4 * max_iterations, damping)[1])
    return best
