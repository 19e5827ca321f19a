"""A CasADi SX function evaluated on many points at once by a compiled interpreter.

CasADi's SX virtual machine runs one point at a time (about 8 ns an
instruction); the Hessian of one leg's base wrench has ~10^5 instructions,
so 161 samples cost ~0.2 s there, and compiling its generated C takes a
minute. :class:`BatchedSX` instead reads the function's instruction list
once (``Function.instruction_id`` / ``_input`` / ``_output`` /
``_constant``) and runs it with every work register a vector over the
points: one C interpreter (``codesign_nlp/native/sx_vm.c``, built once and
cached by :mod:`codesign_nlp.native`) runs any such list, so a new function
costs no compilation, and the dispatch per instruction is shared by all
points (measured: 8 ms for the 161 samples above, the same numbers as the
virtual machine to the last bit: exact IEEE arithmetic, no contraction).
Where the C kernels are not available or the function uses an operation the
interpreter does not know, the points go through CasADi's own mapped
function (:class:`~codesign_nlp.nlp.callbacks.BufferedFunction`).
"""

from __future__ import annotations

from typing import Sequence

import casadi as ca
import numpy as np

from codesign_nlp import native
from codesign_nlp.nlp.callbacks import BufferedFunction

__all__ = [
    "BatchedSX",
    "KERNEL_OPERATIONS",
]

KERNEL_OPERATIONS = {
    ca.OP_ASSIGN: 0, ca.OP_ADD: 1, ca.OP_SUB: 2, ca.OP_MUL: 3, ca.OP_DIV: 4, ca.OP_NEG: 5, ca.OP_SQRT: 6,
    ca.OP_SQ: 7, ca.OP_TWICE: 8, ca.OP_SIN: 9, ca.OP_COS: 10, ca.OP_INV: 11, ca.OP_IF_ELSE_ZERO: 12,
    ca.OP_LT: 13, ca.OP_LE: 14, ca.OP_NOT: 15, ca.OP_CONST: 16, ca.OP_INPUT: 17, ca.OP_OUTPUT: 18,
    ca.OP_EQ: 19, ca.OP_NE: 20, ca.OP_AND: 21, ca.OP_OR: 22, ca.OP_FABS: 23, ca.OP_EXP: 24, ca.OP_LOG: 25,
    ca.OP_TAN: 26, ca.OP_ATAN2: 27, ca.OP_FMIN: 28, ca.OP_FMAX: 29, ca.OP_CONSTPOW: 30, ca.OP_POW: 30,
    ca.OP_ACOS: 31, ca.OP_ASIN: 32, ca.OP_ATAN: 33, ca.OP_TANH: 34,
}
"""CasADi operation -> the interpreter's code (the operations ``codesign_sx_run`` of ``sx_vm.c`` knows)."""


class BatchedSX:
    """An SX function of one point run on P points at once (same interface as BufferedFunction).

    Args:
        function: The SX function of one point (dense inputs and outputs).
        n_points: P.
        shared: Per input, True if it is the same for every point (given once).

    Call it with one array per input: a shared input with the input's number
    of entries, a per-point input as a (P, entries) array. Each output comes
    back as a new (P, columns, rows) array: point j's matrix transposed
    (column-major), as :class:`~codesign_nlp.nlp.callbacks.BufferedFunction`.
    """

    def __init__(self, function: ca.Function, n_points: int, shared: Sequence[bool]):
        self.n_points = int(n_points)
        self.shared = [bool(s) for s in shared]
        self._sizes = [function.nnz_in(i) for i in range(function.n_in())]
        self._shapes = [(self.n_points, function.size2_out(i), function.size1_out(i)) for i in range(function.n_out())]
        n = function.n_instructions()
        operations = [function.instruction_id(k) for k in range(n)]
        self._library = native.library()
        self.compiled = self._library is not None and all(op in KERNEL_OPERATIONS for op in operations)
        if not self.compiled:
            self._fallback = BufferedFunction(function, n_points, shared)
            return
        input_offsets = np.cumsum([0] + self._sizes)
        output_offsets = np.cumsum([0] + [function.nnz_out(i) for i in range(function.n_out())])
        self._code = np.array([KERNEL_OPERATIONS[op] for op in operations], dtype=np.int64)
        self._a = np.zeros(n, dtype=np.int64)
        self._b = np.zeros(n, dtype=np.int64)
        self._out = np.zeros(n, dtype=np.int64)
        self._constant = np.zeros(n)
        for k, op in enumerate(operations):
            arguments, results = function.instruction_input(k), function.instruction_output(k)
            if op == ca.OP_INPUT:
                self._a[k], self._out[k] = input_offsets[arguments[0]] + arguments[1], results[0]
            elif op == ca.OP_OUTPUT:
                self._a[k], self._out[k] = arguments[0], output_offsets[results[0]] + results[1]
            else:
                self._out[k] = results[0]
                if len(arguments) > 0:
                    self._a[k] = arguments[0]
                if len(arguments) > 1:
                    self._b[k] = arguments[1]
                if op == ca.OP_CONST:
                    self._constant[k] = function.instruction_constant(k)
        self._output_offsets = output_offsets
        self._input_offsets = input_offsets
        self._inputs = np.zeros((input_offsets[-1], self.n_points))
        self._work = np.zeros((function.sz_w(), self.n_points))

    def __call__(self, *args: np.ndarray) -> list[np.ndarray]:
        """The outputs at the given inputs (see the class docstring for the layouts)."""
        if not self.compiled:
            return self._fallback(*args)
        if len(args) != len(self._sizes):
            raise ValueError(f"{len(args)} inputs given, {len(self._sizes)} expected")
        inputs = self._inputs  # one row per input entry, one column per point (rewritten at every call)
        for i, (a, size, shared) in enumerate(zip(args, self._sizes, self.shared)):
            a = np.asarray(a, dtype=float)
            if a.size != (size if shared else size * self.n_points):
                raise ValueError(f"input {i} has {a.size} entries, {size if shared else size * self.n_points} expected")
            rows = inputs[self._input_offsets[i] : self._input_offsets[i + 1]]
            rows[...] = a.reshape(size, 1) if shared else a.reshape(self.n_points, size).T
        outputs = np.empty((self._output_offsets[-1], self.n_points))
        self._library.sx_run(self._code.size, self._code.ctypes.data, self._a.ctypes.data, self._b.ctypes.data,
                             self._out.ctypes.data, self._constant.ctypes.data, self.n_points, inputs.ctypes.data,
                             outputs.ctypes.data, self._work.ctypes.data)
        return [outputs[lo:hi].T.reshape(shape).copy()
                for lo, hi, shape in zip(self._output_offsets[:-1], self._output_offsets[1:], self._shapes)]
