"""Shared CasADi external functions and a fixed-pattern sparse assembler.

The NLP (:class:`codesign_nlp.nlp.robot.CodesignNLP`) evaluates parts of its
problem in NumPy (the recursive dynamics) and hands them to CasADi/Ipopt as
``casadi.Callback`` objects:

* :class:`SparseFunction`: ``x -> y`` (dense column vectors) whose Jacobian is
  another callback, :class:`SparseJacobian`, ``(x, y_nominal) -> dy/dx`` with
  a declared, fixed sparsity (the torque residual ``r(x)`` in the Ipopt
  solver, the trunk equation ``h(x)`` in the legged NLP);
* :class:`FixedPattern`: a sparsity pattern declared block by block, whose
  values are later given in the same block order and permuted once into CSC
  order (how both NLPs assemble their analytic Jacobians);
* :class:`StackedRows`: blocks of rows (:class:`RowBlock`, each with its own
  values, sparse Jacobian and sparsity) stacked into one function ``g(x)``
  with one Jacobian, for a single :class:`SparseFunction` (the NLP's
  constraints). CasADi's own ``vertcat`` of several callbacks and linear
  rows differentiates into column-by-column nonzero copies: on
  laikago_quasistatic_free.toml (176 000 nonzeros) that Jacobian took 34 ms
  an evaluation against ~4 ms for its blocks;
* :class:`BufferedFunction`: the other way round, a small CasADi function
  mapped over many points and evaluated straight into NumPy arrays (CasADi's
  function buffers: no ``DM`` conversion, which costs more than the
  evaluation for large outputs).

The callbacks hold a reference to their Python functions; CasADi only keeps a
weak reference to a Callback, so the owner must keep the objects alive. They
evaluate through CasADi's buffers (``eval_buffer``: NumPy views of CasADi's
own memory, :func:`buffer_input`, :func:`write_buffer`), since building a
``DM`` from a NumPy array of 10^5 nonzeros costs 10-20 ms, more than most
evaluations.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Sequence

import casadi as ca
import numpy as np
import scipy.sparse as sp

__all__ = [
    "BufferedFunction",
    "FixedPattern",
    "RowBlock",
    "SparseFunction",
    "SparseJacobian",
    "StackedRows",
    "buffer_input",
    "csc_sparsity",
    "write_buffer",
]


def buffer_input(arg) -> np.ndarray:
    """A float64 copy of the nonzeros (column-major) of one ``eval_buffer`` input.

    A copy, not a view: CasADi reuses its buffers, and callees may keep ``x`` (caches by x).
    """
    return np.array(np.frombuffer(arg, dtype=float))


def write_buffer(res, values: np.ndarray) -> None:
    """Copy values into one ``eval_buffer`` output (skipped when CasADi does not want that output)."""
    if res is None:
        return
    out = np.frombuffer(res, dtype=float)
    if out.size:
        out[:] = np.asarray(values, dtype=float).ravel()


class FixedPattern:
    """A fixed sparsity pattern filled block by block in a fixed order.

    Args:
        n_rows, n_cols: Matrix shape.

    Use :meth:`add` for every block (row and column index arrays that
    broadcast together), then :meth:`finish`; :meth:`matrix` takes the
    blocks' values in the same order and shapes (C order).
    """

    def __init__(self, n_rows: int, n_cols: int):
        self.shape = (int(n_rows), int(n_cols))
        self._rows: list[np.ndarray] = []
        self._cols: list[np.ndarray] = []

    def add(self, rows: np.ndarray, cols: np.ndarray) -> None:
        """Append a block; its values must later come in the same (broadcast, C) order."""
        rows, cols = np.broadcast_arrays(np.asarray(rows), np.asarray(cols))
        self._rows.append(rows.ravel().astype(np.int64))
        self._cols.append(cols.ravel().astype(np.int64))

    def finish(self) -> None:
        """Compute the CSC permutation and the CasADi sparsity.

        Raises:
            AssertionError: two blocks share an entry.
        """
        rows = np.concatenate(self._rows) if self._rows else np.zeros(0, np.int64)
        cols = np.concatenate(self._cols) if self._cols else np.zeros(0, np.int64)
        keys = cols * self.shape[0] + rows
        order = np.argsort(keys, kind="stable")
        if np.any(keys[order[1:]] == keys[order[:-1]]):
            raise AssertionError("duplicate entries in a Jacobian pattern")
        self.order = order
        self.indices = rows[order]
        self.indptr = np.searchsorted(cols[order], np.arange(self.shape[1] + 1)).astype(np.int64)
        self.nnz = rows.size
        self.sparsity = ca.Sparsity(self.shape[0], self.shape[1], self.indptr.tolist(), self.indices.tolist())

    def matrix(self, values: Sequence[np.ndarray]) -> sp.csc_matrix:
        """The CSC matrix of the blocks' values (given in the add order)."""
        data = np.concatenate([np.asarray(v, dtype=float).ravel() for v in values])
        if data.size != self.nnz:
            raise AssertionError(f"{data.size} values for a pattern of {self.nnz} entries")
        return sp.csc_matrix((data[self.order], self.indices, self.indptr), shape=self.shape)


