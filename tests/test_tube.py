"""Tests of the tube design rule (codesign_nlp.model.tube)."""

import example_robot_data as erd
import numpy as np
import pinocchio as pin
import pytest

from pathlib import Path

from codesign_nlp.exceptions import DesignError, NotSupportedError, ProblemFileError, SolverError
from codesign_nlp.model.design import design_from_pinocchio_model
from codesign_nlp.model.tube import TubeGroup, TubeRule
from codesign_nlp.nlp.robot import CodesignNLP
from codesign_nlp.problem.load import load_problem, load_transcription_options
from codesign_nlp.solvers.jacobian_providers import AutomaticDifferentiationJacobian
from finite_differences import central_difference, directional_difference, legged_columns, unit_vector
from small_problems import REDUCED_LEGS_EDITS, SHOULDER_GEAR_2R, SMALL_2R, write_small_2r

RHO = 2700.0  # [kg/m^3]
TUBE_FILE = Path(__file__).resolve().parents[1] / "problems" / "laikago_tube_legs.toml"

pytestmark = [
    pytest.mark.filterwarnings("ignore:the initial motion cannot be fitted inside the band"),
    pytest.mark.filterwarnings("ignore:.*leaves its tracking band between the samples"),
]


@pytest.fixture(scope="module")
def ur5():
    design, _, _ = design_from_pinocchio_model(erd.load("ur5").model, ["tool0"])
    rng = np.random.default_rng(3)
    design = design.perturbed({n: 0.05 * rng.normal(size=6) for n in design.names[1:]})
    masses = {name: 1.0 + 0.5 * k for k, name in enumerate(design.joint_names)}
    masses["tool0"] = 0.3
    return design, masses


def _rule(design, masses, values=None):
    """Two groups: one with both quantities variable, one with the radius only; the rest default."""
    joints = design.joint_names
    groups = (
        TubeGroup("upper", (joints[2], joints[3]), 0.03, 0.004, (0.02, 0.05), (0.001, 0.01)),
        TubeGroup("lower", ("tool0",), 0.02, 0.002, (0.015, 0.03), None),
    )
    return TubeRule(masses, RHO, 0.025, 0.003, groups, values=values)


def _perturbed(design, evaluate):
    def f(eta):
        return evaluate(design.perturbed({n: eta[6 * k : 6 * k + 6] for k, n in enumerate(design.names)}))
    return f


def test_tube_inertia_equals_the_hollow_cylinder_of_pinocchio():
    """A tube along z equals Pinocchio's solid cylinder of r_o minus that of r_i, mass rho A L, moved to its centre."""
    frames_design, _, _ = design_from_pinocchio_model(erd.load("ur5").model, ["tool0"])
    ro, t = 0.04, 0.006
    ri = ro - t
    rule = TubeRule({}, RHO, ro, t)
    phis = rule.link_inertias(frames_design)
    compared = 0
    for link in rule.links(frames_design):
        a, b = frames_design[link.joint].position, frames_design[link.child].position
        L = np.linalg.norm(b - a)
        outer = pin.Inertia.FromCylinder(RHO * np.pi * ro**2 * L, ro, L)
        inner = pin.Inertia.FromCylinder(RHO * np.pi * ri**2 * L, ri, L)
        # rotate z onto the link axis and move the centre to the midpoint
        u = (b - a) / L
        axis = np.cross([0.0, 0.0, 1.0], u)
        angle = np.arctan2(np.linalg.norm(axis), u[2])
        R = pin.exp3(axis / max(np.linalg.norm(axis), 1e-12) * angle)
        placement = pin.SE3(R, 0.5 * (a + b))
        expected = placement.act(outer).toDynamicParameters() - placement.act(inner).toDynamicParameters()
        i = frames_design.joint_names.index(link.joint)
        if len(frames_design.children(link.joint)) == 1:  # the body holds this tube alone
            np.testing.assert_allclose(phis[i], expected, rtol=1e-10, atol=1e-12)
            compared += 1
    assert compared >= 5
    assert rule.link_masses(frames_design)["tool0"] == pytest.approx(
        RHO * np.pi * (ro**2 - ri**2)
        * np.linalg.norm(frames_design["tool0"].position - frames_design[frames_design.joint_names[-1]].position)
    )


def test_tube_frame_derivative_matches_finite_differences(ur5):
    """D = dPhi/deta of the tube rule equals central differences of perturbed designs."""
    design, masses = ur5
    rule = _rule(design, masses)
    n, nf = len(design.joint_names), len(design.names)
    D = rule.link_inertias_derivative(design)
    fd = central_difference(_perturbed(design, rule.link_inertias), np.zeros(6 * nf), 1e-6)
    np.testing.assert_allclose(D.reshape(10 * n, 6 * nf), fd, atol=1e-7 * max(1.0, np.abs(fd).max()))


