"""Tests of codesign_nlp.problem.trajectories: circles, regular polygons, CSV files, SE(3) path files, time laws."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from finite_differences import directional_difference

from codesign_nlp.exceptions import CodesignError, InputShapeError, TrajectoryError
from codesign_nlp.problem.trajectories import (
    circle_trajectory,
    csv_trajectory,
    helix_trajectory,
    line_trajectory,
    plane_basis,
    polygon_trajectory,
    polygon_vertices,
    pose_path_positions,
    pose_path_rotations,
    read_pose_csv,
    smootherstep,
    waypoint_trajectory,
)

DURATION = 4.0
TIMES = np.arange(81) * 0.05
CENTER = np.array([0.0, 2.0, 0.0])


def _angles(points: np.ndarray, center: np.ndarray) -> np.ndarray:
    """Unwrapped polar angles of planar (x-y) points about a centre."""
    d = points - center
    return np.unwrap(np.arctan2(d[:, 1], d[:, 0]))


def _derivative(f, t: np.ndarray, h: float = 1e-4) -> np.ndarray:
    """Central finite difference of a function of the times."""
    return directional_difference(f, t, np.ones_like(t), h)


# ------------------------------------------------------------------ helpers
def test_smootherstep_rest_to_rest():
    """smootherstep goes 0 -> 1 with zero velocity, acceleration and jerk at both ends."""
    assert smootherstep(0.0) == 0.0 and smootherstep(1.0) == 1.0
    # s(h) and 1 - s(1 - h) are 35 h^4 + O(h^5): the first three derivatives vanish at both ends.
    for h in (1e-2, 1e-3):
        assert np.isclose(smootherstep(h) / h**4, 35.0, rtol=0.03)
        assert np.isclose((1.0 - smootherstep(1.0 - h)) / h**4, 35.0, rtol=0.03)
    x = np.linspace(0.0, 1.0, 101)
    assert np.all(np.diff(smootherstep(x)) >= 0.0)
    assert np.isclose(smootherstep(0.5), 0.5)


def test_plane_basis_default_and_tilted():
    """plane_basis gives x, y for the z normal and a right-handed frame for any normal."""
    u, v = plane_basis([0.0, 0.0, 1.0])
    np.testing.assert_allclose(u, [1, 0, 0])
    np.testing.assert_allclose(v, [0, 1, 0])
    rng = np.random.default_rng(0)
    for _ in range(5):
        n = rng.normal(size=3)
        u, v = plane_basis(n)
        n = n / np.linalg.norm(n)
        R = np.column_stack([u, v, n])
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
        assert np.isclose(np.linalg.det(R), 1.0)
    u, _ = plane_basis([2.0, 0.0, 0.0])  # normal along x: reference axis is the projected y axis
    np.testing.assert_allclose(u, [0, 1, 0])


# ------------------------------------------------------------------- circle
def test_circle_points_lie_on_circle():
    """Every sample lies on the circle of the given diameter, in its plane."""
    p = circle_trajectory(TIMES, center=CENTER, diameter=1.0, duration=DURATION)
    assert p.shape == (81, 3)
    np.testing.assert_allclose(np.linalg.norm(p - CENTER, axis=1), 0.5, atol=1e-12)
    np.testing.assert_allclose(p[:, 2], 0.0, atol=1e-12)
    np.testing.assert_allclose(p[0], p[-1], atol=1e-12)


def test_circle_tilted_plane():
    """With a tilted normal the points are in the normal's plane at the radius."""
    normal = np.array([1.0, -2.0, 0.5])
    p = circle_trajectory(TIMES, center=CENTER, diameter=0.8, duration=DURATION, normal=normal)
    n = normal / np.linalg.norm(normal)
    np.testing.assert_allclose((p - CENTER) @ n, 0.0, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(p - CENTER, axis=1), 0.4, atol=1e-12)


