"""Calibrate the setup the thesis leaves unstated, so that the initial efforts match Tables 4.1 and 4.2.

Usage::

    python scripts/calibrate_thesis.py [--quick] [--seed 0] [--out problems/thesis]

The thesis (S. Kim 2020, chapter 4) gives its initial efforts (2-R arm:
978.649, Table 4.1; Laikago: 4477.644, Table 4.2) but not every choice they
depend on: Figure 4.1 (where the 2-R shapes lie) is missing, and the gait's
step length, step height, swing profile and trunk path are not given. This
script searches those choices with a real search -- the initial effort of
every candidate is cheap, it needs no solve: the problem is loaded and
transcribed and the effort ``nlp.effort(nlp.initial_guess())`` of its
initial motion (the ``effort_initial`` every solve reports, eq. 3.3.22) is
evaluated -- and writes, beside the shipped files (which stay unchanged):

* ``planar_2r_calibrated.toml`` -- the shapes' centres (one shared centre or
  one per shape) and the polygons' orientations fitted by Nelder-Mead from
  seeded starts, for a few weights of the second target (the thesis's final
  design 0.994 / 1.844 m evaluated in our setup: 789.453); the sense and the
  start point are checked too (the effort is exactly invariant to both on
  these closed paths, measured), the polygons' time law is compared at the
  chosen point, and the polygons' control points are raised until the
  initial motion lies inside its band;
* ``laikago_legs_calibrated.toml`` and ``laikago_free_calibrated.toml`` --
  step length, step height, the trunk path's margins and centroid offset
  (Latin-hypercube samples, seeded) and, for each sample, the trunk height
  by Brent's method so that the initial effort is 4477.644; the candidate
  whose initial effort at the thesis's final leg lengths (front 0.269 /
  0.237, rear 0.278 / 0.230 m, motion re-fitted in the same gait,
  least-torque forces) is nearest to 3660.171 is chosen;
* ``calibration_log.csv`` and ``calibration_log.md`` -- every candidate
  evaluated, with both errors.

Every fitted value and its search range is written in the files' headers.
The same seed gives the same files (``--quick`` runs a few evaluations only,
for CI: it checks the machinery, its numbers are not the calibration).
"""

from __future__ import annotations

import argparse
import csv
import math
import re
import sys
import tomllib
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import tomli_w
from scipy.optimize import brentq, minimize
from scipy.stats import qmc

from codesign_nlp.exceptions import CodesignError
from codesign_nlp.nlp.options import TranscriptionOptions
from codesign_nlp.nlp.transcribe import transcribe
from codesign_nlp.problem.load import load_problem_text

ROOT = Path(__file__).resolve().parents[1]
SHIPPED_2R = ROOT / "problems" / "planar_2r_three_tasks.toml"
SHIPPED_LEGS = ROOT / "problems" / "laikago_quasistatic_legs.toml"
SHIPPED_FREE = ROOT / "problems" / "laikago_quasistatic_free.toml"

THESIS_2R_INITIAL = 978.649  # [N^2 m^2 s] Table 4.1
THESIS_2R_FINAL = 789.453  # [N^2 m^2 s] Table 4.1, at links 0.994 / 1.844 m
THESIS_2R_DESIGN = (0.994, 0.994 + 1.844)  # [m] joint2.y, ee.y (Table 4.1)
THESIS_LEGS_INITIAL = 4477.644  # [N^2 m^2 s] Table 4.2
THESIS_LEGS_FINAL = 3660.171  # [N^2 m^2 s] Table 4.2
THESIS_LEGS_DESIGN = (0.269, 0.237, 0.278, 0.230)  # [m] front upper/lower, rear upper/lower (Table 4.2)
INITIAL_TOLERANCE = 0.02  # relative: the acceptance band of the initial effort
FEASIBLE = 1e-9  # largest constraint violation of a start counted as feasible (numerical equality residuals)
NEAR_BAND = 1e-3  # [m] candidates whose start misses the band by more are left out of the trade-off table
UNREACHABLE_PENALTY = 10.0  # objective of a candidate the arm or a leg cannot reach

# search ranges (physically sensible; stated in the files' headers)
RANGE_2R_CENTRE_X = (-1.0, 1.0)  # [m]
RANGE_2R_CENTRE_Y = (0.8, 2.4)  # [m] above the base against gravity
RANGE_TRIANGLE_ROTATION = (0.0, 2.0 * math.pi / 3.0)  # [rad] one period of the triangle
RANGE_SQUARE_ROTATION = (0.0, math.pi / 2.0)  # [rad] one period of the square
POLYGON_CONTROL_POINTS = (41, 49, 57, 65, 73, 81)  # tried in order until the start is inside the band
RANGE_STEP_LENGTH = (0.05, 0.15)  # [m] per swing
RANGE_STEP_HEIGHT = (0.03, 0.10)  # [m] foot clearance
RANGE_MARGIN = (0.01, 0.035)  # [m] CoM and ZMP margins (set equal)
RANGE_CENTROID_OFFSET = (0.0, 0.12)  # [m] body ahead of its feet's centroid
RANGE_TRUNK_HEIGHT = (0.26, 0.436)  # [m] from a deep crouch to Table A.1's foot depth


