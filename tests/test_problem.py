"""Problem files: loading, defaults, validation errors, runtime objects."""

from __future__ import annotations

import dataclasses
import os
import re
import hashlib
import tomllib
from pathlib import Path

import example_robot_data
import numpy as np
import pinocchio as pin
import pytest

import codesign_nlp.problem
import codesign_nlp.problem.load
from small_problems import SMALL_2R, write_small_2r
from codesign_nlp.app.pipeline import load_and_transcribe
from codesign_nlp.exceptions import ProblemFileError, SolverError, UnreachableTaskError
from codesign_nlp.model.bspline import ClampedBSpline
from codesign_nlp.model.design import Design
from codesign_nlp.model.design_rules import ModelInertiaRule, PointMassRodRule
from codesign_nlp.model.tube import TubeRule
from codesign_nlp.model.design_variables import DesignVariable, FramePerturbation, FrameTranslation, LinkLength
from codesign_nlp.nlp.options import TranscriptionOptions
from codesign_nlp.problem import (
    CircleTrajectory,
    CsvTrajectory,
    FrameVariableSpec,
    LinkLengthVariableSpec,
    PolygonTrajectory,
    Problem,
    TranslationVariableSpec,
    load_problem,
    load_problem_with_settings,
    load_solver_settings,
    load_transcription_options,
)
from codesign_nlp.problem.load import DESIGN_VARIABLE_KINDS, TRAJECTORY_KINDS
from codesign_nlp.problem.spec import DEFAULT_REGULARIZATION, DESIGN_RULE_KINDS
from codesign_nlp.solvers.settings import SolverSettings
from small_problems import LEGS_FILE, SMALL_2R, write_small_2r

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = ROOT / "problems" / "planar_2r_three_tasks.toml"
FREE = ROOT / "problems" / "laikago_quasistatic_free.toml"

MINIMAL = """\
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
"""

URDF_2R = """\
<robot name="two_r">
  <link name="base_link"/>
  <link name="link1"><inertial><origin xyz="0 0.75 0"/><mass value="0.15"/>
    <inertia ixx="0.03" ixy="0" ixz="0" iyy="0.0001" iyz="0" izz="0.03"/></inertial></link>
  <link name="link2"><inertial><origin xyz="0 0.75 0"/><mass value="0.15"/>
    <inertia ixx="0.03" ixy="0" ixz="0" iyy="0.0001" iyz="0" izz="0.03"/></inertial></link>
  <link name="tool"/>
  <joint name="joint1" type="revolute"><parent link="base_link"/><child link="link1"/>
    <origin xyz="0 0 0"/><axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="10" velocity="10"/></joint>
  <joint name="joint2" type="revolute"><parent link="link1"/><child link="link2"/>
    <origin xyz="0 1.5 0"/><axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="10" velocity="10"/></joint>
  <joint name="tool_joint" type="fixed"><parent link="link2"/><child link="tool"/><origin xyz="0 1.5 0"/></joint>
</robot>
"""


def _write(tmp_path: Path, text: str, name: str = "planar.toml") -> Path:
    """Write a problem file into tmp_path."""
    path = tmp_path / name
    path.write_text(text)
    return path


def _variant(old: str, new: str, base: str = MINIMAL) -> str:
    """MINIMAL with one fragment replaced (the fragment must be present)."""
    assert old in base, old
    return base.replace(old, new, 1)


def _error(tmp_path: Path, text: str, match: str) -> ProblemFileError:
    """load_problem of ``text`` must raise a ProblemFileError matching ``match``."""
    path = _write(tmp_path, text)
    with pytest.raises(ProblemFileError, match=match) as info:
        load_problem(path)
    assert str(info.value).startswith(f"{path}: ")
    return info.value


# ------------------------------------------------------------ shipped file
def test_shipped_file_loads():
    """The section 4.1 problem loads with its 3 tasks, 2 design variables and 81 samples per task."""
    problem = load_problem(SHIPPED)
    assert problem.name == "planar_2r_three_tasks"
    assert problem.gravity == (0.0, -9.81, 0.0)
    assert problem.sha256 == hashlib.sha256(SHIPPED.read_bytes()).hexdigest()
    assert problem.path == SHIPPED
    assert [t.name for t in problem.tasks] == ["circle", "triangle", "square"]
    for task in problem.tasks:
        assert task.sample_times().shape == (81,)
        assert task.reference_positions().shape == (81, 3)
        assert task.tracking.axes == ("x", "y") and task.tracking.tolerance == 7e-5
        np.testing.assert_allclose(task.reference_positions()[:, 2], 0.0)
    assert [(t.motion.degree, t.motion.n_control) for t in problem.tasks] == [(3, 25), (3, 41), (3, 49)]
    assert isinstance(problem.tasks[0].trajectory, CircleTrajectory)
    assert [t.trajectory.sides for t in problem.tasks[1:]] == [3, 4]
    design = problem.build_design()
    assert design.joint_names == ("joint1", "joint2")
    np.testing.assert_allclose(design.screws()[:, 3:], [[0, 0, 1], [0, 0, 1]])
    parametrization = problem.build_parametrization(design)
    np.testing.assert_allclose(parametrization.initial, [1.5, 3.0])
    rule = problem.build_design_rule()
    assert isinstance(rule, PointMassRodRule)
    assert rule.point_masses["joint2"] == 1.0 and rule.linear_density == 0.1
    n_control = sum(t.motion.n_control * 2 for t in problem.tasks)
    assert parametrization.n_variables + n_control == 2 + 2 * (25 + 41 + 49)  # thesis: 152 with 25 each


def test_shipped_solver_settings_are_defaults():
    """The shipped [solver] table spells out the defaults, but for the thesis's unscaled constraints (pinned)."""
    problem, settings = load_problem_with_settings(SHIPPED)
    assert settings == dataclasses.replace(SolverSettings(), constraint_scaling="none") == load_solver_settings(SHIPPED)
    assert isinstance(problem, Problem)


def test_problem_is_frozen():
    """Problem statements are immutable."""
    problem = load_problem(SHIPPED)
    with pytest.raises(dataclasses.FrozenInstanceError):
        problem.name = "other"


# ----------------------------------------------------------------- defaults
def test_documented_defaults(tmp_path):
    """Every setting left out of the minimal file takes its documented default."""
    path = _write(tmp_path, MINIMAL)
    problem = load_problem(path)
    assert problem.description == ""
    assert problem.gravity == (0.0, 0.0, -9.81)
    assert problem.robot.floating_base is False and problem.robot.trunk is None
    assert problem.objective.kind == "effort" and problem.objective.weight == 1.0
    assert dict(problem.constraints.joint_limits) == {}
    (variable,) = problem.design_variables
    assert variable.name == "position_y:joint2" and variable.mirror is None and variable.move_descendants is False
    (task,) = problem.tasks
    assert task.sample_step == 0.05 and task.n_samples == 81
    assert task.motion.degree == 3 and task.motion.n_control == 25 and task.motion.initial_q == (0.0, 0.0)
    assert task.tracking.axes == ("x", "y", "z") and task.tracking.tolerance == 1e-4
    circle = task.trajectory
    assert circle.normal == (0.0, 0.0, 1.0) and circle.start_angle == 0.0
    assert circle.direction == "ccw" and circle.time_law == "uniform"
    assert load_solver_settings(path) == SolverSettings(
        max_iterations=500, tolerance=1e-8, hessian="gauss-newton", linear_solver="mumps", print_level=5,
        penalty_weight=1e3, penalty_smoothing=1e-3, step_size=1.0, pg_max_iterations=200, pg_relative_decrease=1e-8,
    )
    np.testing.assert_allclose(problem.build_design()["base"].placement, np.eye(4))