def test_circle_start_angle_and_direction():
    """start_angle places the first point from +x; ccw increases the angle, cw decreases it."""
    p = circle_trajectory(TIMES, center=CENTER, diameter=1.0, duration=DURATION)
    np.testing.assert_allclose(p[0], CENTER + [0.5, 0.0, 0.0], atol=1e-12)
    p = circle_trajectory(TIMES, center=CENTER, diameter=1.0, duration=DURATION, start_angle=np.pi / 2)
    np.testing.assert_allclose(p[0], CENTER + [0.0, 0.5, 0.0], atol=1e-12)
    ccw = _angles(circle_trajectory(TIMES, center=CENTER, diameter=1.0, duration=DURATION), CENTER)
    cw = _angles(circle_trajectory(TIMES, center=CENTER, diameter=1.0, duration=DURATION, direction="cw"), CENTER)
    assert np.all(np.diff(ccw) > 0) and np.isclose(ccw[-1] - ccw[0], 2 * np.pi)
    assert np.all(np.diff(cw) < 0) and np.isclose(cw[-1] - cw[0], -2 * np.pi)


def test_circle_uniform_speed_and_smooth_rest():
    """uniform: constant angular step; smooth: zero velocity at t = 0 and t = duration."""
    angles = _angles(circle_trajectory(TIMES, center=CENTER, diameter=1.0, duration=DURATION), CENTER)
    np.testing.assert_allclose(np.diff(angles), 2 * np.pi * 0.05 / DURATION, atol=1e-12)

    def smooth(t):
        return circle_trajectory(
            np.clip(t, 0.0, DURATION), center=CENTER, diameter=1.0, duration=DURATION, time_law="smooth"
        )

    for t in (1e-4, DURATION - 1e-4):
        assert np.linalg.norm(_derivative(smooth, np.array([t]))) < 1e-9
    assert np.linalg.norm(_derivative(smooth, np.array([DURATION / 2]))) > 1.0  # moves in between


def test_circle_invalid_values():
    """A negative diameter, unknown direction or times past the duration raise TrajectoryError."""
    with pytest.raises(TrajectoryError, match="diameter must be > 0"):
        circle_trajectory(TIMES, center=CENTER, diameter=-1.0, duration=DURATION)
    with pytest.raises(TrajectoryError, match="direction must be one of"):
        circle_trajectory(TIMES, center=CENTER, diameter=1.0, duration=DURATION, direction="left")
    with pytest.raises(TrajectoryError, match=r"times must lie in \[0, duration"):
        circle_trajectory(TIMES, center=CENTER, diameter=1.0, duration=2.0)
    with pytest.raises(InputShapeError, match="center must be a 3-vector"):
        circle_trajectory(TIMES, center=[0.0, 1.0], diameter=1.0, duration=DURATION)
    assert issubclass(TrajectoryError, CodesignError)


# ----------------------------------------------------------------- polygons
@pytest.mark.parametrize("sides", [3, 4, 6])
def test_polygon_vertex_distances(sides):
    """Vertices are at the circumradius from the centre and one side apart."""
    v = polygon_vertices(center=CENTER, side_length=1.0, sides=sides)
    radius = 1.0 / (2.0 * np.sin(np.pi / sides))
    np.testing.assert_allclose(np.linalg.norm(v - CENTER, axis=1), radius, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(np.roll(v, -1, axis=0) - v, axis=1), 1.0, atol=1e-12)
    np.testing.assert_allclose(v.mean(axis=0), CENTER, atol=1e-12)


def test_polygon_rotation_and_direction():
    """rotation places the first vertex; ccw/cw set the visiting order."""
    v = polygon_vertices(center=CENTER, side_length=1.0, sides=3, rotation=np.pi / 2)
    np.testing.assert_allclose(v[0], CENTER + [0.0, 1.0 / np.sqrt(3.0), 0.0], atol=1e-12)
    square = polygon_vertices(center=CENTER, side_length=1.0, sides=4, rotation=np.pi / 4)
    np.testing.assert_allclose(square[0], CENTER + [0.5, 0.5, 0.0], atol=1e-12)
    np.testing.assert_allclose(square[1], CENTER + [-0.5, 0.5, 0.0], atol=1e-12)
    cw = polygon_vertices(center=CENTER, side_length=1.0, sides=4, rotation=np.pi / 4, direction="cw")
    np.testing.assert_allclose(cw[1], CENTER + [0.5, -0.5, 0.0], atol=1e-12)


