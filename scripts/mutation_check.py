"""Mutation check: do the tests catch small, deliberate bugs in the numerical core?

A fixed list of hand-chosen mutations (operator swaps, sign flips, dropped
terms, off-by-one) of the dynamics (``dynamics/chain.py``), the design rules
(``model/design_rules.py``), the B-splines (``model/bspline.py``), the NLP
(``nlp/robot.py``, ``nlp/contacts.py``, ``nlp/trunk.py``), the
projected-gradient projection (``solvers/projected_gradient.py``) and the C
kernels (``native/*.c``: the copy's sources differ, so
:mod:`codesign_nlp.native` builds a library of their own for each mutation). Each
mutation is ``(file, exact original snippet, replacement, tests)``; the
snippet must occur exactly once in the file.

The repository is copied once into a temporary directory (no ``.git``, no
``__pycache__``); the real files are never edited. Every mutation is applied
to the copy alone, the named tests run there with ``python -m pytest -q -x``
(the copy's package is imported first: the working directory comes first on
``sys.path``; no bytecode is written, so a same-size edit within the same
second cannot be hidden by a stale ``.pyc``), and the file is restored. A
mutation is *killed* when a test fails (or cannot be collected), *survived*
when they all pass. Before the mutations, the union of the named tests must
pass on the unmutated copy.

Usage::

    python scripts/mutation_check.py                 # every mutation (a few minutes)
    python scripts/mutation_check.py --list          # names only
    python scripts/mutation_check.py --only bspline  # mutations whose name contains 'bspline'

Exit status: 0 when every mutation was killed, 1 when one survived, 2 when
the check could not run (a snippet not found, the baseline tests failing, a
test that timed out or could not be selected).
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
_IGNORED = (".git", "__pycache__", "*.pyc", ".pytest_cache", "*.egg-info")  # anywhere in the tree
_IGNORED_AT_TOP = ("build", "dist", "results")  # outputs; codesign_nlp/results is a sub-package and is copied
_TIMEOUT_S = 900.0  # per pytest run


@dataclass(frozen=True)
class Mutation:
    """One deliberate bug.

    Attributes:
        name: Short unique label ``<module>.<what changes>``.
        path: File to mutate, relative to the repository root.
        original: Exact snippet of that file (occurs exactly once).
        replacement: What the snippet becomes.
        tests: pytest selections (files or node ids) that should catch it.
    """

    name: str
    path: str
    original: str
    replacement: str
    tests: tuple[str, ...]


@dataclass(frozen=True)
class Outcome:
    """The result of one mutation's test run.

    Attributes:
        mutation: The mutation.
        status: ``"killed"``, ``"survived"`` or ``"error"`` (timeout, bad selection).
        seconds: Wall time of the pytest run [s].
        detail: The first failing test, or why the run is an error.
    """

    mutation: Mutation
    status: str
    seconds: float
    detail: str


class MutationSetupError(RuntimeError):
    """The check cannot run: a snippet not found, a failing baseline, a wrong test selection."""


CHAIN = "codesign_nlp/dynamics/chain.py"
RULES = "codesign_nlp/model/design_rules.py"
BSPLINE = "codesign_nlp/model/bspline.py"
ROBOT = "codesign_nlp/nlp/robot.py"
CONTACTS = "codesign_nlp/nlp/contacts.py"
TRUNK = "codesign_nlp/nlp/trunk.py"
PG = "codesign_nlp/solvers/projected_gradient.py"
DYNAMICS_C = "codesign_nlp/native/dynamics.c"
GRAM_C = "codesign_nlp/native/gram.c"
SX_VM_C = "codesign_nlp/native/sx_vm.c"
CALLBACKS = "codesign_nlp/nlp/callbacks.py"
IPOPT = "codesign_nlp/solvers/ipopt.py"

T_DYNAMICS = ("tests/test_dynamics.py",)
T_RULES = ("tests/test_design_rules.py",)
T_BSPLINE = ("tests/test_bspline.py",)
T_ROBOT = ("tests/test_robot.py",)
T_CONTACTS = ("tests/test_contacts.py", "tests/test_robot.py")
T_PG = ("tests/test_projected_gradient.py",)
T_KERNEL = ("tests/test_dynamics.py::test_compiled_kernel_equals_numpy_reference_on_random_chains",
            "tests/test_dynamics.py::test_compiled_kernel_equals_numpy_reference_on_ur5")
T_GRAM = ("tests/test_gram.py",)
T_SX = ("tests/test_batched_sx.py",)
T_ROWS = ("tests/test_callbacks.py", "tests/test_robot.py")
T_IPOPT = ("tests/test_ipopt_solver.py", "tests/test_energy.py")

MUTATIONS: tuple[Mutation, ...] = (
    # --------------------------------------------------------- the three mutations of issue #20
    Mutation(
        "pg.projector-N-NT-g", PG,
        "    coefficients = _full_column_rank_solve(N, grad)\n"
        "    if coefficients is None:\n"
        "        coefficients, *_ = np.linalg.lstsq(N.T @ N, N.T @ grad, rcond=None)\n"
        "    return N @ coefficients\n",
        "    return N @ (N.T @ grad)\n",
        T_PG,
    ),
    Mutation(
        "bspline.derivative-equal-to-degree-is-zero", BSPLINE,
        "if derivative > degree:", "if derivative >= degree:", T_BSPLINE,
    ),
    Mutation(
        "bspline.time-scaling-dropped", BSPLINE,
        "scale = degree / (knots[degree + 1 : -1] - knots[1 : -degree - 1])",
        "scale = degree / ((knots[degree + 1 : -1] - knots[1 : -degree - 1]) / self.duration)",
        T_BSPLINE,
    ),
    Mutation(  # the same bug, seen by the NLP tests alone
        "bspline.time-scaling-dropped.nlp-tests", BSPLINE,
        "scale = degree / (knots[degree + 1 : -1] - knots[1 : -degree - 1])",
        "scale = degree / ((knots[degree + 1 : -1] - knots[1 : -degree - 1]) / self.duration)",
        T_ROBOT,
    ),
    # ------------------------------------------------------------------ B-splines
    Mutation(
        "bspline.interior-knots-off-by-one", BSPLINE,
        "np.linspace(0.0, self.duration, self.n_control - k + 1)",
        "np.linspace(0.0, self.duration, self.n_control - k)",
        T_BSPLINE,
    ),
    Mutation(  # de Boor's triangle reading the right knot one early
        "bspline.design-matrix-right-knot-off-by-one", BSPLINE,
        "right[:, r] = knots[span + r] - t", "right[:, r] = knots[span + r - 1] - t", T_BSPLINE,
    ),
    Mutation(  # the Oslo recursion reading the blossom's arguments one knot early
        "bspline.knot-insertion-argument-off-by-one", BSPLINE,
        "alpha = ((tau[rows + r][:, None] - old[j])", "alpha = ((tau[rows + r - 1][:, None] - old[j])", T_BSPLINE,
    ),
    Mutation(
        "bspline.greville-window-off-by-one", BSPLINE,
        "u[i + 1 : i + k + 1].mean()", "u[i : i + k].mean()", T_BSPLINE,
    ),
    # ------------------------------------------------------------------- dynamics
    Mutation(
        "chain.rodrigues-sign", CHAIN,
        "R = np.eye(3) + s[..., None, None] * W", "R = np.eye(3) - s[..., None, None] * W", T_DYNAMICS,
    ),
    Mutation(
        "chain.rodrigues-translation-term", CHAIN,
        "(q - s)[..., None] * W2v", "(q + s)[..., None] * W2v", T_DYNAMICS,
    ),
    Mutation(
        "chain.base-velocity-sign", CHAIN,
        "V_ext[:, 1:] += base_velocity[:, None]", "V_ext[:, 1:] -= base_velocity[:, None]", T_DYNAMICS,
    ),
    Mutation(
        "chain.velocity-product-sign", CHAIN,
        "net = _matvec(Gt, kin.dVt) - _matvec(B_momentum, kin.Vt)",
        "net = _matvec(Gt, kin.dVt) + _matvec(B_momentum, kin.Vt)",
        T_DYNAMICS,
    ),
    Mutation(
        "chain.tip-wrench-sign", CHAIN,
        "Ft = _reverse_cumsum(net) - _matvec(kin.Ct[:, -1], tip_wrench)[:, None]",
        "Ft = _reverse_cumsum(net) + _matvec(kin.Ct[:, -1], tip_wrench)[:, None]",
        T_DYNAMICS,
    ),
    Mutation(
        "chain.reverse-cumsum-off-by-one", CHAIN,
        "for i in range(x.shape[1] - 2, -1, -1):", "for i in range(x.shape[1] - 2, 0, -1):", T_DYNAMICS,
    ),
    Mutation(
        "chain.coriolis-factor-2-dropped", CHAIN,
        "np.multiply(Z_motion[..., :6, 0], 2.0, out=Z_motion[..., 6:, 1])",
        "np.multiply(Z_motion[..., :6, 0], 1.0, out=Z_motion[..., 6:, 1])",
        T_DYNAMICS,
    ),
    Mutation(
        "chain.jacobian-term-dropped", CHAIN,
        "KG[..., :6] += Gt @ adV", "KG[..., :6] += 0.0 * (Gt @ adV)", T_DYNAMICS,
    ),
    Mutation(
        "chain.jacobian-lower-mask-off-by-one", CHAIN,
        "mask = joints[None, :] <= joints[:, None]", "mask = joints[None, :] < joints[:, None]", T_DYNAMICS,
    ),
    Mutation(
        "chain.regressor-mask-off-by-one", CHAIN,
        "np.where(_block_mask(n, 10, np.greater_equal)", "np.where(_block_mask(n, 10, np.greater)", T_DYNAMICS,
    ),
    Mutation(
        "chain.recursive-twist-sign", CHAIN,
        "V = U[:, i] + dq[:, i, None] * A", "V = U[:, i] - dq[:, i, None] * A", T_DYNAMICS,
    ),
    # --------------------------------------------------------------- design rules
    Mutation(
        "rules.rod-second-moment-third", RULES,
        "_outer(d, d) / 3.0\n", "_outer(d, d) / 2.0\n", T_RULES,
    ),
    Mutation(
        "rules.rod-first-moment-half-dropped", RULES,
        "out[..., 1:4] = 0.5 * mass[..., None] * (a + b)", "out[..., 1:4] = mass[..., None] * (a + b)", T_RULES,
    ),
    Mutation(
        "rules.point-twist-jacobian-sign", RULES,
        "-hat3(p)], axis=-1)", "hat3(p)], axis=-1)", T_RULES,
    ),
    Mutation(
        "rules.rigid-motion-factor-2-dropped", RULES,
        "dI_v = 2.0 * h[k] * np.eye(3)", "dI_v = 1.0 * h[k] * np.eye(3)", T_RULES,
    ),
    Mutation(
        "rules.rod-start-derivative-dropped", RULES,
        "_add_blocks(D, links.rows, links.starts, J[..., :3] @ _position_twist_jacobian(links.a))",
        "_add_blocks(D, links.rows, links.starts, 0.0 * J[..., :3] @ _position_twist_jacobian(links.a))",
        T_RULES,
    ),
    # ------------------------------------------------------------------------ NLP
    Mutation(
        "robot.residual-scale", ROBOT,
        "scale = np.sqrt(task.weight * task.effort_rule.weights)", "scale = np.sqrt(task.weight) * task.effort_rule.weights",
        T_ROBOT,
    ),
    Mutation(
        "robot.acceleration-term-of-motion-jacobian-dropped", ROBOT,
        "stacked = np.stack(blocks, axis=-1)", "stacked = np.stack([blocks[0], blocks[1], 0 * blocks[2]], axis=-1)",
        T_ROBOT,
    ),
    Mutation(
        "robot.design-columns-sign", ROBOT,
        "s_tau[:, :, 6 * f : 6 * f + 6] += eta_tau[:, :, 6 * a : 6 * a + 6]",
        "s_tau[:, :, 6 * f : 6 * f + 6] -= eta_tau[:, :, 6 * a : 6 * a + 6]",
        T_ROBOT,
    ),
    Mutation(
        "robot.tip-wrench-through-q-dropped", ROBOT,
        "motion_tau[0] = motion_tau[0] + out.tip_jacobian @ d_q",
        "motion_tau[0] = motion_tau[0] + 0.0 * (out.tip_jacobian @ d_q)",
        T_ROBOT,
    ),
    Mutation(
        "robot.chain-base-wrench-sign", ROBOT,
        "trunk_h[t] = trunk_h[t] + c.base_wrench", "trunk_h[t] = trunk_h[t] - c.base_wrench", T_ROBOT,
    ),
    Mutation(
        "robot.effort-only-half-dropped", ROBOT,
        "total += 0.5 * task.weight * float(task.effort_rule", "total += task.weight * float(task.effort_rule", T_PG,
    ),
    Mutation(
        "contacts.tip-moment-sign", CONTACTS,
        "np.concatenate([Rt, hat3(p) @ Rt], axis=-2)", "np.concatenate([Rt, -hat3(p) @ Rt], axis=-2)", T_CONTACTS,
    ),
    Mutation(
        "contacts.foot-derivative-sign", CONTACTS,
        "np.concatenate([np.zeros((len(q), 3, 6)), -Hf @ dp], axis=-2)",
        "np.concatenate([np.zeros((len(q), 3, 6)), Hf @ dp], axis=-2)",
        T_CONTACTS,
    ),
    Mutation(
        "contacts.normal-force-bound-on-wrong-axis", CONTACTS,
        "lo[:, 2] = 0.0", "lo[:, 1] = 0.0", T_CONTACTS,
    ),
    Mutation(
        "contacts.ramp-bound-on-wrong-axis", CONTACTS, "hi[:, 2] = limit", "hi[:, 1] = limit", T_CONTACTS,
    ),
    Mutation(
        "contacts.force-rate-row-sign", CONTACTS, "vals += [-1.0, 1.0]", "vals += [1.0, 1.0]", T_CONTACTS,
    ),
    Mutation(
        "contacts.friction-margin-sign", CONTACTS,
        "mu * f[:, 2] - np.abs(f[:, 0])", "mu * f[:, 2] + np.abs(f[:, 0])", T_CONTACTS,
    ),
    Mutation(
        "trunk.velocity-product-sign", TRUNK,
        "Y = Gka - adT @ GkV", "Y = Gka + adT @ GkV", T_ROBOT,
    ),
    # (The sign of h0 in the KKT right-hand side is not a useful mutation: the wrong
    # solution pulls the feet (f_z < 0), leaves the pyramid, and the SLSQP repair,
    # which has the right equation, returns the same optimum.)
    Mutation(
        "trunk.least-torque-gradient-sign", TRUNK,
        "g[block] += K[s].T @ tau0[k][j]", "g[block] -= K[s].T @ tau0[k][j]", T_ROBOT,
    ),
    Mutation(
        "trunk.curvature-velocity-lift", "codesign_nlp/nlp/chain_curvature.py",
        "L[:, m + d * n + i, m + s * n + i] = basis[d][:, s]", "L[:, m + d * n + i, m + s * n + i] = basis[0][:, s]",
        ("tests/test_trunk_curvature.py",),
    ),
    # ------------------------------------------------------ projected gradient
    Mutation(
        "pg.motion-compensation-sign", PG,
        "compensation.append(-fast)", "compensation.append(fast)", T_PG,
    ),
    Mutation(
        "pg.null-vectors-off-by-one", PG,
        "null.append(Vt[rank:].T)", "null.append(Vt[rank + 1 :].T)", T_PG,
    ),
    Mutation(
        "pg.force-compensation-sign", PG,
        "N[columns] = -pinv @ residual[6 * j : 6 * j + 6]", "N[columns] = pinv @ residual[6 * j : 6 * j + 6]", T_PG,
    ),
    Mutation(
        "pg.active-bound-direction", PG,
        "((xi <= self._lower[: nlp.n_design] + _BOUND_TOL) & (step_xi < 0))",
        "((xi <= self._lower[: nlp.n_design] + _BOUND_TOL) & (step_xi > 0))",
        T_PG,
    ),
    Mutation(
        "pg.penalty-gradient-sign", PG,
        "grad = grad + G[self._inequality_rows].T", "grad = grad - G[self._inequality_rows].T", T_PG,
    ),
    Mutation(
        "pg.penalty-slope-inside", PG,
        "inside = 1.5 * np.exp(np.minimum(t, 0.0) / epsilon)", "inside = 1.0 * np.exp(np.minimum(t, 0.0) / epsilon)",
        T_PG,
    ),
    # ------------------------------------------- the C kernels (rebuilt by codesign_nlp.native for the copy)
    Mutation(
        "kernel-c.dq-column-factor", DYNAMICS_C,
        "Zp[(6 + r) * m + e6 + n + j] = -2.0 * x[r];", "Zp[(6 + r) * m + e6 + n + j] = -1.0 * x[r];", T_KERNEL,
    ),
    Mutation(
        "kernel-c.momentum-cross-sign", DYNAMICS_C,
        "K[0 * 12 + 4] -= f2; K[0 * 12 + 5] += f1;", "K[0 * 12 + 4] += f2; K[0 * 12 + 5] += f1;", T_KERNEL,
    ),
    Mutation(
        "kernel-c.tip-force-sign", DYNAMICS_C,
        "F[0] -= f0; F[1] -= f1;", "F[0] += f0; F[1] -= f1;", T_KERNEL,
    ),
    Mutation(
        "kernel-c.scatter-drops-last-lane", DYNAMICS_C,
        "for (int l = 0; l < valid; ++l)\n        out[(size_t)l * stride] = v[l];",
        "for (int l = 0; l < valid - 1; ++l)\n        out[(size_t)l * stride] = v[l];", T_KERNEL,
    ),
    Mutation(
        "gram-c.second-factor", GRAM_C,
        "out[targets[p]] += row[first[p]] * row[second[p]];", "out[targets[p]] += row[first[p]] * row[first[p]];",
        T_GRAM,
    ),
    Mutation(  # the stacked rows' Jacobian with the blocks' data not permuted into CSC order
        "callbacks.stacked-jacobian-unpermuted", CALLBACKS,
        "return sp.csc_matrix((data[self.order], self.indices, self.indptr), shape=self.shape)",
        "return sp.csc_matrix((data, self.indices, self.indptr), shape=self.shape)",
        T_ROWS,
    ),
    Mutation(
        "ipopt.jac-g-unscaled", IPOPT,
        "sp.csc_matrix((J.data * entry_scales, J.indices, J.indptr), shape=J.shape)",
        "sp.csc_matrix((J.data, J.indices, J.indptr), shape=J.shape)",
        T_IPOPT,
    ),
    Mutation(
        "ipopt.grad-f-without-the-linear-term", IPOPT,
        "value, gradient = value + float(linear @ y), gradient + linear",
        "value, gradient = value + float(linear @ y), gradient",
        T_IPOPT,
    ),
    Mutation(
        "sx-vm-c.subtraction-order", SX_VM_C,
        "case 2: for (t = 0; t < points; ++t) z[t] = x[t] - y[t]; break;",
        "case 2: for (t = 0; t < points; ++t) z[t] = y[t] - x[t]; break;", T_SX,
    ),
)


# ------------------------------------------------------------------ running
def copy_repository(source: Path, target: Path) -> Path:
    """Copy the repository's files (no .git, caches, top-level outputs) into target/repo and return that path."""
    anywhere = shutil.ignore_patterns(*_IGNORED)
    top = Path(source).resolve()

    def ignore(folder: str, names: list[str]) -> set[str]:
        ignored = set(anywhere(folder, names))
        if Path(folder).resolve() == top:
            ignored |= set(names) & set(_IGNORED_AT_TOP)
        return ignored

    destination = target / "repo"
    shutil.copytree(source, destination, ignore=ignore, symlinks=True)
    return destination


