"""Tests of codesign_nlp.model.symbolic_design_rules: the symbolic inertias equal the design rules'."""

from __future__ import annotations

from pathlib import Path

import casadi as ca
import numpy as np
import pinocchio as pin
import pytest

from codesign_nlp.exceptions import NotSupportedError
from codesign_nlp.model.design_rules import ModelInertiaRule
from codesign_nlp.model.symbolic_design_rules import base_inertia_casadi, link_inertia_casadi
from codesign_nlp.model.symbolic_spatial import design_frames_casadi
from codesign_nlp.problem.load import load_problem

FREE = Path(__file__).resolve().parents[1] / "problems" / "laikago_quasistatic_free.toml"


def _numbers(rule, problem, xi_value):
    parametrization = problem.build_parametrization(problem.build_design())
    design0 = problem.build_design()
    xi = ca.SX.sym("xi", len(parametrization.names))
    frames = design_frames_casadi(parametrization, design0, xi)
    links = ca.Function("links", [xi], [ca.horzcat(*[link_inertia_casadi(rule, design0, frames, j)
                                                    for j in design0.joint_names])])
    base = ca.Function("base", [xi], [base_inertia_casadi(rule, design0, frames)])
    return np.asarray(links(xi_value)).T, np.asarray(base(xi_value)).ravel(), parametrization.design(xi_value)


@pytest.mark.parametrize("kind", ["point_mass_rod", "model"])
def test_symbolic_inertias_equal_the_rule(kind):
    """Link and base inertias of the symbolic form equal the rule's at a perturbed design (rotations and mirror)."""
    problem = load_problem(FREE)
    rule = problem.build_design_rule()
    if kind == "model":
        design = problem.build_design()
        rule = ModelInertiaRule(rule.joint_inertias(design), pin.Inertia.FromBox(15.0, 0.4, 0.2, 0.1))
    parametrization = problem.build_parametrization(problem.build_design())
    xi = np.asarray(parametrization.initial) + 0.5 * np.random.default_rng(1).uniform(
        parametrization.lower, parametrization.upper)
    links, base, design = _numbers(rule, problem, xi)
    np.testing.assert_allclose(links, rule.link_inertias(design), atol=1e-12)
    np.testing.assert_allclose(base, rule.base_inertia(design), atol=1e-12)


def test_a_rule_without_a_symbolic_form_is_refused():
    """A design rule type missing from SYMBOLIC_RULES raises NotSupportedError naming it."""

    class Unknown(ModelInertiaRule):
        pass

    problem = load_problem(FREE)
    design0 = problem.build_design()
    with pytest.raises(NotSupportedError, match="Unknown has no symbolic form"):
        base_inertia_casadi(Unknown({}), design0, {})
