"""Tests of the per-point Hessian lift (codesign_nlp.nlp.point_lift)."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from codesign_nlp.nlp.point_lift import column_nonzeros, lift_entries


def _sparse_lifts(rng, N=5, nz=4, K=6, depth=3):
    """(N, nz, K) lifts with 1..depth nonzeros a column, some columns of a point empty."""
    L = np.zeros((N, nz, K))
    for j in range(N):
        for k in range(K):
            rows = rng.choice(nz, size=rng.integers(0, depth + 1), replace=False)
            L[j, rows, k] = rng.standard_normal(rows.size)
    return L


def test_column_nonzeros_rebuild_the_lifts():
    """The rows and weights of every column's nonzeros rebuild L exactly (zero weights past a column's nonzeros)."""
    rng = np.random.default_rng(0)
    L = _sparse_lifts(rng)
    rows, weights = column_nonzeros(L)
    rebuilt = np.zeros_like(L)
    j, k = np.meshgrid(np.arange(L.shape[0]), np.arange(L.shape[2]), indexing="ij")
    for d in range(rows.shape[2]):
        np.add.at(rebuilt, (j, rows[:, :, d], k), weights[:, :, d])
    np.testing.assert_array_equal(rebuilt, L)


def test_lift_entries_give_the_lifted_hessian():
    """The triplets applied to the flattened per-point H equal (L_j^T H_j L_j)[k, l] at the requested entries."""
    rng = np.random.default_rng(1)
    L = _sparse_lifts(rng)
    N, nz, K = L.shape
    H = rng.standard_normal((N, nz, nz))
    expected = np.einsum("jzk,jzw,jwl->jkl", L, H, L)
    mask = rng.random((N, K, K)) < 0.5
    j, k, l = np.nonzero(mask)
    entry, source, weight = lift_entries(*column_nonzeros(L), j, k, l, nz)
    got = sp.csr_matrix((weight, (entry, source)), shape=(j.size, N * nz * nz)) @ H.ravel()
    np.testing.assert_allclose(got, expected[mask], rtol=1e-13, atol=1e-13)
