"""Task trajectories: desired end-effector positions at the sample times.

Pure functions of the sample times and the shape parameters; the problem
file's ``[tasks.trajectory]`` tables (see ``docs/problem-files.md``) call them.
Every function returns an ``(N, 3)`` array of positions [m] in the frame the
shape parameters are given in (the robot's base frame for the problem files).
An SE(3) path file (``kind = "pose_csv"``) also gives rotations:
:func:`read_pose_csv` reads its rows (quaternions ``[w, x, y, z]``),
:func:`pose_path_positions` and :func:`pose_path_rotations` interpolate them
(C2 cubic spline; C2 spline on SO(3), ``scipy.spatial.transform.RotationSpline``).

Plane of a shape
    A planar shape lies in the plane through ``center`` with unit normal
    ``n = normal / |normal|``. Its in-plane axes are :func:`plane_basis`:
    the reference axis ``u`` is the world x axis projected onto the plane
    (the world y axis if the normal is parallel to x), and ``v = n x u``.
    For the default normal ``(0, 0, 1)``, ``u = x`` and ``v = y``. Angles
    (``start_angle`` of a circle, ``rotation`` of a polygon's first vertex)
    are measured from ``u`` towards ``v``; ``direction = "ccw"`` moves
    counter-clockwise about ``n`` (right-hand rule: from ``u`` towards
    ``v``), ``"cw"`` the other way.

Time laws
    A closed shape is traversed exactly once in ``[0, duration]``, starting
    and ending at its first point.

    * ``"uniform"``: constant speed along the path (arc length proportional
      to time).
    * ``"smooth"``: for a circle, the angle follows ``start + 2 pi s(t/T)``
      with the degree-7 smootherstep :func:`smootherstep` over the whole
      period (rest to rest); for a polygon, every edge is traversed rest to
      rest in ``duration / sides`` with the same ``s``, so velocity,
      acceleration and jerk are zero at every vertex. A corner taken at
      constant speed makes the velocity jump, so the joint acceleration is
      a Dirac at the corner, which a C2 (cubic) joint spline cannot follow;
      the smooth law makes the path C3 in time.

SciPy's interpolation and rotation modules are imported by the functions
that use them (waypoints and path files): ``scipy.interpolate`` imports
``scipy.special`` and ``scipy.optimize``, ~0.3 s of the start-up of every
command, which the shapes do not need.
"""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Sequence

import numpy as np

from codesign_nlp.exceptions import InputShapeError, TrajectoryError

__all__ = [
    "DIRECTIONS",
    "POSE_CSV_HEADER",
    "POSITION_CSV_HEADER",
    "TIME_LAWS",
    "UNIT_QUATERNION_TOLERANCE",
    "circle_trajectory",
    "csv_trajectory",
    "helix_trajectory",
    "line_trajectory",
    "plane_basis",
    "polygon_trajectory",
    "polygon_vertices",
    "pose_path_positions",
    "pose_path_rotations",
    "read_pose_csv",
    "smootherstep",
    "waypoint_trajectory",
]

DIRECTIONS = ("ccw", "cw")
TIME_LAWS = ("uniform", "smooth")
POSITION_CSV_HEADER = ("t", "x", "y", "z")
"""Header of a ``kind = "csv"`` position file (time [s], position [m])."""
POSE_CSV_HEADER = ("t", "x", "y", "z", "qw", "qx", "qy", "qz")
"""Header of a ``kind = "pose_csv"`` SE(3) path file (time [s], position [m], quaternion [w, x, y, z])."""
UNIT_QUATERNION_TOLERANCE = 1e-6
"""Largest ``| |q| - 1 |`` of a quaternion read from a file (as ``[tasks.orientation] quaternion``)."""
_TIME_TOLERANCE = 1e-9  # [s]: sample times this far outside [0, duration] are clipped


# --------------------------------------------------------------------- helpers
def smootherstep(x: np.ndarray) -> np.ndarray:
    """Degree-7 rest-to-rest profile ``s(x) = 35x^4 - 84x^5 + 70x^6 - 20x^7``.

    ``s(0) = 0``, ``s(1) = 1``, and the first three derivatives (velocity,
    acceleration, jerk) vanish at both ends.

    Args:
        x: Normalised time(s) in [0, 1] (values outside are clipped).

    Returns:
        s(x), same shape as ``x``, in [0, 1].
    """
    x = np.clip(np.asarray(x, dtype=float), 0.0, 1.0)
    return x**4 * (35.0 + x * (-84.0 + x * (70.0 - 20.0 * x)))


