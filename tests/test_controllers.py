"""Feed-forward + feedback controllers (codesign_nlp.verify.controllers)."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from codesign_nlp.exceptions import InputShapeError
from codesign_nlp.results.store import load_result
from codesign_nlp.verify.controllers import (
    Actuation,
    ComputedTorqueController,
    LeggedController,
    Measurement,
    Target,
)
from codesign_nlp.verify.legged_simulation import DEFAULT_LEGGED_SETTINGS, legged_mujoco_model
from codesign_nlp.verify.mujoco_model import build_mujoco_model
from codesign_nlp.verify.plan import PlanPoints
from result_folders import GRAVITY, RULE, inverse_dynamics, pinocchio_model, planar_2r, write_short_legged_result


@pytest.fixture(scope="module")
def legged_model(tmp_path_factory):
    """The floating-base MuJoCo model of the short gait's design, and its legs."""
    loaded = load_result(write_short_legged_result(tmp_path_factory.mktemp("legged_short")))
    design = loaded.designs["initial"]
    model = legged_mujoco_model(
        design, loaded.rule.joint_inertias(design), loaded.rule.base_body_inertia(design),
        loaded.problem.gravity, DEFAULT_LEGGED_SETTINGS,
    )
    legs = [(foot, design.chain(foot)) for foot in loaded.problem.gait.feet.values()]
    return model, legs


def test_computed_torque_rejects_bad_gains_and_sources():
    """Negative gains and an unknown feed-forward source are refused."""
    with pytest.raises(InputShapeError, match="kp"):
        ComputedTorqueController(kp=-1.0)
    with pytest.raises(InputShapeError, match="feedforward"):
        ComputedTorqueController(feedforward="torque")


def test_legged_controller_rejects_bad_gains():
    """Negative or vector kf, and per-joint gains of the wrong length, are refused."""
    with pytest.raises(InputShapeError, match="kp"):
        LeggedController(kp=-1.0)
    with pytest.raises(InputShapeError, match="kf"):
        LeggedController(kf=[0.1, 0.2])
    with pytest.raises(InputShapeError, match="kd has 2 entries"):
        LeggedController(kd=[1.0, 2.0]).gains(12)


def test_computed_torque_law_and_model_feedforward():
    """The law is tau_ff + M(q)(kp e + kd de); the "model" feed-forward is Pinocchio's rnea of the plan."""
    design = planar_2r()
    model = build_mujoco_model(design, RULE.joint_inertias(design), gravity=GRAVITY)
    actuation = Actuation.of_joints(model, design.joint_names)
    rng = np.random.default_rng(2)
    q, dq, ddq = rng.standard_normal((3, 4, 2))
    points = PlanPoints(q, dq, ddq, np.zeros_like(q))
    controller = ComputedTorqueController(kp=[50.0, 80.0], kd=5.0)
    np.testing.assert_allclose(
        controller.feedforward_torques(model, actuation, points), inverse_dynamics(pinocchio_model(design), q, dq, ddq),
        atol=1e-10,
    )
    planned = ComputedTorqueController(feedforward="plan").feedforward_torques(model, actuation, points)
    np.testing.assert_array_equal(planned, 0.0)
    data = mujoco.MjData(model)
    data.qpos[:], data.qvel[:] = q[0], dq[0]
    mujoco.mj_forward(model, data)
    state = actuation.measure(model, data)
    target = Target(q[1], dq[1], ddq[1])
    mass_matrix = np.zeros((2, 2))
    mujoco.mj_fullM(model, data, mass_matrix)
    expected = ddq[1] + mass_matrix @ (np.array([50.0, 80.0]) * (q[1] - q[0]) + 5.0 * (dq[1] - dq[0]))
    np.testing.assert_allclose(controller.torque(model, data, actuation, state, target), expected, atol=1e-12)
    assert controller.implicit_damping(2) is None
    assert controller.as_dict()["kp_per_s2"] == [50.0, 80.0]


def test_legged_actuation_and_force_feedback(legged_model):
    """Legs' joints in leg order with their feet; force feedback adds -J^T kf (f_plan - f_meas)."""
    model, legs = legged_model
    actuation = Actuation.of_legs(model, legs)
    assert actuation.joint_names == tuple(j for _, joints in legs for j in joints)
    assert [foot.name for foot in actuation.feet] == [foot for foot, _ in legs]
    assert actuation.feet[1].columns == slice(3, 6)
    data = mujoco.MjData(model)
    data.qpos[2] = 1.0  # trunk up in the air: no contact
    mujoco.mj_forward(model, data)
    assert actuation.foot_forces(model, data).shape == (4, 3)
    state = actuation.measure(model, data)
    np.testing.assert_array_equal(state.foot_forces, 0.0)
    n = actuation.n_joints
    forces = np.zeros((4, 3))
    forces[0] = [0.0, 0.0, 10.0]
    target = Target(state.q, state.dq, np.zeros(n), forces)
    tau = LeggedController(kf=0.5).torque(model, data, actuation, state, target)
    jacobian = np.zeros((3, model.nv))
    mujoco.mj_jacSite(model, data, jacobian, None, actuation.feet[0].site)
    np.testing.assert_allclose(tau[:3], -jacobian[:, actuation.dofs[:3]].T @ (0.5 * forces[0]), atol=1e-12)
    np.testing.assert_array_equal(tau[3:], 0.0)
    np.testing.assert_array_equal(LeggedController(kd=2.0).implicit_damping(n), np.full(n, 2.0))
    moved = Measurement(state.q + 0.1, state.dq, state.foot_forces)
    no_force = Target(state.q, state.dq, np.zeros(n), np.zeros((4, 3)))
    np.testing.assert_allclose(LeggedController(kp=300.0).torque(model, data, actuation, moved, no_force), -30.0)
