"""Property-based tests of the problem-file loader (codesign_nlp.problem.load): valid files load, mutations are
refused with a ProblemFileError and nothing else."""

from __future__ import annotations

import copy
import math
import tomllib
from pathlib import Path

import pytest
import tomli_w
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from codesign_nlp.exceptions import ProblemFileError
from codesign_nlp.problem import load_problem

BOUNDED = settings(max_examples=60, derandomize=True, deadline=None, database=None,
                   suppress_health_check=[HealthCheck.function_scoped_fixture])

BASE = tomllib.loads("""\
name = "mini"
[robot]
[[robot.frames]]
name = "base"
kind = "base"
[[robot.frames]]
name = "joint1"
kind = "joint"
parent = "base"
position = [0, 0, 0]
[[robot.frames]]
name = "joint2"
kind = "joint"
parent = "joint1"
position = [0, 1.5, 0]
[[robot.frames]]
name = "ee"
kind = "end_effector"
parent = "joint2"
position = [0, 3.0, 0]
[robot.design_rule]
kind = "point_mass_rod"
linear_density = 0.1
point_masses = { joint2 = 1.0 }
[[design_variables]]
kind = "translation"
frame = "joint2"
axis = "y"
lower = 0.5
upper = 2.5
[[tasks]]
name = "circle"
end_effector = "ee"
duration = 4.0
[tasks.trajectory]
kind = "circle"
center = [0, 2, 0]
diameter = 1.0
""")

REQUIRED = [
    ("name",), ("robot",), ("robot", "frames", 1, "name"), ("robot", "frames", 2, "kind"),
    ("robot", "frames", 3, "parent"), ("robot", "frames", 2, "position"), ("robot", "design_rule"),
    ("robot", "design_rule", "linear_density"), ("design_variables", 0, "frame"), ("design_variables", 0, "axis"),
    ("design_variables", 0, "lower"), ("design_variables", 0, "upper"), ("tasks", 0, "name"),
    ("tasks", 0, "end_effector"), ("tasks", 0, "duration"), ("tasks", 0, "trajectory"),
    ("tasks", 0, "trajectory", "kind"), ("tasks", 0, "trajectory", "center"), ("tasks", 0, "trajectory", "diameter"),
]


def _leaves(data, path=()):
    """(path, value) of every scalar and every list of numbers."""
    if isinstance(data, dict):
        for key, value in data.items():
            yield from _leaves(value, path + (key,))
    elif isinstance(data, list) and data and all(isinstance(v, dict) for v in data):
        for k, value in enumerate(data):
            yield from _leaves(value, path + (k,))
    else:
        yield path, data
        if isinstance(data, list):
            for k, value in enumerate(data):
                yield path + (k,), value


def _tables(data, path=()):
    """Paths of every table."""
    if isinstance(data, dict):
        yield path
        for key, value in data.items():
            yield from _tables(value, path + (key,))
    elif isinstance(data, list):
        for k, value in enumerate(data):
            if isinstance(value, dict):
                yield from _tables(value, path + (k,))


LEAVES = list(_leaves(BASE))
NUMBERS = [p for p, v in LEAVES if isinstance(v, (int, float)) and not isinstance(v, bool)]
STRINGS = [p for p, v in LEAVES if isinstance(v, str)]
VECTORS = [p for p, v in LEAVES if isinstance(v, list)]
TABLES = list(_tables(BASE))


def _set(data, path, value):
    data = copy.deepcopy(data)
    target = data
    for key in path[:-1]:
        target = target[key]
    target[path[-1]] = value
    return data


def _delete(data, path):
    data = copy.deepcopy(data)
    target = data
    for key in path[:-1]:
        target = target[key]
    del target[path[-1]]
    return data


def _write(tmp_path: Path, data) -> Path:
    path = tmp_path / "generated.toml"
    path.write_text(tomli_w.dumps(data))
    return path


def _refused(path: Path) -> None:
    with pytest.raises(ProblemFileError, match=r"generated\.toml: "):
        load_problem(path)


SAFE_NAMES = st.from_regex(r"[A-Za-z0-9_-][A-Za-z0-9._-]{0,20}", fullmatch=True)


@BOUNDED
@given(
    name=SAFE_NAMES,
    link=st.floats(0.6, 2.4),
    reach=st.floats(0.5, 3.0),
    density=st.floats(0.0, 10.0),
    mass=st.floats(0.0, 10.0),
    diameter=st.floats(0.01, 2.0),
    center=st.lists(st.floats(-3.0, 3.0), min_size=3, max_size=3),
    intervals=st.integers(30, 400),
    step=st.sampled_from([0.01, 0.02, 0.05, 0.1]),
)
def test_generated_valid_files_load(tmp_path, name, link, reach, density, mass, diameter, center, intervals, step):
    """Files with any valid names, positions, masses, shapes and durations load with those values."""
    data = _set(BASE, ("name",), name)
    data = _set(data, ("robot", "frames", 2, "position"), [0.0, link, 0.0])
    data = _set(data, ("robot", "frames", 3, "position"), [0.0, link + reach, 0.0])
    data = _set(data, ("robot", "design_rule", "linear_density"), density)
    data = _set(data, ("robot", "design_rule", "point_masses"), {"joint2": mass})
    data = _set(data, ("tasks", 0, "trajectory", "diameter"), diameter)
    data = _set(data, ("tasks", 0, "trajectory", "center"), center)
    data = _set(data, ("tasks", 0, "sample_step"), step)
    data = _set(data, ("tasks", 0, "duration"), round(intervals * step, 10))
    problem = load_problem(_write(tmp_path, data))
    assert problem.name == name and problem.tasks[0].trajectory.diameter == diameter
    assert problem.build_design()["joint2"].position[1] == pytest.approx(link)