def test_tube_parameter_derivative_matches_finite_differences(ur5):
    """dPhi/d(r_o, t) and the bending factor's derivative equal central differences in the rule's variables."""
    design, masses = ur5
    rule = _rule(design, masses)
    p0 = rule.parameter_values
    assert rule.parameter_names == ("upper.outer_radius", "upper.wall_thickness", "lower.outer_radius")
    D = rule.link_inertias_parameter_derivative(design)
    fd = central_difference(lambda p: rule.with_parameters(p).link_inertias(design), p0, 1e-7)
    np.testing.assert_allclose(D.reshape(-1, p0.size), fd, rtol=1e-6, atol=1e-8 * np.abs(fd).max())
    s, ds = rule.bending_factors(design)
    fd_s = central_difference(lambda p: rule.with_parameters(p).bending_factors(design)[0], p0, 1e-8)
    np.testing.assert_allclose(ds, fd_s, rtol=1e-5, atol=1e-6 * np.abs(fd_s).max())
    H = rule.bending_factor_hessians(design)
    fd_h = central_difference(lambda p: rule.with_parameters(p).bending_factors(design)[1], p0, 1e-8)
    np.testing.assert_allclose(H.reshape(-1, p0.size), fd_h, rtol=1e-5, atol=1e-6 * np.abs(fd_h).max())
    links = rule.links(design)
    ro, ri = links[0].outer_radius, links[0].inner_radius
    assert s[0] == pytest.approx(ro / (np.pi / 4 * (ro**4 - ri**4)))


def test_tube_base_holds_the_trunk_and_base_motors_only(ur5):
    """The base body has no tubes: its inertia is the point masses on the base's children."""
    design, masses = ur5
    rule = _rule(design, masses)
    phi = rule.base_inertia(design)
    child = design.children(design.base_name)[0]
    assert phi[0] == pytest.approx(masses.get(child, 0.0))
    assert rule.link_inertias_parameter_derivative(design).shape == (len(design.joint_names), 10, 3)


@pytest.mark.parametrize("kwargs, message", [
    ({"density": 0.0}, "density must be > 0"),
    ({"outer_radius": -0.01}, "outer_radius must be > 0"),
    ({"wall_thickness": 0.03}, "wall_thickness 0.03 m must be < outer_radius"),
    ({"groups": (TubeGroup("g", ("tool0",), 0.02, 0.002, (0.01, 0.03), (0.001, 0.012)),)},
     "largest wall_thickness 0.012 m must be < the smallest outer_radius 0.01"),
    ({"groups": (TubeGroup("g", ("tool0",), 0.02, 0.002, (0.025, 0.03)),)}, "bounds must satisfy"),
    ({"groups": (TubeGroup("g", ("tool0",), 0.02, 0.002), TubeGroup("h", ("tool0",), 0.02, 0.002))},
     "in tube groups 'g' and 'h'"),
])
def test_bad_tube_inputs_raise(kwargs, message):
    """Non-positive density/radius, a wall as thick as the radius, bad bounds or a link twice raise DesignError."""
    arguments = {"point_masses": {}, "density": RHO, "outer_radius": 0.025, "wall_thickness": 0.003}
    arguments.update(kwargs)
    with pytest.raises(DesignError, match=message):
        TubeRule(**arguments)


def test_tube_group_on_a_base_child_raises(ur5):
    """A group naming a frame that hangs on the base (no joint to root a tube) raises when evaluated."""
    design, masses = ur5
    first = design.children(design.base_name)[0]
    rule = TubeRule(masses, RHO, 0.025, 0.003, (TubeGroup("g", (first,), 0.02, 0.002),))
    with pytest.raises(DesignError, match="does not hang directly on a joint"):
        rule.link_inertias(design)