def test_polygon_and_variable_defaults(tmp_path):
    """Polygons default to the smooth law, rotation 0; link-length and frame variables get derived names."""
    text = _variant(
        'kind = "circle"\ncenter = [0, 2, 0]\ndiameter = 1.0',
        'kind = "polygon"\nsides = 5\ncenter = [0, 2, 0]\nside_length = 0.5',
    )
    text = _variant(
        "[[tasks]]",
        '[[design_variables]]\nkind = "link_length"\nparent = "joint2"\nchild = "ee"\nlower = 1.0\nupper = 2.0\n\n'
        '[[design_variables]]\nkind = "frame"\nframe = "joint1"\nlower = [-0.1, -0.1, -0.1, -0.2, -0.2, -0.2]\n'
        "upper = [0.1, 0.1, 0.1, 0.2, 0.2, 0.2]\n\n[[tasks]]",
        text,
    )
    problem = load_problem(_write(tmp_path, text))
    polygon = problem.tasks[0].trajectory
    assert isinstance(polygon, PolygonTrajectory)
    assert (polygon.sides, polygon.rotation, polygon.time_law, polygon.direction) == (5, 0.0, "smooth", "ccw")
    assert [v.name for v in problem.design_variables] == ["position_y:joint2", "length:joint2->ee", "eta:joint1"]
    assert problem.build_parametrization().n_variables == 1 + 1 + 6


def test_z_axis_and_rotation_frames(tmp_path):
    """z_axis sets the joint axis (x chosen automatically); rotation rows are taken as given."""
    text = _variant(
        'parent = "joint1"\nposition = [0, 1.5, 0]', 'parent = "joint1"\nposition = [0, 1.5, 0]\nz_axis = [1, 0, 0]'
    )
    text = _variant('parent = "base"\nposition = [0, 0, 0]',
                    'parent = "base"\nposition = [0, 0, 0]\nrotation = [[0, -1, 0], [1, 0, 0], [0, 0, 1]]', text)
    design = load_problem(_write(tmp_path, text)).build_design()
    np.testing.assert_allclose(design["joint2"].axis, [1, 0, 0])
    R = design["joint2"].placement[:3, :3]
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(design["joint1"].placement[:3, :3], [[0, -1, 0], [1, 0, 0], [0, 0, 1]])


def test_task_runtime_objects(tmp_path):
    """sample_times spans [0, duration] by sample_step; build_spline uses the motion settings."""
    text = _variant("duration = 4.0", "duration = 2.0\nsample_step = 0.1")
    text += "\n[tasks.motion]\ndegree = 4\nn_control = 12\n"
    (task,) = load_problem(_write(tmp_path, text)).tasks
    np.testing.assert_allclose(task.sample_times(), np.linspace(0.0, 2.0, 21))
    spline = task.build_spline()
    assert isinstance(spline, ClampedBSpline)
    assert (spline.degree, spline.n_control, spline.duration) == (4, 12, 2.0)


def test_csv_task(tmp_path):
    """A csv trajectory is read relative to the problem file."""
    times = np.arange(81) * 0.05
    rows = "\n".join(f"{t:.2f},{0.3 * np.cos(t):.12f},{2.0 + 0.3 * np.sin(t):.12f},0" for t in times)
    (tmp_path / "data").mkdir()
    (tmp_path / "data" / "path.csv").write_text("t,x,y,z\n" + rows + "\n")
    text = _variant('kind = "circle"\ncenter = [0, 2, 0]\ndiameter = 1.0', 'kind = "csv"\npath = "data/path.csv"')
    (task,) = load_problem(_write(tmp_path, text)).tasks
    assert isinstance(task.trajectory, CsvTrajectory)
    reference = task.reference_positions()
    np.testing.assert_allclose(reference[:, 0], 0.3 * np.cos(times), atol=1e-11)


def test_joint_limits(tmp_path):
    """[constraints.joint_limits] maps joints to (lower, upper) radians."""
    text = MINIMAL + "\n[constraints]\njoint_limits = { joint2 = [-3.0, 0.0] }\n"
    problem = load_problem(_write(tmp_path, text))
    assert dict(problem.constraints.joint_limits) == {"joint2": (-3.0, 0.0)}


def test_initial_q_outside_the_joint_limits_is_refused(tmp_path):
    """An IK seed outside [constraints.joint_limits] names tasks[k].motion.initial_q[i], the joint and its limits."""
    limits = "\n[constraints]\njoint_limits = { joint2 = [-3.0, -0.5] }\n"
    _error(
        tmp_path,
        MINIMAL + "\n[tasks.motion]\ninitial_q = [0.0, -0.2]\n" + limits,
        r"tasks\[0\]\.motion\.initial_q\[1\] = -0\.2 rad is outside the joint limits of 'joint2', \[-3\.0, -0\.5\] rad",
    )
    _error(tmp_path, MINIMAL + limits, r"tasks\[0\]\.motion\.initial_q\[1\] = 0\.0 rad \(the default")
    problem = load_problem(_write(tmp_path, MINIMAL + "\n[tasks.motion]\ninitial_q = [5.0, -0.5]\n" + limits))
    assert problem.tasks[0].motion.initial_q == (5.0, -0.5)  # a limit is inclusive; joint1 has none


def test_urdf_robot_with_model_inertia(tmp_path):
    """A URDF robot defaults to the model_inertia rule and keeps the listed end-effectors."""
    (tmp_path / "two_r.urdf").write_text(URDF_2R)
    start = MINIMAL.index("[robot]")
    end = MINIMAL.index("[[design_variables]]")
    text = MINIMAL[:start] + '[robot]\nurdf = "two_r.urdf"\nend_effectors = ["tool"]\n\n' + MINIMAL[end:]
    text = text.replace('end_effector = "ee"', 'end_effector = "tool"')
    problem = load_problem(_write(tmp_path, text))
    design = problem.build_design()
    assert design.joint_names == ("joint1", "joint2") and design.end_effector_names == ("tool",)
    np.testing.assert_allclose(design["tool"].position, [0, 3.0, 0], atol=1e-12)
    rule = problem.build_design_rule()
    assert isinstance(rule, ModelInertiaRule)
    assert rule.link_inertias(design)[0, 0] == pytest.approx(0.15)


def test_example_robot_data_model(tmp_path):
    """robot.model loads an example-robot-data robot; the chain sets the length of initial_q."""
    start = MINIMAL.index("[robot]")
    end = MINIMAL.index("[[tasks]]")
    text = MINIMAL[:start] + '[robot]\nmodel = "double_pendulum"\nend_effectors = ["link2"]\n\n' + MINIMAL[end:]
    problem = load_problem(_write(tmp_path, text.replace('end_effector = "ee"', 'end_effector = "link2"')))
    assert problem.robot.source == "model" and not problem.floating_base
    assert problem.build_design().joint_names == ("joint1", "joint2")
    assert problem.tasks[0].motion.initial_q == (0.0, 0.0)
    _error(tmp_path, text.replace('"double_pendulum"', '"no_such_robot"'), r"robot\.model cannot be loaded")


def test_floating_base_with_tasks_needs_a_gait(tmp_path):
    """A floating base with [[tasks]] and no [gait] is refused (it would be solved as a fixed base)."""
    for trunk in ("", "[robot.trunk]\nmass = 15.0\ninertia = [0.1062, 0.3406, 0.3906, 0, 0, 0]\n"):
        text = _variant("[robot]\n", "[robot]\nfloating_base = true\n" + trunk)
        _error(tmp_path, text, r"planar\.toml: tasks with a floating base .* need a \[gait\]")


# --------------------------------------------------------------- validation
def test_unknown_key_top_level(tmp_path):
    """An unknown top-level key is an error naming it."""
    _error(tmp_path, 'colour = "red"\n' + MINIMAL, r"planar.toml: colour is not a known key at the top level")


def test_unknown_key_nested_suggests(tmp_path):
    """An unknown nested key names its dotted path and the closest known key."""
    text = _variant("diameter = 1.0", "diametre = 1.0")
    _error(tmp_path, text, r"tasks\[0\]\.trajectory\.diametre is not a known key of a circle .*did you mean 'diameter'")


def test_key_of_another_kind_is_unknown(tmp_path):
    """A polygon key on a circle is unknown."""
    _error(
        tmp_path,
        _variant("diameter = 1.0", "diameter = 1.0\nsides = 4"),
        r"tasks\[0\]\.trajectory\.sides is not a known key",
    )