@pytest.mark.parametrize("time_law", ["uniform", "smooth"])
def test_polygon_passes_vertices_on_edges(time_law):
    """The path is at vertex k at t = k T / n and always on the polygon's edges."""
    sides = 4
    v = polygon_vertices(center=CENTER, side_length=1.0, sides=sides, rotation=np.pi / 4)
    p = polygon_trajectory(
        TIMES, center=CENTER, side_length=1.0, sides=sides, duration=DURATION, rotation=np.pi / 4, time_law=time_law
    )
    assert p.shape == (81, 3)
    for k in range(sides + 1):
        j = int(round(k * DURATION / sides / 0.05))
        np.testing.assert_allclose(p[j], v[k % sides], atol=1e-12)
    # An axis-aligned square: every point has |x| = 0.5 or |y - 2| = 0.5, and lies inside.
    d = np.abs(p - CENTER)
    assert np.all(np.isclose(d[:, 0], 0.5) | np.isclose(d[:, 1], 0.5))
    assert np.all(d[:, :2] <= 0.5 + 1e-12)


def test_polygon_uniform_speed():
    """uniform: the path length per step is perimeter * step / duration."""
    p = polygon_trajectory(TIMES, center=CENTER, side_length=1.0, sides=4, duration=DURATION, time_law="uniform")
    steps = np.linalg.norm(np.diff(p, axis=0), axis=1)
    # Steps that do not cut a corner have the nominal length.
    assert np.isclose(np.median(steps), 4.0 * 0.05 / DURATION)
    assert steps.max() <= 4.0 * 0.05 / DURATION + 1e-12


@pytest.mark.parametrize("sides", [3, 4])
def test_polygon_smooth_zero_velocity_at_vertices(sides):
    """smooth: finite-difference velocity vanishes at every vertex, not between them."""

    def path(t):
        return polygon_trajectory(
            np.clip(t, 0.0, DURATION), center=CENTER, side_length=1.0, sides=sides, duration=DURATION
        )

    edge_time = DURATION / sides
    for k in range(sides + 1):
        t = np.array([min(max(k * edge_time, 1e-4), DURATION - 1e-4)])
        assert np.linalg.norm(_derivative(path, t)) < 1e-9
    middle = np.array([0.5 * edge_time])
    assert np.linalg.norm(_derivative(path, middle)) > 0.5


def test_polygon_invalid_sides():
    """Fewer than 3 sides raise TrajectoryError."""
    with pytest.raises(TrajectoryError, match="sides must be an integer >= 3"):
        polygon_vertices(center=CENTER, side_length=1.0, sides=2)
    with pytest.raises(TrajectoryError, match="side_length must be > 0"):
        polygon_vertices(center=CENTER, side_length=0.0, sides=3)


# ---------------------------------------------------------------------- csv
def test_csv_exact_and_interpolated(tmp_path):
    """File rows are reproduced at their times and interpolated linearly between them."""
    path = tmp_path / "path.csv"
    path.write_text("# a comment\nt, x, y, z\n0.0, 0.0, 1.0, 0.0\n1.0, 1.0, 3.0, 0.0\n2.0, 1.0, 3.0, 2.0\n")
    p = csv_trajectory(np.array([0.0, 0.5, 1.0, 1.25, 2.0]), path)
    np.testing.assert_allclose(
        p, [[0, 1, 0], [0.5, 2.0, 0], [1, 3, 0], [1, 3, 0.5], [1, 3, 2]], atol=1e-12
    )


def test_csv_errors(tmp_path):
    """A bad header, a non-numeric cell or samples outside the file's times raise TrajectoryError."""
    path = tmp_path / "bad.csv"
    path.write_text("time,x,y,z\n0,0,0,0\n1,1,1,1\n")
    with pytest.raises(TrajectoryError, match="header t,x,y,z"):
        csv_trajectory(np.array([0.0]), path)
    path.write_text("t,x,y,z\n0,0,0,0\n1,one,1,1\n")
    with pytest.raises(TrajectoryError, match="line 3"):
        csv_trajectory(np.array([0.0]), path)
    path.write_text("t,x,y,z\n0,0,0,0\n1,1,1,1\n")
    with pytest.raises(TrajectoryError, match=r"covers t in \[0.0, 1.0\]"):
        csv_trajectory(np.array([0.0, 2.0]), path)
    path.write_text("t,x,y,z\n0,0,0,0\n0,1,1,1\n")
    with pytest.raises(TrajectoryError, match="strictly increasing"):
        csv_trajectory(np.array([0.0]), path)
    with pytest.raises(TrajectoryError, match="cannot read"):
        csv_trajectory(np.array([0.0]), tmp_path / "missing.csv")


