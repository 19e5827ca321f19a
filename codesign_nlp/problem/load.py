"""Reading problem files: TOML tables into the :class:`~codesign_nlp.problem.spec.Problem`.

A problem file (``problems/*.toml``, read with :mod:`tomllib`) states *what*
is optimised (:mod:`codesign_nlp.problem.spec`). *How* it is solved lives in
its ``[solver]`` table, read into a separate
:class:`~codesign_nlp.solvers.settings.SolverSettings` by
:func:`load_solver_settings`, and how it is transcribed into an NLP in its
``[transcription]`` table, read into
:class:`~codesign_nlp.nlp.options.TranscriptionOptions` by
:func:`load_transcription_options` (neither is part of the ``Problem``). Every
key, its type, default and unit is documented in ``docs/problem-files.md``.

Validation is strict: an unknown key anywhere, a value of the wrong type, a
value out of range, a frame that does not exist, bounds that exclude the
initial design, ... all raise :class:`~codesign_nlp.exceptions.ProblemFileError`
whose message starts with the file and the dotted key path, e.g.
``planar.toml: tasks[1].trajectory.diameter must be > 0, got -1.0``
(arrays of tables are indexed from 0).

The loader checks what a TOML table can hold (keys, types, ranges, the names
of the frames and joints it refers to); what the runtime objects check
themselves (design variables on the design, the design rule, the gait, the
trajectories) is checked by building them once and reporting their error
under the key of the table they came from. Whether the tasks are reachable is
checked later, by the NLP's initial inverse kinematics.

A ``kind`` key selects its parser in a registry: the valid kinds are the
registry's keys (:data:`TRAJECTORY_KINDS`, :data:`DESIGN_VARIABLE_KINDS`; the
design-rule parsers cover :data:`~codesign_nlp.problem.spec.DESIGN_RULE_KINDS`).
"""

from __future__ import annotations

import difflib
import functools
import hashlib
import math
import re
import stat
import tomllib
import types
from dataclasses import fields
from pathlib import Path
from typing import Any, Callable, Mapping, NoReturn, Sequence

import numpy as np
import pinocchio as pin

from codesign_nlp.exceptions import (
    CodesignError,
    DesignError,
    GaitError,
    InputShapeError,
    ProblemFileError,
    TrajectoryError,
)
from codesign_nlp.model.actuators import Actuator, motor_catalogue
from codesign_nlp.model.tube import TubeGroup
from codesign_nlp.model.design import FRAME_KINDS, Design, design_from_pinocchio_model
from codesign_nlp.model.design_variables import AXES, DesignParametrization
from codesign_nlp.nlp.options import CONSTRAINT_CURVATURES, OBJECTIVE_CURVATURES, TranscriptionOptions
from codesign_nlp.problem.gait import LEGS, QuasiStaticGaitParameters
from codesign_nlp.problem.spec import (
    DEFAULT_DEGREE,
    DEFAULT_FRICTION_COEFFICIENT,
    DEFAULT_GRAVITY,
    DEFAULT_N_CONTROL,
    DEFAULT_REGULARIZATION,
    DEFAULT_SAMPLE_STEP,
    DEFAULT_TOLERANCE,
    DESIGN_RULE_KINDS,
    IDENTITY_ROTATION,
    ENERGY_OBJECTIVE_KINDS,
    OBJECTIVE_KINDS,
    POSE_TRAJECTORY_KINDS,
    QUADRATURE_RULES,
    SINGULARITY_KINDS,
    STEP_TOLERANCE,
    CircleTrajectory,
    ConstraintsSpec,
    CsvTrajectory,
    DesignRuleSpec,
    DesignVariableSpec,
    FrameSpec,
    FrameVariableSpec,
    GaitSpec,
    HelixTrajectory,
    LineTrajectory,
    LinkLengthVariableSpec,
    MotionSpec,
    ObjectiveSpec,
    OrientationSpec,
    PolygonTrajectory,
    PoseCsvTrajectory,
    Problem,
    RobotSpec,
    SingularitySpec,
    TaskSpec,
    TrackingSpec,
    TranslationVariableSpec,
    TrunkSpec,
    WaypointTrajectory,
    has_free_flyer,
    load_robot_model,
)
from codesign_nlp.problem.trajectories import DIRECTIONS, TIME_LAWS, plane_basis, read_pose_csv
from codesign_nlp.solvers.settings import REFINEMENT_KEYS, RefinementSettings, SolverSettings

__all__ = [
    "DESIGN_VARIABLE_KINDS",
    "MAX_INTEGER_SETTING",
    "MAX_PROBLEM_FILE_BYTES",
    "MAX_SAMPLES",
    "TRAJECTORY_KINDS",
    "load_problem",
    "load_problem_text",
    "load_problem_with_settings",
    "load_refinement_settings",
    "load_solver_settings",
    "load_transcription_options",
    "read_problem_text",
]

_UNIT_TOLERANCE = 1e-6  # unit vectors and rotation matrices
_MISSING = object()
MAX_PROBLEM_FILE_BYTES = 1_000_000
"""Largest problem file read [bytes] (a problem file is a few kB; anything larger is not one)."""
MAX_SAMPLES = 100_000
"""Most samples of one task or gait (duration / sample_step + 1): more would need gigabytes of memory."""
MAX_INTEGER_SETTING = 10_000_000
"""Upper bound of the integer keys (iteration limits, spline sizes, polygon sides, gait cycles)."""
_NAME_PATTERN = re.compile(r"[A-Za-z0-9_-][A-Za-z0-9._-]{0,99}")
_BOM = "\ufeff"


# =========================================================== TOML reading
def _type_name(value: Any) -> str:
    names = {bool: "boolean", int: "integer", float: "number", str: "string", list: "array", dict: "table"}
    return names.get(type(value), type(value).__name__)


def _show(value: Any) -> str:
    return f"{value!r} ({_type_name(value)})"


