"""Check a solve in MuJoCo and write ``verify.json``: :func:`verify_result`, for every robot.

:func:`verify_result` reads a ``codesign solve`` folder through
:func:`~codesign_nlp.results.store.load_result` and checks both designs
(``"initial"`` and ``"optimised"``):

* a fixed-base arm: every task replayed (:func:`~codesign_nlp.verify.arm_simulation.simulate_result_task`)
  and compared with the plan (:class:`~codesign_nlp.verify.thresholds.VerificationThresholds`);
* a legged robot (the problem has a ``[gait]``): the gait walked on a floor
  (:func:`~codesign_nlp.verify.legged_simulation.simulate_result_design`); it passes
  when it neither falls, diverges nor drifts off the gait
  (:class:`~codesign_nlp.verify.thresholds.LeggedThresholds`).

Both reports hold ``result_dir``, ``problem`` (path, name, sha256 of the file
now and ``sha256_matches`` against ``result.json``), ``simulator`` (MuJoCo
version, timestep [s], integrator, ...), ``controller`` (law and gains),
``thresholds``, ``designs``, ``render``, ``warnings`` and ``passed``; the
legged one also ``kind: "legged"`` and ``comparison`` (next to thesis Table
4.2, :data:`THESIS_TABLE_4_2`).
"""

from __future__ import annotations

import sys
from pathlib import Path

import mujoco
import numpy as np

from codesign_nlp.exceptions import CodesignError
from codesign_nlp.io import write_json_atomic
from codesign_nlp.model.actuators import energy_figures
from codesign_nlp.results.store import DESIGN_LABELS, LoadedResult, load_result
from codesign_nlp.verify.arm_simulation import ArmVerification, SimulationResult, simulate_result_task
from codesign_nlp.verify.legged_simulation import LeggedSimulationResult, LeggedVerification, simulate_result_design
from codesign_nlp.verify.metrics import finite_or_none, relative_change, relative_difference, sampled_joule_energy
from codesign_nlp.verify.mujoco_model import MujocoSettings
from codesign_nlp.verify.render import render_all
from codesign_nlp.verify.thresholds import LeggedThresholds, VerificationThresholds

__all__ = [
    "THESIS_TABLE_4_2",
    "verify_result",
]

THESIS_TABLE_4_2 = {
    "effort_matlab": {"initial": 4477.644, "optimised": 3660.171},
    "effort_mujoco": {"initial": 5599.212, "optimised": 4025.264},
}
_INITIAL_FOOT_TOLERANCE = 1e-3  # [m] planned feet start on the floor to this
_LEGGED_RENDER_SKIPPED = "not supported for legged results"


def _header(loaded: LoadedResult, settings: MujocoSettings) -> dict:
    """``result_dir``, ``problem`` and the start of ``simulator``, common to every report."""
    problem = loaded.problem
    return {
        "result_dir": str(loaded.directory.resolve()),
        "problem": {
            "path": str(problem.path),
            "name": problem.name,
            "sha256": problem.sha256,
            "sha256_matches": loaded.sha256_matches,
        },
        "simulator": {"mujoco": mujoco.__version__, "timestep_s": settings.timestep, "integrator": settings.integrator},
    }