def plane_basis(normal: Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
    """In-plane reference axes ``(u, v)`` of the plane with the given normal.

    ``u`` is the world x axis projected onto the plane and normalised (the
    world y axis if the normal is parallel to x); ``v = n x u``, so that
    ``(u, v, n)`` is a right-handed orthonormal frame. The same rule chooses
    the x axis of a problem-file frame given by its ``z_axis``.

    Args:
        normal: (3,) non-zero normal (any length).

    Returns:
        ``(u, v)``, two (3,) unit vectors.

    Raises:
        InputShapeError: not a finite 3-vector.
        TrajectoryError: a zero normal.
    """
    n = _vector3(normal, "normal")
    norm = np.linalg.norm(n)
    if norm < 1e-12:
        raise TrajectoryError("normal must be a non-zero vector, got [0, 0, 0]")
    n = n / norm
    for guess in (np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0])):
        u = guess - n * (guess @ n)
        if np.linalg.norm(u) > 1e-6:
            break
    u = u / np.linalg.norm(u)
    return u, np.cross(n, u)


def _vector3(value: Sequence[float], name: str) -> np.ndarray:
    v = np.asarray(value, dtype=float)
    if v.shape != (3,):
        raise InputShapeError(f"{name} must be a 3-vector, got shape {v.shape}")
    if not np.all(np.isfinite(v)):
        raise InputShapeError(f"{name} holds NaN or inf")
    return v


def _positive(value: float, name: str, unit: str) -> float:
    value = float(value)
    if not np.isfinite(value) or value <= 0.0:
        raise TrajectoryError(f"{name} must be > 0 [{unit}], got {value!r}")
    return value


def _choice(value: str, name: str, choices: Sequence[str]) -> str:
    if value not in choices:
        raise TrajectoryError(f"{name} must be one of {list(choices)}, got {value!r}")
    return value


def _normalised_times(times: np.ndarray, duration: float) -> np.ndarray:
    """Check the sample times and return ``t / duration`` in [0, 1]."""
    duration = _positive(duration, "duration", "s")
    t = np.asarray(times, dtype=float)
    if t.ndim != 1:
        raise InputShapeError(f"times must be a 1-D array [s], got shape {t.shape}")
    if not np.all(np.isfinite(t)):
        raise InputShapeError("times hold NaN or inf")
    if t.size and (t.min() < -_TIME_TOLERANCE or t.max() > duration + _TIME_TOLERANCE):
        raise TrajectoryError(f"times must lie in [0, duration = {duration}] s, got [{t.min()}, {t.max()}]")
    return np.clip(t, 0.0, duration) / duration


# ---------------------------------------------------------------------- shapes
def circle_trajectory(
    times: np.ndarray,
    *,
    center: Sequence[float],
    diameter: float,
    duration: float,
    normal: Sequence[float] = (0.0, 0.0, 1.0),
    start_angle: float = 0.0,
    direction: str = "ccw",
    time_law: str = "uniform",
) -> np.ndarray:
    """Points of a circle traversed once in ``[0, duration]``.

    ``p(t) = center + r (cos phi(t) u + sin phi(t) v)`` with ``r = diameter / 2``,
    ``(u, v) = plane_basis(normal)`` and ``phi(t) = start_angle +/- 2 pi s(t)``
    (``+`` for ``"ccw"`` about the normal), ``s(t) = t / duration``
    (``"uniform"``) or ``smootherstep(t / duration)`` (``"smooth"``).

    Args:
        times: (N,) sample times in [0, duration] [s].
        center: (3,) centre [m].
        diameter: Diameter > 0 [m].
        duration: Time of one revolution > 0 [s].
        normal: (3,) plane normal (normalised here).
        start_angle: Angle of the point at t = 0, from ``u`` towards ``v`` [rad].
        direction: ``"ccw"`` or ``"cw"`` about the normal.
        time_law: ``"uniform"`` or ``"smooth"``.

    Returns:
        (N, 3) positions [m].

    Raises:
        InputShapeError: badly shaped or non-finite arrays.
        TrajectoryError: a non-positive diameter or duration, times outside
            [0, duration], an unknown direction or time law.
    """
    radius = 0.5 * _positive(diameter, "diameter", "m")
    return helix_trajectory(
        times, center=center, radius=radius, height=0.0, turns=1.0, duration=duration, axis=normal,
        start_angle=start_angle, direction=direction, time_law=time_law,
    )