# ------------------------------------------------------------ in the NLP
TUBE_2R_RULE = '''[robot.design_rule]
kind = "tube"
density = 2700.0
outer_radius = 0.02
wall_thickness = 0.002
point_masses = { joint2 = 1.0, ee = 0.2 }
[[robot.design_rule.tubes]]
name = "upper"
links = ["joint2"]
outer_radius = 0.02
wall_thickness = 0.002
outer_radius_bounds = [0.01, 0.03]
wall_thickness_bounds = [0.0005, 0.005]
[[robot.design_rule.tubes]]
name = "fore"
links = ["ee"]
outer_radius = 0.015
wall_thickness = 0.0015
wall_thickness_bounds = [0.0005, 0.005]
'''
def _tube_2r_text(actuators: bool = False, stress: float = 5.0e7) -> str:
    old = 'kind = "point_mass_rod"\nlinear_density = 0.1\npoint_masses = { joint2 = 1.0, ee = 0.2 }\n'
    assert SMALL_2R.count(old) == 1
    text = SMALL_2R.replace("[robot.design_rule]\n" + old, TUBE_2R_RULE)
    text = text.replace("[solver]", f"[constraints]\nallowable_stress = {stress!r}\n\n[solver]")
    return text + (SHOULDER_GEAR_2R if actuators else "")


@pytest.fixture(scope="module", params=[False, True], ids=["no-actuators", "actuators"])
def tube_arm(request, tmp_path_factory):
    """The small 2-R arm with tube links (three section variables) and strength rows, with or without a gear."""
    path = write_small_2r(tmp_path_factory.mktemp("t"), _tube_2r_text(request.param))
    nlp = CodesignNLP(load_problem(path))
    rng = np.random.default_rng(11)
    x = nlp.initial_guess()
    scale = np.full(x.size, 0.01)
    scale[nlp.n_frame_design : nlp.n_frame_design + nlp.n_rule_design] = 1e-4
    return nlp, x + scale * rng.normal(size=x.size)


def test_solver_rows_are_the_constraints_in_their_order(tube_arm):
    """The stacked rows the solvers see (kinematic, actuator-limit and strength rows) equal constraints(x) and
    constraint_jacobian(x), row for row."""
    nlp, x = tube_arm
    np.testing.assert_allclose(nlp.constraint_rows.values(x), nlp.constraints(x), rtol=1e-13, atol=1e-10)
    difference = nlp.constraint_rows.jacobian(x) - nlp.constraint_jacobian(x)
    assert abs(difference).max() < 1e-9


def test_tube_variables_are_a_design_block_after_the_frames(tube_arm):
    """The section variables follow the frame variables in x (then the gears), with their bounds and values."""
    nlp, _ = tube_arm
    assert nlp.n_frame_design == 2 and nlp.n_rule_design == 3
    x0 = nlp.initial_guess()
    lower, upper = nlp.bounds()
    np.testing.assert_array_equal(x0[2:5], [0.02, 0.002, 0.0015])
    np.testing.assert_array_equal(lower[2:5], [0.01, 0.0005, 0.0005])
    np.testing.assert_array_equal(upper[2:5], [0.03, 0.005, 0.005])
    if nlp.has_actuators:
        assert nlp.n_design == 6 and x0[5] == 20.0 and nlp.actuator_set.offset == 5


def test_tube_arm_jacobians_match_finite_differences(tube_arm):
    """dr/dx and the strength rows' Jacobian (frames, sections, gear, control points) match central differences."""
    nlp, x = tube_arm
    _, J = nlp.residual_and_jacobian(x)
    numeric = central_difference(nlp.residual, x, step=1e-7)
    assert np.abs(J.toarray() - numeric).max() <= 1e-6 * max(1.0, np.abs(numeric).max())
    rows = slice(nlp.constraint_lower.size - nlp.strength.n_rows, None)
    numeric = central_difference(lambda y: nlp.constraints(y)[rows], x, step=1e-7)
    analytic = nlp.constraint_jacobian(x).toarray()[rows]
    assert np.abs(analytic - numeric).max() <= 1e-6 * max(1.0, np.abs(numeric).max())


def test_strength_rows_are_the_bending_stress_ratio(tube_arm):
    """Each strength row is tau_joint r_o / I_area / sigma_allow of the tube rooted at the joint, bounds [-1, 1]."""
    nlp, x = tube_arm
    rows = slice(nlp.constraint_lower.size - nlp.strength.n_rows, None)
    g = nlp.constraints(x)[rows]
    tau = nlp.evaluate(x).torques[0]  # (M, 2), joint torques (armature included)
    ro, t = x[2], x[3]
    ri, ro_f, ri_f = ro - t, 0.015, 0.015 - x[4]
    s = np.array([ro / (np.pi / 4 * (ro**4 - ri**4)), ro_f / (np.pi / 4 * (ro_f**4 - ri_f**4))])
    np.testing.assert_allclose(g, (tau * s / 5.0e7).ravel(), rtol=1e-12)
    np.testing.assert_array_equal(nlp.constraint_upper[rows], 1.0)
    np.testing.assert_array_equal(nlp.constraint_lower[rows], -1.0)
    assert nlp.constraint_names[rows.start] == "stress_ratio[circle][0].joint1->joint2"
    np.testing.assert_allclose(nlp.strength_values(x + 1e-5), nlp.evaluate(x + 1e-5).strength, rtol=1e-12)
    assert nlp.metrics(x)["stress_ratio_max"] == pytest.approx(np.abs(g).max())