def test_wrong_type(tmp_path):
    """A string where a number belongs names the key and the type."""
    _error(
        tmp_path,
        _variant("duration = 4.0", 'duration = "four"'),
        r"tasks\[0\]\.duration must be a number, got 'four' \(string\)",
    )
    _error(tmp_path, _variant('name = "mini"', "name = 3"), r"name must be a string, got 3 \(integer\)")
    _error(tmp_path, _variant("lower = 0.5", "lower = true"), r"design_variables\[0\]\.lower must be a number")


def test_negative_duration(tmp_path):
    """A negative duration is refused."""
    _error(tmp_path, _variant("duration = 4.0", "duration = -4.0"), r"tasks\[0\]\.duration must be > 0")


def test_negative_diameter(tmp_path):
    """The message format: file, dotted key, rule, value."""
    error = _error(
        tmp_path,
        _variant("diameter = 1.0", "diameter = -1.0"),
        r"tasks\[0\]\.trajectory\.diameter must be > 0",
    )
    assert str(error).endswith("planar.toml: tasks[0].trajectory.diameter must be > 0, got -1.0")


def test_sample_step_must_divide_duration(tmp_path):
    """A duration that is not a multiple of sample_step is refused."""
    _error(
        tmp_path,
        _variant("duration = 4.0", "duration = 4.0\nsample_step = 0.3"),
        r"tasks\[0\]\.sample_step = 0.3 s does not divide",
    )


def test_bounds_exclude_initial_design(tmp_path):
    """Bounds that exclude the initial coordinate name the variable."""
    _error(tmp_path, _variant("lower = 0.5\nupper = 2.5", "lower = 2.0\nupper = 2.5"),
           r"design_variables\[0\]: design variable 'position_y:joint2': initial value 1.5 is outside its bounds "
           r"\[2.0, 2.5\]")


def test_nonexistent_frames(tmp_path):
    """Design-variable frames, end-effectors, masses and joint limits must exist."""
    _error(
        tmp_path,
        _variant('frame = "joint2"', 'frame = "joint9"'),
        r"design_variables\[0\]\.frame: frame 'joint9' does not exist",
    )
    _error(
        tmp_path,
        _variant('end_effector = "ee"', 'end_effector = "joint2"'),
        r"tasks\[0\]\.end_effector: 'joint2' is not an end-effector",
    )
    _error(
        tmp_path,
        _variant("{ joint2 = 1.0 }", "{ elbow = 1.0 }"),
        r"robot\.design_rule\.point_masses\.elbow: frame 'elbow' does not exist",
    )
    _error(
        tmp_path,
        MINIMAL + "\n[constraints]\njoint_limits = { knee = [-1, 1] }\n",
        r"constraints\.joint_limits\.knee: 'knee' is not a joint",
    )
    _error(
        tmp_path,
        _variant('parent = "joint1"', 'parent = "jointX"'),
        r"robot\.frames\[2\]\.parent of frame 'joint2': frame 'jointX' does not exist",
    )


def test_bad_frame_orientations(tmp_path):
    """A non-unit z_axis or a non-orthonormal rotation names the frame."""
    _error(tmp_path, _variant("position = [0, 1.5, 0]", "position = [0, 1.5, 0]\nz_axis = [0, 0, 2]"),
           r"robot\.frames\[2\]\.z_axis of frame 'joint2' must be a unit vector")
    sheared = "position = [0, 1.5, 0]\nrotation = [[1, 0, 0], [0, 1, 0], [0, 0.1, 1]]"
    _error(tmp_path, _variant("position = [0, 1.5, 0]", sheared),
           r"robot\.frames\[2\]\.rotation of frame 'joint2' is not a rotation matrix")


def test_ma97_refused(tmp_path):
    """An HSL linear solver is refused by load_problem and load_solver_settings."""
    path = _write(tmp_path, MINIMAL + '\n[solver]\nlinear_solver = "ma97"\n')
    for load in (load_problem, load_solver_settings):
        match = r"solver\.linear_solver must be one of \['mumps', 'spral'\], got 'ma97'"
        with pytest.raises(ProblemFileError, match=match):
            load(path)


def test_solver_setting_types(tmp_path):
    """Solver settings are type-checked and unknown solver keys refused."""
    _error(tmp_path, MINIMAL + "\n[solver]\nmax_iterations = 10.5\n", r"solver\.max_iterations must be an integer")
    _error(
        tmp_path,
        MINIMAL + '\n[solver]\nhessian = "bfgs"\n',
        r"solver\.hessian must be one of \['gauss-newton', 'lbfgs'\]",
    )
    _error(
        tmp_path,
        MINIMAL + "\n[solver]\nmax_iter = 10\n",
        r"solver\.max_iter is not a known key .*did you mean 'max_iterations'",
    )


def test_motion_and_tracking_checks(tmp_path):
    """initial_q needs one angle per chain joint; axes must be x, y or z."""
    _error(
        tmp_path,
        MINIMAL + "\n[tasks.motion]\ninitial_q = [0.1]\n",
        r"tasks\[0\]\.motion\.initial_q must have one angle per joint",
    )
    _error(
        tmp_path,
        MINIMAL + '\n[tasks.tracking]\naxes = ["x", "w"]\n',
        r"tasks\[0\]\.tracking\.axes\[1\] must be one of",
    )
    _error(
        tmp_path,
        MINIMAL + "\n[tasks.motion]\nn_control = 200\n",
        r"tasks\[0\]\.motion\.n_control = 200 exceeds the 81 samples",
    )


def test_structure_errors(tmp_path):
    """Invalid TOML, missing required keys, two robot sources, a trunk without a floating base."""
    _error(tmp_path, MINIMAL + "\n[[tasks]\n", r"invalid TOML")
    _error(tmp_path, _variant('name = "mini"\n', ""), r"planar.toml: name is required but missing")
    _error(
        tmp_path,
        _variant("[robot]\n", '[robot]\nmodel = "ur5"\n'),
        r"robot needs exactly one of 'frames', 'model' or 'urdf'",
    )
    _error(
        tmp_path,
        _variant("[robot]\n", "[robot]\n[robot.trunk]\nmass = 1.0\n"),
        r"robot\.trunk is only used with a floating base",
    )
    rule = 'kind = "point_mass_rod"\nlinear_density = 0.1\npoint_masses = { joint2 = 1.0 }'
    _error(tmp_path, _variant(rule, 'kind = "model_inertia"'),
           r"robot\.design_rule\.kind = \"model_inertia\" needs robot\.model or robot\.urdf")
    with pytest.raises(ProblemFileError, match="cannot read problem file"):
        load_problem(tmp_path / "missing.toml")


def test_solver_settings_direct_validation():
    """SolverSettings refuses bad values when constructed directly too."""
    with pytest.raises(SolverError, match="SolverSettings.linear_solver .*ma97"):
        SolverSettings(linear_solver="ma97")
    with pytest.raises(SolverError, match="SolverSettings.tolerance must be > 0"):
        SolverSettings(tolerance=0.0)
    options = SolverSettings(hessian="lbfgs").ipopt_options()
    assert options["hessian_approximation"] == "limited-memory" and options["linear_solver"] == "mumps"


def test_design_is_a_design():
    """build_design returns a Design with the file's frames."""
    design = load_problem(SHIPPED).build_design()
    assert isinstance(design, Design)
    np.testing.assert_allclose(design["ee"].position, [0, 3.0, 0])


# ------------------------------------------------------------ package layout
def test_package_exports():
    """codesign_nlp.problem re-exports the statement and the loaders; problem.load keeps the loader names."""
    assert codesign_nlp.problem.__all__ == sorted(codesign_nlp.problem.__all__)
    for name in codesign_nlp.problem.__all__:
        assert hasattr(codesign_nlp.problem, name), name
    for name in ("load_problem", "load_solver_settings", "load_transcription_options", "load_problem_with_settings"):
        assert getattr(codesign_nlp.problem.load, name) is getattr(codesign_nlp.problem, name)


