"""Tests of the solve figures (codesign_nlp.app.figures): posed designs and the PNGs of a solve."""

from pathlib import Path

import matplotlib.image
import numpy as np
import pinocchio as pin
import pytest

from codesign_nlp.app.cli import main
from codesign_nlp.app.figures import SOLVE_FIGURES, plot_arm_poses, plot_leg_poses, posed_frames
from codesign_nlp.problem.load import load_problem
from codesign_nlp.results.store import load_result
from small_problems import write_reduced_legs, write_small_2r

PROBLEMS = Path(__file__).resolve().parents[1] / "problems"


@pytest.mark.parametrize("problem_file", ["spatial_3r_helix.toml", "laikago_quasistatic_legs.toml"])
def test_posed_frames_match_pinocchio_forward_kinematics(problem_file):
    """Every joint and end-effector placement posed at random angles equals Pinocchio's forward kinematics."""
    design = load_problem(PROBLEMS / problem_file).build_design()
    model = design.to_model()
    data = model.createData()
    q = np.random.default_rng(3).uniform(-np.pi, np.pi, model.nq)
    pin.framesForwardKinematics(model, data, q)
    topology = {f.name: (f.parent, f.kind) for f in design.frames}
    posed = posed_frames(design.placements_array(), design.names, topology, dict(zip(design.joint_names, q)))
    for k, name in enumerate(design.names):
        if name == design.base_name:
            continue
        expected = data.oMf[model.getFrameId(name)].homogeneous
        np.testing.assert_allclose(posed[k], expected, atol=1e-12, err_msg=name)


def test_posed_frames_keep_unlisted_joints_at_zero():
    """Without angles the posed placements are the zero-configuration ones."""
    design = load_problem(PROBLEMS / "spatial_3r_helix.toml").build_design()
    topology = {f.name: (f.parent, f.kind) for f in design.frames}
    np.testing.assert_allclose(posed_frames(design.placements_array(), design.names, topology, {}),
                               design.placements_array(), atol=1e-14)


def test_solve_writes_the_three_figures_with_the_arm_posed(tmp_path):
    """A solve with plots writes torques, design and convergence PNGs; the design panel has one subplot per task."""
    out = tmp_path / "out"
    assert main(["solve", str(write_small_2r(tmp_path)), "--out", str(out), "-q"]) == 0
    for name in SOLVE_FIGURES:
        image = matplotlib.image.imread(out / name)
        assert image.shape[0] > 100 and image.std() > 0.01, name
    loaded = load_result(out)
    topology = {f.name: (f.parent, f.kind) for f in loaded.problem.build_design().frames}
    one = plot_arm_poses(loaded.arrays, topology, tmp_path / "one.png", n_poses=1)
    four = plot_arm_poses(loaded.arrays, topology, tmp_path / "four.png", n_poses=4)
    assert matplotlib.image.imread(one).mean() > matplotlib.image.imread(four).mean()  # more poses, more ink


def test_arm_poses_refuse_arrays_without_joint_angles(tmp_path):
    """Arrays without <task>/q cannot be posed: a ValueError says so."""
    arrays = {"frame_names": np.array(["base"]), "frames": np.eye(4)[None], "frames_initial": np.eye(4)[None]}
    with pytest.raises(ValueError, match="no joint angle arrays"):
        plot_arm_poses(arrays, {"base": (None, "base")}, tmp_path / "x.png")


def test_legged_solve_draws_the_legs_posed_along_the_gait(tmp_path):
    """A legged solve's design.png is the side view of the legs posed along the gait; more poses, more ink."""
    out = tmp_path / "out"
    main(["solve", str(write_reduced_legs(tmp_path)), "--out", str(out), "-q", "--max-iterations", "2"])
    image = matplotlib.image.imread(out / "design.png")
    assert image.shape[1] > 1.8 * image.shape[0] and image.std() > 0.01  # two side-view panels
    loaded = load_result(out)
    topology = {f.name: (f.parent, f.kind) for f in loaded.problem.build_design().frames}
    one = plot_leg_poses(loaded.arrays, topology, tmp_path / "one.png", n_poses=1)
    five = plot_leg_poses(loaded.arrays, topology, tmp_path / "five.png", n_poses=5)
    assert matplotlib.image.imread(one).mean() > matplotlib.image.imread(five).mean()
    arrays = {k: v for k, v in loaded.arrays.items() if not k.endswith("/q")}
    with pytest.raises(ValueError, match="no joint angle arrays"):
        plot_leg_poses(arrays, topology, tmp_path / "x.png")
