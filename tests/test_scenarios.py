"""Tests of scenario building (codesign_nlp.nlp.scenarios): tasks and gaits end as the same records."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from codesign_nlp.nlp.scenarios import build_scenarios
from codesign_nlp.problem.load import load_problem

PROBLEMS = Path(__file__).resolve().parents[1] / "problems"


def _build(name):
    problem = load_problem(PROBLEMS / name)
    design = problem.build_design()
    n_design = len(problem.build_parametrization(design).names)
    return problem, n_design, build_scenarios(problem, design, n_design)


def test_tasks_are_fixed_base_scenarios_of_one_chain():
    """Each [[tasks]] entry is one scenario with one chain, a constant base acceleration -g and no trunk equation."""
    problem, n_design, (scenarios, chains, n_variables, gait) = _build("planar_2r_three_tasks.toml")
    assert gait is None and len(scenarios) == len(problem.tasks) == len(chains)
    for k, (scenario, chain) in enumerate(zip(scenarios, chains)):
        assert scenario.chains == (k,) and chain.scenario == k and not scenario.trunk_equation
        assert scenario.base_velocity is None and scenario.base_rotation is None
        np.testing.assert_array_equal(scenario.base_acceleration[:3], -np.asarray(problem.gravity))
        assert not chain.has_contact and chain.force_offset == -1
        np.testing.assert_array_equal(chain.reference, chain.world_reference)


def test_gait_is_one_scenario_of_every_leg_with_contacts():
    """A [gait] is one scenario with a trunk equation whose legs carry stance samples and force offsets after all control points."""
    problem, n_design, (scenarios, chains, n_variables, gait) = _build("laikago_quasistatic_legs.toml")
    assert gait is not None and len(scenarios) == 1 and scenarios[0].trunk_equation
    assert scenarios[0].chains == tuple(range(len(chains))) == tuple(range(4))
    control_end = n_design + sum(c.n_variables for c in chains)
    offset = control_end
    for chain in chains:
        assert chain.has_contact and chain.force_offset == offset
        offset += chain.n_forces
        np.testing.assert_array_equal(chain.stance_samples, np.flatnonzero(gait.stance[chain.name]))
    assert offset == n_variables


@pytest.mark.parametrize("name", ["planar_2r_three_tasks.toml", "laikago_quasistatic_legs.toml"])
def test_control_points_are_contiguous_after_the_design(name):
    """Chain control points follow the design variables in chain order, without gaps."""
    _, n_design, (_, chains, _, _) = _build(name)
    offset = n_design
    for chain in chains:
        assert chain.offset == offset
        offset += chain.n_variables
