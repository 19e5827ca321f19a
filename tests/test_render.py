"""PNG snapshots of simulated arms (codesign_nlp.verify.render)."""

from __future__ import annotations

import dataclasses

import numpy as np

from codesign_nlp.verify.arm_simulation import simulate_plan
from codesign_nlp.verify.render import render_all, render_frames
from result_folders import GRAVITY, RULE, inverse_dynamics, pinocchio_model, planar_2r, sinusoid_plan


def test_nothing_to_render(tmp_path):
    """No simulations render to no files; a simulation without a finite state renders no frame."""
    assert render_all(tmp_path / "frames", {}) == {"files": [], "skipped": None}
    design = planar_2r()
    times, q, dq, ddq = sinusoid_plan(duration=0.2)
    tau = inverse_dynamics(pinocchio_model(design), q, dq, ddq)
    simulation = simulate_plan(design, RULE.joint_inertias(design), GRAVITY, times, q, dq, ddq, tau)
    diverged = dataclasses.replace(simulation, q=np.full_like(simulation.q, np.nan))
    assert render_frames(diverged, tmp_path / "frames", "empty") == []
