"""Tests of the contact-force component (codesign_nlp.nlp.contacts): the tip wrench (1), its derivatives, the pyramid."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from codesign_nlp.dynamics.chain import chain_frames, serial_chain_derivatives
from codesign_nlp.nlp.contacts import FRICTION_FACE_LABELS, TipWrench, friction_faces, tip_wrench
from codesign_nlp.nlp.robot import CodesignNLP
from codesign_nlp.problem.load import load_problem, load_solver_settings
from codesign_nlp.solvers.ipopt import IpoptSolver
from finite_differences import assert_jacobian_close, central_difference
from small_problems import write_reduced_legs

LEGS = Path(__file__).resolve().parents[1] / "problems" / "laikago_quasistatic_legs.toml"


@pytest.fixture(scope="module")
def leg():
    """The Laikago NLP, its front-right leg, a random leg motion and random world foot forces at 5 samples."""
    nlp = CodesignNLP(load_problem(LEGS))
    chain = nlp.tasks[0]
    rng = np.random.default_rng(3)
    q = rng.uniform(-1.0, 1.0, (5, chain.n_joints))
    forces = rng.normal(0.0, 30.0, (5, 3))
    rotations = np.stack([_rotation(rng.normal(size=3)) for _ in range(5)])
    return nlp, chain, q, forces, rotations


def _rotation(w: np.ndarray) -> np.ndarray:
    """exp([w]) by Rodrigues' formula."""
    angle = np.linalg.norm(w)
    k = w / angle
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


def test_tip_wrench_is_the_foot_force_in_link_frame(leg):
    """F_tip = (f_n, p x f_n) with f_n = R_n^T R_b^T f and p the foot in link frame {n} (eq. (1))."""
    nlp, chain, q, forces, R_b = leg
    design = nlp.design0
    frames = chain_frames(design.screws(chain.chain), q)
    wrench = tip_wrench(design, chain, q, forces, R_b)
    for j in range(len(q)):
        T = frames[j, -1]
        f_n = T[:3, :3].T @ R_b[j].T @ forces[j]
        foot_in_link = design[chain.end_effector].position  # {n} coincides with the base frame at q = 0
        np.testing.assert_allclose(wrench[j, :3], f_n, atol=1e-12)
        np.testing.assert_allclose(wrench[j, 3:], np.cross(foot_in_link, f_n), atol=1e-12)


def test_tip_wrench_derivatives_match_central_differences(leg):
    """d_force, d_q, d_eta and d_foot of TipWrench equal central differences of tip_wrench."""
    nlp, chain, q, forces, R_b = leg
    design = nlp.design0
    tip = TipWrench.at(design, chain, q, forces, R_b)
    out = serial_chain_derivatives(
        design.screws(chain.chain), nlp.rule.link_inertias(design)[list(chain.joint_indices)], q,
        np.zeros_like(q), np.zeros_like(q), np.zeros(6), None, tip.wrench,
    )
    d_q = tip.d_q(out.tip_jacobian)
    n = chain.n_joints
    for j in range(len(q)):
        wrench_of = lambda f, j=j: tip_wrench(design, chain, q[j : j + 1], f[None], R_b[j : j + 1])[0]  # noqa: E731
        assert_jacobian_close(tip.d_force[j], central_difference(wrench_of, forces[j]), 1e-8, "d_force")
        of_q = lambda qj, j=j: tip_wrench(design, chain, qj[None], forces[j : j + 1], R_b[j : j + 1])[0]  # noqa: E731
        assert_jacobian_close(d_q[j], central_difference(of_q, q[j]), 1e-7, "d_q")
        for a, name in enumerate(chain.chain + (chain.end_effector,)):
            def of_eta(eta, j=j, name=name):
                moved = design.perturbed({name: eta})
                return tip_wrench(moved, chain, q[j : j + 1], forces[j : j + 1], R_b[j : j + 1])[0]

            numeric = central_difference(of_eta, np.zeros(6))
            analytic = tip.d_eta[j][:, 6 * a : 6 * a + 6] if a < n else tip.d_foot[j]
            assert_jacobian_close(analytic, numeric, 1e-7, f"d_eta {name}", scale=np.abs(numeric).max() + 1.0)


