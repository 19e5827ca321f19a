"""Tests of the kinematic constraint rows (codesign_nlp.nlp.tracking)."""

from __future__ import annotations

import numpy as np
import pytest

from codesign_nlp.model.bspline import ClampedBSpline
from codesign_nlp.nlp.tracking import basis_window


@pytest.mark.parametrize(("degree", "n_control"), [(1, 4), (3, 7), (4, 25), (5, 9)])
def test_basis_window_holds_every_nonzero(degree, n_control):
    """Every nonzero basis value of a sample (value and derivatives) lies in its window start ... start + p1 - 1."""
    spline = ClampedBSpline(degree, n_control, 2.0)
    times = np.linspace(0.0, 2.0, 57)
    basis = np.stack([spline.basis(times, derivative=d) for d in range(min(degree, 2) + 1)])
    start, p1 = basis_window(basis, n_control)
    assert p1 == degree + 1
    assert np.all(start >= 0) and np.all(start + p1 <= n_control)
    for j in range(len(times)):
        outside = np.ones(n_control, dtype=bool)
        outside[start[j] : start[j] + p1] = False
        assert np.all(basis[:, j, outside] == 0.0)