class _Table:
    """A TOML table with its dotted path, typed getters and unknown-key checks."""

    def __init__(self, data: Mapping[str, Any], where: str, file: str):
        self.data = data
        self.where = where
        self.file = file

    def path(self, key: str) -> str:
        return f"{self.where}.{key}" if self.where else key

    def fail(self, key: str | None, message: str) -> NoReturn:
        where = self.path(key) if key is not None else self.where
        separator = "" if message.startswith(":") else " "
        if not where:
            raise ProblemFileError(f"{self.file}: {message.lstrip(': ')}")
        raise ProblemFileError(f"{self.file}: {where}{separator}{message}")

    def __contains__(self, key: str) -> bool:
        return key in self.data

    def check_keys(self, allowed: Sequence[str], what: str = "") -> None:
        """Refuse keys outside ``allowed`` (before reading, so typos are named first)."""
        for key in self.data:
            if key not in allowed:
                close = difflib.get_close_matches(key, allowed, n=1)
                hint = f"; did you mean '{close[0]}'?" if close else ""
                self.fail(key, f"is not a known key{what} (known keys: {', '.join(sorted(allowed))}){hint}")

    def take(self, key: str, default: Any = _MISSING) -> Any:
        if key not in self.data:
            if default is _MISSING:
                self.fail(key, "is required but missing")
            return default
        return self.data[key]

    # ---------------------------------------------------------- typed getters
    def string(self, key: str, default: Any = _MISSING, choices: Sequence[str] | None = None) -> Any:
        value = self.take(key, default)
        if value is default and key not in self.data:
            return value
        if not isinstance(value, str):
            self.fail(key, f"must be a string, got {_show(value)}")
        if choices is not None and value not in choices:
            self.fail(key, f"must be one of {list(choices)}, got {value!r}")
        return value

    def _number(self, key: str, value: Any) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            self.fail(key, f"must be a number, got {_show(value)}")
        if not math.isfinite(value):
            self.fail(key, f"must be finite, got {value!r}")
        return float(value)

    def number(self, key: str, default: Any = _MISSING, *, gt: float | None = None, ge: float | None = None) -> Any:
        value = self.take(key, default)
        if key not in self.data:
            return value
        value = self._number(key, value)
        if gt is not None and not value > gt:
            self.fail(key, f"must be > {gt:g}, got {value!r}")
        if ge is not None and not value >= ge:
            self.fail(key, f"must be >= {ge:g}, got {value!r}")
        return value

    def integer(self, key: str, default: Any = _MISSING, *, ge: int | None = None,
                le: int = MAX_INTEGER_SETTING) -> Any:
        value = self.take(key, default)
        if key not in self.data:
            return value
        if isinstance(value, bool) or not isinstance(value, int):
            self.fail(key, f"must be an integer, got {_show(value)}")
        if ge is not None and value < ge:
            self.fail(key, f"must be >= {ge}, got {value!r}")
        if value > le:
            self.fail(key, f"must be <= {le}, got {value!r}")
        return value

    def boolean(self, key: str, default: Any = _MISSING) -> Any:
        value = self.take(key, default)
        if key in self.data and not isinstance(value, bool):
            self.fail(key, f"must be a boolean (true or false), got {_show(value)}")
        return value

    def vector(self, key: str, n: int | None, default: Any = _MISSING) -> Any:
        value = self.take(key, default)
        if key not in self.data:
            return value
        if not isinstance(value, list):
            count = f"{n} " if n is not None else ""
            self.fail(key, f"must be an array of {count}numbers, got {_show(value)}")
        if n is not None and len(value) != n:
            self.fail(key, f"must have {n} entries, got {len(value)}")
        return tuple(self._number(f"{key}[{k}]", v) for k, v in enumerate(value))

    def matrix3(self, key: str) -> tuple[tuple[float, ...], ...]:
        value = self.take(key)
        if not isinstance(value, list) or len(value) != 3:
            self.fail(key, f"must be a 3x3 array of rows [[..], [..], [..]], got {_show(value)}")
        rows = []
        for k, row in enumerate(value):
            if not isinstance(row, list) or len(row) != 3:
                self.fail(f"{key}[{k}]", f"must be a row of 3 numbers, got {_show(row)}")
            rows.append(tuple(self._number(f"{key}[{k}][{c}]", v) for c, v in enumerate(row)))
        return tuple(rows)

    def strings(self, key: str, default: Any = _MISSING) -> Any:
        value = self.take(key, default)
        if key not in self.data:
            return value
        if not isinstance(value, list):
            self.fail(key, f"must be an array of strings, got {_show(value)}")
        for k, v in enumerate(value):
            if not isinstance(v, str):
                self.fail(f"{key}[{k}]", f"must be a string, got {_show(v)}")
        return tuple(value)

    def table(self, key: str, required: bool = False) -> "_Table":
        value = self.take(key, _MISSING if required else {})
        if not isinstance(value, dict):
            self.fail(key, f"must be a table, got {_show(value)}")
        return _Table(value, self.path(key), self.file)

    def tables(self, key: str, required: bool = False) -> list["_Table"]:
        value = self.take(key, _MISSING if required else [])
        if not isinstance(value, list) or not all(isinstance(v, dict) for v in value):
            self.fail(key, f"must be an array of tables ([[{self.path(key)}]]), got {_show(value)}")
        return [_Table(v, f"{self.path(key)}[{k}]", self.file) for k, v in enumerate(value)]


# ================================================================ loading
_TOP_KEYS = (
    "name", "description", "gravity", "robot", "design_variables", "tasks", "gait", "objective", "constraints",
    "actuators",
    "solver", "transcription",
)




def read_problem_text(path: str | Path) -> str:
    """The text of a problem file, with the checks made before parsing it.

    Args:
        path: The ``.toml`` file.

    Returns:
        The file decoded as UTF-8 (a leading byte-order mark removed).

    Raises:
        ProblemFileError: the path does not exist or is not a regular file
            (a folder, a named pipe, a device: never opened, so never a
            hang), the file is larger than :data:`MAX_PROBLEM_FILE_BYTES`,
            cannot be read, or is not UTF-8 (the message gives the line and
            column of the first bad byte).
    """
    path = Path(path)
    file = str(path)
    try:
        status = path.stat()
    except OSError as error:
        raise ProblemFileError(f"{file}: cannot read problem file ({error.strerror or error})") from None
    if not stat.S_ISREG(status.st_mode):
        raise ProblemFileError(f"{file}: is not a regular file (a problem file is a .toml text file)")
    if status.st_size > MAX_PROBLEM_FILE_BYTES:
        raise ProblemFileError(
            f"{file}: is {status.st_size} bytes, more than the {MAX_PROBLEM_FILE_BYTES} bytes a problem file may have"
        )
    try:
        with path.open("rb") as handle:
            raw = handle.read(MAX_PROBLEM_FILE_BYTES + 1)
    except OSError as error:
        raise ProblemFileError(f"{file}: cannot read problem file ({error.strerror or error})") from None
    if len(raw) > MAX_PROBLEM_FILE_BYTES:
        raise ProblemFileError(f"{file}: is larger than the {MAX_PROBLEM_FILE_BYTES} bytes a problem file may have")
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError as error:
        line = raw.count(b"\n", 0, error.start) + 1
        column = error.start - (raw.rfind(b"\n", 0, error.start) + 1) + 1
        raise ProblemFileError(
            f"{file}: is not UTF-8 text: byte 0x{raw[error.start]:02x} at line {line}, column {column} "
            f"({error.reason})"
        ) from None


def _parse_toml(text: str, file: str) -> dict:
    if text.startswith(_BOM):
        text = text[len(_BOM):]
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as error:
        raise ProblemFileError(f"{file}: invalid TOML: {error}") from None
    except RecursionError:
        raise ProblemFileError(f"{file}: invalid TOML: nested too deeply") from None


def _read(path: str | Path) -> tuple[Path, str, str, dict]:
    path = Path(path)
    file = str(path)
    text = read_problem_text(path)
    return path, file, text, _parse_toml(text, file)


def load_problem(path: str | Path) -> Problem:
    """Read and validate a problem file.

    The ``[solver]`` and ``[transcription]`` tables are validated too (a bad
    setting fails here), but they are returned only by
    :func:`load_solver_settings` and :func:`load_transcription_options`.

    Args:
        path: The ``.toml`` file.

    Returns:
        The frozen :class:`~codesign_nlp.problem.spec.Problem`.

    Raises:
        ProblemFileError: unreadable or invalid TOML, an unknown key, a wrong
            type or value, a frame or joint that does not exist, bounds that
            exclude the initial design (the message names the file and key).
    """
    return load_problem_text(read_problem_text(path), path)


