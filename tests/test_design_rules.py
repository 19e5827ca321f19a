"""Tests of codesign_nlp.model.design_rules (thesis eqs. 3.2.20, A.2.4-A.2.5)."""

import example_robot_data as erd
import numpy as np
import pinocchio as pin
import pytest
from scipy.integrate import quad_vec

from codesign_nlp.model.design import design_from_pinocchio_model
from codesign_nlp.model.design_rules import ModelInertiaRule, PointMassRodRule
from codesign_nlp.exceptions import DesignError
from finite_differences import central_difference

LAIKAGO_FEET = ("FL_foot", "FR_foot", "RL_foot", "RR_foot")
DENSITY = 0.1  # [kg/m], the thesis's links
SYM = ((0, 0), (0, 1), (1, 1), (0, 2), (1, 2), (2, 2))


@pytest.fixture(scope="module")
def ur5():
    design, inertias, _ = design_from_pinocchio_model(erd.load("ur5").model, ["tool0"])
    # Move every frame a little so that no coordinate is special.
    rng = np.random.default_rng(0)
    design = design.perturbed({n: 0.05 * rng.normal(size=6) for n in design.names[1:]})
    masses = {name: 1.0 + 0.5 * k for k, name in enumerate(design.joint_names)}
    masses["tool0"] = 0.3
    return design, inertias, masses


@pytest.fixture(scope="module")
def laikago():
    model = erd.load("laikago").model
    design, inertias, base = design_from_pinocchio_model(model, LAIKAGO_FEET)
    masses = {}
    for leg in ("FL", "FR", "RL", "RR"):
        masses.update({f"{leg}_hip_joint": 1.0, f"{leg}_thigh_joint": 1.5, f"{leg}_calf_joint": 0.5, f"{leg}_foot": 0.0})
    return model, design, inertias, base, masses


def _parameters_by_integration(design, masses, density, joint):
    """phi of joint's body from point masses and a numerically integrated rod to each child."""
    a = design[joint].position
    total = np.zeros(10)
    for child in design.children(joint):
        b = design[child].position
        mass = masses.get(child, 0.0)
        total += _particle(b) * mass

        def integrand(s):
            return _particle(a + s * (b - a)) * density * np.linalg.norm(b - a)

        total += quad_vec(integrand, 0.0, 1.0, epsabs=1e-13)[0]
    return total


def _particle(x):
    """Dynamic parameters of a unit mass at x, by definition."""
    inertia = (x @ x) * np.eye(3) - np.outer(x, x)
    return np.concatenate([[1.0], x, [inertia[i, j] for i, j in SYM]])


def _perturbed_function(design, evaluate):
    """eta (6 n_frames,) -> evaluate(design perturbed by eta)."""
    def f(eta):
        return evaluate(design.perturbed({n: eta[6 * k : 6 * k + 6] for k, n in enumerate(design.names)}))
    return f


def test_point_mass_rod_inertias_equal_numerical_integration(ur5):
    """phi_i = point masses at the child frames + quadrature of the thin rods (eq. A.2.5)."""
    design, _, masses = ur5
    rule = PointMassRodRule(masses, DENSITY)
    phis = rule.link_inertias(design)
    for i, joint in enumerate(design.joint_names):
        np.testing.assert_allclose(phis[i], _parameters_by_integration(design, masses, DENSITY, joint), atol=1e-12)


def test_rod_diagonal_inertia_matches_thesis_formula(ur5):
    """A rod alone gives I_xx = rho (b^T Q_xx a + d^T Q_xx d / 3)|d| (eq. A.2.5) and I_xy = -rho (...) with Q_xy."""
    design, _, _ = ur5
    rule = PointMassRodRule({}, DENSITY)
    joint = design.joint_names[1]
    (child,) = design.children(joint)
    a, b = design[joint].position, design[child].position
    d = b - a
    Q = {"xx": np.diag([0, 1, 1.0]), "yy": np.diag([1, 0, 1.0]), "zz": np.diag([1, 1, 0.0])}
    Q["xy"] = np.array([[0, 0.5, 0], [0.5, 0, 0], [0, 0, 0]])
    thesis = {k: DENSITY * (b @ q @ a + d @ q @ d / 3.0) * np.linalg.norm(d) for k, q in Q.items()}
    phi = rule.link_inertias(design)[1]
    np.testing.assert_allclose(phi[[4, 6, 9]], [thesis["xx"], thesis["yy"], thesis["zz"]], atol=1e-14)
    np.testing.assert_allclose(phi[5], -thesis["xy"], atol=1e-14)  # the product of inertia enters with a minus


