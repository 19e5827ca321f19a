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

[solver]
print_level = 0
max_iterations = 200
'''


def write_small_2r(folder: Path, text: str = SMALL_2R) -> Path:
    """Write the small 2-R problem (or a variant of its text) into folder."""
    path = Path(folder) / "small_2r.toml"
    path.write_text(text)
    return path