def load_problem_text(text: str, path_hint: str | Path) -> Problem:
    """Read and validate a problem statement given as text (e.g. the copy embedded in ``result.json``).

    Args:
        text: The TOML text of a problem file (a leading byte-order mark is
            ignored).
        path_hint: Where the text is (or was) a file: names the file in error
            messages, becomes ``Problem.path``, and relative paths in the
            text (``robot.urdf``, csv trajectories) are resolved against its
            folder. The file need not exist.

    Returns:
        The :class:`~codesign_nlp.problem.spec.Problem`, with ``sha256`` of
        the text (UTF-8) and the text as ``source_text``.

    Raises:
        ProblemFileError: as :func:`load_problem`.
    """
    if not isinstance(text, str):
        raise ProblemFileError(f"{path_hint}: problem text must be a string, got {type(text).__name__}")
    if text.startswith(_BOM):
        text = text[len(_BOM):]
    path = Path(path_hint)
    file = str(path)
    if len(text.encode("utf-8", "surrogatepass")) > MAX_PROBLEM_FILE_BYTES:
        raise ProblemFileError(f"{file}: is larger than the {MAX_PROBLEM_FILE_BYTES} bytes a problem file may have")
    data = _parse_toml(text, file)
    root = _Table(data, "", file)
    root.check_keys(_TOP_KEYS, " at the top level")
    _parse_solver(root.table("solver"))
    _parse_transcription(root.table("transcription"), root.table("solver"))
    name = root.string("name")
    if not _NAME_PATTERN.fullmatch(name):
        root.fail("name", f"must be a file-name-safe name (letters, digits, '-', '_', '.', not starting with '.', "
                          f"at most 100 characters; it names the result folder), got {name!r}")
    description = root.string("description", "")
    gravity = root.vector("gravity", 3, DEFAULT_GRAVITY)
    robot, design = _parse_robot(root.table("robot", required=True), path.parent)
    variables = _parse_design_variables(root, design)
    gait = None
    if "gait" in root:
        if not robot.floating_base:
            root.fail("gait", "is only used with a floating base (robot.floating_base = true)")
        if "tasks" in root:
            root.fail("tasks", "cannot be given together with [gait] (the gait prescribes the feet)")
        gait = _parse_gait(root.table("gait"), design)
    task_tables = root.tables("tasks", required=gait is None)
    if gait is None and robot.floating_base and task_tables:
        root.fail("tasks", "with a floating base (robot.floating_base = true) need a [gait]: without a prescribed "
                           "trunk motion the base would be solved as fixed (use floating_base = false)")
    if gait is None and not task_tables:
        root.fail("tasks", "must hold at least one [[tasks]] entry")
    tasks = []
    for t in task_tables:
        task = _parse_task(t, design, path.parent)
        if any(other.name == task.name for other in tasks):
            t.fail("name", f"'{task.name}' is used by another task (task names must be unique)")
        tasks.append(task)
    actuators = _parse_actuators(root, design)
    objective = _parse_objective(root.table("objective"), gait is not None)
    _check_objective_actuators(root.table("objective"), objective, actuators, design, tasks, gait)
    chain_names = tuple(gait.feet) if gait is not None else tuple(task.name for task in tasks)
    constraints = _parse_constraints(root.table("constraints"), design, chain_names)
    _check_initial_q_within_limits(task_tables, tasks, design, constraints)
    if constraints.allowable_stress is not None and robot.design_rule.kind != "tube":
        root.table("constraints").fail("allowable_stress", f'needs robot.design_rule.kind = "tube" (the strength rows '
                                                           f'bound the tubes\' bending stress), got "{robot.design_rule.kind}"')
    problem = Problem(
        name=name,
        description=description,
        path=path.resolve(),
        sha256=hashlib.sha256(text.encode("utf-8", "surrogatepass")).hexdigest(),
        gravity=tuple(gravity),
        robot=robot,
        design_variables=variables,
        tasks=tuple(tasks),
        objective=objective,
        constraints=constraints,
        gait=gait,
        actuators=actuators,
        source_text=text,
    )
    if gait is not None:
        try:
            problem.build_gait(design)
        except (GaitError, InputShapeError) as error:
            raise ProblemFileError(f"{file}: gait: {error}") from None
    try:
        problem.build_design_rule().link_inertias(design)
    except (DesignError, InputShapeError) as error:
        raise ProblemFileError(f"{file}: robot.design_rule: {error}") from None
    return problem


def load_solver_settings(path: str | Path) -> SolverSettings:
    """Read the ``[solver]`` table of a problem file (defaults if absent).

    Args:
        path: The ``.toml`` file.

    Returns:
        The :class:`~codesign_nlp.solvers.settings.SolverSettings`.

    Raises:
        ProblemFileError: unreadable or invalid TOML, or an invalid solver
            setting (e.g. ``solver.linear_solver = "ma97"``).
    """
    _, file, _, data = _read(path)
    root = _Table(data, "", file)
    return _parse_solver(root.table("solver"))


def load_refinement_settings(path: str | Path) -> RefinementSettings:
    """Read ``refine``, ``refine_tolerance`` and ``refine_max_levels`` of the ``[solver]`` table (defaults if absent).

    They say whether the optimum is checked against finer discretisations
    (:class:`~codesign_nlp.solvers.settings.RefinementSettings`); like the
    solver settings they stay out of the Problem.

    Raises:
        ProblemFileError: unreadable or invalid TOML, or an invalid value
            (names the file and the key).
    """
    _, file, _, data = _read(path)
    solver = _Table(data, "", file).table("solver")
    values = {}
    for key, field_name in zip(REFINEMENT_KEYS, ("refine", "tolerance", "max_levels")):
        if key in solver:
            value = solver.take(key)
            problem = RefinementSettings.check_value(key, value)
            if problem is not None:
                solver.fail(key, problem)
            values[field_name] = value
    return RefinementSettings(**values)


def load_transcription_options(path: str | Path) -> TranscriptionOptions:
    """Read the ``[transcription]`` table of a problem file (defaults if absent).

    ``[solver] constraint_curvature`` (where it was documented before) is read
    as the same option; giving it in both tables is an error.

    Args:
        path: The ``.toml`` file.

    Returns:
        The :class:`~codesign_nlp.nlp.options.TranscriptionOptions`.

    Raises:
        ProblemFileError: unreadable or invalid TOML, or an invalid option.
    """
    _, file, _, data = _read(path)
    root = _Table(data, "", file)
    return _parse_transcription(root.table("transcription"), root.table("solver"))


def load_problem_with_settings(path: str | Path) -> tuple[Problem, SolverSettings]:
    """:func:`load_problem` and :func:`load_solver_settings` of one file."""
    return load_problem(path), load_solver_settings(path)


# ------------------------------------------------- solver, transcription
_SOLVER_KEYS = tuple(f.name for f in fields(SolverSettings))
_TRANSCRIPTION_KEYS = ("constraint_curvature", "objective_curvature")
_LEGACY_SOLVER_KEYS = ("constraint_curvature",)  # transcription options still read from [solver]


def _parse_transcription(t: _Table, solver: _Table) -> TranscriptionOptions:
    t.check_keys(_TRANSCRIPTION_KEYS, " of [transcription]")
    values = {}
    if "constraint_curvature" in solver:
        if "constraint_curvature" in t:
            solver.fail("constraint_curvature", "is also given as transcription.constraint_curvature (give it once)")
        values["constraint_curvature"] = solver.string("constraint_curvature", choices=CONSTRAINT_CURVATURES)
    if "constraint_curvature" in t:
        values["constraint_curvature"] = t.string("constraint_curvature", choices=CONSTRAINT_CURVATURES)
    if "objective_curvature" in t:
        values["objective_curvature"] = t.string("objective_curvature", choices=OBJECTIVE_CURVATURES)
    return TranscriptionOptions(**values)


def _parse_solver(t: _Table) -> SolverSettings:
    t.check_keys(_SOLVER_KEYS + _LEGACY_SOLVER_KEYS + REFINEMENT_KEYS, " of [solver]")
    values = {}
    for key in _SOLVER_KEYS:
        if key in t:
            value = t.take(key)
            problem = SolverSettings.check_value(key, value)
            if problem is not None:
                t.fail(key, problem)
            values[key] = value
    try:
        return SolverSettings(**values)
    except CodesignError as error:  # pragma: no cover - check_value catches everything first
        t.fail(None, str(error))


# ------------------------------------------------------------------ robot
def _parse_frame(t: _Table) -> FrameSpec:
    t.check_keys(("name", "kind", "parent", "position", "rotation", "z_axis"), " of a robot frame")
    name = t.string("name")
    kind = t.string("kind", choices=FRAME_KINDS)
    if kind == "base":
        if "parent" in t:
            t.fail("parent", f"must not be given for the base frame '{name}'")
        parent = None
        position = t.vector("position", 3, (0.0, 0.0, 0.0))
    else:
        parent = t.string("parent")
        position = t.vector("position", 3)
    if "rotation" in t and "z_axis" in t:
        t.fail("z_axis", f"of frame '{name}' cannot be given together with rotation")
    rotation = IDENTITY_ROTATION
    if "rotation" in t:
        R = np.array(t.matrix3("rotation"))
        error = np.abs(R.T @ R - np.eye(3)).max()
        if error > _UNIT_TOLERANCE or np.linalg.det(R) <= 0.0:
            t.fail(
                "rotation",
                f"of frame '{name}' is not a rotation matrix (orthonormal rows, det = +1): "
                f"max |R^T R - I| = {error:.3g}, det = {np.linalg.det(R):.6g}",
            )
        rotation = tuple(tuple(row) for row in R.tolist())
    elif "z_axis" in t:
        z = np.array(t.vector("z_axis", 3))
        norm = float(np.linalg.norm(z))
        if abs(norm - 1.0) > _UNIT_TOLERANCE:
            t.fail("z_axis", f"of frame '{name}' must be a unit vector, got |z_axis| = {norm:.9g}")
        u, v = plane_basis(z)
        rotation = tuple(tuple(row) for row in np.column_stack([u, v, z]).tolist())
    return FrameSpec(name, kind, parent, tuple(position), rotation)