@pytest.fixture(scope="module")
def tube_legs(tmp_path_factory):
    """The shipped tube legs problem reduced like the legs tests (2 s gait, 31 control points)."""
    folder = tmp_path_factory.mktemp("tl")
    text = TUBE_FILE.read_text()
    for old, new in REDUCED_LEGS_EDITS:
        assert text.count(old) == 1, old
        text = text.replace(old, new)
    path = folder / "reduced_tube_legs.toml"
    path.write_text(text)
    nlp = CodesignNLP(load_problem(path))
    rng = np.random.default_rng(5)
    x = nlp.initial_guess()
    scale = np.full(x.size, 1e-3)
    scale[nlp.n_frame_design : nlp.n_design] = 1e-5
    return nlp, x + scale * rng.normal(size=x.size)


def test_legged_tube_jacobians_match_finite_differences(tube_legs):
    """dr/dx, the trunk equation's and the strength rows' Jacobians of the tube legs (lengths, sections, control
    points, foot forces) match central differences."""
    nlp, x = tube_legs
    assert (nlp.n_frame_design, nlp.n_rule_design) == (4, 8)
    columns = legged_columns(nlp, 6)
    _, J = nlp.residual_and_jacobian(x)
    rows = slice(nlp.n_kinematic_rows, None)  # trunk equation, then strength
    G = nlp.constraint_jacobian(x)[rows]
    for c in columns:
        step = 1e-8 if nlp.n_frame_design <= c < nlp.n_design else 1e-6
        fd_r, fd_g = directional_difference(
            lambda y: (nlp.residual(y), nlp.constraints(y)[rows]), x, unit_vector(x.size, c), step
        )
        np.testing.assert_allclose(J[:, c].toarray().ravel(), fd_r, atol=1e-6 * (1 + np.abs(fd_r).max()),
                                   err_msg=f"residual column {c}")
        np.testing.assert_allclose(G[:, c].toarray().ravel(), fd_g, atol=1e-6 * (1 + np.abs(fd_g).max()),
                                   err_msg=f"constraint column {c}")


def _edit(text: str, old: str, new: str) -> str:
    assert text.count(old) >= 1, old
    return text.replace(old, new, 1)


@pytest.mark.parametrize("old, new, match", [
    ("wall_thickness = 0.002\npoint_masses", "wall_thickness = 0.02\npoint_masses",
     r"robot\.design_rule\.wall_thickness must be < outer_radius"),
    ("density = 2700.0", "density = 0.0", r"robot\.design_rule\.density must be > 0"),
    ("outer_radius = 0.02\nwall_thickness = 0.002\npoint", "outer_radius = -0.02\nwall_thickness = 0.002\npoint",
     r"robot\.design_rule\.outer_radius must be > 0"),
    ("outer_radius = 0.015\nwall_thickness = 0.0015", "outer_radius = 0.015\nwall_thickness = 0.015",
     r"robot\.design_rule\.tubes\[1\]\.wall_thickness must be < outer_radius"),
    ("wall_thickness_bounds = [0.0005, 0.005]\n[[", "wall_thickness_bounds = [0.0005, 0.012]\n[[",
     r"tubes\[0\]\.wall_thickness_bounds: the largest wall thickness 0\.012 m must be < the smallest outer radius"),
    ("outer_radius_bounds = [0.01, 0.03]", "outer_radius_bounds = [0.025, 0.03]",
     r"tubes\[0\]\.outer_radius_bounds must be \[lower, upper\] with 0 < lower"),
    ('links = ["ee"]', 'links = ["joint2"]', r"tubes\[1\]\.links\[0\]: link 'joint2' is already in tube group"),
    ('links = ["ee"]', 'links = ["joint1"]', r"tubes\[1\]\.links\[0\]: frame 'joint1' does not hang directly on a joint"),
    ('links = ["ee"]', 'links = ["tip"]', r"tubes\[1\]\.links\[0\]: frame 'tip' does not exist"),
    ("allowable_stress = 50000000.0", "allowable_stress = 0.0", r"constraints\.allowable_stress must be > 0"),
])
def test_bad_tube_problem_files_are_refused_naming_the_key(tmp_path, old, new, match):
    """A wall as thick as the radius, non-positive density/radius/stress, bad bounds or links: ProblemFileError
    naming the key."""
    path = write_small_2r(tmp_path, _edit(_tube_2r_text(), old, new))
    with pytest.raises(ProblemFileError, match=match):
        load_problem(path)


