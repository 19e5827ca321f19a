"""Tests of codesign_nlp.problem.gait: the quasi-static crawl gait of thesis section 4.2.1."""

import numpy as np
import pytest

from codesign_nlp.exceptions import GaitError, InputShapeError
from codesign_nlp.problem.gait import LEGS, QuasiStaticGaitParameters, quasi_static_gait

# Table A.1: Laikago feet in the base frame, trunk 0.436 m above the ground.
LAIKAGO_FEET = {
    "FR": np.array([0.013, -0.118, 0.0]),
    "FL": np.array([0.013, 0.118, 0.0]),
    "RR": np.array([-0.420, -0.118, 0.0]),
    "RL": np.array([-0.420, 0.118, 0.0]),
}
FINE = QuasiStaticGaitParameters(duration=4.0, n_cycles=1, sample_step=0.005)


@pytest.fixture(scope="module")
def gait():
    """The default 8 s gait of the Laikago."""
    return quasi_static_gait(LAIKAGO_FEET)


@pytest.fixture(scope="module")
def fine_gait():
    """One 4 s cycle sampled every 5 ms, for finite differences."""
    return quasi_static_gait(LAIKAGO_FEET, FINE)


def _derivative(x, h):
    """Five-point central difference along axis 0 (interior samples only)."""
    return (-x[4:] + 8.0 * x[3:-1] - 8.0 * x[1:-3] + x[:-4]) / (12.0 * h)


def _near_swing_boundary(gait, margin):
    """(N,) True within margin [s] of any lift-off or touchdown."""
    edges = np.array([t for _, t0, t1 in gait.swings for t in (t0, t1)])
    return np.min(np.abs(gait.times[:, None] - edges[None]), axis=1) < margin


def test_default_parameters_pass_for_the_laikago(gait):
    """Default gait of Table A.1's feet: 161 samples over 8 s, margins kept."""
    params = gait.parameters
    assert (params.duration, params.shift_duration, params.swing_order) == (8.0, 0.15, ("FR", "FL", "RR", "RL"))
    assert gait.times.shape == (161,)
    assert gait.times[0] == 0.0 and gait.times[-1] == 8.0
    assert gait.trunk_position.shape == (161, 3) and gait.trunk_rotation.shape == (161, 3, 3)
    assert gait.trunk_velocity.shape == (161, 6) and gait.trunk_acceleration.shape == (161, 6)
    assert np.all(gait.com_margin() >= params.stability_margin - 1e-9)
    assert np.all(gait.zmp_margin() >= params.zmp_margin - 1e-9)


def test_time_layout_alternates_shift_and_swing_phases(gait):
    """Phases: 0.15 s shift then 0.85 s swing per 1 s slot, order FR FL RR RL twice."""
    expected = []
    for j in range(8):
        cycle, leg = j // 4 + 1, LEGS[j % 4]
        expected.append((f"shift-{cycle}-{leg}", float(j), j + 0.15))
        expected.append((f"swing-{cycle}-{leg}", j + 0.15, j + 1.0))
    assert [name for name, _, _ in gait.phases] == [name for name, _, _ in expected]
    np.testing.assert_allclose([p[1:] for p in gait.phases], [p[1:] for p in expected], atol=1e-12)


def test_one_foot_in_swing_at_a_time_in_thesis_order(gait):
    """At most one foot is off the ground; swings run FR, FL, RR, RL, twice."""
    airborne = np.array([~gait.stance[leg] for leg in LEGS])
    assert np.all(airborne.sum(axis=0) <= 1)
    sequence = [LEGS[int(np.argmax(column))] for column in airborne.T if column.any()]
    collapsed = [leg for i, leg in enumerate(sequence) if i == 0 or leg != sequence[i - 1]]
    assert collapsed == ["FR", "FL", "RR", "RL"] * 2
    assert all(np.all(gait.stance[leg][[0, -1]]) for leg in LEGS)


def test_stance_feet_do_not_move(gait):
    """Stance feet sit on the ground at their foothold with zero velocity and acceleration."""
    for leg in LEGS:
        on = gait.stance[leg]
        held = np.array([_stance_position(gait, leg, t) for t in gait.times[on]])
        np.testing.assert_allclose(gait.foot_positions[leg][on], held, atol=1e-15)
        assert np.all(gait.foot_positions[leg][on, 2] == 0.0)
        assert np.all(gait.foot_velocities[leg][on] == 0.0)
        assert np.all(gait.foot_accelerations[leg][on] == 0.0)


def _stance_position(gait, leg, t):
    """Foothold of leg at t: after its last touchdown."""
    landed = sum(1 for swing_leg, _, t1 in gait.swings if swing_leg == leg and t1 <= t + 1e-9)
    return gait.footholds[leg][landed]


