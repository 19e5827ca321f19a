"""Sweep files: a base problem file, axes of overrides, a multi-start block (``docs/sweeps.md``).

A sweep file (TOML) names a problem file and the points to solve it at::

    problem = "../planar_2r_three_tasks.toml"   # relative to the sweep file
    solver = "ipopt"                             # a registered solver (default ipopt)
    combine = "product"                          # or "zip" (axes of equal length)
    retries = 2                                  # deaths of a worker a point may survive
    set = { "solver.print_level" = 0 }           # overrides on every point

    [[axes]]
    key = "robot.design_rule.point_masses.joint2"
    range = { start = 0.25, stop = 4.0, num = 9 }   # or values = [...], or
                                                    # random = { low, high, num, seed }
    [multistart]
    starts = 16        # K initial designs drawn uniformly within the design bounds
    seed = 0
    tolerance = 1e-6   # relative effort difference of starts that reached the same optimum

Each point is the base problem's parsed TOML document with its overrides
written at dotted key paths (:mod:`codesign_nlp.app.sweep.keys`). A
multi-start draws u ~ U[0, 1]^n_xi once per start (seeded) and sets the
initial design xi0 = lower + u (upper - lower) of every axis point by moving
the inline ``robot.frames`` to the design ``DesignParametrization.design(xi0)``
(design variables have no initial-value key: the initial design is the
frames'). Every point is loaded by the problem-file loader before anything is
solved; a bad point raises :class:`~codesign_nlp.exceptions.SweepError`
naming the point and the key.

A point's content hash is the SHA-256 of the base problem text, its overrides,
the solver name and the package version; its results live in
``DIR/points/<hash>/``.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np
import tomli_w

from codesign_nlp.app.sweep.keys import KeyPath, parse_key_path, value_kind
from codesign_nlp.exceptions import CodesignError, SweepError
from codesign_nlp.problem.load import load_problem_text
from codesign_nlp.solvers.registry import SOLVERS
from codesign_nlp.version import __version__

__all__ = [
    "Axis",
    "COMBINE_MODES",
    "MultiStart",
    "Sweep",
    "SweepPoint",
    "absolute_path_overrides",
    "apply_overrides",
    "load_sweep",
    "point_hash",
    "point_text",
]

COMBINE_MODES = ("product", "zip")
_TOP_KEYS = ("problem", "solver", "combine", "retries", "set", "axes", "multistart")
_AXIS_SOURCES = ("values", "range", "random")
_HASH_LENGTH = 20  # hex digits of a point folder name (80 bits)

Override = tuple[str, Any]


@dataclass(frozen=True)
class Axis:
    """One swept key and its values.

    Attributes:
        key: The dotted key path into the problem file.
        values: The values, in order (floats for ``range`` and ``random``).
    """

    key: str
    values: tuple[Any, ...]


@dataclass(frozen=True)
class MultiStart:
    """K seeded random initial designs within the design variables' bounds.

    Attributes:
        starts: K >= 1.
        seed: Seed of :func:`numpy.random.default_rng`.
        tolerance: Relative effort difference under which two starts reached
            the same optimum [-].
    """

    starts: int
    seed: int
    tolerance: float = 1e-6

    def unit_draws(self, n_variables: int) -> np.ndarray:
        """(starts, n_variables) draws u ~ U[0, 1], the same for every axis point."""
        return np.random.default_rng(self.seed).random((self.starts, n_variables))


@dataclass(frozen=True)
class SweepPoint:
    """One problem to solve.

    Attributes:
        index: Position in the sweep (0-based).
        values: (axis key, value) of every axis.
        start: Multi-start index (None without a multi-start).
        overrides: Every (key path, value) written into the base document,
            in order (absolute paths, ``set``, axes, initial design).
        hash: Content hash (folder name under ``DIR/points``).
    """

    index: int
    values: tuple[Override, ...]
    start: int | None
    overrides: tuple[Override, ...]
    hash: str

    def describe(self) -> str:
        """``key = value, ...`` of the axes (and the start)."""
        parts = [f"{key} = {value!r}" for key, value in self.values]
        if self.start is not None:
            parts.append(f"start {self.start}")
        return ", ".join(parts) or "base problem"


@dataclass(frozen=True)
class Sweep:
    """A loaded and validated sweep file.

    Attributes:
        path: The sweep file.
        problem_path: The base problem file (absolute).
        problem_text: Its text.
        solver: The registered solver name.
        combine: ``"product"`` or ``"zip"``.
        retries: Worker deaths a point may survive before it is recorded as failed.
        axes: The axes, in file order.
        multistart: The multi-start block, or None.
        points: Every point, validated.
    """

    path: Path
    problem_path: Path
    problem_text: str
    solver: str
    combine: str
    retries: int
    axes: tuple[Axis, ...]
    multistart: MultiStart | None
    points: tuple[SweepPoint, ...]

    @property
    def axis_keys(self) -> tuple[str, ...]:
        return tuple(axis.key for axis in self.axes)


def apply_overrides(text: str, overrides: Sequence[Override]) -> dict:
    """The parsed TOML document of text with every override written at its key path.

    Raises:
        SweepError: a key path that cannot be written (see :class:`KeyPath`).
    """
    document = tomllib.loads(text)
    for key, value in overrides:
        parse_key_path(key).set(document, value)
    return document


def point_text(text: str, overrides: Sequence[Override]) -> str:
    """The TOML text of a point: the base text's document, overrides applied, re-serialised."""
    return tomli_w.dumps(apply_overrides(text, overrides))