@dataclass(frozen=True)
class Effort:
    """Initial effort of one candidate file.

    Attributes:
        value: Effort of the initial motion [N^2 m^2 s] (NaN if it failed).
        violation: Largest constraint violation of the initial point.
        error: Why the candidate failed (None if it did not).
    """

    value: float
    violation: float
    error: str | None = None


@dataclass
class Log:
    """Every candidate evaluated: one dict per row (robot, layout, parameters, efforts, errors)."""

    rows: list[dict] = field(default_factory=list)

    def add(self, **row) -> None:
        self.rows.append(row)


# ---------------------------------------------------------------- evaluation
def transcribed(text: str, hint: Path):
    """The NLP of a problem text (loaded as if it were the file ``hint``)."""
    return transcribe(load_problem_text(text, hint), TranscriptionOptions())


def initial_effort(text: str, hint: Path, design: tuple[float, ...] | None = None) -> Effort:
    """``effort_initial`` of a problem text: the effort of ``nlp.initial_guess()`` (no solve).

    With ``design`` the design variables are pinned there first
    (:meth:`~codesign_nlp.nlp.robot.CodesignNLP.fix_design`: the same paths
    and gait, the motion re-fitted, least-torque forces).
    """
    try:
        nlp = transcribed(text, hint)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            x0 = nlp.initial_guess() if design is None else nlp.fix_design(np.array(design))
        return Effort(float(nlp.effort(x0)), float(nlp.constraint_violation(x0)))
    except CodesignError as error:
        return Effort(math.nan, math.nan, str(error).splitlines()[0][:160])


def relative_error(value: float, target: float) -> float:
    """(value - target) / target; NaN stays NaN."""
    return (value - target) / target


# ---------------------------------------------------------------- text edits
def set_key(block: str, key: str, literal: str, after: str | None = None) -> str:
    """Replace the line ``key = ...`` of a TOML block (or insert it after the line of key ``after``).

    The old value's comment is replaced: the new value is the calibration's.
    """
    pattern = re.compile(rf"(?m)^{re.escape(key)}\s*=.*$")
    line = f"{key} = {literal}  # calibrated (see the header)"
    if pattern.search(block):
        return pattern.sub(lambda _: line, block, count=1)
    if after is None:
        raise ValueError(f"key {key!r} not in the block and no anchor given")
    anchor = re.compile(rf"(?m)^{re.escape(after)}\s*=.*$")
    match = anchor.search(block)
    if match is None:
        raise ValueError(f"anchor key {after!r} not in the block")
    return block[: match.end()] + "\n" + line + block[match.end():]


FREE_CURVATURE_NOTE = (
    "# Newton's Hessian of the effort (docs/problem-files.md, [transcription]): with the\n"
    "# Gauss-Newton Hessian alone this calibrated gait's free design crawls (500 iterations,\n"
    "# effort still falling by ~0.05 % every 25); with it Ipopt converges."
)


def exact_objective_curvature(text: str) -> str:
    """The free-design text with ``objective_curvature = "exact"`` after its ``constraint_curvature`` line."""
    pattern = re.compile(r'(?m)^constraint_curvature\s*=.*$')
    match = pattern.search(text)
    if match is None:
        raise ValueError("constraint_curvature not in the free-design file")
    return text[: match.end()] + "\n" + FREE_CURVATURE_NOTE + '\nobjective_curvature = "exact"' + text[match.end():]


def toml_literal(value) -> str:
    """A TOML literal of a number, string or list (floats to 6 decimals)."""
    if isinstance(value, str):
        return f'"{value}"'
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(toml_literal(v) for v in value) + "]"
    return repr(round(float(value), 6)) if isinstance(value, float) else str(value)


def replace_header(text: str, header: str) -> str:
    """The text with its leading comment block replaced by ``header`` (lines without '# ')."""
    lines = text.splitlines(keepends=True)
    k = 0
    while k < len(lines) and lines[k].startswith("#"):
        k += 1
    return "".join(f"# {line}".rstrip() + "\n" for line in header.splitlines()) + "".join(lines[k:])


def replace_comment(text: str, start: str, end: str, new: str) -> str:
    """Replace the comment lines from the one starting with ``start`` through the first one containing ``end``.

    The shipped files' comments that describe a value the calibration
    changes are replaced, so that no comment contradicts the file.
    """
    lines = text.splitlines(keepends=True)
    first = next((i for i, line in enumerate(lines) if line.startswith(start)), None)
    if first is None:
        raise ValueError(f"no comment line starts with {start!r}")
    last = next((i for i in range(first, len(lines)) if end in lines[i]), None)
    if last is None:
        raise ValueError(f"no comment line after {start!r} contains {end!r}")
    replacement = "".join(f"# {line}".rstrip() + "\n" for line in new.splitlines())
    return "".join(lines[:first]) + replacement + "".join(lines[last + 1:])