def csc_sparsity(matrix: sp.csc_matrix) -> ca.Sparsity:
    """The ``casadi.Sparsity`` of a CSC matrix with sorted indices (explicit zeros are entries)."""
    return ca.Sparsity(matrix.shape[0], matrix.shape[1], np.asarray(matrix.indptr, dtype=np.int64).tolist(),
                       np.asarray(matrix.indices, dtype=np.int64).tolist())


@dataclass(frozen=True)
class RowBlock:
    """Consecutive rows of a stacked function (:class:`StackedRows`).

    Attributes:
        n_rows: Number of rows.
        value_of: ``x -> (n_rows,)`` values.
        jacobian_of: ``x -> scipy.sparse.csc_matrix`` (n_rows, n_x) with
            exactly :attr:`sparsity` (its ``data`` in CSC order).
        sparsity: ``casadi.Sparsity`` of the block's Jacobian.
    """

    n_rows: int
    value_of: Callable[[np.ndarray], np.ndarray]
    jacobian_of: Callable[[np.ndarray], sp.csc_matrix]
    sparsity: ca.Sparsity

    @classmethod
    def linear(cls, matrix: sp.spmatrix) -> RowBlock:
        """Rows ``A x`` of a constant sparse matrix A (its Jacobian is A)."""
        A = sp.csc_matrix(matrix, dtype=float, copy=True)
        A.sum_duplicates()
        A.sort_indices()
        return cls(A.shape[0], lambda x: A @ x, lambda x: A, csc_sparsity(A))


class StackedRows:
    """Row blocks stacked into one function ``g(x) = [g_1(x); g_2(x); ...]`` with one sparse Jacobian.

    The stacked Jacobian's CSC data is the blocks' data gathered by one
    permutation fixed at construction (:class:`FixedPattern`).

    Args:
        blocks: The :class:`RowBlock` in row order.
        n_cols: Length of x.
    """

    def __init__(self, blocks: Sequence[RowBlock], n_cols: int):
        self.blocks = list(blocks)
        self.n_rows = sum(int(block.n_rows) for block in self.blocks)
        self.pattern = FixedPattern(self.n_rows, n_cols)
        row0 = 0
        for block in self.blocks:
            if (block.sparsity.size1(), block.sparsity.size2()) != (block.n_rows, n_cols):
                raise ValueError(f"a row block's sparsity is {block.sparsity.size1()}x{block.sparsity.size2()}, "
                                 f"not {block.n_rows}x{n_cols}")
            rows, cols = block.sparsity.get_triplet()
            self.pattern.add(row0 + np.asarray(rows, dtype=np.int64), np.asarray(cols, dtype=np.int64))
            row0 += int(block.n_rows)
        self.pattern.finish()
        self.sparsity = self.pattern.sparsity

    def values(self, x: np.ndarray) -> np.ndarray:
        """(n_rows,) ``g(x)``."""
        return np.concatenate([np.asarray(block.value_of(x), dtype=float).ravel() for block in self.blocks])

    def jacobian(self, x: np.ndarray) -> sp.csc_matrix:
        """``dg/dx`` (:attr:`sparsity`)."""
        return self.pattern.matrix([block.jacobian_of(x).data for block in self.blocks])