def test_friction_rows_are_the_pyramid_faces(leg):
    """The friction rows of the NLP evaluate mu f_z -+ f_x, mu f_z -+ f_y at every stance sample, named by face."""
    nlp, *_ = leg
    rows, names = nlp.contacts.friction_rows()
    x = np.random.default_rng(0).normal(size=nlp.n_variables)
    values = rows @ x
    mu = nlp.contacts.friction_coefficient
    faces = friction_faces(mu)
    k = 0
    for chain in nlp.contacts.chains:
        for s, j in enumerate(chain.stance_samples):
            f = x[chain.force_offset + 3 * s : chain.force_offset + 3 * s + 3]
            np.testing.assert_allclose(values[k : k + 4], faces @ f, atol=1e-12)
            assert names[k : k + 4] == [f"{chain.name}.friction[{j}].{label}" for label in FRICTION_FACE_LABELS]
            k += 4
    assert k == rows.shape[0]


def test_forces_are_zero_in_swing_and_bounded_below_in_stance(leg):
    """forces() is zero at swing samples; bounds put f_z >= 0 on every stance force and nothing else on forces."""
    nlp, *_ = leg
    x = np.random.default_rng(1).normal(size=nlp.n_variables)
    lower, upper = nlp.bounds()
    for chain in nlp.tasks:
        f = nlp.forces(x, chain)
        assert np.all(f[~chain.stance] == 0.0)
        block = slice(chain.force_offset, chain.force_offset + chain.n_forces)
        np.testing.assert_array_equal(lower[block].reshape(-1, 3), np.tile([-np.inf, -np.inf, 0.0], (len(chain.stance_samples), 1)))
        assert np.all(np.isinf(upper[block]))



def test_force_jump_counts_lift_off_and_touch_down(leg):
    """The largest force jump is the largest |f(t_j) - f(t_j-1)| with swing samples at zero force."""
    nlp = leg[0]
    x = nlp.initial_guess()
    expected = 0.0
    for task in nlp.tasks:
        f = np.zeros((len(task.times), 3))
        f[task.stance_samples] = x[task.force_offset : task.force_offset + task.n_forces].reshape(-1, 3)
        expected = max(expected, float(np.linalg.norm(np.diff(f, axis=0), axis=1).max()))
    assert nlp.metrics(x)["force_jump_max_n"] == pytest.approx(expected, rel=1e-12)
    lift_off = [task for task in nlp.tasks if not task.stance.all()][0]
    last = np.flatnonzero(lift_off.stance[:-1] & ~lift_off.stance[1:])[0]
    k = list(lift_off.stance_samples).index(last)
    assert expected >= np.linalg.norm(x[lift_off.force_offset + 3 * k : lift_off.force_offset + 3 * k + 3])


@pytest.fixture(scope="module")
def ramped(tmp_path_factory):
    """The reduced Laikago gait (2 s, 31 control points) without and with a 0.5 s load ramp: (T, plain, ramped NLP)."""
    path = write_reduced_legs(tmp_path_factory.mktemp("ramp"))
    plain = CodesignNLP(load_problem(path))
    T = 0.5
    text = path.read_text().replace("centroid_weight = 10.0", f"centroid_weight = 10.0\nforce_ramp_duration = {T}")
    path.write_text(text)
    return T, plain, CodesignNLP(load_problem(path))


def _transition_jump(nlp, x) -> float:
    """Largest change of a foot's force between a lift-off or touchdown sample and its neighbours [N]."""
    jumps = [0.0]
    for chain in nlp.contacts.chains:
        f = nlp.forces(x, chain)
        for j in np.flatnonzero(chain.stance & ~np.roll(chain.stance, 1) | chain.stance & ~np.roll(chain.stance, -1)):
            for k in (j - 1, j + 1):
                if 0 <= k < len(f):
                    jumps.append(float(np.linalg.norm(f[j] - f[k])))
    return max(jumps)


