"""Small problem files shared by the NLP, solver and CLI tests."""

from __future__ import annotations

from pathlib import Path

SMALL_2R = '''
name = "small_2r"
gravity = [0.0, -9.81, 0.0]

[robot]
[[robot.frames]]
name = "base"
kind = "base"
position = [0.0, 0.0, 0.0]
[[robot.frames]]
name = "joint1"
kind = "joint"
parent = "base"
position = [0.0, 0.0, 0.0]
[[robot.frames]]
name = "joint2"
kind = "joint"
parent = "joint1"
position = [0.0, 1.0, 0.0]
[[robot.frames]]
name = "ee"
kind = "end_effector"
parent = "joint2"
position = [0.0, 2.0, 0.0]
[robot.design_rule]
kind = "point_mass_rod"
linear_density = 0.1
point_masses = { joint2 = 1.0, ee = 0.2 }

[[design_variables]]
kind = "translation"
frame = "joint2"
axis = "y"
lower = 0.5
upper = 1.5
[[design_variables]]
kind = "translation"
frame = "ee"
axis = "y"
lower = 1.5
upper = 3.0

[[tasks]]
name = "circle"
end_effector = "ee"
duration = 1.0
sample_step = 0.1
[tasks.trajectory]
kind = "circle"
center = [0.0, 1.4, 0.0]
diameter = 0.4
[tasks.motion]
degree = 3
n_control = 8
initial_q = [0.6, -1.2]
[tasks.tracking]
axes = ["x", "y"]
tolerance = 1e-3

[objective]
quadrature = "samples"
regularization = 0.0

[solver]
print_level = 0
max_iterations = 200
'''


def write_small_2r(folder: Path, text: str = SMALL_2R) -> Path:
    """Write the small 2-R problem (or a variant of its text) into folder."""
    path = Path(folder) / "small_2r.toml"
    path.write_text(text)
    return path


LEGS_FILE = Path(__file__).resolve().parents[1] / "problems" / "laikago_quasistatic_legs.toml"
REDUCED_LEGS_EDITS = [
    ("duration = 8.0", "duration = 2.0"),
    ("n_cycles = 2", "n_cycles = 1"),
    ("n_control = 121", "n_control = 31"),
    ("tolerance = 1e-4", "tolerance = 1e-3"),
    ("print_level = 5", "print_level = 0"),
]


def write_reduced_legs(folder: Path) -> Path:
    """Write the Laikago legs problem reduced to a 2 s, one-cycle gait with
    31 control points and a 1e-3 m tracking band into folder."""
    text = LEGS_FILE.read_text()
    for old, new in REDUCED_LEGS_EDITS:
        assert text.count(old) == 1, old
        text = text.replace(old, new)
    path = Path(folder) / "reduced_legs.toml"
    path.write_text(text)
    return path

def write_reduced_actuated_legs(folder: Path, objective: str, actuator_file: Path, name: str) -> Path:
    """Write the reduced legs problem (:func:`write_reduced_legs`) with the ``objective`` lines (replacing
    ``kind = "effort"``) and the ``[[actuators]]`` tables of a shipped ``actuator_file`` into folder."""
    text = write_reduced_legs(folder).read_text()
    shipped = Path(actuator_file).read_text()
    text = text.replace('kind = "effort"  # 1/2 int sum_legs tau^T tau dt (eq. 4.2.1), eq. 3.3.22', objective)
    text += "\n" + shipped[shipped.index("[[actuators]]") : shipped.index("[solver]")]
    path = Path(folder) / f"{name}.toml"
    path.write_text(text)
    return path


FREE_FILE = LEGS_FILE.with_name("laikago_quasistatic_free.toml")


def write_reduced_free(folder: Path) -> Path:
    """Write the Laikago free-frame problem (frame twists with rotations, mirrored) reduced like
    :func:`write_reduced_legs` into folder."""
    text = FREE_FILE.read_text()
    for old, new in REDUCED_LEGS_EDITS:
        assert text.count(old) == 1, old
        text = text.replace(old, new)
    path = Path(folder) / "reduced_free.toml"
    path.write_text(text)
    return path


SMALL_2R_DURATION_2_5 = SMALL_2R.replace("duration = 1.0", "duration = 2.5").replace(
    "sample_step = 0.1", "sample_step = 0.125"
)  # the same arm and circle over 2.5 s (21 samples): the motion's derivatives carry 1/T^d


ROLL_3R = SMALL_2R.replace('''[[robot.frames]]
name = "ee"
kind = "end_effector"
parent = "joint2"
position = [0.0, 2.0, 0.0]''', '''[[robot.frames]]
name = "roll"
kind = "joint"
parent = "joint2"
position = [0.0, 1.8, 0.0]
z_axis = [0.0, 1.0, 0.0]
[[robot.frames]]
name = "ee"
kind = "end_effector"
parent = "roll"
position = [0.0, 2.0, 0.0]''').replace("initial_q = [0.6, -1.2]", "initial_q = [0.6, -1.2, 0.0]").replace(
    "point_masses = { joint2 = 1.0, ee = 0.2 }", "point_masses = { joint2 = 1.0, roll = 0.1, ee = 0.2 }")
"""The small 2-R arm with a roll joint whose axis passes through the tool: it cannot move the tracked point."""


SHOULDER_GEAR_2R = '''
[[actuators]]
name = "shoulder"
joints = ["joint1"]
motor = "maxon_ec45_flat_70w_24v"
gear_ratio = 20.0
lower = 5.0
upper = 80.0
'''
"""A catalogue motor behind a variable gear on the small 2-R's shoulder (``[[actuators]]`` text)."""

ACTUATORS_2R = SHOULDER_GEAR_2R + '''
[[actuators]]
name = "elbow"
joints = ["joint2"]
motor = "maxon_ec90_flat_90w_24v"
gear_ratio = 15.0
lower = 5.0
upper = 80.0
'''
"""Motors and variable gears on both joints of the small 2-R."""