def point_hash(text: str, overrides: Sequence[Override], solver: str) -> str:
    """Content hash of a point: SHA-256 of problem text, overrides, solver and package version."""
    content = json.dumps({"problem": text, "overrides": [list(o) for o in overrides], "solver": solver,
                          "version": __version__}, sort_keys=True)
    return hashlib.sha256(content.encode("utf-8")).hexdigest()[:_HASH_LENGTH]


# ----------------------------------------------------------------- reading
class _Reader:
    """Strict reading of one table of the sweep file (errors start with the file and key)."""

    def __init__(self, data: Mapping[str, Any], where: str, file: str):
        self.data, self.where, self.file = data, where, file

    def fail(self, key: str | None, message: str) -> SweepError:
        where = ".".join(p for p in (self.where, key) if p)
        return SweepError(f"{self.file}: {where + ' ' if where else ''}{message}")

    def check_keys(self, allowed: Sequence[str]) -> None:
        for key in self.data:
            if key not in allowed:
                raise self.fail(key, f"is not a sweep-file key here (allowed: {', '.join(allowed)})")

    def get(self, key: str, kind: str, default: Any = None) -> Any:
        if key not in self.data:
            if default is None:
                raise self.fail(key, "is required")
            return default
        value = self.data[key]
        if kind == "integer" and (isinstance(value, bool) or not isinstance(value, int)):
            raise self.fail(key, f"must be an integer, got {value!r}")
        if kind != "integer" and value_kind(value) != kind:
            raise self.fail(key, f"must be a {kind}, got {value_kind(value)} {value!r}")
        if kind == "number" and not math.isfinite(value):
            raise self.fail(key, f"must be finite, got {value!r}")
        return value


def _axis_values(t: _Reader) -> tuple[Any, ...]:
    sources = [s for s in _AXIS_SOURCES if s in t.data]
    if len(sources) != 1:
        raise t.fail(None, f"needs exactly one of {', '.join(_AXIS_SOURCES)}, got {sources or 'none'}")
    source = sources[0]
    if source == "values":
        values = t.get("values", "array")
        if not values:
            raise t.fail("values", "is empty (an axis needs at least one value)")
        return tuple(values)
    block = _Reader(t.get(source, "table"), f"{t.where}.{source}", t.file)
    if source == "range":
        block.check_keys(("start", "stop", "num"))
        start, stop, num = block.get("start", "number"), block.get("stop", "number"), block.get("num", "integer")
        if num < 1:
            raise block.fail("num", f"must be >= 1 (an axis needs at least one value), got {num}")
        return tuple(float(v) for v in np.linspace(start, stop, num))
    block.check_keys(("low", "high", "num", "seed"))
    low, high = block.get("low", "number"), block.get("high", "number")
    num, seed = block.get("num", "integer"), block.get("seed", "integer")
    if num < 1:
        raise block.fail("num", f"must be >= 1 (an axis needs at least one value), got {num}")
    if not low <= high:
        raise block.fail("high", f"must be >= low = {low}, got {high}")
    return tuple(float(v) for v in np.random.default_rng(seed).uniform(low, high, num))