def _parse_frames(t: _Table) -> tuple[tuple[FrameSpec, ...], Design]:
    """Inline ``[[robot.frames]]``: the specs and the design they make."""
    frame_tables = t.tables("frames")
    specs = []
    for ft in frame_tables:
        spec = _parse_frame(ft)
        if any(s.name == spec.name for s in specs):
            ft.fail("name", f"'{spec.name}' is used by another frame")
        specs.append(spec)
    names = [s.name for s in specs]
    for ft, spec in zip(frame_tables, specs):
        if spec.parent is not None and spec.parent not in names:
            ft.fail("parent", f"of frame '{spec.name}': frame '{spec.parent}' does not exist (frames: {names})")
    try:
        design = Design(s.build_frame() for s in specs)
    except DesignError as error:
        t.fail("frames", f": {error}")
    return tuple(specs), design


def _parse_robot(t: _Table, folder: Path) -> tuple[RobotSpec, Design]:
    t.check_keys(
        ("frames", "model", "urdf", "end_effectors", "floating_base", "design_rule", "trunk", "locked_joints",
         "reference_q"),
        " of [robot]"
    )
    sources = [k for k in ("frames", "model", "urdf") if k in t]
    if len(sources) != 1:
        t.fail(None, f"needs exactly one of 'frames', 'model' or 'urdf', got {sources or 'none'}")
    source = sources[0]
    frames: tuple[FrameSpec, ...] = ()
    model_name = None
    urdf = None
    end_effectors: tuple[str, ...] = ()
    locked: tuple[str, ...] = ()
    reference_q: dict[str, float] = {}
    floating_given = t.boolean("floating_base", None)
    floating = bool(floating_given)
    if source == "frames":
        if "end_effectors" in t:
            t.fail("end_effectors", "is only used with 'model' or 'urdf' (inline frames have kind = \"end_effector\")")
        for key in ("locked_joints", "reference_q"):
            if key in t:
                t.fail(key, "is only used with 'model' or 'urdf' (inline frames are given at the zero configuration)")
        frames, design = _parse_frames(t)
    else:
        end_effectors = t.strings("end_effectors", ())
        locked = t.strings("locked_joints", ())
        if source == "model":
            model_name = t.string("model")
            reference = model_name
        else:
            urdf_text = t.string("urdf")
            urdf = (folder / urdf_text).resolve()
            if not urdf.is_file():
                t.fail("urdf", f"'{urdf_text}' does not exist (resolved to {urdf})")
            reference = str(urdf)
        try:
            load_robot_model(source, reference, floating and source == "urdf")
        except Exception as error:  # example-robot-data / URDF parser errors
            t.fail(source, f"cannot be loaded: {error}")
        try:
            model = load_robot_model(source, reference, floating and source == "urdf", locked)
        except KeyError as error:
            t.fail("locked_joints", f": {error.args[0]}")
        if has_free_flyer(model):
            if floating_given is False:
                t.fail("floating_base", f"is false but the model '{reference}' has a free-flyer root joint")
            floating = True
        elif floating and source == "model":
            t.fail("floating_base", f"is true but the model '{reference}' has no free-flyer root joint")
        reference_q = _parse_reference_q(t, model)
        try:
            design, _, _ = design_from_pinocchio_model(model, end_effectors, reference_q)
        except DesignError as error:
            t.fail("end_effectors" if "end-effector" in str(error) else source, f": {error}")
    trunk = None
    if "trunk" in t:
        if not floating:
            t.fail("trunk", "is only used with a floating base (floating_base = true)")
        trunk = _parse_trunk(t.table("trunk"))
    rule = _parse_design_rule(t, source, design)
    spec = RobotSpec(source, frames, model_name, urdf, end_effectors, floating, rule, trunk, locked,
                     types.MappingProxyType(reference_q))
    return spec, design


def _parse_reference_q(t: _Table, model: pin.Model) -> dict[str, float]:
    """``robot.reference_q``: a table joint -> angle [rad], or an array of one angle per joint (model order)."""
    joints = [model.names[j] for j in range(1, model.njoints) if model.joints[j].nq == 1]
    value = t.take("reference_q", {})
    if isinstance(value, list):
        angles = t.vector("reference_q", None)
        if len(angles) != len(joints):
            t.fail("reference_q", f"must have one angle per joint of the model ({len(joints)}: {joints}), "
                                  f"got {len(angles)} (or give a table joint = angle)")
        return dict(zip(joints, angles))
    if not isinstance(value, dict):
        t.fail("reference_q", f"must be a table joint = angle [rad] or an array of {len(joints)} angles, "
                              f"got {_show(value)}")
    table = t.table("reference_q")
    out = {}
    for name in table.data:
        if name not in joints:
            close = difflib.get_close_matches(name, joints, n=1)
            hint = f"; did you mean '{close[0]}'?" if close else ""
            table.fail(name, f": '{name}' is not a joint of the model (joints: {joints}){hint}")
        out[name] = table.number(name)
    return out


def _parse_trunk(t: _Table) -> TrunkSpec:
    t.check_keys(("mass", "inertia", "com"), " of [robot.trunk]")
    mass = t.number("mass", gt=0.0)
    inertia = t.vector("inertia", 6, (0.0,) * 6)
    com = t.vector("com", 3, (0.0, 0.0, 0.0))
    trunk = TrunkSpec(mass, tuple(inertia), tuple(com))
    eigenvalues = np.linalg.eigvalsh(trunk.rotational_inertia())
    if eigenvalues.min() < -1e-12:
        t.fail("inertia", f"is not positive semi-definite (eigenvalues {np.round(eigenvalues, 9).tolist()} kg m^2)")
    return trunk


# ------------------------------------------------------------ design rules
def _parse_model_inertia_rule(t: _Table, source: str, design: Design) -> DesignRuleSpec:
    t.check_keys(("kind",), " of a model_inertia design rule")
    if source == "frames":
        t.fail("kind", "= \"model_inertia\" needs robot.model or robot.urdf (inline frames have no inertias)")
    return DesignRuleSpec("model_inertia")


def _parse_point_mass_rod_rule(t: _Table, source: str, design: Design) -> DesignRuleSpec:
    t.check_keys(("kind", "linear_density", "point_masses"), " of a point_mass_rod design rule")
    density = t.number("linear_density", ge=0.0)
    masses = _parse_point_masses(t, design)
    return DesignRuleSpec("point_mass_rod", density, types.MappingProxyType(masses))


def _parse_point_masses(t: _Table, design: Design) -> dict[str, float]:
    """``point_masses``: frame -> mass [kg] >= 0 at its origin (not the base frame)."""
    masses_table = t.table("point_masses")
    masses = {}
    for frame in masses_table.data:
        if frame not in design:
            masses_table.fail(frame, f": frame '{frame}' does not exist (frames: {list(design.names)})")
        if frame == design.base_name:
            masses_table.fail(frame, ": the base frame cannot carry a point mass (use [robot.trunk])")
        masses[frame] = masses_table.number(frame, ge=0.0)
    return masses


