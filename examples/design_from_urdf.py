"""Build a design from a URDF, add a tool frame, design variables and a task in code, and solve.

The double pendulum of example-robot-data swings about x in the y-z plane.
Its frames are read from the URDF; a tool tip 0.1 m beyond the second joint
is added; the heights z of the second joint and of the tip are free within
+-3 cm (a translation along z keeps every frame in the plane of motion,
x = const); the tip traces a circle of 6 cm in 2 s. No problem file is
involved.
"""

from pathlib import Path

import example_robot_data
import numpy as np

from codesign_nlp import SOLVERS, Problem, SolverSettings, transcribe
from codesign_nlp.problem.spec import (
    CircleTrajectory,
    DesignRuleSpec,
    FrameSpec,
    MotionSpec,
    RobotSpec,
    TaskSpec,
    TrackingSpec,
    TranslationVariableSpec,
)

URDF = Path(example_robot_data.load("double_pendulum").urdf)


def urdf_frames() -> list[FrameSpec]:
    """The URDF's base and joint frames (zero configuration, base frame) as frame specs."""
    robot = RobotSpec(source="urdf", frames=(), model=None, urdf=URDF, end_effectors=("link2",),
                      floating_base=False, design_rule=DesignRuleSpec("model_inertia"), trunk=None)
    design = robot.build_design()
    return [FrameSpec(f.name, f.kind, f.parent, tuple(f.position), tuple(map(tuple, f.placement[:3, :3])))
            for f in design.frames if f.kind != "end_effector"]


def build_problem() -> Problem:
    frames = urdf_frames()
    joint2 = next(f for f in frames if f.name == "joint2")
    tip = FrameSpec("tip", "end_effector", "joint2", tuple(np.add(joint2.position, (0.0, 0.0, 0.1))))
    robot = RobotSpec(source="frames", frames=(*frames, tip), model=None, urdf=None, end_effectors=(),
                      floating_base=False, trunk=None,
                      design_rule=DesignRuleSpec("point_mass_rod", linear_density=0.5,
                                                 point_masses={"joint1": 0.2, "joint2": 0.2, "tip": 0.05}))
    z = {f.name: f.position[2] for f in robot.frames}  # initial heights [m]
    variables = (
        TranslationVariableSpec(frame="joint2", axis="z", lower=z["joint2"] - 0.03, upper=z["joint2"] + 0.03,
                                move_descendants=True),
        TranslationVariableSpec(frame="tip", axis="z", lower=z["tip"] - 0.03, upper=z["tip"] + 0.03),
    )
    joint1 = np.array(next(f for f in frames if f.name == "joint1").position)
    centre = (tip.position[0], joint1[1] + 0.10, joint1[2] + 0.10)  # in the tip's plane of motion x = const
    circle = TaskSpec(
        name="circle", end_effector="tip", duration=2.0, sample_step=0.05,
        trajectory=CircleTrajectory(center=centre, diameter=0.06, normal=(1.0, 0.0, 0.0)),
        motion=MotionSpec(n_control=12, initial_q=(0.5, -1.0)),
        tracking=TrackingSpec(axes=("y", "z"), tolerance=1e-4),
    )
    return Problem(name="double_pendulum_circle", description="built in code", path=URDF, sha256="",
                   gravity=(0.0, 0.0, -9.81), robot=robot, design_variables=variables, tasks=(circle,))


def main() -> dict:
    problem = build_problem()
    nlp = transcribe(problem)
    solver = SOLVERS.create("ipopt", SolverSettings(print_level=0, max_iterations=200, tolerance=1e-6), nlp)
    result = solver.solve(nlp)
    lengths = nlp.design(result.x).link_lengths()
    print(result.status, f"effort {result.effort_initial:.4g} -> {result.effort_final:.4g} N^2 m^2 s")
    print({name: round(value, 4) for name, value in lengths.items()}, "m")
    return {"result": result, "lengths": lengths, "tracking_rms_m": nlp.tracking_rms(result.x)}


if __name__ == "__main__":
    main()