# ================================================================= actuators
def _motor_energies(loaded: LoadedResult, label: str, simulations) -> dict:
    """Gear ratios, armature and the motors' planned and simulated energies of one design [J] on the sample
    rule (the simulated from the control law and the measured joint rates at the samples; empty without
    ``[[actuators]]``): Joule losses, positive mechanical work and electrical energy (one supply per chain,
    ``objective.regeneration_efficiency``; :func:`~codesign_nlp.model.actuators.energy_figures`)."""
    if not loaded.problem.actuators:
        return {}
    problem = loaded.problem
    actuators = loaded.actuator_set()
    ratios = loaded.joint_gear_ratios(label)
    index = {joint: i for i, joint in enumerate(actuators.joint_names)}
    design = problem.build_design()
    ends = list(problem.gait.feet.values()) if problem.gait is not None else [t.end_effector for t in problem.tasks]
    chains = [set(design.chain(end)) for end in ends]
    planned = dict.fromkeys(("joule_j", "positive_work_j", "electrical_j"), 0.0)
    simulated = dict.fromkeys(planned, 0.0)
    for simulation in simulations:
        columns = [index[joint] for joint in simulation.joint_names]
        data = (
            np.array([ratios.get(joint, 1.0) for joint in simulation.joint_names]),
            actuators.resistance[columns], actuators.torque_constant[columns],
        )
        done = np.all(np.isfinite(simulation.tau_at_samples), axis=1)
        planned["joule_j"] += sampled_joule_energy(simulation.tau_planned_at_samples[done], simulation.sample_step,
                                                   *data)
        simulated["joule_j"] = simulated["joule_j"] + (
            sampled_joule_energy(simulation.tau_at_samples, simulation.sample_step, *data) if done.all() else np.nan
        )
        if simulation.dq_at_samples is None:
            planned["positive_work_j"] = planned["electrical_j"] = np.nan
            simulated["positive_work_j"] = simulated["electrical_j"] = np.nan
            continue
        weights = np.full(int(done.sum()), simulation.sample_step)
        for chain in chains:  # one supply per chain, as the planner
            group = [i for i, joint in enumerate(simulation.joint_names) if joint in chain]
            if not group:
                continue
            motor = actuators.has_motor[[columns[i] for i in group]]
            args = (data[0][group], data[1][group], data[2][group], motor, weights,
                    problem.objective.regeneration_efficiency)
            plan = energy_figures(simulation.tau_planned_at_samples[done][:, group],
                                  simulation.dq_planned_at_samples[done][:, group], *args)
            sim = energy_figures(simulation.tau_at_samples[done][:, group], simulation.dq_at_samples[done][:, group],
                                 *args) if done.all() else dict.fromkeys(planned, np.nan)
            for key in ("positive_work_j", "electrical_j"):
                planned[key] += plan[key]
                simulated[key] = simulated[key] + sim[key]
    out = {
        "gear_ratios": ratios,
        "armature_kg_m2": loaded.armature(label),
    }
    for key, name in (("joule_j", "joule"), ("positive_work_j", "positive_work"), ("electrical_j", "electrical")):
        unit = "_j" if name == "positive_work" else "_energy_j"
        out[f"planned_{name}{unit}"] = finite_or_none(planned[key])
        out[f"simulated_{name}{unit}"] = finite_or_none(simulated[key])
        out[f"{name}_relative_difference"] = relative_change(finite_or_none(simulated[key]),
                                                             finite_or_none(planned[key]))
    return out


# ====================================================================== arms
def _task_entry(simulation: SimulationResult, thresholds: VerificationThresholds) -> dict:
    rel = simulation.effort_relative_difference
    ee_rms = simulation.end_effector_tracking_rms
    checks = {
        "effort": bool(abs(rel) <= thresholds.effort_relative_tolerance),
        "end_effector_tracking": bool(ee_rms is not None and ee_rms <= thresholds.max_end_effector_rms),
        "not_fallen": not simulation.fell,
        "not_diverged": not simulation.diverged,
    }
    return {
        "planned_effort": finite_or_none(simulation.planned_effort),
        "simulated_effort": finite_or_none(simulation.simulated_effort),
        "effort_relative_difference": finite_or_none(rel),
        "planned_effort_integral": finite_or_none(simulation.planned_effort_integral),
        "simulated_effort_integral": finite_or_none(simulation.simulated_effort_integral),
        "effort_integral_relative_difference": finite_or_none(simulation.effort_integral_relative_difference),
        "joint_tracking_rms_rad": finite_or_none(simulation.joint_tracking_rms),
        "joint_tracking_max_rad": finite_or_none(simulation.joint_tracking_max),
        "end_effector_tracking_rms_m": finite_or_none(ee_rms),
        "end_effector_tracking_max_m": finite_or_none(simulation.end_effector_tracking_max),
        "end_effector_plan_rms_m": finite_or_none(simulation.end_effector_plan_rms),
        "max_abs_torque_Nm": finite_or_none(float(np.max(np.abs(simulation.tau)))),
        "fell": simulation.fell,
        "diverged": simulation.diverged,
        "interpolation": simulation.interpolation,
        "timestep_s": simulation.timestep,
        "n_steps": int(simulation.times.size - 1),
        "checks": checks,
        "passed": all(checks.values()),
    }


