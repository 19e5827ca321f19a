"""codesign reproduce: report sections, figures, failing steps, thesis constants."""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path
from types import SimpleNamespace

import imageio.v2 as imageio
import matplotlib.image as mpimg
import numpy as np
import pytest

from codesign_nlp.app import figures, reproduce
from codesign_nlp.app.cli import main
from codesign_nlp.solvers.base import IterationRecord, SolveStart
from codesign_nlp.solvers.registry import SOLVERS
from small_problems import write_small_2r


def test_thesis_constants():
    """The thesis's numbers of Tables 4.1, 4.2 and Figure 4.10 are the printed ones."""
    t = reproduce.THESIS
    assert t["table-4.1"] == {
        "link 1 length (m)": (1.5, 0.994),
        "link 2 length (m)": (1.5, 1.844),
        "effort": (978.649, 789.453),
        "tracking error (m)": (1.2412e-06, 2.5739e-06),
    }
    assert t["table-4.2"] == {
        "front upper leg length (m)": (0.253, 0.269),
        "front lower leg length (m)": (0.278, 0.237),
        "rear upper leg length (m)": (0.253, 0.278),
        "rear lower leg length (m)": (0.278, 0.230),
        "effort (Matlab)": (4477.644, 3660.171),
        "effort (MuJoCo)": (5599.212, 4025.264),
    }
    assert t["figure-4.10"] == {"effort": (4477.644, 2910.441)}
    assert reproduce.thesis_value("table-4.2", "effort (MuJoCo)", "after") == 4025.264
    assert reproduce.thesis_value("table-4.1", "effort (MuJoCo)", "after") is None
    assert reproduce.relative_difference(110.0, 100.0) == pytest.approx(0.1)
    assert reproduce.relative_difference(None, 100.0) is None


def test_every_row_that_can_differ_has_an_explanation():
    """Every thesis row that may differ from ours has a recorded explanation."""
    # The initial link and leg lengths are the thesis's own (Table A.1); everything else may differ.
    for target, rows in reproduce.THESIS.items():
        for row in rows:
            for phase in ("before", "after"):
                if phase == "before" and "length" in row:
                    continue
                assert reproduce.explanation(target, row, phase) != "No explanation recorded.", (target, row, phase)
    assert "Figure 4.1" in reproduce.explanation("table-4.1", "effort", "before")
    assert "[1, 2] m" in reproduce.explanation("table-4.1", "effort", "after")
    assert "gait" in reproduce.explanation("table-4.2", "effort (Matlab)", "before")


@pytest.fixture(scope="module")
def quick_2r(tmp_path_factory):
    """A quick table-4.1 run with tiny iteration limits and a projected gradient that raises."""
    out = tmp_path_factory.mktemp("repro")
    mp = pytest.MonkeyPatch()
    mp.setattr(reproduce, "TWO_R_VARIANTS", reproduce.TWO_R_VARIANTS[1:])  # the bounded file only: fast

    def broken_pg(settings, nlp):
        raise RuntimeError("pg deliberately broken by the test")

    limits = dict(reproduce.QUICK_ITERATIONS, ipopt=3)
    try:
        with SOLVERS.temporarily("pg", "broken", broken_pg):  # in-process: the registration must apply
            run = reproduce.run_reproduction("table-4.1", out, quick=True, isolate=False, quick_iterations=limits)
    finally:
        mp.undo()
    return run


def test_quick_table_4_1_report_and_figures(quick_2r):
    """A quick table-4.1 run writes its report section and readable figures, and verifies in MuJoCo."""
    report = (quick_2r.out_dir / "report.md").read_text()
    assert "## Table 4.1" in report
    assert "## Table 4.2" not in report and "## Figure 4.10" not in report
    assert "## Differences from the thesis" in report and "## Versions" in report
    assert "| effort | 978.649 |" in report
    assert "Figure 4.1" in report  # the explanation of the initial effort
    names = [name for name, _ in quick_2r.sections[0].figures]
    assert "figure_4_2_effort_history.png" in names
    assert "figure_4_4_joint_torques_bounded.png" in names and "morphology_2r_bounded.png" in names
    for name in names:
        image = mpimg.imread(quick_2r.out_dir / name)
        assert image.ndim == 3 and image.shape[0] > 100 and image.shape[1] > 100
    assert (quick_2r.out_dir / "table-4.1" / "bounded" / "ipopt" / "verify.json").exists()


def test_failing_step_is_reported_not_raised(quick_2r):
    """A solver that raises is a failed step in the report; the other steps still run."""
    assert not quick_2r.ok
    steps = quick_2r.sections[0].steps
    failed = [s for s in steps if not s.ok]
    assert failed and all("pg" in s.name for s in failed)
    assert any(s.ok and "ipopt" in s.name for s in steps)
    report = (quick_2r.out_dir / "report.md").read_text()
    assert "FAILED: RuntimeError: pg deliberately broken" in report
    assert "SOME STEPS FAILED" in report


