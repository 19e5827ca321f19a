"""Tests of the actuator models (codesign_nlp.model.actuators, codesign_nlp.nlp.actuators) inside the NLP."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from codesign_nlp.app.pipeline import solve_file
from codesign_nlp.exceptions import ProblemFileError
from codesign_nlp.model.actuators import MOTOR_FIELDS, energy_figures, motor_catalogue
from codesign_nlp.nlp.robot import CodesignNLP
from codesign_nlp.problem.load import load_problem
from codesign_nlp.results.store import load_result
from codesign_nlp.verify.report import verify_result
from finite_differences import central_difference, directional_difference, legged_columns, unit_vector
from small_problems import (
    ACTUATORS_2R,
    SHOULDER_GEAR_2R,
    SMALL_2R,
    write_reduced_actuated_legs,
    write_small_2r,
)

pytestmark = [
    pytest.mark.filterwarnings("ignore:the initial motion cannot be fitted inside the band"),
    pytest.mark.filterwarnings("ignore:.*leaves its tracking band between the samples"),
]


def _arm_text(kind="joule", quadrature="samples", actuators=ACTUATORS_2R):
    text = SMALL_2R.replace('[objective]\nquadrature = "samples"', f'[objective]\nkind = "{kind}"\n'
                                                                     f'quadrature = "{quadrature}"')
    assert f'kind = "{kind}"' in text
    return text + actuators


@pytest.fixture(scope="module", params=["samples", "gauss"])
def arm(request, tmp_path_factory):
    """The small 2-R arm with a motor and a variable gear on each joint, Joule objective (samples, Gauss)."""
    path = write_small_2r(tmp_path_factory.mktemp("a"), _arm_text(quadrature=request.param))
    return CodesignNLP(load_problem(path))


def _point(nlp, seed):
    rng = np.random.default_rng(seed)
    x = nlp.initial_guess()
    return x + 0.01 * rng.normal(size=x.size)


def test_catalogue_entries_are_positive_and_sourced():
    """Every catalogue motor has every numeric field > 0 and names its datasheet."""
    catalogue = motor_catalogue()
    assert len(catalogue) >= 3
    for motor in catalogue.values():
        assert all(getattr(motor, key) > 0.0 for key in MOTOR_FIELDS)
        assert "datasheet" in motor.source


def test_gear_ratios_are_a_design_block_after_the_frames(arm):
    """The gear-ratio variables follow the frame variables in x, with their bounds and initial values."""
    assert arm.n_frame_design == 2 and arm.n_design == 4 and arm.has_actuators
    x0 = arm.initial_guess()
    lower, upper = arm.bounds()
    np.testing.assert_array_equal(x0[2:4], [20.0, 15.0])
    np.testing.assert_array_equal(lower[2:4], [5.0, 5.0])
    np.testing.assert_array_equal(upper[2:4], [80.0, 80.0])
    assert arm.gear_ratios(x0) == {"shoulder": 20.0, "elbow": 15.0}


def test_residual_jacobian_matches_finite_differences(arm):
    """dr/dx of the Joule rows (frames, gear ratios, control points) matches central differences of r."""
    x = _point(arm, 0)
    _, J = arm.residual_and_jacobian(x)
    numeric = central_difference(arm.residual, x, step=1e-6)
    assert np.abs(J.toarray() - numeric).max() <= 1e-6 * max(1.0, np.abs(numeric).max())


def test_limit_rows_and_jacobian_match_finite_differences(arm):
    """The limit rows are tau / N then N dq, and their Jacobian (all columns) matches central differences."""
    x = _point(arm, 1)
    g = arm.constraints(x)
    rows = slice(arm.n_kinematic_rows, None)
    N = np.array([x[2], x[3]])
    motor = np.concatenate([arm.evaluate(x).torques[k] / N for k in range(len(arm.tasks))]).ravel()
    speed = np.concatenate([N * arm.effort_motion(x, t)[1] for t in arm.tasks]).ravel()
    np.testing.assert_allclose(g[rows], np.concatenate([motor, speed]), rtol=1e-12)
    numeric = central_difference(lambda y: arm.constraints(y)[rows], x, step=1e-6)
    analytic = arm.constraint_jacobian(x).toarray()[rows]
    assert np.abs(analytic - numeric).max() <= 1e-6 * max(1.0, np.abs(numeric).max())
    np.testing.assert_allclose(arm.constraint_upper[rows][:2], [1.69, 4.38])
    np.testing.assert_allclose(arm.constraint_upper[rows][motor.size : motor.size + 2], [586.4, 340.3])
    assert arm.constraint_names[arm.n_kinematic_rows + motor.size].startswith("motor_speed[")


def test_joule_objective_is_the_copper_loss_of_armature_torques(arm, tmp_path):
    """effort() of the Joule NLP equals sum_q w_q R (tau/(k_t N))^2 with tau = ID + N^2 J_m ddq, ID from the
    same problem without actuators."""
    text = arm.problem.source_text
    plain = CodesignNLP(load_problem(write_small_2r(tmp_path, text[: text.index("[[actuators]]")].replace(
        'kind = "joule"', 'kind = "effort"'))))
    x = _point(arm, 2)
    catalogue = motor_catalogue()
    motors = [catalogue["maxon_ec45_flat_70w_24v"], catalogue["maxon_ec90_flat_90w_24v"]]
    R = np.array([m.resistance for m in motors])
    kt = np.array([m.torque_constant for m in motors])
    Jm = np.array([m.rotor_inertia for m in motors])
    N = x[2:4]
    xp = np.delete(x, [2, 3])
    total = 0.0
    for task, plain_task in zip(arm.tasks, plain.tasks):
        tau_id = plain._torques_at(xp, plain_task, plain_task.effort_basis)
        ddq = plain.effort_motion(xp, plain_task)[2]
        tau = tau_id + N**2 * Jm * ddq
        np.testing.assert_allclose(arm.evaluate(x).torques[arm.tasks.index(task)], tau, rtol=1e-10, atol=1e-12)
        total += task.weight * task.effort_rule.weights @ np.sum(R * (tau / (kt * N)) ** 2, axis=1)
    assert arm.effort(x) == pytest.approx(total, rel=1e-12)
    assert arm.effort_only(x) == pytest.approx(total, rel=1e-12)
    assert arm.metrics(x)["joule_energy_j"] == pytest.approx(total, rel=1e-12)


def test_effort_objective_with_actuators_adds_armature_only(tmp_path):
    """kind = "effort" with actuators: 1/2 r^T r = 1/2 sum w_q |ID + N^2 J_m ddq|^2, and its gear column
    matches central differences."""
    nlp = CodesignNLP(load_problem(write_small_2r(tmp_path, _arm_text(kind="effort"))))
    x = _point(nlp, 3)
    tau = nlp.evaluate(x).torques[0]
    assert nlp.effort(x) == pytest.approx(0.5 * nlp.tasks[0].dt * np.sum(tau * tau)
                                          + sum(0.5 * t.dt * np.sum(nlp.evaluate(x).torques[k] ** 2)
                                                for k, t in enumerate(nlp.tasks) if k > 0), rel=1e-12)
    J = nlp.residual_and_jacobian(x)[1].toarray()
    for c in (2, 3):
        numeric = directional_difference(nlp.residual, x, unit_vector(x.size, c), 1e-6)
        np.testing.assert_allclose(J[:, c], numeric, atol=1e-7 * (1 + np.abs(numeric).max()))


def test_energy_figures_by_hand():
    """Joule, positive work and electrical energy (with regeneration) of two points by hand."""
    tau = np.array([[2.0, -1.0], [1.0, 3.0]])
    dq = np.array([[1.0, 2.0], [-4.0, 0.5]])
    N, R, kt = np.array([10.0, 5.0]), np.array([0.5, 1.0]), np.array([0.1, 0.2])
    w = np.array([0.1, 0.2])
    out = energy_figures(tau, dq, N, R, kt, np.array([True, True]), w, 0.5)
    joule = R * (tau / (kt * N)) ** 2  # [[2, 1], [0.5, 9]]
    assert out["joule_j"] == pytest.approx(0.1 * 3.0 + 0.2 * 9.5)
    assert out["positive_work_j"] == pytest.approx(0.1 * 2.0 + 0.2 * 1.5)
    power = np.sum(joule + tau * dq, axis=1)  # [3 + 0, 9.5 - 4 + 1.5] = [3, 7]
    assert out["electrical_j"] == pytest.approx(0.1 * power[0] + 0.2 * power[1])
    out = energy_figures(np.array([[0.0, 1.0]]), np.array([[0.0, -10.0]]), N, R, kt,
                         np.array([True, True]), np.array([1.0]), 0.5)
    assert out["electrical_j"] == pytest.approx(0.5 * (1.0 * (1.0 / 1.0) ** 2 - 10.0))


@pytest.fixture(scope="module")
def legs(tmp_path_factory):
    """The reduced Laikago legs problem with six variable gear ratios and the Joule objective."""
    energy = Path(__file__).resolve().parents[1] / "problems" / "laikago_actuators_energy.toml"
    path = write_reduced_actuated_legs(tmp_path_factory.mktemp("l"), 'kind = "joule"', energy, "reduced_energy")
    nlp = CodesignNLP(load_problem(path))
    rng = np.random.default_rng(7)
    x = nlp.initial_guess()
    x = x + 1e-3 * rng.normal(size=x.size)
    return nlp, x


def test_legged_jacobians_match_finite_differences(legs):
    """dr/dx and the peak rows' Jacobian of the legs (leg lengths, gear ratios, control points, forces)
    match central differences."""
    nlp, x = legs
    assert nlp.n_design == 10
    columns = legged_columns(nlp, 8)
    _, J = nlp.residual_and_jacobian(x)
    rows = slice(nlp.n_kinematic_rows + nlp.n_trunk_rows, None)
    G = nlp.constraint_jacobian(x)[rows]
    for c in columns:
        fd_r, fd_p = directional_difference(
            lambda y: (nlp.residual(y), nlp.constraints(y)[rows]), x, unit_vector(x.size, c), 1e-6
        )
        np.testing.assert_allclose(J[:, c].toarray().ravel(), fd_r, atol=1e-6 * (1 + np.abs(fd_r).max()),
                                   err_msg=f"residual column {c}")
        np.testing.assert_allclose(G[:, c].toarray().ravel(), fd_p, atol=1e-6 * (1 + np.abs(fd_p).max()),
                                   err_msg=f"peak column {c}")


def test_legged_values_without_derivatives_equal_the_evaluation(legs):
    """torque_values (trial points) gives the evaluation's residual, trunk rows and peak rows."""
    nlp, x = legs
    y = x + 1e-4
    r, h, peak = nlp.torque_values(y)
    e = nlp.evaluate(y)
    np.testing.assert_allclose(r, e.residual, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(peak, e.limits, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(h[0], e.trunk[0], rtol=1e-12, atol=1e-10)


# ----------------------------------------------------------------- bad input
@pytest.mark.parametrize("edit, match", [
    (("gear_ratio = 20.0", "gear_ratio = 0.0"), r"actuators\[0\]\.gear_ratio must be > 0"),
    (("gear_ratio = 15.0", "gear_ratio = -3.0"), r"actuators\[1\]\.gear_ratio must be > 0"),
    (("lower = 5.0\nupper = 80.0\n\n[[actuators]]", "lower = 0.0\nupper = 80.0\n\n[[actuators]]"),
     r"actuators\[0\]\.lower must be > 0"),
    (('motor = "maxon_ec90_flat_90w_24v"', 'motor = "maxon_ec99"'), r"actuators\[1\]\.motor: unknown motor 'maxon_ec99'"),
    (('joints = ["joint2"]', 'joints = ["joint1"]'), r"actuators\[1\]\.joints\[0\]: 'joint1' is already driven"),
    (('joints = ["joint2"]', 'joints = ["elbow"]'), r"actuators\[1\]\.joints\[0\]: 'elbow' is not a joint"),
    (("gear_ratio = 20.0\nlower = 5.0", "gear_ratio = 2.0\nlower = 5.0"), r"actuators\[0\]\.gear_ratio = 2.0 must lie"),
    (("lower = 5.0\nupper = 80.0\n\n[[actuators]]", "lower = 5.0\n\n[[actuators]]"), r"actuators\[0\]\.upper is required"),
])
def test_bad_actuators_are_refused_naming_the_key(tmp_path, edit, match):
    """Gear ratio <= 0, unknown motor, a joint driven twice, bad bounds: ProblemFileError naming the key."""
    text = _arm_text()
    assert edit[0] in text
    with pytest.raises(ProblemFileError, match=match):
        load_problem(write_small_2r(tmp_path, text.replace(edit[0], edit[1], 1)))


def test_joule_without_a_motor_on_every_joint_is_refused(tmp_path):
    """objective.kind = "joule" with an undriven chain joint names objective.kind and the joint."""
    text = _arm_text(actuators=SHOULDER_GEAR_2R)
    with pytest.raises(ProblemFileError, match=r"objective\.kind = \"joule\" needs a motor .*joint2"):
        load_problem(write_small_2r(tmp_path, text))


def test_verify_simulates_with_armature_and_matches_the_planned_joule_energy(tmp_path):
    """A solved arm with geared motors walks through `codesign verify`: MuJoCo armature N^2 J_m, simulated
    Joule energy within 5 % of the planned."""
    text = _arm_text().replace("max_iterations = 200", "max_iterations = 30")
    path = write_small_2r(tmp_path, text)
    solve_file(path, "ipopt", out_dir=tmp_path / "out")
    report = verify_result(tmp_path / "out")
    loaded = load_result(tmp_path / "out")
    for label in ("initial", "optimised"):
        entry = report["designs"][label]
        ratios = loaded.joint_gear_ratios(label)
        assert entry["gear_ratios"] == ratios
        assert entry["armature_kg_m2"]["joint1"] == pytest.approx(ratios["joint1"] ** 2 * 1.81e-5)
        assert entry["planned_joule_energy_j"] > 0.0
        assert abs(entry["joule_relative_difference"]) < 0.05
    assert report["designs"]["initial"]["gear_ratios"] == {"joint1": 20.0, "joint2": 15.0}


def test_shipped_energy_problem_declares_six_gear_ratios_and_the_joule_objective():
    """problems/laikago_actuators_energy.toml loads: Joule objective, twelve motors, six variable gear ratios."""
    problem = load_problem(Path(__file__).resolve().parents[1] / "problems" / "laikago_actuators_energy.toml")
    assert problem.objective.kind == "joule"
    assert problem.constraints.peak_torque and problem.constraints.motor_speed
    assert sum(len(a.joints) for a in problem.actuators) == 12
    assert [a.is_variable for a in problem.actuators] == [True] * 6