def check_snippets(mutations: tuple[Mutation, ...], root: Path) -> None:
    """Raise MutationSetupError unless every mutation's snippet occurs exactly once in its file under root."""
    for mutation in mutations:
        count = (root / mutation.path).read_text().count(mutation.original)
        if count != 1:
            raise MutationSetupError(f"{mutation.name}: the snippet occurs {count} times in {mutation.path}, not once")


def _environment(root: Path) -> dict[str, str]:
    """The tests' environment: no bytecode, one BLAS thread, the C kernels built into the copy's temporary
    folder (the mutated sources' libraries never reach the user's cache)."""
    env = dict(os.environ)
    env["CODESIGN_NLP_CACHE"] = str(root.parent / "kernel-cache")
    env["PYTHONDONTWRITEBYTECODE"] = "1"
    env.setdefault("OPENBLAS_NUM_THREADS", "1")
    env.setdefault("MPLBACKEND", "Agg")
    return env


def _pytest(root: Path, tests: tuple[str, ...], timeout: float) -> tuple[int, str, float]:
    """(exit code, output, seconds) of ``python -m pytest -q -x`` on the tests, in root; exit code -1 on timeout."""
    command = [sys.executable, "-m", "pytest", "-q", "-x", "-p", "no:cacheprovider", *tests]
    start = time.perf_counter()
    try:
        done = subprocess.run(command, cwd=root, env=_environment(root), capture_output=True, text=True,
                              timeout=timeout)
    except subprocess.TimeoutExpired:
        return -1, f"timed out after {timeout:g} s", time.perf_counter() - start
    return done.returncode, done.stdout + done.stderr, time.perf_counter() - start


