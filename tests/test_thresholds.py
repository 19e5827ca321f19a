"""Acceptance criteria and their verify.json form (codesign_nlp.verify.thresholds)."""

from __future__ import annotations

from codesign_nlp.verify.thresholds import LeggedThresholds, VerificationThresholds


def test_thresholds_as_json():
    """The JSON forms carry the units in their keys and the defaults of the checks."""
    assert VerificationThresholds().as_dict() == {
        "effort_relative_tolerance": 0.05, "max_end_effector_rms_m": 1e-3, "min_trunk_height_m": None,
    }
    assert LeggedThresholds(max_trunk_drift=None).as_dict() == {
        "fall_height_fraction": 0.6, "fall_tilt_rad": 0.5, "max_trunk_drift_m": None,
    }
