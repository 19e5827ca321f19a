"""Result folders of a solve: ``result.json`` and ``solution.npz``, written and read back.

Writing: every solver writes the same schema (see :func:`result_record`).
A result folder is written as a unit (:func:`write_result`): both files are
written and flushed in a hidden staging folder beside it
(``.<name>.writing-<pid>-<random>``), which is renamed into place when the
folder is new; an existing folder first loses its ``result.json``, then gets
the new ``solution.npz`` and last the new ``result.json`` (each an atomic
rename). A run killed at any moment therefore leaves the old pair, the new
pair, or a ``solution.npz`` without ``result.json`` (refused as incomplete),
never a mismatched pair, and no temporary file inside the result folder (a
staging folder left by a killed run is removed by the next write beside it).
Both files carry the same ``run_id``, which the reader checks as well.

A ``result.json`` is self-contained: it embeds the problem file's text and
sha256 (``problem.text``, ``problem.sha256``) and the full solver settings
with any overrides (``solver_settings``), so a folder moved elsewhere, or
whose problem file was deleted, is still read, verified and exported.

Reading: :func:`load_result` reads a folder back into a :class:`LoadedResult`
(the two files, the problem file they name, and both designs rebuilt from the
saved frame placements). Everything that reads a result folder (``codesign
verify``, ``codesign export``, ``codesign reproduce``) reads it here; arrays
of either design are named ``<task or leg>/<prefix><quantity>`` with the
prefix of :data:`DESIGN_LABELS`.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import platform
import shutil
import uuid
import warnings
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import casadi
import numpy as np
import pinocchio

from codesign_nlp.exceptions import CodesignError, ProblemFileError
from codesign_nlp.io import fsync_directory, json_text, npz_bytes, write_bytes_durably
from codesign_nlp.model.actuators import ActuatorSet
from codesign_nlp.model.design import Design
from codesign_nlp.model.design_rules import DesignRule
from codesign_nlp.model.tube import TubeRule
from codesign_nlp.problem.load import Problem, load_problem, load_problem_text, read_problem_text
from codesign_nlp.solvers.settings import SolverSettings
from codesign_nlp.version import __version__

__all__ = [
    "DESIGN_LABELS",
    "LoadedResult",
    "RESULT_FILE",
    "SOLUTION_FILE",
    "check_output_folder",
    "discretisation_record",
    "load_result",
    "result_record",
    "solution_arrays",
    "versions",
    "write_result",
]

# design label -> prefix of its arrays in solution.npz
DESIGN_LABELS = {"initial": "initial_", "optimised": ""}
# design label -> (result.json key of the planner's effort, key of the leg lengths)
_RECORD_KEYS = {
    "initial": ("effort_initial", "leg_lengths_initial_m"),
    "optimised": ("effort_final", "leg_lengths_m"),
}


def versions() -> dict[str, str]:
    """Versions of codesign_nlp and of the libraries that computed a result."""
    return {
        "codesign_nlp": __version__,
        "casadi": casadi.__version__,
        "pinocchio": pinocchio.__version__,
        "numpy": np.__version__,
        "python": platform.python_version(),
    }


def result_record(problem, nlp, result, x_initial: np.ndarray, settings: SolverSettings | None = None,
                  discretisation: dict | None = None) -> dict:
    """The ``result.json`` dictionary of one solver run.

    Keys: problem (path, sha256, name and the file's text), solver_settings
    (every field, overrides applied; None when not given), transcription
    (the NLP's options), solver, status, success, iterations,
    wall_time_s, effort_initial, effort_final [N^2 m^2 s], tracking_rms_m
    (final) and tracking_rms_initial_m [m], max_constraint_violation, design
    (variable name -> value), design_initial, link_lengths_m and
    link_lengths_initial_m (``"parent->child"`` -> [m]),
    jacobian_evaluations, history (per-iteration effort), versions; for
    robots with contacts leg_lengths_initial_m and leg_lengths_m (chain ->
    ``"parent->child"`` -> [m]); and the NLP's :meth:`metrics` (e.g.
    base_equation_residual_max, friction_margin_min_n). Besides: the
    effort of the final motion on every quadrature, ``effort_samples`` (eq.
    3.3.22), ``effort_gauss`` and ``effort_dense`` (the ``Delta t / 20``
    trapezoid; both None for legged problems, whose forces and trunk motion
    exist at the samples only), ``effort_quadrature`` (the rule of
    ``effort_final``), ``regularization_final`` (apart from the effort),
    ``tracking_max_dense_m`` (largest tracked-axis error on the dense grid
    [m], None for legs), ``tracking_dense_within_band`` and
    ``orientation_max_dense_rad`` (None without ``[tasks.orientation]``); a
    ``RuntimeWarning`` when the dense error leaves the band. With a
    refinement (``codesign solve --refine`` or ``--check-discretisation``),
    ``discretisation`` (:func:`discretisation_record`); the rest of the
    record is then the file's own discretisation (level 0).
    """
    names = list(nlp.parametrization.names)
    x = result.x
    finite = bool(np.all(np.isfinite(x)))
    record = {
        "problem": {
            "path": str(problem.path), "sha256": problem.sha256, "name": problem.name, "text": problem.source_text,
        },
        "solver_settings": None if settings is None else dataclasses.asdict(settings),
        "transcription": dataclasses.asdict(nlp.options) if dataclasses.is_dataclass(nlp.options) else None,
        "solver": result.solver,
        "status": result.status,
        "success": bool(result.success),
        "iterations": int(result.iterations),
        "wall_time_s": float(result.wall_time_s),
        "effort_initial": _float_or_none(result.effort_initial),
        "effort_final": _float_or_none(result.effort_final),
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
    record["effort_quadrature"] = problem.objective.quadrature
    dense_error, within = (nlp.tracking_max_dense(x) if finite else (None, None))
    record.update({
        "effort_samples": nlp.effort_by_rule(x, "samples") if finite else None,
        "effort_gauss": nlp.effort_by_rule(x, "gauss") if finite else None,
        "effort_dense": nlp.effort_by_rule(x, "dense") if finite else None,
        "regularization_final": nlp.regularization_term(x) if finite else None,
        "tracking_max_dense_m": dense_error,
        "tracking_dense_within_band": within,
        "orientation_max_dense_rad": nlp.orientation_max_dense(x) if finite else None,
    })
    if within is False:
        warnings.warn(f"{problem.name}: the end-effector leaves its tracking band between the samples (largest "
                      f"error {dense_error:.3g} m on the Delta t / 20 grid); set a finer tracking.check_step",
                      RuntimeWarning, stacklevel=2)
    if nlp.has_contacts:  # per-leg link lengths of legged robots (thesis Table 4.2)
        record["leg_lengths_initial_m"] = leg_lengths(nlp, x_initial)
        record["leg_lengths_m"] = leg_lengths(nlp, x) if finite else None
    record.update(nlp.metrics(x) if finite else dict.fromkeys(nlp.metric_names))
    if isinstance(nlp.rule, TubeRule):  # the tubes of the initial design as well (sections, masses, stress)
        record.update({f"{key}_initial": value for key, value in nlp.tube_metrics(x_initial).items()})
    if discretisation is not None:
        record["discretisation"] = discretisation
    return _finite_or_none(record)


def discretisation_record(levels: list[dict], changes: list[dict], *, tolerance: float, max_levels: int,
                          check: bool, stop_reason: str) -> dict:
    """The ``discretisation`` entry of ``result.json``: every refinement level and how the optimum moved.

    Args:
        levels: Per level (0 = the file's discretisation), its
            :meth:`codesign_nlp.app.refine.LevelSummary.as_record`: control
            points and samples per chain, variables, iterations, status,
            setup/solve/wall time [s], start effort and violation, optimal
            effort [N^2 m^2 s], design variables, link lengths [m] and the
            constraint curvature of its Hessian.
        changes: Per pair of successive levels, the relative change of the
            effort, of every design variable and the largest of them.
        tolerance: The relative tolerance two levels had to meet.
        max_levels: The level limit.
        check: True for ``--check-discretisation`` (one level up, a warning).
        stop_reason: Why the loop stopped (``"converged"``,
            ``"level limit"``, ``"solve failed at level L"``).

    Returns:
        ``{"levels", "changes", "tolerance", "max_levels", "check",
        "converged", "stop_reason", "change_last", "effort_converged",
        "design_converged", "total_wall_time_s", "wall_time_ratio"}``:
        ``converged`` is True when the last change is below the tolerance;
        ``effort_converged`` and ``design_converged`` are the last level's
        (None unless converged); ``wall_time_ratio`` is the total wall time
        of all levels over the first's.
    """
    last = changes[-1] if changes else None
    converged = bool(last is not None and last["largest"] < tolerance)
    total = float(sum(level["wall_time_s"] for level in levels))
    return {
        "levels": levels,
        "changes": changes,
        "tolerance": float(tolerance),
        "max_levels": int(max_levels),
        "check": bool(check),
        "converged": converged,
        "stop_reason": stop_reason,
        "change_last": last,
        "effort_converged": levels[-1]["effort"] if converged else None,
        "design_converged": levels[-1]["design"] if converged else None,
        "total_wall_time_s": total,
        "wall_time_ratio": total / levels[0]["wall_time_s"] if levels and levels[0]["wall_time_s"] > 0 else None,
    }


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


def _float_or_none(value) -> float | None:
    return None if value is None else float(value)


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
    # every chain's torques point by point (one evaluation of the NLP each), the initial point first: the NLP
    # keeps its evaluation of the final one, which the result record asks for next
    torques = {label: [nlp.torques(values, task) for task in nlp.tasks]
               for label, values in (("initial_", x_initial), ("", x))}
    for k, task in enumerate(nlp.tasks):
        for label, values in (("", x), ("initial_", x_initial)):
            q, dq, ddq = nlp.motion(values, task)
            arrays[f"{task.name}/{label}control_points"] = nlp.control_points(values, task)
            arrays[f"{task.name}/{label}q"] = q
            arrays[f"{task.name}/{label}dq"] = dq
            arrays[f"{task.name}/{label}ddq"] = ddq
            arrays[f"{task.name}/{label}tau"] = torques[label][k]
        arrays[f"{task.name}/times"] = task.times
        arrays[f"{task.name}/reference"] = task.reference
        arrays[f"{task.name}/joints"] = np.array(task.chain)
        if nlp.has_contacts:  # ground reaction on the foot, world frame [N]
            arrays[f"{task.name}/forces"] = nlp.forces(x, task)
            arrays[f"{task.name}/initial_forces"] = nlp.forces(x_initial, task)
            arrays[f"{task.name}/stance"] = np.asarray(task.stance)
    return arrays


RESULT_FILE = "result.json"
SOLUTION_FILE = "solution.npz"
_STAGING = ".{name}.writing-"


def check_output_folder(out_dir: str | Path) -> Path:
    """Make sure a result can be written to out_dir, before any solve starts.

    Creates the folder (and its parents) and checks that it and its parent
    (where the staging folder of :func:`write_result` goes) are writable.

    Args:
        out_dir: The output folder.

    Returns:
        The folder as a Path.

    Raises:
        CodesignError: out_dir exists and is not a folder, cannot be created,
            or is not writable (the message names it).
    """
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise CodesignError(f"{out_dir}: output folder exists and is not a folder")
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise CodesignError(f"{out_dir}: cannot create the output folder ({error.strerror or error})") from None
    for folder in (out_dir, out_dir.absolute().parent):
        probe = folder / f".codesign-write-check-{os.getpid()}-{uuid.uuid4().hex[:8]}"
        try:
            probe.mkdir()
            probe.rmdir()
        except OSError as error:
            raise CodesignError(f"{folder}: the output folder is not writable ({error.strerror or error})") from None
    return out_dir


def _remove_stale_staging(parent: Path, name: str) -> None:
    """Remove staging folders left beside ``name`` by killed writers (their process is gone)."""
    prefix = _STAGING.format(name=name)
    for candidate in parent.glob(f"{prefix}*"):
        try:
            pid = int(candidate.name[len(prefix):].split("-")[0])
        except ValueError:
            continue
        if pid == os.getpid() or _process_alive(pid):
            continue
        shutil.rmtree(candidate, ignore_errors=True)


def _process_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def write_result(out_dir: Path, record: dict, arrays: dict[str, np.ndarray]) -> Path:
    """Write ``result.json`` and ``solution.npz`` into out_dir as a unit (see the module docstring).

    Both files get the same fresh ``run_id`` (``record["run_id"]``, array
    ``run_id``).

    Returns:
        The folder.

    Raises:
        OSError: the folder or its parent cannot be written (out_dir is then
            unchanged or holds no ``result.json``).
        TypeError: a record or array that cannot be serialised (nothing is
            touched).
    """
    out_dir = Path(out_dir)
    run_id = uuid.uuid4().hex
    json_data = json_text({**record, "run_id": run_id}).encode("utf-8")
    npz_data = npz_bytes(**{**arrays, "run_id": np.array(run_id)})
    parent = out_dir.absolute().parent
    parent.mkdir(parents=True, exist_ok=True)
    _remove_stale_staging(parent, out_dir.name)
    staging = parent / f"{_STAGING.format(name=out_dir.name)}{os.getpid()}-{uuid.uuid4().hex[:8]}"
    staging.mkdir()
    try:
        write_bytes_durably(staging / SOLUTION_FILE, npz_data)
        write_bytes_durably(staging / RESULT_FILE, json_data)
        fsync_directory(staging)
        if not out_dir.exists():
            try:
                os.rename(staging, out_dir)
                fsync_directory(parent)
                return out_dir
            except OSError:
                if not out_dir.is_dir():
                    raise
        if not out_dir.is_dir():
            raise NotADirectoryError(f"{out_dir}: output folder exists and is not a folder")
        (out_dir / RESULT_FILE).unlink(missing_ok=True)  # the old pair is now incomplete, never mismatched
        fsync_directory(out_dir)
        os.replace(staging / SOLUTION_FILE, out_dir / SOLUTION_FILE)
        fsync_directory(out_dir)
        os.replace(staging / RESULT_FILE, out_dir / RESULT_FILE)
        fsync_directory(out_dir)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    return out_dir


# ================================================================ reading
@dataclass(frozen=True, eq=False)
class LoadedResult:
    """A ``codesign solve`` folder read back.

    Attributes:
        directory: The folder.
        record: ``result.json`` as a dictionary.
        arrays: ``solution.npz`` arrays by name.
        problem: The problem it was solved for.
        designs: ``"initial"`` and ``"optimised"`` designs (problem design
            with the saved frame placements).
        rule: The problem's design rule (at the initial values of its own variables; see :meth:`design_rule`).
        warnings: Non-fatal findings (e.g. the problem file changed since).
    """

    directory: Path
    record: dict = field(repr=False)
    arrays: dict[str, np.ndarray] = field(repr=False)
    problem: Problem = field(repr=False)
    designs: dict[str, Design] = field(repr=False)
    rule: DesignRule = field(repr=False)
    warnings: tuple[str, ...] = ()

    def design_rule(self, label: str) -> DesignRule:
        """The design rule of one design: :attr:`rule` with its own variables (tube sections) at that design's
        values in x (the rule itself for rules without variables)."""
        if not self.rule.parameter_names:
            return self.rule
        n_frames = len(self.problem.build_parametrization(self.problem.build_design()).names)
        x = self.array("x" if label == "optimised" else "x_initial")
        return self.rule.with_parameters(x[n_frames : n_frames + len(self.rule.parameter_names)])

    @property
    def result_file(self) -> Path:
        """``DIR/result.json``."""
        return self.directory / "result.json"

    @property
    def solution_file(self) -> Path:
        """``DIR/solution.npz``."""
        return self.directory / "solution.npz"

    @property
    def sha256_matches(self) -> bool:
        """Whether the problem file is the one solved (its sha256 is the one in ``result.json``)."""
        return self.record["problem"].get("sha256") == self.problem.sha256

    def array(self, key: str) -> np.ndarray:
        """One ``solution.npz`` array.

        Raises:
            CodesignError: the array is missing (the message names the file).
        """
        if key not in self.arrays:
            raise CodesignError(f"{self.solution_file}: missing array '{key}'")
        return self.arrays[key]

    def design_key(self, owner: str, label: str, quantity: str) -> str:
        """Name of one design's array, e.g. ``("FR", "initial", "tau")`` -> ``"FR/initial_tau"``.

        Args:
            owner: Task or leg name.
            label: ``"initial"`` or ``"optimised"``.
            quantity: ``q``, ``dq``, ``ddq``, ``tau``, ``forces`` or ``control_points``.
        """
        return f"{owner}/{DESIGN_LABELS[label]}{quantity}"

    def design_array(self, owner: str, label: str, quantity: str) -> np.ndarray:
        """One design's array (:meth:`design_key`); raises as :meth:`array`."""
        return self.array(self.design_key(owner, label, quantity))

    @property
    def discretisation(self) -> dict | None:
        """The ``discretisation`` record of a refined solve (:func:`discretisation_record`), or None."""
        return self.record.get("discretisation")

    def reported_effort(self, label: str) -> float | None:
        """The planner's effort of a design from ``result.json`` [N^2 m^2 s], None if absent."""
        value = self.record.get(_RECORD_KEYS[label][0])
        return value if isinstance(value, (int, float)) else None

    def actuator_set(self) -> ActuatorSet:
        """The problem's actuators, the gear-ratio block after the frame design variables (as in the NLP)."""
        design = self.problem.build_design()
        offset = len(self.problem.build_parametrization(design).names) + len(self.problem.build_design_rule().parameter_names)
        return self.problem.build_actuators(offset, design)

    def joint_gear_ratios(self, label: str) -> dict[str, float]:
        """Joint -> gear ratio N of one design [-] (joints with a motor; empty without ``[[actuators]]``)."""
        if not self.problem.actuators:
            return {}
        actuators = self.actuator_set()
        ratios = actuators.ratios(self.array("x" if label == "optimised" else "x_initial"))
        return {j: float(n) for j, n, m in zip(actuators.joint_names, ratios, actuators.has_motor) if m}

    def armature(self, label: str) -> dict[str, float]:
        """Joint -> reflected rotor inertia ``N^2 J_m`` of one design [kg m^2] (MuJoCo joint armature)."""
        if not self.problem.actuators:
            return {}
        actuators = self.actuator_set()
        inertia = dict(zip(actuators.joint_names, actuators.rotor_inertia))
        return {j: n**2 * inertia[j] for j, n in self.joint_gear_ratios(label).items()}

    def recorded_leg_lengths(self, label: str) -> dict | None:
        """Leg -> link -> length [m] of a design from ``result.json`` (legged results), or None."""
        return self.record.get(_RECORD_KEYS[label][1])


def _read_json(path: Path) -> dict:
    if not path.is_file():
        if (path.parent / SOLUTION_FILE).is_file():
            raise CodesignError(f"{path}: result file not found beside {SOLUTION_FILE}: an incomplete result folder "
                                "(a write was interrupted); run `codesign solve` again")
        raise CodesignError(f"{path}: result file not found (run `codesign solve` to write it)")
    try:
        record = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
        raise CodesignError(f"{path}: not a valid JSON result file: {error}") from None
    if not isinstance(record, dict):
        raise CodesignError(f"{path}: expected a JSON object, got {type(record).__name__}")
    return record


def _read_npz(path: Path) -> dict[str, np.ndarray]:
    if not path.is_file():
        raise CodesignError(f"{path}: solution file not found beside {RESULT_FILE}: an incomplete result folder "
                            "(run `codesign solve` again)")
    try:
        with np.load(path, allow_pickle=False) as archive:
            return {name: archive[name] for name in archive.files}
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as error:
        raise CodesignError(f"{path}: not a valid .npz solution file: {error}") from None


def _problem_path(record: dict, result_file: Path) -> Path:
    try:
        text = record["problem"]["path"]
    except (KeyError, TypeError):
        raise CodesignError(f"{result_file}: missing key 'problem.path'") from None
    if not isinstance(text, str):
        raise CodesignError(f"{result_file}: problem.path must be a string, got {text!r}")
    path = Path(text)
    candidates = [path] if path.is_absolute() else [path, result_file.parent / path]
    for candidate in candidates:
        if candidate.is_file():
            return candidate
    raise CodesignError(f"{result_file}: problem.path '{text}' does not exist (and result.json embeds no problem "
                        "text: it was written by an older version)")


def _check_run_ids(record: dict, arrays: dict[str, np.ndarray], result_file: Path) -> None:
    """Refuse a result.json and a solution.npz of different runs."""
    saved = record.get("run_id")
    solution = str(arrays["run_id"]) if "run_id" in arrays else None
    if saved is None and solution is None:
        return  # written before run ids existed
    if saved != solution:
        raise CodesignError(
            f"{result_file.parent}: result.json (run {saved}) and solution.npz (run {solution}) are from "
            "different solves (a write was interrupted or a file was copied in); run `codesign solve` again"
        )


def _text_sha256(text: str) -> str:
    return hashlib.sha256(text.encode("utf-8", "surrogatepass")).hexdigest()


def _saved_problem(record: dict, result_file: Path) -> tuple[Problem, list[str]]:
    """The problem a result was solved for: from the text embedded in result.json (or, for older
    results, the file it names), with a warning when the file at the original path differs."""
    entry = record.get("problem")
    if not isinstance(entry, dict):
        raise CodesignError(f"{result_file}: missing key 'problem'")
    text = entry.get("text")
    if not isinstance(text, str) or not text:
        problem = load_problem(_problem_path(record, result_file))
        saved_sha = entry.get("sha256")
        if saved_sha is not None and saved_sha != problem.sha256:
            return problem, [f"{problem.path} changed since the solve (sha256 differs from {result_file})"]
        return problem, []
    path = Path(str(entry.get("path", result_file.parent / "problem.toml")))
    saved_sha = entry.get("sha256")
    if saved_sha is not None and saved_sha != _text_sha256(text):
        raise CodesignError(f"{result_file}: the embedded problem text does not match its sha256 (the file was edited)")
    try:
        problem = load_problem_text(text, path)
    except ProblemFileError as error:
        raise CodesignError(f"{result_file}: embedded problem text: {error}") from None
    notes = []
    if path.is_file():
        try:
            current = read_problem_text(path)
        except ProblemFileError:
            current = None
        if current is None or _text_sha256(current) != problem.sha256:
            notes.append(f"{path} differs from the problem this result was solved for (the text embedded in "
                         f"{result_file} is used)")
    return problem, notes


def load_result(result_dir: str | Path) -> LoadedResult:
    """Read ``result.json``, ``solution.npz`` and the problem they were solved for.

    The problem is rebuilt from the text embedded in ``result.json``
    (relative paths in it resolve against the original file's folder); the
    file at the original path is only compared with it (a warning when it
    differs). Results written before the text was embedded read the file
    named by ``problem.path``.

    Args:
        result_dir: A folder written by ``codesign solve``.

    Returns:
        The :class:`LoadedResult`, with the initial (``frames_initial``) and
        optimised (``frames``) designs rebuilt with
        :meth:`Design.with_placements` on the problem's design.

    Raises:
        CodesignError: a missing or invalid file or key (the message names
            the file); an incomplete folder or a pair of files from different
            runs (their ``run_id`` differ); :class:`~codesign_nlp.exceptions.ProblemFileError` for
            an invalid problem file.
    """
    directory = Path(result_dir)
    if not directory.is_dir():
        raise CodesignError(f"{directory}: result folder not found")
    result_file = directory / "result.json"
    solution_file = directory / "solution.npz"
    record = _read_json(result_file)
    arrays = _read_npz(solution_file)
    _check_run_ids(record, arrays, result_file)
    problem, notes = _saved_problem(record, result_file)
    base_design = problem.build_design()
    for key in ("frame_names", "frames_initial", "frames"):
        if key not in arrays:
            raise CodesignError(f"{solution_file}: missing array '{key}'")
    frame_names = [str(name) for name in arrays["frame_names"]]
    if sorted(frame_names) != sorted(base_design.names):
        raise CodesignError(
            f"{solution_file}: frame_names {frame_names} differ from the problem's frames {list(base_design.names)}"
        )
    designs = {}
    for label, key in (("initial", "frames_initial"), ("optimised", "frames")):
        frames = np.asarray(arrays[key], dtype=float)
        if frames.shape != (len(frame_names), 4, 4):
            raise CodesignError(f"{solution_file}: {key} must have shape ({len(frame_names)}, 4, 4), got {frames.shape}")
        try:
            designs[label] = base_design.with_placements(dict(zip(frame_names, frames)))
        except CodesignError as error:
            raise CodesignError(f"{solution_file}: {key}: {error}") from None
    return LoadedResult(directory, record, arrays, problem, designs, problem.build_design_rule(), tuple(notes))
