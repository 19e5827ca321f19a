"""The package's C kernels: built by the system's C compiler at first use, cached on disk, called through ctypes.

Three C99 sources sit beside this file:

* ``dynamics.c``: the closed-form recursive differential dynamics, four
  samples at a time in the lanes of a SIMD vector
  (:mod:`codesign_nlp.dynamics.compiled` calls it);
* ``sx_vm.c``: CasADi SX instruction lists run on many points at once
  (:mod:`codesign_nlp.nlp.batched_sx`);
* ``gram.c``: the upper triangle of ``J^T J`` in SciPy's summation order
  (:mod:`codesign_nlp.solvers.gram`).

:func:`library` compiles them once into one shared library (each source with
its own flags: reassociation and contraction for the dynamics, exact IEEE
arithmetic for the other two, whose results must equal CasADi's and SciPy's
to the last bit), keyed by a hash of the sources, the flags, the compiler
and the processor, under :func:`cache_folder`; later processes load the
cached file (``ctypes.CDLL``, about a millisecond). The build writes into a
temporary folder and renames the library into place, so that processes
building at once never load a half-written file.

Why C through ctypes rather than numba (the earlier route): importing numba
and its first call cost about 0.45 s of every command's start-up, more than
the whole 2-R solve; the scalar C kernel was as fast as numba's and the
four-lane one takes half its time (measured in ``scripts/bench_scaling.py``
and ``scripts/bench_startup.py``, README). A first build takes about 3 s.

The compiler is ``$CC``, else ``cc``, ``gcc`` or ``clang`` on the ``PATH``.
Where none exists or the build fails, :func:`library` warns once and returns
None, and every caller falls back to its NumPy or CasADi path (same numbers,
slower). ``CODESIGN_NLP_NATIVE=0`` forces that fallback;
``CODESIGN_NLP_CACHE`` moves the cache (default
``$XDG_CACHE_HOME/codesign_nlp``, else ``~/.cache/codesign_nlp``; a folder
that cannot be used is followed by one in the system's temporary folder).
The SX programs of :mod:`codesign_nlp.nlp.batched_sx` are kept in its ``sx``
sub-folder.
"""

from __future__ import annotations

import ctypes
import functools
import hashlib
import os
import platform
import shlex
import shutil
import subprocess
import sys
import tempfile
import warnings
from dataclasses import dataclass
from pathlib import Path

from codesign_nlp.exceptions import NativeBuildError

__all__ = [
    "EXACT_FLAGS",
    "FAST_FLAGS",
    "NativeLibrary",
    "NativeSource",
    "SOURCES",
    "build",
    "cache_folder",
    "find_compiler",
    "library",
    "portable",
]

FAST_FLAGS = ("-O3", "-march=native", "-fno-math-errno", "-fno-trapping-math", "-fassociative-math",
              "-fno-signed-zeros", "-freciprocal-math", "-ffp-contract=fast")
"""The dynamics kernel's flags: numba's former ``fastmath={"reassoc", "contract", "nsz", "arcp"}`` (no
finite-math assumption: the callers check the inputs finite), for this processor."""
EXACT_FLAGS = ("-O3", "-march=native", "-ffp-contract=off")
"""IEEE arithmetic as written (no contraction into fused multiply-adds, no reassociation: vectorised loops
stay exact): bit-identical results."""
_COMMON_FLAGS = ("-std=c99", "-fPIC")
_LIBRARY_NAME = "codesign_kernels"


@dataclass(frozen=True)
class NativeSource:
    """One C source of the library and its compiler flags."""

    name: str
    flags: tuple[str, ...]

    @property
    def path(self) -> Path:
        """The source file, beside this module."""
        return Path(__file__).with_name(self.name)


SOURCES = (
    NativeSource("dynamics.c", FAST_FLAGS),
    NativeSource("gram.c", EXACT_FLAGS),
    NativeSource("sx_vm.c", EXACT_FLAGS),
)
"""The library's sources, each compiled to an object with its flags, then linked together."""