# ------------------------------------------------------------ kind registries
_TRAJECTORIES = {
    "circle": 'kind = "circle"\ncenter = [0, 2, 0]\ndiameter = 1.0',
    "triangle": 'kind = "triangle"\ncenter = [0, 2, 0]\nside_length = 0.5',
    "square": 'kind = "square"\ncenter = [0, 2, 0]\nside_length = 0.5',
    "polygon": 'kind = "polygon"\nsides = 6\ncenter = [0, 2, 0]\nside_length = 0.3',
    "csv": 'kind = "csv"\npath = "path.csv"',
    "pose_csv": 'kind = "pose_csv"\npath = "pose.csv"',
    "helix": 'kind = "helix"\ncenter = [0.3, 2, 0]\nradius = 0.3\nheight = 0.0\nturns = 1',
    "line": 'kind = "line"\nstart = [0.3, 2, 0]\nend = [0.0, 2.3, 0]',
    "waypoints": 'kind = "waypoints"\npoints = [[0.3, 2, 0], [0, 2.3, 0], [0.3, 2, 0]]\ntimes = [0, 2, 4]',
}
_DESIGN_VARIABLES = {
    "translation": ('kind = "translation"\nframe = "joint2"\naxis = "y"\nlower = 0.5\nupper = 2.5', FrameTranslation),
    "link_length": ('kind = "link_length"\nparent = "joint2"\nchild = "ee"\nlower = 1.0\nupper = 2.0', LinkLength),
    "frame": ('kind = "frame"\nframe = "joint1"\nlower = [-0.1, -0.1, -0.1, -0.2, -0.2, -0.2]\n'
              "upper = [0.1, 0.1, 0.1, 0.2, 0.2, 0.2]", FramePerturbation),
}


@pytest.mark.parametrize("kind", TRAJECTORY_KINDS)
def test_every_trajectory_kind_loads(tmp_path, kind):
    """Each kind of the trajectory registry loads into a spec of that kind (the list of kinds is the registry's)."""
    assert list(TRAJECTORY_KINDS) == list(_TRAJECTORIES) == [
        "circle", "triangle", "square", "polygon", "csv", "pose_csv", "helix", "line", "waypoints",
    ]
    times = np.arange(81) * 0.05
    (tmp_path / "path.csv").write_text("t,x,y,z\n" + "\n".join(f"{t:.2f},0.3,2.0,0" for t in times) + "\n")
    (tmp_path / "pose.csv").write_text("t,x,y,z,qw,qx,qy,qz\n" + "\n".join(f"{t:.2f},0.3,2.0,0,1,0,0,0"
                                                                             for t in times) + "\n")
    text = _variant('kind = "circle"\ncenter = [0, 2, 0]\ndiameter = 1.0', _TRAJECTORIES[kind])
    (task,) = load_problem(_write(tmp_path, text)).tasks
    assert task.trajectory.kind == kind
    assert task.reference_positions().shape == (81, 3)


@pytest.mark.parametrize("kind", DESIGN_VARIABLE_KINDS)
def test_every_design_variable_kind_loads(tmp_path, kind):
    """Each kind of the design-variable registry loads into its spec, which is the runtime variable itself."""
    assert list(DESIGN_VARIABLE_KINDS) == list(_DESIGN_VARIABLES) == ["translation", "link_length", "frame"]
    fragment, runtime_class = _DESIGN_VARIABLES[kind]
    problem = load_problem(_write(tmp_path, _variant(_DESIGN_VARIABLES["translation"][0], fragment)))
    (variable,) = problem.design_variables
    assert variable.kind == kind and isinstance(variable, runtime_class) and isinstance(variable, DesignVariable)
    assert problem.build_parametrization().variables == (variable,)


@pytest.mark.parametrize("kind", DESIGN_RULE_KINDS)
def test_every_design_rule_kind_loads(tmp_path, kind):
    """Each design-rule kind the statement can build is read by the loader."""
    assert list(DESIGN_RULE_KINDS) == ["point_mass_rod", "tube", "model_inertia"]
    text = MINIMAL
    if kind == "tube":
        text = MINIMAL.replace('kind = "point_mass_rod"\nlinear_density = 0.1\n',
                               'kind = "tube"\ndensity = 2700.0\nouter_radius = 0.01\nwall_thickness = 0.001\n')
        assert 'kind = "tube"' in text
    if kind == "model_inertia":
        (tmp_path / "two_r.urdf").write_text(URDF_2R)
        start, end = MINIMAL.index("[robot]"), MINIMAL.index("[[design_variables]]")
        text = MINIMAL[:start] + '[robot]\nurdf = "two_r.urdf"\nend_effectors = ["tool"]\n\n' + MINIMAL[end:]
        text = text.replace('end_effector = "ee"', 'end_effector = "tool"')
    problem = load_problem(_write(tmp_path, text))
    assert problem.robot.design_rule.kind == kind
    rule = problem.build_design_rule()
    assert isinstance(rule, {"point_mass_rod": PointMassRodRule, "tube": TubeRule, "model_inertia": ModelInertiaRule}[kind])


# --------------------------------------------------------- design variables
def test_design_variable_specs_are_the_runtime_variables():
    """A design-variable spec is its runtime variable (same attributes), with the name always filled in."""
    spec = TranslationVariableSpec("joint2", "y", 0.5, 2.5)
    assert spec.name == spec.label == "position_y:joint2" and spec.kind == "translation"
    assert isinstance(spec, FrameTranslation)
    assert LinkLengthVariableSpec("joint2", "ee", 1.0, 2.0, name="arm").name == "arm"
    assert FrameVariableSpec("joint1", (-0.1,) * 6, (0.1,) * 6).name == "eta:joint1"
    assert dataclasses.replace(spec, lower=0.4).name == "position_y:joint2"


def test_design_variable_errors_name_their_table(tmp_path):
    """What the runtime design variable refuses is reported under the key of the table it came from."""
    _error(tmp_path, _variant("upper = 2.5", "upper = 0.4"),
           r"design_variables\[0\]: design variable 'position_y:joint2': lower bound 0.5 > upper bound 0.4")
    _error(tmp_path, _variant("upper = 2.5", 'upper = 2.5\nmirror = "ee"'),
           r"design_variables\[0\]: design variable 'position_y:joint2': mirror frame 'ee' is of kind 'end_effector'")
    second = '\n[[design_variables]]\nkind = "translation"\nframe = "ee"\naxis = "y"\nlower = 2.0\nupper = 4.0\n'
    _error(tmp_path, _variant("upper = 2.5\n", "upper = 2.5\nname = \"a\"\n" + second + 'name = "a"\n'),
           r"design_variables\[1\]: design variable 'a' is defined twice")
    _error(tmp_path, _variant('frame = "joint2"\naxis = "y"', 'frame = "joint2"\naxis = "y"\nmirror = "elbow"'),
           r"design_variables\[0\]\.mirror: frame 'elbow' does not exist")


# -------------------------------------------------------- [transcription]
def test_transcription_defaults_and_table(tmp_path):
    """Without [transcription] the options are the defaults; the table sets constraint_curvature."""
    assert load_transcription_options(_write(tmp_path, MINIMAL)) == TranscriptionOptions()
    path = _write(tmp_path, MINIMAL + '\n[transcription]\nconstraint_curvature = "kinematic-convex"\n')
    assert load_transcription_options(path) == TranscriptionOptions(constraint_curvature="kinematic-convex")
    load_problem(path)  # the table is valid for load_problem too


def test_transcription_option_read_from_the_solver_table(tmp_path):
    """[solver] constraint_curvature (the former spelling) is read as the transcription option, not a solver setting."""
    path = _write(tmp_path, MINIMAL + '\n[solver]\nconstraint_curvature = "full"\nmax_iterations = 7\n')
    assert load_transcription_options(path) == TranscriptionOptions(constraint_curvature="full")
    assert load_solver_settings(path) == SolverSettings(max_iterations=7)
    assert "constraint_curvature" not in {f.name for f in dataclasses.fields(SolverSettings)}
    load_problem(path)


