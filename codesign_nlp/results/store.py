"""Result records of a solve: ``result.json`` and ``solution.npz``.

Every solver writes the same schema (see :func:`result_record`); files are
written atomically (a temporary file in the same folder, then ``os.replace``),
so a crash never leaves a half-written result.
"""

from __future__ import annotations

import platform
from pathlib import Path

import casadi
import numpy as np
import pinocchio

from codesign_nlp.version import __version__
from codesign_nlp.io import write_json_atomic, write_npz_atomic

__all__ = [
    "result_record",
    "versions",
    "write_result",
]


def versions() -> dict[str, str]:
    """Versions of codesign_nlp and of the libraries that computed a result."""
    return {
        "codesign_nlp": __version__,
        "casadi": casadi.__version__,
        "pinocchio": pinocchio.__version__,
        "numpy": np.__version__,
        "python": platform.python_version(),
    }


def result_record(problem, nlp, result, x_initial: np.ndarray) -> dict:
    """The ``result.json`` dictionary of one solver run.

    Keys: problem (path, sha256), solver, status, success, iterations,
    wall_time_s, effort_initial, effort_final [N^2 m^2 s], tracking_rms_m
    (final) and tracking_rms_initial_m [m], max_constraint_violation, design
    (variable name -> value), design_initial, link_lengths_m and
    link_lengths_initial_m (``"parent->child"`` -> [m]),
    jacobian_evaluations, history (per-iteration effort), versions; for
    robots with contacts leg_lengths_initial_m and leg_lengths_m (chain ->
    ``"parent->child"`` -> [m]); and the NLP's :meth:`metrics` (e.g.
    base_equation_residual_max, friction_margin_min_n).
    """
    names = list(nlp.parametrization.names)
    x = result.x
    finite = bool(np.all(np.isfinite(x)))
    record = {
        "problem": {"path": str(problem.path), "sha256": problem.sha256, "name": problem.name},
        "solver": result.solver,
        "status": result.status,
        "success": bool(result.success),
        "iterations": int(result.iterations),
        "wall_time_s": float(result.wall_time_s),
        "effort_initial": float(result.effort_initial),
        "effort_final": float(result.effort_final),
        "tracking_rms_initial_m": nlp.tracking_rms(x_initial),
        "tracking_rms_m": nlp.tracking_rms(x) if finite else None,
        "max_constraint_violation": nlp.constraint_violation(x) if finite else None,
        "design_initial": dict(zip(names, map(float, nlp.design_values(x_initial)))),
        "design": dict(zip(names, map(float, nlp.design_values(x)))) if finite else None,
        "link_lengths_initial_m": nlp.design(x_initial).link_lengths(),
        "link_lengths_m": nlp.design(x).link_lengths() if finite else None,
        "jacobian_evaluations": int(result.jacobian_evaluations),
        "history": result.history,
        "versions": versions(),
    }
    if nlp.has_contacts:  # per-leg link lengths of legged robots (thesis Table 4.2)
        record["leg_lengths_initial_m"] = leg_lengths(nlp, x_initial)
        record["leg_lengths_m"] = leg_lengths(nlp, x) if finite else None
    record.update(nlp.metrics(x) if finite else dict.fromkeys(nlp.metric_names))
    return _finite_or_none(record)


def leg_lengths(nlp, x: np.ndarray) -> dict[str, dict[str, float]]:
    """Per leg, the length of each link of its chain [m] (``"parent->child"``)."""
    lengths = nlp.design(x).link_lengths()
    out = {}
    for task in nlp.tasks:
        frames = list(task.chain) + [task.end_effector]
        out[task.name] = {
            f"{a}->{b}": lengths[f"{a}->{b}"] for a, b in zip(frames[:-1], frames[1:]) if f"{a}->{b}" in lengths
        }
    return out


def _finite_or_none(value):
    """Replace NaN/inf floats by None so result.json stays strict JSON."""
    if isinstance(value, float):
        return value if np.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _finite_or_none(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_finite_or_none(v) for v in value]
    return value


def solution_arrays(nlp, x: np.ndarray, x_initial: np.ndarray) -> dict[str, np.ndarray]:
    """Arrays of ``solution.npz``: frames, control points, sampled motion, torques."""
    arrays = {
        "frame_names": np.array(nlp.design0.names),
        "frames_initial": nlp.design(x_initial).placements_array(),
        "frames": nlp.design(x).placements_array(),
        "x": x,
        "x_initial": x_initial,
    }
    for task in nlp.tasks:
        for label, values in (("", x), ("initial_", x_initial)):
            q, dq, ddq = nlp.motion(values, task)
            arrays[f"{task.name}/{label}control_points"] = nlp.control_points(values, task)
            arrays[f"{task.name}/{label}q"] = q
            arrays[f"{task.name}/{label}dq"] = dq
            arrays[f"{task.name}/{label}ddq"] = ddq
            arrays[f"{task.name}/{label}tau"] = nlp.torques(values, task)
        arrays[f"{task.name}/times"] = task.times
        arrays[f"{task.name}/reference"] = task.reference
        arrays[f"{task.name}/joints"] = np.array(task.chain)
        if nlp.has_contacts:  # ground reaction on the foot, world frame [N]
            arrays[f"{task.name}/forces"] = nlp.forces(x, task)
            arrays[f"{task.name}/initial_forces"] = nlp.forces(x_initial, task)
            arrays[f"{task.name}/stance"] = np.asarray(task.stance)
    return arrays


def write_result(out_dir: Path, record: dict, arrays: dict[str, np.ndarray]) -> None:
    """Write ``result.json`` and ``solution.npz`` atomically into out_dir."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    write_npz_atomic(out_dir / "solution.npz", **arrays)
    write_json_atomic(out_dir / "result.json", record)