class BufferedFunction:
    """A CasADi function of one point mapped over P points, evaluated into NumPy buffers.

    Args:
        function: The function of one point (dense inputs and outputs).
        n_points: P.
        shared: Per input, True if it is the same for every point (given
            once), False if it is given per point.

    Call it with one array per input: a shared input with the input's
    number of entries, a per-point input as a (P, entries) C-ordered array
    (CasADi's column-major ``(entries, P)``). Each output comes back as a new
    (P, columns, rows) array: point j's matrix transposed (column-major).
    """

    def __init__(self, function: ca.Function, n_points: int, shared: Sequence[bool]):
        self.n_points = int(n_points)
        self.mapped = function.map(self.n_points, [bool(b) for b in shared], [False] * function.n_out())
        self._sizes = [self.mapped.nnz_in(i) for i in range(self.mapped.n_in())]
        self._shapes = [(self.n_points, function.size2_out(i), function.size1_out(i)) for i in range(function.n_out())]
        self._buffer, self._evaluate = self.mapped.buffer()

    def __call__(self, *args: np.ndarray) -> list[np.ndarray]:
        """The outputs at the given inputs (see the class docstring for the layouts)."""
        inputs = [np.ascontiguousarray(a, dtype=float) for a in args]
        if len(inputs) != len(self._sizes):
            raise ValueError(f"{self.mapped.name()}: {len(inputs)} inputs given, {len(self._sizes)} expected")
        for i, (a, size) in enumerate(zip(inputs, self._sizes)):
            if a.size != size:
                raise ValueError(f"{self.mapped.name()}: input {i} has {a.size} entries, {size} expected")
            self._buffer.set_arg(i, memoryview(a))
        outputs = [np.empty(shape) for shape in self._shapes]
        for i, out in enumerate(outputs):
            self._buffer.set_res(i, memoryview(out))
        self._evaluate()
        return outputs


class SparseJacobian(ca.Callback):
    """``(x, y_nominal) -> dy/dx`` as a sparse CasADi matrix of a fixed sparsity.

    Args:
        name: CasADi function name.
        n_in: Length of x.
        n_out: Length of y.
        sparsity: ``casadi.Sparsity`` (n_out, n_in) of the Jacobian.
        jacobian_of: ``x -> scipy.sparse.csc_matrix`` with exactly that
            sparsity (its ``data`` is passed as the nonzeros).
    """

    def __init__(self, name: str, n_in: int, n_out: int, sparsity: ca.Sparsity, jacobian_of: Callable):
        ca.Callback.__init__(self)
        self.n_in, self.n_out = int(n_in), int(n_out)
        self.sparsity = sparsity
        self.jacobian_of = jacobian_of
        self.construct(name, {})

    def get_n_in(self):
        return 2

    def get_n_out(self):
        return 1

    def get_sparsity_in(self, i):
        return ca.Sparsity.dense(self.n_in, 1) if i == 0 else ca.Sparsity.dense(self.n_out, 1)

    def get_sparsity_out(self, i):
        return self.sparsity

    def eval(self, arg):
        J = self.jacobian_of(np.asarray(arg[0]).ravel())
        return [ca.DM(self.sparsity, J.data)]

    def has_eval_buffer(self):
        return True

    def eval_buffer(self, arg, res):
        write_buffer(res[0], self.jacobian_of(buffer_input(arg[0])).data)
        return 0


class SparseFunction(ca.Callback):
    """``x -> y`` (dense vectors) with an analytic sparse Jacobian (:class:`SparseJacobian`).

    Args:
        name: CasADi function name (the Jacobian is ``name + "_jacobian"``).
        n_in: Length of x.
        n_out: Length of y.
        value_of: ``x -> y`` (array of n_out values).
        jacobian_of: ``x -> scipy.sparse.csc_matrix`` with ``sparsity``.
        sparsity: ``casadi.Sparsity`` (n_out, n_in) of dy/dx.
    """

    def __init__(
        self, name: str, n_in: int, n_out: int, value_of: Callable, jacobian_of: Callable, sparsity: ca.Sparsity
    ):
        ca.Callback.__init__(self)
        self.n_in, self.n_out = int(n_in), int(n_out)
        self.value_of = value_of
        self.sparsity = sparsity
        self.jacobian_callback = SparseJacobian(f"{name}_jacobian", n_in, n_out, sparsity, jacobian_of)
        self.construct(name, {})

    def get_n_in(self):
        return 1

    def get_n_out(self):
        return 1

    def get_sparsity_in(self, i):
        return ca.Sparsity.dense(self.n_in, 1)

    def get_sparsity_out(self, i):
        return ca.Sparsity.dense(self.n_out, 1)

    def eval(self, arg):
        return [ca.DM(np.asarray(self.value_of(np.asarray(arg[0]).ravel()), dtype=float).ravel())]

    def has_eval_buffer(self):
        return True

    def eval_buffer(self, arg, res):
        write_buffer(res[0], self.value_of(buffer_input(arg[0])))
        return 0

    def has_jacobian(self):
        return True

    def get_jacobian(self, name, inames, onames, opts):
        return self.jacobian_callback

    def has_jac_sparsity(self, oind, iind):
        return True

    def get_jac_sparsity(self, oind, iind, symmetric):
        return self.sparsity