_POINTER = ctypes.c_void_p
_INT = ctypes.c_int
_INT64 = ctypes.c_int64
_DOUBLE = ctypes.c_double
_SIGNATURES = {
    # name: (result, arguments)
    "codesign_inverse_dynamics": (_INT, (_INT, _INT) + (_POINTER,) * 10),
    "codesign_derivatives": (_INT, (_INT, _INT) + (_POINTER,) * 16),
    "codesign_inputs_clearly_valid": (_INT, (_INT, _INT) + (_POINTER,) * 8 + (_DOUBLE,)),
    "codesign_sx_run": (None, (_INT64,) + (_POINTER,) * 5 + (_INT64,) + (_POINTER,) * 3),
    "codesign_gram_accumulate": (_INT, (_POINTER, _POINTER, _INT64) + (_POINTER,) * 8),
}


class NativeLibrary:
    """The loaded shared library, its functions typed (arrays are passed as ``ndarray.ctypes.data``).

    Attributes:
        path: The shared library file.
        inverse_dynamics, derivatives, inputs_clearly_valid: ``dynamics.c``'s
            ``codesign_*`` functions (signatures documented there).
        sx_run: ``sx_vm.c``'s ``codesign_sx_run``.
        gram_accumulate: ``gram.c``'s ``codesign_gram_accumulate``.
    """

    def __init__(self, path: Path):
        self.path = Path(path)
        self._cdll = ctypes.CDLL(str(self.path))
        functions = {}
        for name, (result, arguments) in _SIGNATURES.items():
            function = getattr(self._cdll, name)
            function.restype = result
            function.argtypes = arguments
            functions[name.removeprefix("codesign_")] = function
        self.inverse_dynamics = functions["inverse_dynamics"]
        self.derivatives = functions["derivatives"]
        self.inputs_clearly_valid = functions["inputs_clearly_valid"]
        self.sx_run = functions["sx_run"]
        self.gram_accumulate = functions["gram_accumulate"]


def find_compiler() -> str | None:
    """The C compiler's command: ``$CC`` (its first word found on the PATH, its other words kept: ``ccache gcc``,
    ``gcc -m64``), else ``cc``, ``gcc``, ``clang``; None if none is found."""
    words = shlex.split(os.environ.get("CC", ""))
    if words:
        found = shutil.which(words[0])
        return None if found is None else shlex.join([found, *words[1:]])
    for name in ("cc", "gcc", "clang"):
        found = shutil.which(name)
        if found is not None:
            return found
    return None


def cache_folder() -> Path:
    """Where built libraries are kept: ``$CODESIGN_NLP_CACHE``, else ``$XDG_CACHE_HOME/codesign_nlp``, else
    ``~/.cache/codesign_nlp``."""
    if os.environ.get("CODESIGN_NLP_CACHE"):
        return Path(os.environ["CODESIGN_NLP_CACHE"])
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "codesign_nlp"


def _processor() -> str:
    """What ``-march=native`` depends on: the machine and, on Linux, the CPU's model and feature flags."""
    identity = [platform.machine(), platform.system()]
    try:
        with open("/proc/cpuinfo", encoding="utf-8", errors="replace") as cpuinfo:
            for line in cpuinfo:
                if line.startswith(("model name", "flags", "Features", "CPU part")):
                    identity.append(line.strip())
                elif not line.strip():  # the first processor's block is enough
                    break
    except OSError:
        identity.append(platform.processor())
    return "\n".join(identity)


def _library_path(folder: Path, compiler: str, sources: tuple[NativeSource, ...]) -> Path:
    """The cached library's file: its name carries a hash of everything the build depends on."""
    digest = hashlib.sha256()
    for part in (compiler, _processor(), sys.platform, *_COMMON_FLAGS):
        digest.update(part.encode() + b"\0")
    for source in sources:
        digest.update(source.name.encode() + b"\0" + " ".join(source.flags).encode() + b"\0")
        digest.update(source.path.read_bytes())
    return folder / f"lib{_LIBRARY_NAME}-{digest.hexdigest()[:20]}.so"


