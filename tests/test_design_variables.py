"""Tests of codesign_nlp.model.design_variables (eta = B (xi - xi0), mirror ties)."""

import example_robot_data as erd
import numpy as np
import pytest

from codesign_nlp.model.design import design_from_pinocchio_model
from codesign_nlp.model.design_variables import DesignParametrization, FramePerturbation, FrameTranslation, LinkLength
from codesign_nlp.exceptions import DesignError, InputShapeError
from codesign_nlp.model.spatial import log6
from finite_differences import central_difference

LAIKAGO_FEET = ("FL_foot", "FR_foot", "RL_foot", "RR_foot")
MIRROR = np.diag([1.0, -1.0, 1.0, 1.0])
PAIRS = [(f"{end}L_{part}", f"{end}R_{part}") for end in "FR" for part in ("hip_joint", "thigh_joint", "calf_joint", "foot")]


@pytest.fixture(scope="module")
def laikago():
    """The Laikago URDF design: left-right symmetric positions."""
    return design_from_pinocchio_model(erd.load("laikago").model, LAIKAGO_FEET)[0]


def _symmetric_variables():
    return [
        LinkLength("FL_thigh_joint", "FL_calf_joint", 0.1, 0.5, mirror=("FR_thigh_joint", "FR_calf_joint"), name="thigh"),
        LinkLength("FL_calf_joint", "FL_foot", 0.1, 0.5, mirror=("FR_calf_joint", "FR_foot"), name="shank"),
        FrameTranslation("FL_hip_joint", "x", 0.0, 0.4, mirror="FR_hip_joint", move_descendants=True),
        FrameTranslation("RL_foot", "y", 0.0, 0.3, mirror="RR_foot"),
        FramePerturbation("RL_thigh_joint", -0.2, 0.2, mirror="RR_thigh_joint"),
        FramePerturbation("RL_calf_joint", -0.2, 0.2, mirror="RR_calf_joint"),
    ]


def _random_xi(parametrization, rng):
    return rng.uniform(parametrization.lower, parametrization.upper)


def test_names_initial_values_and_bounds(laikago):
    """Variables expand to named scalars with their current values and bounds."""
    p = DesignParametrization(laikago, _symmetric_variables())
    assert p.names[:4] == ("thigh", "shank", "position_x:FL_hip_joint", "position_y:RL_foot")
    assert p.names[4] == "eta:RL_thigh_joint[vx]" and p.n_variables == 16
    np.testing.assert_allclose(p.initial[:4], [0.25, 0.25, laikago["FL_hip_joint"].position[0], 0.1245], atol=1e-4)
    np.testing.assert_array_equal(p.initial[4:], 0.0)
    assert p.B.shape == (6 * len(laikago.names), 16)
    assert p.design(p.initial).names == laikago.names


def test_mirror_ties_keep_a_symmetric_design_symmetric(laikago):
    """With every variable mirror-tied, right frames stay the reflections of the left ones."""
    p = DesignParametrization(laikago, _symmetric_variables())
    rng = np.random.default_rng(0)
    for _ in range(3):
        design = p.design(_random_xi(p, rng))
        for left, right in PAIRS:
            # T_R = M T_L X with the same X as on the initial design.
            x0 = np.linalg.solve(MIRROR @ laikago.placement(left), laikago.placement(right))
            x = np.linalg.solve(MIRROR @ design.placement(left), design.placement(right))
            np.testing.assert_allclose(x, x0, atol=1e-12)


def test_link_length_variables_set_exactly_that_length(laikago):
    """xi of a link-length variable is the link's length; the other links keep theirs."""
    p = DesignParametrization(laikago, _symmetric_variables()[:2])
    design = p.design(np.array([0.31, 0.2]))
    lengths, before = design.link_lengths(), laikago.link_lengths()
    for side in "LR":
        assert lengths[f"F{side}_thigh_joint->F{side}_calf_joint"] == pytest.approx(0.31, abs=1e-12)
        assert lengths[f"F{side}_calf_joint->F{side}_foot"] == pytest.approx(0.2, abs=1e-12)
    for key in before:
        if not key.startswith(("FL_thigh", "FR_thigh", "FL_calf", "FR_calf")):
            assert lengths[key] == pytest.approx(before[key], abs=1e-12)