def _parse_section(t: _Table, radius: float | None, thickness: float | None) -> tuple[float, float]:
    """``outer_radius`` > 0 and ``wall_thickness`` in (0, outer_radius) [m] (defaults: the given values)."""
    ro = t.number("outer_radius", _MISSING if radius is None else radius, gt=0.0)
    th = t.number("wall_thickness", _MISSING if thickness is None else thickness, gt=0.0)
    if not th < ro:
        t.fail("wall_thickness", f"must be < outer_radius ({ro!r} m), got {th!r} (the inner radius r_o - t must be > 0)")
    return ro, th


def _parse_tube_bounds(t: _Table, key: str, value: float) -> tuple[float, float] | None:
    """``<quantity>_bounds = [lower, upper]`` [m] with 0 < lower <= value <= upper, or None (fixed)."""
    if key not in t:
        return None
    lower, upper = t.vector(key, 2)
    if not 0.0 < lower <= value <= upper:
        t.fail(key, f"must be [lower, upper] with 0 < lower <= {value!r} (the value) <= upper [m], "
                    f"got [{lower!r}, {upper!r}]")
    return lower, upper


def _parse_tube_group(t: _Table, design: Design, radius: float, thickness: float, taken: dict) -> TubeGroup:
    t.check_keys(("name", "links", "outer_radius", "wall_thickness", "outer_radius_bounds", "wall_thickness_bounds"),
                 " of a [[robot.design_rule.tubes]] entry")
    name = t.string("name")
    links = t.strings("links")
    if not links:
        t.fail("links", "must name at least one link (its child frame)")
    for k, frame in enumerate(links):
        if frame not in design:
            t.fail(f"links[{k}]", f": frame '{frame}' does not exist (frames: {list(design.names)})")
        parent = design[frame].parent
        if parent is None or design[parent].kind != "joint":
            t.fail(f"links[{k}]", f": frame '{frame}' does not hang directly on a joint (a tube runs from a joint to "
                                  "one of its child frames)")
        if frame in taken:
            t.fail(f"links[{k}]", f": link '{frame}' is already in tube group '{taken[frame]}'")
        taken[frame] = name
    ro, th = _parse_section(t, radius, thickness)
    ro_bounds = _parse_tube_bounds(t, "outer_radius_bounds", ro)
    th_bounds = _parse_tube_bounds(t, "wall_thickness_bounds", th)
    if ro_bounds is not None or th_bounds is not None:
        smallest = ro_bounds[0] if ro_bounds else ro
        largest = th_bounds[1] if th_bounds else th
        if not largest < smallest:
            t.fail("wall_thickness_bounds" if th_bounds else "outer_radius_bounds",
                   f": the largest wall thickness {largest!r} m must be < the smallest outer radius {smallest!r} m "
                   "(an inner radius > 0 everywhere inside the bounds)")
    return TubeGroup(name, tuple(links), ro, th, ro_bounds, th_bounds)


def _parse_tube_rule(t: _Table, source: str, design: Design) -> DesignRuleSpec:
    t.check_keys(("kind", "density", "outer_radius", "wall_thickness", "point_masses", "tubes"),
                 " of a tube design rule")
    density = t.number("density", gt=0.0)
    ro, th = _parse_section(t, None, None)
    masses = _parse_point_masses(t, design)
    groups: list[TubeGroup] = []
    taken: dict[str, str] = {}
    for entry in t.tables("tubes"):
        group = _parse_tube_group(entry, design, ro, th, taken)
        if any(g.name == group.name for g in groups):
            entry.fail("name", f"'{group.name}' is used by another tube group (names must be unique)")
        groups.append(group)
    return DesignRuleSpec("tube", point_masses=types.MappingProxyType(masses), density=density, outer_radius=ro,
                          wall_thickness=th, tubes=tuple(groups))


_DESIGN_RULE_PARSERS: Mapping[str, Callable[[_Table, str, Design], DesignRuleSpec]] = types.MappingProxyType({
    "point_mass_rod": _parse_point_mass_rod_rule,
    "tube": _parse_tube_rule,
    "model_inertia": _parse_model_inertia_rule,
})
"""One parser per :data:`~codesign_nlp.problem.spec.DESIGN_RULE_KINDS` (the kinds the statement can build)."""


def _parse_design_rule(robot: _Table, source: str, design: Design) -> DesignRuleSpec:
    if source == "frames" and "design_rule" not in robot:
        robot.fail("design_rule", "is required for inline frames (kind = \"point_mass_rod\")")
    t = robot.table("design_rule")
    kind = t.string("kind", "model_inertia" if source != "frames" else _MISSING, choices=DESIGN_RULE_KINDS)
    return _DESIGN_RULE_PARSERS[kind](t, source, design)


# -------------------------------------------------------- design variables
def _frame_name(t: _Table, key: str, design: Design, value: Any = _MISSING) -> str:
    """The frame named by ``key`` (or ``value``, read from ``key``), which must exist."""
    name = t.string(key) if value is _MISSING else value
    if name not in design:
        t.fail(key, f": frame '{name}' does not exist (frames: {list(design.names)})")
    return name


def _parse_translation_variable(t: _Table, design: Design) -> TranslationVariableSpec:
    t.check_keys(("kind", "name", "frame", "axis", "lower", "upper", "mirror", "move_descendants"),
                 " of a translation design variable")
    return TranslationVariableSpec(
        frame=_frame_name(t, "frame", design),
        axis=t.string("axis", choices=AXES),
        lower=t.number("lower"),
        upper=t.number("upper"),
        mirror=_frame_name(t, "mirror", design) if "mirror" in t else None,
        move_descendants=t.boolean("move_descendants", False),
        name=t.string("name", None),
    )


def _parse_link_length_variable(t: _Table, design: Design) -> LinkLengthVariableSpec:
    t.check_keys(("kind", "name", "parent", "child", "lower", "upper", "mirror"), " of a link_length design variable")
    parent = _frame_name(t, "parent", design)
    child = _frame_name(t, "child", design)
    lower, upper = t.number("lower", gt=0.0), t.number("upper", gt=0.0)
    mirror = None
    if "mirror" in t:
        pair = t.strings("mirror")
        if len(pair) != 2:
            t.fail("mirror", f"must be [parent, child], got {list(pair)}")
        for frame in pair:
            _frame_name(t, "mirror", design, frame)
        mirror = tuple(pair)
    return LinkLengthVariableSpec(parent, child, lower, upper, mirror=mirror, name=t.string("name", None))


def _parse_frame_variable(t: _Table, design: Design) -> FrameVariableSpec:
    t.check_keys(("kind", "name", "frame", "lower", "upper", "mirror"), " of a frame design variable")
    return FrameVariableSpec(
        frame=_frame_name(t, "frame", design),
        lower=t.vector("lower", 6),
        upper=t.vector("upper", 6),
        mirror=_frame_name(t, "mirror", design) if "mirror" in t else None,
        name=t.string("name", None),
    )


_DESIGN_VARIABLE_PARSERS: Mapping[str, Callable[[_Table, Design], DesignVariableSpec]] = types.MappingProxyType({
    "translation": _parse_translation_variable,
    "link_length": _parse_link_length_variable,
    "frame": _parse_frame_variable,
})
DESIGN_VARIABLE_KINDS = tuple(_DESIGN_VARIABLE_PARSERS)
"""Valid ``design_variables[k].kind`` values (the keys of the parser registry)."""


def _parse_design_variables(root: _Table, design: Design) -> tuple[DesignVariableSpec, ...]:
    """The ``[[design_variables]]``, each checked on the initial design as it is added.

    The spec read from a table is the runtime design variable; it is checked
    (mirror images, link parents, bounds that must hold the initial value,
    unique names) by :class:`~codesign_nlp.model.design_variables.DesignParametrization`
    alone, built on the variables read so far, so that an error names the
    table that caused it.
    """
    variables: list[DesignVariableSpec] = []
    for t in root.tables("design_variables"):
        kind = t.string("kind", choices=DESIGN_VARIABLE_KINDS)
        variables.append(_DESIGN_VARIABLE_PARSERS[kind](t, design))
        try:
            DesignParametrization(design, variables)
        except (DesignError, InputShapeError) as error:
            t.fail(None, f": {error}")
    return tuple(variables)


