"""Tests of the kinematic constraint rows (codesign_nlp.nlp.tracking)."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

from codesign_nlp.model.bspline import ClampedBSpline
from codesign_nlp.nlp.tracking import basis_window, window_rows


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


@pytest.mark.parametrize(("degree", "n_control"), [(1, 4), (3, 7), (3, 371), (5, 9)])
def test_window_rows_equal_the_dense_stack(degree, n_control):
    """The CSR read from the windows has the dense stack's nonzeros, values and order (knots and ends included)."""
    spline = ClampedBSpline(degree, n_control, 2.0)
    times = np.concatenate([np.linspace(0.0, 2.0, 57), spline.knots[degree:-degree]])
    basis = np.stack([spline.basis(times, derivative=d) for d in range(min(degree, 2) + 1)])
    start, p1 = basis_window(basis, n_control)
    rows = window_rows(basis, start, p1)
    reference = sp.csr_matrix(np.concatenate(list(basis)))
    assert rows.has_sorted_indices
    np.testing.assert_array_equal(rows.indptr, reference.indptr)
    np.testing.assert_array_equal(rows.indices, reference.indices)
    np.testing.assert_array_equal(rows.data, reference.data)
