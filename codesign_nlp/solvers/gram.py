"""The upper triangle of ``J^T J`` for a sparse J of fixed pattern, summed in a precomputed order.

The Gauss-Newton Hessian of the effort (:mod:`codesign_nlp.solvers.ipopt`) is
``lam_f J^T J`` for the torque residual's Jacobian J, whose pattern is fixed.
:class:`UpperGram` finds once, for every entry ``(i, k)``, ``i <= k``, of the
upper triangle of ``J^T J``, where its products are::

    (J^T J)_ik = sum_r J_ri J_rk    (r ascending),

grouping consecutive rows of J with the same columns (a sample's torque rows:
the same design, window and force columns), which share their list of pairs
and target entries. An evaluation then walks the rows once and adds every
product to its entry (one C loop, ``codesign_nlp/native/gram.c``, exact
IEEE arithmetic; without the C kernels one NumPy scatter per row): no sparse product, no ``triu``, no key search. The products of an
entry are added in ascending r, starting from zero: the order of SciPy's
``csr_matmat``, so the values equal ``scipy.sparse.triu(J.T @ J)``'s to the
last bit (an entry that product drops because its sum is exactly zero is a
zero here).
"""

from __future__ import annotations

import numpy as np

from codesign_nlp import native

__all__ = [
    "UpperGram",
]


class UpperGram:
    """Upper triangle of ``J^T J`` for the CSC pattern ``(indptr, indices)`` of an (m, n) J.

    Args:
        indptr: (n + 1,) CSC column pointers of J.
        indices: (nnz,) row indices of J's nonzeros, ascending within each column.
        n_rows: m.

    Attributes:
        rows, cols: (k,) the structural entries ``i <= k`` of ``J^T J``'s
            upper triangle, column-major (``cols * n + rows`` ascending).
    """

    def __init__(self, indptr: np.ndarray, indices: np.ndarray, n_rows: int):
        indptr = np.asarray(indptr, dtype=np.int64)
        indices = np.asarray(indices, dtype=np.int64)
        n, m = indptr.size - 1, int(n_rows)
        self.nnz_jacobian = indices.size
        columns = np.repeat(np.arange(n, dtype=np.int64), np.diff(indptr))
        by_row = np.lexsort((columns, indices))  # CSR order: rows, then ascending columns
        row_start = np.searchsorted(indices[by_row], np.arange(m + 1))
        counts = np.diff(row_start)
        # the rows' columns side by side (padded with -1): a group starts where a row differs from the previous
        padded = np.full((m, int(counts.max(initial=0))), -1, dtype=np.int64)
        padded[indices[by_row], np.arange(indices.size) - row_start[indices[by_row]]] = columns[by_row]
        starts = np.ones(m, dtype=bool)
        starts[1:] = np.any(padded[1:] != padded[:-1], axis=1)
        groups = np.flatnonzero(starts)
        group_rows = np.append(groups, m).astype(np.int64)
        widths = counts[groups].astype(np.int64)
        # group g's pairs are triu_indices(width_g) in slots pair_offsets[g] ...: filled a width at a time
        pair_offsets = np.concatenate([[0], np.cumsum(widths * (widths + 1) // 2)]).astype(np.int64)
        first = np.empty(pair_offsets[-1], dtype=np.int32)
        second = np.empty(pair_offsets[-1], dtype=np.int32)
        keys = np.empty(pair_offsets[-1], dtype=np.int64)
        for width in np.unique(widths).tolist():
            same = np.flatnonzero(widths == width)
            a, b = np.triu_indices(width)
            slots = pair_offsets[same][:, None] + np.arange(a.size)
            first[slots], second[slots] = a, b
            columns_of = padded[groups[same]]  # (groups, width)
            keys[slots] = columns_of[:, b] * n + columns_of[:, a]
        unique, targets = np.unique(keys, return_inverse=True)
        self.rows, self.cols = unique % n, unique // n
        self._positions = by_row.astype(np.int64)
        self._group_rows = group_rows
        self._row_offsets = row_start[:-1].astype(np.int64)
        self._pair_offsets = pair_offsets
        self._first = first
        self._second = second
        self._targets = targets.astype(np.int32).ravel()
        self._widths = widths

    @property
    def n_entries(self) -> int:
        """Number of upper-triangle entries."""
        return self.rows.size

    def values(self, data: np.ndarray) -> np.ndarray:
        """``(J^T J)_ik`` at (:attr:`rows`, :attr:`cols`) for J's nonzeros ``data`` (CSC order)."""
        data = np.ascontiguousarray(data, dtype=float)
        if data.size != self.nnz_jacobian:
            raise ValueError(f"{data.size} nonzeros given, the pattern has {self.nnz_jacobian}")
        out = np.zeros(self.n_entries)
        library = native.library()
        if library is not None:
            arrays = (self._positions, self._group_rows, self._row_offsets, self._widths, self._pair_offsets,
                      self._first, self._second, self._targets)
            if library.gram_accumulate(data.ctypes.data, arrays[0].ctypes.data, self._group_rows.size - 1,
                                       *(a.ctypes.data for a in arrays[1:]), out.ctypes.data) != 0:
                raise MemoryError("UpperGram: the C loop could not allocate its row buffer")
            return out
        for g in range(self._group_rows.size - 1):
            pairs = slice(self._pair_offsets[g], self._pair_offsets[g + 1])
            first, second, targets = self._first[pairs], self._second[pairs], self._targets[pairs]
            for r in range(self._group_rows[g], self._group_rows[g + 1]):
                offset = self._row_offsets[r]
                row = data[self._positions[offset : offset + self._widths[g]]]
                out[targets] += row[first] * row[second]
        return out