@pytest.mark.parametrize("rule_name", ["point_mass_rod", "model"])
def test_link_inertia_derivative_matches_finite_differences(ur5, rule_name):
    """D = dPhi/deta (eq. 3.2.20) equals central differences of perturbed designs."""
    design, inertias, masses = ur5
    rule = PointMassRodRule(masses, DENSITY) if rule_name == "point_mass_rod" else ModelInertiaRule(inertias)
    D = rule.link_inertias_derivative(design)
    n, nf = len(design.joint_names), len(design.names)
    assert D.shape == (n, 10, 6 * nf)
    fd = central_difference(_perturbed_function(design, rule.link_inertias), np.zeros(6 * nf), 1e-6)
    np.testing.assert_allclose(D.reshape(10 * n, 6 * nf), fd, atol=1e-7)


@pytest.mark.parametrize("rule_name", ["point_mass_rod", "model"])
def test_floating_base_inertia_and_derivative(laikago, rule_name):
    """Base inertia derivative and the leg derivatives match central differences (Laikago)."""
    _, design, inertias, base, masses = laikago
    if rule_name == "point_mass_rod":
        rule = PointMassRodRule(masses, DENSITY, base)
    else:
        rule = ModelInertiaRule(inertias, base)
    nf = len(design.names)
    eta0 = np.zeros(6 * nf)
    fd_base = central_difference(_perturbed_function(design, rule.base_inertia), eta0, 1e-6)
    np.testing.assert_allclose(rule.base_inertia_derivative(design), fd_base, atol=1e-7)
    fd_links = central_difference(_perturbed_function(design, rule.link_inertias), eta0, 1e-6)
    np.testing.assert_allclose(rule.link_inertias_derivative(design).reshape(-1, 6 * nf), fd_links, atol=1e-7)


def test_point_mass_rod_base_holds_trunk_and_hip_motors(laikago):
    """Base body = trunk + the point masses of the frames on the base (no rods)."""
    _, design, _, base, masses = laikago
    phi = PointMassRodRule(masses, DENSITY, base).base_inertia(design)
    expected = base.toDynamicParameters() + sum(
        masses[c] * _particle(design[c].position) for c in design.children(design.base_name)
    )
    np.testing.assert_allclose(phi, expected, atol=1e-12)
    assert phi[0] == pytest.approx(base.mass + 4.0)


@pytest.mark.parametrize("rule_name", ["point_mass_rod", "model"])
def test_joint_inertias_consistent_with_link_inertias(ur5, rule_name):
    """SE3(T_i).act(joint_inertias[i]) has the parameters link_inertias[i]."""
    design, inertias, masses = ur5
    rule = PointMassRodRule(masses, DENSITY) if rule_name == "point_mass_rod" else ModelInertiaRule(inertias)
    phis = rule.link_inertias(design)
    joint_inertias = rule.joint_inertias(design)
    for i, name in enumerate(design.joint_names):
        acted = pin.SE3(design.placement(name)).act(joint_inertias[name])
        np.testing.assert_allclose(acted.toDynamicParameters(), phis[i], atol=1e-12)


def test_joint_inertias_follow_the_zero_mass_rule(ur5):
    """A massless body is pin.Inertia.Zero(); a massless model body keeps its rotational inertia."""
    design, inertias, _ = ur5
    last = design.joint_names[-1]
    massless = PointMassRodRule({}, 0.0).joint_inertias(design)[last]
    np.testing.assert_array_equal(massless.toDynamicParameters(), np.zeros(10))
    flywheel = pin.Inertia(0.0, np.zeros(3), np.diag([0.1, 0.2, 0.3]))
    rule = ModelInertiaRule({**inertias, last: flywheel})
    np.testing.assert_allclose(
        rule.joint_inertias(design)[last].toDynamicParameters(), flywheel.toDynamicParameters(), atol=1e-12
    )


