"""Benchmark the torque Jacobian of a serial chain three ways.

(i) the analytic differential dynamics
:func:`codesign_nlp.dynamics.chain.serial_chain_derivatives` (one batched call; it
also returns the regressor and the base-wrench blocks), default
``method="closed_form"``, and (i') the same with ``method="recursive"`` (the
link-frame recursion of Prop. 2.3.1, a Python loop over the joints),
(ii) central finite differences of ``pin.rnea`` on rebuilt, perturbed models
(joint frame ``T_i <- exp(eta) T_i``, link inertias fixed in the base frame),
(iii) CasADi automatic differentiation of the SX inverse dynamics
(:func:`codesign_nlp.dynamics.symbolic.casadi_chain_jacobian_function`,
``.map(T)``, evaluated in CasADi's SX virtual machine, not compiled).

Jacobian columns: ``[eta (6n), q (n), dq (n), ddq (n)]``. Chains: the 2-R
planar arm of thesis section 4.1, one Laikago leg (example-robot-data) on a
moving trunk, the 6-DOF UR5 (example-robot-data). Times are the best of
``--repeats`` runs (``time.perf_counter``; finite differences, being slow,
the best of ``max(1, repeats // 5)``).

The Jacobians must agree: relative to the largest entry of (i), (ii) within
``--fd-rtol`` (default 1e-6: central differences with step 1e-6 have an
O(h^2) truncation and an O(eps / h) rounding error, about 1e-10 here) and
(iii), (i') within ``--exact-rtol`` (default 1e-10: the same quantity up to
rounding). A disagreement is printed (chain, methods, difference) and the
script exits 1, so that CI fails.

Usage::

    python scripts/bench_derivatives.py            # 161 samples, 20 repeats
    python scripts/bench_derivatives.py --quick    # CI: 21 samples, 2 repeats
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import dataclass
from typing import Callable

import casadi as ca
import example_robot_data
import numpy as np
import pinocchio as pin

from codesign_nlp.model.design import Design, Frame, design_from_pinocchio_model
from codesign_nlp.dynamics.chain import base_frame_inertias, chain_model, serial_chain_derivatives
from codesign_nlp.dynamics.symbolic import casadi_chain_jacobian_function

GRAVITY = np.array([0.0, 0.0, -9.81])
FD_RTOL = 1e-6  # (ii) against (i), relative to max |J|: truncation O(h^2) + rounding O(eps / h)
EXACT_RTOL = 1e-10  # (iii) and (i') against (i), relative to max |J|: rounding only


@dataclass(frozen=True)
class Case:
    """A chain, its inertias (base frame) and its base motion."""

    name: str
    design: Design
    joint_names: tuple[str, ...]
    inertias: np.ndarray  # (n, 10) in the base frame
    base_velocity: np.ndarray  # (6,) constant body twist of the base
    base_acceleration: np.ndarray  # (6,) dV0/dt - (R0^T g, 0)


def _rod(mass: float, start: np.ndarray, end: np.ndarray) -> pin.Inertia:
    """Thin uniform rod between two points, as a Pinocchio inertia in the base frame."""
    d = end - start
    length = np.linalg.norm(d)
    u = d / length
    I_c = mass * length**2 / 12.0 * (np.eye(3) - np.outer(u, u))
    return pin.Inertia(mass, (start + end) / 2.0, I_c)


def planar_2r_case() -> Case:
    """2-R arm: links 1.5 m along +y, axes +z, motor 2 = 1 kg, rods 0.1 kg/m, gravity -y."""
    p1, p2, p_ee = np.zeros(3), np.array([0.0, 1.5, 0.0]), np.array([0.0, 3.0, 0.0])

    def frame_at(p):
        T = np.eye(4)
        T[:3, 3] = p
        return T

    design = Design(
        [
            Frame("base", "base", None, np.eye(4)),
            Frame("joint1", "joint", "base", frame_at(p1)),
            Frame("joint2", "joint", "joint1", frame_at(p2)),
            Frame("ee", "end_effector", "joint2", frame_at(p_ee)),
        ]
    )
    rho = 0.1
    link1 = _rod(rho * 1.5, p1, p2) + pin.Inertia(1.0, p2, np.zeros((3, 3)))
    link2 = _rod(rho * 1.5, p2, p_ee)
    inertias = np.array([link1.toDynamicParameters(), link2.toDynamicParameters()])
    g = np.array([0.0, -9.81, 0.0])  # gravity in the plane of motion
    return Case("2-R planar", design, ("joint1", "joint2"), inertias, np.zeros(6), np.concatenate([-g, np.zeros(3)]))


def laikago_leg_case() -> Case:
    """Front-right leg of example-robot-data's Laikago on a trunk that moves and turns."""
    model = example_robot_data.load("laikago").model
    design, joint_inertias, _ = design_from_pinocchio_model(model, ["FR_foot"])
    names = design.chain("FR_foot")
    R0 = pin.rpy.rpyToMatrix(0.1, -0.2, 0.3)
    base_velocity = np.array([0.3, -0.1, 0.05, 0.2, -0.3, 0.1])
    base_acceleration = np.array([0.5, 0.2, -0.4, 0.3, 0.1, -0.2]) - np.concatenate([R0.T @ GRAVITY, np.zeros(3)])
    return Case("Laikago leg", design, names, base_frame_inertias(design, joint_inertias, names), base_velocity, base_acceleration)