def test_swing_feet_reach_step_height_and_land_step_length_ahead(fine_gait):
    """Each swing peaks at step_height mid-swing and lands step_length ahead along +x."""
    params = fine_gait.parameters
    for leg, t0, t1 in fine_gait.swings:
        i0, i1 = np.searchsorted(fine_gait.times, [t0 - 1e-9, t1 - 1e-9])
        path = fine_gait.foot_positions[leg][i0 : i1 + 1]
        assert fine_gait.stance[leg][i0] and fine_gait.stance[leg][i1]
        np.testing.assert_allclose(path[-1] - path[0], [params.step_length, 0.0, 0.0], atol=1e-12)
        assert path[:, 2].max() == pytest.approx(params.step_height, abs=1e-12)
        assert np.all(path[1:-1, 2] > 0.0)
        assert fine_gait.times[i0 + np.argmax(path[:, 2])] == pytest.approx(0.5 * (t0 + t1), abs=1e-9)


def test_velocities_and_accelerations_match_finite_differences(fine_gait):
    """Analytic trunk and foot derivatives match five-point differences of the samples."""
    h = FINE.sample_step
    g = fine_gait
    np.testing.assert_allclose(_derivative(g.trunk_position, h), g.trunk_velocity[2:-2, :3], atol=1e-6)
    np.testing.assert_allclose(_derivative(g.trunk_velocity, h), g.trunk_acceleration[2:-2], atol=1e-4)
    np.testing.assert_array_equal(g.trunk_velocity[:, 3:], 0.0)
    smooth = ~_near_swing_boundary(g, 2.5 * h)[2:-2]  # foot jerk jumps at lift-off/touchdown
    for leg in LEGS:
        velocity = _derivative(g.foot_positions[leg], h)
        acceleration = _derivative(g.foot_velocities[leg], h)
        np.testing.assert_allclose(velocity[smooth], g.foot_velocities[leg][2:-2][smooth], atol=1e-6)
        np.testing.assert_allclose(acceleration[smooth], g.foot_accelerations[leg][2:-2][smooth], atol=1e-5)


def test_trunk_motion_is_c2_and_starts_and_ends_at_rest(fine_gait):
    """Trunk accelerations have no jumps; velocity and acceleration vanish at both ends."""
    g = fine_gait
    assert np.max(np.abs(np.diff(g.trunk_acceleration[:, :3], axis=0))) < 0.1  # jerk < 20 m/s^3
    for leg in LEGS:
        assert np.max(np.abs(np.diff(g.foot_accelerations[leg], axis=0))) < 1.0
    np.testing.assert_allclose(g.trunk_velocity[[0, -1]], 0.0, atol=1e-10)
    np.testing.assert_allclose(g.trunk_acceleration[[0, -1]], 0.0, atol=1e-9)


def test_trunk_keeps_height_orientation_and_com_offset():
    """Trunk at trunk_height, identity rotation, CoM = trunk origin + com_offset."""
    params = QuasiStaticGaitParameters(com_offset=(0.02, -0.01, 0.03), trunk_height=0.42)
    g = quasi_static_gait(LAIKAGO_FEET, params)
    np.testing.assert_array_equal(g.trunk_position[:, 2], 0.42)
    np.testing.assert_array_equal(g.trunk_rotation, np.broadcast_to(np.eye(3), g.trunk_rotation.shape))
    np.testing.assert_allclose(g.com_position - g.trunk_position, np.broadcast_to([0.02, -0.01, 0.03], (161, 3)))
    assert np.all(g.com_margin() >= params.stability_margin - 1e-9)


def test_centroid_offset_moves_the_body_ahead_of_its_feet():
    """A forward centroid_offset moves the CoM forward on average, and the CoM margins still hold."""
    plain = quasi_static_gait(LAIKAGO_FEET)
    ahead = quasi_static_gait(LAIKAGO_FEET, QuasiStaticGaitParameters(centroid_offset=(0.05, 0.0)))
    assert np.mean(ahead.com_position[:, 0] - plain.com_position[:, 0]) > 0.02
    assert np.all(ahead.com_margin() >= ahead.parameters.stability_margin - 1e-9)
    np.testing.assert_allclose(ahead.foot_positions["FR"], plain.foot_positions["FR"])  # feet unchanged


def test_support_polygon_and_com_margin_helpers(gait):
    """support_polygon drops the swing foot; com_margin is the least edge distance."""
    mid_swing = 1.5  # inside swing-1-FL
    triangle = gait.support_polygon(mid_swing)
    np.testing.assert_allclose(triangle, [gait.foot_positions[leg][30, :2] for leg in ("FR", "RL", "RR")])
    assert gait.support_polygon(1.15).shape == (4, 2)  # lift-off instant: four feet
    i = 30
    p = gait.com_position[i, :2]
    edges = np.roll(triangle, -1, axis=0) - triangle
    offsets = p - triangle
    distances = (edges[:, 0] * offsets[:, 1] - edges[:, 1] * offsets[:, 0]) / np.linalg.norm(edges, axis=1)
    assert gait.com_margin()[i] == pytest.approx(distances.min(), abs=1e-12)