PLANAR_COMMENTS = (  # (start, end, replacement) in the shipped 2-R file
    ("# The three tasks. Figure 4.1", "traced counter-clockwise about +z.",
     "The three tasks. Figure 4.1 (where the shapes lie) is missing from the\nthesis text: the centres, the "
     "polygons' orientations and time law are\nfitted (see the header); all three are traced counter-clockwise about +z."),
    ("# initial_q seeds the inverse kinematics", "# path.",
     "initial_q seeds the inverse kinematics of the first sample and so picks the\nelbow branch: q2 < 0 for all "
     "three tasks, as in the shipped file."),
    ("# misses the vertex by about 1 mm", "variant with 25 everywhere).",
     "misses the vertex by about 1 mm -- no band of 1e-4 m is feasible: the\npolygons' control points are "
     "the fewest that put the initial motion inside\nits band (see the header)."),
)
GAIT_COMMENT = ("# Quasi-static crawl gait (thesis 4.2.1;", "defaults, written out here.",
                "Quasi-static crawl gait (thesis 4.2.1; codesign_nlp.problem.gait): 8 s, swing\norder FR, FL, RR, RL, "
                "0.15 s four-leg shifts, samples every 0.05 s (161);\nstep length, step height, trunk height, "
                "margins and centroid offset are\nfitted (see the header).")
DESIGN_COMMENTS = {  # source file -> (start, end, replacement) of its design-variable comment
    "legs": ("# Table 4.2's design limitation", "not by an interior optimum.",
             "Table 4.2's design limitation: left-right symmetry, only the upper and lower\nleg lengths change. "
             "Bounds: +-30 % of the Table A.1 lengths, as in\nproblems/laikago_quasistatic_legs.toml (whose "
             "comment discusses them)."),
    "bounded": ("# Table 4.2's design limitation", "not by an interior optimum.",
                "Table 4.2's design limitation: left-right symmetry, only the upper and lower\nleg lengths change. "
                "Bounds: those the thesis's result implies (see the header)."),
    "free": ("# Figure 4.10: every joint frame free", "as for the legs file).",
             "Figure 4.10: every joint frame free except left-right symmetry: the right\nlegs' T1, T2, T3 and foot "
             "frames each get a whole twist eta = (v, w),\nmirrored to the left, bounds +-0.03 m / +-0.1 rad (the "
             "foot's rotation\nfixed), as in problems/laikago_quasistatic_free.toml (whose comment\ndiscusses them)."),
}


def set_name(text: str, name: str) -> str:
    """The text with its top-level ``name`` replaced."""
    return re.sub(r'(?m)^name = ".*"$', f'name = "{name}"', text, count=1)


# ---------------------------------------------------------------- 2-R arm
@dataclass(frozen=True)
class PlanarSetup:
    """Where the three 2-R shapes lie and how they are traced.

    Attributes:
        centres: (circle, triangle, square) centres (x, y) [m].
        triangle_rotation, square_rotation: Orientation of the polygon's first vertex [rad].
        directions: Sense of each shape ("ccw" / "cw").
        time_law: The polygons' time law ("smooth" rest-to-rest edges or "uniform").
        n_control: (triangle, square) control points per joint.
    """

    centres: tuple[tuple[float, float], ...]
    triangle_rotation: float
    square_rotation: float
    directions: tuple[str, str, str] = ("ccw", "ccw", "ccw")
    time_law: str = "smooth"
    n_control: tuple[int, int] = (41, 49)

    def text(self, base: str) -> str:
        """The shipped 2-R file with this setup."""
        head, *tasks = base.split("[[tasks]]")
        edited = []
        for k, block in enumerate(tasks):
            centre = [round(self.centres[k][0], 6), round(self.centres[k][1], 6), 0.0]
            block = set_key(block, "center", toml_literal(centre))
            block = set_key(block, "direction", toml_literal(self.directions[k]))
            if k == 0:
                block = set_key(block, "start_angle", "0.0")
            else:
                rotation = self.triangle_rotation if k == 1 else self.square_rotation
                block = set_key(block, "rotation", toml_literal(round(rotation, 6)))
                block = set_key(block, "time_law", toml_literal(self.time_law))
                block = set_key(block, "n_control", str(self.n_control[k - 1]))
            edited.append(block)
        return "[[tasks]]".join([head, *edited])


def planar_design_text(text: str, design: tuple[float, float]) -> str:
    """The 2-R text with the initial design moved to ``design`` = (joint2.y, ee.y) [m] (the IK motion is exact)."""
    data = tomllib.loads(text)
    frames = {frame["name"]: frame for frame in data["robot"]["frames"]}
    frames["joint2"]["position"][1] = design[0]
    frames["ee"]["position"][1] = design[1]
    return tomli_w.dumps(data)