def _run_compiler(arguments: list[str]) -> None:
    """One compiler call; NativeBuildError with its output if it fails."""
    try:
        done = subprocess.run(arguments, capture_output=True, text=True, timeout=300)
    except (OSError, subprocess.TimeoutExpired) as error:
        raise NativeBuildError(f"the C compiler could not run ({' '.join(arguments[:1])}): {error}") from error
    if done.returncode != 0:
        output = (done.stderr or done.stdout).strip()[-2000:]
        raise NativeBuildError(f"the C compiler failed (exit {done.returncode}): {' '.join(arguments)}\n{output}")


def build(folder: Path | None = None, compiler: str | None = None,
          sources: tuple[NativeSource, ...] = SOURCES) -> Path:
    """The shared library of the sources, built into folder if it is not there yet.

    Args:
        folder: The cache (default :func:`cache_folder`; created).
        compiler: The C compiler's command, words split as by a shell (default :func:`find_compiler`).
        sources: The sources and their flags (default :data:`SOURCES`).

    Returns:
        The library's path (``lib<name>-<hash>.so``).

    Raises:
        NativeBuildError: no compiler, or a failing compilation (its message
            carries the compiler's output).
        OSError: folder cannot be written.
    """
    compiler = compiler or find_compiler()
    if compiler is None:
        raise NativeBuildError("no C compiler found (set CC, or install cc, gcc or clang)")
    command = shlex.split(compiler)
    folder = cache_folder() if folder is None else Path(folder)
    target = _library_path(folder, compiler, sources)
    if target.is_file():
        return target
    folder.mkdir(parents=True, exist_ok=True)
    scratch = Path(tempfile.mkdtemp(prefix="build-", dir=folder))
    try:
        objects = []
        for source in sources:
            obj = scratch / (source.path.stem + ".o")
            _run_compiler([*command, *_COMMON_FLAGS, *source.flags, "-c", str(source.path), "-o", str(obj)])
            objects.append(str(obj))
        built = scratch / target.name
        _run_compiler([*command, "-shared", *objects, "-o", str(built), "-lm"])
        os.replace(built, target)  # atomic: another process sees the whole file or none
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
    return target


def portable(sources: tuple[NativeSource, ...]) -> tuple[NativeSource, ...]:
    """The sources without ``-march=native`` (for a compiler that does not know it, e.g. some clang on arm64)."""
    return tuple(NativeSource(s.name, tuple(f for f in s.flags if f != "-march=native")) for s in sources)


def _build_with_fallback(folder: Path) -> Path:
    """:func:`build` of :data:`SOURCES`, else of their :func:`portable` flags; the first error if both fail."""
    try:
        return build(folder)
    except NativeBuildError as error:
        if find_compiler() is None:
            raise
        try:
            return build(folder, sources=portable(SOURCES))
        except NativeBuildError:
            raise error from None


@functools.cache
def library() -> NativeLibrary | None:
    """The package's C kernels, built at the first call of a process that finds no cached build; None (with one
    RuntimeWarning) where they cannot be built or loaded, or when ``CODESIGN_NLP_NATIVE=0``.

    A compiler that refuses the flags is tried once more without ``-march=native``; a cache folder that cannot
    be written or loaded from (e.g. mounted ``noexec``) is followed by one in the system's temporary folder.
    """
    if os.environ.get("CODESIGN_NLP_NATIVE", "1").strip() == "0":
        return None
    user = str(os.getuid()) if os.name == "posix" else "user"
    problem = ""
    for folder in (cache_folder(), Path(tempfile.gettempdir()) / f"codesign_nlp-{user}"):
        try:
            return NativeLibrary(_build_with_fallback(folder))
        except OSError as error:  # this folder: the next one may do
            problem = f"{folder}: {error}"
        except NativeBuildError as error:  # the compiler: no folder helps
            problem = str(error)
            break
    warnings.warn("codesign_nlp: the C kernels are not available, the NumPy and CasADi paths run instead "
                  f"(same results, slower): {problem}", RuntimeWarning, stacklevel=2)
    return None