def test_perturbed_feet_still_keep_the_margin():
    """Randomly perturbed (fixed seed) convex footholds give a gait within the margins."""
    rng = np.random.default_rng(7)
    feet = {leg: p + np.append(rng.uniform(-0.02, 0.02, 2), 0.0) for leg, p in LAIKAGO_FEET.items()}
    g = quasi_static_gait(feet)
    assert np.all(g.com_margin() >= 0.02 - 1e-9)
    np.testing.assert_allclose(g.foot_positions["RL"][-1], feet["RL"] + [0.2, 0.0, 0.0], atol=1e-12)


@pytest.mark.parametrize(
    ("overrides", "pattern"),
    [
        ({"shift_duration": 0.0}, r"infeasible: the CoM must stay 0\.0200 m inside .* phase 'swing-1-FL' at t = 2\.000 s"),
        ({"shift_duration": 0.02}, r"infeasible: .* phase 'swing-2-FR' at t = 4\.020 s.*short by"),
        ({"stability_margin": 0.1}, r"infeasible: the CoM must stay 0\.1000 m inside .* phase 'swing-1-RL'"),
    ],
)
def test_gait_leaving_the_support_polygon_is_rejected(overrides, pattern):
    """Too short a shift or too large a margin raises GaitError naming phase, time and margin."""
    with pytest.raises(GaitError, match=pattern):
        quasi_static_gait(LAIKAGO_FEET, QuasiStaticGaitParameters(**overrides))


@pytest.mark.parametrize(
    ("overrides", "pattern"),
    [
        ({"duration": -8.0}, r"duration must be > 0"),
        ({"swing_order": ("FR", "FL", "RR", "XX")}, r"unknown leg 'XX'"),
        ({"swing_order": ("FR", "FR", "RR", "RL")}, r"exactly once"),
        ({"shift_duration": 1.0}, r"leaves no swing time"),
        ({"shift_duration": -0.1}, r"shift_duration must be >= 0"),
        ({"sample_step": 0.03}, r"not a whole multiple of sample_step"),
        ({"n_cycles": 0}, r"n_cycles must be an integer >= 1"),
        ({"step_height": float("nan")}, r"step_height must be finite"),
        ({"com_offset": (0.0, 0.0)}, r"com_offset must be 3 finite numbers"),
        ({"centroid_offset": (0.0, 0.0, 0.0)}, r"centroid_offset must be 2 finite numbers"),
        ({"centroid_offset": (float("inf"), 0.0)}, r"centroid_offset must be 2 finite numbers"),
    ],
)
def test_invalid_parameters_are_rejected(overrides, pattern):
    """Inconsistent parameters raise GaitError naming the field."""
    with pytest.raises(GaitError, match=pattern):
        QuasiStaticGaitParameters(**overrides)


def test_invalid_feet_are_rejected():
    """Unknown or missing legs, feet off the ground, bad shapes and crossed feet are rejected."""
    with pytest.raises(GaitError, match=r"unknown legs \['XX'\], missing legs \['RL'\]"):
        quasi_static_gait({**{k: v for k, v in LAIKAGO_FEET.items() if k != "RL"}, "XX": np.zeros(3)})
    with pytest.raises(GaitError, match=r"nominal_feet\['FR'\] must be on the ground"):
        quasi_static_gait({**LAIKAGO_FEET, "FR": np.array([0.013, -0.118, 0.01])})
    with pytest.raises(InputShapeError, match=r"nominal_feet\['FL'\] must be a finite \(3,\) position"):
        quasi_static_gait({**LAIKAGO_FEET, "FL": np.array([0.013, 0.118])})
    with pytest.raises(GaitError, match=r"strictly convex quadrilateral"):
        quasi_static_gait({**LAIKAGO_FEET, "FR": LAIKAGO_FEET["FL"], "FL": LAIKAGO_FEET["FR"]})


def test_force_ramp_is_zero_at_transitions_and_linear_up_to_one():
    """Gait.force_ramp is min(1, d / T) with d the time to the leg's nearest lift-off or touchdown; ones without T."""
    T = 0.2
    ramped = quasi_static_gait(LAIKAGO_FEET, QuasiStaticGaitParameters(duration=2.0, n_cycles=1, force_ramp_duration=T))
    for leg in LEGS:
        edges = np.array([t for name, t0, t1 in ramped.swings if name == leg for t in (t0, t1)])
        distance = np.min(np.abs(ramped.times[:, None] - edges[None]), axis=1)
        r = ramped.force_ramp(leg)
        np.testing.assert_allclose(r, np.minimum(1.0, distance / T), atol=1e-9)
        assert np.all(r[np.isin(np.round(ramped.times, 9), np.round(edges, 9))] == 0.0)
    plain = quasi_static_gait(LAIKAGO_FEET, QuasiStaticGaitParameters(duration=2.0, n_cycles=1))
    assert all(np.all(plain.force_ramp(leg) == 1.0) for leg in LEGS)


def test_a_negative_force_ramp_duration_is_refused():
    """force_ramp_duration < 0 is a GaitError naming it."""
    with pytest.raises(GaitError, match="force_ramp_duration"):
        QuasiStaticGaitParameters(force_ramp_duration=-0.1)