def evaluate_planar(setup: PlanarSetup, base: str, log: Log, layout: str, weight: float) -> tuple[float, float, Effort]:
    """Relative errors (initial, thesis final design) of one 2-R setup, logged."""
    text = setup.text(base)
    first = initial_effort(text, SHIPPED_2R)
    second = initial_effort(planar_design_text(text, THESIS_2R_DESIGN), SHIPPED_2R) if first.error is None else first
    e1, e2 = relative_error(first.value, THESIS_2R_INITIAL), relative_error(second.value, THESIS_2R_FINAL)
    log.add(robot="planar_2r", layout=layout, weight=weight,
            parameters=_planar_parameters(setup), initial=first.value, initial_error=e1,
            thesis_design=second.value, thesis_design_error=e2, violation=first.violation,
            note=first.error or second.error or "", setup=setup)
    return e1, e2, first


def _planar_parameters(setup: PlanarSetup) -> str:
    centres = "; ".join(f"({x:.4f}, {y:.4f})" for x, y in setup.centres)
    return (f"centres {centres}; rotations {setup.triangle_rotation:.4f}, {setup.square_rotation:.4f} rad; "
            f"{'/'.join(setup.directions)}; {setup.time_law}; n_control {setup.n_control[0]}/{setup.n_control[1]}")


def planar_setup_from(vector: np.ndarray, layout: str) -> PlanarSetup:
    """Decode a search vector: shared [cx, cy, rot_t, rot_s] or per shape [cx, cy] x 3 + [rot_t, rot_s]."""
    if layout == "shared":
        centres = ((vector[0], vector[1]),) * 3
    else:
        centres = ((vector[0], vector[1]), (vector[2], vector[3]), (vector[4], vector[5]))
    return PlanarSetup(tuple((float(x), float(y)) for x, y in centres), float(vector[-2]), float(vector[-1]))


def planar_bounds(layout: str) -> list[tuple[float, float]]:
    """Search box of a layout's vector."""
    centres = [RANGE_2R_CENTRE_X, RANGE_2R_CENTRE_Y] * (1 if layout == "shared" else 3)
    return centres + [RANGE_TRIANGLE_ROTATION, RANGE_SQUARE_ROTATION]


def search_planar(base: str, log: Log, rng: np.random.Generator, quick: bool) -> PlanarSetup:
    """Nelder-Mead on ``e1^2 + w e2^2`` for each layout and weight; the choice: least |e2| with |e1| <= 2 %."""
    runs = [("shared", 1.0)] if quick else [(layout, w) for layout in ("shared", "per-shape") for w in (0.1, 1.0, 10.0)]
    max_evaluations = 6 if quick else 120
    shipped = {"shared": [0.0, 2.0, math.pi / 2 % RANGE_TRIANGLE_ROTATION[1], math.pi / 4],
               "per-shape": [0.0, 2.0] * 3 + [math.pi / 2 % RANGE_TRIANGLE_ROTATION[1], math.pi / 4]}
    for layout, weight in runs:
        bounds = planar_bounds(layout)
        lo, hi = np.array(bounds).T
        start = np.array(shipped[layout]) if weight == 1.0 else rng.uniform(lo, hi)

        def objective(v, layout=layout, weight=weight):
            e1, e2, effort = evaluate_planar(planar_setup_from(v, layout), base, log, layout, weight)
            if effort.error is not None or not np.isfinite(e1 + e2):
                return UNREACHABLE_PENALTY
            return e1**2 + weight * e2**2

        simplex = np.vstack([start] + [np.clip(start + 0.15 * (hi - lo) * np.eye(len(lo))[i], lo, hi)
                                       if start[i] + 0.15 * (hi[i] - lo[i]) <= hi[i] else
                                       start - 0.15 * (hi - lo) * np.eye(len(lo))[i] for i in range(len(lo))])
        minimize(objective, start, method="Nelder-Mead", bounds=bounds,
                 options={"maxfev": max_evaluations, "xatol": 1e-4, "fatol": 1e-8, "initial_simplex": simplex})
    ok = [r for r in log.rows if r["robot"] == "planar_2r" and abs(r["initial_error"]) <= INITIAL_TOLERANCE / 2
          and not r["note"]]
    pool = ok or [r for r in log.rows if r["robot"] == "planar_2r" and not r["note"]]
    best = min(pool, key=lambda r: (abs(r["thesis_design_error"]) if ok else abs(r["initial_error"])))
    return best["setup"]