# ------------------------------------------------------------- trajectories
_PLANE_KEYS = ("center", "normal", "direction", "time_law")


def _parse_plane(t: _Table) -> tuple[tuple[float, float, float], tuple[float, float, float], str]:
    """``center``, unit ``normal`` and ``direction`` of a planar shape."""
    center = t.vector("center", 3)
    normal = np.array(t.vector("normal", 3, (0.0, 0.0, 1.0)))
    norm = float(np.linalg.norm(normal))
    if norm < 1e-12:
        t.fail("normal", "must be a non-zero vector")
    direction = t.string("direction", "ccw", choices=DIRECTIONS)
    return tuple(center), tuple((normal / norm).tolist()), direction


def _parse_circle(t: _Table, folder: Path) -> CircleTrajectory:
    t.check_keys(("kind", "diameter", "start_angle", *_PLANE_KEYS), " of a circle trajectory")
    center, normal, direction = _parse_plane(t)
    time_law = t.string("time_law", "uniform", choices=TIME_LAWS)
    diameter = t.number("diameter", gt=0.0)
    return CircleTrajectory(center, diameter, normal, t.number("start_angle", 0.0), direction, time_law)


def _parse_polygon(t: _Table, folder: Path, *, kind: str, sides: int | None) -> PolygonTrajectory:
    """A regular polygon; ``sides`` None: read from the table (``kind = "polygon"``)."""
    keys = ("kind", "side_length", *(("sides",) if sides is None else ()), "rotation", *_PLANE_KEYS)
    t.check_keys(keys, f" of a {kind} trajectory")
    center, normal, direction = _parse_plane(t)
    time_law = t.string("time_law", "smooth", choices=TIME_LAWS)
    sides = sides or t.integer("sides", ge=3)
    side_length = t.number("side_length", gt=0.0)
    return PolygonTrajectory(center, side_length, sides, normal, t.number("rotation", 0.0), direction, time_law, kind)


def _parse_csv(t: _Table, folder: Path) -> CsvTrajectory:
    t.check_keys(("kind", "path"), " of a csv trajectory (its times come from the file)")
    text = t.string("path")
    path = (folder / text).resolve()
    if not path.is_file():
        t.fail("path", f"'{text}' does not exist (resolved to {path})")
    return CsvTrajectory(path)


def _parse_pose_csv(t: _Table, folder: Path) -> PoseCsvTrajectory:
    """An SE(3) path file, read and checked here (errors under ``trajectory.path``, naming the file's line)."""
    t.check_keys(("kind", "path"), " of a pose_csv trajectory (its times come from the file)")
    text = t.string("path")
    path = (folder / text).resolve()
    if not path.is_file():
        t.fail("path", f"'{text}' does not exist (resolved to {path})")
    try:
        times, positions, quaternions = read_pose_csv(path)
    except TrajectoryError as error:
        t.fail("path", f": {error}")
    return PoseCsvTrajectory(path, times, positions, quaternions)


def _parse_helix(t: _Table, folder: Path) -> HelixTrajectory:
    t.check_keys(("kind", "center", "radius", "height", "turns", "axis", "start_angle", "direction", "time_law"),
                 " of a helix trajectory")
    axis = np.array(t.vector("axis", 3, (0.0, 0.0, 1.0)))
    norm = float(np.linalg.norm(axis))
    if norm < 1e-12:
        t.fail("axis", "must be a non-zero vector")
    return HelixTrajectory(
        center=tuple(t.vector("center", 3)), radius=t.number("radius", gt=0.0), height=t.number("height"),
        turns=t.number("turns", gt=0.0), axis=tuple((axis / norm).tolist()), start_angle=t.number("start_angle", 0.0),
        direction=t.string("direction", "ccw", choices=DIRECTIONS),
        time_law=t.string("time_law", "uniform", choices=TIME_LAWS),
    )


def _parse_line(t: _Table, folder: Path) -> LineTrajectory:
    t.check_keys(("kind", "start", "end"), " of a line trajectory")
    return LineTrajectory(tuple(t.vector("start", 3)), tuple(t.vector("end", 3)))


def _parse_waypoints(t: _Table, folder: Path) -> WaypointTrajectory:
    t.check_keys(("kind", "points", "times"), " of a waypoints trajectory")
    rows = t.take("points")
    if not isinstance(rows, list) or len(rows) < 2:
        t.fail("points", f"must be an array of at least 2 points [x, y, z], got {_show(rows)}")
    points = []
    for k, row in enumerate(rows):
        if not isinstance(row, list) or len(row) != 3:
            t.fail(f"points[{k}]", f"must be a point [x, y, z] of 3 numbers, got {_show(row)}")
        points.append(tuple(t._number(f"points[{k}][{c}]", v) for c, v in enumerate(row)))
    times = t.vector("times", len(points))
    for k in range(1, len(times)):
        if not times[k] > times[k - 1]:
            t.fail(f"times[{k}]", f"= {times[k]} s must be later than times[{k - 1}] = {times[k - 1]} s "
                                  "(waypoint times strictly increasing)")
    if times[0] != 0.0:
        t.fail("times[0]", f"must be 0 (the path starts at the first waypoint), got {times[0]}")
    return WaypointTrajectory(tuple(points), tuple(times))


_TRAJECTORY_PARSERS: Mapping[str, Callable[[_Table, Path], Any]] = types.MappingProxyType({
    "circle": _parse_circle,
    "triangle": functools.partial(_parse_polygon, kind="triangle", sides=3),
    "square": functools.partial(_parse_polygon, kind="square", sides=4),
    "polygon": functools.partial(_parse_polygon, kind="polygon", sides=None),
    "csv": _parse_csv,
    "pose_csv": _parse_pose_csv,
    "helix": _parse_helix,
    "line": _parse_line,
    "waypoints": _parse_waypoints,
})
TRAJECTORY_KINDS = tuple(_TRAJECTORY_PARSERS)
"""Valid ``tasks[k].trajectory.kind`` values (the keys of the parser registry)."""


def _parse_trajectory(t: _Table, folder: Path) -> Any:
    return _TRAJECTORY_PARSERS[t.string("kind", choices=TRAJECTORY_KINDS)](t, folder)


