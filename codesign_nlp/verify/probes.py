"""Probes of the simulation loop (:class:`~codesign_nlp.verify.simulate.Probe`): recorders and fall checks.

* :class:`SiteProbe`: world positions of sites (end-effectors, feet) at every step;
* :class:`FootForceProbe`: the measured ground reactions on the feet at every step;
* :class:`SampledLawProbe`: the control law at the steps of the plan's sample
  times (the planner's effort quadrature);
* fall checks: :class:`TrunkHeightProbe` (a free trunk below a height,
  :func:`trunk_fell`) and :class:`TrunkPoseProbe` (a walked gait: the trunk
  below a fraction of its planned height or tilted off the planned
  orientation, :func:`trunk_state_fell`; records the trunk's position and
  tilt).
"""

from __future__ import annotations

import math
from typing import Mapping, Sequence

import mujoco
import numpy as np

from codesign_nlp.verify.controllers import Actuation, Controller, Measurement, Target
from codesign_nlp.verify.simulate import Probe, Reference
from codesign_nlp.verify.thresholds import LeggedThresholds

__all__ = [
    "FootForceProbe",
    "SampledLawProbe",
    "SiteProbe",
    "TrunkHeightProbe",
    "TrunkPoseProbe",
    "trunk_fell",
    "trunk_state_fell",
    "trunk_tilt",
]


class SiteProbe(Probe):
    """Records the world positions of sites at every step.

    Attributes:
        positions: (K+1, n_sites, 3) site positions [m] (NaN where not simulated).
    """

    def __init__(self, sites: Sequence[int], n_steps: int):
        self.sites = np.asarray(sites, dtype=int)
        self.positions = np.full((n_steps + 1, self.sites.size, 3), np.nan)

    def observe(self, step: int, model: mujoco.MjModel, data: mujoco.MjData, state: Measurement) -> None:
        """Record the sites' positions."""
        self.positions[step] = data.site_xpos[self.sites]


class FootForceProbe(Probe):
    """Records the measured ground reactions on the feet at every step.

    Attributes:
        forces: (K+1, n_feet, 3) world forces [N] (NaN where not simulated).
    """

    def __init__(self, n_feet: int, n_steps: int):
        self.forces = np.full((n_steps + 1, n_feet, 3), np.nan)

    def observe(self, step: int, model: mujoco.MjModel, data: mujoco.MjData, state: Measurement) -> None:
        """Record the measured foot forces."""
        self.forces[step] = state.foot_forces


class SampledLawProbe(Probe):
    """The control law at the plan's sample times, evaluated at the nearest steps.

    At the step of sample j: the simulated state there, the plan's angles and
    rates at that step and the feed-forward and planned forces of sample j.

    Attributes:
        tau: (N, n) torques [N m] (NaN for samples not reached).
        dq: (N, n) the measured joint rates there [rad/s] (NaN for samples not reached).
    """

    def __init__(
        self,
        controller: Controller,
        actuation: Actuation,
        reference: Reference,
        sample_of_step: Mapping[int, int],
        feedforward: np.ndarray,
        forces: np.ndarray | None,
    ):
        """
        Args:
            controller: The simulated controller.
            actuation: Its driven joints and feet.
            reference: The plan on the step grid (angles, rates).
            sample_of_step: step index -> sample index.
            feedforward: (N, n) feed-forward torques at the samples [N m].
            forces: (N, n_feet, 3) planned ground reactions at the samples [N], or None.
        """
        self.controller, self.actuation, self.reference = controller, actuation, reference
        self.sample_of_step = dict(sample_of_step)
        self.feedforward, self.forces = feedforward, forces
        self.tau = np.full(feedforward.shape, np.nan)
        self.dq = np.full(feedforward.shape, np.nan)

    def observe(self, step: int, model: mujoco.MjModel, data: mujoco.MjData, state: Measurement) -> None:
        """Evaluate the law when ``step`` is a sample's step."""
        j = self.sample_of_step.get(step)
        if j is not None:
            target = Target(
                self.reference.q[step], self.reference.dq[step], self.feedforward[j],
                None if self.forces is None else self.forces[j],
            )
            self.tau[j] = self.controller.torque(model, data, self.actuation, state, target)
            self.dq[j] = state.dq