def first_failure(output: str) -> str:
    """The first ``FAILED``/``ERROR`` line of pytest's short summary (or the last output line)."""
    for line in output.splitlines():
        if re.match(r"^(FAILED|ERROR) ", line):
            return line.split(" - ")[0]
    lines = [line for line in output.splitlines() if line.strip()]
    return lines[-1] if lines else ""


def apply(mutation: Mutation, root: Path) -> str:
    """Write the mutated file in root; return the original text.

    Raises:
        MutationSetupError: the snippet does not occur exactly once.
    """
    check_snippets((mutation,), root)
    path = root / mutation.path
    text = path.read_text()
    path.write_text(text.replace(mutation.original, mutation.replacement))
    return text


def check_copy_is_imported(root: Path) -> None:
    """Raise MutationSetupError unless ``import codesign_nlp`` in root loads root's package."""
    done = subprocess.run(
        [sys.executable, "-c", "import codesign_nlp; print(codesign_nlp.__file__)"],
        cwd=root, env=_environment(root), capture_output=True, text=True,
    )
    imported = Path(done.stdout.strip()).resolve()
    if done.returncode != 0 or root.resolve() not in imported.parents:
        raise MutationSetupError(f"the copy's package is not the one imported ({imported}): {done.stderr.strip()}")


