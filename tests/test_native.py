"""Tests of codesign_nlp.native: the C kernels' build, cache, failures and the fallback where they are missing."""

from __future__ import annotations

import os
import tempfile
import warnings
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from codesign_nlp import native
from codesign_nlp.dynamics import chain, compiled
from codesign_nlp.exceptions import DynamicsError, NativeBuildError
from codesign_nlp.nlp.batched_sx import BatchedSX
from codesign_nlp.nlp.callbacks import BufferedFunction

needs_compiler = pytest.mark.skipif(native.find_compiler() is None, reason="no C compiler on this machine")


@pytest.fixture
def fresh_library(monkeypatch, tmp_path):
    """native.library() re-evaluated with an empty cache folder (restored afterwards)."""
    monkeypatch.setenv("CODESIGN_NLP_CACHE", str(tmp_path / "cache"))
    (tmp_path / "tmp").mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path / "tmp"))  # the fallback folder (gettempdir caches it)
    native.library.cache_clear()
    yield tmp_path
    native.library.cache_clear()


@needs_compiler
def test_build_is_cached_and_keyed_by_the_sources_and_flags(tmp_path):
    """A second build returns the same file untouched; other flags give another file; the library loads."""
    first = native.build(tmp_path)
    stamp = first.stat().st_mtime_ns
    assert native.build(tmp_path) == first and first.stat().st_mtime_ns == stamp
    other = tuple(native.NativeSource(s.name, s.flags + ("-DCODESIGN_TEST_FLAG",)) for s in native.SOURCES)
    assert native.build(tmp_path, sources=other) != first
    assert not [p for p in tmp_path.iterdir() if p.name.startswith("build-")]  # scratch folders removed
    loaded = native.NativeLibrary(first)
    assert loaded.derivatives is not None and loaded.sx_run is not None


def test_missing_compiler_is_a_clear_error(monkeypatch, tmp_path):
    """No compiler on the PATH: NativeBuildError naming the CC variable."""
    monkeypatch.setenv("CC", "no-such-compiler-xyz")
    assert native.find_compiler() is None
    with pytest.raises(NativeBuildError, match="no C compiler found.*set CC"):
        native.build(tmp_path)


def test_failing_compiler_reports_its_output(tmp_path):
    """A compiler that exits non-zero gives NativeBuildError with its exit status and output."""
    script = tmp_path / "cc"
    script.write_text("#!/bin/sh\necho 'broken compiler says no' >&2\nexit 3\n")
    script.chmod(0o755)
    with pytest.raises(NativeBuildError, match=r"(?s)failed \(exit 3\).*broken compiler says no"):
        native.build(tmp_path / "cache", compiler=str(script))
    assert not list((tmp_path / "cache").glob("*.so"))  # no half-written library


def test_library_without_compiler_warns_once_and_falls_back(monkeypatch, fresh_library):
    """Without a compiler library() is None after one RuntimeWarning, and the chain functions use NumPy."""
    monkeypatch.setenv("CC", "no-such-compiler-xyz")
    with pytest.warns(RuntimeWarning, match="C kernels are not available.*no C compiler"):
        assert native.library() is None
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the second call is the cached None: no second warning
        assert native.library() is None
    assert not compiled.available() and chain.auto_method() == "closed_form"
    with pytest.raises(DynamicsError, match="needs the C kernel"):
        chain.serial_chain_derivatives(np.array([[0, 0, 0, 0, 0, 1.0]]), np.array([[1.0, 0, 0, 0, 1, 0, 1, 0, 0, 1]]),
                                       np.zeros((2, 1)), np.zeros((2, 1)), np.zeros((2, 1)), np.zeros(6),
                                       method="compiled")


def test_native_switch_off_gives_the_fallback_without_warning(monkeypatch, fresh_library, recwarn):
    """CODESIGN_NLP_NATIVE=0 forces the NumPy/CasADi paths, silently."""
    monkeypatch.setenv("CODESIGN_NLP_NATIVE", "0")
    assert native.library() is None
    assert not [w for w in recwarn if issubclass(w.category, RuntimeWarning)]