def polygon_vertices(
    *,
    center: Sequence[float],
    side_length: float,
    sides: int,
    normal: Sequence[float] = (0.0, 0.0, 1.0),
    rotation: float = 0.0,
    direction: str = "ccw",
) -> np.ndarray:
    """Vertices of a regular polygon, in the order they are visited.

    Vertex k is at ``center + R (cos a_k u + sin a_k v)`` with circumradius
    ``R = side_length / (2 sin(pi / sides))`` and
    ``a_k = rotation +/- 2 pi k / sides`` (``+`` for ``"ccw"``). ``center`` is
    the centroid (= circumcentre).

    Args:
        center: (3,) centroid [m].
        side_length: Edge length > 0 [m].
        sides: Number of edges >= 3 (3 = equilateral triangle, 4 = square).
        normal: (3,) plane normal.
        rotation: Angle of the first vertex from ``u`` towards ``v`` [rad].
        direction: ``"ccw"`` or ``"cw"`` about the normal.

    Returns:
        (sides, 3) vertices [m].

    Raises:
        TrajectoryError: fewer than 3 sides, a non-positive side length, an
            unknown direction.
    """
    if isinstance(sides, bool) or int(sides) != sides or sides < 3:
        raise TrajectoryError(f"sides must be an integer >= 3, got {sides!r}")
    sides = int(sides)
    c = _vector3(center, "center")
    radius = _positive(side_length, "side_length", "m") / (2.0 * np.sin(np.pi / sides))
    u, v = plane_basis(normal)
    sign = 1.0 if _choice(direction, "direction", DIRECTIONS) == "ccw" else -1.0
    a = float(rotation) + sign * 2.0 * np.pi * np.arange(sides) / sides
    return c + radius * (np.cos(a)[:, None] * u + np.sin(a)[:, None] * v)


def polygon_trajectory(
    times: np.ndarray,
    *,
    center: Sequence[float],
    side_length: float,
    sides: int,
    duration: float,
    normal: Sequence[float] = (0.0, 0.0, 1.0),
    rotation: float = 0.0,
    direction: str = "ccw",
    time_law: str = "smooth",
) -> np.ndarray:
    """Points of a regular polygon traversed once in ``[0, duration]``.

    The path starts at the first vertex of :func:`polygon_vertices`, visits
    the others in order and returns to the first. ``"uniform"``: constant
    speed ``sides * side_length / duration`` [m/s]. ``"smooth"``: every edge
    takes ``duration / sides`` and is traversed rest to rest with
    :func:`smootherstep` (zero velocity, acceleration and jerk at every
    vertex).

    Args:
        times: (N,) sample times in [0, duration] [s].
        center: (3,) centroid [m].
        side_length: Edge length > 0 [m].
        sides: Number of edges >= 3.
        duration: Time of one lap > 0 [s].
        normal: (3,) plane normal.
        rotation: Angle of the first vertex from ``u`` towards ``v`` [rad].
        direction: ``"ccw"`` or ``"cw"`` about the normal.
        time_law: ``"uniform"`` or ``"smooth"``.

    Returns:
        (N, 3) positions [m].

    Raises:
        InputShapeError: badly shaped or non-finite arrays.
        TrajectoryError: invalid values (see :func:`polygon_vertices`), times
            outside [0, duration], an unknown time law.
    """
    vertices = polygon_vertices(
        center=center, side_length=side_length, sides=sides, normal=normal, rotation=rotation, direction=direction
    )
    n = len(vertices)
    law = _choice(time_law, "time_law", TIME_LAWS)
    x = _normalised_times(times, duration) * n  # edge coordinate in [0, n]
    edge = np.minimum(np.floor(x).astype(int), n - 1)
    fraction = x - edge
    if law == "smooth":
        fraction = smootherstep(fraction)
    start = vertices[edge]
    end = vertices[(edge + 1) % n]
    return start + fraction[:, None] * (end - start)