# -------------------------------------------------------------- SE(3) paths
_POSE_HEADER = "t,x,y,z,qw,qx,qy,qz\n"


def test_pose_csv_reproduces_rows_and_interpolates_smoothly(tmp_path):
    """Rows (quaternions [w, x, y, z]) are reproduced at their times; between them the rotation of a constant-rate
    turn about one axis is that turn, and positions on a cubic in time are that cubic."""
    times = np.linspace(0.0, 2.0, 9)
    axis = np.array([1.0, 2.0, -2.0]) / 3.0
    lines = []
    for t in times:
        x, y, z, w = pin.Quaternion(pin.exp3(0.7 * t * axis)).coeffs()
        lines.append(f"{t},{t**3},{1 - t},{2 * t**2},{w:.15f},{x:.15f},{y:.15f},{z:.15f}")
    path = tmp_path / "pose.csv"
    path.write_text("# a comment\n t , x , y , z , qw , qx , qy , qz\n" + "\n".join(lines) + "\n")
    file_times, positions, quaternions = read_pose_csv(path)
    assert np.allclose(np.linalg.norm(quaternions, axis=1), 1.0, atol=1e-15)
    R = pose_path_rotations(file_times, file_times, quaternions)
    assert np.allclose(R, [pin.exp3(0.7 * t * axis) for t in times], atol=1e-12)
    between = np.array([0.1, 0.77, 1.3, 1.95])
    assert np.allclose(pose_path_rotations(between, file_times, quaternions),
                       [pin.exp3(0.7 * t * axis) for t in between], atol=1e-9)
    p = pose_path_positions(between, file_times, positions)
    assert np.allclose(p, np.column_stack([between**3, 1 - between, 2 * between**2]), atol=1e-12)


@pytest.mark.parametrize(
    "rows, match",
    [
        ("0,0,0,0,1,0,0,0\n1,0,0,0,0.9,0,0,0\n", r"quaternion \[qw, qx, qy, qz\] on line 3 \(data row 2, t = 1.0 s\) has norm 0.9,"),
        ("0,0,0,0,1,0,0,0\n0,0,0,0,1,0,0,0\n", r"strictly increasing, but line 3 has t = 0.0 s after 0.0 s"),
        ("0,0,0,0,1,0,0,0\n1,0,0,0,1,0,0\n", r"line 3 has 7 columns, expected 8 \(t,x,y,z,qw,qx,qy,qz\)"),
        ("0,0,0,0,1,0,0,0\n", "at least 2 rows"),
    ],
)
def test_pose_csv_errors_name_the_line(tmp_path, rows, match):
    """A non-unit quaternion, times not increasing, a wrong column count or one row raise TrajectoryError."""
    path = tmp_path / "pose.csv"
    path.write_text(_POSE_HEADER + rows)
    with pytest.raises(TrajectoryError, match=match):
        read_pose_csv(path)


def test_pose_csv_needs_its_header_and_file(tmp_path):
    """A position-only header or a missing file raise TrajectoryError; samples outside the file's times too."""
    path = tmp_path / "pose.csv"
    path.write_text("t,x,y,z\n0,0,0,0\n1,0,0,0\n")
    with pytest.raises(TrajectoryError, match="header t,x,y,z,qw,qx,qy,qz"):
        read_pose_csv(path)
    with pytest.raises(TrajectoryError, match="cannot read"):
        read_pose_csv(tmp_path / "missing.csv")
    path.write_text(_POSE_HEADER + "0,0,0,0,1,0,0,0\n1,0,0,0,1,0,0,0\n")
    file_times, _, quaternions = read_pose_csv(path)
    with pytest.raises(TrajectoryError, match=r"covers t in \[0.0, 1.0\]"):
        pose_path_rotations(np.array([0.0, 1.5]), file_times, quaternions)