def test_all_sections_present_when_every_solve_fails(tmp_path, monkeypatch, capsys):
    """When every solve fails, the report still has every section and the command exits non-zero."""
    def broken(request, isolate):
        raise RuntimeError(f"no solve of {request.path.name}")

    monkeypatch.setattr(reproduce, "_run_solve", broken)
    code = main(["reproduce", "all", "--quick", "--out", str(tmp_path)])
    assert code != 0
    report = (tmp_path / "report.md").read_text()
    for title in ("## Table 4.1", "## Table 4.2", "## Figure 4.10", "## Differences from the thesis"):
        assert title in report
    assert report.count("no solve of") >= 6
    out = capsys.readouterr()
    assert "wall time" in out.out and "report" in out.out  # the closing summary
    assert "failed" in out.err


def test_figures_on_synthetic_arrays(tmp_path):
    """The figure functions draw PNGs from solution-like arrays and refuse a missing quantity."""
    t = np.linspace(0, 1, 11)
    frames = np.repeat(np.eye(4)[None], 3, axis=0)
    frames[1, :3, 3] = [0, 0, -0.3]
    frames[2, :3, 3] = [0.1, 0, -0.6]
    arrays = {
        "frame_names": np.array(["base", "j", "ee"]), "frames_initial": frames, "frames": frames * 1.0,
        "leg/times": t, "leg/q": np.c_[t, t ** 2], "leg/initial_q": np.c_[t, -t], "leg/joints": np.array(["a", "b"]),
    }
    topology = {"base": (None, "base"), "j": ("base", "joint"), "ee": ("j", "end_effector")}
    paths = [
        figures.plot_task_trajectories(arrays, "q", tmp_path / "q.png"),
        figures.plot_morphology(arrays, topology, tmp_path / "m.png", views=("xz", "yz"), show_axes=True),
        figures.plot_effort_histories({"a": [{"iteration": 0, "effort": 2.0}, {"iteration": 1, "effort": 1.0}]},
                                      tmp_path / "e.png", reference=(2.0, 1.5)),
    ]
    for path in paths:
        assert mpimg.imread(path).shape[2] in (3, 4)
    with pytest.raises(ValueError):
        figures.plot_task_trajectories(arrays, "tau", tmp_path / "none.png")


def test_time_limit_kills_the_solver_process(tmp_path, monkeypatch):
    """An isolated solve beyond the time limit is a failed step; the run goes on (and stays short)."""
    monkeypatch.setattr(reproduce, "TWO_R_VARIANTS", reproduce.TWO_R_VARIANTS[:1])
    monkeypatch.setattr(reproduce, "TWO_R_SOLVERS", ("ipopt", "pg"))
    start = time.perf_counter()
    run = reproduce.run_reproduction("table-4.1", tmp_path, quick=True, time_limit_s=0.3)
    assert time.perf_counter() - start < 20
    steps = run.sections[0].steps
    assert not run.ok and len(steps) == 2
    assert all("time limit" in step.error for step in steps)
    assert "time limit of 0.3 s exceeded" in (tmp_path / "report.md").read_text()


def test_isolated_solve_reports_the_child_error(tmp_path, monkeypatch):
    """The error of a solve in the child process is the step's error."""
    monkeypatch.setattr(reproduce, "TWO_R_VARIANTS", (("free", "no_such_file.toml"),))
    monkeypatch.setattr(reproduce, "TWO_R_SOLVERS", ("ipopt",))
    run = reproduce.run_reproduction("table-4.1", tmp_path, quick=True)
    step = run.sections[0].steps[0]
    assert not step.ok and "no_such_file.toml" in step.error


def test_bounds_note_marks_lengths_on_a_bound():
    """The bounds note lists the leg-length bounds and the lengths that end on one."""
    spec = SimpleNamespace(kind="link_length", parent="FR_T2", child="FR_T3", lower=0.2, upper=0.3)
    problem = SimpleNamespace(design_variables=(spec,))
    record = {"leg_lengths_m": {"FR": {"FR_T1->FR_T2": 0.05, "FR_T2->FR_T3": 0.2, "FR_T3->FR_foot": 0.25}}}
    rows = [reproduce.Row(name, 0.25, 0.2) for name, _, _ in reproduce._LEG_ROWS]
    note = reproduce._bounds_note(problem, record, rows)
    assert "front upper leg [0.2000, 0.3000]" in note and "front upper leg on its lower bound" in note
    assert reproduce._bounds_note(SimpleNamespace(), record, rows) == ""


