"""Recorders and fall checks of the simulation loop (codesign_nlp.verify.probes)."""

from __future__ import annotations

import mujoco
import numpy as np
import pinocchio as pin

from codesign_nlp.verify.controllers import Measurement
from codesign_nlp.verify.mujoco_model import build_mujoco_model
from codesign_nlp.verify.probes import SiteProbe, TrunkHeightProbe, TrunkPoseProbe, trunk_fell, trunk_state_fell, trunk_tilt
from codesign_nlp.verify.thresholds import LeggedThresholds
from result_folders import GRAVITY, RULE, planar_2r

NO_STATE = Measurement(np.zeros(2), np.zeros(2), np.zeros((0, 3)))


def _floating_arm():
    design = planar_2r()
    model = build_mujoco_model(design, RULE.joint_inertias(design), floating_base=True,
                               base_inertia=pin.Inertia.FromSphere(1.0, 0.1), gravity=GRAVITY)
    return design, model, mujoco.MjData(model)


def test_fall_criteria():
    """The trunk falls below a fraction of its planned height or beyond the tilt; reasons say which."""
    thresholds = LeggedThresholds()
    assert trunk_state_fell(0.436, 0.436, 0.1, -0.2, thresholds) is None
    assert "height" in trunk_state_fell(0.2, 0.436, 0.0, 0.0, thresholds)
    assert "roll" in trunk_state_fell(0.436, 0.436, 0.6, 0.0, thresholds)
    assert "pitch" in trunk_state_fell(0.436, 0.436, 0.0, -0.6, thresholds)


def test_trunk_height_of_fixed_and_floating_bases():
    """A fixed base never falls; a free trunk below the threshold does, and the probe stops there."""
    design = planar_2r()
    fixed = build_mujoco_model(design, RULE.joint_inertias(design))
    fixed_data = mujoco.MjData(fixed)
    mujoco.mj_forward(fixed, fixed_data)
    assert not trunk_fell(fixed, fixed_data, 10.0)
    _, model, data = _floating_arm()
    mujoco.mj_forward(model, data)  # trunk at the origin
    assert not trunk_fell(model, data, None) and not trunk_fell(model, data, -0.1)
    assert trunk_fell(model, data, 0.1)
    assert "trunk below 0.1 m" in TrunkHeightProbe(0.1).observe(0, model, data, NO_STATE)
    assert TrunkHeightProbe(None).observe(0, model, data, NO_STATE) is None


def test_trunk_pose_probe_records_and_detects_tilt():
    """The trunk pose probe records the position and the tilt off the plan; a large roll is a fall."""
    design, model, data = _floating_arm()
    angle = 0.7
    data.qpos[3:7] = [np.cos(angle / 2), np.sin(angle / 2), 0.0, 0.0]  # roll about x
    data.qpos[2] = 0.5
    mujoco.mj_forward(model, data)
    probe = TrunkPoseProbe(model.jnt_bodyid[0], np.array([0.0, 0.1]), np.array([0.5, 0.5]), np.array([0.0]),
                           np.eye(3)[None], LeggedThresholds())
    reason = probe.observe(0, model, data, NO_STATE)
    assert "roll" in reason
    np.testing.assert_allclose(probe.positions[0], [0.0, 0.0, 0.5])
    assert probe.tilt[0] == np.float64(trunk_tilt(np.eye(3), data.xmat[model.jnt_bodyid[0]].reshape(3, 3))[0])
    assert np.isnan(probe.tilt[1])


def test_site_probe_records_the_end_effector():
    """The site probe stores the site's world position at the step."""
    design = planar_2r()
    model = build_mujoco_model(design, RULE.joint_inertias(design))
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    probe = SiteProbe([model.site("ee").id], 3)
    assert probe.observe(1, model, data, NO_STATE) is None
    np.testing.assert_allclose(probe.positions[1, 0], [0.0, 3.0, 0.0], atol=1e-12)
    assert np.all(np.isnan(probe.positions[[0, 2, 3]]))
