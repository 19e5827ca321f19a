"""Tests of codesign_nlp.model.spatial against Pinocchio."""

import numpy as np
import pinocchio as pin
import pytest

from codesign_nlp.model import spatial

MIRROR = np.diag([1.0, -1.0, 1.0, 1.0])  # homogeneous x-z plane reflection


def _random_twist(rng):
    return rng.normal(size=6)


def _random_se3(rng):
    return spatial.exp6(rng.normal(size=6))


def test_hat3_is_the_cross_product():
    """hat3(w) x == w x x."""
    rng = np.random.default_rng(0)
    w, x = rng.normal(size=(2, 3))
    np.testing.assert_allclose(spatial.hat3(w) @ x, np.cross(w, x), atol=1e-14)


def test_exp6_and_log6_match_pinocchio():
    """exp6 equals pin.exp6 and log6 inverts it."""
    rng = np.random.default_rng(1)
    for _ in range(5):
        eta = _random_twist(rng) * 0.8
        T = spatial.exp6(eta)
        np.testing.assert_allclose(T, pin.exp6(pin.Motion(eta)).homogeneous, atol=1e-14)
        np.testing.assert_allclose(spatial.log6(T), eta, atol=1e-10)


def test_Ad_matches_pinocchio_action_and_batches():
    """Ad(T) equals pin.SE3.action, Ad_inv its inverse, both batched."""
    rng = np.random.default_rng(2)
    Ts = np.array([_random_se3(rng) for _ in range(4)])
    for T, A, Ai in zip(Ts, spatial.Ad(Ts), spatial.Ad_inv(Ts)):
        np.testing.assert_allclose(A, pin.SE3(T).action, atol=1e-12)
        np.testing.assert_allclose(Ai, np.linalg.inv(A), atol=1e-12)


def test_ad_matches_motion_cross():
    """ad(V) W equals Pinocchio's motion cross product V x W."""
    rng = np.random.default_rng(3)
    V, W = rng.normal(size=(2, 6))
    np.testing.assert_allclose(spatial.ad(V) @ W, pin.Motion(V).cross(pin.Motion(W)).vector, atol=1e-12)
    np.testing.assert_allclose(spatial.ad(V), pin.Motion(V).action, atol=1e-12)


def test_ad_wrench_is_the_transpose_action():
    """ad(V)^T F == ad_wrench(F) V == -(V x* F) (Pinocchio's force cross)."""
    rng = np.random.default_rng(4)
    V, F = rng.normal(size=(2, 6))
    lhs = spatial.ad(V).T @ F
    np.testing.assert_allclose(spatial.ad_wrench(F) @ V, lhs, atol=1e-12)
    np.testing.assert_allclose(-pin.Motion(V).cross(pin.Force(F)).vector, lhs, atol=1e-12)


def test_exp_revolute_equals_exp6_of_the_screw():
    """exp_revolute(A, theta) == exp6(A theta) for a unit-axis screw, batched."""
    rng = np.random.default_rng(5)
    z = rng.normal(size=3)
    z /= np.linalg.norm(z)
    p = rng.normal(size=3)
    A = np.concatenate([np.cross(p, z), z])
    thetas = rng.uniform(-3, 3, size=4)
    for T, theta in zip(spatial.exp_revolute(A, thetas), thetas):
        np.testing.assert_allclose(T, spatial.exp6(A * theta), atol=1e-12)


def test_screw_from_frame_of_a_translated_z_axis():
    """The screw of a frame's z axis is (p x z, z)."""
    T = np.eye(4)
    T[:3, 3] = [1.0, 2.0, 3.0]
    np.testing.assert_allclose(spatial.screw_from_frame(T), [2.0, -1.0, 0.0, 0.0, 0.0, 1.0])


@pytest.mark.parametrize("seed", [6, 7, 8])
def test_mirror_twist_conjugates_the_exponential(seed):
    """M exp(eta) M == exp(mirror_twist(eta)) for the x-z plane reflection M."""
    eta = np.random.default_rng(seed).normal(size=6)
    np.testing.assert_allclose(MIRROR @ spatial.exp6(eta) @ MIRROR, spatial.exp6(spatial.mirror_twist(eta)), atol=1e-12)


def test_swap_halves_round_trip():
    """swap_halves converts (v, w) <-> (w, v) and is its own inverse."""
    x = np.arange(12.0).reshape(2, 6)
    np.testing.assert_array_equal(spatial.swap_halves(x)[0], [3, 4, 5, 0, 1, 2])
    np.testing.assert_array_equal(spatial.swap_halves(spatial.swap_halves(x)), x)