def ur5_case() -> Case:
    """UR5 from example-robot-data, fixed base, gravity -z."""
    model = example_robot_data.load("ur5").model
    design, joint_inertias, _ = design_from_pinocchio_model(model, ["tool0"])
    names = design.chain("tool0")
    return Case("UR5", design, names, base_frame_inertias(design, joint_inertias, names), np.zeros(6), np.array([0, 0, 9.81, 0, 0, 0.0]))


CASES: dict[str, Callable[[], Case]] = {"2r": planar_2r_case, "laikago": laikago_leg_case, "ur5": ur5_case}


def motion(n: int, samples: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Smooth sinusoidal joint motion over 8 s: q, dq, ddq each (samples, n)."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, 8.0, samples)[:, None]
    q0, amp, omega, phase = rng.uniform(-1, 1, n), rng.uniform(0.2, 0.8, n), rng.uniform(0.5, 2.0, n), rng.uniform(0, 6.28, n)
    arg = omega * t + phase
    return q0 + amp * np.sin(arg), amp * omega * np.cos(arg), -amp * omega**2 * np.sin(arg)


# ----------------------------------------------------------------- (ii) FD
class _RneaChain:
    """Torques of a chain model by pin.rnea, sample by sample (lean loop)."""

    def __init__(self, case: Case, design: Design):
        floating = bool(np.any(case.base_velocity))
        self.model = chain_model(design, case.inertias, case.joint_names, floating_base=floating)
        self.data = self.model.createData()
        self.floating = floating
        if floating:  # gravity is inside the free-flyer acceleration
            self.model.gravity = pin.Motion.Zero()
        else:  # fixed base: a constant base acceleration is minus the gravity
            self.model.gravity = pin.Motion(-case.base_acceleration)
        self.case = case

    def torques(self, q: np.ndarray, dq: np.ndarray, ddq: np.ndarray) -> np.ndarray:
        samples = q.shape[0]
        if self.floating:
            base_q = np.tile(pin.SE3ToXYZQUAT(pin.SE3.Identity()), (samples, 1))
            q = np.hstack([base_q, q])
            dq = np.hstack([np.tile(self.case.base_velocity, (samples, 1)), dq])
            ddq = np.hstack([np.tile(self.case.base_acceleration, (samples, 1)), ddq])
        out = np.array([pin.rnea(self.model, self.data, q[t], dq[t], ddq[t]) for t in range(samples)])
        return out[:, 6:] if self.floating else out


def finite_difference_jacobian(case: Case, q, dq, ddq, step: float) -> np.ndarray:
    """(T, n, 9n) central differences of pin.rnea on rebuilt, perturbed models."""
    n = len(case.joint_names)
    samples = q.shape[0]
    jac = np.empty((samples, n, 9 * n))
    for i, name in enumerate(case.joint_names):
        for k in range(6):
            eta = np.zeros(6)
            eta[k] = step
            plus = _RneaChain(case, case.design.perturbed({name: eta})).torques(q, dq, ddq)
            minus = _RneaChain(case, case.design.perturbed({name: -eta})).torques(q, dq, ddq)
            jac[:, :, 6 * i + k] = (plus - minus) / (2 * step)
    chain = _RneaChain(case, case.design)
    for block in range(3):
        for j in range(n):
            args_plus = [q.copy(), dq.copy(), ddq.copy()]
            args_minus = [q.copy(), dq.copy(), ddq.copy()]
            args_plus[block][:, j] += step
            args_minus[block][:, j] -= step
            jac[:, :, 6 * n + block * n + j] = (chain.torques(*args_plus) - chain.torques(*args_minus)) / (2 * step)
    return jac


# --------------------------------------------------------------- (iii) CasADi
def casadi_jacobian_evaluator(case: Case, q, dq, ddq) -> tuple[Callable[[], np.ndarray], float, int]:
    """A closure evaluating the CasADi AD Jacobian of all samples, its build time and size."""
    n = len(case.joint_names)
    samples = q.shape[0]
    start = time.perf_counter()
    jac_fun = casadi_chain_jacobian_function(n)
    mapped = jac_fun.map(samples)
    build_time = time.perf_counter() - start
    screws = case.design.screws(case.joint_names)
    args = [
        ca.DM(screws.ravel()),
        ca.DM(case.inertias.ravel()),
        ca.DM(q.T),
        ca.DM(dq.T),
        ca.DM(ddq.T),
        ca.DM(np.tile(case.base_acceleration[:, None], (1, samples))),
        ca.DM(np.tile(case.base_velocity[:, None], (1, samples))),
        ca.DM(np.zeros((6, samples))),
        ca.DM(np.zeros((6 * n, samples))),
    ]

    def evaluate() -> np.ndarray:
        out = mapped(*args)
        return np.asarray(out[2]).reshape(n, samples, 9 * n).transpose(1, 0, 2)

    return evaluate, build_time, jac_fun.n_instructions()


def best_time(function: Callable[[], object], repeats: int) -> tuple[float, object]:
    """Best wall time [s] of ``repeats`` calls and the last result."""
    best, result = np.inf, None
    for _ in range(repeats):
        start = time.perf_counter()
        result = function()
        best = min(best, time.perf_counter() - start)
    return best, result


def run_case(case: Case, samples: int, repeats: int, step: float) -> dict:
    """Time (i), (ii), (iii) on one case and compare their Jacobians."""
    n = len(case.joint_names)
    q, dq, ddq = motion(n, samples)
    screws = case.design.screws(case.joint_names)

    def analytic(method: str):
        return serial_chain_derivatives(
            screws, case.inertias, q, dq, ddq, case.base_acceleration, case.base_velocity, method=method
        )

    t_rec, rec = best_time(lambda: analytic("closed_form"), repeats)
    t_loop, loop = best_time(lambda: analytic("recursive"), repeats)
    t_fd, jac_fd = best_time(lambda: finite_difference_jacobian(case, q, dq, ddq, step), max(1, repeats // 5))
    evaluate, build_time, instructions = casadi_jacobian_evaluator(case, q, dq, ddq)
    t_ad, jac_ad = best_time(evaluate, repeats)
    scale = np.abs(rec.jacobian).max()
    return {
        "case": case.name,
        "n": n,
        "samples": samples,
        "recursion": t_rec,
        "loop": t_loop,
        "fd": t_fd,
        "ad": t_ad,
        "ad_build": build_time,
        "ad_instructions": instructions,
        "fd_diff": np.abs(rec.jacobian - jac_fd).max(),
        "ad_diff": np.abs(rec.jacobian - jac_ad).max(),
        "fd_ad_diff": np.abs(jac_fd - jac_ad).max(),
        "loop_diff": np.abs(rec.jacobian - loop.jacobian).max(),
        "scale": scale,
    }


def print_table(rows: list[dict]) -> None:
    """Print the timing/accuracy table."""
    names = ["(i) ms", "(i') ms", "(ii) ms", "(iii) ms", "(ii)/(i)", "(iii)/(i)", "(i')/(i)"]
    errors = ["max|J|", "|i-ii|", "|i-iii|", "|ii-iii|", "|i-i'|"]
    header = (
        f"{'chain':<12} {'n':>2} {'T':>4} | " + " ".join(f"{h:>8}" for h in names[:4]) + " | "
        + " ".join(f"{h:>9}" for h in names[4:]) + " | " + " ".join(f"{h:>8}" for h in errors)
    )
    print(header)
    print("-" * len(header))
    for r in rows:
        print(
            f"{r['case']:<12} {r['n']:>2} {r['samples']:>4} | {1e3 * r['recursion']:>8.3f} {1e3 * r['loop']:>8.3f} "
            f"{1e3 * r['fd']:>8.2f} {1e3 * r['ad']:>8.3f} | {r['fd'] / r['recursion']:>9.1f} "
            f"{r['ad'] / r['recursion']:>9.2f} {r['loop'] / r['recursion']:>9.2f} | {r['scale']:>8.2e} "
            f"{r['fd_diff']:>8.1e} {r['ad_diff']:>8.1e} {r['fd_ad_diff']:>8.1e} {r['loop_diff']:>8.1e}"
        )
    print()
    print("Jacobian d tau/d(eta, q, dq, ddq) of all samples; times are wall-clock best of the repeats.")
    print("(i)   serial_chain_derivatives, method='closed_form' (batched numpy; also regressors, base-wrench blocks)")
    print("(i')  serial_chain_derivatives, method='recursive' (link-frame recursion, loop over joints)")
    print("(ii)  central finite differences of pin.rnea on rebuilt perturbed models (step --step)")
    print("(iii) CasADi AD of the SX function, Function.map(T) evaluated in the SX virtual machine (not compiled):")
    for r in rows:
        print(f"      {r['case']:<12} build of jacobian + map {r['ad_build']:.2f} s, {r['ad_instructions']} SX instructions")


@dataclass(frozen=True)
class Tolerances:
    """Largest accepted Jacobian differences, relative to max |J| of (i).

    Attributes:
        finite_differences: (ii) against (i) and against (iii).
        exact: (iii) and (i') against (i).
    """

    finite_differences: float = FD_RTOL
    exact: float = EXACT_RTOL


def disagreements(rows: list[dict], tolerances: Tolerances) -> list[str]:
    """One message per (chain, pair of methods) whose largest difference exceeds its tolerance."""
    comparisons = (
        ("fd_diff", "(ii) finite differences vs (i) analytic", tolerances.finite_differences),
        ("fd_ad_diff", "(ii) finite differences vs (iii) AD", tolerances.finite_differences),
        ("ad_diff", "(iii) AD vs (i) analytic", tolerances.exact),
        ("loop_diff", "(i') recursive vs (i) analytic", tolerances.exact),
    )
    messages = []
    for r in rows:
        scale = max(float(r["scale"]), np.finfo(float).tiny)
        for key, methods, rtol in comparisons:
            relative = float(r[key]) / scale
            if not relative <= rtol:  # NaN disagrees too
                messages.append(
                    f"{r['case']}: {methods} differ by {r[key]:.2e} = {relative:.1e} max|J| "
                    f"(tolerance {rtol:.0e} max|J|)"
                )
    return messages


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point: 0 when the Jacobians agree within the tolerances, 1 otherwise."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=161, help="samples per trajectory (default 161)")
    parser.add_argument("--repeats", type=int, default=20, help="timing repeats, best kept (default 20)")
    parser.add_argument("--step", type=float, default=1e-6, help="finite-difference step (default 1e-6)")
    parser.add_argument("--cases", nargs="+", choices=sorted(CASES), default=["2r", "laikago", "ur5"])
    parser.add_argument("--quick", action="store_true", help="CI mode: 21 samples, 2 repeats")
    parser.add_argument("--fd-rtol", type=float, default=FD_RTOL,
                        help=f"finite differences vs the others, relative to max|J| (default {FD_RTOL:g})")
    parser.add_argument("--exact-rtol", type=float, default=EXACT_RTOL,
                        help=f"AD and the recursive method vs (i), relative to max|J| (default {EXACT_RTOL:g})")
    args = parser.parse_args(argv)
    samples, repeats = (21, 2) if args.quick else (args.samples, args.repeats)
    rows = [run_case(CASES[name](), samples, repeats, args.step) for name in args.cases]
    print_table(rows)
    messages = disagreements(rows, Tolerances(args.fd_rtol, args.exact_rtol))
    for message in messages:
        print(f"Jacobians disagree: {message}", file=sys.stderr)
    return 1 if messages else 0


if __name__ == "__main__":
    raise SystemExit(main())