def test_transcription_option_given_twice_is_refused(tmp_path):
    """constraint_curvature in both [solver] and [transcription] is a ProblemFileError naming the key."""
    text = MINIMAL + '\n[solver]\nconstraint_curvature = "full"\n\n[transcription]\nconstraint_curvature = "full"\n'
    match = r"solver\.constraint_curvature is also given as transcription\.constraint_curvature"
    _error(tmp_path, text, match)
    with pytest.raises(ProblemFileError, match=match):
        load_transcription_options(_write(tmp_path, text))


def test_transcription_unknown_value_or_key_is_refused(tmp_path):
    """An unknown constraint_curvature (either table) or an unknown [transcription] key names the key."""
    choices = r"must be one of \['auto', 'none', 'kinematic', 'kinematic-convex', 'full'\], got 'most'"
    for table in ("transcription", "solver"):
        text = MINIMAL + f'\n[{table}]\nconstraint_curvature = "most"\n'
        _error(tmp_path, text, rf"{table}\.constraint_curvature {choices}")
        with pytest.raises(ProblemFileError, match=rf"{table}\.constraint_curvature {choices}"):
            load_transcription_options(_write(tmp_path, text))
    _error(tmp_path, MINIMAL + "\n[transcription]\nconstraint_curvatur = \"full\"\n",
           r"transcription\.constraint_curvatur is not a known key of \[transcription\].*"
           r"did you mean 'constraint_curvature'")


def test_shipped_free_gait_file_uses_the_transcription_table():
    """laikago_quasistatic_free.toml states constraint_curvature = "full" in [transcription], not in [solver]."""
    data = tomllib.loads(FREE.read_text())
    assert data["transcription"] == {"constraint_curvature": "full"}
    assert "constraint_curvature" not in data["solver"]
    assert load_transcription_options(FREE) == TranscriptionOptions(constraint_curvature="full")


# ------------------------------------------------------------ legged problem files
LEGS = ROOT / "problems" / "laikago_quasistatic_legs.toml"
FREE = ROOT / "problems" / "laikago_quasistatic_free.toml"


def test_problem_files_load():
    """Both Laikago files load with 4 / 48 design variables, mu = 0.6 and Table A.1 leg lengths."""
    legs_problem, free_problem = load_problem(LEGS), load_problem(FREE)
    assert len(legs_problem.build_parametrization().names) == 4
    assert len(free_problem.build_parametrization().names) == 48
    for problem in (legs_problem, free_problem):
        assert problem.floating_base and problem.tasks == () and problem.gait is not None
        assert problem.constraints.friction_coefficient == 0.6
        assert dict(problem.gait.feet) == {leg: f"{leg}_foot" for leg in ("FR", "FL", "RR", "RL")}
        lengths = problem.build_design().link_lengths()
        for leg in ("FR", "FL", "RR", "RL"):
            assert lengths[f"{leg}_T2->{leg}_T3"] == pytest.approx(0.253, abs=6e-4)
            assert lengths[f"{leg}_T3->{leg}_foot"] == pytest.approx(0.278, abs=6e-4)
    T = legs_problem.build_design().placement("FL_T1")
    assert np.linalg.det(T[:3, :3]) == pytest.approx(1.0) and np.allclose(T[:3, 2], [1, 0, 0])


@pytest.mark.parametrize(
    "old, new, match",
    [
        ("floating_base = true", "floating_base = false", r"robot\.trunk is only used with a floating base"),
        ("[gait]\n", "[gait]\nstride = 1.0\n", r"gait\.stride is not a known key"),
        ('FR = "FR_foot"', 'FR = "FR_T3"', r"gait\.feet\.FR: 'FR_T3' is not an end-effector"),
        ("step_length = 0.10", "step_length = -0.1", r"gait: step_length must be >= 0"),
        ("friction_coefficient = 0.6", "friction_coefficient = 0.0", r"constraints\.friction_coefficient must be > 0"),
        ("n_control = 121", "n_control = 200", r"gait\.motion\.n_control = 200 exceeds the 161 samples"),
    ],
)
def test_problem_file_errors(tmp_path, old, new, match):
    """Bad [gait] / [constraints] entries raise ProblemFileError naming the key."""
    text = LEGS.read_text()
    assert old in text
    path = tmp_path / "bad.toml"
    path.write_text(text.replace(old, new, 1))
    with pytest.raises(ProblemFileError, match=match):
        load_problem(path)


def test_gait_and_tasks_exclusive(tmp_path):
    """A [gait] problem refuses [[tasks]]."""
    text = LEGS.read_text().replace(
        "[gait]\n", '[[tasks]]\nname = "t"\nend_effector = "FR_foot"\nduration = 1.0\n'
        '[tasks.trajectory]\nkind = "circle"\ncenter = [0, 0, -0.4]\ndiameter = 0.01\n\n[gait]\n', 1
    )
    path = tmp_path / "both.toml"
    path.write_text(text)
    with pytest.raises(ProblemFileError, match=r"tasks cannot be given together with \[gait\]"):
        load_problem(path)


# ------------------------------------------------------------ 3-D trajectory kinds
SPATIAL = ROOT / "problems" / "spatial_3r_helix.toml"
_HELIX_TABLE = """[tasks.trajectory]
kind = "helix"
center = [0.55, 0.0, 0.2]  # m, centre of the first turn's circle
radius = 0.15              # m
height = 0.3               # m
turns = 1.5
axis = [0.0, 0.0, 1.0]
time_law = "smooth"        # rest to rest
"""


def _spatial_with(tmp_path, trajectory: str) -> Path:
    text = SPATIAL.read_text()
    assert _HELIX_TABLE in text
    path = tmp_path / "spatial.toml"
    path.write_text(text.replace(_HELIX_TABLE, trajectory))
    return path


def test_spatial_helix_file_loads_with_a_climbing_reference():
    """spatial_3r_helix.toml loads a helix whose reference climbs its height over the task, radius kept."""
    problem = load_problem(SPATIAL)
    task = problem.tasks[0]
    reference = task.reference_positions()
    assert task.trajectory.kind == "helix" and reference.shape == (121, 3)
    assert reference[-1, 2] - reference[0, 2] == pytest.approx(0.3, abs=1e-12)
    np.testing.assert_allclose(np.linalg.norm(reference[:, :2] - [0.55, 0.0], axis=1), 0.15, atol=1e-12)


@pytest.mark.parametrize(
    "trajectory",
    [
        '[tasks.trajectory]\nkind = "line"\nstart = [0.5, -0.2, 0.3]\nend = [0.5, 0.2, 0.5]\n',
        '[tasks.trajectory]\nkind = "waypoints"\npoints = [[0.5, 0.0, 0.3], [0.5, 0.2, 0.5], [0.4, 0.3, 0.4]]\n'
        "times = [0.0, 2.0, 6.0]\n",
    ],
)
def test_line_and_waypoint_tasks_load_and_start_at_their_first_point(tmp_path, trajectory):
    """A line or waypoints task loads and its reference starts at its first point and ends at its last."""
    problem = load_problem(_spatial_with(tmp_path, trajectory))
    reference = problem.tasks[0].reference_positions()
    spec = problem.tasks[0].trajectory
    first, last = (spec.start, spec.end) if spec.kind == "line" else (spec.points[0], spec.points[-1])
    np.testing.assert_allclose(reference[0], first, atol=1e-12)
    np.testing.assert_allclose(reference[-1], last, atol=1e-12)