def _verify_arm(loaded: LoadedResult, options: ArmVerification, render: bool) -> dict:
    """The report of a fixed-base result: every task of both designs."""
    tasks_of_problem = loaded.problem.tasks
    designs = {}
    simulations = {}
    for label in DESIGN_LABELS:
        tasks = {}
        for task in tasks_of_problem:
            simulation = simulate_result_task(loaded, task, label, options)
            simulations[(label, task.name)] = simulation
            tasks[task.name] = _task_entry(simulation, options.thresholds)
        planned = sum(simulations[(label, t.name)].planned_effort for t in tasks_of_problem)
        simulated = sum(simulations[(label, t.name)].simulated_effort for t in tasks_of_problem)
        designs[label] = {
            "tasks": tasks,
            "planned_effort": planned,
            "simulated_effort": finite_or_none(simulated),
            "effort_relative_difference": finite_or_none(relative_difference(simulated, planned)),
            "planner_reported_effort": loaded.reported_effort(label),
            "passed": all(t["passed"] for t in tasks.values()),
            **_motor_energies(loaded, label, [simulations[(label, t.name)] for t in tasks_of_problem]),
        }
    rendered = {"requested": bool(render), "files": [], "skipped": None}
    if render:
        rendered.update(render_all(loaded.directory / "frames", simulations))
    report = _header(loaded, options.settings)
    report["simulator"].update(
        torque_input="data.qfrc_applied on the joint dofs, held constant over each step", base="fixed"
    )
    report.update(
        controller=options.controller.as_dict(),
        thresholds=options.thresholds.as_dict(),
        designs=designs,
        render=rendered,
        warnings=list(loaded.warnings),
        passed=all(d["passed"] for d in designs.values()),
    )
    return report


# ==================================================================== legged
def _design_entry(
    simulation: LeggedSimulationResult, reported: float | None, leg_lengths: dict | None, thresholds: LeggedThresholds
) -> dict:
    planned, simulated = simulation.planned_effort, simulation.simulated_effort
    drift = finite_or_none(simulation.trunk_position_error_max)
    checks = {
        "not_fallen": not simulation.fell,
        "not_diverged": not simulation.diverged,
        "trunk_drift": thresholds.max_trunk_drift is None or (drift is not None and drift <= thresholds.max_trunk_drift),
    }
    tau = simulation.tau[np.all(np.isfinite(simulation.tau), axis=1)]
    return {
        "planned_effort": finite_or_none(planned),
        "simulated_effort": finite_or_none(simulated),
        "effort_relative_difference": relative_change(finite_or_none(simulated), planned),
        "planned_effort_integral": finite_or_none(simulation.planned_effort_integral),
        "simulated_effort_integral": finite_or_none(simulation.simulated_effort_integral),
        "effort_integral_relative_difference": relative_change(
            finite_or_none(simulation.simulated_effort_integral), simulation.planned_effort_integral
        ),
        "planner_reported_effort": reported,
        "joint_tracking_rms_rad": finite_or_none(simulation.joint_tracking_rms),
        "joint_tracking_max_rad": finite_or_none(simulation.joint_tracking_max),
        "foot_tracking_rms_m": finite_or_none(simulation.foot_tracking_rms),
        "foot_tracking_max_m": finite_or_none(simulation.foot_tracking_max),
        "foot_force_error_rms_n": finite_or_none(simulation.foot_force_error_rms),
        "trunk_position_error_final_m": finite_or_none(simulation.trunk_position_error_final),
        "trunk_position_error_max_m": finite_or_none(simulation.trunk_position_error_max),
        "trunk_tilt_max_rad": finite_or_none(simulation.trunk_tilt_max),
        "trunk_height_min_m": finite_or_none(simulation.trunk_height_min),
        "max_abs_torque_Nm": finite_or_none(float(np.max(np.abs(tau)))) if tau.size else None,
        "initial_foot_height_max_m": finite_or_none(float(np.max(np.abs(simulation.initial_foot_heights)))),
        "fell": bool(simulation.fell),
        "fell_at_s": simulation.fell_at,
        "fall_reason": simulation.fall_reason,
        "diverged": bool(simulation.diverged),
        "completed_fraction": simulation.completed_fraction,
        "duration_s": float(simulation.times[-1] - simulation.times[0]),
        "timestep_s": simulation.timestep,
        "n_steps": int(simulation.times.size - 1),
        "leg_lengths_m": leg_lengths,
        "checks": checks,
        "passed": all(checks.values()),
    }


def _thesis_comparison(designs: dict) -> dict:
    """Relative effort change optimised vs initial, planned and simulated, next to thesis Table 4.2."""
    thesis = THESIS_TABLE_4_2
    return {
        "planned_effort_change": relative_change(designs["optimised"]["planned_effort"], designs["initial"]["planned_effort"]),
        "simulated_effort_change": relative_change(
            designs["optimised"]["simulated_effort"], designs["initial"]["simulated_effort"]
        ),
        "thesis_table_4_2": {
            **thesis,
            "effort_matlab_change": relative_change(thesis["effort_matlab"]["optimised"], thesis["effort_matlab"]["initial"]),
            "effort_mujoco_change": relative_change(thesis["effort_mujoco"]["optimised"], thesis["effort_mujoco"]["initial"]),
        },
    }


