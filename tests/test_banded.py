"""Tests of the banded solve of symmetric positive definite sparse systems (codesign_nlp.nlp.banded)."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from codesign_nlp.model.bspline import ClampedBSpline
from codesign_nlp.nlp.banded import BandedSystem


def _normal_matrix(n_joints: int, n_control: int, seed: int) -> sp.csc_matrix:
    """J^T J of random rows that each read one point's window of interleaved control points."""
    spline = ClampedBSpline(3, n_control, 1.0)
    basis = spline.basis(np.linspace(0.0, 1.0, 3 * n_control))
    rng = np.random.default_rng(seed)
    blocks = [sp.kron(sp.csr_matrix(row[None, :]), sp.csr_matrix(rng.normal(size=(3, n_joints)))) for row in basis]
    J = sp.vstack(blocks).tocsc()
    return (J.T @ J).tocsc()


@pytest.mark.parametrize(("n_joints", "n_control"), [(1, 20), (2, 40), (3, 187)])
def test_banded_solve_equals_the_sparse_lu(n_joints, n_control):
    """On B-spline normal equations the banded Cholesky is used and equals spsolve to 1e-10 relative."""
    A = _normal_matrix(n_joints, n_control, seed=n_control)
    system = BandedSystem(A)
    assert system.banded and system.half_bandwidth == 4 * n_joints - 1
    rhs = np.random.default_rng(1).normal(size=A.shape[0])
    for damping in (1e-9, 1e-3, 10.0):
        shift = damping * (1.0 + A.diagonal())
        reference = spla.spsolve((A + sp.diags(shift)).tocsc(), rhs)
        np.testing.assert_allclose(system.solve(shift, rhs), reference, rtol=1e-10,
                                   atol=1e-10 * np.abs(reference).max())


def test_wide_or_indefinite_systems_use_the_sparse_lu():
    """A dense coupling (band wider than a quarter) or an indefinite matrix is solved by the sparse LU exactly."""
    rng = np.random.default_rng(4)
    M = rng.normal(size=(12, 12))
    wide = sp.csc_matrix(M @ M.T + np.eye(12))
    system = BandedSystem(wide)
    assert not system.banded
    rhs = rng.normal(size=12)
    np.testing.assert_allclose(wide @ system.solve(np.zeros(12), rhs), rhs, rtol=0, atol=1e-10)
    indefinite = sp.diags([1.0, -2.0, 3.0, -1.0, 2.0, 5.0, 1.0, 4.0]).tocsc()
    system = BandedSystem(indefinite)
    assert system.banded
    rhs = np.arange(1.0, 9.0)
    np.testing.assert_allclose(indefinite @ system.solve(np.zeros(8), rhs), rhs, rtol=0, atol=1e-12)
