"""From a problem statement to scenarios and sampled chains.

A problem's ``[[tasks]]`` are fixed-base scenarios of one chain each (the
base frame is the world; gravity is a constant base acceleration); its
``[gait]`` is one scenario of every leg on the gait's prescribed trunk
motion, with contact forces at the stance samples and the trunk's
Newton-Euler equation. Both end as :class:`~codesign_nlp.nlp.base.Scenario`
and :class:`~codesign_nlp.nlp.base.ChainTranscription` records; nothing
after this module knows which kind of problem it came from.
"""

from __future__ import annotations

from dataclasses import replace
from functools import partial

import numpy as np

from codesign_nlp.dynamics.chain import chain_frames
from codesign_nlp.model.design import Design
from codesign_nlp.nlp.base import ChainTranscription, Scenario
from codesign_nlp.nlp.quadrature import gauss_rule

__all__ = [
    "AXES",
    "DEFAULT_CHECK_DIVISIONS",
    "DEFAULT_CHECK_MARGIN",
    "band_times",
    "build_scenarios",
]

DEFAULT_CHECK_DIVISIONS = 4
"""With ``quadrature = "gauss"`` and no ``tracking.check_step``, the band is
also imposed every ``sample_step / DEFAULT_CHECK_DIVISIONS``."""

DEFAULT_CHECK_MARGIN = 0.05
"""With ``quadrature = "gauss"`` and no ``tracking.check_margin``, the imposed
band is ``(1 - DEFAULT_CHECK_MARGIN) tolerance``. Measured on
spatial_3r_helix.toml (tolerance 1e-4 m, sample step 0.05 s, no margin): the
largest error on the ``Delta t / 20`` grid exceeded the band by 16 % with the
band at the samples and midpoints, 3.5 % at ``Delta t / 3``, 1.8 % at
``Delta t / 4``, 0.4 % at ``Delta t / 8`` (the error peaks sharply where
the band is active), hence ``Delta t / 4`` with a 5 % margin."""

AXES = {"x": 0, "y": 1, "z": 2}
"""Tracked-axis names of a problem file -> position component."""


def _basis(spline, times: np.ndarray) -> np.ndarray:
    """(3, N, n_control) value, first and second derivative basis at the samples (eq. 3.2.10)."""
    return np.stack([spline.basis(times, derivative=d) for d in range(3)])


def band_times(times: np.ndarray, check_step: float | None) -> np.ndarray:
    """Times of the grid of step ~``check_step`` on ``[t_0, t_N]`` that are not samples [s] (empty for None)."""
    if check_step is None:
        return np.zeros(0)
    duration = float(times[-1] - times[0])
    grid = np.linspace(times[0], times[-1], max(int(np.ceil(duration / check_step - 1e-9)), 1) + 1)
    gap = np.abs(grid[:, None] - times[None, :]).min(axis=1)
    return grid[gap > 1e-9 * max(duration, 1.0)]


def _fixed_rotation(rotation: np.ndarray, times: np.ndarray) -> np.ndarray:
    """``rotation`` (3, 3) at every time: (M, 3, 3)."""
    return np.broadcast_to(rotation, (len(times), 3, 3)).copy()


def _orientation_target(spec, design0: Design, chain):
    """``times (M,) -> (M, 3, 3)`` ``R_ref(t)`` of a task's ``[tasks.orientation]``: the trajectory's rotations
    (``keep = "trajectory"``), or a fixed rotation: given, or the tool's at ``motion.initial_q``."""
    if spec.orientation.follow_trajectory:
        return partial(spec.trajectory.rotations, duration=spec.duration)
    if spec.orientation.rotation is not None:
        return partial(_fixed_rotation, np.asarray(spec.orientation.rotation, dtype=float))
    q = np.zeros((1, len(chain)))
    q[0, : len(spec.motion.initial_q)] = spec.motion.initial_q
    pose = chain_frames(design0.screws(chain), q)[0, -1] @ design0.placement(spec.end_effector)
    return partial(_fixed_rotation, pose[:3, :3].copy())