# ------------------------------------------------------------------ tasks
def _parse_task(t: _Table, design: Design, folder: Path) -> TaskSpec:
    t.check_keys(
        ("name", "end_effector", "duration", "sample_step", "trajectory", "motion", "tracking", "orientation"),
        " of a task",
    )
    name = t.string("name")
    end_effector = t.string("end_effector")
    if end_effector not in design or design[end_effector].kind != "end_effector":
        t.fail("end_effector", f": '{end_effector}' is not an end-effector of the design "
                               f"(end-effectors: {list(design.end_effector_names)})")
    duration = t.number("duration", gt=0.0)
    step = t.number("sample_step", DEFAULT_SAMPLE_STEP, gt=0.0)
    intervals = round(duration / step)
    if intervals + 1 > MAX_SAMPLES:
        t.fail("duration", f"= {duration} s with sample_step = {step} s gives {intervals + 1} samples, more than "
                           f"the {MAX_SAMPLES} allowed per task")
    if intervals < 1 or abs(intervals * step - duration) > STEP_TOLERANCE:
        t.fail("sample_step", f"= {step} s does not divide duration = {duration} s (within {STEP_TOLERANCE} s)")
    trajectory = _parse_trajectory(t.table("trajectory", required=True), folder)

    motion_table = t.table("motion")
    motion_table.check_keys(("degree", "n_control", "initial_q"), " of [tasks.motion]")
    degree = motion_table.integer("degree", DEFAULT_DEGREE, ge=2)
    n_control = motion_table.integer("n_control", DEFAULT_N_CONTROL, ge=degree + 1)
    if n_control > intervals + 1:
        motion_table.fail("n_control", f"= {n_control} exceeds the {intervals + 1} samples of the task "
                                       "(the control points would not be determined by the samples)")
    chain = design.chain(end_effector)
    initial_q = motion_table.vector("initial_q", None, (0.0,) * len(chain))
    if len(initial_q) != len(chain):
        motion_table.fail("initial_q", f"must have one angle per joint of the chain {list(chain)} "
                                       f"({len(chain)}), got {len(initial_q)}")
    motion = MotionSpec(degree, n_control, tuple(initial_q))

    tracking_table = t.table("tracking")
    tracking_table.check_keys(("axes", "tolerance", "check_step", "check_margin"), " of [tasks.tracking]")
    axes = tracking_table.strings("axes", AXES)
    for k, axis in enumerate(axes):
        if axis not in AXES:
            tracking_table.fail(f"axes[{k}]", f"must be one of {list(AXES)}, got {axis!r}")
    if not axes or len(set(axes)) != len(axes):
        tracking_table.fail("axes", f"must be a non-empty list of distinct axes, got {list(axes)}")
    tolerance = tracking_table.number("tolerance", DEFAULT_TOLERANCE, ge=0.0)
    check_step = tracking_table.number("check_step", None, gt=0.0)
    if check_step is not None and check_step > step:
        tracking_table.fail("check_step", f"= {check_step} s exceeds sample_step = {step} s (the band already "
                                          "holds at the samples)")
    check_margin = tracking_table.number("check_margin", None, ge=0.0)
    if check_margin is not None and check_margin >= 1.0:
        tracking_table.fail("check_margin", f"must be < 1 (a fraction of the tolerance), got {check_margin!r}")
    tracking = TrackingSpec(tuple(a for a in AXES if a in axes), tolerance, check_step, check_margin)

    orientation = _parse_orientation(t.table("orientation")) if "orientation" in t else None
    if orientation is not None and orientation.follow_trajectory and trajectory.kind not in POSE_TRAJECTORY_KINDS:
        t.table("orientation").fail("keep", f'= "trajectory" needs a trajectory with rotations (kind '
                                            f'{" or ".join(repr(k) for k in POSE_TRAJECTORY_KINDS)}), '
                                            f'got kind {trajectory.kind!r}')
    task = TaskSpec(name, end_effector, duration, step, trajectory, motion, tracking, orientation)
    try:
        task.reference_positions()
        if orientation is not None and orientation.follow_trajectory:
            trajectory.rotations(task.sample_times(), duration)
        task.build_spline()
    except (CodesignError, ValueError) as error:
        t.fail("trajectory", f": {error}")
    return task


def _parse_orientation(t: _Table) -> OrientationSpec:
    """``[tasks.orientation]``: exactly one of ``rotation``, ``quaternion`` ([w, x, y, z]), ``keep = "initial"`` or
    ``keep = "trajectory"`` (the rotations of a ``pose_csv`` path)."""
    t.check_keys(("rotation", "quaternion", "keep", "tolerance"), " of [tasks.orientation]")
    given = [k for k in ("rotation", "quaternion", "keep") if k in t]
    if len(given) != 1:
        t.fail(None, f"needs exactly one of 'rotation', 'quaternion' or 'keep', got {given or 'none'}")
    rotation, follow = None, False
    if "rotation" in t:
        R = np.array(t.matrix3("rotation"))
        if not np.allclose(R @ R.T, np.eye(3), atol=1e-6) or np.linalg.det(R) < 0:
            t.fail("rotation", "must be orthonormal with det +1 (tolerance 1e-6)")
        rotation = tuple(map(tuple, R))
    elif "quaternion" in t:
        w, x, y, z = t.vector("quaternion", 4)
        norm = math.sqrt(w * w + x * x + y * y + z * z)
        if abs(norm - 1.0) > 1e-6:
            t.fail("quaternion", f"must be a unit quaternion [w, x, y, z] (norm within 1e-6 of 1), got norm {norm!r}")
        rotation = tuple(map(tuple, pin.Quaternion(w, x, y, z).toRotationMatrix()))
    else:
        follow = t.string("keep", choices=("initial", "trajectory")) == "trajectory"
    tolerance = t.number("tolerance", gt=0.0)
    if tolerance >= math.pi:
        t.fail("tolerance", f"must be an angle below pi [rad], got {tolerance!r}")
    return OrientationSpec(rotation, tolerance, follow)


# ---------------------------------------------------- objective, constraints
def _parse_objective(t: _Table, legged: bool) -> ObjectiveSpec:
    t.check_keys(("kind", "weight", "quadrature", "regularization", "regeneration_efficiency",
                  "torque_regularization"), " of [objective]")
    kind = t.string("kind", "effort", choices=OBJECTIVE_KINDS)
    weight = t.number("weight", 1.0, gt=0.0)
    # gait problems: forces and the trunk equation live at the samples, so the sample rule
    quadrature = t.string("quadrature", "samples" if legged else "gauss", choices=QUADRATURE_RULES)
    if legged and quadrature != "samples":
        t.fail("quadrature", f'= "{quadrature}" is not available with [gait] (the contact forces and the trunk '
                             'equation live at the samples): use "samples"')
    regularization = t.number("regularization", DEFAULT_REGULARIZATION, ge=0.0)
    regeneration = t.number("regeneration_efficiency", 0.0, ge=0.0)
    if regeneration > 1.0:
        t.fail("regeneration_efficiency", f"must be in [0, 1], got {regeneration!r}")
    torque_regularization = t.number("torque_regularization", 0.0, ge=0.0)
    if torque_regularization > 0.0 and kind not in ENERGY_OBJECTIVE_KINDS:
        t.fail("torque_regularization", f'applies to kind = {" or ".join(map(repr, ENERGY_OBJECTIVE_KINDS))} only '
                                        f'(kind = "{kind}")')
    return ObjectiveSpec(kind, weight, quadrature, regularization, regeneration, torque_regularization)


def _parse_actuators(root: _Table, design: Design) -> tuple[Actuator, ...]:
    """The ``[[actuators]]``: motor (a catalogue key), driven joints, gear ratio (fixed, or a design variable)."""
    tables = root.tables("actuators")
    if not tables:
        return ()
    catalogue = motor_catalogue()
    actuators: list[Actuator] = []
    driven: dict[str, str] = {}
    for t in tables:
        t.check_keys(("name", "joints", "motor", "gear_ratio", "lower", "upper"), " of an [[actuators]] entry")
        name = t.string("name")
        if any(a.name == name for a in actuators):
            t.fail("name", f"'{name}' is used by another actuator (actuator names must be unique)")
        joints = t.strings("joints")
        if not joints:
            t.fail("joints", "must list at least one joint")
        for k, joint in enumerate(joints):
            if joint not in design.joint_names:
                t.fail(f"joints[{k}]", f": '{joint}' is not a joint of the design (joints: {list(design.joint_names)})")
            if joint in driven:
                t.fail(f"joints[{k}]", f": '{joint}' is already driven by actuator '{driven[joint]}'")
            driven[joint] = name
        motor = t.string("motor")
        if motor not in catalogue:
            close = difflib.get_close_matches(motor, list(catalogue), n=1)
            hint = f"; did you mean '{close[0]}'?" if close else ""
            t.fail("motor", f": unknown motor '{motor}' (catalogue codesign_nlp/data/motors.toml: "
                            f"{', '.join(sorted(catalogue))}){hint}")
        ratio = t.number("gear_ratio", gt=0.0)
        lower, upper = t.number("lower", None, gt=0.0), t.number("upper", None, gt=0.0)
        if (lower is None) != (upper is None):
            t.fail("lower" if lower is None else "upper", "is required with the other bound (both or neither: "
                                                          "a variable gear ratio needs lower and upper)")
        if lower is not None and not lower <= ratio <= upper:
            t.fail("gear_ratio", f"= {ratio} must lie in [lower, upper] = [{lower}, {upper}]")
        actuators.append(Actuator(name, tuple(joints), catalogue[motor], ratio, lower, upper))
    return tuple(actuators)