def run_mutation(mutation: Mutation, root: Path, timeout: float) -> Outcome:
    """Apply one mutation to the copy, run its tests, restore the file."""
    original = apply(mutation, root)
    try:
        code, output, seconds = _pytest(root, mutation.tests, timeout)
    finally:
        (root / mutation.path).write_text(original)
    if code == 0:
        return Outcome(mutation, "survived", seconds, "all selected tests passed")
    if code in (1, 2):  # tests failed / collection failed: the bug was seen
        return Outcome(mutation, "killed", seconds, first_failure(output))
    return Outcome(mutation, "error", seconds, f"pytest exit {code}: {first_failure(output)}")


def run(mutations: tuple[Mutation, ...], source: Path = ROOT, timeout: float = _TIMEOUT_S) -> list[Outcome]:
    """Copy the repository, check the baseline, run every mutation (printing as it goes).

    Raises:
        MutationSetupError: a snippet not found, the copy not imported, the
            baseline tests failing.
    """
    with tempfile.TemporaryDirectory(prefix="mutation_check_") as folder:
        root = copy_repository(source, Path(folder))
        check_copy_is_imported(root)
        check_snippets(mutations, root)  # every snippet present before spending time on tests
        selections = tuple(dict.fromkeys(t for m in mutations for t in m.tests))
        code, output, seconds = _pytest(root, selections, timeout)
        if code != 0:
            raise MutationSetupError(f"the unmutated tests fail ({first_failure(output)})")
        print(f"baseline: {' '.join(selections)} pass ({seconds:.1f} s)", flush=True)
        outcomes = []
        for mutation in mutations:
            outcome = run_mutation(mutation, root, timeout)
            outcomes.append(outcome)
            print(f"{outcome.status.upper():<9} {mutation.name:<52} {outcome.seconds:6.1f} s  {outcome.detail}",
                  flush=True)
    return outcomes


