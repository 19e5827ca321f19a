"""Benchmark the compiled dynamics kernel against the NumPy kernel, finite differences and Pinocchio.

(a) UR5 (example-robot-data), ``--samples`` samples: the compiled kernel
(:mod:`codesign_nlp.dynamics.compiled`, C), the NumPy reference
(``method="closed_form"``), central finite differences of ``pin.rnea``
(step 1e-6; the joint columns q, dq, ddq with the arguments perturbed in place,
3n columns, and all 9n columns, the 6n design columns on the 12n perturbed
models ``T_i <- exp(+-eta) T_i`` built before the timing, so that each column
costs its two ``pin.rnea`` calls a sample and nothing else: a lower bound of
finite differences; checked against the analytic Jacobian), and
``pin.computeRNEADerivatives`` per sample (C++, 3n columns: the compiled lower
bound). Ratios are against the compiled kernel in the same run; every row is
timed by the wall clock and by the process's CPU time (a loaded machine
preempts a long run, such as the finite differences, more often than a short
one: the CPU-time ratios are the fairer ones under load).

(b) Scaling: random chains of n = 2..32 joints and T = 41..2561 samples,
compiled and NumPy kernels (all 9n columns, regressor, base wrench), with
growth exponents fitted in log-log (time ~ n^a at the largest T, ~ T^b at the
largest n). ``--plot`` writes ``bench_scaling.png``.

Times are the best of ``--repeats`` runs, variants interleaved; one BLAS
thread (threadpoolctl). ``uptime`` is printed first: say quiet or loaded when
quoting numbers.

Usage::

    python scripts/bench_scaling.py            # full tables
    python scripts/bench_scaling.py --quick    # CI: small sizes, 2 repeats
    python scripts/bench_scaling.py --plot     # also bench_scaling.png
"""

from __future__ import annotations

import argparse
import os
import subprocess
import time
from typing import Callable

import matplotlib
import numpy as np
import pinocchio as pin
from bench_derivatives import ur5_case
from threadpoolctl import threadpool_limits

from codesign_nlp.dynamics import compiled
from codesign_nlp.dynamics.chain import chain_model, serial_chain_derivatives

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402 - after choosing the file backend

GRAVITY_ACCELERATION = np.array([0.0, 0.0, 9.81, 0.0, 0.0, 0.0])


def best_times(functions: dict[str, Callable[[], object]], repeats: int, clock=time.perf_counter) -> dict[str, float]:
    """Best time [s] of each function by ``clock``, the variants interleaved repeat by repeat."""
    best = {name: np.inf for name in functions}
    for _ in range(repeats):
        for name, function in functions.items():
            start = clock()
            function()
            best[name] = min(best[name], clock() - start)
    return best


def wall_and_cpu_times(functions: dict[str, Callable[[], object]], repeats: int) -> dict[str, tuple[float, float]]:
    """(best wall time, best CPU time of this process) [s] of each function, variants interleaved.

    The CPU time (``time.process_time``) leaves out the time other processes hold the core, which a
    long run (finite differences: ~0.1 s) suffers more often than a short one on a loaded machine.
    """
    wall = best_times(functions, repeats)
    cpu = best_times(functions, repeats, clock=time.process_time)
    return {name: (wall[name], cpu[name]) for name in functions}


