"""``codesign verify``: replay a solve's motions in MuJoCo and write verify.json."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from codesign_nlp.app.commands.arguments import EXIT_SOLVER_FAILED, finite_number
from codesign_nlp.verify.controllers import LeggedController
from codesign_nlp.verify.legged_simulation import LeggedVerification
from codesign_nlp.verify.report import verify_result

__all__ = ["add_arguments", "run"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The arguments of the subcommand."""
    parser.add_argument("result_dir", type=Path, help="folder with result.json and solution.npz")
    parser.add_argument("--render", action="store_true", help="also save PNG frames to DIR/frames (needs MUJOCO_GL)")
    parser.add_argument("--kp", type=finite_number, default=None, help="legged: joint stiffness [N m/rad] (default 300)")
    parser.add_argument("--kd", type=finite_number, default=None, help="legged: joint damping [N m s/rad] (default 3)")
    parser.add_argument("--kf", type=finite_number, default=None, help="legged: foot-force feedback gain [-] (default 0.5)")


def _format_number(value, spec: str) -> str:
    return "n/a" if value is None else format(value, spec)


def _print_legged_verify(report: dict, result_dir: Path) -> int:
    """Table of a legged verify.json; exit 0 if both designs walked the gait (no fall, no
    divergence, trunk drift within the threshold), 2 otherwise."""
    designs = report["designs"]
    rows = [
        ("planned effort [N^2 m^2 s]", "planned_effort", "12.3f"),
        ("simulated effort (sampled)", "simulated_effort", "12.3f"),
        ("simulated effort (integral)", "simulated_effort_integral", "12.3f"),
        ("sim/planned - 1 [%]", "effort_relative_difference", "pct"),
        ("joint tracking RMS [rad]", "joint_tracking_rms_rad", "12.2e"),
        ("joint tracking max [rad]", "joint_tracking_max_rad", "12.2e"),
        ("foot tracking RMS [m]", "foot_tracking_rms_m", "12.2e"),
        ("foot tracking max [m]", "foot_tracking_max_m", "12.2e"),
        ("foot force error RMS [N]", "foot_force_error_rms_n", "12.2f"),
        ("trunk drift final [m]", "trunk_position_error_final_m", "12.2e"),
        ("trunk drift max [m]", "trunk_position_error_max_m", "12.2e"),
        ("trunk tilt max [rad]", "trunk_tilt_max_rad", "12.2e"),
        ("max |torque| [N m]", "max_abs_torque_Nm", "12.2f"),
    ]
    if "planned_electrical_energy_j" in designs["initial"]:  # [[actuators]]: the motors' energies at the samples
        for title, name, unit in (("Joule", "joule", "_energy_j"), ("pos. work", "positive_work", "_j"),
                                  ("electrical", "electrical", "_energy_j")):
            rows += [(f"{title} planned [J]", f"planned_{name}{unit}", "12.3f"),
                     (f"{title} sim/planned - 1 [%]", f"{name}_relative_difference", "pct")]
    print(f"{'':<30} {'initial':>12} {'optimised':>12}")
    for title, key, spec in rows:
        cells = []
        for label in ("initial", "optimised"):
            value = designs[label][key]
            if spec == "pct":
                cells.append(_format_number(None if value is None else 100 * value, "+12.2f"))
            else:
                cells.append(_format_number(value, spec))
        print(f"{title:<30} {cells[0]:>12} {cells[1]:>12}")
    fell = ["yes, t = %.3f s: %s" % (designs[l]["fell_at_s"], designs[l]["fall_reason"]) if designs[l]["fell"] else "no"
            for l in ("initial", "optimised")]
    print(f"{'fell':<30} {fell[0]:>12} {fell[1]:>12}")
    passed = ["yes" if designs[l]["passed"] else "NO (" + ", ".join(k for k, ok in designs[l]["checks"].items() if not ok) + ")"
              for l in ("initial", "optimised")]
    print(f"{'passed':<30} {passed[0]:>12} {passed[1]:>12}")
    comparison = report["comparison"]
    thesis = comparison["thesis_table_4_2"]

    def pct(value):
        return _format_number(None if value is None else 100 * value, "+.1f") + "%"

    print(f"effort change optimised vs initial: planned {pct(comparison['planned_effort_change'])}, "
          f"simulated {pct(comparison['simulated_effort_change'])}; thesis Table 4.2: Matlab "
          f"{thesis['effort_matlab']['initial']} -> {thesis['effort_matlab']['optimised']} "
          f"({pct(thesis['effort_matlab_change'])}), MuJoCo {thesis['effort_mujoco']['initial']} -> "
          f"{thesis['effort_mujoco']['optimised']} ({pct(thesis['effort_mujoco_change'])})")
    controller, simulator = report["controller"], report["simulator"]
    print(f"controller: {controller['law']}; kp {controller['kp_Nm_per_rad']} N m/rad, kd {controller['kd_Nms_per_rad']} "
          f"N m s/rad, kf {controller['kf']}; MuJoCo {simulator['mujoco']}, step {simulator['timestep_s']} s, "
          f"{simulator['integrator']}, friction {simulator['friction']}")
    for warning in report["warnings"]:
        print(f"warning: {warning}", file=sys.stderr)
    print(f"wrote {Path(result_dir) / 'verify.json'}")
    if not report["passed"]:
        print("codesign: error: a design fell, diverged or drifted off the gait in the simulation", file=sys.stderr)
        return EXIT_SOLVER_FAILED
    return 0