def _verify_legged(loaded: LoadedResult, options: LeggedVerification, render: bool) -> dict:
    """The report of a legged result: both designs walk the gait."""
    if render:
        print("codesign verify: rendering is not supported for legged results (skipped)", file=sys.stderr)
    designs = {}
    warnings = list(loaded.warnings)
    for label in DESIGN_LABELS:
        _, simulation = simulate_result_design(loaded, label, options)
        designs[label] = _design_entry(
            simulation, loaded.reported_effort(label), loaded.recorded_leg_lengths(label), options.thresholds
        )
        designs[label].update(_motor_energies(loaded, label, [simulation]))
        height = designs[label]["initial_foot_height_max_m"]
        if height is None or height > _INITIAL_FOOT_TOLERANCE:
            warnings.append(
                f"{label} design: a foot starts {height} m off its planned height z = 0 (contact spheres "
                f"touch the floor at z = -{options.foot_radius} m when the foot point is at z = 0)"
            )
    settings = options.settings
    report = {"kind": "legged", **_header(loaded, settings)}
    report["simulator"].update(
        friction=settings.friction,
        condim=settings.condim,
        cone=settings.cone,
        contact_solref=list(settings.contact_solref),
        contact_solimp=list(settings.contact_solimp),
        foot_radius_m=float(options.foot_radius),
        floor_z_m=-float(options.foot_radius),
        base="floating",
        torque_input="data.qfrc_applied on the joint dofs (kd as implicit joint damping), held over each step",
        start="planned state at t = 0 (trunk pose/twist from the gait, joints q(0), dq(0))",
    )
    report.update(
        controller=options.controller.as_dict(),
        thresholds=options.thresholds.as_dict(),
        designs=designs,
        comparison=_thesis_comparison(designs),
        render={"requested": bool(render), "files": [], "skipped": _LEGGED_RENDER_SKIPPED if render else None},
        warnings=warnings,
        passed=all(d["passed"] for d in designs.values()),
    )
    return report


# ===================================================================== entry
def verify_result(
    result_dir: str | Path,
    *,
    render: bool = False,
    arm: ArmVerification | None = None,
    legged: LeggedVerification | None = None,
) -> dict:
    """Simulate both designs of a solve in MuJoCo; write ``verify.json`` (atomically, into ``result_dir``).

    A problem with a ``[gait]`` is walked as a legged robot, any other
    fixed-base problem replayed task by task (module docstring).

    ``verify.json`` of an arm: ``designs`` holds for ``"initial"`` and
    ``"optimised"``: ``tasks`` (task name -> planned/simulated effort
    (sampled, eq. 3.3.22) and their relative difference, the same for the
    integrals over the simulation, joint tracking RMS/max [rad], end-effector
    tracking RMS/max against the reference [m] and RMS against the planned
    motion [m], largest torque, ``fell``, ``diverged``, interpolation,
    timestep, ``checks`` and ``passed``), the totals over the tasks
    (``planned_effort``, ``simulated_effort``, ``effort_relative_difference``:
    the Table 4.2 "Effort (Matlab)" / "Effort (MuJoCo)" pair, unweighted),
    the planner's own weighted total from ``result.json``
    (``planner_reported_effort``) and ``passed``; ``render``: requested,
    written files, reason when skipped.

    ``verify.json`` of a legged robot: ``designs`` holds per design the
    efforts sampled and integrated, tracking, trunk drift and fall
    (:func:`_design_entry`); ``comparison`` the relative effort change
    optimised vs initial next to thesis Table 4.2; ``passed``: neither design
    fell, diverged or drifted beyond ``thresholds.max_trunk_drift``.

    Args:
        result_dir: A ``codesign solve`` output folder.
        render: Also save PNG frames of an arm to ``result_dir/frames``
            (skipped with a printed message when no OpenGL context can be
            made, or for a legged robot).
        arm: How an arm is checked (default :class:`ArmVerification()`).
        legged: How a legged robot is checked (default
            :class:`LeggedVerification()`).

    Returns:
        The ``verify.json`` dictionary.

    Raises:
        CodesignError: missing or invalid files, a floating-base problem
            without a gait.
    """
    loaded = load_result(result_dir)
    problem = loaded.problem
    if problem.gait is not None:
        report = _verify_legged(loaded, LeggedVerification() if legged is None else legged, render)
    elif problem.floating_base:
        raise CodesignError(
            f"{loaded.result_file}: problem '{problem.name}' has a floating base but no [gait]; "
            "only gait (legged) problems can be verified with a floating base"
        )
    else:
        report = _verify_arm(loaded, ArmVerification() if arm is None else arm, render)
    write_json_atomic(loaded.directory / "verify.json", report)
    return report
