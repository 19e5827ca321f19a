"""Tests of the fixed Jacobian patterns of the NLP's callbacks (codesign_nlp.nlp.callbacks)."""

from __future__ import annotations

import numpy as np
import pytest

from codesign_nlp.nlp.callbacks import FixedPattern


def test_fixed_pattern_fills_blocks_in_add_order():
    """Blocks added in any order give the CSC matrix of their values, and the CasADi sparsity of its entries."""
    pattern = FixedPattern(4, 3)
    pattern.add(np.array([[2], [0]]), np.array([[1, 2]]))  # (2, 2) block: rows 2, 0 x columns 1, 2
    pattern.add(np.array([3, 1]), np.array([0, 0]))
    pattern.finish()
    matrix = pattern.matrix([np.array([[1.0, 2.0], [3.0, 4.0]]), np.array([5.0, 6.0])])
    expected = np.zeros((4, 3))
    expected[2, 1], expected[2, 2], expected[0, 1], expected[0, 2] = 1.0, 2.0, 3.0, 4.0
    expected[3, 0], expected[1, 0] = 5.0, 6.0
    np.testing.assert_array_equal(matrix.toarray(), expected)
    assert pattern.nnz == 6 and pattern.sparsity.nnz() == 6
    np.testing.assert_array_equal(pattern.indptr, [0, 2, 4, 6])
    np.testing.assert_array_equal(pattern.indices, [1, 3, 0, 2, 0, 2])


def test_fixed_pattern_refuses_an_entry_given_twice():
    """Two blocks that share one entry are an AssertionError when the pattern is finished."""
    pattern = FixedPattern(3, 3)
    pattern.add(np.arange(3), np.zeros(3, dtype=int))
    pattern.add(np.array([1]), np.array([0]))
    with pytest.raises(AssertionError, match="duplicate entries"):
        pattern.finish()
    with pytest.raises(AssertionError, match="3 values for a pattern of 4"):
        ok = FixedPattern(2, 2)
        ok.add(np.array([[0], [1]]), np.array([[0, 1]]))
        ok.finish()
        ok.matrix([np.ones(3)])