def helix_trajectory(
    times: np.ndarray,
    *,
    center: Sequence[float],
    radius: float,
    height: float,
    turns: float,
    duration: float,
    axis: Sequence[float] = (0.0, 0.0, 1.0),
    start_angle: float = 0.0,
    direction: str = "ccw",
    time_law: str = "uniform",
) -> np.ndarray:
    """Points of a helix about ``axis`` climbing ``height`` in ``turns`` revolutions over ``[0, duration]``.

    ``p(t) = center + r (cos phi u + sin phi v) + height s(t) n`` with
    ``n = axis / |axis|``, ``(u, v) = plane_basis(n)``, ``phi = start_angle
    +/- 2 pi turns s(t)`` (``+`` for ``"ccw"`` about n) and ``s(t) = t /
    duration`` (``"uniform"``: constant speed) or ``smootherstep(t / duration)``
    (``"smooth"``: rest to rest).

    Args:
        times: (N,) sample times in [0, duration] [s].
        center: (3,) centre of the helix's first circle [m].
        radius: Radius > 0 [m].
        height: Rise along the axis over the whole helix [m] (negative: descends).
        turns: Revolutions > 0.
        duration: > 0 [s].
        axis: (3,) helix axis (normalised here).
        start_angle: Angle of the point at t = 0, from ``u`` towards ``v`` [rad].
        direction: ``"ccw"`` or ``"cw"`` about the axis.
        time_law: ``"uniform"`` or ``"smooth"``.

    Returns:
        (N, 3) positions [m].

    Raises:
        InputShapeError: badly shaped or non-finite arrays.
        TrajectoryError: a non-positive radius, turns or duration, a
            non-finite height, times outside [0, duration], an unknown
            direction or time law.
    """
    c = _vector3(center, "center")
    r = _positive(radius, "radius", "m")
    n_turns = _positive(turns, "turns", "-")
    rise = float(height)
    if not np.isfinite(rise):
        raise TrajectoryError(f"height must be finite [m], got {height!r}")
    u, v = plane_basis(axis)
    n = np.cross(u, v)
    sign = 1.0 if _choice(direction, "direction", DIRECTIONS) == "ccw" else -1.0
    x = _normalised_times(times, duration)
    s = x if _choice(time_law, "time_law", TIME_LAWS) == "uniform" else smootherstep(x)
    phi = float(start_angle) + sign * 2.0 * np.pi * n_turns * s
    return c + r * (np.cos(phi)[:, None] * u + np.sin(phi)[:, None] * v) + rise * s[:, None] * n


def line_trajectory(times: np.ndarray, *, start: Sequence[float], end: Sequence[float], duration: float) -> np.ndarray:
    """Points of a straight line from ``start`` to ``end``, rest to rest.

    ``p(t) = start + (end - start) smootherstep(t / duration)``: velocity,
    acceleration and jerk vanish at both ends.

    Args:
        times: (N,) sample times in [0, duration] [s].
        start, end: (3,) end points [m].
        duration: > 0 [s].

    Returns:
        (N, 3) positions [m].
    """
    a, b = _vector3(start, "start"), _vector3(end, "end")
    s = smootherstep(_normalised_times(times, duration))
    return a + (b - a) * s[:, None]


def waypoint_trajectory(
    times: np.ndarray, *, points: Sequence[Sequence[float]], point_times: Sequence[float], duration: float,
) -> np.ndarray:
    """A smooth path through 3-D waypoints at given times, at rest at the first and last.

    The C2 cubic spline through ``(point_times[k], points[k])`` with zero
    velocity at both ends (``scipy.interpolate.CubicSpline``, clamped); the
    first waypoint is at t = 0 and the last at t = duration.

    Args:
        times: (N,) sample times in [0, duration] [s].
        points: (K, 3) waypoints [m], K >= 2.
        point_times: (K,) their times [s], strictly increasing from 0 to duration.
        duration: > 0 [s].

    Returns:
        (N, 3) positions [m].

    Raises:
        InputShapeError: badly shaped or non-finite arrays.
        TrajectoryError: fewer than two waypoints, times not strictly
            increasing, not starting at 0 or not ending at the duration.
    """
    P = np.asarray(points, dtype=float)
    T = np.asarray(point_times, dtype=float)
    if P.ndim != 2 or P.shape[1] != 3:
        raise InputShapeError(f"points must be a (K, 3) array [m], got shape {P.shape}")
    if T.shape != (P.shape[0],):
        raise InputShapeError(f"point_times must hold one time per point ({P.shape[0]}), got shape {T.shape}")
    if not (np.all(np.isfinite(P)) and np.all(np.isfinite(T))):
        raise InputShapeError("points or point_times hold NaN or inf")
    if P.shape[0] < 2:
        raise TrajectoryError(f"waypoints need at least 2 points, got {P.shape[0]}")
    if np.any(np.diff(T) <= 0.0):
        k = int(np.flatnonzero(np.diff(T) <= 0.0)[0]) + 1
        raise TrajectoryError(f"point_times must be strictly increasing, but point_times[{k}] = {T[k]} s "
                              f"follows {T[k - 1]} s")
    duration = _positive(duration, "duration", "s")
    if abs(T[0]) > _TIME_TOLERANCE or abs(T[-1] - duration) > _TIME_TOLERANCE:
        raise TrajectoryError(f"point_times must start at 0 and end at the duration {duration} s, "
                              f"got [{T[0]}, {T[-1]}] s")
    from scipy.interpolate import CubicSpline  # deferred (see the module docstring)

    x = _normalised_times(times, duration) * duration
    return CubicSpline(T, P, bc_type="clamped")(x)


