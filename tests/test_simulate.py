"""The MuJoCo step loop shared by arms and legged robots (codesign_nlp.verify.simulate)."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from codesign_nlp.verify.controllers import Actuation, ComputedTorqueController, Controller
from codesign_nlp.verify.mujoco_model import build_mujoco_model
from codesign_nlp.verify.simulate import DIVERGED, Probe, Reference, StepGrid, run_simulation
from result_folders import GRAVITY, RULE, planar_2r


class StopAt(Probe):
    """Stops the simulation at a given step; counts what it saw."""

    def __init__(self, step):
        self.step, self.seen = step, []

    def observe(self, step, model, data, state):
        self.seen.append(step)
        return "enough" if step == self.step else None


class NanTorque(ComputedTorqueController):
    """Torques that are not numbers: MuJoCo resets the state."""

    def torque(self, model, data, actuation, state, target):
        return np.full(actuation.n_joints, np.nan)


def _hanging_arm(n_steps=20):
    design = planar_2r()
    model = build_mujoco_model(design, RULE.joint_inertias(design), gravity=GRAVITY)
    grid = StepGrid.spanning(0.0, 1e-3 * n_steps, 1e-3)
    model.opt.timestep = grid.timestep
    actuation = Actuation.of_joints(model, design.joint_names)
    zeros = np.zeros((n_steps + 1, 2))
    return model, grid, actuation, Reference(zeros, zeros, np.zeros((n_steps, 2)))


def test_step_grid_ends_exactly_at_the_end():
    """Whole steps keep the timestep; otherwise the step shrinks so that the last boundary is t1."""
    grid = StepGrid.spanning(0.0, 2.0, 1e-3)
    assert grid.n_steps == 2000 and grid.timestep == pytest.approx(1e-3) and grid.times[-1] == 2.0
    odd = StepGrid.spanning(0.5, 1.0, 0.3)
    assert odd.n_steps == 2 and odd.timestep == pytest.approx(0.25) and odd.times[-1] == 1.0
    np.testing.assert_allclose(odd.midpoints, [0.625, 0.875])


def test_controller_is_an_abstract_interface():
    """A controller must give its feed-forward, its law and its JSON form."""
    with pytest.raises(TypeError):
        Controller()


def test_hold_at_rest_records_every_step():
    """Feed-forward gravity torques of the rest pose hold the arm there for the whole grid."""
    model, grid, actuation, reference = _hanging_arm()
    data = mujoco.MjData(model)
    mujoco.mj_inverse(model, data)
    hold = Reference(reference.q, reference.dq, np.tile(data.qfrc_inverse, (grid.n_steps, 1)))
    probe = StopAt(-1)
    log = run_simulation(model, mujoco.MjData(model), grid, actuation, ComputedTorqueController(), hold, (probe,))
    assert log.stop_reason is None and log.stopped_at is None and not log.diverged
    assert log.last_step == grid.n_steps and probe.seen == list(range(grid.n_steps + 1))
    np.testing.assert_allclose(log.q, 0.0, atol=1e-12)
    np.testing.assert_allclose(log.tau, np.tile(data.qfrc_inverse, (grid.n_steps, 1)), atol=1e-9)


def test_probe_stops_the_simulation():
    """A probe's reason stops the loop at that state; later rows stay NaN."""
    model, grid, actuation, reference = _hanging_arm()
    log = run_simulation(model, mujoco.MjData(model), grid, actuation, ComputedTorqueController(), reference,
                         (StopAt(5),))
    assert log.stop_reason == "enough" and log.stopped_at == pytest.approx(5e-3) and log.last_step == 5
    assert np.all(np.isfinite(log.q[:6])) and np.all(np.isnan(log.q[6:]))
    assert np.all(np.isfinite(log.tau[:5])) and np.all(np.isnan(log.tau[5:]))


def test_non_finite_torques_diverge():
    """NaN torques make MuJoCo reset the state: the loop reports a divergence after the first step."""
    model, grid, actuation, reference = _hanging_arm()
    log = run_simulation(model, mujoco.MjData(model), grid, actuation, NanTorque(), reference)
    assert log.diverged and log.stop_reason == DIVERGED and log.last_step == 0
    assert log.stopped_at == pytest.approx(1e-3)