def _check_axis_values(t: _Reader, key: KeyPath, values: Sequence[Any], document: dict) -> None:
    """Each value has the kind (and array length) of the file's value at key, when the file has one."""
    key.check_settable(document)
    if not key.exists(document):
        return
    current = key.get(document)
    for k, value in enumerate(values):
        if value_kind(value) != value_kind(current):
            raise t.fail(None, f"value [{k}] {value!r} for '{key.text}' is a {value_kind(value)}; the problem "
                               f"file has a {value_kind(current)} there ({current!r})")
        if isinstance(current, list) and len(value) != len(current):
            raise t.fail(None, f"value [{k}] {value!r} for '{key.text}' has {len(value)} entries; the problem "
                               f"file's has {len(current)}")


def absolute_path_overrides(document: dict, folder: Path) -> list[Override]:
    """Overrides making the problem's relative paths (``robot.urdf``, csv trajectories) absolute."""
    overrides = []
    urdf = document.get("robot", {}).get("urdf")
    if isinstance(urdf, str):
        overrides.append(("robot.urdf", str((folder / urdf).resolve())))
    for k, task in enumerate(document.get("tasks", [])):
        trajectory = task.get("trajectory", {}) if isinstance(task, dict) else {}
        if trajectory.get("kind") == "csv" and isinstance(trajectory.get("path"), str):
            overrides.append((f"tasks[{k}].trajectory.path", str((folder / trajectory["path"]).resolve())))
    return overrides


def _initial_design_overrides(problem, document: dict, u: np.ndarray, file: str) -> list[Override]:
    """Overrides moving the inline frames to the design of xi0 = lower + u (upper - lower)."""
    design = problem.build_design()
    parametrization = problem.build_parametrization(design)
    lower, upper = parametrization.lower, parametrization.upper
    infinite = [n for n, lo, hi in zip(parametrization.names, lower, upper) if not (np.isfinite(lo) and np.isfinite(hi))]
    if infinite:
        raise SweepError(f"{file}: multistart needs finite bounds on every design variable, not on {infinite}")
    moved = parametrization.design(lower + u * (upper - lower))
    frames = document["robot"]["frames"]
    overrides: list[Override] = []
    for k, frame in enumerate(frames):
        name = frame["name"]
        before, after = design.placement(name), moved.placement(name)
        if not np.allclose(after[:3, 3], before[:3, 3], rtol=0.0, atol=0.0):
            overrides.append((f"robot.frames[{k}].position", [float(v) for v in after[:3, 3]]))
        if not np.allclose(after[:3, :3], before[:3, :3], rtol=0.0, atol=1e-15):
            if "z_axis" in frame:
                raise SweepError(f"{file}: multistart rotates frame '{name}', which gives z_axis "
                                 f"(give it a rotation matrix instead)")
            overrides.append((f"robot.frames[{k}].rotation", [[float(v) for v in row] for row in after[:3, :3]]))
    return overrides


def _parse_multistart(t: _Reader) -> MultiStart:
    t.check_keys(("starts", "seed", "tolerance"))
    starts, seed = t.get("starts", "integer"), t.get("seed", "integer", 0)
    tolerance = t.get("tolerance", "number", 1e-6)
    if starts < 1:
        raise t.fail("starts", f"must be >= 1, got {starts}")
    if tolerance < 0:
        raise t.fail("tolerance", f"must be >= 0, got {tolerance}")
    return MultiStart(starts, seed, float(tolerance))


