"""Quasi-static crawl gait of a quadruped (thesis section 4.2.1, ref. [32]).

The gait lasts ``duration`` seconds (8 s in the thesis) and moves one foot at
a time in the order FR, FL, RR, RL. Each swing is preceded by a short
four-leg support phase (0.15 s in the thesis) in which the trunk shifts
towards the next support triangle.

Time layout (the thesis gives only the total time, the order and the 0.15 s
four-leg phase; the rest is chosen here)::

    duration = n_cycles cycles; a cycle = 4 slots of  slot = duration / (4 n_cycles)
    slot j (j = 4 c + i, leg = swing_order[i]):
        [j slot, j slot + shift_duration]          "shift-<c+1>-<leg>": 4 feet down
        [j slot + shift_duration, (j + 1) slot]    "swing-<c+1>-<leg>": <leg> in the air

With the defaults (8 s, 2 cycles) a slot is 1 s: a 0.15 s shift, then a
0.85 s swing. The gait ends at the touchdown of the last swing.

Feet. Every swing moves its foot by ``step_length`` along the world +x axis:
horizontally with the quintic blend ``s = 10 u^3 - 15 u^4 + 6 u^5`` and
vertically with ``z = step_height * 64 u^3 (1 - u)^3`` (u in [0, 1] the
normalised swing time), so position, velocity and acceleration are continuous
and vanish at lift-off and touchdown; ``z`` peaks at ``step_height`` at mid
swing. Stance feet do not move.

Trunk. Orientation is the identity and the trunk frame origin stays at
``trunk_height`` above the ground. Its centre of mass ``com = trunk origin +
com_offset`` moves horizontally along a quintic B-spline (C4, hence C2)
found as in Kalakrishnan et al. [32]: it minimises
``integral |com''|^2 dt + centroid_weight * integral |com - c(t)|^2 dt``
(``c(t)`` the centroid of the four current footholds plus
``centroid_offset``, the ground point the body is meant to rest over)
subject to, on a dense
time grid that contains every output sample,

* the CoM ground projection at least ``stability_margin`` inside the support
  polygon (the triangle of the three stance feet during a swing, lift-off and
  touchdown instants included; the quadrilateral during a shift), and
* the cart-table ZMP ``com - (z_com / g) com''`` at least ``zmp_margin``
  inside the same polygon, so that the prescribed trunk acceleration can be
  produced by pushing (unilateral) foot forces,

and starts and ends at rest. (The thesis keeps "the ZMP of the quadruped
within the support polygon"; the CoM margin is the one the task asks for.)
The trunk's initial horizontal position is an output of this problem, not an
input: with Table A.1's feet the trunk frame origin (x = 0) lies only 0.013 m
behind the front feet, closer than the margin and outside the triangles of
both front swings, so the trunk starts about 0.24 m further back (CoM near
the centroid of the feet) and the legs stand almost vertical.

The problem is a convex QP; a phase-1 LP decides whether it is feasible and,
when it is not, which phase and time bind, and :class:`GaitError` names them.
After solving, the CoM margin is checked again at every output sample.

All positions are in the world frame [m] with z up and the ground at z = 0;
times in [s]. Twists are (v, w), linear first (Pinocchio order), see
docs/conventions.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Mapping

import numpy as np
from scipy.linalg import null_space

from codesign_nlp.exceptions import GaitError, InputShapeError
from codesign_nlp.model.bspline import derivative_matrix

__all__ = [
    "GRAVITY",
    "Gait",
    "LEGS",
    "QuasiStaticGaitParameters",
    "quasi_static_gait",
]

LEGS = ("FR", "FL", "RR", "RL")
"""Leg names: front right, front left, rear right, rear left."""

GRAVITY = 9.81
"""Gravity magnitude used by the cart-table ZMP [m/s^2]."""

# Feet in counterclockwise order seen from above (x forward, y left).
_RING = ("FR", "FL", "RL", "RR")
_TIME_TOLERANCE = 1e-9  # [s] instants closer than this count as equal
_GROUND_TOLERANCE = 1e-9  # [m] nominal feet must satisfy |z| <= this
_SPLINE_DEGREE = 5
_GRID_PER_KNOT = 4  # constraint instants per knot interval (plus the samples)
_GAUSS_POINTS = 6  # quadrature points per knot interval (exact for |com''|^2)
_CHECK_TOLERANCE = 1e-8  # [m] slack allowed when re-checking the solved path


@dataclass(frozen=True)
class QuasiStaticGaitParameters:
    """Parameters of :func:`quasi_static_gait` (defaults: thesis section 4.2.1).

    Attributes:
        duration: Total gait time [s]; 8 s in the thesis.
        n_cycles: Number of gait cycles (each leg swings once per cycle); the
            default 2 gives 1 s per swing slot.
        swing_order: Order in which the legs swing, a permutation of
            ("FR", "FL", "RR", "RL"); thesis order FR, FL, RR, RL.
        shift_duration: Four-leg support phase before every swing [s]; 0.15 s
            in the thesis. Must be shorter than a slot.
        step_length: Forward (+x world) displacement of each foot per swing
            [m]. 0.10 m (not given by the thesis): 0.2 m in 8 s, well inside
            the Laikago legs' reach (0.253 + 0.278 m legs, trunk 0.436 m up).
        step_height: Peak foot clearance during a swing [m]. 0.06 m (not
            given): clears small obstacles, keeps joint speeds moderate.
        trunk_height: Height of the trunk frame origin above the ground [m];
            0.436 m is Table A.1's foot depth below the base frame. A
            problem file's feet stand on the ground below its design's
            zero-configuration feet (:meth:`codesign_nlp.problem.spec.Problem.nominal_feet`),
            so a lower trunk bends the legs.
        com_offset: Trunk centre of mass in the trunk frame [m]; (0, 0, 0)
            (the thesis gives the body inertia "with respect to the base
            frame").
        stability_margin: Least distance from the CoM ground projection to
            every edge of the support polygon [m]; 0.02 m.
        zmp_margin: Least distance from the cart-table ZMP to every edge of
            the support polygon [m]; 0.02 m, equal to the CoM margin.
        sample_step: Time between output samples [s]; 0.05 s (161 samples for
            8 s). ``duration`` must be a whole multiple of it.
        knot_interval: Knot spacing of the CoM quintic B-spline [s]; 0.1 s.
        centroid_weight: Weight of the pull of the CoM towards the centroid
            of the four current footholds in the trunk path cost [1/s^4];
            10 keeps the Laikago CoM within 0.09 m of that centroid (the
            legs stay inside their reach) for a peak CoM acceleration of
            0.75 m/s^2 (weight 1: 0.18 m and 0.56 m/s^2).
        force_ramp_duration: Duration T [s] of the load ramp of a foot at its
            lift-off and touchdown (:meth:`Gait.force_ramp`); 0 (the
            default, and the thesis's gait): no ramp, the force may jump.
        centroid_offset: Ground (x, y) offset [m] of the point the CoM is
            pulled towards from the centroid of the four current footholds;
            (0, 0). A forward offset keeps the body ahead of its feet (the
            feet behind the hips, knees bent as in Table A.1's zero
            configuration, whose CoM lies 0.2035 m ahead of its feet's
            centroid) wherever the CoM/ZMP margins allow it.
    """

    duration: float = 8.0
    n_cycles: int = 2
    swing_order: tuple[str, ...] = ("FR", "FL", "RR", "RL")
    shift_duration: float = 0.15
    step_length: float = 0.10
    step_height: float = 0.06
    trunk_height: float = 0.436
    com_offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    stability_margin: float = 0.02
    zmp_margin: float = 0.02
    sample_step: float = 0.05
    knot_interval: float = 0.1
    centroid_weight: float = 10.0
    force_ramp_duration: float = 0.0
    centroid_offset: tuple[float, float] = (0.0, 0.0)

    def __post_init__(self) -> None:
        """Validate every field; raise GaitError naming the offending one."""
        _check_number("duration", self.duration, positive=True)
        if isinstance(self.n_cycles, bool) or not isinstance(self.n_cycles, int) or self.n_cycles < 1:
            raise GaitError(f"n_cycles must be an integer >= 1, got {self.n_cycles!r}")
        _check_swing_order(self.swing_order)
        object.__setattr__(self, "swing_order", tuple(self.swing_order))
        _check_number("shift_duration", self.shift_duration, positive=False)
        if self.shift_duration >= self.slot_duration - _TIME_TOLERANCE:
            raise GaitError(
                f"shift_duration {self.shift_duration} s leaves no swing time in a slot of "
                f"{self.slot_duration} s (duration / (4 n_cycles))"
            )
        _check_number("step_length", self.step_length, positive=False)
        _check_number("step_height", self.step_height, positive=True)
        _check_number("trunk_height", self.trunk_height, positive=True)
        try:
            offset = np.asarray(self.com_offset, dtype=float)
        except (TypeError, ValueError):
            offset = np.full(1, np.nan)
        if offset.shape != (3,) or not np.all(np.isfinite(offset)):
            raise GaitError(f"com_offset must be 3 finite numbers [m], got {self.com_offset!r}")
        object.__setattr__(self, "com_offset", tuple(float(x) for x in offset))
        if self.trunk_height + offset[2] <= 0.0:
            raise GaitError(f"the centre of mass must be above the ground: trunk_height + com_offset[2] = "
                            f"{self.trunk_height + offset[2]} m")
        _check_number("stability_margin", self.stability_margin, positive=False)
        _check_number("zmp_margin", self.zmp_margin, positive=False)
        _check_number("sample_step", self.sample_step, positive=True)
        count = self.duration / self.sample_step
        if abs(count - round(count)) > 1e-6:
            raise GaitError(
                f"duration {self.duration} s is not a whole multiple of sample_step {self.sample_step} s"
            )
        _check_number("knot_interval", self.knot_interval, positive=True)
        if self.knot_interval > self.duration:
            raise GaitError(f"knot_interval {self.knot_interval} s exceeds duration {self.duration} s")
        _check_number("centroid_weight", self.centroid_weight, positive=True)
        _check_number("force_ramp_duration", self.force_ramp_duration, positive=False)
        try:
            centroid_offset = np.asarray(self.centroid_offset, dtype=float)
        except (TypeError, ValueError):
            centroid_offset = np.full(1, np.nan)
        if centroid_offset.shape != (2,) or not np.all(np.isfinite(centroid_offset)):
            raise GaitError(f"centroid_offset must be 2 finite numbers [m], got {self.centroid_offset!r}")
        object.__setattr__(self, "centroid_offset", tuple(float(x) for x in centroid_offset))

    @property
    def slot_duration(self) -> float:
        """Time of one shift + swing slot, duration / (4 n_cycles) [s]."""
        return self.duration / (4 * self.n_cycles)

    @property
    def swing_duration(self) -> float:
        """Time a foot is in the air, slot_duration - shift_duration [s]."""
        return self.slot_duration - self.shift_duration

    @property
    def n_samples(self) -> int:
        """Number of output samples, duration / sample_step + 1."""
        return int(round(self.duration / self.sample_step)) + 1


def _check_number(name: str, value: object, positive: bool) -> None:
    """Raise GaitError unless value is a finite real (> 0 or >= 0)."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise GaitError(f"{name} must be a number, got {value!r}")
    if not math.isfinite(value):
        raise GaitError(f"{name} must be finite, got {value}")
    if positive and value <= 0.0:
        raise GaitError(f"{name} must be > 0, got {value}")
    if not positive and value < 0.0:
        raise GaitError(f"{name} must be >= 0, got {value}")


def _check_swing_order(order: object) -> None:
    """Raise GaitError unless order is a permutation of LEGS."""
    if isinstance(order, str) or not isinstance(order, (tuple, list)):
        raise GaitError(f"swing_order must be a tuple of leg names {LEGS}, got {order!r}")
    for leg in order:
        if leg not in LEGS:
            raise GaitError(f"swing_order: unknown leg {leg!r} (expected a permutation of {LEGS})")
    if len(order) != 4 or len(set(order)) != 4:
        raise GaitError(f"swing_order must name each leg of {LEGS} exactly once, got {tuple(order)}")


@dataclass(frozen=True, eq=False)
class Gait:
    """A sampled quasi-static gait: prescribed trunk motion and foot paths.

    Attributes:
        times: (N,) sample times from 0 to the duration inclusive [s].
        trunk_position: (N, 3) trunk frame origin in the world [m].
        trunk_rotation: (N, 3, 3) trunk orientation in the world (identity).
        trunk_velocity: (N, 6) body twist (v, w) of the trunk in the trunk
            frame [m/s, rad/s].
        trunk_acceleration: (N, 6) time derivative of the body twist
            [m/s^2, rad/s^2].
        com_position: (N, 3) trunk centre of mass in the world [m].
        foot_positions: leg -> (N, 3) world foot positions [m].
        foot_velocities: leg -> (N, 3) world foot velocities [m/s].
        foot_accelerations: leg -> (N, 3) world foot accelerations [m/s^2].
        stance: leg -> (N,) True when the foot is on the ground (lift-off and
            touchdown instants count as stance).
        phases: (name, t_start, t_end) of every phase in time order, names
            ``"shift-<cycle>-<leg>"`` / ``"swing-<cycle>-<leg>"``, cycle from 1.
        swings: (leg, t_liftoff, t_touchdown) of every swing in time order.
        footholds: leg -> (n_cycles + 1, 3) successive stance positions [m].
        parameters: The parameters the gait was built with.
    """

    times: np.ndarray
    trunk_position: np.ndarray
    trunk_rotation: np.ndarray
    trunk_velocity: np.ndarray
    trunk_acceleration: np.ndarray
    com_position: np.ndarray
    foot_positions: dict[str, np.ndarray]
    foot_velocities: dict[str, np.ndarray]
    foot_accelerations: dict[str, np.ndarray]
    stance: dict[str, np.ndarray]
    phases: list[tuple[str, float, float]]
    swings: tuple[tuple[str, float, float], ...]
    footholds: dict[str, np.ndarray] = field(repr=False)
    parameters: QuasiStaticGaitParameters = field(repr=False)

    def stance_legs(self, t: float) -> tuple[str, ...]:
        """Legs on the ground at time t [s], counterclockwise from FR."""
        return tuple(leg for leg in _RING if not _in_swing(self.swings, leg, t))

    def support_polygon(self, t: float) -> np.ndarray:
        """Support polygon at time t [s].

        Returns:
            (k, 2) ground (x, y) positions [m] of the k = 3 or 4 stance feet,
            counterclockwise seen from above (FR, FL, RL, RR minus the swing
            leg). At lift-off and touchdown instants all four feet count.
        """
        legs = self.stance_legs(t)
        return np.array([_foothold_at(self.footholds[leg], self.swings, leg, t)[:2] for leg in legs])

    def com_margin(self) -> np.ndarray:
        """(N,) signed distance [m] of the CoM ground projection to the
        nearest edge of the support polygon at each sample (> 0 inside)."""
        return self._margins(self.com_position[:, :2])

    def zmp(self) -> np.ndarray:
        """(N, 2) cart-table ZMP ``com - (z_com / g) com''`` on the ground [m]."""
        accel = self.trunk_rotation @ self.trunk_acceleration[:, :3, None]
        height = self.com_position[:, 2:3]
        return self.com_position[:, :2] - height / GRAVITY * accel[:, :2, 0]

    def zmp_margin(self) -> np.ndarray:
        """(N,) signed distance [m] of the cart-table ZMP to the nearest edge
        of the support polygon at each sample (> 0 inside)."""
        return self._margins(self.zmp())

    def force_ramp(self, leg: str) -> np.ndarray:
        """(N,) load factor ``r_j = min(1, d_j / T)`` of a foot at each sample [-].

        ``d_j`` is the time from sample j to the nearest lift-off or
        touchdown of ``leg`` [s] and ``T`` the ``force_ramp_duration``: the
        normal force is held below ``r_j W`` (``W`` the robot's weight) where
        ``r_j < 1`` (:class:`codesign_nlp.nlp.contacts.ContactForces`), so it
        is zero at the transition instants and grows at most linearly, ``W /
        T`` per second, away from them. All ones when ``T = 0`` (no ramp) or
        the leg never swings.
        """
        T = self.parameters.force_ramp_duration
        transitions = np.array([t for name, t0, t1 in self.swings if name == leg for t in (t0, t1)])
        if T <= 0.0 or transitions.size == 0:
            return np.ones(len(self.times))
        distance = np.abs(self.times[:, None] - transitions[None, :]).min(axis=1)
        distance[distance < _TIME_TOLERANCE] = 0.0
        return np.minimum(1.0, distance / T)

    def _margins(self, points: np.ndarray) -> np.ndarray:
        """Polygon margins of one ground point per sample."""
        return np.array([_polygon_margin(p, self.support_polygon(t)) for p, t in zip(points, self.times)])


# ---------------------------------------------------------------- schedule


@dataclass(frozen=True, eq=False)
class _Phase:
    """One shift or swing phase with the support polygon held during it."""

    name: str
    t_start: float
    t_end: float
    support: tuple[str, ...]
    vertices: np.ndarray  # (k, 2) counterclockwise
    centroid: np.ndarray  # (2,) centroid of the four current footholds + centroid_offset


def _check_nominal_feet(nominal_feet: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Validate the feet at t = 0: the four legs, (3,) finite, on z = 0, convex."""
    if not isinstance(nominal_feet, Mapping):
        raise GaitError(f"nominal_feet must map leg names {LEGS} to positions, got {type(nominal_feet).__name__}")
    unknown = sorted(set(nominal_feet) - set(LEGS))
    missing = [leg for leg in LEGS if leg not in nominal_feet]
    if unknown or missing:
        raise GaitError(f"nominal_feet: unknown legs {unknown}, missing legs {missing} (expected {LEGS})")
    feet = {}
    for leg in LEGS:
        p = np.asarray(nominal_feet[leg], dtype=float)
        if p.shape != (3,) or not np.all(np.isfinite(p)):
            raise InputShapeError(f"nominal_feet['{leg}'] must be a finite (3,) position, got shape {p.shape}")
        if abs(p[2]) > _GROUND_TOLERANCE:
            raise GaitError(f"nominal_feet['{leg}'] must be on the ground z = 0, got z = {p[2]} m")
        feet[leg] = p.copy()
    _check_convex("nominal feet", np.array([feet[leg][:2] for leg in _RING]))
    return feet


def _check_convex(what: str, vertices: np.ndarray) -> None:
    """Raise GaitError unless vertices form a strictly convex CCW polygon."""
    edges = np.roll(vertices, -1, axis=0) - vertices
    turns = edges[:, 0] * np.roll(edges, -1, axis=0)[:, 1] - edges[:, 1] * np.roll(edges, -1, axis=0)[:, 0]
    if np.any(turns <= 1e-12):
        raise GaitError(
            f"{what}: feet {_RING} must form a strictly convex quadrilateral, counterclockwise seen "
            f"from above (x forward, y left), got {np.round(vertices, 4).tolist()}"
        )


def _schedule(feet: dict[str, np.ndarray], params: QuasiStaticGaitParameters):
    """Phases, swings and footholds of the gait (time layout in the module doc)."""
    slot, shift = params.slot_duration, params.shift_duration
    current = {leg: p.copy() for leg, p in feet.items()}
    footholds = {leg: [p.copy()] for leg, p in feet.items()}
    phases, swings = [], []
    for j in range(4 * params.n_cycles):
        cycle, leg = j // 4 + 1, params.swing_order[j % 4]
        t0, t1, t2 = j * slot, j * slot + shift, (j + 1) * slot
        quad = np.array([current[k][:2] for k in _RING])
        _check_convex(f"footholds before swing-{cycle}-{leg}", quad)
        centroid = quad.mean(axis=0) + np.asarray(params.centroid_offset)
        phases.append(_Phase(f"shift-{cycle}-{leg}", t0, t1, _RING, quad, centroid))
        support = tuple(k for k in _RING if k != leg)
        triangle = np.array([current[k][:2] for k in support])
        phases.append(_Phase(f"swing-{cycle}-{leg}", t1, t2, support, triangle, centroid))
        swings.append((leg, t1, t2))
        current[leg] = current[leg] + np.array([params.step_length, 0.0, 0.0])
        footholds[leg].append(current[leg].copy())
    return phases, tuple(swings), {leg: np.array(ps) for leg, ps in footholds.items()}


def _in_swing(swings, leg: str, t: float) -> bool:
    """True when leg is strictly inside one of its swing intervals at t."""
    return any(name == leg and t0 + _TIME_TOLERANCE < t < t1 - _TIME_TOLERANCE for name, t0, t1 in swings)


def _foothold_at(footholds: np.ndarray, swings, leg: str, t: float) -> np.ndarray:
    """Stance position of leg at t: the foothold after its last touchdown."""
    landed = sum(1 for name, _, t1 in swings if name == leg and t1 <= t + _TIME_TOLERANCE)
    return footholds[landed]


# ---------------------------------------------------------------- feet


def _blend(u: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Quintic blend 10u^3 - 15u^4 + 6u^5 and its first two u-derivatives."""
    s = u**3 * (10.0 - 15.0 * u + 6.0 * u**2)
    ds = 30.0 * u**2 * (1.0 - u) ** 2
    dds = 60.0 * u * (1.0 - u) * (1.0 - 2.0 * u)
    return s, ds, dds


def _bump(u: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Height profile 64 u^3 (1-u)^3 (peak 1 at u = 1/2) and its u-derivatives."""
    w = u * (1.0 - u)
    dw = 1.0 - 2.0 * u
    return 64.0 * w**3, 192.0 * w**2 * dw, 64.0 * (6.0 * w * dw**2 - 6.0 * w**2)


def _foot_trajectory(footholds: np.ndarray, swings, leg: str, params: QuasiStaticGaitParameters, times):
    """Positions, velocities, accelerations (N, 3) and stance (N,) of one foot."""
    n = len(times)
    pos, vel, acc = np.zeros((n, 3)), np.zeros((n, 3)), np.zeros((n, 3))
    stance = np.ones(n, dtype=bool)
    for i, t in enumerate(times):
        pos[i] = _foothold_at(footholds, swings, leg, t)
    for k, (t0, t1) in enumerate((t0, t1) for name, t0, t1 in swings if name == leg):
        inside = (times > t0 + _TIME_TOLERANCE) & (times < t1 - _TIME_TOLERANCE)
        T = t1 - t0
        u = (times[inside] - t0) / T
        s, ds, dds = _blend(u)
        z, dz, ddz = _bump(u)
        step = footholds[k + 1] - footholds[k]
        pos[inside] = footholds[k] + s[:, None] * step
        vel[inside] = ds[:, None] * step / T
        acc[inside] = dds[:, None] * step / T**2
        pos[inside, 2] += params.step_height * z
        vel[inside, 2] += params.step_height * dz / T
        acc[inside, 2] += params.step_height * ddz / T**2
        stance[inside] = False
    return pos, vel, acc, stance


# ---------------------------------------------------------------- polygons


def _halfplanes(vertices: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Inward unit normals (k, 2) and offsets (k,): inside iff n . p >= b."""
    edges = np.roll(vertices, -1, axis=0) - vertices
    normals = np.stack([-edges[:, 1], edges[:, 0]], axis=1)
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    return normals, np.einsum("ij,ij->i", normals, vertices)


def _polygon_margin(point: np.ndarray, vertices: np.ndarray) -> float:
    """Least signed distance [m] from point to the edge lines of a convex CCW polygon."""
    normals, offsets = _halfplanes(vertices)
    return float(np.min(normals @ point - offsets))


# ---------------------------------------------------------------- trunk path


@dataclass(frozen=True, eq=False)
class _Rows:
    """Linear inequality rows ``A c >= b`` on the CoM spline coefficients."""

    A: np.ndarray
    b: np.ndarray
    labels: list[tuple[str, str, float, tuple[str, ...], float]]  # kind, phase, t, support, margin


def _spline_basis(params: QuasiStaticGaitParameters):
    """Clamped uniform quintic B-spline basis (knots, number of coefficients)."""
    n_intervals = max(1, math.ceil(params.duration / params.knot_interval - 1e-9))
    breaks = np.linspace(0.0, params.duration, n_intervals + 1)
    k = _SPLINE_DEGREE
    knots = np.concatenate([np.zeros(k), breaks, np.full(k, params.duration)])
    return knots, len(knots) - k - 1


def _basis_matrices(knots: np.ndarray, t: np.ndarray) -> list[np.ndarray]:
    """Values and first two time derivatives of every basis function at t, each (len(t), n_coef)."""
    return [derivative_matrix(np.asarray(t, dtype=float), knots, _SPLINE_DEGREE, d).toarray() for d in range(3)]


def _constraint_rows(phases, params, knots, n_coef, times) -> _Rows:
    """CoM and ZMP margin rows on each phase's closed interval and the samples in it."""
    height = params.trunk_height + params.com_offset[2]
    spacing = params.knot_interval / _GRID_PER_KNOT
    blocks_A, blocks_b, labels = [], [], []
    for phase in phases:
        n = max(2, math.ceil((phase.t_end - phase.t_start) / spacing - 1e-9) + 1)
        grid = np.linspace(phase.t_start, phase.t_end, n)
        inside = times[(times >= phase.t_start - _TIME_TOLERANCE) & (times <= phase.t_end + _TIME_TOLERANCE)]
        grid = np.unique(np.clip(np.concatenate([grid, inside]), phase.t_start, phase.t_end))
        value, _, second = _basis_matrices(knots, grid)
        normals, offsets = _halfplanes(phase.vertices)
        for kind, basis, margin in (
            ("CoM", value, params.stability_margin),
            ("ZMP", value - height / GRAVITY * second, params.zmp_margin),
        ):
            for normal, offset in zip(normals, offsets):
                blocks_A.append(np.hstack([normal[0] * basis, normal[1] * basis]))
                blocks_b.append(np.full(len(grid), offset + margin))
                labels.extend((kind, phase.name, float(t), phase.support, margin) for t in grid)
    return _Rows(np.vstack(blocks_A), np.concatenate(blocks_b), labels)


def _cost(phases, params, knots, n_coef) -> tuple[np.ndarray, np.ndarray]:
    """Hessian H and gradient f of 1/2 c'Hc + f'c, the trunk path cost."""
    nodes, weights = np.polynomial.legendre.leggauss(_GAUSS_POINTS)
    breaks = np.unique(knots)
    lo, hi = breaks[:-1, None], breaks[1:, None]
    t = (0.5 * (hi - lo) * nodes + 0.5 * (hi + lo)).ravel()
    w = (0.5 * (hi - lo) * weights).ravel()
    value, _, second = _basis_matrices(knots, t)
    centroid = np.array([_centroid_at(phases, ti) for ti in t])
    per_axis = second.T @ (w[:, None] * second) + params.centroid_weight * value.T @ (w[:, None] * value)
    H = np.kron(np.eye(2), per_axis)
    f = -params.centroid_weight * np.concatenate([value.T @ (w * centroid[:, 0]), value.T @ (w * centroid[:, 1])])
    return H, f


def _centroid_at(phases, t: float) -> np.ndarray:
    """Target of the CoM pull at t: the phase's centroid (footholds' centroid + centroid_offset)."""
    for phase in phases:
        if t <= phase.t_end:
            return phase.centroid
    return phases[-1].centroid


def _rest_nullspace(knots: np.ndarray, n_coef: int, duration: float) -> np.ndarray:
    """Basis Z of coefficient vectors c = Z y with zero velocity and acceleration at both ends."""
    _, first, second = _basis_matrices(knots, np.array([0.0, duration]))
    per_axis = np.vstack([first, second])
    return null_space(np.kron(np.eye(2), per_axis))


def _feasibility(A: np.ndarray, b: np.ndarray, rows: _Rows) -> np.ndarray:
    """Phase-1 LP max s s.t. A y - b >= s; return y or raise GaitError naming the binding row."""
    from scipy.optimize import linprog  # legged problems only: scipy.optimize is ~0.15 s of every command's import

    n = A.shape[1]
    cost = np.zeros(n + 1)
    cost[-1] = -1.0
    result = linprog(
        cost,
        A_ub=np.hstack([-A, np.ones((A.shape[0], 1))]),
        b_ub=-b,
        bounds=[(None, None)] * n + [(None, 1.0)],
        method="highs",
    )
    if result.status != 0:
        raise GaitError(f"gait feasibility LP failed: {result.message}")
    slack = result.x[-1]
    if slack <= 1e-7:
        duals = np.abs(result.ineqlin.marginals)
        kind, phase, t, support, margin = rows.labels[int(np.argmax(duals))]
        raise GaitError(
            f"quasi-static gait infeasible: the {kind} must stay {margin:.4f} m inside the support "
            f"polygon {'-'.join(support)} in phase '{phase}' at t = {t:.3f} s, but the best C2 trunk path "
            f"keeps at most {round(margin + slack, 6) + 0.0:.6f} m there (short by {-slack:.2e} m); shorten step_length, "
            f"lower stability_margin/zmp_margin or lengthen shift_duration"
        )
    return result.x[:-1]


def _solve_qp(H, f, A, b, y0, max_iterations=100) -> np.ndarray:
    """Minimise 1/2 y'Hy + f'y s.t. A y >= b by a Mehrotra primal-dual interior point method.

    Converged when the mean complementarity s'z/m < 1e-11 and the dual and
    primal residuals are below 1e-7 (1 + |f|) and 1e-9 (1 + |b|).
    """
    y = y0.copy()
    s = np.maximum(A @ y - b, 1e-6)
    z = np.ones_like(s)
    dual_tolerance = 1e-7 * (1.0 + np.linalg.norm(f))
    primal_tolerance = 1e-9 * (1.0 + np.linalg.norm(b))
    for _ in range(max_iterations):
        r_dual = H @ y + f - A.T @ z
        r_primal = A @ y - s - b
        mu = s @ z / len(s)
        if mu < 1e-11 and np.linalg.norm(r_dual) < dual_tolerance and np.linalg.norm(r_primal) < primal_tolerance:
            return y
        D = z / s
        K = H + (A.T * D) @ A

        def direction(target):
            rhs = -(H @ y + f) + A.T @ (target / s) - A.T @ (D * r_primal)
            dy = np.linalg.solve(K, rhs)
            return dy, A @ dy + r_primal, -z + target / s - D * (r_primal + A @ dy)

        dy, ds, dz = direction(np.zeros_like(s))
        step = min(_max_step(s, ds), _max_step(z, dz))
        mu_affine = (s + step * ds) @ (z + step * dz) / len(s)
        dy, ds, dz = direction((mu_affine / mu) ** 3 * mu - ds * dz)
        step = min(1.0, 0.99 * min(_max_step(s, ds), _max_step(z, dz)))
        y, s, z = y + step * dy, s + step * ds, z + step * dz
    raise GaitError(f"trunk path QP did not converge in {max_iterations} interior-point iterations")


def _max_step(x: np.ndarray, dx: np.ndarray) -> float:
    """Largest a in (0, 1] with x + a dx >= 0."""
    negative = dx < 0.0
    return float(min(1.0, np.min(-x[negative] / dx[negative]))) if np.any(negative) else 1.0


def _com_path(phases, params, times):
    """CoM ground path (N, 2) with first and second derivatives, from the QP."""
    knots, n_coef = _spline_basis(params)
    rows = _constraint_rows(phases, params, knots, n_coef, times)
    H, f = _cost(phases, params, knots, n_coef)
    Z = _rest_nullspace(knots, n_coef, params.duration)
    A, Hy, fy = rows.A @ Z, Z.T @ H @ Z, Z.T @ f
    y0 = _feasibility(A, rows.b, rows)
    coef = Z @ _solve_qp(Hy, fy, A, rows.b, y0)
    value, first, second = _basis_matrices(knots, times)
    cx, cy = coef[:n_coef], coef[n_coef:]
    return [np.stack([M @ cx, M @ cy], axis=1) for M in (value, first, second)]


def _trunk_motion(com_xy, com_v, com_a, params: QuasiStaticGaitParameters) -> dict[str, np.ndarray]:
    """Trunk pose, body twist and its derivative (Gait fields) from the CoM ground path.

    The rotation is the identity, so the body twist's linear part equals the
    world velocity of the trunk origin, which equals the CoM's (constant
    offset); the angular part is zero.
    """
    n = len(com_xy)
    offset = np.asarray(params.com_offset, dtype=float)
    velocity, acceleration = np.zeros((n, 6)), np.zeros((n, 6))
    velocity[:, :2], acceleration[:, :2] = com_v, com_a
    return {
        "trunk_position": np.column_stack([com_xy - offset[:2], np.full(n, params.trunk_height)]),
        "trunk_rotation": np.repeat(np.eye(3)[None], n, axis=0),
        "trunk_velocity": velocity,
        "trunk_acceleration": acceleration,
        "com_position": np.column_stack([com_xy, np.full(n, params.trunk_height + offset[2])]),
    }


def _verify_margin(gait: Gait, phases) -> None:
    """Raise GaitError at the first sample whose CoM margin is below the stability margin."""
    margins = gait.com_margin()
    required = gait.parameters.stability_margin
    bad = np.nonzero(margins < required - _CHECK_TOLERANCE)[0]
    if bad.size:
        i = int(bad[0])
        t = float(gait.times[i])
        phase = next(p.name for p in phases if p.t_start - _TIME_TOLERANCE <= t <= p.t_end + _TIME_TOLERANCE)
        raise GaitError(
            f"CoM margin violated in phase '{phase}' at t = {t:.3f} s: {margins[i]:.4f} m < required "
            f"stability_margin {required:.4f} m (support {'-'.join(gait.stance_legs(t))})"
        )


# ---------------------------------------------------------------- public


def quasi_static_gait(
    nominal_feet: Mapping[str, np.ndarray],
    parameters: QuasiStaticGaitParameters | None = None,
) -> Gait:
    """Build the quasi-static crawl gait of thesis section 4.2.1.

    Args:
        nominal_feet: Leg name ("FR", "FL", "RR", "RL") -> (3,) world foot
            position at t = 0 [m], on the ground (z = 0); the four feet must
            form a convex quadrilateral FR, FL, RL, RR counterclockwise seen
            from above (x forward, y left).
        parameters: Gait parameters; defaults to QuasiStaticGaitParameters().

    Returns:
        The sampled :class:`Gait` (layout and trunk path rule in the module
        docstring).

    Raises:
        GaitError: Invalid feet, or no trunk path keeps the CoM and ZMP
            margins (the message names the binding phase, time and margin).
        InputShapeError: A foot position is not a finite (3,) vector.
    """
    params = QuasiStaticGaitParameters() if parameters is None else parameters
    if not isinstance(params, QuasiStaticGaitParameters):
        raise GaitError(f"parameters must be QuasiStaticGaitParameters, got {type(params).__name__}")
    feet = _check_nominal_feet(nominal_feet)
    phases, swings, footholds = _schedule(feet, params)
    times = np.linspace(0.0, params.duration, params.n_samples)
    trunk = _trunk_motion(*_com_path(phases, params, times), params)
    feet_out = {leg: _foot_trajectory(footholds[leg], swings, leg, params, times) for leg in LEGS}
    gait = Gait(
        times=times,
        **trunk,
        foot_positions={leg: feet_out[leg][0] for leg in LEGS},
        foot_velocities={leg: feet_out[leg][1] for leg in LEGS},
        foot_accelerations={leg: feet_out[leg][2] for leg in LEGS},
        stance={leg: feet_out[leg][3] for leg in LEGS},
        phases=[(p.name, p.t_start, p.t_end) for p in phases],
        swings=swings,
        footholds=footholds,
        parameters=params,
    )
    _verify_margin(gait, phases)
    return gait