def test_model_rule_reproduces_the_urdf_dynamics(laikago):
    """build_model with the model's own inertias gives the URDF model's inverse dynamics."""
    urdf, design, inertias, base, _ = laikago
    built = ModelInertiaRule(inertias, base).build_model(design, floating_base=True)
    assert [built.names[i] for i in range(built.njoints)] == [urdf.names[i] for i in range(urdf.njoints)]
    rng = np.random.default_rng(3)
    q = pin.neutral(urdf)
    q[7:] = rng.uniform(-1, 1, size=urdf.nq - 7)
    v, a = rng.normal(size=(2, urdf.nv))
    np.testing.assert_allclose(
        pin.rnea(built, built.createData(), q, v, a), pin.rnea(urdf, urdf.createData(), q, v, a), atol=1e-9
    )


def test_model_rule_inertia_moves_with_its_joint_frame(ur5):
    """Perturbing joint i leaves its inertia, in its own frame, unchanged; other bodies stay put."""
    design, inertias, _ = ur5
    rule = ModelInertiaRule(inertias)
    joint = design.joint_names[3]
    moved = design.perturbed({joint: np.random.default_rng(4).normal(size=6) * 0.2})
    assert rule.joint_inertias(moved)[joint].isApprox(inertias[joint], 1e-10)
    before, after = rule.link_inertias(design), rule.link_inertias(moved)
    others = [i for i, n in enumerate(design.joint_names) if n != joint]
    np.testing.assert_array_equal(before[others], after[others])


def test_zero_length_link_raises(ur5):
    """A link of zero length raises DesignError naming it (|d| has no derivative)."""
    design, _, masses = ur5
    joint = design.joint_names[-1]
    moved = design.with_placements({"tool0": design.placement(joint)})
    with pytest.raises(DesignError, match=f"link '{joint}->tool0' has zero length"):
        PointMassRodRule(masses, DENSITY).link_inertias_derivative(moved)
    PointMassRodRule(masses, 0.0).link_inertias_derivative(moved)  # no rods: fine


def test_bad_rule_inputs_raise(ur5):
    """Unknown frames, negative masses, a mass on the base and missing joint inertias raise DesignError."""
    design, inertias, _ = ur5
    with pytest.raises(DesignError, match="do not exist: \\['elbow'\\]"):
        PointMassRodRule({"elbow": 1.0}, DENSITY).link_inertias(design)
    with pytest.raises(DesignError, match="point mass at frame 'tool0'"):
        PointMassRodRule({"tool0": -1.0}, DENSITY)
    with pytest.raises(DesignError, match="base frame 'base'"):
        PointMassRodRule({"base": 1.0}, DENSITY).base_inertia(design)
    with pytest.raises(DesignError, match="linear_density"):
        PointMassRodRule({}, -0.1)
    partial = {k: v for k, v in inertias.items() if k != "elbow_joint"}
    with pytest.raises(DesignError, match="no inertia for joints \\['elbow_joint'\\]"):
        ModelInertiaRule(partial).link_inertias(design)


def test_build_model_carries_the_rule_inertias(laikago):
    """The built floating-base model holds base_inertia and, at q = 0, the link inertias in the base frame."""
    _, design, _, base, masses = laikago
    rule = PointMassRodRule(masses, DENSITY, base)
    model = rule.build_model(design, floating_base=True)
    data = model.createData()
    pin.forwardKinematics(model, data, pin.neutral(model))
    np.testing.assert_allclose(model.inertias[1].toDynamicParameters(), rule.base_inertia(design), atol=1e-12)
    for phi, name in zip(rule.link_inertias(design), design.joint_names):
        jid = model.getJointId(name)
        np.testing.assert_allclose(data.oMi[jid].act(model.inertias[jid]).toDynamicParameters(), phi, atol=1e-12)