def trunk_fell(model: mujoco.MjModel, data: mujoco.MjData, min_trunk_height: float | None) -> bool:
    """Whether a free trunk is below a height.

    A fixed-base model never falls (False), as does any model when
    ``min_trunk_height`` is None.

    Args:
        model: The MuJoCo model.
        data: Its data after ``mj_forward`` or ``mj_step``.
        min_trunk_height: Smallest accepted height [m] of the free body's
            origin above ``z = 0`` (world frame).

    Returns:
        True if a free joint's body is lower than ``min_trunk_height``.
    """
    if min_trunk_height is None:
        return False
    for joint in range(model.njnt):
        if model.jnt_type[joint] == mujoco.mjtJoint.mjJNT_FREE:
            if data.xpos[model.jnt_bodyid[joint], 2] < min_trunk_height:
                return True
    return False


class TrunkHeightProbe(Probe):
    """Stops the simulation when a free trunk is below a height (:func:`trunk_fell`)."""

    def __init__(self, min_trunk_height: float | None):
        self.min_trunk_height = min_trunk_height

    def observe(self, step: int, model: mujoco.MjModel, data: mujoco.MjData, state: Measurement) -> str | None:
        """The fall reason, or None."""
        if trunk_fell(model, data, self.min_trunk_height):
            return f"trunk below {self.min_trunk_height:g} m"
        return None


def trunk_tilt(R_plan: np.ndarray, R: np.ndarray) -> tuple[float, float]:
    """(roll, pitch) [rad] of ``R_plan^T R`` (ZYX Euler angles)."""
    E = R_plan.T @ R
    roll = math.atan2(E[2, 1], E[2, 2])
    pitch = math.asin(max(-1.0, min(1.0, -E[2, 0])))
    return roll, pitch


def trunk_state_fell(
    height: float, planned_height: float, roll: float, pitch: float, thresholds: LeggedThresholds
) -> str | None:
    """The fall reason of a trunk state, or None if the trunk is up (:class:`LeggedThresholds`)."""
    if height < thresholds.fall_height_fraction * planned_height:
        return f"trunk height {height:.3f} m < {thresholds.fall_height_fraction:g} x planned {planned_height:.3f} m"
    if abs(roll) > thresholds.fall_tilt:
        return f"|roll| {abs(roll):.3f} rad > {thresholds.fall_tilt:g} rad"
    if abs(pitch) > thresholds.fall_tilt:
        return f"|pitch| {abs(pitch):.3f} rad > {thresholds.fall_tilt:g} rad"
    return None


class TrunkPoseProbe(Probe):
    """Records a free trunk's position and tilt; stops the simulation at a fall (:func:`trunk_state_fell`).

    Attributes:
        positions: (K+1, 3) world trunk origin [m] (NaN where not simulated).
        tilt: (K+1,) ``max(|roll|, |pitch|)`` off the planned orientation [rad].
    """

    def __init__(
        self,
        body: int,
        step_times: np.ndarray,
        planned_heights: np.ndarray,
        sample_times: np.ndarray,
        planned_rotations: np.ndarray,
        thresholds: LeggedThresholds,
    ):
        """
        Args:
            body: The trunk's body id.
            step_times: (K+1,) step times [s].
            planned_heights: (K+1,) planned trunk heights at the steps [m].
            sample_times: (N,) the plan's sample times [s].
            planned_rotations: (N, 3, 3) planned trunk orientations at the samples.
            thresholds: The fall criteria.
        """
        self.body, self.step_times, self.planned_heights = body, step_times, planned_heights
        self.sample_times, self.planned_rotations, self.thresholds = sample_times, planned_rotations, thresholds
        self.positions = np.full((step_times.size, 3), np.nan)
        self.tilt = np.full(step_times.size, np.nan)

    def observe(self, step: int, model: mujoco.MjModel, data: mujoco.MjData, state: Measurement) -> str | None:
        """Record the trunk; the fall reason, or None."""
        self.positions[step] = data.xpos[self.body]
        sample = min(int(np.searchsorted(self.sample_times, self.step_times[step])), self.sample_times.size - 1)
        roll, pitch = trunk_tilt(self.planned_rotations[sample], data.xmat[self.body].reshape(3, 3))
        self.tilt[step] = max(abs(roll), abs(pitch))
        return trunk_state_fell(
            float(self.positions[step, 2]), float(self.planned_heights[step]), roll, pitch, self.thresholds
        )