def random_chain(n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """(n, 6) unit-axis screws and (n, 10) physical inertias of a random chain."""
    axes = rng.normal(size=(n, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    points = np.cumsum(rng.uniform(-0.3, 0.3, (n, 3)), axis=0)
    screws = np.hstack([np.cross(points, axes), axes])
    inertias = np.array([pin.Inertia.Random().toDynamicParameters() for _ in range(n)])
    return screws, inertias


def ur5_table(samples: int, repeats: int) -> list[tuple[str, tuple[float, float]]]:
    """Per-call (wall, CPU) times [s] of the ways on the UR5."""
    case = ur5_case()
    model = chain_model(case.design, case.inertias, case.joint_names)
    data = model.createData()
    n = model.nv
    rng = np.random.default_rng(0)
    q, dq, ddq = (rng.uniform(-1.5, 1.5, (samples, n)) for _ in range(3))
    screws, inertias = case.design.screws(case.joint_names), case.inertias

    def kernel(method):
        return lambda: serial_chain_derivatives(screws, inertias, q, dq, ddq, GRAVITY_ACCELERATION, method=method)

    def pinocchio_derivatives():
        for t in range(samples):
            pin.computeRNEADerivatives(model, data, q[t], dq[t], ddq[t])

    step = 1e-6
    # design columns: the 12n perturbed models (joint frame T_i <- exp(+-eta) T_i) are built outside the
    # timing, so finite differences pay only their two pin.rnea calls per column and sample (a lower bound)
    perturbed = []
    for name in case.joint_names:
        for k in range(6):
            eta = np.zeros(6)
            eta[k] = step
            pair = []
            for sign in (1.0, -1.0):
                m = chain_model(case.design.perturbed({name: sign * eta}), inertias, case.joint_names)
                m.gravity = model.gravity
                pair.append((m, m.createData()))
            perturbed.append(pair)

    def finite_differences_joints():
        """Central differences of pin.rnea in q, dq, ddq (3n columns), arguments perturbed in place."""
        out = np.empty((samples, 3 * n, n))
        for t in range(samples):
            args = (q[t].copy(), dq[t].copy(), ddq[t].copy())
            col = 0
            for x in args:
                for i in range(n):
                    x[i] += step
                    plus = pin.rnea(model, data, *args)
                    x[i] -= 2.0 * step
                    out[t, col] = plus - pin.rnea(model, data, *args)
                    x[i] += step
                    col += 1
        return out / (2.0 * step)

    def finite_differences_all():
        """All 9n columns: the 6n design columns on the prebuilt perturbed models, then the 3n joint columns."""
        out = np.empty((samples, 6 * n, n))
        for col, ((mp, dp), (mm, dm)) in enumerate(perturbed):
            for t in range(samples):
                out[t, col] = pin.rnea(mp, dp, q[t], dq[t], ddq[t]) - pin.rnea(mm, dm, q[t], dq[t], ddq[t])
        return np.concatenate([out / (2.0 * step), finite_differences_joints()], axis=1)

    variants = {"numpy closed_form (9n cols)": kernel("closed_form"),
                "pin.computeRNEADerivatives (3n cols)": pinocchio_derivatives}
    if compiled.available():
        variants = {"compiled (9n cols)": kernel("compiled"), **variants}
    times = wall_and_cpu_times(variants, repeats)
    fd = wall_and_cpu_times({"joints": finite_differences_joints, "all": finite_differences_all}, max(2, repeats // 4))
    times["central FD of pin.rnea (3n cols)"] = fd["joints"]
    times["central FD of pin.rnea (9n cols)"] = fd["all"]
    jac = serial_chain_derivatives(screws, inertias, q, dq, ddq, GRAVITY_ACCELERATION).jacobian
    fd_error = np.abs(finite_differences_all().transpose(0, 2, 1) - jac).max() / np.abs(jac).max()
    print(f"central FD (9n cols) vs the compiled Jacobian: largest difference {fd_error:.1e} max|J|")
    return list(times.items())


def scaling_table(joints: list[int], samples: list[int], repeats: int) -> dict[str, np.ndarray]:
    """(len(joints), len(samples)) best times [s] per kernel."""
    rng = np.random.default_rng(1)
    methods = ["compiled", "closed_form"] if compiled.available() else ["closed_form"]
    out = {m: np.empty((len(joints), len(samples))) for m in methods}
    for a, n in enumerate(joints):
        screws, inertias = random_chain(n, rng)
        for b, T in enumerate(samples):
            q, dq, ddq = (rng.normal(size=(T, n)) for _ in range(3))
            times = best_times({m: (lambda m=m: serial_chain_derivatives(
                screws, inertias, q, dq, ddq, GRAVITY_ACCELERATION, method=m)) for m in methods}, repeats)
            for m in methods:
                out[m][a, b] = times[m]
    return out


def growth_exponent(sizes: list[int], times: np.ndarray) -> float:
    """Slope of log(time) against log(size) (least squares)."""
    return float(np.polyfit(np.log(sizes), np.log(times), 1)[0])


def main(argv: list[str] | None = None) -> int:
    """Print the UR5 table and the scaling table (and plot it with ``--plot``)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=161, help="UR5 samples (default 161)")
    parser.add_argument("--repeats", type=int, default=20, help="timing repeats, best kept (default 20)")
    parser.add_argument("--quick", action="store_true", help="CI mode: small sizes, 2 repeats")
    parser.add_argument("--plot", action="store_true", help="write bench_scaling.png")
    args = parser.parse_args(argv)
    repeats = 2 if args.quick else args.repeats
    joints = [2, 4] if args.quick else [2, 4, 8, 16, 32]
    samples = [41, 161] if args.quick else [41, 161, 641, 2561]
    print(subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip())
    print(f"compiled kernel available: {compiled.available()}; cores: {os.cpu_count()}")
    with threadpool_limits(limits=1, user_api="blas"):
        ur5 = ur5_table(21 if args.quick else args.samples, repeats)
        reference = dict(ur5).get("compiled (9n cols)", ur5[0][1])
        T = 21 if args.quick else args.samples
        print(f"\nUR5, {T} samples (ratio = time / compiled; wall: best wall-clock time, cpu: best process CPU time)")
        print(f"{'method':40s} {'wall ms':>10s} {'us/sample':>10s} {'ratio':>8s} {'cpu ms':>10s} {'ratio':>8s}")
        for name, (wall, cpu) in ur5:
            print(f"{name:40s} {wall * 1e3:10.3f} {wall / T * 1e6:10.2f} {wall / reference[0]:8.2f} "
                  f"{cpu * 1e3:10.3f} {cpu / reference[1]:8.2f}")
        table = scaling_table(joints, samples, max(1, repeats // 4))
    print("\nscaling: ms per call (all 9n columns, regressor, base wrench)")
    for method, times in table.items():
        print(f"\n{method}: rows n = {joints}, columns T = {samples}")
        for n, row in zip(joints, times):
            print(f"  n={n:3d} " + " ".join(f"{t * 1e3:10.3f}" for t in row))
        print(f"  growth in n (T={samples[-1]}): n^{growth_exponent(joints, times[:, -1]):.2f}; "
              f"in T (n={joints[-1]}): T^{growth_exponent(samples, times[-1]):.2f}")
    if args.plot:
        fig, ax = plt.subplots(figsize=(6, 4))
        for method, times in table.items():
            ax.loglog(joints, times[:, -1] / samples[-1] * 1e6, "o-", label=f"{method}, T={samples[-1]}")
        ax.set_xlabel("joints n")
        ax.set_ylabel("time per sample [us]")
        ax.legend()
        fig.tight_layout()
        fig.savefig("bench_scaling.png", dpi=120)
        print("wrote bench_scaling.png")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