@pytest.mark.parametrize(
    ("trajectory", "match"),
    [
        ('[tasks.trajectory]\nkind = "spiral"\n', r"tasks\[0\]\.trajectory\.kind must be one of \[.*'helix'"),
        ('[tasks.trajectory]\nkind = "waypoints"\npoints = [[0.5, 0, 0.3], [0.5, 0.2, 0.5], [0.4, 0.3, 0.4]]\n'
         "times = [0.0, 4.0, 3.0]\n", r"tasks\[0\]\.trajectory\.times\[2\] = 3\.0 s must be later than times\[1\]"),
        ('[tasks.trajectory]\nkind = "waypoints"\npoints = [[0.5, 0, 0.3], [0.5, 0.2]]\ntimes = [0.0, 6.0]\n',
         r"tasks\[0\]\.trajectory\.points\[1\] must be a point \[x, y, z\]"),
        ('[tasks.trajectory]\nkind = "waypoints"\npoints = [[0.5, 0, 0.3], [0.5, 0.2, 0.5]]\ntimes = [0.0, 5.0]\n',
         r"tasks\[0\]\.trajectory: point_times must start at 0 and end at the duration"),
        ('[tasks.trajectory]\nkind = "helix"\ncenter = [0, 0, 0]\nradius = -0.1\nheight = 0.1\nturns = 1\n',
         r"tasks\[0\]\.trajectory\.radius must be > 0"),
        ('[tasks.trajectory]\nkind = "helix"\ncenter = [0, 0, 0]\nradius = 0.1\nheight = 0.1\nturns = 1\n'
         "axis = [0, 0, 0]\n", r"tasks\[0\]\.trajectory\.axis must be a non-zero vector"),
        ('[tasks.trajectory]\nkind = "line"\nstart = [0.5, 0.0]\nend = [0.5, 0.2, 0.5]\n',
         r"tasks\[0\]\.trajectory\.start must have 3 entries"),
    ],
)
def test_bad_3d_trajectories_name_the_key(tmp_path, trajectory, match):
    """An unknown kind, waypoints out of time order or malformed, a bad helix or line: ProblemFileError naming the key."""
    with pytest.raises(ProblemFileError, match=match):
        load_problem(_spatial_with(tmp_path, trajectory))


# ------------------------------------------------------ hostile-input limits
@pytest.mark.parametrize("name", ["../../escaped", "/abs/path", "", ".hidden", "a b", "x" * 101, "tab\t"])
def test_names_must_be_file_name_safe(tmp_path, name):
    """A problem name that is not a safe file name (it names the result folder) is refused."""
    _error(tmp_path, _variant('name = "mini"', f"name = {name!r}".replace("'", '"')),
           r"planar\.toml: name must be a file-name-safe name")


def test_safe_names_load(tmp_path):
    """Letters, digits, '-', '_' and '.' (not first) make a valid name."""
    assert load_problem(_write(tmp_path, _variant('name = "mini"', 'name = "Arm_2-r.v1"'))).name == "Arm_2-r.v1"


def test_sample_count_is_limited(tmp_path):
    """duration / sample_step + 1 over MAX_SAMPLES is refused before anything is sampled."""
    limit = codesign_nlp.problem.load.MAX_SAMPLES
    _error(tmp_path, _variant("duration = 4.0", "duration = 1e5"),
           rf"tasks\[0\]\.duration = 100000\.0 s .* gives 2000001 samples, more than the {limit} allowed")


def test_integer_settings_are_bounded(tmp_path):
    """max_iterations = 2**70 (which would wrap in Ipopt) and a huge spline size are refused."""
    _error(tmp_path, MINIMAL + "\n[solver]\nmax_iterations = 1180591620717411303424\n",
           r"solver\.max_iterations must be in 1\.\.10000000")
    _error(tmp_path, _variant("diameter = 1.0", "diameter = 1.0\n[tasks.motion]\ndegree = 100000000"),
           r"tasks\[0\]\.motion\.degree must be <= 10000000")


def test_non_regular_files_are_refused_without_opening(tmp_path):
    """A folder or a named pipe is refused at once (a pipe would block a reader forever)."""
    with pytest.raises(ProblemFileError, match="is not a regular file"):
        load_problem(tmp_path)
    pipe = tmp_path / "pipe.toml"
    os.mkfifo(pipe)
    with pytest.raises(ProblemFileError, match="pipe.toml: is not a regular file"):
        load_problem(pipe)


def test_oversized_file_is_refused(tmp_path):
    """A file over MAX_PROBLEM_FILE_BYTES is refused naming the limit."""
    path = _write(tmp_path, MINIMAL + "#" * codesign_nlp.problem.load.MAX_PROBLEM_FILE_BYTES)
    with pytest.raises(ProblemFileError, match="more than the 1000000 bytes"):
        load_problem(path)


def test_byte_order_mark_is_accepted(tmp_path):
    """A UTF-8 byte-order mark is ignored; the sha256 is that of the text without it."""
    path = tmp_path / "bom.toml"
    path.write_bytes(b"\xef\xbb\xbf" + MINIMAL.encode())
    problem = load_problem(path)
    assert problem.name == "mini" and problem.sha256 == hashlib.sha256(MINIMAL.encode()).hexdigest()


def test_bad_encoding_names_the_line(tmp_path):
    """A byte that is not UTF-8 is reported with its line and column."""
    path = tmp_path / "latin1.toml"
    path.write_bytes(MINIMAL.replace('kind = "circle"', 'kind = "circle" # caf\xe9').encode("latin-1"))
    line = MINIMAL.splitlines().index('kind = "circle"') + 1
    with pytest.raises(ProblemFileError, match=rf"is not UTF-8 text: byte 0xe9 at line {line}, column 22"):
        load_problem(path)


def test_load_problem_text_matches_load_problem(tmp_path):
    """load_problem_text(text, path_hint) gives the problem load_problem reads from a file of that text."""
    path = _write(tmp_path, MINIMAL)
    from_file = load_problem(path)
    from_text = codesign_nlp.problem.load_problem_text(MINIMAL, tmp_path / "gone" / "planar.toml")
    assert from_text == dataclasses.replace(from_file, path=tmp_path / "gone" / "planar.toml")
    assert from_text.sha256 == from_file.sha256 and from_text.source_text == MINIMAL
    with pytest.raises(ProblemFileError, match=r"somewhere\.toml: invalid TOML"):
        codesign_nlp.problem.load_problem_text("name = ", "somewhere.toml")



def test_unreachable_target_reports_the_geometric_closest_distance(tmp_path):
    """A target 0.508 m beyond a 2 m reach reports that distance (not the residual of one Newton run)."""
    path = write_small_2r(tmp_path, SMALL_2R.replace("center = [0.0, 1.4, 0.0]", "center = [0.0, 2.5, 0.0]"))
    expected = np.hypot(0.2, 2.5) - 2.0
    with pytest.raises(UnreachableTaskError, match=rf"closest distance {expected:.3g} m"):
        load_and_transcribe(path)


# ------------------------------------------------- objective quadrature, regularisation, band
@pytest.mark.parametrize(
    "edit, key",
    [
        ('quadrature = "samples"', "objective.quadrature"),
        ("regularization = 0.0", "objective.regularization"),
    ],
)
def test_bad_objective_keys_are_named(tmp_path, edit, key):
    """An unknown quadrature rule or a negative regularisation is a ProblemFileError naming the key."""
    bad = {"objective.quadrature": 'quadrature = "simpson"', "objective.regularization": "regularization = -1e-6"}
    text = SMALL_2R.replace(edit, bad[key])
    with pytest.raises(ProblemFileError, match=key.replace(".", r"\.")):
        load_problem(write_small_2r(tmp_path, text))


def test_a_file_without_the_quadrature_key_gets_gauss(tmp_path):
    """Without objective.quadrature a task file uses the Gauss rule and the default regularisation."""
    text = SMALL_2R.replace('quadrature = "samples"\nregularization = 0.0\n', "")
    problem = load_problem(write_small_2r(tmp_path, text))
    assert problem.objective.quadrature == "gauss"
    assert problem.objective.regularization == DEFAULT_REGULARIZATION


@pytest.mark.parametrize(
    "line, key",
    [("check_step = 0.5", "check_step"), ("check_step = 0.0", "check_step"), ("check_margin = 1.0", "check_margin")],
)
def test_bad_band_keys_are_named(tmp_path, line, key):
    """A check step above the sample step or <= 0, or a margin >= 1, is a ProblemFileError naming the key."""
    text = SMALL_2R.replace("tolerance = 1e-3\n", f"tolerance = 1e-3\n{line}\n", 1)
    with pytest.raises(ProblemFileError, match=rf"tracking\.{key}"):
        load_problem(write_small_2r(tmp_path, text))