def test_progress_printer_prints_the_latest_iterate(capsys):
    """The progress observer prints the solver's start and, every interval, its latest iterate."""
    printer = reproduce._ProgressPrinter("file/ipopt", interval=0.05)
    with printer:
        printer.on_start(SolveStart("ipopt", 3, 1, 2.0, 5))
        printer.on_iteration(IterationRecord(3, 1.5, 0.1, constraint_violation=1e-3))
        time.sleep(0.3)
    out = capsys.readouterr().out
    assert "file/ipopt: ipopt started (at most 5 iterations), initial effort 2.000" in out
    assert "file/ipopt: iteration 3, effort 1.500 N^2 m^2 s, violation 1.0e-03" in out


def test_in_process_time_limit_is_a_failed_step(tmp_path, monkeypatch):
    """In-process, the time limit is an observer of the solve: a solve beyond it is a failed step."""
    monkeypatch.setattr(reproduce, "TWO_R_VARIANTS", reproduce.TWO_R_VARIANTS[1:])
    run = reproduce.run_reproduction("table-4.1", tmp_path, quick=True, isolate=False, time_limit_s=1e-6)
    solves = [s for s in run.sections[0].steps if s.name.startswith("solve")]
    assert len(solves) == 2 and not any(s.ok for s in solves)
    assert all(s.error == "StepTimeout: time limit of 1e-06 s exceeded" for s in solves)


def test_quick_iterations_are_read_only():
    """The --quick iteration limits are a constant; a run takes others as a parameter."""
    with pytest.raises(TypeError):
        reproduce.QUICK_ITERATIONS["ipopt"] = 1
    assert dict(reproduce.QUICK_ITERATIONS) == {"ipopt": 12, "pg": 1, "legged": 2}


def test_quiet_reproduce_prints_only_the_summary(tmp_path, monkeypatch, capsys):
    """-q prints the closing summary table alone: one row per target, the wall time and the report."""
    def broken(request, isolate):
        raise RuntimeError(f"no solve of {request.path.name}")

    monkeypatch.setattr(reproduce, "_run_solve", broken)
    main(["reproduce", "table-4.1", "--quick", "-q", "--out", str(tmp_path)])
    lines = capsys.readouterr().out.strip().splitlines()
    assert lines[0].startswith("codesign reproduce (quick)")
    assert not any(line.startswith("[table-4.1]") or line.startswith("==") for line in lines)
    assert any("table-4.1" in line and "FAILED" in line for line in lines)
    assert any("report" in line and "report.md" in line for line in lines)
    assert len(lines) <= 6


def test_reproduce_solves_never_show_the_ipopt_banner(tmp_path):
    """A reproduction solve in a fresh interpreter (the banner shows once per process) prints no Ipopt banner."""
    problem = write_small_2r(tmp_path)
    code = (
        "import sys; from pathlib import Path; from codesign_nlp.app import reproduce; "
        f"reproduce._solve(reproduce._SolveRequest(Path({str(problem)!r}), 'ipopt', Path({str(tmp_path / 'out')!r}), 3, None))"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120,
                          cwd=Path(__file__).resolve().parents[1])
    assert done.returncode == 0, done.stderr
    assert "Ipopt" not in done.stdout.replace("ipopt", "")  # only our own lines name the solver, in lower case
    assert "effort" in done.stdout and "N^2 m^2 s" in done.stdout  # rounded, unit-bearing progress


def test_quick_run_links_its_animation_or_says_why_not(quick_2r):
    """A quick run renders a short side-by-side clip beside report.md and links it, or notes the missing GL context."""
    report = (quick_2r.out_dir / "report.md").read_text()
    step = next(s for s in quick_2r.sections[0].steps if s.name.startswith("animation"))
    if step.status.startswith("skipped"):
        assert "Animation animation_2r.mp4: not rendered" in report and "no OpenGL context" in report
        return
    assert "Animation: [animation_2r.mp4](animation_2r.mp4)" in report
    reader = imageio.get_reader(str(quick_2r.out_dir / "animation_2r.mp4"))
    assert reader.count_frames() >= 2 * 20 * 3  # three tasks, >= 2 s each at 20 fps


def test_discretisation_note_puts_the_file_level_beside_the_converged_one():
    """A refined record gives a markdown table with one column per level and the verdict; none without one."""
    level = {"samples": {"a": 81}, "control_points": {"a": 25}, "effort": 217.26, "iterations": 64,
             "wall_time_s": 1.0, "link_lengths_m": {"j1->j2": 0.61}}
    finer = {**level, "samples": {"a": 161}, "control_points": {"a": 47}, "effort": 151.6,
             "link_lengths_m": {"j1->j2": 0.54}}
    record = {"discretisation": {"levels": [{**level, "level": 0}, {**finer, "level": 1}], "converged": False,
                                 "stop_reason": "level limit", "tolerance": 1e-3, "total_wall_time_s": 2.0,
                                 "wall_time_ratio": 2.0, "change_last": {"effort": 0.43, "largest": 0.43}}}
    note = reproduce.discretisation_note(record)
    assert "| effort | 217.260 | 151.600 |" in note and "NOT converged (level limit)" in note
    assert reproduce.discretisation_note({}) is None