def test_allowable_stress_needs_the_tube_rule(tmp_path):
    """constraints.allowable_stress with another design rule is refused naming the key."""
    path = write_small_2r(tmp_path, SMALL_2R.replace("[solver]", "[constraints]\nallowable_stress = 1e8\n\n[solver]"))
    with pytest.raises(ProblemFileError, match=r"constraints\.allowable_stress needs robot\.design_rule\.kind = \"tube\""):
        load_problem(path)


def test_automatic_differentiation_refuses_the_tube_rule(tmp_path):
    """ipopt-ad (symbolic inertias) refuses the tube rule with a clear error rather than ignoring the sections."""
    nlp = CodesignNLP(load_problem(write_small_2r(tmp_path, _tube_2r_text())))
    with pytest.raises(SolverError, match="tube"):
        AutomaticDifferentiationJacobian(nlp)


def test_full_trunk_curvature_refuses_the_tube_rule(tmp_path):
    """constraint_curvature = "full" (symbolic trunk inertias) refuses the tube rule, naming the rule."""
    text = TUBE_FILE.read_text()
    for old, new in REDUCED_LEGS_EDITS:
        text = text.replace(old, new)
    path = tmp_path / "full.toml"
    path.write_text(text + '\n[transcription]\nconstraint_curvature = "full"\n')
    with pytest.raises(NotSupportedError, match="TubeRule has no symbolic form"):
        CodesignNLP(load_problem(path), load_transcription_options(path))


def test_shipped_tube_problem_declares_eight_section_variables_and_the_stress_limit():
    """problems/laikago_tube_legs.toml loads: aluminium tubes, four groups of (r_o, t) variables, 92 MPa."""
    problem = load_problem(TUBE_FILE)
    rule = problem.build_design_rule()
    assert isinstance(rule, TubeRule) and rule.density == 2700.0
    assert len(rule.parameter_names) == 8 and rule.parameter_names[0] == "front_upper.outer_radius"
    assert problem.constraints.allowable_stress == 92.0e6
    lower, upper = rule.parameter_bounds
    assert np.all(lower < rule.parameter_values) and np.all(rule.parameter_values <= upper)


def test_strength_curvature_is_the_section_part_of_the_rows_hessian(tube_arm):
    """The strength curvature equals the Hessian of lam^T g minus that of sum lam_r s_r(p0) tau_r / sigma (the
    torques' own curvature, left out), both by central differences of analytic gradients."""
    nlp, x = tube_arm
    st = nlp.strength
    lam = np.random.default_rng(2).normal(size=st.n_rows)
    rows = slice(nlp.constraint_lower.size - st.n_rows, None)
    design0 = nlp.design(x)
    s0 = nlp.rule_at(x).bending_factors(design0)[0][st.row_links]

    def gradients(y):
        e = nlp.evaluate(y)
        J = nlp.constraint_jacobian(y)[rows].toarray()
        rule, design = nlp.rule_at(y), nlp.design(y)
        s, ds = rule.bending_factors(design)
        s_r = s[st.row_links]
        a = np.zeros((st.n_rows, y.size))
        a[:, nlp.n_frame_design : nlp.n_frame_design + nlp.n_rule_design] = ds[st.row_links]
        frozen = (s0 / s_r)[:, None] * (J - (e.strength / s_r)[:, None] * a)  # s_r0 dtau_r/dx / sigma
        return np.concatenate([lam @ J, lam @ frozen])

    fd = central_difference(gradients, x, step=1e-7)
    n = x.size
    expected = fd[:n] - fd[n:]
    expected = 0.5 * (expected + expected.T)
    values = nlp.strength_hessian_values(x, lam)
    keys = st.curvature_keys
    H = np.zeros((n, n))
    H[keys % n, keys // n] = values
    upper = np.triu(expected)
    assert np.abs(values).max() > 1e-3 * np.abs(upper).max() > 0.0
    assert np.abs(np.triu(H) - upper).max() <= 1e-5 * np.abs(upper).max()
    outside = np.ones((n, n), dtype=bool)
    outside[keys % n, keys // n] = False
    assert np.abs(np.triu(expected)[outside]).max() <= 1e-5 * np.abs(upper).max()
