"""Benchmark Ipopt settings on the shipped problem files: status, iterations, effort and wall time.

Every problem file is loaded and transcribed once; then Ipopt (Gauss-Newton
Hessian, analytic torque Jacobians) solves it from the same start once per
setting variant, each variant being the file's own ``[solver]`` settings with
a few fields replaced (``print_level = 0``). Besides the shipped files, the
fragile case of issue 12 is measured: ``spatial_3r_helix.toml`` with fewer
control points (``--helix-controls``, default 25 and 41), each with the
file's Gauss rule and with ``objective.quadrature = "samples"`` (band at the
samples only), written to a temporary folder.

The table (Markdown, a row printed as each solve ends) has one row per file
and variant: status, iterations, final effort, largest constraint violation
and wall time of the solve (not the transcription). ``uptime`` is printed
before and after: say quiet or loaded when quoting times.

Usage::

    python scripts/bench_ipopt_settings.py                     # every file and variant
    python scripts/bench_ipopt_settings.py --quick             # the 2-R files and the 41-point helix, 2 variants
    python scripts/bench_ipopt_settings.py --files spatial_3r_helix.toml --variants file bounds
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, Sequence

from codesign_nlp.app.pipeline import apply_overrides, load_and_transcribe
from codesign_nlp.solvers.registry import SOLVERS

ROOT = Path(__file__).resolve().parents[1]
PROBLEMS = ROOT / "problems"
FILES = (
    "planar_2r_three_tasks.toml",
    "planar_2r_three_tasks_bounded.toml",
    "laikago_quasistatic_legs.toml",
    "spatial_3r_helix.toml",
    "ur5_pick_place.toml",
    "panda_pose_circle.toml",
    "ur5_se3_path.toml",
)
"""The shipped files measured by default (not laikago_quasistatic_free.toml: ~8 minutes a solve)."""
QUICK_FILES = ("planar_2r_three_tasks.toml", "planar_2r_three_tasks_bounded.toml")
HELIX_FILE = "spatial_3r_helix.toml"
HELIX_CONTROL_LINE = "n_control = 61"
VARIANTS: Mapping[str, Mapping[str, Any]] = {
    "file": {},
    "none": {"constraint_scaling": "none"},
    "bounds": {"constraint_scaling": "bounds"},
    "adaptive": {"mu_strategy": "adaptive"},
    "none+adaptive": {"constraint_scaling": "none", "mu_strategy": "adaptive"},
    "bounds+adaptive": {"constraint_scaling": "bounds", "mu_strategy": "adaptive"},
    "mu_init=1e-3": {"mu_init": 1e-3},
    "no-nlp-scaling": {"nlp_scaling_method": "none"},
    "bound_push=1e-5": {"bound_push": 1e-5},
}
"""Setting variants: fields replacing the file's ``[solver]`` values (``"file"``: none replaced)."""
QUICK_VARIANTS = ("none", "bounds")


@dataclass(frozen=True)
class Row:
    """One solve of the table."""

    file: str
    variant: str
    status: str
    iterations: int
    effort: float
    violation: float
    wall_s: float


def helix_variants(controls: Sequence[int], folder: Path) -> list[Path]:
    """Copies of spatial_3r_helix.toml with ``n_control`` replaced, with the Gauss rule and with the sample rule."""
    text = (PROBLEMS / HELIX_FILE).read_text()
    if text.count(HELIX_CONTROL_LINE) != 1:
        raise SystemExit(f"{HELIX_FILE}: expected one line '{HELIX_CONTROL_LINE}'")
    paths = []
    for n in controls:
        variant = text.replace(HELIX_CONTROL_LINE, f"n_control = {n}")
        for rule, extra in (("gauss", ""), ("samples", '\n[objective]\nquadrature = "samples"\n')):
            path = folder / f"spatial_3r_helix_n{n}_{rule}.toml"
            path.write_text(variant + extra)
            paths.append(path)
    return paths


def solve_variants(path: Path, variants: Mapping[str, Mapping[str, Any]], max_iterations: int | None) -> list[Row]:
    """Solve one file from its start once per variant (transcribed once), printing each table row when done."""
    overrides: dict[str, Any] = {"print_level": 0}
    if max_iterations is not None:
        overrides["max_iterations"] = max_iterations
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # the feasible-start and dense-band warnings
        transcribed = load_and_transcribe(path, overrides)
    rows = []
    for name, fields in variants.items():
        settings = apply_overrides(transcribed.settings, fields)
        solver = SOLVERS.create("ipopt", settings, transcribed.nlp)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            result = solver.solve(transcribed.nlp, transcribed.x0.copy(), None)
        rows.append(Row(path.name, name, result.status, result.iterations, result.effort_final,
                        transcribed.nlp.constraint_violation(result.x), result.wall_time_s))
        print(markdown_row(rows[-1]), flush=True)
    return rows


TABLE_HEADER = ("| file | setting | status | iterations | effort | max violation | wall time [s] |\n"
                "| --- | --- | --- | --- | --- | --- | --- |")


def markdown_row(r: Row) -> str:
    """One row of the Markdown table."""
    return (f"| {r.file} | {r.variant} | {r.status} | {r.iterations} | {r.effort:.6f} | {r.violation:.1e} | "
            f"{r.wall_s:.1f} |")


def parse_arguments(argv: Sequence[str] | None) -> argparse.Namespace:
    """The command line."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="the 2-R files and the 41-point helix, 2 variants")
    parser.add_argument("--files", nargs="*", default=None,
                        help=f"problem files (default: {', '.join(FILES)}; none: --files)")
    parser.add_argument("--helix-controls", nargs="*", type=int, default=None,
                        help="control points of the helix variants (default 25 41; none: --helix-controls)")
    parser.add_argument("--variants", nargs="*", default=None, choices=sorted(VARIANTS),
                        help="setting variants (default: all)")
    parser.add_argument("--max-iterations", type=int, default=None, help="override the files' max_iterations")
    return parser.parse_args(argv)


def main(argv: Sequence[str] | None = None) -> int:
    """Print ``uptime``, the table (a row as each solve ends) and ``uptime`` again; exit 0."""
    args = parse_arguments(argv)
    names = args.variants or (QUICK_VARIANTS if args.quick else tuple(VARIANTS))
    variants = {name: VARIANTS[name] for name in names}
    chosen = args.files if args.files is not None else (QUICK_FILES if args.quick else FILES)
    files = [Path(f) if Path(f).exists() else PROBLEMS / f for f in chosen]
    controls = args.helix_controls if args.helix_controls is not None else ([41] if args.quick else [25, 41])
    print(subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip())
    print(TABLE_HEADER, flush=True)
    with tempfile.TemporaryDirectory() as folder:
        for path in [*files, *helix_variants(controls, Path(folder))]:
            solve_variants(path, variants, args.max_iterations)
    print(subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip())
    return 0


if __name__ == "__main__":
    sys.exit(main())
