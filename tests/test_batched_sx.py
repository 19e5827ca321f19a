"""Tests of codesign_nlp.nlp.batched_sx: the batched SX interpreter equals CasADi's own evaluation."""

from __future__ import annotations

import os

import casadi as ca
import numpy as np
import pytest

from codesign_nlp.nlp import batched_sx
from codesign_nlp.nlp.batched_sx import BatchedSX
from codesign_nlp.nlp.callbacks import BufferedFunction


def _function() -> ca.Function:
    x, y = ca.SX.sym("x", 3), ca.SX.sym("y", 2, 2)
    e = ca.vertcat(
        ca.sin(x[0]) * y[0, 1] - ca.cos(x[1]) / y[1, 0], ca.if_else(x[1] < 0.5, x[2] ** 2, ca.sqrt(x[2])),
        ca.atan2(x[0], y[1, 1]), ca.fmin(x[0], y[0, 0]) + ca.fmax(x[1], 0.3), ca.exp(-x[1]) * ca.log(y[0, 0]),
        ca.fabs(x[0] - 0.5) + ca.tan(x[1]) + ca.tanh(x[2]) + ca.atan(y[1, 1]), ca.acos(0.5 * x[0]) + ca.asin(0.5 * x[1]),
        ca.if_else(ca.logic_and(x[0] <= 0.5, ca.logic_not(x[1] == 0.2)), 1.0, 2.0) * (x[2] ** 3) + 1 / x[0],
        ca.if_else(ca.logic_or(x[0] != 0.1, x[1] > 2.0), x[0], -x[0]) ** x[1],
    )
    H = ca.densify(ca.hessian(ca.dot(e, ca.DM.ones(e.shape[0])), x)[0])
    return ca.Function("f", [x, y], [ca.densify(ca.horzcat(e, 2 * e)), H])


def test_batched_evaluation_equals_casadi_on_every_point():
    """Every output of every point equals CasADi's mapped evaluation to the last bit (shared and per-point inputs)."""
    f = _function()
    rng = np.random.default_rng(0)
    x = rng.uniform(0.05, 0.95, 3)
    y = rng.uniform(0.2, 1.0, (9, 4))
    batched = BatchedSX(f, 9, [True, False])
    assert batched.compiled
    for got, expected in zip(batched(x, y), BufferedFunction(f, 9, [True, False])(x, y)):
        assert got.shape == expected.shape and np.array_equal(got, expected)
    point = f(x, y[4].reshape(2, 2).T)[0]  # row-major (P, 4) entries are column-major matrices
    np.testing.assert_array_equal(batched(x, y)[0][4], np.asarray(point).T)


def test_wrong_input_sizes_are_refused():
    """An input with the wrong number of entries raises ValueError naming it."""
    batched = BatchedSX(_function(), 5, [True, False])
    with pytest.raises(ValueError, match="input 1 has 4 entries, 20 expected"):
        batched(np.ones(3), np.ones(4))


def test_program_is_kept_and_read_back(monkeypatch, tmp_path):
    """A second reading of the same function comes from the kept file (CasADi's instruction list is not read
    again) and equals the first; the evaluation is unchanged."""
    f = _function()
    first = batched_sx.cached_program(f, tmp_path)
    assert len(list(tmp_path.glob("program-*.npz"))) == 1

    def refuse(function):
        raise AssertionError("the instruction list was read again")

    monkeypatch.setattr(batched_sx, "program_of", refuse)
    again = batched_sx.cached_program(f, tmp_path)
    for key in batched_sx.PROGRAM_FIELDS:
        assert np.array_equal(first[key], again[key]) and again[key].dtype == first[key].dtype


@pytest.mark.parametrize("damage", ["truncate", "out_of_range"])
def test_damaged_kept_program_is_rebuilt(tmp_path, damage):
    """A kept file that cannot be read, or whose registers do not fit the function, is replaced by a fresh
    reading (the C interpreter never sees an index out of range)."""
    f = _function()
    expected = batched_sx.program_of(f)
    batched_sx.cached_program(f, tmp_path)
    path = next(tmp_path.glob("program-*.npz"))
    if damage == "truncate":
        path.write_bytes(path.read_bytes()[:100])
    else:
        bad = dict(expected, out=expected["out"] + f.sz_w())
        np.savez(path, **bad)
    got = batched_sx.cached_program(f, tmp_path)
    for key in batched_sx.PROGRAM_FIELDS:
        assert np.array_equal(got[key], expected[key])


def test_kept_programs_are_pruned_least_recently_used_first(tmp_path):
    """Past the size limit the oldest kept programs go, and a program just read back counts as recent."""
    x = ca.SX.sym("x", 2)
    functions = [ca.Function(f"f{k}", [x], [ca.sin(x[0]) * x[1] + k + 1]) for k in range(4)]
    paths = []
    for k, f in enumerate(functions):
        batched_sx.cached_program(f, tmp_path)
        new = [p for p in tmp_path.glob("program-*.npz") if p not in paths]
        assert len(new) == 1
        paths.append(new[0])
        os.utime(new[0], (1000.0 + k, 1000.0 + k))  # written in this order, a second apart
    batched_sx.cached_program(functions[0], tmp_path)  # read back: now the most recent
    batched_sx.prune_programs(tmp_path, limit_bytes=paths[0].stat().st_size + paths[3].stat().st_size)
    assert sorted(p.name for p in tmp_path.glob("program-*.npz")) == sorted([paths[0].name, paths[3].name])
