"""Figures of the reproduction of chapter 4 (matplotlib, Agg; no display needed).

* :func:`plot_effort_histories`: effort against iteration (Figure 4.2);
* :func:`plot_task_trajectories`: joint angles or torques of every task/leg
  before (dashed) and after (solid) the optimisation (Figures 4.3, 4.4, 4.8,
  4.9), from the arrays of ``solution.npz`` (:func:`codesign_nlp.results.store.solution_arrays`);
* :func:`plot_morphology`: the design before and after as stick figures,
  motors (discs) at the joint frames, projected on coordinate planes
  (Figures 4.7, 4.10).

The figures of every solve (``codesign solve --plots``, :func:`write_solve_figures`):

* :func:`plot_torques_and_effort`: joint torques before/after and the effort
  integrand 1/2 w tau^T tau [N^2 m^2] of every task (its area is the task's effort);
* :func:`plot_arm_poses`: an arm before/after posed along each task path
  (:func:`posed_frames`), or :func:`plot_leg_poses`: the legs before/after
  posed along the gait, side view (legged);
* :func:`plot_convergence`: effort and constraint violation against
  iteration, each run with its own marker and line style
  (:func:`distinct_style`) so that runs lying on top of each other stay visible;
* :func:`plot_refinement`: optimal effort and design variables against the
  refinement level (``codesign solve --refine``, :data:`REFINEMENT_FIGURE`).

Every function writes one PNG atomically and returns its path.
"""

from __future__ import annotations

import io
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator

from codesign_nlp.io import write_bytes_atomic

__all__ = [
    "REFINEMENT_FIGURE",
    "SOLVE_FIGURES",
    "distinct_style",
    "plot_arm_poses",
    "plot_convergence",
    "plot_effort_histories",
    "plot_leg_poses",
    "plot_morphology",
    "plot_refinement",
    "plot_task_trajectories",
    "plot_torques_and_effort",
    "posed_frames",
    "task_names",
    "write_solve_figures",
]

SOLVE_FIGURES = ("torques.png", "design.png", "convergence.png")
"""File names :func:`write_solve_figures` writes into a result folder."""

REFINEMENT_FIGURE = "refinement.png"
"""File name of :func:`plot_refinement` in a result folder (with a ``discretisation`` record)."""

_MARKERS = ("o", "s", "^", "x", "D", "v", "+", "P")
_LINESTYLES = ("-", "--", "-.", ":")
_MARKER_SIZES = (9, 7, 5, 4, 3, 3, 3, 3)

_AXES = {"x": 0, "y": 1, "z": 2}
_QUANTITIES = {"q": ("joint angle [rad]", "joint angles"), "dq": ("joint rate [rad/s]", "joint rates"),
               "tau": ("joint torque [N m]", "joint torques")}