@BOUNDED
@given(path=st.sampled_from(REQUIRED))
def test_deleted_required_keys_are_refused(tmp_path, path):
    """Deleting a required key gives a ProblemFileError."""
    _refused(_write(tmp_path, _delete(BASE, path)))


WRONG_FOR_NUMBER = st.one_of(st.text(max_size=5), st.booleans(), st.lists(st.integers(), max_size=2),
                             st.dictionaries(st.sampled_from("ab"), st.integers(), max_size=1))
WRONG_FOR_STRING = st.one_of(st.integers(), st.floats(allow_nan=False), st.booleans(),
                             st.lists(st.text(max_size=3), max_size=2))


@BOUNDED
@given(data=st.data())
def test_wrong_types_are_refused(tmp_path, data):
    """A number, string or vector replaced by a value of another type gives a ProblemFileError."""
    kind = data.draw(st.sampled_from(["number", "string", "vector"]))
    if kind == "number":
        path, value = data.draw(st.sampled_from(NUMBERS)), data.draw(WRONG_FOR_NUMBER)
    elif kind == "string":
        path, value = data.draw(st.sampled_from(STRINGS)), data.draw(WRONG_FOR_STRING)
    else:
        path, value = data.draw(st.sampled_from(VECTORS)), data.draw(st.one_of(st.floats(-1, 1), st.text(max_size=3)))
    _refused(_write(tmp_path, _set(BASE, path, value)))


@BOUNDED
@given(path=st.sampled_from(NUMBERS), value=st.sampled_from([math.nan, math.inf, -math.inf]))
def test_non_finite_numbers_are_refused(tmp_path, path, value):
    """nan, inf or -inf for any number gives a ProblemFileError."""
    _refused(_write(tmp_path, _set(BASE, path, value)))


@BOUNDED
@given(path=st.sampled_from(NUMBERS), value=st.sampled_from([1e300, -1e300, 1e30, 2**70, -(2**70)]))
def test_huge_numbers_load_or_are_refused(tmp_path, path, value):
    """A huge number anywhere either loads or gives a ProblemFileError, never another exception."""
    try:
        load_problem(_write(tmp_path, _set(BASE, path, value)))
    except ProblemFileError:
        pass


@BOUNDED
@given(path=st.sampled_from(VECTORS), longer=st.booleans())
def test_wrong_lengths_are_refused(tmp_path, path, longer):
    """A 3-vector with one entry more or less gives a ProblemFileError."""
    vector = dict(LEAVES)[path]
    _refused(_write(tmp_path, _set(BASE, path, vector + [0.0] if longer else vector[:-1])))


@BOUNDED
@given(path=st.sampled_from(TABLES), key=st.from_regex(r"zz[a-z_]{0,8}", fullmatch=True))
def test_unknown_keys_are_refused(tmp_path, path, key):
    """An unknown key in any table gives a ProblemFileError naming it."""
    data = _set(BASE, path + (key,), 1.0) if path else {**BASE, key: 1.0}
    with pytest.raises(ProblemFileError, match=key):
        load_problem(_write(tmp_path, data))


@BOUNDED
@given(position=st.integers(0, 10_000), byte=st.sampled_from([b"\xff", b"\xc3", b"\xe9", b"\x80"]))
def test_invalid_utf8_is_refused(tmp_path, position, byte):
    """A byte that cannot start or continue UTF-8, anywhere in the file, gives a ProblemFileError with a line."""
    raw = tomli_w.dumps(BASE).encode()
    position = position % (len(raw) + 1)
    path = tmp_path / "generated.toml"
    path.write_bytes(raw[:position] + byte + raw[position:])
    with pytest.raises(ProblemFileError, match=r"generated\.toml: is not UTF-8 text: byte 0x[0-9a-f]{2} at line \d+"):
        load_problem(path)


@BOUNDED
@given(encoding=st.sampled_from(["utf-16", "utf-16-le", "utf-32"]))
def test_other_encodings_are_refused(tmp_path, encoding):
    """A file in UTF-16 or UTF-32 gives a ProblemFileError."""
    path = tmp_path / "generated.toml"
    path.write_bytes(tomli_w.dumps(BASE).encode(encoding))
    _refused(path)