def finish_planar(setup: PlanarSetup, base: str, log: Log) -> tuple[PlanarSetup, list[str]]:
    """Check sense, start point and time law at the chosen setup (logged); raise the polygons' control
    points until the initial motion is inside the band."""
    notes = []
    for directions in (("cw", "cw", "cw"),):
        variant = PlanarSetup(setup.centres, setup.triangle_rotation, setup.square_rotation, directions)
        evaluate_planar(variant, base, log, "sense check", 0.0)
    for shift in (2.0 * math.pi / 3.0,):
        variant = PlanarSetup(setup.centres, setup.triangle_rotation + shift, setup.square_rotation + math.pi / 2)
        evaluate_planar(variant, base, log, "start-vertex check", 0.0)
    for n in POLYGON_CONTROL_POINTS[2:4]:
        variant = PlanarSetup(setup.centres, setup.triangle_rotation, setup.square_rotation, time_law="uniform",
                              n_control=(n, n))
        evaluate_planar(variant, base, log, "time-law check", 0.0)
    for n_tri in POLYGON_CONTROL_POINTS:
        for n_sq in POLYGON_CONTROL_POINTS:
            if n_sq < n_tri:
                continue
            candidate = PlanarSetup(setup.centres, setup.triangle_rotation, setup.square_rotation,
                                    n_control=(n_tri, n_sq))
            _, _, effort = evaluate_planar(candidate, base, log, "band fit", 0.0)
            if effort.error is None and effort.violation <= FEASIBLE:
                return candidate, notes
    notes.append("no control-point count puts the initial motion inside the band")
    return setup, notes


def _check(log: Log, layout: str, what: str = "initial") -> str:
    """The last logged 2-R check of a kind: its initial effort and error, or its band violation."""
    row = next(r for r in reversed(log.rows) if r["robot"] == "planar_2r" and r["layout"] == layout)
    if what == "violation":
        return f"{row['violation']:.1e}"
    return f"{row['initial']:.3f} ({100 * row['initial_error']:+.2f} %)"


def planar_header(setup: PlanarSetup, log: Log, seed: int, quick: bool) -> str:
    """The calibrated 2-R file's header."""
    chosen = next(r for r in reversed(log.rows) if r["robot"] == "planar_2r" and r["parameters"]
                  == _planar_parameters(setup))
    names = ("circle", "triangle", "square")
    centres = "\n".join(f"  {name}: centre ({x:.4f}, {y:.4f}) m" for name, (x, y) in zip(names, setup.centres))
    return f"""The 2-R planar manipulator of thesis section 4.1 (Table 4.1), CALIBRATED.

Generated by scripts/calibrate_thesis.py (seed {seed}{', --quick: NOT a calibration' if quick else ''}) from
problems/planar_2r_three_tasks.toml (unchanged): the same arm, tasks and
tracking; only the setup the thesis leaves unstated (Figure 4.1 is missing)
is fitted so that the initial effort matches Table 4.1 (978.649), and, second,
that the thesis's final design (links 0.994 / 1.844 m) evaluated in this
setup gives 789.453. Every value below was searched, not hand-set:

Fitted (search range):
{centres}
    (x in [{RANGE_2R_CENTRE_X[0]}, {RANGE_2R_CENTRE_X[1]}] m, y in [{RANGE_2R_CENTRE_Y[0]}, {RANGE_2R_CENTRE_Y[1]}] m; one shared centre or one per shape)
  triangle rotation (first vertex) {setup.triangle_rotation:.4f} rad (range [0, 2 pi/3))
  square rotation (first vertex) {setup.square_rotation:.4f} rad (range [0, pi/2))
  sense: ccw for all (cw: initial effort {_check(log, 'sense check')}; the time-reversed
    motion of a closed path has the same torques at every sample)
  start point: circle from its rightmost point, polygons from the vertex at
    the rotation (starting one vertex later: initial effort {_check(log, 'start-vertex check')},
    only the spline's fit at the ends changes)
  polygons' time law: {setup.time_law} (rest to rest on every edge; "uniform" jumps
    the velocity at the corners: its start misses the band by {_check(log, 'time-law check', 'violation')} m
    even with 65 control points, see the log)
  control points: triangle {setup.n_control[0]}, square {setup.n_control[1]} (the fewest of
    {list(POLYGON_CONTROL_POINTS)} that put the initial motion inside its 7e-5 m band)
Result: initial effort {chosen['initial']:.3f} ({100 * chosen['initial_error']:+.2f} % of 978.649), start
  inside the band (violation {chosen['violation']:.1e}); thesis final design in this
  setup, motion by inverse kinematics: {chosen['thesis_design']:.3f} ({100 * chosen['thesis_design_error']:+.2f} % of
  789.453). Both cannot be met at once: calibration_log.md lists the
  candidates with both errors; the chosen one has the least second error
  among those whose initial effort is within 1 % of the thesis's.
Every key is documented in docs/problem-files.md."""