def distinct_style(index: int, n_points: int = 0) -> dict:
    """Matplotlib keywords of the index-th of several overlaid runs.

    Each run gets its own marker (shrinking with the index, so an earlier,
    larger marker shows around a later one lying on top of it), line style
    and a ``markevery`` offset (markers of runs with equal histories do not
    coincide).
    """
    k = index % len(_MARKERS)
    every = max(1, n_points // 12)
    return {
        "marker": _MARKERS[k],
        "markersize": _MARKER_SIZES[k],
        "markerfacecolor": "none" if k % 2 == 0 else None,
        "linestyle": _LINESTYLES[index % len(_LINESTYLES)],
        "markevery": (min(index * max(1, every // 4), max(0, n_points - 1)), every),
        "linewidth": max(0.8, 2.2 - 0.4 * index),
        "zorder": 3 + index,
    }


def _new_figure(width: float, height: float) -> Figure:
    figure = Figure(figsize=(width, height), dpi=100)
    FigureCanvasAgg(figure)
    return figure


def _save(figure, path: str | Path) -> Path:
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png")
    return write_bytes_atomic(path, buffer.getvalue())


def plot_effort_histories(
    histories: Mapping[str, Sequence[dict]],
    path: str | Path,
    *,
    title: str = "",
    reference: tuple[float, float] | None = None,
) -> Path:
    """Effort against iteration for several runs (thesis Figure 4.2).

    Args:
        histories: label -> history (``{"iteration", "effort", ...}`` records,
            as in ``result.json``).
        path: PNG to write.
        title: Figure title.
        reference: Optional (initial, final) effort of the thesis, drawn as
            dashed horizontal lines.
    """
    figure = _new_figure(8, 4.5)
    ax = figure.subplots()
    for k, (label, history) in enumerate(histories.items()):
        points = [(h["iteration"], h["effort"]) for h in history or [] if h.get("effort") is not None]
        if points:
            it, effort = zip(*points)
            ax.plot(it, effort, label=label, **distinct_style(k, len(points)))
    if reference is not None:
        for value, name in zip(reference, ("thesis initial", "thesis final")):
            ax.axhline(value, linestyle="--", color="grey", linewidth=1)
            ax.annotate(f"{name} {value:g}", (0, value), xytext=(2, 2), textcoords="offset points",
                        fontsize=8, color="grey", xycoords=("axes fraction", "data"))
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_xlabel("iteration")
    ax.set_ylabel("effort [N$^2$ m$^2$ s]")
    ax.grid(True, alpha=0.3)
    if ax.lines:
        handles = [line for line in ax.lines if line.get_label() and not line.get_label().startswith("_")]
        if handles:
            ax.legend(handles=handles, fontsize=8)
    if title:
        ax.set_title(title)
    figure.tight_layout()
    return _save(figure, path)


def task_names(arrays: Mapping[str, np.ndarray]) -> list[str]:
    """Task (or leg) names of solution arrays, in their order."""
    names = []
    for key in arrays:
        if key.endswith("/times"):
            names.append(key[: -len("/times")])
    return names


def plot_task_trajectories(
    arrays: Mapping[str, np.ndarray],
    quantity: str,
    path: str | Path,
    *,
    title: str = "",
    tasks: Sequence[str] | None = None,
) -> Path:
    """Joint angles (``"q"``), rates (``"dq"``) or torques (``"tau"``) before and after.

    One subplot per task (rows) and joint (columns); dashed: before
    (``<task>/initial_<quantity>``), solid: after (``<task>/<quantity>``),
    against ``<task>/times``.
    """
    if quantity not in _QUANTITIES:
        raise ValueError(f"unknown quantity '{quantity}' (choose from {', '.join(_QUANTITIES)})")
    tasks = list(tasks) if tasks is not None else task_names(arrays)
    tasks = [t for t in tasks if f"{t}/{quantity}" in arrays or f"{t}/initial_{quantity}" in arrays]
    if not tasks:
        raise ValueError(f"no '{quantity}' arrays to plot")
    n_joints = max(np.atleast_2d(arrays.get(f"{t}/{quantity}", arrays.get(f"{t}/initial_{quantity}"))).shape[1]
                   for t in tasks)
    figure = _new_figure(3.2 * n_joints + 1, 2.2 * len(tasks) + 0.8)
    axes = np.atleast_2d(figure.subplots(len(tasks), n_joints, squeeze=False, sharex="row"))
    ylabel, what = _QUANTITIES[quantity]
    for i, task in enumerate(tasks):
        times = np.asarray(arrays[f"{task}/times"])
        joints = [str(j) for j in arrays.get(f"{task}/joints", [])]
        for j in range(n_joints):
            ax = axes[i, j]
            for prefix, style, label in (("initial_", "--", "before"), ("", "-", "after")):
                values = arrays.get(f"{task}/{prefix}{quantity}")
                if values is None:
                    continue
                values = np.atleast_2d(values)
                if j < values.shape[1]:
                    ax.plot(times[: values.shape[0]], values[:, j], style, label=label, linewidth=1.2,
                            color="tab:grey" if prefix else "tab:blue")
            name = joints[j] if j < len(joints) else f"joint {j + 1}"
            ax.set_title(f"{task}: {name}", fontsize=9)
            ax.grid(True, alpha=0.3)
            ax.tick_params(labelsize=8)
            if j == 0:
                ax.set_ylabel(ylabel, fontsize=8)
            if i == len(tasks) - 1:
                ax.set_xlabel("time [s]", fontsize=8)
    axes[0, 0].legend(fontsize=8)
    figure.suptitle(title or what.capitalize())
    figure.tight_layout()
    return _save(figure, path)


def _trunk_outline(points: np.ndarray) -> np.ndarray:
    """The points ordered by angle around their centroid, closed."""
    centre = points.mean(axis=0)
    order = np.argsort(np.arctan2(points[:, 1] - centre[1], points[:, 0] - centre[0]))
    ordered = points[order]
    return np.vstack([ordered, ordered[:1]])


def _draw_design(ax, frames: np.ndarray, names: Sequence[str], topology, view: str, color: str, alpha: float,
                 label: str, show_axes: bool, axis_length: float) -> None:
    a, b = _AXES[view[0]], _AXES[view[1]]
    index = {n: i for i, n in enumerate(names)}
    positions = frames[:, :3, 3]
    base = next((n for n in names if topology.get(n, (None, ""))[1] == "base"), names[0])
    base_children = [n for n in names if topology.get(n, (None, ""))[0] == base]
    first = True
    for name in names:
        parent, kind = topology.get(name, (None, ""))
        if parent is None or parent not in index:
            continue
        if parent == base and len(base_children) >= 3:
            continue  # drawn as the trunk outline
        p, c = positions[index[parent]], positions[index[name]]
        ax.plot([p[a], c[a]], [p[b], c[b]], "-", color=color, alpha=alpha, linewidth=2.2,
                label=label if first else None)
        first = False
    if len(base_children) >= 3:
        outline = _trunk_outline(positions[[index[n] for n in base_children]][:, [a, b]])
        ax.plot(outline[:, 0], outline[:, 1], "-", color=color, alpha=alpha * 0.8, linewidth=1.2)
    else:
        p = positions[index[base]]
        ax.plot([p[a]], [p[b]], "s", color=color, alpha=alpha, markersize=8)
    for name in names:
        kind = topology.get(name, (None, ""))[1]
        p = positions[index[name]]
        if kind == "joint":
            ax.plot([p[a]], [p[b]], "o", markersize=9, markerfacecolor="white", markeredgecolor=color,
                    markeredgewidth=2, alpha=alpha)
            if show_axes:
                z = frames[index[name], :3, 2] * axis_length
                ax.plot([p[a] - z[a], p[a] + z[a]], [p[b] - z[b], p[b] + z[b]], "-", color=color,
                        alpha=alpha, linewidth=1)
        elif kind == "end_effector":
            ax.plot([p[a]], [p[b]], "v", markersize=6, color=color, alpha=alpha)


def plot_morphology(
    arrays: Mapping[str, np.ndarray],
    topology: Mapping[str, tuple[str | None, str]],
    path: str | Path,
    *,
    views: Sequence[str] = ("xy",),
    title: str = "",
    references: Sequence[np.ndarray] = (),
    show_axes: bool = False,
) -> Path:
    """Stick figures of the design before (grey) and after (colour) at the zero configuration.

    Args:
        arrays: ``frame_names``, ``frames_initial`` and ``frames`` ((n, 4, 4)
            placements in the base frame) of ``solution.npz``.
        topology: frame name -> (parent, kind) (kind ``"base"``, ``"joint"``,
            ``"end_effector"``).
        path: PNG to write.
        views: Coordinate planes, e.g. ``("xy",)`` (2-R arm) or ``("xz",
            "yz")`` (side and front view of a quadruped).
        title: Figure title.
        references: Optional (N, 3) task paths drawn thinly (dotted).
        show_axes: Draw every joint axis as a short line through the motor.

    Links join each frame to its parent; motors are discs at the joint
    frames; end effectors are triangles. Children of a base with three or
    more children (a trunk) are joined by its outline instead.
    """
    names = [str(n) for n in arrays["frame_names"]]
    before = np.asarray(arrays["frames_initial"])
    after = np.asarray(arrays["frames"])
    extent = float(np.ptp(np.vstack([before[:, :3, 3], after[:, :3, 3]]), axis=0).max()) or 1.0
    figure = _new_figure(5.5 * len(views) + 0.5, 5.5)
    axes = np.atleast_1d(figure.subplots(1, len(views), squeeze=False)[0])
    for ax, view in zip(axes, views):
        a, b = _AXES[view[0]], _AXES[view[1]]
        for k, ref in enumerate(references):
            ref = np.asarray(ref)
            ax.plot(ref[:, a], ref[:, b], ":", color="tab:green", linewidth=1,
                    label="task paths" if k == 0 else None)
        _draw_design(ax, before, names, topology, view, "0.55", 0.9, "before", show_axes, 0.06 * extent)
        _draw_design(ax, after, names, topology, view, "tab:red", 0.9, "after", show_axes, 0.06 * extent)
        ax.set_xlabel(f"{view[0]} [m]")
        ax.set_ylabel(f"{view[1]} [m]")
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(True, alpha=0.3)
        ax.set_title({"xy": "x-y plane", "xz": "side view (x-z)", "yz": "front view (y-z)"}.get(view, view),
                     fontsize=10)
        ax.legend(fontsize=8, loc="best")
    if title:
        figure.suptitle(title)
    figure.tight_layout()
    return _save(figure, path)


def posed_frames(frames: np.ndarray, names: Sequence[str], topology: Mapping[str, tuple[str | None, str]],
                 angles: Mapping[str, float]) -> np.ndarray:
    """Placements of every frame with the joints turned by the given angles.

    ``M_f(q) = M_parent(q) (M_parent(0)^-1 M_f(0)) Rz(q_f)``: each frame keeps
    its zero-configuration placement relative to its parent and a joint turns
    about its own z axis (the design's joint convention); joints not in
    ``angles`` stay at 0.

    Args:
        frames: (n, 4, 4) zero-configuration placements in the base frame.
        names: The n frame names.
        topology: frame name -> (parent, kind).
        angles: joint name -> angle [rad].

    Returns:
        (n, 4, 4) posed placements in the base frame.
    """
    index = {n: i for i, n in enumerate(names)}
    posed: dict[str, np.ndarray] = {}

    def place(name: str) -> np.ndarray:
        if name not in posed:
            parent = topology.get(name, (None, ""))[0]
            zero = np.asarray(frames[index[name]], dtype=float)
            if parent is None or parent not in index:
                M = zero.copy()
            else:
                M = place(parent) @ np.linalg.solve(np.asarray(frames[index[parent]], dtype=float), zero)
            if name in angles:
                c, s = np.cos(angles[name]), np.sin(angles[name])
                M = M @ np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]], dtype=float)
            posed[name] = M
        return posed[name]

    return np.stack([place(n) for n in names])


def plot_arm_poses(
    arrays: Mapping[str, np.ndarray],
    topology: Mapping[str, tuple[str | None, str]],
    path: str | Path,
    *,
    view: str = "xy",
    title: str = "",
    n_poses: int = 4,
) -> Path:
    """An arm before (grey) and after (red) posed along each task's path, one panel per task.

    Each panel draws the task's reference path (green) and the design at
    ``n_poses`` instants evenly spaced over the task (fainter = earlier, the
    first pose at t = 0 thin), from the planned joint angles
    ``<task>/initial_q`` and ``<task>/q`` (:func:`posed_frames`).

    Args:
        arrays: ``solution.npz`` arrays (``frame_names``, ``frames_initial``,
            ``frames``, ``<task>/times``, ``joints``, ``reference``, ``q``,
            ``initial_q``).
        topology: frame name -> (parent, kind).
        path: PNG to write.
        view: Coordinate plane drawn, e.g. ``"xy"``.
        title: Figure title.
        n_poses: Poses per design and task.
    """
    names = [str(n) for n in arrays["frame_names"]]
    tasks = [t for t in task_names(arrays) if f"{t}/q" in arrays and f"{t}/joints" in arrays]
    if not tasks:
        raise ValueError("no joint angle arrays to pose the arm with")
    a, b = _AXES[view[0]], _AXES[view[1]]
    figure = _new_figure(4.2 * len(tasks) + 0.4, 4.6)
    axes = np.atleast_1d(figure.subplots(1, len(tasks), squeeze=False)[0])
    extent = float(np.ptp(np.asarray(arrays["frames"])[:, :3, 3], axis=0).max()) or 1.0
    for ax, task in zip(axes, tasks):
        joints = [str(j) for j in arrays[f"{task}/joints"]]
        reference = np.asarray(arrays.get(f"{task}/reference", np.zeros((0, 3))))
        if reference.size:
            ax.plot(reference[:, a], reference[:, b], "-", color="tab:green", linewidth=2.5, alpha=0.6,
                    label="task path", zorder=1)
        for key, frames_key, colour, label in (("initial_q", "frames_initial", "0.5", "before"),
                                               ("q", "frames", "tab:red", "after")):
            q = np.atleast_2d(np.asarray(arrays.get(f"{task}/{key}", np.zeros((0, len(joints))))))
            if not q.size:
                continue
            picks = np.linspace(0, q.shape[0] - 1, max(1, n_poses), endpoint=False).round().astype(int)  # closed paths end where they start
            for rank, k in enumerate(picks):
                posed = posed_frames(np.asarray(arrays[frames_key]), names, topology, dict(zip(joints, q[k])))
                alpha = 0.3 + 0.7 * (rank + 1) / len(picks)
                _draw_design(ax, posed, names, topology, view, colour, alpha,
                             label if rank == len(picks) - 1 else None, False, 0.06 * extent)
        _finish_pose_axes(ax, view, f"{task}: {len(picks)} poses along the path (fainter = earlier)",
                          adjustable="datalim", legend_size=8, legend_place="best")
    if title:
        figure.suptitle(title)
    figure.tight_layout()
    return _save(figure, path)


def _finish_pose_axes(ax, view, title: str, *, adjustable: str, legend_size: int, legend_place: str) -> None:
    """Axis labels [m], equal aspect, grid, title and a legend of the labelled lines of a poses panel."""
    ax.set_xlabel(f"{view[0]} [m]")
    ax.set_ylabel(f"{view[1]} [m]")
    ax.set_aspect("equal", adjustable=adjustable)
    ax.grid(True, alpha=0.3)
    ax.set_title(title, fontsize=9)
    handles = [line for line in ax.lines if line.get_label() and not line.get_label().startswith("_")]
    ax.legend(handles=handles, fontsize=legend_size, loc=legend_place)


def plot_leg_poses(
    arrays: Mapping[str, np.ndarray],
    topology: Mapping[str, tuple[str | None, str]],
    path: str | Path,
    *,
    view: str = "xz",
    title: str = "",
    n_poses: int = 5,
) -> Path:
    """A legged robot's legs posed along its gait, side view: the design before (left) and after (right).

    Each panel draws the trunk (its hip outline) fixed, every leg at
    ``n_poses`` instants evenly spaced over the gait (fainter = earlier), from
    the planned joint angles ``<leg>/initial_q`` and ``<leg>/q``
    (:func:`posed_frames`), the feet's reference paths in the trunk frame
    (green; thick where the foot is in stance) and the floor at the lowest
    stance foot.

    Args:
        arrays: ``solution.npz`` arrays of a legged solve (``frame_names``,
            ``frames_initial``, ``frames``, ``<leg>/joints``, ``q``,
            ``initial_q``, ``reference``, ``stance``).
        topology: frame name -> (parent, kind).
        path: PNG to write.
        view: Coordinate plane drawn (default ``"xz"``, the side view).
        title: Figure title.
        n_poses: Poses per design.
    """
    names = [str(n) for n in arrays["frame_names"]]
    legs = [t for t in task_names(arrays) if f"{t}/q" in arrays and f"{t}/joints" in arrays]
    if not legs:
        raise ValueError("no joint angle arrays to pose the legs with")
    a, b = _AXES[view[0]], _AXES[view[1]]
    figure = _new_figure(10.5, 4.8)
    axes = figure.subplots(1, 2, sharex=True, sharey=True)
    extent = float(np.ptp(np.asarray(arrays["frames"])[:, :3, 3], axis=0).max()) or 1.0
    stance_heights = [np.asarray(arrays[f"{leg}/reference"])[np.asarray(arrays[f"{leg}/stance"], dtype=bool), 2]
                      for leg in legs if f"{leg}/reference" in arrays and f"{leg}/stance" in arrays]
    stance_heights = [h for h in stance_heights if h.size]
    floor = float(min(h.min() for h in stance_heights)) if stance_heights and b == 2 else None
    for ax, (key, frames_key, colour, label) in zip(axes, (("initial_q", "frames_initial", "0.45", "before"),
                                                           ("q", "frames", "tab:red", "after"))):
        for k, leg in enumerate(legs):
            reference = np.asarray(arrays.get(f"{leg}/reference", np.zeros((0, 3))))
            if not reference.size:
                continue
            ax.plot(reference[:, a], reference[:, b], ":", color="tab:green", linewidth=1,
                    label="foot paths (trunk frame)" if k == 0 else None, zorder=1)
            stance = np.asarray(arrays.get(f"{leg}/stance", np.zeros(0)), dtype=bool)
            if stance.shape[0] == reference.shape[0]:
                ax.plot(np.where(stance, reference[:, a], np.nan), np.where(stance, reference[:, b], np.nan),
                        "-", color="tab:green", linewidth=3, alpha=0.5,
                        label="stance" if k == 0 else None, zorder=1)
        if floor is not None:
            ax.axhline(floor, color="saddlebrown", linewidth=1.5, alpha=0.7, label="floor")
        n_samples = min(np.atleast_2d(arrays[f"{leg}/{key}"]).shape[0] for leg in legs if f"{leg}/{key}" in arrays)
        picks = np.linspace(0, n_samples - 1, max(1, n_poses), endpoint=False).round().astype(int)
        for rank, sample in enumerate(picks):
            angles: dict[str, float] = {}
            for leg in legs:
                q = np.atleast_2d(np.asarray(arrays.get(f"{leg}/{key}", np.zeros((0, 0)))))
                if q.size:
                    angles.update(zip((str(j) for j in arrays[f"{leg}/joints"]), map(float, q[sample])))
            posed = posed_frames(np.asarray(arrays[frames_key]), names, topology, angles)
            _draw_design(ax, posed, names, topology, view, colour, 0.25 + 0.75 * (rank + 1) / len(picks),
                         label if rank == len(picks) - 1 else None, False, 0.06 * extent)
        _finish_pose_axes(ax, view, f"{label}: {len(picks)} poses along the gait (fainter = earlier)",
                          adjustable="box", legend_size=7, legend_place="upper center")
    if title:
        figure.suptitle(title)
    figure.tight_layout()
    return _save(figure, path)


def plot_torques_and_effort(arrays: Mapping[str, np.ndarray], path: str | Path, *, title: str = "",
                            weights: Mapping[str, float] | None = None) -> Path:
    """Joint torques before (dashed) and after (solid), and the effort integrand, of every task.

    One row per task (or leg): a column per joint, torque tau [N m] against
    time [s]; the last column the effort integrand ``1/2 w tau^T tau``
    [N^2 m^2] before and after, whose area is the task's effort
    ``1/2 w int tau^T tau dt`` [N^2 m^2 s] (thesis eq. 4.2.1; the legend
    gives both, sampled as the planner does: ``1/2 w dt sum_j tau_j^T tau_j``).

    Args:
        arrays: ``solution.npz`` arrays (``<task>/times``, ``<task>/tau``,
            ``<task>/initial_tau``, ``<task>/joints``).
        path: PNG to write.
        title: Figure title.
        weights: task -> weight w (default 1).
    """
    tasks = [t for t in task_names(arrays) if f"{t}/tau" in arrays]
    if not tasks:
        raise ValueError("no torque arrays to plot")
    n_joints = max(np.atleast_2d(arrays[f"{t}/tau"]).shape[1] for t in tasks)
    figure = _new_figure(2.9 * (n_joints + 1) + 0.6, 2.1 * len(tasks) + 0.9)
    axes = figure.subplots(len(tasks), n_joints + 1, squeeze=False)
    for i, task in enumerate(tasks):
        times = np.asarray(arrays[f"{task}/times"], dtype=float)
        joints = [str(j) for j in arrays.get(f"{task}/joints", [])]
        weight = float((weights or {}).get(task, 1.0))
        for prefix, style, colour, label in (("initial_", "--", "0.45", "before"), ("", "-", "tab:red", "after")):
            tau = arrays.get(f"{task}/{prefix}tau")
            if tau is None:
                continue
            tau = np.atleast_2d(np.asarray(tau, dtype=float))
            for j in range(tau.shape[1]):
                axes[i, j].plot(times[: tau.shape[0]], tau[:, j], style, color=colour, linewidth=1.3, label=label)
            integrand = 0.5 * weight * np.sum(tau * tau, axis=1)
            dt = float(times[1] - times[0]) if times.size > 1 else 0.0
            area = dt * float(np.sum(integrand))  # sampled as the planner's effort: 1/2 w dt sum tau^T tau
            axes[i, -1].plot(times[: tau.shape[0]], integrand, style, color=colour, linewidth=1.3,
                             label=f"{label}: {area:.4g} N$^2$m$^2$s")
            if not prefix:
                axes[i, -1].fill_between(times[: tau.shape[0]], integrand, color=colour, alpha=0.12)
        for j in range(n_joints):
            axes[i, j].set_title(f"{task}: {joints[j] if j < len(joints) else f'joint {j + 1}'}", fontsize=9)
            axes[i, j].set_ylabel("torque [N m]", fontsize=8)
        axes[i, -1].set_title(f"{task}: effort integrand", fontsize=9)
        axes[i, -1].set_ylabel("1/2 w $\\tau^T\\tau$ [N$^2$ m$^2$]", fontsize=8)
        axes[i, -1].legend(fontsize=7, loc="upper right")
        for ax in axes[i]:
            ax.grid(True, alpha=0.3)
            ax.tick_params(labelsize=8)
            if i == len(tasks) - 1:
                ax.set_xlabel("time [s]", fontsize=8)
    axes[0, 0].legend(fontsize=8)
    figure.suptitle(title or "Joint torques and effort integrand, before (dashed) and after (solid)")
    figure.tight_layout()
    return _save(figure, path)


def plot_convergence(histories: Mapping[str, Sequence[dict]], path: str | Path, *, title: str = "") -> Path:
    """Effort [N^2 m^2 s] and largest constraint violation against iteration, one line per run.

    Args:
        histories: label -> history (``result.json`` entries with
            ``iteration``, ``effort`` and optionally ``constraint_violation``).
        path: PNG to write.
        title: Figure title.

    Every run has its own marker and line style (:func:`distinct_style`), so
    runs with identical histories (e.g. Ipopt with analytic, finite-difference
    and AD Jacobians) remain visible. Violations are drawn on a log scale
    (zeros at the axis floor 1e-12).
    """
    figure = _new_figure(10, 4.2)
    effort_ax, violation_ax = figure.subplots(1, 2)
    for k, (label, history) in enumerate(histories.items()):
        points = [h for h in history or [] if h.get("effort") is not None]
        if not points:
            continue
        style = distinct_style(k, len(points))
        effort_ax.plot([h["iteration"] for h in points], [h["effort"] for h in points], label=label, **style)
        violations = [(h["iteration"], max(float(h["constraint_violation"]), 1e-12))
                      for h in points if h.get("constraint_violation") is not None]
        if violations:
            it, value = zip(*violations)
            violation_ax.plot(it, value, label=label, **style)
    for ax, ylabel in ((effort_ax, "effort [N$^2$ m$^2$ s]"), (violation_ax, "largest constraint violation")):
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
        ax.set_xlabel("iteration")
        ax.set_ylabel(ylabel)
        ax.grid(True, alpha=0.3, which="both")
        if ax.lines:
            ax.legend(fontsize=8)
    if violation_ax.lines:
        violation_ax.set_yscale("log")
    effort_ax.set_yscale("log" if effort_ax.lines and _spans_decades(effort_ax) else "linear")
    figure.suptitle(title or "Convergence")
    figure.tight_layout()
    return _save(figure, path)


def plot_refinement(discretisation: Mapping, path: str | Path, *, title: str = "") -> Path:
    """Optimal effort [N^2 m^2 s] and every design variable against the refinement level.

    Args:
        discretisation: A ``result.json`` ``discretisation`` record
            (:func:`codesign_nlp.results.store.discretisation_record`): its
            ``levels`` (``level``, ``effort``, ``design``, ``samples``) and
            ``tolerance``.
        path: PNG to write.
        title: Figure title.

    The effort panel labels every level with its samples per chain (the
    largest); the design panel draws each variable relative to its value at
    the last level, ``xi_L / xi_last - 1`` (a zero final value: the
    difference), so that variables of different sizes share an axis and
    the tolerance band ``+-tolerance`` shows where they agree.
    """
    levels = list(discretisation.get("levels") or [])
    figure = _new_figure(10, 4.2)
    effort_ax, design_ax = figure.subplots(1, 2)
    numbers = [int(level["level"]) for level in levels]
    effort_ax.plot(numbers, [level["effort"] for level in levels], marker="o")
    for level in levels:
        samples = max(level.get("samples", {}).values(), default=0)
        effort_ax.annotate(f"{samples} samples", (level["level"], level["effort"]), textcoords="offset points",
                           xytext=(4, 6), fontsize=8)
    names = list(levels[-1]["design"]) if levels else []
    for k, name in enumerate(names):
        final = levels[-1]["design"][name]
        values = [level["design"][name] for level in levels]
        change = [v / final - 1.0 if final != 0 else v - final for v in values]
        design_ax.plot(numbers, change, label=name, **distinct_style(k, len(numbers)))
    tolerance = float(discretisation.get("tolerance") or 0.0)
    if tolerance > 0 and numbers:
        design_ax.axhspan(-tolerance, tolerance, color="0.85", label=f"+-{tolerance:g}")
    for ax, ylabel in ((effort_ax, "optimal effort [N$^2$ m$^2$ s]"),
                       (design_ax, "design variable / last level's - 1")):
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
        ax.set_xlabel("refinement level (knot spans and samples x 2 per level)")
        ax.set_ylabel(ylabel)
        ax.grid(True, alpha=0.3)
    if design_ax.lines:
        design_ax.legend(fontsize=8)
    state = "converged" if discretisation.get("converged") else "not converged"
    figure.suptitle(f"{title or 'Refinement'} ({state})")
    figure.tight_layout()
    return _save(figure, path)


def _spans_decades(ax) -> bool:
    values = np.concatenate([np.asarray(line.get_ydata(), dtype=float) for line in ax.lines])
    values = values[np.isfinite(values) & (values > 0)]
    return values.size > 0 and values.max() / values.min() > 30.0


def write_solve_figures(
    arrays: Mapping[str, np.ndarray],
    record: Mapping,
    topology: Mapping[str, tuple[str | None, str]],
    out_dir: str | Path,
    *,
    weights: Mapping[str, float] | None = None,
) -> list[Path]:
    """The figures of one solve (:data:`SOLVE_FIGURES`) in out_dir.

    Args:
        arrays: Its ``solution.npz`` arrays.
        record: Its ``result.json`` record (``problem.name``, ``solver``, ``history``).
        topology: frame name -> (parent, kind) of the design.
        out_dir: The result folder.
        weights: task -> effort weight w (default 1).

    Returns:
        The files written: torques and effort integrand, the design before and
        after (posed over the task paths for an arm, posed along the gait in
        side view for a legged robot), the convergence history.
    """
    out = Path(out_dir)
    name = f"{record.get('problem', {}).get('name', '')} / {record.get('solver', '')}"
    legged = any(key.endswith("/forces") for key in arrays)
    files = [plot_torques_and_effort(arrays, out / SOLVE_FIGURES[0], weights=weights,
                                     title=f"{name}: torques (dashed before, solid after)")]
    if legged:
        files.append(plot_leg_poses(arrays, topology, out / SOLVE_FIGURES[1],
                                    title=f"{name}: legs posed along the gait, side view"))
    else:
        files.append(plot_arm_poses(arrays, topology, out / SOLVE_FIGURES[1], view=_arm_view(arrays),
                                    title=f"{name}: design before (grey), after (red), posed along the task paths"))
    files.append(plot_convergence({str(record.get("solver", "run")): record.get("history") or []},
                                  out / SOLVE_FIGURES[2], title=f"{name}: convergence"))
    return files


def _arm_view(arrays: Mapping[str, np.ndarray]) -> str:
    """The coordinate plane of widest spread of the frames and task paths (``"xy"`` for a planar arm in x-y)."""
    points = [np.asarray(arrays["frames_initial"])[:, :3, 3], np.asarray(arrays["frames"])[:, :3, 3]]
    points += [np.asarray(arrays[k]) for k in arrays if k.endswith("/reference")]
    normal = int(np.argmin(np.ptp(np.vstack(points), axis=0)))
    return {0: "yz", 1: "xz", 2: "xy"}[normal]