def _read_csv_table(path: str | Path, header: Sequence[str]) -> tuple[np.ndarray, list[int]]:
    """Rows of numbers of a CSV file whose first row is ``header``, checked (no interpolation yet).

    Blank lines and lines starting with ``#`` are skipped; names in the
    header may have spaces around them and any case. The first column is the
    time [s], strictly increasing, with at least two rows.

    Returns:
        (K, len(header)) values and the file line of every row.

    Raises:
        TrajectoryError: an unreadable file, another header, a row with
            another number of columns, a cell that is not a finite number,
            fewer than 2 rows, times not strictly increasing (the message
            names the file and the line).
    """
    path = Path(path)
    names = ",".join(header)
    try:
        text = path.read_text()
    except OSError as error:
        raise TrajectoryError(f"{path}: cannot read trajectory file ({error.strerror or error})") from None
    rows: list[tuple[int, list[str]]] = []
    for line_number, row in enumerate(csv.reader(text.splitlines()), start=1):
        if not row or all(not cell.strip() for cell in row) or row[0].lstrip().startswith("#"):
            continue
        rows.append((line_number, [cell.strip() for cell in row]))
    if not rows or [name.lower() for name in rows[0][1]] != list(header):
        found = rows[0][1] if rows else []
        raise TrajectoryError(f"{path}: the first row must be the header {names}, got {','.join(found)!r}")
    values, lines = [], []
    for line_number, row in rows[1:]:
        if len(row) != len(header):
            raise TrajectoryError(
                f"{path}: line {line_number} has {len(row)} columns, expected {len(header)} ({names})"
            )
        try:
            numbers = [float(cell) for cell in row]
        except ValueError:
            raise TrajectoryError(f"{path}: line {line_number} holds a value that is not a number: {row}") from None
        if not all(np.isfinite(numbers)):
            raise TrajectoryError(f"{path}: line {line_number} holds NaN or inf")
        values.append(numbers)
        lines.append(line_number)
    data = np.array(values, dtype=float).reshape(-1, len(header))
    if len(data) < 2:
        raise TrajectoryError(f"{path}: needs at least 2 rows of data, got {len(data)}")
    steps = np.diff(data[:, 0])
    if np.any(steps <= 0.0):
        k = int(np.flatnonzero(steps <= 0.0)[0]) + 1
        raise TrajectoryError(f"{path}: times (column t) must be strictly increasing, but line {lines[k]} has "
                              f"t = {data[k, 0]} s after {data[k - 1, 0]} s")
    return data, lines


def _times_within(times: np.ndarray, file_times: np.ndarray, path: str | Path) -> np.ndarray:
    """The sample times clipped to the file's range, after checking that they lie in it (up to 1e-9 s)."""
    t = np.asarray(times, dtype=float)
    if t.ndim != 1:
        raise InputShapeError(f"times must be a 1-D array [s], got shape {t.shape}")
    if not np.all(np.isfinite(t)):
        raise InputShapeError("times hold NaN or inf")
    t0, t1 = file_times[0], file_times[-1]
    if t.size and (t.min() < t0 - _TIME_TOLERANCE or t.max() > t1 + _TIME_TOLERANCE):
        raise TrajectoryError(
            f"{path}: the file covers t in [{t0}, {t1}] s but samples are needed in [{t.min()}, {t.max()}] s"
        )
    return np.clip(t, t0, t1)


