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
Reading the instruction list through CasADi's Python API costs ~3 us an
instruction (the four legs' base-wrench Hessians of Figure 4.10: 2.2 s), so
the program read from it is kept in the kernels' cache
(:func:`codesign_nlp.native.cache_folder` ``/sx``, keyed by a hash of the
function's serialisation, checked to fit the function when read back) and
later processes read it in milliseconds (:func:`cached_program`). Where the C
kernels are not available or the function uses an operation the
interpreter does not know, the points go through CasADi's own mapped
function (:class:`~codesign_nlp.nlp.callbacks.BufferedFunction`).
"""

from __future__ import annotations

import hashlib
import os
import zipfile
from pathlib import Path
from typing import Sequence

import casadi as ca
import numpy as np

from codesign_nlp import native
from codesign_nlp.io import write_npz_atomic
from codesign_nlp.nlp.callbacks import BufferedFunction

__all__ = [
    "BatchedSX",
    "KERNEL_OPERATIONS",
    "KERNEL_OPERATIONS_VERSION",
    "PROGRAM_CACHE_BYTES",
    "PROGRAM_FIELDS",
    "cached_program",
    "program_of",
    "prune_programs",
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
PROGRAM_CACHE_BYTES = 512 * 2**20
"""Most disk space the kept programs take (a Figure 4.10 solve keeps 16 programs, ~25 MB)."""
KERNEL_OPERATIONS_VERSION = 1
"""Bumped when :data:`KERNEL_OPERATIONS` or the program's layout changes (it keys the kept programs)."""


PROGRAM_FIELDS = ("code", "a", "b", "out", "constant")
"""The arrays of a program: the interpreter's operation codes, first and second argument registers (an input's
entry for an input, 0 where unused), the result register (an output's entry for an output) and the constants."""


def program_of(function: ca.Function) -> dict[str, np.ndarray] | None:
    """The interpreter's program of an SX function: :data:`PROGRAM_FIELDS` from its instruction list.

    Registers are the function's work vector (``sz_w`` rows); inputs and outputs are numbered over all their
    nonzeros in order. None when an operation is not in :data:`KERNEL_OPERATIONS`.
    """
    n = function.n_instructions()
    operations = [function.instruction_id(k) for k in range(n)]
    if not all(op in KERNEL_OPERATIONS for op in operations):
        return None
    input_offsets = np.cumsum([0] + [function.nnz_in(i) for i in range(function.n_in())])
    output_offsets = np.cumsum([0] + [function.nnz_out(i) for i in range(function.n_out())])
    code = np.array([KERNEL_OPERATIONS[op] for op in operations], dtype=np.int64)
    a, b, out = np.zeros(n, dtype=np.int64), np.zeros(n, dtype=np.int64), np.zeros(n, dtype=np.int64)
    constant = np.zeros(n)
    for k, op in enumerate(operations):
        arguments, results = function.instruction_input(k), function.instruction_output(k)
        if op == ca.OP_INPUT:
            a[k], out[k] = input_offsets[arguments[0]] + arguments[1], results[0]
        elif op == ca.OP_OUTPUT:
            a[k], out[k] = arguments[0], output_offsets[results[0]] + results[1]
        else:
            out[k] = results[0]
            if len(arguments) > 0:
                a[k] = arguments[0]
            if len(arguments) > 1:
                b[k] = arguments[1]
            if op == ca.OP_CONST:
                constant[k] = function.instruction_constant(k)
    return {"code": code, "a": a, "b": b, "out": out, "constant": constant}


def cached_program(function: ca.Function, folder: Path,
                   limit_bytes: int = PROGRAM_CACHE_BYTES) -> dict[str, np.ndarray] | None:
    """:func:`program_of`, kept in folder under a hash of the function's serialisation (and CasADi's version).

    Reading the instruction list costs ~3 us an instruction through CasADi's Python API (0.4-0.7 s for each leg's
    126 000-instruction base-wrench Hessian); the serialisation ~1 us. A file that cannot be read is rebuilt; a
    folder that cannot be written only skips the keeping. After a new program is written, the folder is pruned
    to limit_bytes, least recently used first (:func:`prune_programs`).
    """
    try:
        text = function.serialize()
    except RuntimeError:  # not serialisable: read it every time
        return program_of(function)
    digest = hashlib.sha256(f"{ca.__version__}\0{KERNEL_OPERATIONS_VERSION}\0".encode() + text.encode())
    path = Path(folder) / f"program-{digest.hexdigest()[:32]}.npz"
    try:
        with np.load(path) as stored:
            kept = {k: np.ascontiguousarray(stored[k]) for k in PROGRAM_FIELDS}
        if _fits(kept, function):
            os.utime(path)  # recently used: the last to be pruned
            return kept
    except (OSError, ValueError, KeyError, zipfile.BadZipFile):
        pass
    program = program_of(function)
    if program is not None:
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            write_npz_atomic(path, **program)
            prune_programs(path.parent, limit_bytes)
        except OSError:
            pass
    return program


def prune_programs(folder: Path, limit_bytes: int = PROGRAM_CACHE_BYTES) -> None:
    """Remove the least recently used kept programs of folder until they take at most limit_bytes (a sweep whose
    points build different functions would otherwise grow the folder without bound)."""
    entries = []
    for path in Path(folder).glob("program-*.npz"):
        try:
            stat = path.stat()
        except OSError:  # removed meanwhile by another process
            continue
        entries.append((stat.st_mtime, stat.st_size, path))
    total = sum(size for _, size, _ in entries)
    for _, size, path in sorted(entries):
        if total <= limit_bytes:
            break
        path.unlink(missing_ok=True)
        total -= size


def _fits(program: dict[str, np.ndarray], function: ca.Function) -> bool:
    """True when a kept program has the function's length, the interpreter's types and every register in range
    (the C interpreter does not check its indices)."""
    n = function.n_instructions()
    if any(program[k].shape != (n,) for k in PROGRAM_FIELDS) or program["constant"].dtype != np.float64:
        return False
    if any(program[k].dtype != np.int64 for k in ("code", "a", "b", "out")):
        return False
    code, a, b, out = program["code"], program["a"], program["b"], program["out"]
    if n == 0:
        return True
    work = function.sz_w()
    n_inputs = sum(function.nnz_in(i) for i in range(function.n_in()))
    n_outputs = sum(function.nnz_out(i) for i in range(function.n_out()))
    is_input, is_output = code == KERNEL_OPERATIONS[ca.OP_INPUT], code == KERNEL_OPERATIONS[ca.OP_OUTPUT]
    a_limit = np.where(is_input, n_inputs, work)
    out_limit = np.where(is_output, n_outputs, work)
    return bool(code.min() >= 0 and code.max() <= max(KERNEL_OPERATIONS.values()) and a.min() >= 0
                and b.min() >= 0 and out.min() >= 0 and np.all(a < a_limit) and np.all(b < max(work, 1))
                and np.all(out < out_limit))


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
        input_offsets = np.cumsum([0] + self._sizes)
        output_offsets = np.cumsum([0] + [function.nnz_out(i) for i in range(function.n_out())])
        self._library = native.library()
        program = None if self._library is None else cached_program(function, native.cache_folder() / "sx")
        self.compiled = program is not None
        if not self.compiled:
            self._fallback = BufferedFunction(function, n_points, shared)
            return
        self._code, self._a, self._b, self._out, self._constant = (program[k] for k in PROGRAM_FIELDS)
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