# ---------------------------------------------------------------- Laikago
@dataclass(frozen=True)
class GaitSetup:
    """The gait knobs the thesis leaves unstated (keys of ``[gait]``, docs/problem-files.md)."""

    step_length: float = 0.10
    step_height: float = 0.06
    margin: float = 0.02
    centroid_offset: float = 0.0
    trunk_height: float = 0.436

    def text(self, base: str) -> str:
        """The shipped Laikago file with this gait."""
        head, rest = base.split("[gait]", 1)
        gait, tail = rest.split("[gait.feet]", 1)
        for key, value in (("step_length", self.step_length), ("step_height", self.step_height),
                           ("trunk_height", self.trunk_height), ("stability_margin", self.margin),
                           ("zmp_margin", self.margin)):
            gait = set_key(gait, key, toml_literal(round(value, 6)))
        gait = set_key(gait, "centroid_offset", toml_literal([round(self.centroid_offset, 6), 0.0]),
                       after="centroid_weight")
        return head + "[gait]" + gait + "[gait.feet]" + tail

    def parameters(self) -> str:
        return (f"step {self.step_length:.4f} m; height {self.step_height:.4f} m; margins {self.margin:.4f} m; "
                f"centroid offset {self.centroid_offset:.4f} m; trunk height {self.trunk_height:.5f} m")


def evaluate_gait(setup: GaitSetup, base: str, log: Log, layout: str, with_design: bool) -> Effort:
    """Initial effort of one gait (and, if with_design, at the thesis's final legs), logged."""
    text = setup.text(base)
    first = initial_effort(text, SHIPPED_LEGS)
    second = (initial_effort(text, SHIPPED_LEGS, THESIS_LEGS_DESIGN) if with_design and first.error is None
              else Effort(math.nan, math.nan))
    log.add(robot="laikago", layout=layout, weight=math.nan, parameters=setup.parameters(), initial=first.value,
            initial_error=relative_error(first.value, THESIS_LEGS_INITIAL), thesis_design=second.value,
            thesis_design_error=relative_error(second.value, THESIS_LEGS_FINAL), violation=first.violation,
            note=first.error or second.error or "")
    return first


def search_gait(base: str, log: Log, seed: int, quick: bool) -> GaitSetup:
    """Latin-hypercube gaits; Brent on the trunk height for each; the choice: least |e2| with |e1| <= 2 %."""
    n_samples = 0 if quick else 8
    unit = qmc.LatinHypercube(d=4, seed=seed).random(n_samples) if n_samples else np.zeros((0, 4))
    boxes = np.array([RANGE_STEP_LENGTH, RANGE_STEP_HEIGHT, RANGE_MARGIN, RANGE_CENTROID_OFFSET])
    samples = [np.array([0.10, 0.06, 0.02, 0.0])] + list(boxes[:, 0] + unit * (boxes[:, 1] - boxes[:, 0]))
    tolerance = 2e-3 if quick else 2e-5
    fitted = []
    for k, s in enumerate(samples):
        seen: dict[float, float] = {}

        def gap(height, s=s, k=k, seen=seen):
            if float(height) not in seen:  # every height evaluated (and logged) once
                setup = GaitSetup(*[float(v) for v in s], trunk_height=float(height))
                effort = evaluate_gait(setup, base, log, f"sample {k}: trunk-height search", False)
                seen[float(height)] = math.inf if effort.error is not None else effort.value - THESIS_LEGS_INITIAL
            return seen[float(height)]

        lo, hi = RANGE_TRUNK_HEIGHT
        while hi - lo > 0.01 and not np.isfinite(gap(hi)):  # the highest trunk the feet reach
            hi -= 0.02
        low_gap, high_gap = gap(lo), gap(hi)
        if not (np.isfinite(low_gap) and np.isfinite(high_gap)) or low_gap * high_gap > 0.0:
            log.add(robot="laikago", layout=f"sample {k}: skipped", weight=math.nan,
                    parameters=GaitSetup(*[float(v) for v in s]).parameters(), initial=math.nan,
                    initial_error=math.nan, thesis_design=math.nan, thesis_design_error=math.nan,
                    violation=math.nan, note=f"no trunk height in [{lo:.3f}, {hi:.3f}] m gives 4477.644 "
                                             f"(effort - target {low_gap:+.1f} / {high_gap:+.1f})")
            continue
        height = brentq(gap, lo, hi, xtol=tolerance, maxiter=8 if quick else 40)
        setup = GaitSetup(*[float(v) for v in s], trunk_height=round(float(height), 5))
        if evaluate_gait(setup, base, log, f"sample {k}: fitted", True).error is None:
            fitted.append(setup)
    rows = {r["parameters"]: r for r in log.rows if r["robot"] == "laikago" and r["layout"].endswith("fitted")}
    ok = [s for s in fitted if abs(rows[s.parameters()]["initial_error"]) <= INITIAL_TOLERANCE
          and rows[s.parameters()]["violation"] <= FEASIBLE]
    if not ok:
        raise SystemExit("no gait candidate reaches the thesis's initial effort at a feasible start")
    return min(ok, key=lambda s: abs(np.nan_to_num(rows[s.parameters()]["thesis_design_error"], nan=1e9)))


