"""Tests of the fixed Jacobian patterns and stacked rows of the NLP's callbacks (codesign_nlp.nlp.callbacks)."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
import scipy.sparse as sp

from codesign_nlp.nlp.callbacks import FixedPattern, RowBlock, StackedRows, csc_sparsity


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


def _quadratic_block() -> RowBlock:
    """Rows (x0 x2, x1^2): a nonlinear block with a fixed sparsity (x1's column before x0's row order)."""
    pattern = sp.csc_matrix((np.ones(3), ([0, 1, 0], [0, 1, 2])), shape=(2, 3))
    return RowBlock(
        2, lambda x: np.array([x[0] * x[2], x[1] ** 2]),
        lambda x: sp.csc_matrix((np.array([x[2], 2.0 * x[1], x[0]]), pattern.indices, pattern.indptr), shape=(2, 3)),
        csc_sparsity(pattern),
    )


def test_stacked_rows_equal_the_stacked_blocks():
    """Values and Jacobian of stacked blocks are the blocks' stacked values and vstack of their Jacobians, with
    the declared (vertcat) sparsity, at two points."""
    linear = sp.csc_matrix(np.array([[0.0, 2.0, -1.0], [3.0, 0.0, 0.0], [0.0, 0.0, 4.0]]))
    blocks = [_quadratic_block(), RowBlock.linear(linear), _quadratic_block()]
    rows = StackedRows(blocks, 3)
    assert rows.n_rows == 7
    expected_sparsity = ca.vertcat(*[ca.MX.sym("b", block.sparsity) for block in blocks]).sparsity()
    assert rows.sparsity == expected_sparsity
    rng = np.random.default_rng(4)
    for x in (rng.standard_normal(3), rng.standard_normal(3)):
        np.testing.assert_array_equal(rows.values(x), np.concatenate([b.value_of(x) for b in blocks]))
        J = rows.jacobian(x)
        np.testing.assert_array_equal(J.toarray(), sp.vstack([b.jacobian_of(x) for b in blocks]).toarray())
        assert np.array_equal(J.indices, np.asarray(rows.sparsity.row()))
        assert np.array_equal(J.indptr, np.asarray(rows.sparsity.colind()))


def test_stacked_rows_refuse_a_block_of_the_wrong_shape():
    """A block whose sparsity is not n_rows x n_cols is a ValueError naming both shapes."""
    with pytest.raises(ValueError, match="sparsity is 2x3, not 2x4"):
        StackedRows([_quadratic_block()], 4)
