"""Local sensitivity of an optimum to one problem-file parameter by warm-started central differences.

For a number p at a key path of a problem file, the optimum is solved at p
(from the file's initial guess) and re-solved at p - h and p + h starting
from that optimum x*(p) (warm start). The central differences

    d xi*/dp ~ (xi*(p + h) - xi*(p - h)) / (2 h),
    d J*/dp  ~ (J*(p + h) - J*(p - h)) / (2 h)

estimate the derivatives of the optimal design and effort that Ha et al.
(2018) obtain from the implicit function theorem. They mean something only
if both neighbours converged to the *same* local optimum as p: the check
requires both re-solves to succeed and, for the effort and every design
variable q, the one-sided slopes D- = (q(p) - q(p - h)) / h and
D+ = (q(p + h) - q(p)) / h to agree,

    |D+ - D-| <= rtol max(|D+|, |D-|) + noise max(1, |q(p)|) / h,

with rtol = 0.2 (smooth curvature changes the slope by O(h)) and noise =
1e-6 (the solver's tolerance on q). A neighbour that jumped to another
optimum changes q by O(1), i.e. a slope of O(1/h) on one side only.
"""

from __future__ import annotations

import tempfile
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from codesign_nlp.app.pipeline import load_and_transcribe, solve_transcribed
from codesign_nlp.app.sweep.keys import parse_key_path, value_kind
from codesign_nlp.app.sweep.spec import absolute_path_overrides, apply_overrides, point_text
from codesign_nlp.exceptions import SweepError
from codesign_nlp.io import write_json_atomic, write_text_atomic

__all__ = [
    "NOISE",
    "RTOL",
    "Sensitivity",
    "local_sensitivity",
]

RTOL = 0.2
NOISE = 1e-6


@dataclass
class Sensitivity:
    """Central-difference derivatives of the optimum with respect to one parameter.

    Attributes:
        key: The parameter's key path.
        value: p.
        step: h.
        effort: J*(p) [N^2 m^2 s].
        design: xi*(p) by name [m].
        d_effort: dJ*/dp.
        d_design: dxi*/dp by name.
        slopes: quantity -> [D-, D+] one-sided slopes.
        neighbours: ``"minus"``/``"plus"`` -> {status, success, iterations, effort, design}.
        same_optimum: Both neighbours converged and every slope pair agrees.
        reasons: Why ``same_optimum`` is False (empty when it is True).
    """

    key: str
    value: float
    step: float
    effort: float
    design: dict[str, float]
    d_effort: float
    d_design: dict[str, float]
    slopes: dict[str, list[float]]
    neighbours: dict[str, dict[str, Any]]
    same_optimum: bool
    reasons: list[str]

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


def _optimum(outcome) -> dict[str, Any]:
    record = outcome.record
    return {"status": record["status"], "success": record["success"], "iterations": record["iterations"],
            "effort": record["effort_final"], "design": record["design"]}


def local_sensitivity(problem: str | Path, key: str, step: float | None = None, *, solver: str = "ipopt",
                      out: str | Path | None = None) -> Sensitivity:
    """Solve at p and warm-start re-solve at p -/+ h; the central differences and the same-optimum check.

    Args:
        problem: The problem file.
        key: Dotted key path of a number in it (e.g. ``robot.design_rule.point_masses.joint2``).
        step: h (default 1e-3 max(1, |p|)).
        solver: Registered solver name.
        out: Folder for the three problem files and ``sensitivity.json`` (default: a temporary folder, nothing kept).

    Raises:
        SweepError: a key that is not a number of the file, h <= 0, a base solve that did not converge.
    """
    problem = Path(problem)
    text = problem.read_text(encoding="utf-8")
    document = apply_overrides(text, [])
    path = parse_key_path(key)
    value = path.get(document)
    if value_kind(value) != "number":
        raise SweepError(f"{problem}: --sensitivity key '{key}' is a {value_kind(value)} ({value!r}), not a number")
    value = float(value)
    step = 1e-3 * max(1.0, abs(value)) if step is None else float(step)
    if not step > 0:
        raise SweepError(f"--step must be > 0, got {step}")
    fixed = absolute_path_overrides(document, problem.resolve().parent)
    with tempfile.TemporaryDirectory() as scratch:
        folder = Path(out) if out is not None else Path(scratch)
        folder.mkdir(parents=True, exist_ok=True)
        paths = {}
        for label, p in (("base", value), ("minus", value - step), ("plus", value + step)):
            paths[label] = write_text_atomic(folder / f"{label}.toml", point_text(text, fixed + [(key, p)]))
        base = solve_transcribed(load_and_transcribe(paths["base"]), solver)
        if not base.result.success:
            raise SweepError(f"{problem}: the solve at {key} = {value:g} did not converge ({base.result.status})")
        neighbours = {}
        for label in ("minus", "plus"):
            transcribed = load_and_transcribe(paths[label])
            if transcribed.x0.shape != base.result.x.shape:
                raise SweepError(f"{problem}: changing {key} changes the NLP's size; no warm start possible")
            neighbours[label] = _optimum(solve_transcribed(transcribed, solver, x0=base.result.x))
        center = _optimum(base)
        quantities = {"effort": (center["effort"], neighbours["minus"]["effort"], neighbours["plus"]["effort"])}
        for name, q0 in center["design"].items():
            quantities[name] = (q0, (neighbours["minus"]["design"] or {}).get(name),
                                (neighbours["plus"]["design"] or {}).get(name))
        reasons = [f"the re-solve at {key} {'-' if label == 'minus' else '+'} h did not converge "
                   f"({neighbours[label]['status']})" for label in ("minus", "plus") if not neighbours[label]["success"]]
        slopes, central = {}, {}
        for name, (q0, q_minus, q_plus) in quantities.items():
            if q_minus is None or q_plus is None:
                slopes[name], central[name] = [float("nan")] * 2, float("nan")
                continue
            d_minus, d_plus = (q0 - q_minus) / step, (q_plus - q0) / step
            slopes[name], central[name] = [d_minus, d_plus], (q_plus - q_minus) / (2 * step)
            if abs(d_plus - d_minus) > RTOL * max(abs(d_plus), abs(d_minus)) + NOISE * max(1.0, abs(q0)) / step:
                reasons.append(f"{name}: one-sided slopes {d_minus:.6g} and {d_plus:.6g} disagree "
                               f"(a neighbour reached another optimum, or h is too large)")
        result = Sensitivity(key, value, step, center["effort"], center["design"], central.pop("effort"), central,
                             slopes, neighbours, not reasons, reasons)
        if out is not None:
            write_json_atomic(folder / "sensitivity.json", result.as_dict())
    return result