def gait_header(setup: GaitSetup, log: Log, seed: int, quick: bool, free: bool) -> str:
    """The calibrated Laikago files' header."""
    row = next(r for r in log.rows if r["robot"] == "laikago" and r["parameters"] == setup.parameters()
               and r["layout"].endswith("fitted"))
    what = ("every joint frame free (Figure 4.10, thesis 4477.644 -> 2910.441); the design variables are "
            "those of\nproblems/laikago_quasistatic_free.toml" if free else
            "leg lengths (Table 4.2, thesis 4477.644 -> 3660.171); the design variables are those\nof "
            "problems/laikago_quasistatic_legs.toml")
    source = "laikago_quasistatic_free.toml" if free else "laikago_quasistatic_legs.toml"
    return f"""Laikago on the quasi-static crawl gait, thesis section 4.2, CALIBRATED:
{what}.

Generated by scripts/calibrate_thesis.py (seed {seed}{', --quick: NOT a calibration' if quick else ''}) from
problems/{source} (unchanged): the same robot, design rule, design
variables and constraints; only the gait the thesis leaves unstated (no
step length, step height, swing profile or trunk path is given) is fitted so
that the initial effort matches Table 4.2 (4477.644). Every value below was
searched, not hand-set (Latin hypercube of {8 if not quick else 0} samples + the shipped gait; for
each, Brent's method on the trunk height):

Fitted (search range):
  step_length {setup.step_length:.4f} m ({RANGE_STEP_LENGTH[0]} - {RANGE_STEP_LENGTH[1]} m)
  step_height {setup.step_height:.4f} m ({RANGE_STEP_HEIGHT[0]} - {RANGE_STEP_HEIGHT[1]} m; the swing profile is gait.py's
    quintic blend and 64 u^3 (1-u)^3 bump: step height changes the effort by
    < 0.1 %, so no other profile was needed)
  stability_margin = zmp_margin {setup.margin:.4f} m ({RANGE_MARGIN[0]} - {RANGE_MARGIN[1]} m)
  centroid_offset [{setup.centroid_offset:.4f}, 0] m ({RANGE_CENTROID_OFFSET[0]} - {RANGE_CENTROID_OFFSET[1]} m: body ahead of its feet)
  trunk_height {setup.trunk_height:.5f} m ({RANGE_TRUNK_HEIGHT[0]} - {RANGE_TRUNK_HEIGHT[1]} m; the feet stand on the ground
    below Table A.1's feet, so a trunk below 0.436 m bends the knees: this is
    the knob that sets the effort, the legs being nearly straight at 0.436 m)
Result: initial effort {row['initial']:.3f} ({100 * row['initial_error']:+.2f} % of 4477.644), start feasible
  (violation {row['violation']:.1e}); the thesis's final legs (front 0.269 / 0.237, rear
  0.278 / 0.230 m) in this gait, motion re-fitted, least-torque forces:
  {row['thesis_design']:.3f} ({100 * row['thesis_design_error']:+.2f} % of 3660.171). Chosen among the candidates
  within 2 % of 4477.644: the one nearest to 3660.171 there
  (calibration_log.md).
Keys: docs/problem-files.md."""


def implied_bounds_text(text: str, hint: Path) -> tuple[str, tuple[float, float]]:
    """The legs text with the design bounds the thesis's result implies, and those relative bounds.

    Every leg length gets ``[r_lo, r_hi] x`` its initial length, with r_lo
    and r_hi the smallest and largest ratio final / initial of the thesis's
    four lengths (Table 4.2): the smallest common relative box that holds the
    thesis's final design, so that no length may go further than the
    thesis's own result went (rounded outwards to 0.1 mm).
    """
    initial = transcribed(text, hint).parametrization.initial
    ratios = np.array(THESIS_LEGS_DESIGN) / initial
    low, high = float(ratios.min()), float(ratios.max())
    head, *blocks = text.split("[[design_variables]]")
    edited = []
    for length, block in zip(initial, blocks):
        block = set_key(block, "lower", f"{math.floor(1e4 * low * length) / 1e4:.4f}")
        block = set_key(block, "upper", f"{math.ceil(1e4 * high * length) / 1e4:.4f}")
        edited.append(block)
    return "[[design_variables]]".join([head, *edited]), (low, high)


# ---------------------------------------------------------------- output
COLUMNS = ("robot", "layout", "weight", "parameters", "initial", "initial_error", "thesis_design",
           "thesis_design_error", "violation", "note")


