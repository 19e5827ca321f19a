"""Symmetric positive definite sparse systems solved in their band.

The normal equations of a fit over B-spline control points, ``A = J^T J``
with ``J`` the rows' Jacobian in the control points, couple only control
points whose windows overlap: with the control points of one chain
interleaved by joint (``x = offset + s n + i``, :mod:`codesign_nlp.nlp.base`)
``A`` is banded, half-bandwidth ``(degree + 1) n - 1`` whatever the number of
control points. :class:`BandedSystem` then solves ``(A + diag(shift)) s = b``
by LAPACK's banded Cholesky (``pbsv``, :func:`scipy.linalg.solveh_banded`),
O(m w^2) for ``m`` unknowns and half-bandwidth ``w``; a wide band, or a matrix
the factorisation finds not positive definite, goes to SciPy's sparse LU
(:func:`scipy.sparse.linalg.spsolve`). The two agree to rounding (tests).
"""

from __future__ import annotations

import numpy as np
import scipy.linalg as sl
import scipy.sparse as sp
import scipy.sparse.linalg as spla

__all__ = [
    "BandedSystem",
]

_WIDEST_BAND = 0.25  # half-bandwidth, as a fraction of the unknowns, above which the sparse LU is used


class BandedSystem:
    """``A + diag(shift)`` for one symmetric sparse ``A`` and any shift (e.g. a Levenberg-Marquardt damping).

    Args:
        matrix: (m, m) symmetric sparse matrix ``A`` (both triangles stored).

    Attributes:
        half_bandwidth: Largest ``|i - j|`` of a nonzero ``A[i, j]``.
        banded: Whether :meth:`solve` uses the banded Cholesky.
    """

    def __init__(self, matrix: sp.spmatrix):
        self.matrix = sp.csc_matrix(matrix)
        m = self.matrix.shape[0]
        upper = sp.triu(self.matrix, format="coo")
        self.half_bandwidth = int((upper.col - upper.row).max()) if upper.nnz else 0
        self.banded = self.half_bandwidth <= max(_WIDEST_BAND * m, 1)
        if self.banded:  # LAPACK's upper form: ab[w + i - j, j] = A[i, j], i <= j
            self._band = np.zeros((self.half_bandwidth + 1, m))
            self._band[self.half_bandwidth + upper.row - upper.col, upper.col] = upper.data

    def solve(self, shift: np.ndarray, rhs: np.ndarray) -> np.ndarray:
        """``s`` with ``(A + diag(shift)) s = rhs``.

        Args:
            shift: (m,) added to the diagonal (with ``A``: positive definite).
            rhs: (m,) right-hand side.
        """
        if self.banded:
            band = self._band.copy()
            band[-1] += shift
            try:
                return sl.solveh_banded(band, rhs, check_finite=False)
            except np.linalg.LinAlgError:  # not positive definite after all: the general solve decides
                pass
        return spla.spsolve((self.matrix + sp.diags(shift)).tocsc(), rhs)