def csv_trajectory(times: np.ndarray, path: str | Path) -> np.ndarray:
    """Positions read from a CSV file, linearly interpolated at the sample times.

    The file has a header row ``t,x,y,z`` (spaces around names allowed),
    then one row per point: time [s] (strictly increasing) and position [m].
    Blank lines and lines starting with ``#`` are skipped. Each coordinate is
    interpolated linearly in time (``numpy.interp``), so sample times that
    equal file times reproduce the file's rows exactly. Every sample time must
    lie within the file's time range (up to 1e-9 s): no extrapolation.

    Args:
        times: (N,) sample times [s].
        path: CSV file.

    Returns:
        (N, 3) positions [m].

    Raises:
        InputShapeError: badly shaped or non-finite ``times``.
        TrajectoryError: an unreadable or malformed file (message names the
            file and the line), times not increasing, or sample times outside
            the file's range.
    """
    data, _ = _read_csv_table(path, POSITION_CSV_HEADER)
    tc = _times_within(times, data[:, 0], path)
    return np.column_stack([np.interp(tc, data[:, 0], data[:, k]) for k in (1, 2, 3)])


def read_pose_csv(path: str | Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The rows of an SE(3) path file: times, positions and unit quaternions.

    The file has the header row ``t,x,y,z,qw,qx,qy,qz`` (:data:`POSE_CSV_HEADER`),
    then one row per pose: time [s] (strictly increasing), tool position [m]
    and tool rotation as a quaternion ``[w, x, y, z]`` (scalar first, as
    ``[tasks.orientation] quaternion``), both in the base frame. Every
    quaternion must have a norm within :data:`UNIT_QUATERNION_TOLERANCE` of 1
    (write at least 7 decimals); it is normalised here. ``q`` and ``-q`` are
    the same rotation.

    Args:
        path: CSV file.

    Returns:
        ``(times (K,) [s], positions (K, 3) [m], quaternions (K, 4) [w, x, y, z])``.

    Raises:
        TrajectoryError: the errors of a CSV file (see :func:`csv_trajectory`:
            header, column count, numbers, increasing times) and a quaternion
            that is not unit (the message names the line).
    """
    data, lines = _read_csv_table(path, POSE_CSV_HEADER)
    quaternions = data[:, 4:8]
    norms = np.linalg.norm(quaternions, axis=1)
    bad = np.flatnonzero(np.abs(norms - 1.0) > UNIT_QUATERNION_TOLERANCE)
    if bad.size:
        k = int(bad[0])
        raise TrajectoryError(
            f"{path}: the quaternion [qw, qx, qy, qz] on line {lines[k]} (data row {k + 1}, t = {data[k, 0]} s) has "
            f"norm {float(norms[k])!r}, not 1 within {UNIT_QUATERNION_TOLERANCE} (a unit quaternion [w, x, y, z])"
        )
    return data[:, 0].copy(), data[:, 1:4].copy(), quaternions / norms[:, None]


def pose_path_positions(times: np.ndarray, file_times: np.ndarray, positions: np.ndarray,
                        path: str | Path = "pose path") -> np.ndarray:
    """Positions of an SE(3) path at the sample times: the C2 cubic spline through its rows.

    ``scipy.interpolate.CubicSpline`` (not-a-knot ends) through ``(t_k,
    p_k)``: rows are reproduced at their times, and velocity and acceleration
    are continuous (a C2 joint spline can follow it; linear interpolation
    would make the velocity jump at every row).

    Args:
        times: (N,) sample times within the file's range [s].
        file_times: (K,) the rows' times [s], strictly increasing.
        positions: (K, 3) the rows' positions [m].
        path: Name of the file for messages.

    Returns:
        (N, 3) positions [m].
    """
    from scipy.interpolate import CubicSpline  # deferred (see the module docstring)

    return CubicSpline(file_times, positions)(_times_within(times, file_times, path))


def pose_path_rotations(times: np.ndarray, file_times: np.ndarray, quaternions: np.ndarray,
                        path: str | Path = "pose path") -> np.ndarray:
    """Rotations of an SE(3) path at the sample times: a C2 spline on SO(3) through its rows.

    ``scipy.spatial.transform.RotationSpline``: rows are reproduced at their
    times; between them the rotation is a cubic spline in the rotation vector
    of each step, with continuous angular velocity and acceleration; each
    step between consecutive rows turns the short way (by at most pi).

    Args:
        times: (N,) sample times within the file's range [s].
        file_times: (K,) the rows' times [s], strictly increasing.
        quaternions: (K, 4) unit quaternions ``[w, x, y, z]``.
        path: Name of the file for messages.

    Returns:
        (N, 3, 3) rotation matrices (base frame).
    """
    from scipy.spatial.transform import Rotation, RotationSpline  # deferred (see the module docstring)

    scalar_last = np.asarray(quaternions, dtype=float)[:, [1, 2, 3, 0]]
    spline = RotationSpline(file_times, Rotation.from_quat(scalar_last))
    return spline(_times_within(times, file_times, path)).as_matrix()