def _task_scenarios(problem, design0: Design, offset: int):
    """One fixed-base scenario and chain per ``[[tasks]]`` entry."""
    gravity = np.asarray(problem.gravity, dtype=float)
    base_acceleration = np.concatenate([-gravity, np.zeros(3)])  # gravity as a base acceleration
    limits = problem.constraints.joint_limits or {}
    joint_names = design0.joint_names
    scenarios, chains = [], []
    for spec in problem.tasks:
        chain = design0.chain(spec.end_effector)
        spline = spec.build_spline()
        times = spec.sample_times()
        joint_limits = None
        if limits:
            joint_limits = np.array([limits.get(n, (-np.inf, np.inf)) for n in chain], dtype=float)
        reference = np.asarray(spec.reference_positions(), dtype=float)
        N = len(times)
        reference_at = partial(spec.trajectory.positions, duration=spec.duration)
        effort, effort_basis = None, None
        check_step, margin = spec.tracking.check_step, spec.tracking.check_margin
        if problem.objective.quadrature == "gauss":
            effort = gauss_rule(spline.knots)
            effort_basis = _basis(spline, effort.times)
            if check_step is None:
                check_step = spec.sample_step / DEFAULT_CHECK_DIVISIONS
            if margin is None:
                margin = DEFAULT_CHECK_MARGIN
        extra = band_times(times, check_step)
        band_basis, band_reference = None, None
        orientation_at = None if spec.orientation is None else _orientation_target(spec, design0, chain)
        band_orientation = None
        if extra.size:
            band_basis = spline.basis(extra)
            band_reference = np.asarray(reference_at(extra), dtype=float)
            if orientation_at is not None:
                band_orientation = orientation_at(extra)
        chains.append(
            ChainTranscription(
                name=spec.name, label=spec.name, end_effector=spec.end_effector, chain=chain,
                joint_indices=tuple(joint_names.index(n) for n in chain), scenario=len(scenarios),
                times=times, dt=float(spec.sample_step), reference=reference, world_reference=reference,
                axes=tuple(AXES[a] for a in spec.tracking.axes), tolerance=float(spec.tracking.tolerance),
                basis=_basis(spline, times), offset=offset, n_control=spline.n_control,
                weight=float(problem.objective.weight), joint_limits=joint_limits,
                initial_q=np.asarray(spec.motion.initial_q, dtype=float),
                stance=np.zeros(N, dtype=bool), stance_samples=np.zeros(0, dtype=np.int64),
                spline=spline, effort=effort, effort_basis=effort_basis, band_basis=band_basis,
                band_reference=band_reference, reference_at=reference_at, band_margin=float(margin or 0.0),
                orientation=None if orientation_at is None else orientation_at(times),
                band_orientation=band_orientation, orientation_at=orientation_at,
                orientation_tolerance=0.0 if spec.orientation is None else float(spec.orientation.tolerance),
            )
        )
        offset += chains[-1].n_variables
        scenarios.append(
            Scenario(
                name=spec.name, times=times, dt=float(spec.sample_step), base_acceleration=base_acceleration,
                base_velocity=None, base_rotation=None, base_position=None, chains=(len(chains) - 1,),
                trunk_equation=False,
            )
        )
    return scenarios, chains, offset


def _gait_scenario(problem, design0: Design, offset: int, scenario_index: int, chain_index: int):
    """The gait scenario: every leg on the prescribed trunk motion, with contacts and the trunk equation."""
    gait = problem.build_gait(design0)
    spec = problem.gait
    times = gait.times
    dt = float(spec.parameters.sample_step)
    R = np.asarray(gait.trunk_rotation, dtype=float)
    gravity = np.asarray(problem.gravity, dtype=float)
    # a_0 = dV_b - (R_b^T g, 0)  (docs/conventions.md)
    base_acceleration = np.asarray(gait.trunk_acceleration, dtype=float).copy()
    base_acceleration[:, :3] -= np.einsum("tji,j->ti", R, gravity)
    spline = spec.build_spline()
    basis = _basis(spline, times)
    joint_names = design0.joint_names
    chains = []
    for leg, frame in spec.feet.items():
        chain = design0.chain(frame)
        world = np.asarray(gait.foot_positions[leg], dtype=float)
        stance_samples = np.flatnonzero(gait.stance[leg])
        ramp = gait.force_ramp(leg)[stance_samples]
        chains.append(
            ChainTranscription(
                name=leg, label=f"leg {leg}", end_effector=frame, chain=chain,
                joint_indices=tuple(joint_names.index(n) for n in chain), scenario=scenario_index,
                times=times, dt=dt, reference=np.einsum("tji,tj->ti", R, world - gait.trunk_position),
                world_reference=world, axes=(0, 1, 2), tolerance=float(spec.tolerance), basis=basis,
                offset=offset, n_control=spline.n_control, weight=float(problem.objective.weight),
                joint_limits=None, initial_q=np.zeros(0), stance=np.asarray(gait.stance[leg], dtype=bool),
                stance_samples=stance_samples, spline=spline, force_ramp=ramp if np.any(ramp < 1.0) else None,
                force_ramp_duration=float(spec.parameters.force_ramp_duration),
            )
        )
        offset += chains[-1].n_variables
    scenario = Scenario(
        name="gait", times=times, dt=dt, base_acceleration=base_acceleration,
        base_velocity=np.asarray(gait.trunk_velocity, dtype=float), base_rotation=R,
        base_position=np.asarray(gait.trunk_position, dtype=float),
        chains=tuple(range(chain_index, chain_index + len(chains))), trunk_equation=True,
    )
    return scenario, chains, offset, gait


def build_scenarios(problem, design0: Design, n_design: int):
    """Scenarios and chains of a problem, with their variable offsets.

    Args:
        problem: A loaded :class:`~codesign_nlp.problem.spec.Problem`.
        design0: Its initial design.
        n_design: Number of design variables (the first entries of x).

    Returns:
        ``(scenarios, chains, n_variables, gait)``: the control points of the
        chains follow the design variables in chain order, then the force
        variables of every chain with stance samples, in chain order; the
        chains named by ``[constraints.singularity]`` carry its kind and margin;
        ``gait`` is the built :class:`~codesign_nlp.problem.gait.Gait` or None.
    """
    scenarios, chains, offset = _task_scenarios(problem, design0, n_design)
    gait = None
    if problem.gait is not None:
        scenario, legs, offset, gait = _gait_scenario(problem, design0, offset, len(scenarios), len(chains))
        scenarios.append(scenario)
        chains += legs
    margin = problem.constraints.singularity
    placed = []
    for chain in chains:
        if margin is not None and chain.name in margin.tasks:
            chain = replace(chain, singularity=margin.kind, singularity_margin=float(margin.margin))
        if chain.has_contact:
            placed.append(replace(chain, force_offset=offset))
            offset += chain.n_forces
        else:
            placed.append(chain)
    return scenarios, placed, offset, gait