def test_force_ramp_bounds_the_normal_force_and_fixes_transitions_at_zero(ramped):
    """f_z <= r W where r < 1, all three components fixed at 0 where r = 0 (no pyramid rows there)."""
    T, plain, nlp = ramped
    lower, upper = nlp.bounds()
    W = nlp.contacts.weight
    assert W == pytest.approx(9.81 * (nlp.rule.base_inertia(nlp.design0)[0]
                                      + nlp.rule.link_inertias(nlp.design0)[:, 0].sum()), rel=1e-12)
    fixed = 0
    for chain in nlp.contacts.chains:
        times = chain.times[chain.stance_samples]
        edges = np.array([t for leg, t0, t1 in nlp.gait.swings if leg == chain.name for t in (t0, t1)])
        r = np.minimum(1.0, np.abs(times[:, None] - edges[None]).min(axis=1) / T)
        block = slice(chain.force_offset, chain.force_offset + chain.n_forces)
        lo, hi = lower[block].reshape(-1, 3), upper[block].reshape(-1, 3)
        np.testing.assert_allclose(hi[:, 2], np.where(r < 1.0, r * W, np.inf), atol=1e-9)
        zero = r < 1e-12
        assert zero.sum() == 2  # one lift-off and one touchdown in the one-cycle gait
        np.testing.assert_array_equal(lo[zero], 0.0)
        np.testing.assert_array_equal(hi[zero], 0.0)
        fixed += int(zero.sum())
    rows, _ = nlp.contacts.friction_rows()
    assert rows.shape[0] == plain.contacts.friction_rows()[0].shape[0] - 4 * fixed


def test_force_ramp_keeps_the_start_and_the_iterates_below_the_ramp_and_lowers_the_jump(ramped):
    """The least-torque start and Ipopt's iterates keep f_z <= r W; the start's jump at the transitions shrinks."""
    T, plain, nlp = ramped
    x0 = nlp.initial_guess()
    lower, upper = nlp.bounds()
    assert np.all(x0 <= upper + 1e-9) and np.all(x0 >= lower - 1e-9)
    mu = nlp.contacts.friction_coefficient
    dt = nlp.tasks[0].dt
    bound = nlp.contacts.weight * dt / T * np.sqrt(1.0 + 2.0 * mu**2)  # |f| over one sample next to a transition
    assert _transition_jump(nlp, x0) <= bound + 1e-9 < _transition_jump(plain, plain.initial_guess())
    settings = dataclasses.replace(load_solver_settings(LEGS), print_level=0, max_iterations=3)
    result = IpoptSolver(settings).solve(nlp, x0)
    for chain in nlp.contacts.chains:
        f = nlp.forces(result.x, chain)
        limits = nlp.contacts.normal_force_limits(chain)
        assert np.all(f[chain.stance, 2] <= limits[chain.stance] * (1.0 + 1e-7) + 1e-9)
        assert np.all(f[limits == 0.0] == 0.0)


def test_force_rate_rows_are_the_normal_force_differences(ramped):
    """rate_rows: f_z(t_j+1) - f_z(t_j) over consecutive stance samples, limit W dt / T; no rows without a ramp."""
    T, plain, nlp = ramped
    A, names, limits = nlp.contacts.rate_rows()
    x = np.random.default_rng(2).normal(size=nlp.n_variables)
    values = A @ x
    k = 0
    for chain in nlp.contacts.chains:
        f = nlp.forces(x, chain)
        fixed = nlp.contacts.normal_force_limits(chain) == 0.0
        for j in range(len(chain.times) - 1):
            if chain.stance[j] and chain.stance[j + 1] and not (fixed[j] and fixed[j + 1]):
                assert names[k] == f"{chain.name}.force_rate[{j}]"
                assert values[k] == pytest.approx(f[j + 1, 2] - f[j, 2], abs=1e-12)
                assert limits[k] == pytest.approx(nlp.contacts.weight * chain.dt / T, rel=1e-12)
                k += 1
    assert k == len(names) == A.shape[0]
    assert plain.contacts.rate_rows()[0].shape[0] == 0
    g_names = nlp.constraint_names
    first = g_names.index(names[0])
    np.testing.assert_allclose(nlp.constraint_lower[first : first + k], -limits)
    np.testing.assert_allclose(nlp.constraint_upper[first : first + k], limits)