def test_frame_translation_sets_the_coordinate(laikago):
    """A translation variable is exactly the frame's coordinate; descendants move with it."""
    p = DesignParametrization(laikago, [FrameTranslation("FL_hip_joint", "x", 0.0, 0.4, move_descendants=True)])
    design = p.design(np.array([0.3]))
    assert design["FL_hip_joint"].position[0] == pytest.approx(0.3, abs=1e-14)
    shift = 0.3 - laikago["FL_hip_joint"].position[0]
    np.testing.assert_allclose(design["FL_foot"].position - laikago["FL_foot"].position, [shift, 0, 0], atol=1e-14)
    np.testing.assert_array_equal(design.placement("FR_hip_joint"), laikago.placement("FR_hip_joint"))


def test_eta_jacobian_matches_finite_differences(laikago):
    """eta_jacobian = (dT/dxi) T^-1 per frame, checked by log(T(xi + h e) T(xi)^-1) / h."""
    p = DesignParametrization(laikago, _symmetric_variables())
    xi = _random_xi(p, np.random.default_rng(1))
    reference = p.design(xi)

    def relative_logs(x):
        design = p.design(x)
        return np.concatenate(
            [log6(design.placement(n) @ np.linalg.inv(reference.placement(n))) for n in laikago.names]
        )

    fd = central_difference(relative_logs, xi, 1e-6)
    np.testing.assert_allclose(p.eta_jacobian(xi), fd, atol=1e-8)
    np.testing.assert_allclose(p.eta_jacobian(p.initial), p.B, atol=1e-15)


def test_wrong_xi_shape_raises(laikago):
    """xi of the wrong length raises InputShapeError."""
    p = DesignParametrization(laikago, _symmetric_variables()[:2])
    with pytest.raises(InputShapeError, match=r"xi must have shape \(2,\)"):
        p.design(np.zeros(3))


@pytest.mark.parametrize(
    "variable, message",
    [
        (FrameTranslation("FL_knee", "x", -1, 1), "'position_x:FL_knee': frame 'FL_knee' does not exist"),
        (FrameTranslation("FL_foot", "q", -1, 1), "axis must be one of"),
        (FrameTranslation("FL_foot", "z", 0.0, -1.0), r"'position_z:FL_foot': lower bound 0.0 > upper bound -1.0"),
        (FrameTranslation("FL_foot", "z", 0.0, 1.0), "'position_z:FL_foot': initial value -0.5 is outside"),
        (LinkLength("FL_thigh_joint", "FL_calf_joint", 0.3, 0.2), "'length:FL_thigh_joint->FL_calf_joint': lower bound"),
        (LinkLength("FL_hip_joint", "FL_calf_joint", 0.1, 0.5), "'FL_calf_joint' hangs on 'FL_thigh_joint'"),
        (LinkLength("FL_thigh_joint", "FL_calf_joint", 0.0, 0.5), "lower bound of a length must be > 0"),
        (FramePerturbation("FL_foot", 0.1, 0.2), r"'eta:FL_foot\[vx\]': initial value 0 is outside"),
        (FramePerturbation("FL_foot", -0.1, 0.1, mirror="FR_knee"), "mirror frame 'FR_knee' does not exist"),
        (FramePerturbation("FL_foot", -0.1, 0.1, mirror="RR_foot"), "'RR_foot' is not the mirror image of 'FL_foot'"),
        (FramePerturbation("FL_foot", -0.1, 0.1, mirror="FR_calf_joint"), "'FR_calf_joint' is of kind 'joint', 'FL_foot' of kind 'end_effector'"),
        (FrameTranslation("FL_foot", "y", 0, 1, mirror="FL_foot"), "cannot be its own mirror"),
        (
            LinkLength("FL_thigh_joint", "FL_calf_joint", 0.1, 0.5, mirror=("RR_thigh_joint", "RR_calf_joint")),
            "'RR_thigh_joint' is not the mirror image of 'FL_thigh_joint'",
        ),
    ],
)
def test_invalid_variables_raise(laikago, variable, message):
    """Bad frames, axes, bounds and mirror frames raise DesignError naming the variable or frame."""
    with pytest.raises(DesignError, match=message):
        DesignParametrization(laikago, [variable])


def test_duplicate_names_raise(laikago):
    """Two variables with the same name raise DesignError."""
    variables = [FrameTranslation("FL_foot", "x", -1, 1), FrameTranslation("FR_foot", "x", -1, 1, name="position_x:FL_foot")]
    with pytest.raises(DesignError, match="'position_x:FL_foot' is defined twice"):
        DesignParametrization(laikago, variables)
