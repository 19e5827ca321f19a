"""Tests of codesign_nlp.solvers.gram: the precomputed upper triangle of J^T J equals SciPy's product bit for bit."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

from codesign_nlp import native
from codesign_nlp.solvers.gram import UpperGram


def _blocked_jacobian(seed: int = 0) -> sp.csc_matrix:
    """A J shaped like a torque residual's: shared columns, per-sample windows, runs of rows with equal columns."""
    rng = np.random.default_rng(seed)
    n_samples, n_joints, n_shared, n_window, n_cols = 12, 3, 5, 4, 40
    rows, cols = [], []
    for j in range(n_samples):
        window = n_shared + rng.choice(n_cols - n_shared, n_window, replace=False)
        columns = np.concatenate([np.arange(n_shared), window])
        for i in range(n_joints):
            keep = columns if i < 2 else columns[1:]  # the last joint's row misses a column: a new group
            rows += [j * n_joints + i] * keep.size
            cols += keep.tolist()
    data = rng.standard_normal(len(rows)) * 10.0 ** rng.uniform(-6, 6, len(rows))
    data[::17] = 0.0  # explicit zeros: products SciPy drops
    return sp.csc_matrix((data, (rows, cols)), shape=(n_samples * n_joints, n_cols))


def _scipy_upper(J: sp.csc_matrix) -> dict:
    upper = sp.triu(J.T @ J).tocoo()
    return {(int(r), int(c)): v for r, c, v in zip(upper.row, upper.col, upper.data)}


@pytest.mark.parametrize("use_c", [True, False])
def test_values_equal_scipy_to_the_last_bit(monkeypatch, use_c):
    """Every upper-triangle entry equals SciPy's triu(J^T J) exactly, the entries SciPy drops are 0 (C loop and NumPy)."""
    if use_c and native.library() is None:
        pytest.skip("the C kernels could not be built (no C compiler)")
    if not use_c:
        monkeypatch.setattr(native, "library", lambda: None)
    J = _blocked_jacobian()
    J.sort_indices()
    product = UpperGram(J.indptr, J.indices, J.shape[0])
    values = product.values(J.data)
    expected = _scipy_upper(J)
    assert np.all(product.rows <= product.cols)
    keys = product.cols * J.shape[1] + product.rows
    assert np.all(np.diff(keys) > 0)
    got = {(int(r), int(c)): v for r, c, v in zip(product.rows, product.cols, values)}
    assert set(expected) <= set(got)
    for key, v in got.items():
        assert v == expected.get(key, 0.0), key


def test_pattern_is_the_structural_product():
    """The entries are those of the structural upper triangle of J^T J (all ones, nothing cancels)."""
    J = _blocked_jacobian(1)
    J.sort_indices()
    ones = sp.csc_matrix((np.ones(J.nnz), J.indices, J.indptr), shape=J.shape)
    structural = sp.triu(ones.T @ ones).tocoo()
    product = UpperGram(J.indptr, J.indices, J.shape[0])
    assert product.n_entries == structural.nnz
    got = set(zip(product.rows.tolist(), product.cols.tolist()))
    assert got == set(zip(structural.row.tolist(), structural.col.tolist()))


def test_empty_rows_and_columns_are_handled():
    """Rows and columns without nonzeros (and a J without any) give the same entries as SciPy."""
    rng = np.random.default_rng(3)
    J = sp.random(9, 7, density=0.4, format="csc", random_state=4)
    J = sp.csc_matrix(sp.vstack([J[:4], sp.csc_matrix((2, 7)), J[4:]]))  # two empty rows in the middle
    J = sp.csc_matrix(J @ sp.diags((np.arange(7) != 3).astype(float)))  # an empty column
    J.eliminate_zeros()
    J.sort_indices()
    J.data = rng.standard_normal(J.nnz)
    product = UpperGram(J.indptr, J.indices, J.shape[0])
    got = dict(zip(zip(product.rows.tolist(), product.cols.tolist()), product.values(J.data)))
    assert got == _scipy_upper(J)
    empty = UpperGram(np.zeros(4, dtype=np.int64), np.zeros(0, dtype=np.int64), 5)
    assert empty.n_entries == 0 and empty.values(np.zeros(0)).size == 0


def test_wrong_number_of_nonzeros_is_refused():
    """Values of another pattern's size raise ValueError naming both sizes."""
    J = _blocked_jacobian()
    product = UpperGram(J.indptr, J.indices, J.shape[0])
    with pytest.raises(ValueError, match=f"3 nonzeros given, the pattern has {J.nnz}"):
        product.values(np.ones(3))