def load_sweep(path: str | Path) -> Sweep:
    """Read a sweep file and validate every point with the problem-file loader.

    Args:
        path: The sweep ``.toml`` file.

    Returns:
        The :class:`Sweep` with its points.

    Raises:
        SweepError: an unreadable file, an unknown key, an axis key that does
            not exist in the problem file, a value of the wrong type, an
            empty axis, a zip of axes of unequal length, an unknown solver,
            two identical points, or a point the problem-file loader rejects
            (the message names the point and the key).
    """
    path = Path(path)
    file = str(path)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except OSError as error:
        raise SweepError(f"{file}: cannot read sweep file ({error.strerror or error})") from None
    except (UnicodeDecodeError, tomllib.TOMLDecodeError) as error:
        raise SweepError(f"{file}: invalid TOML: {error}") from None
    root = _Reader(data, "", file)
    root.check_keys(_TOP_KEYS)
    problem_path = (path.parent / root.get("problem", "string")).resolve()
    try:
        problem_text = problem_path.read_text(encoding="utf-8")
        base = tomllib.loads(problem_text)
    except OSError as error:
        raise root.fail("problem", f"'{problem_path}' cannot be read ({error.strerror or error})") from None
    except tomllib.TOMLDecodeError as error:
        raise root.fail("problem", f"'{problem_path}' is not valid TOML: {error}") from None
    solver = root.get("solver", "string", "ipopt")
    if solver not in SOLVERS:
        raise root.fail("solver", f"'{solver}' is not a registered solver (choose from {', '.join(SOLVERS.names())})")
    combine = root.get("combine", "string", "product")
    if combine not in COMBINE_MODES:
        raise root.fail("combine", f"must be one of {', '.join(COMBINE_MODES)}, got {combine!r}")
    retries = root.get("retries", "integer", 2)
    if retries < 0:
        raise root.fail("retries", f"must be >= 0, got {retries}")

    fixed = absolute_path_overrides(base, problem_path.parent)
    for key, value in root.get("set", "table", {}).items():
        try:
            parse_key_path(key).check_settable(base)
        except SweepError as error:
            raise root.fail("set", str(error)) from None
        fixed.append((key, value))

    axes = []
    for k, table in enumerate(root.get("axes", "array", [])):
        if not isinstance(table, dict):
            raise root.fail(f"axes[{k}]", "must be a table ([[axes]])")
        t = _Reader(table, f"axes[{k}]", file)
        t.check_keys(("key",) + _AXIS_SOURCES)
        try:
            key = parse_key_path(t.get("key", "string"))
            values = _axis_values(t)
            _check_axis_values(t, key, values, base)
        except SweepError as error:
            message = str(error)
            raise (error if message.startswith(file) else t.fail(None, message)) from None
        axes.append(Axis(key.text, values))
    if combine == "zip" and len({len(a.values) for a in axes}) > 1:
        lengths = ", ".join(f"{a.key}: {len(a.values)}" for a in axes)
        raise root.fail("combine", f"= 'zip' needs axes of equal length, got {lengths}")
    multistart = _parse_multistart(_Reader(root.get("multistart", "table"), "multistart", file)) \
        if "multistart" in data else None

    value_lists = [a.values for a in axes]
    combos = list(zip(*value_lists) if combine == "zip" else itertools.product(*value_lists)) if axes else [()]
    points: list[SweepPoint] = []
    seen: dict[str, int] = {}
    draws = None
    for combo in combos:
        values = tuple(zip((a.key for a in axes), combo))
        overrides = fixed + list(values)
        problem = _validated(problem_text, overrides, problem_path, file, len(points), values, None)
        starts: list[tuple[int | None, list[Override]]] = [(None, overrides)]
        if multistart is not None:
            if "frames" not in base.get("robot", {}):
                raise root.fail("multistart", "needs a robot given by inline [[robot.frames]] (its initial design)")
            draws = multistart.unit_draws(problem.build_parametrization().n_variables) if draws is None else draws
            document = apply_overrides(problem_text, overrides)
            starts = [(s, overrides + _initial_design_overrides(problem, document, u, file))
                      for s, u in enumerate(draws)]
        for start, point_overrides in starts:
            if start is not None:
                _validated(problem_text, point_overrides, problem_path, file, len(points), values, start)
            digest = point_hash(problem_text, point_overrides, solver)
            if digest in seen:
                raise SweepError(f"{file}: points {seen[digest]} and {len(points)} are the same problem "
                                 f"({SweepPoint(0, values, start, (), '').describe()})")
            seen[digest] = len(points)
            points.append(SweepPoint(len(points), values, start, tuple(point_overrides), digest))
    return Sweep(path, problem_path, problem_text, solver, combine, retries, tuple(axes), multistart, tuple(points))


def _validated(text: str, overrides: Sequence[Override], problem_path: Path, file: str, index: int,
               values: Sequence[Override], start: int | None):
    """The point's problem, loaded from its text; a rejected point is a SweepError naming it."""
    described = SweepPoint(index, tuple(values), start, (), "").describe()
    try:
        return load_problem_text(point_text(text, overrides), problem_path)
    except CodesignError as error:
        raise SweepError(f"{file}: point {index} ({described}): {error}") from None