def test_gait_files_reject_the_gauss_rule(tmp_path):
    """A [gait] file asking for quadrature = "gauss" is a ProblemFileError naming objective.quadrature."""
    text = LEGS_FILE.read_text().replace('quadrature = "samples"', 'quadrature = "gauss"')
    path = tmp_path / "legs.toml"
    path.write_text(text)
    with pytest.raises(ProblemFileError, match=r"objective\.quadrature"):
        load_problem(path)


@pytest.mark.parametrize(
    "block, key",
    [
        ("quaternion = [1.0, 0.1, 0.0, 0.0]\ntolerance = 0.1", "quaternion"),
        ("keep = \"initial\"\ntolerance = 0.0", "tolerance"),
        ("keep = \"initial\"\ntolerance = -0.1", "tolerance"),
        ("rotation = [[1, 0, 0], [0, 1, 0], [0, 0, 2]]\ntolerance = 0.1", "rotation"),
        ("tolerance = 0.1", "orientation"),
    ],
)
def test_bad_orientation_input_is_named(tmp_path, block, key):
    """A non-unit quaternion, a tolerance <= 0, a non-rotation or no target: a ProblemFileError naming the key."""
    text = SMALL_2R.replace("[objective]", f"[tasks.orientation]\n{block}\n\n[objective]")
    with pytest.raises(ProblemFileError, match=key):
        load_problem(write_small_2r(tmp_path, text))


def test_unit_quaternion_gives_its_rotation(tmp_path):
    """quaternion = [w, x, y, z] of 90 degrees about z is the rotation matrix of that turn."""
    c = float(np.sqrt(0.5))
    text = SMALL_2R.replace("[objective]", f"[tasks.orientation]\nquaternion = [{c}, 0.0, 0.0, {c}]\n"
                                           "tolerance = 0.1\n\n[objective]")
    orientation = load_problem(write_small_2r(tmp_path, text)).tasks[0].orientation
    assert np.allclose(orientation.rotation, [[0, -1, 0], [1, 0, 0], [0, 0, 1]], atol=1e-12)
    assert orientation.tolerance == 0.1


def _pose_path_file(tmp_path, rows: str, orientation: str = 'keep = "trajectory"') -> Path:
    """The small 2-R file on a pose_csv path (tmp_path/pose.csv holds ``rows`` after the header)."""
    (tmp_path / "pose.csv").write_text("t,x,y,z,qw,qx,qy,qz\n" + rows)
    text = SMALL_2R.replace('kind = "circle"\ncenter = [0.0, 1.4, 0.0]\ndiameter = 0.4',
                            'kind = "pose_csv"\npath = "pose.csv"')
    text = text.replace("[objective]", f"[tasks.orientation]\n{orientation}\ntolerance = 0.1\n\n[objective]")
    return write_small_2r(tmp_path, text)


@pytest.mark.parametrize(
    "rows, match",
    [
        ("0,0,1.4,0,1,0,0,0\n1,0,1.4,0,1,0.01,0,0\n", r"tasks\[0\]\.trajectory\.path: .*pose.csv: the quaternion "
                                                  r"\[qw, qx, qy, qz\] on line 3 \(data row 2, t = 1.0 s\)"),
        ("0,0,1.4,0,1,0,0,0\n0,0,1.4,0,1,0,0,0\n", r"tasks\[0\]\.trajectory\.path: .*strictly increasing"),
        ("0,0,1.4,0,1,0,0,0\n1,0,1.4,0,1,0,0\n", r"tasks\[0\]\.trajectory\.path: .*7 columns, expected 8"),
        ("0,0,1.4,0,1,0,0,0\n0.5,0,1.4,0,1,0,0,0\n", r"tasks\[0\]\.trajectory: .*covers t in \[0.0, 0.5\]"),
    ],
)
def test_bad_pose_path_file_is_named(tmp_path, rows, match):
    """A non-unit quaternion, times out of order, a wrong column count or a short file: ProblemFileError naming the
    key (and the file's row)."""
    with pytest.raises(ProblemFileError, match=match):
        load_problem(_pose_path_file(tmp_path, rows))


def test_pose_path_keys_are_checked(tmp_path):
    """A missing pose file names trajectory.path; keep = "trajectory" on a path without rotations names the key."""
    text = SMALL_2R.replace('kind = "circle"\ncenter = [0.0, 1.4, 0.0]\ndiameter = 0.4',
                            'kind = "pose_csv"\npath = "nowhere.csv"')
    with pytest.raises(ProblemFileError, match=r"tasks\[0\]\.trajectory\.path 'nowhere.csv' does not exist"):
        load_problem(write_small_2r(tmp_path, text))
    text = SMALL_2R.replace("[objective]", '[tasks.orientation]\nkeep = "trajectory"\ntolerance = 0.1\n\n[objective]')
    with pytest.raises(ProblemFileError, match=r"tasks\[0\]\.orientation\.keep = \"trajectory\" needs a trajectory "
                                               r"with rotations \(kind 'pose_csv'\), got kind 'circle'"):
        load_problem(write_small_2r(tmp_path, text))
    rows = "0,0,1.4,0,1,0,0,0\n1,0,1.4,0,0,0,0,1\n"
    (task,) = load_problem(_pose_path_file(tmp_path, rows)).tasks
    assert task.orientation.follow_trajectory and task.trajectory.kind == "pose_csv"
    assert np.allclose(task.trajectory.rotations(np.array([1.0]), 1.0)[0], np.diag([-1.0, -1.0, 1.0]), atol=1e-12)


PANDA = '''
name = "panda"
[robot]
model = "panda"
end_effectors = ["panda_hand_tcp"]
locked_joints = LOCKED
[robot.design_rule]
kind = "model_inertia"
[[tasks]]
name = "hold"
end_effector = "panda_hand_tcp"
duration = 1.0
sample_step = 0.5
[tasks.trajectory]
kind = "line"
start = [0.307, 0.0, 0.487]
end = [0.307, 0.0, 0.487]
[tasks.motion]
n_control = 3
degree = 2
initial_q = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]
'''


def test_locked_joints_remove_the_grippers_prismatic_fingers(tmp_path):
    """robot.locked_joints fixes the Panda's finger joints, leaving its 7 revolute joints as the design's joints."""
    path = tmp_path / "panda.toml"
    path.write_text(PANDA.replace("LOCKED", '["panda_finger_joint1", "panda_finger_joint2"]'))
    design = load_problem(path).build_design()
    assert design.joint_names == tuple(f"panda_joint{k}" for k in range(1, 8))


def test_an_unknown_locked_joint_is_named(tmp_path):
    """A locked joint the model does not have is a ProblemFileError naming robot.locked_joints."""
    path = tmp_path / "panda.toml"
    path.write_text(PANDA.replace("LOCKED", '["panda_finger_joint1", "no_such_joint"]'))
    with pytest.raises(ProblemFileError, match=r"robot\.locked_joints.*no_such_joint"):
        load_problem(path)


def test_barrier_settings_reach_ipopt_and_bad_values_are_named():
    """mu_strategy, mu_init, nlp_scaling_method and bound_push are passed to Ipopt; bad values (and a bad
    constraint_scaling) name the field."""
    options = SolverSettings(mu_strategy="adaptive", bound_push=1e-5).ipopt_options()
    assert (options["mu_strategy"], options["nlp_scaling_method"], options["bound_push"]) == (
        "adaptive", "gradient-based", 1e-5)
    with pytest.raises(SolverError, match="SolverSettings.mu_strategy must be one of"):
        SolverSettings(mu_strategy="probing")
    with pytest.raises(SolverError, match="SolverSettings.nlp_scaling_method must be one of"):
        SolverSettings(nlp_scaling_method="equilibration-based")
    with pytest.raises(SolverError, match="SolverSettings.bound_push must be > 0"):
        SolverSettings(bound_push=0.0)
    assert SolverSettings(mu_init=1e-3).ipopt_options()["mu_init"] == 1e-3
    with pytest.raises(SolverError, match="SolverSettings.mu_init must be > 0"):
        SolverSettings(mu_init=0.0)
    assert SolverSettings(mu_superlinear_decrease_power=1.9).ipopt_options()["mu_superlinear_decrease_power"] == 1.9
    for power in (1.0, 2.0):  # Ipopt's open interval: its own check would stop the process later with no name
        with pytest.raises(SolverError, match="SolverSettings.mu_superlinear_decrease_power must be in"):
            SolverSettings(mu_superlinear_decrease_power=power)
    with pytest.raises(SolverError, match=r"SolverSettings.constraint_scaling must be one of \['none', 'bounds'\]"):
        SolverSettings(constraint_scaling="gradient")