@needs_compiler
def test_damaged_cached_library_is_not_loaded(monkeypatch, fresh_library):
    """A cached file that is not a library (a crash mid-copy, a full disk) is passed over: the build goes to the
    temporary folder and loads."""
    folder = Path(os.environ["CODESIGN_NLP_CACHE"])
    target = native._library_path(folder, native.find_compiler(), native.SOURCES)
    folder.mkdir(parents=True)
    target.write_bytes(b"not a shared library")
    loaded = native.library()
    assert loaded is not None and loaded.path != target and loaded.path.is_file()
    assert loaded.path.parent.parent == fresh_library / "tmp"  # built in the temporary folder


def test_fallback_paths_give_the_same_numbers(monkeypatch, fresh_library):
    """Without the C kernels the batched SX function runs CasADi's map and the torques NumPy's closed form, with
    the same values as with them."""
    x = ca.SX.sym("x", 2)
    f = ca.Function("f", [x], [ca.vertcat(ca.sin(x[0]) * x[1], x[0] / (1 + x[1] ** 2))])
    points = np.random.default_rng(0).uniform(0.1, 1.0, (5, 2))
    expected = BufferedFunction(f, 5, [False])(points)
    screws = np.array([[0, 0, 0, 0, 0, 1.0], [0, -0.5, 0, 1.0, 0, 0]])
    inertias = np.tile([1.0, 0.1, 0, 0, 0.2, 0, 0.2, 0, 0, 0.2], (2, 1))
    q = np.random.default_rng(1).normal(size=(4, 2))
    reference = chain.serial_chain_derivatives(screws, inertias, q, q, q, np.array([0, 0, 9.81, 0, 0, 0.0]),
                                               method="closed_form")
    monkeypatch.setenv("CODESIGN_NLP_NATIVE", "0")
    native.library.cache_clear()
    batched = BatchedSX(f, 5, [False])
    assert not batched.compiled
    for got, want in zip(batched(points), expected):
        np.testing.assert_array_equal(got, want)
    tau, base = chain.serial_chain_inverse_dynamics(screws, inertias, q, q, q, np.array([0, 0, 9.81, 0, 0, 0.0]))
    np.testing.assert_allclose(tau, reference.tau, rtol=0, atol=1e-12 * np.abs(reference.tau).max())
    np.testing.assert_allclose(base, reference.base_wrench, rtol=0, atol=1e-12 * np.abs(reference.base_wrench).max())


@needs_compiler
def test_compiler_refusing_native_flags_gets_the_portable_build(monkeypatch, fresh_library):
    """A compiler that rejects -march=native (some clang on arm64) still gives a library, built without it."""
    script = fresh_library / "picky-cc"
    script.write_text('#!/bin/sh\nfor a in "$@"; do [ "$a" = "-march=native" ] && '
                      '{ echo "unsupported -march=native" >&2; exit 1; }; done\n'
                      f'exec {native.find_compiler()} "$@"\n')
    script.chmod(0o755)
    monkeypatch.setenv("CC", str(script))
    loaded = native.library()
    assert loaded is not None
    assert loaded.path == native._library_path(native.cache_folder(), str(script), native.portable(native.SOURCES))
    assert all("-march=native" not in s.flags for s in native.portable(native.SOURCES))


@needs_compiler
def test_compiler_command_with_arguments_is_kept_whole(monkeypatch, tmp_path):
    """CC with arguments (a wrapper such as ccache, or extra flags) is found by its first word and run whole."""
    compiler = native.find_compiler()
    monkeypatch.setenv("CC", f"{Path(compiler).name} -DCODESIGN_NLP_EXTRA_DEFINE=1")
    found = native.find_compiler()
    assert found == f"{compiler} -DCODESIGN_NLP_EXTRA_DEFINE=1"
    path = native.build(tmp_path, compiler=found)
    assert native.NativeLibrary(path).derivatives is not None


@needs_compiler
def test_kernel_without_joints_is_a_dynamics_error():
    """The C kernels refuse a chain of no joints with DynamicsError (not an out-of-memory report)."""
    empty = np.zeros((0, 6)), np.zeros((0, 10)), np.zeros((3, 0)), np.zeros((3, 0)), np.zeros((3, 0))
    six = np.zeros((3, 6)), np.zeros((3, 6)), np.zeros((3, 6))
    with pytest.raises(DynamicsError, match="at least one joint, got 0"):
        compiled.chain_derivatives(*empty, *six)
    with pytest.raises(DynamicsError, match="at least one joint, got 0"):
        compiled.chain_inverse_dynamics(*empty, *six)
