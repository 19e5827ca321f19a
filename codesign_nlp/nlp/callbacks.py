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
  order (how both NLPs assemble their analytic Jacobians).

The callbacks hold a reference to their Python functions; CasADi only keeps a
weak reference to a Callback, so the owner must keep the objects alive.

They are evaluated through CasADi's copy-free buffer interface
(``has_eval_buffer`` / ``eval_buffer``: memoryviews of the nonzeros of every
input and output) rather than ``eval``: building a ``casadi.DM`` from a NumPy
array costs about 50 ns a nonzero (1 ms for a 20 000-nonzero Jacobian), a
copy into the output buffer a few microseconds. :func:`buffer_input` and
:func:`write_output` are the two halves, shared by every callback of the
package.
"""

from __future__ import annotations

from typing import Callable, Sequence

import casadi as ca
import numpy as np
import scipy.sparse as sp

__all__ = [
    "FixedPattern",
    "SparseFunction",
    "SparseJacobian",
    "buffer_input",
    "write_output",
]


def buffer_input(view) -> np.ndarray:
    """A copy (float64) of the nonzeros of one callback input given by CasADi's ``eval_buffer``.

    A copy, not a view: CasADi reuses its buffers, and callees may keep ``x`` (caches by x).
    """
    return np.array(np.frombuffer(view, dtype=float))


def write_output(view, values) -> None:
    """Write ``values`` into the nonzeros of one callback output of ``eval_buffer``; an output CasADi
    did not ask for (no buffer, or an empty one) is skipped."""
    if view is not None and len(view):
        np.frombuffer(view, dtype=float)[:] = np.asarray(values, dtype=float).ravel()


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
        if np.unique(keys).size != keys.size:
            raise AssertionError("duplicate entries in a Jacobian pattern")
        order = np.argsort(keys, kind="stable")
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

    def has_eval_buffer(self):
        return True

    def eval_buffer(self, arg, res):
        write_output(res[0], self.jacobian_of(buffer_input(arg[0])).data)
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

    def has_eval_buffer(self):
        return True

    def eval_buffer(self, arg, res):
        write_output(res[0], self.value_of(buffer_input(arg[0])))
        return 0

    def has_jacobian(self):
        return True

    def get_jacobian(self, name, inames, onames, opts):
        return self.jacobian_callback

    def has_jac_sparsity(self, oind, iind):
        return True

    def get_jac_sparsity(self, oind, iind, symmetric):
        return self.sparsity