def test_gait_is_built_once():
    """build_gait returns the same Gait for the same feet (the loader's validation is reused)."""
    problem = load_problem(ROOT / "problems" / "laikago_quasistatic_legs.toml")
    design = problem.build_design()
    assert problem.build_gait(design) is problem.build_gait()


def test_singularity_margin(tmp_path):
    """[constraints.singularity] gives kind, margin and the constrained tasks (default: every task)."""
    text = MINIMAL + '\n[constraints.singularity]\nkind = "min_singular_value"\nmargin = 0.2\n'
    margin = load_problem(_write(tmp_path, text)).constraints.singularity
    assert (margin.kind, margin.margin, margin.tasks) == ("min_singular_value", 0.2, ("circle",))
    assert load_problem(_write(tmp_path, MINIMAL)).constraints.singularity is None


@pytest.mark.parametrize(("body", "match"), [
    ('kind = "manipulability"\nmargin = -0.1', r"constraints\.singularity\.margin must be >= 0 .*got -0\.1"),
    ('kind = "condition"\nmargin = 0.1', r"constraints\.singularity\.kind must be one of \['manipulability', "
                                         r"'min_singular_value'\], got 'condition'"),
    ('kind = "manipulability"', r"constraints\.singularity\.margin is required but missing"),
    ('margin = 0.1', r"constraints\.singularity\.kind is required but missing"),
    ('kind = "manipulability"\nmargin = 0.1\ntasks = ["square"]',
     r"constraints\.singularity\.tasks\[0\]: 'square' is not a task .*\['circle'\]"),
    ('kind = "manipulability"\nmargin = 0.1\ntasks = ["circle", "circle"]',
     r"constraints\.singularity\.tasks\[1\]: 'circle' is listed twice"),
    ('kind = "manipulability"\nmargin = 0.1\ntasks = []', r"constraints\.singularity\.tasks must name at least one"),
    ('kind = "manipulability"\nmarginn = 0.1', r"constraints\.singularity\.marginn is not a known key.*did you mean "
                                               r"'margin'"),
])
def test_bad_singularity_margin_is_refused(tmp_path, body, match):
    """A negative margin, an unknown kind or task, a missing key: a ProblemFileError naming the key."""
    _error(tmp_path, MINIMAL + "\n[constraints.singularity]\n" + body + "\n", match)


def test_singularity_margin_names_gait_legs():
    """With a [gait] the constrained chains are legs; a task name of another problem is refused."""
    text = LEGS_FILE.read_text() + '\n[constraints.singularity]\nkind = "min_singular_value"\nmargin = 0.05\n'
    margin = codesign_nlp.problem.load_problem_text(text, LEGS_FILE).constraints.singularity
    assert margin.tasks == ("FR", "FL", "RR", "RL")
    with pytest.raises(ProblemFileError, match=r"constraints\.singularity\.tasks\[0\]: 'circle' is not a task"):
        codesign_nlp.problem.load_problem_text(text + 'tasks = ["circle"]\n', LEGS_FILE)


UR5 = '''
name = "ur5"
[robot]
model = "ur5"
end_effectors = ["tool0"]
REFERENCE
[[tasks]]
name = "hold"
end_effector = "tool0"
duration = 1.0
sample_step = 0.5
[tasks.trajectory]
kind = "line"
start = [0.4, 0.1, 0.4]
end = [0.4, 0.1, 0.4]
[tasks.motion]
n_control = 3
degree = 2
'''
UR5_REFERENCE = {"shoulder_lift_joint": -1.2, "elbow_joint": 1.6}  # rad


def test_reference_q_places_the_design_at_that_configuration(tmp_path):
    """robot.reference_q: the design's frames are the model's at those angles (others 0), table or array alike."""
    path = tmp_path / "ur5.toml"
    table = "\n".join(f"{name} = {angle}" for name, angle in UR5_REFERENCE.items())
    path.write_text(UR5.replace("REFERENCE", f"[robot.reference_q]\n{table}"))
    design = load_problem(path).build_design()
    model = example_robot_data.load("ur5").model
    q = pin.neutral(model)
    for name, angle in UR5_REFERENCE.items():
        q[model.joints[model.getJointId(name)].idx_q] = angle
    data = model.createData()
    pin.framesForwardKinematics(model, data, q)
    np.testing.assert_allclose(design["tool0"].placement, data.oMf[model.getFrameId("tool0")].homogeneous, atol=1e-12)
    for name in design.joint_names:
        np.testing.assert_allclose(design[name].position, data.oMi[model.getJointId(name)].translation, atol=1e-12)
    angles = [UR5_REFERENCE.get(model.names[j], 0.0) for j in range(1, model.njoints)]
    path.write_text(UR5.replace("REFERENCE", f"reference_q = {angles}"))
    np.testing.assert_allclose(load_problem(path).build_design().placements_array(), design.placements_array(),
                               atol=1e-12)


@pytest.mark.parametrize(
    "block, key",
    [
        ("[robot.reference_q]\nknee_joint = 0.5", r"robot\.reference_q\.knee_joint.*not a joint"),
        ("reference_q = [0.0, 0.8]", r"robot\.reference_q must have one angle per joint of the model \(6"),
        ("reference_q = \"standing\"", r"robot\.reference_q must be a table"),
        ("[robot.reference_q]\nelbow_joint = \"a\"", r"robot\.reference_q\.elbow_joint must be a number"),
    ],
)
def test_bad_reference_q_is_named(tmp_path, block, key):
    """An unknown joint, a wrong-length array or a wrong type in robot.reference_q: a ProblemFileError naming it."""
    path = tmp_path / "ur5.toml"
    path.write_text(UR5.replace("REFERENCE", block))
    with pytest.raises(ProblemFileError, match=key):
        load_problem(path)


def test_reference_q_needs_a_model(tmp_path):
    """robot.reference_q with inline frames is a ProblemFileError naming it."""
    text = SMALL_2R.replace("[robot]\n", "[robot]\nreference_q = [0.0, 0.0]\n", 1)
    with pytest.raises(ProblemFileError, match=r"robot\.reference_q is only used with 'model' or 'urdf'"):
        load_problem(write_small_2r(tmp_path, text))


def test_a_negative_force_ramp_duration_is_named(tmp_path):
    """gait.force_ramp_duration < 0 is a ProblemFileError naming the key."""
    text = LEGS_FILE.read_text().replace("centroid_weight = 10.0", "centroid_weight = 10.0\nforce_ramp_duration = -0.1")
    path = tmp_path / "legs.toml"
    path.write_text(text)
    with pytest.raises(ProblemFileError, match=r"gait\.force_ramp_duration must be >= 0"):
        load_problem(path)


def test_trunk_height_feet_takes_the_feet_depth_from_the_design():
    """gait.trunk_height = "feet" is the common depth of the design's feet below the trunk frame."""
    text = re.sub(r"(?m)^trunk_height = .*$", 'trunk_height = "feet"', LEGS_FILE.read_text())
    assert 'trunk_height = "feet"' in text
    problem = codesign_nlp.problem.load_problem_text(text, LEGS_FILE)
    assert problem.gait.parameters.trunk_height == pytest.approx(0.436, abs=1e-15)
    uneven = text.replace("[0.013, -0.118, -0.436]", "[0.013, -0.118, -0.43]").replace(
        "[0.013, 0.118, -0.436]", "[0.013, 0.118, -0.43]")  # the front feet (left and right, mirrored) higher
    with pytest.raises(ProblemFileError, match=r"gait\.trunk_height = \"feet\" needs every foot at one depth"):
        codesign_nlp.problem.load_problem_text(uneven, LEGS_FILE)