def write_log(log: Log, out: Path, chosen: dict[str, str]) -> None:
    """calibration_log.csv (every candidate) and calibration_log.md (summary + the trade-off table)."""
    with open(out / "calibration_log.csv", "w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=COLUMNS, extrasaction="ignore")
        writer.writeheader()
        for row in log.rows:
            writer.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in row.items()})
    lines = ["# Calibration log (scripts/calibrate_thesis.py)", "",
             f"{len(log.rows)} candidates evaluated (every one in calibration_log.csv). Errors are relative: "
             "initial against the thesis's initial effort, thesis design against the thesis's final effort "
             "(2-R 789.453; Laikago 3660.171), at the thesis's final design in the candidate's setup.", ""]
    for robot, title in (("planar_2r", "2-R (Table 4.1)"), ("laikago", "Laikago (Table 4.2)")):
        rows = [r for r in log.rows if r["robot"] == robot and not r["note"] and np.isfinite(r["thesis_design"])
                and r["violation"] <= NEAR_BAND]
        front = _pareto(rows)
        lines += [f"## {title}: trade-off (the Pareto front of both errors, {len(front)} of {len(rows)})", "",
                  f"Chosen: {chosen.get(robot, '-')}", "",
                  f"(Candidates whose initial motion misses its band by more than {NEAR_BAND:g} m, e.g. the 2-R "
                  "polygons on the uniform time law, are left out of the front; every row is in the CSV.)", "",
                  "| setup | initial | error | thesis design | error |", "| --- | ---: | ---: | ---: | ---: |"]
        lines += [f"| {r['parameters']} | {r['initial']:.3f} | {100 * r['initial_error']:+.2f} % | "
                  f"{r['thesis_design']:.3f} | {100 * r['thesis_design_error']:+.2f} % |" for r in front]
        lines.append("")
    (out / "calibration_log.md").write_text("\n".join(lines))


def _pareto(rows: list[dict]) -> list[dict]:
    """Rows not dominated in (|initial error|, |thesis-design error|), sorted by the first."""
    key = [(abs(r["initial_error"]), abs(r["thesis_design_error"])) for r in rows]
    front = [r for r, (a, b) in zip(rows, key) if not any(c <= a and d <= b and (c, d) != (a, b) for c, d in key)]
    unique = {r["parameters"]: r for r in sorted(front, key=lambda r: abs(r["initial_error"]))}
    return list(unique.values())


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="a few evaluations only (CI: the machinery, not the fit)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the random starts and the Latin hypercube")
    parser.add_argument("--out", type=Path, default=ROOT / "problems" / "thesis", help="folder of the files and log")
    parser.add_argument("--robots", choices=("all", "planar_2r", "laikago"), default="all")
    return parser.parse_args(argv)


def run(quick: bool, seed: int, out: Path, robots: str = "all") -> dict[str, Path]:
    """Search and write the calibrated files and the log; return the files written."""
    out.mkdir(parents=True, exist_ok=True)
    log, chosen, written = Log(), {}, {}
    rng = np.random.default_rng(seed)
    if robots in ("all", "planar_2r"):
        base = SHIPPED_2R.read_text()
        setup, _ = finish_planar(search_planar(base, log, rng, quick), base, log)
        chosen["planar_2r"] = _planar_parameters(setup)
        text = set_name(replace_header(setup.text(base), planar_header(setup, log, seed, quick)),
                        "planar_2r_calibrated")
        for comment in PLANAR_COMMENTS:
            text = replace_comment(text, *comment)
        written["planar_2r"] = out / "planar_2r_calibrated.toml"
        written["planar_2r"].write_text(text)
    if robots in ("all", "laikago"):
        base = SHIPPED_LEGS.read_text()
        setup = search_gait(base, log, seed, quick)
        chosen["laikago"] = setup.parameters()
        for key, source, name, free in (("laikago_legs", SHIPPED_LEGS, "laikago_legs_calibrated", False),
                                        ("laikago_free", SHIPPED_FREE, "laikago_free_calibrated", True)):
            text = set_name(replace_header(setup.text(source.read_text()), gait_header(setup, log, seed, quick, free)),
                            name)
            text = replace_comment(text, *GAIT_COMMENT)
            unbounded = text
            text = replace_comment(text, *DESIGN_COMMENTS["free" if free else "legs"])
            if free:
                text = exact_objective_curvature(text)
            written[key] = out / f"{name}.toml"
            written[key].write_text(text)
            if not free:
                bounded, (low, high) = implied_bounds_text(unbounded, SHIPPED_LEGS)
                bounded = replace_comment(bounded, *DESIGN_COMMENTS["bounded"])
                note = (f"\n\nDESIGN BOUNDS IMPLIED BY THE THESIS'S RESULT (this variant only): every leg length in\n"
                        f"[{low:.4f}, {high:.4f}] x its Table A.1 length, the smallest common relative box that\n"
                        f"holds the thesis's final legs (front 0.269 / 0.237, rear 0.278 / 0.230 m): no length\n"
                        f"may go further than the thesis's own result went.")
                bounded = set_name(replace_header(bounded, gait_header(setup, log, seed, quick, free) + note),
                                   f"{name}_bounded")
                written[f"{key}_bounded"] = out / f"{name}_bounded.toml"
                written[f"{key}_bounded"].write_text(bounded)
    write_log(log, out, chosen)
    return written


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    for key, path in run(args.quick, args.seed, args.out, args.robots).items():
        print(f"{key}: {path}")
    print(f"log: {args.out / 'calibration_log.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