def score(outcomes: list[Outcome]) -> tuple[int, int]:
    """(killed, total)."""
    return sum(o.status == "killed" for o in outcomes), len(outcomes)


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point (exit status in the module docstring)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--list", action="store_true", help="print the mutations and exit")
    parser.add_argument("--only", nargs="+", default=None, metavar="TEXT",
                        help="run only the mutations whose name contains one of these")
    parser.add_argument("--timeout", type=float, default=_TIMEOUT_S, help="seconds per pytest run")
    args = parser.parse_args(argv)
    mutations = MUTATIONS if args.only is None else tuple(
        m for m in MUTATIONS if any(text in m.name for text in args.only)
    )
    if args.list:
        for m in mutations:
            print(f"{m.name:<52} {m.path}  ->  {' '.join(m.tests)}")
        return 0
    if not mutations:
        print("no mutation matches --only", file=sys.stderr)
        return 2
    start = time.perf_counter()
    try:
        outcomes = run(mutations, timeout=args.timeout)
    except MutationSetupError as error:
        print(f"mutation check cannot run: {error}", file=sys.stderr)
        return 2
    killed, total = score(outcomes)
    survived = [o.mutation.name for o in outcomes if o.status == "survived"]
    errors = [o.mutation.name for o in outcomes if o.status == "error"]
    print(f"\nscore: {killed}/{total} killed ({100.0 * killed / total:.0f} %) in {time.perf_counter() - start:.0f} s")
    if survived:
        print("survived: " + ", ".join(survived))
    if errors:
        print("errors: " + ", ".join(errors), file=sys.stderr)
        return 2
    return 1 if survived else 0


if __name__ == "__main__":
    raise SystemExit(main())
