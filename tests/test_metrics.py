"""Efforts, errors and their comparisons (codesign_nlp.verify.metrics)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from codesign_nlp.verify.metrics import finite_or_none, relative_change, relative_difference, rms, row_rms, sampled_effort


def test_sampled_effort_is_half_step_sum_of_squares():
    """1/2 h sum_j tau_j^T tau_j."""
    tau = np.array([[1.0, 2.0], [3.0, -1.0]])
    assert sampled_effort(tau, 0.1) == pytest.approx(0.5 * 0.1 * 15.0)


def test_relative_differences():
    """Zero references give 0 or inf (or None for relative_change); missing or non-finite values give None."""
    assert relative_difference(1.1, 1.0) == pytest.approx(0.1)
    assert relative_difference(-1.5, -1.0) == pytest.approx(-0.5)
    assert relative_difference(0.0, 0.0) == 0.0 and relative_difference(1.0, 0.0) == math.inf
    assert relative_change(1.1, 1.0) == pytest.approx(0.1)
    assert relative_change(None, 1.0) is None and relative_change(1.0, None) is None
    assert relative_change(math.nan, 1.0) is None and relative_change(1.0, 0.0) is None


def test_finite_or_none_and_rms():
    """NaN and inf become None; RMS of entries and of row norms."""
    assert finite_or_none(math.inf) is None and finite_or_none(None) is None and finite_or_none(np.float64(2.0)) == 2.0
    assert rms(np.array([3.0, -4.0])) == pytest.approx(math.sqrt(12.5))
    assert row_rms(np.array([[3.0, 4.0], [0.0, 0.0]])) == pytest.approx(math.sqrt(12.5))