# ------------------------------------------------------------------ 3-D paths
def test_helix_radius_rise_and_turns():
    """A helix keeps its radius about the axis, rises linearly in time (uniform law) and makes its turns."""
    axis = np.array([0.0, 1.0, 1.0]) / np.sqrt(2.0)
    center = np.array([0.1, 0.2, 0.3])
    times = np.linspace(0.0, DURATION, 401)
    p = helix_trajectory(times, center=center, radius=0.2, height=0.3, turns=2.0, duration=DURATION, axis=axis)
    d = p - center
    along = d @ axis
    np.testing.assert_allclose(along, 0.3 * times / DURATION, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(d - along[:, None] * axis, axis=1), 0.2, atol=1e-12)
    u, v = plane_basis(axis)
    angle = np.unwrap(np.arctan2(d @ v, d @ u))
    assert angle[-1] - angle[0] == pytest.approx(2 * 2 * np.pi, abs=1e-9)
    speed = np.linalg.norm(np.gradient(p, times, axis=0), axis=1)
    assert np.ptp(speed[2:-2]) < 1e-3 * speed.mean()


def test_helix_smooth_law_starts_and_ends_at_rest():
    """With time_law = "smooth" the helix's velocity vanishes at both ends."""
    f = lambda t: helix_trajectory(t, center=CENTER, radius=0.3, height=0.5, turns=1.5, duration=DURATION,  # noqa: E731
                                   time_law="smooth")
    ends = np.array([1e-3, DURATION - 1e-3])
    assert np.abs(_derivative(f, ends, 1e-4)).max() < 1e-6


def test_line_is_rest_to_rest_between_its_end_points():
    """A line starts and ends at its points, at rest, and stays on the segment."""
    a, b = np.array([0.4, -0.2, 0.5]), np.array([0.6, 0.3, 0.2])
    f = lambda t: line_trajectory(t, start=a, end=b, duration=DURATION)  # noqa: E731
    p = f(TIMES)
    np.testing.assert_allclose(p[0], a, atol=1e-15)
    np.testing.assert_allclose(p[-1], b, atol=1e-15)
    s = (p - a) @ (b - a) / ((b - a) @ (b - a))
    np.testing.assert_allclose(p, a + s[:, None] * (b - a), atol=1e-14)
    assert np.all(np.diff(s) >= -1e-15)
    assert np.abs(_derivative(f, np.array([1e-3, DURATION - 1e-3]), 1e-4)).max() < 1e-7


def test_waypoints_pass_through_their_points_at_rest_at_the_ends():
    """The waypoint path passes every point at its time, is C1 inside, and is at rest at both ends."""
    points = [[0.5, 0.0, 0.3], [0.5, 0.2, 0.5], [0.3, 0.3, 0.5], [0.3, 0.3, 0.2]]
    point_times = [0.0, 1.0, 2.5, DURATION]
    f = lambda t: waypoint_trajectory(t, points=points, point_times=point_times, duration=DURATION)  # noqa: E731
    np.testing.assert_allclose(f(np.array(point_times)), points, atol=1e-12)
    assert np.abs(_derivative(f, np.array([1e-4, DURATION - 1e-4]), 1e-5)).max() < 1e-3
    inside = np.array([1.0, 2.5])
    left, right = _derivative(f, inside - 1e-3, 1e-5), _derivative(f, inside + 1e-3, 1e-5)
    np.testing.assert_allclose(left, right, atol=1e-2)


@pytest.mark.parametrize(
    ("points", "point_times", "match"),
    [
        ([[0, 0, 0]], [0.0], "at least 2 points"),
        ([[0, 0, 0], [1, 0, 0], [1, 1, 0]], [0.0, 3.0, 2.0], r"strictly increasing, but point_times\[2\] = 2.0"),
        ([[0, 0, 0], [1, 0, 0]], [0.5, DURATION], "start at 0 and end at the duration"),
        ([[0, 0, 0], [1, 0, 0]], [0.0, 3.0], "start at 0 and end at the duration"),
    ],
)
def test_waypoints_refuse_bad_times(points, point_times, match):
    """Too few waypoints, times out of order, not from 0 to the duration: a TrajectoryError saying which."""
    with pytest.raises(TrajectoryError, match=match):
        waypoint_trajectory(TIMES, points=points, point_times=point_times, duration=DURATION)


def test_helix_refuses_non_positive_radius_and_turns():
    """A helix with radius <= 0 or turns <= 0 is a TrajectoryError naming the parameter."""
    with pytest.raises(TrajectoryError, match="radius must be > 0"):
        helix_trajectory(TIMES, center=CENTER, radius=0.0, height=0.1, turns=1.0, duration=DURATION)
    with pytest.raises(TrajectoryError, match="turns must be > 0"):
        helix_trajectory(TIMES, center=CENTER, radius=0.1, height=0.1, turns=-1.0, duration=DURATION)
