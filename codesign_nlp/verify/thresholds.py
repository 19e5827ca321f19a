"""Acceptance criteria of a MuJoCo check: effort and tracking tolerances, fall criteria."""

from __future__ import annotations

from dataclasses import dataclass

__all__ = [
    "LeggedThresholds",
    "VerificationThresholds",
]


@dataclass(frozen=True)
class VerificationThresholds:
    """Acceptance of a verified task of a fixed-base arm (2-R: thesis section 4.1).

    Attributes:
        effort_relative_tolerance: Largest ``|simulated - planned| /
            planned`` of the sampled efforts [-].
        max_end_effector_rms: Largest end-effector tracking RMS against the
            reference [m].
        min_trunk_height: Fall threshold of a free trunk [m] (None: no fall
            check; fixed bases never fall).
    """

    effort_relative_tolerance: float = 0.05
    max_end_effector_rms: float = 1e-3
    min_trunk_height: float | None = None

    def as_dict(self) -> dict:
        """JSON form."""
        return {
            "effort_relative_tolerance": self.effort_relative_tolerance,
            "max_end_effector_rms_m": self.max_end_effector_rms,
            "min_trunk_height_m": self.min_trunk_height,
        }


@dataclass(frozen=True)
class LeggedThresholds:
    """Fall and drift criteria of a walked gait.

    The trunk fell when its origin is lower than ``fall_height_fraction``
    times its planned height, or its roll or pitch relative to the planned
    orientation exceeds ``fall_tilt``.

    Attributes:
        fall_height_fraction: The trunk fell below this fraction of its
            planned height [-].
        fall_tilt: Largest accepted roll or pitch error [rad].
        max_trunk_drift: Largest accepted trunk position error [m] over the
            gait (a robot whose feet slide has not walked the planned gait
            even if it stays up); None: no drift check.
    """

    fall_height_fraction: float = 0.6
    fall_tilt: float = 0.5
    max_trunk_drift: float | None = 0.05

    def as_dict(self) -> dict:
        """JSON form."""
        return {
            "fall_height_fraction": self.fall_height_fraction,
            "fall_tilt_rad": self.fall_tilt,
            "max_trunk_drift_m": self.max_trunk_drift,
        }