def _check_objective_actuators(t: _Table, objective: ObjectiveSpec, actuators: Sequence[Actuator], design: Design,
                               tasks: Sequence[TaskSpec], gait: GaitSpec | None) -> None:
    """Refuse ``objective.kind = "joule"``, ``"positive_work"`` or ``"electrical"`` unless every joint of the
    chains has a motor."""
    if objective.kind == "effort":
        return
    ends = [task.end_effector for task in tasks] if gait is None else list(gait.feet.values())
    driven = {joint for a in actuators for joint in a.joints}
    missing = [j for end in ends for j in design.chain(end) if j not in driven]
    if missing:
        t.fail("kind", f'= "{objective.kind}" needs a motor on every joint of the chains ([[actuators]]); without one: '
                       f"{sorted(set(missing))}")


def _parse_constraints(t: _Table, design: Design, chain_names: Sequence[str]) -> ConstraintsSpec:
    t.check_keys(("joint_limits", "friction_coefficient", "singularity", "peak_torque", "motor_speed",
                  "allowable_stress"),
                 " of [constraints] (design bounds come from [[design_variables]])")
    mu = t.number("friction_coefficient", DEFAULT_FRICTION_COEFFICIENT, gt=0.0)
    limits_table = t.table("joint_limits")
    limits = {}
    for joint in limits_table.data:
        if joint not in design.joint_names:
            limits_table.fail(joint, f": '{joint}' is not a joint of the design (joints: {list(design.joint_names)})")
        lower, upper = limits_table.vector(joint, 2)
        if not lower < upper:
            limits_table.fail(joint, f"must be [lower, upper] with lower < upper [rad], got [{lower}, {upper}]")
        limits[joint] = (lower, upper)
    singularity = _parse_singularity(t.table("singularity"), chain_names) if "singularity" in t else None
    return ConstraintsSpec(
        types.MappingProxyType(limits), mu, singularity, t.boolean("peak_torque", True),
        t.boolean("motor_speed", True), t.number("allowable_stress", None, gt=0.0),
    )


def _parse_singularity(t: _Table, chain_names: Sequence[str]) -> SingularitySpec:
    """``[constraints.singularity]``: ``kind``, ``margin`` >= 0 and the constrained ``tasks`` (default: all)."""
    t.check_keys(("kind", "margin", "tasks"), " of [constraints.singularity]")
    kind = t.string("kind", choices=SINGULARITY_KINDS)
    margin = t.number("margin")
    if margin < 0.0:
        t.fail("margin", f"must be >= 0 (a least {kind.replace('_', ' ')}), got {margin!r}")
    names = t.strings("tasks", tuple(chain_names))
    if not names:
        t.fail("tasks", "must name at least one task (leave the key out to constrain every task)")
    for k, name in enumerate(names):
        if name not in chain_names:
            t.fail(f"tasks[{k}]", f": '{name}' is not a task (or gait leg) of the problem "
                                  f"(known: {list(chain_names)})")
        if name in names[:k]:
            t.fail(f"tasks[{k}]", f": '{name}' is listed twice")
    return SingularitySpec(kind, margin, tuple(names))


def _check_initial_q_within_limits(
    task_tables: Sequence[_Table], tasks: Sequence[TaskSpec], design: Design, constraints: ConstraintsSpec
) -> None:
    """Refuse an IK seed ``tasks[k].motion.initial_q[i]`` outside the ``[constraints.joint_limits]`` of its joint."""
    for t, task in zip(task_tables, tasks):
        given = isinstance(t.data.get("motion"), dict) and "initial_q" in t.data["motion"]
        for i, (joint, q) in enumerate(zip(design.chain(task.end_effector), task.motion.initial_q)):
            if joint not in constraints.joint_limits:
                continue
            lower, upper = constraints.joint_limits[joint]
            if not lower <= q <= upper:
                default = "" if given else " (the default: give tasks.motion.initial_q)"
                t.fail(f"motion.initial_q[{i}]", f"= {q} rad{default} is outside the joint limits of '{joint}', "
                                                 f"[{lower}, {upper}] rad ([constraints.joint_limits])")


# -------------------------------------------------------------------- gait
_GAIT_FIELD_READERS: Mapping[str, Callable[[_Table, str], Any]] = types.MappingProxyType({
    "n_cycles": lambda t, key: t.integer(key, ge=1),
    "swing_order": lambda t, key: t.strings(key),
    "com_offset": lambda t, key: t.vector(key, 3),
    "force_ramp_duration": lambda t, key: t.number(key, ge=0.0),
    "trunk_height": lambda t, key: "feet" if t.take(key) == "feet" else t.number(key),
    "centroid_offset": lambda t, key: t.vector(key, 2),
})
"""Readers of the gait parameters that are not plain numbers (the others: ``_Table.number``)."""
_GAIT_FIELDS = tuple(f.name for f in fields(QuasiStaticGaitParameters))
_FEET_DEPTH_TOLERANCE = 1e-6  # [m] trunk_height = "feet": the feet's depths may differ by this much


def _feet_depth(t: _Table, design: Design, feet: Mapping[str, str]) -> float:
    """``trunk_height = "feet"``: the common depth of the feet below the trunk frame in the design [m]."""
    depths = {leg: -float(design[frame].position[2]) for leg, frame in feet.items()}
    if max(depths.values()) - min(depths.values()) > _FEET_DEPTH_TOLERANCE or min(depths.values()) <= 0.0:
        t.fail("trunk_height", f'= "feet" needs every foot at one depth below the trunk frame, got '
                               f"{ {leg: round(d, 9) for leg, d in depths.items()} } m")
    return float(np.mean(list(depths.values())))


def _parse_gait(t: _Table, design: Design) -> GaitSpec:
    t.check_keys((*_GAIT_FIELDS, "feet", "motion", "tracking"), " of [gait]")
    feet_table = t.table("feet", required=True)
    feet_table.check_keys(LEGS, " of [gait.feet] (leg names)")
    feet = {}
    joints_seen: dict[str, str] = {}
    for leg in LEGS:
        frame = feet_table.string(leg)
        if frame not in design or design[frame].kind != "end_effector":
            feet_table.fail(leg, f": '{frame}' is not an end-effector of the design "
                                 f"(end-effectors: {list(design.end_effector_names)})")
        chain = design.chain(frame)
        if not chain:
            feet_table.fail(leg, f": foot '{frame}' hangs on the base (a leg needs at least one joint)")
        for joint in chain:
            if joint in joints_seen:
                feet_table.fail(leg, f": joint '{joint}' is shared with leg {joints_seen[joint]} (legs must be "
                                     "separate chains on the trunk)")
            joints_seen[joint] = leg
        feet[leg] = frame

    values = {  # fields left out keep the defaults of gait.py
        name: _GAIT_FIELD_READERS.get(name, _Table.number)(t, name) for name in _GAIT_FIELDS if name in t
    }
    if values.get("trunk_height") == "feet":
        values["trunk_height"] = _feet_depth(t, design, feet)
    try:
        parameters = QuasiStaticGaitParameters(**values)
    except GaitError as error:
        t.fail(None, f": {error}")
    if parameters.n_samples > MAX_SAMPLES:
        t.fail("duration", f"= {parameters.duration} s with sample_step = {parameters.sample_step} s gives "
                           f"{parameters.n_samples} samples, more than the {MAX_SAMPLES} allowed")

    motion_table = t.table("motion")
    motion_table.check_keys(("degree", "n_control"), " of [gait.motion]")
    degree = motion_table.integer("degree", DEFAULT_DEGREE, ge=2)
    n_control = motion_table.integer("n_control", DEFAULT_N_CONTROL, ge=degree + 1)
    if n_control > parameters.n_samples:
        motion_table.fail("n_control", f"= {n_control} exceeds the {parameters.n_samples} samples of the gait "
                                       "(the control points would not be determined by the samples)")
    tracking_table = t.table("tracking")
    tracking_table.check_keys(("tolerance",), " of [gait.tracking]")
    tolerance = tracking_table.number("tolerance", DEFAULT_TOLERANCE, ge=0.0)
    return GaitSpec(parameters, types.MappingProxyType(feet), MotionSpec(degree, n_control), tolerance)