def run(args: argparse.Namespace) -> int:
    """Simulate a solve in MuJoCo; exit 0 if every threshold passes, 2 if not."""
    defaults = LeggedController()
    legged = LeggedVerification(controller=LeggedController(
        kp=defaults.kp if args.kp is None else args.kp,
        kd=defaults.kd if args.kd is None else args.kd,
        kf=defaults.kf if args.kf is None else args.kf,
    ))
    report = verify_result(args.result_dir, render=args.render, legged=legged)
    print(f"codesign verify: {report['problem']['name']} ({args.result_dir})")
    if report.get("kind") == "legged":
        return _print_legged_verify(report, args.result_dir)
    header = (f"{'design':<10} {'task':<14} {'planned':>12} {'simulated':>12} {'rel.diff':>9} "
              f"{'joint RMS':>10} {'EE RMS':>10} {'pass':>5}")
    print(header)
    print("-" * len(header))
    for label, design in report["designs"].items():
        for task, row in design["tasks"].items():
            rel = row["effort_relative_difference"]
            print(f"{label:<10} {task:<14} {_format_number(row['planned_effort'], '12.3f')} "
                  f"{_format_number(row['simulated_effort'], '12.3f')} "
                  f"{_format_number(None if rel is None else 100 * rel, '+8.3f')}% "
                  f"{_format_number(row['joint_tracking_rms_rad'], '10.2e')} "
                  f"{_format_number(row['end_effector_tracking_rms_m'], '10.2e')} "
                  f"{'yes' if row['passed'] else 'NO':>5}")
        rel = design["effort_relative_difference"]
        print(f"{label:<10} {'(total)':<14} {_format_number(design['planned_effort'], '12.3f')} "
              f"{_format_number(design['simulated_effort'], '12.3f')} "
              f"{_format_number(None if rel is None else 100 * rel, '+8.3f')}% {'':>10} {'':>10} "
              f"{'yes' if design['passed'] else 'NO':>5}")
    print("efforts [N^2 m^2 s] sampled as the planner's 1/2 dt sum tau^T tau; joint RMS [rad]; EE RMS vs reference [m]")
    thresholds = report["thresholds"]
    print(f"thresholds: |rel.diff| <= {100 * thresholds['effort_relative_tolerance']:g}%, "
          f"EE RMS <= {thresholds['max_end_effector_rms_m']:g} m")
    for warning in report["warnings"]:
        print(f"warning: {warning}", file=sys.stderr)
    for path in report["render"]["files"]:
        print(f"wrote {path}")
    print(f"wrote {Path(args.result_dir) / 'verify.json'}")
    if not report["passed"]:
        print("codesign: error: the simulation does not meet the thresholds", file=sys.stderr)
        return EXIT_SOLVER_FAILED
    return 0
