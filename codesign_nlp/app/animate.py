"""Animations of a solve: the initial and optimised designs performing each task (``codesign animate``).

Each frame poses a MuJoCo model of the design (:func:`codesign_nlp.verify.mujoco_model.build_mujoco_model`)
at the planned joint angles of ``solution.npz`` (a kinematic playback of the
plan, not a simulation), draws the task's target path as small spheres and
overlays the time [s] and the effort accumulated so far [N^2 m^2 s]
(``1/2 w dt sum tau^T tau`` up to that sample). The initial design plays
first, then the optimised one, or both side by side (``side_by_side``).
Frames are rendered offscreen with ``mujoco.Renderer``, which needs an OpenGL
context: without a display set ``MUJOCO_GL=egl`` or ``MUJOCO_GL=osmesa``
(Debian: ``libosmesa6``) before Python starts. Videos are written by
imageio: MP4 through imageio-ffmpeg, GIF through pillow.

Fixed-base results only for now: a legged result raises
:class:`~codesign_nlp.exceptions.CodesignError` saying so.
"""

from __future__ import annotations

import math
import os
import warnings
from dataclasses import dataclass
from pathlib import Path

import imageio.v2 as imageio
import mujoco
import numpy as np
from PIL import Image, ImageDraw

from codesign_nlp.exceptions import CodesignError
from codesign_nlp.results.store import LoadedResult, load_result
from codesign_nlp.verify.mujoco_model import build_mujoco_model

__all__ = ["AnimationSettings", "GL_HINT", "animate_result"]

GL_HINT = "set MUJOCO_GL=egl or MUJOCO_GL=osmesa (Debian: apt-get install libosmesa6) to render without a display"


@dataclass(frozen=True)
class AnimationSettings:
    """How an animation is rendered.

    Attributes:
        fps: Frames per second of the video [1/s].
        height: Frame height [px] (of one design's view).
        width: Frame width [px] (of one design's view).
        min_duration_s: Each design's playback lasts at least this long [s]
            (slowed down if the task is shorter).
    """

    fps: int = 25
    height: int = 360
    width: int = 480
    min_duration_s: float = 2.0


def _camera(model: mujoco.MjModel, points: np.ndarray) -> mujoco.MjvCamera:
    """A free camera looking along the axis of least spread of the points, all in view."""
    low, high = points.min(axis=0), points.max(axis=0)
    camera = mujoco.MjvCamera()
    mujoco.mjv_defaultFreeCamera(model, camera)
    camera.lookat[:] = 0.5 * (low + high)
    radius = 0.5 * float(np.linalg.norm(high - low)) + 0.1
    camera.distance = 1.15 * radius / math.tan(math.radians(model.vis.global_.fovy) / 2.0)
    normal = int(np.argmin(high - low))
    camera.azimuth, camera.elevation = {0: (0.0, 0.0), 1: (90.0, 0.0), 2: (90.0, -89.9)}[normal]
    return camera


def _add_path(scene: mujoco.MjvScene, path: np.ndarray, radius: float) -> None:
    """The target path as small green spheres in the scene's user geoms."""
    for point in path[:: max(1, len(path) // 80)]:
        if scene.ngeom >= scene.maxgeom:
            return
        mujoco.mjv_initGeom(scene.geoms[scene.ngeom], mujoco.mjtGeom.mjGEOM_SPHERE, np.array([radius, 0, 0]),
                            np.asarray(point, dtype=float), np.eye(3).ravel(), np.array([0.1, 0.7, 0.2, 0.9]))
        scene.ngeom += 1


def _overlay(image: np.ndarray, lines: list[str]) -> np.ndarray:
    picture = Image.fromarray(image)
    draw = ImageDraw.Draw(picture)
    for k, line in enumerate(lines):
        draw.text((8, 6 + 14 * k), line, fill=(255, 255, 255))
    return np.asarray(picture)


def _task_frames(loaded: LoadedResult, task: str, label: str, settings: AnimationSettings,
                 renderer: mujoco.Renderer, model: mujoco.MjModel, camera: mujoco.MjvCamera,
                 n_frames: int, weight: float) -> list[np.ndarray]:
    times = np.asarray(loaded.array(f"{task}/times"), dtype=float)
    q = np.asarray(loaded.design_array(task, label, "q"), dtype=float)
    tau = np.asarray(loaded.design_array(task, label, "tau"), dtype=float)
    path = np.asarray(loaded.array(f"{task}/reference"), dtype=float)
    dt = float(times[1] - times[0]) if times.size > 1 else 0.0
    effort = np.cumsum(0.5 * weight * dt * np.sum(tau * tau, axis=1))
    data = mujoco.MjData(model)
    frames = []
    extent = float(np.ptp(path, axis=0).max()) or 1.0
    for t in np.linspace(times[0], times[-1], n_frames):
        k = int(np.clip(np.searchsorted(times, t), 0, times.size - 1))
        data.qpos[:] = [np.interp(t, times, q[:, j]) for j in range(q.shape[1])]
        mujoco.mj_kinematics(model, data)
        renderer.update_scene(data, camera=camera)
        _add_path(renderer.scene, path, 0.006 * extent + 0.004)
        frames.append(_overlay(renderer.render().copy(), [
            f"{loaded.problem.name}: {task}, {label} design",
            f"t = {t:5.2f} s   effort so far {effort[k]:8.2f} N^2 m^2 s",
        ]))
    return frames


def animate_result(
    result_dir: str | Path,
    out: str | Path | None = None,
    *,
    task: str | None = None,
    side_by_side: bool = False,
    settings: AnimationSettings = AnimationSettings(),
) -> Path:
    """Render the initial and optimised designs performing the tasks of a result folder into a video.

    Args:
        result_dir: A ``codesign solve`` folder.
        out: Video file, ``.mp4`` or ``.gif`` (default ``DIR/animation.mp4``).
        task: Only this task (default every task, one after the other).
        side_by_side: Initial (left) and optimised (right) in one frame.
        settings: Frame rate, size and the least duration per design.

    Returns:
        The file written.

    Raises:
        CodesignError: a legged result (not yet animated), an unknown task, an unsupported file type, or no
            OpenGL context (the message says how to get one).
    """
    loaded = load_result(result_dir)
    if loaded.problem.gait is not None:
        raise CodesignError("codesign animate: legged results are not animated yet (fixed-base arms only)")
    out = Path(out) if out is not None else Path(result_dir) / "animation.mp4"
    if out.suffix.lower() not in (".mp4", ".gif"):
        raise CodesignError(f"codesign animate: '{out}': the video must end in .mp4 or .gif")
    tasks = [t.name for t in loaded.problem.tasks]
    if task is not None:
        if task not in tasks:
            raise CodesignError(f"codesign animate: no task '{task}' in {result_dir} (tasks: {', '.join(tasks)})")
        tasks = [task]
    weight = float(loaded.problem.objective.weight)
    models = {label: build_mujoco_model(design, loaded.rule.joint_inertias(design), gravity=loaded.problem.gravity)
              for label, design in loaded.designs.items()}
    points = np.vstack([np.asarray(loaded.array(f"{t}/reference")) for t in tasks]
                       + [d.placements_array()[:, :3, 3] for d in loaded.designs.values()])
    camera = _camera(models["initial"], points)
    if not os.environ.get("MUJOCO_GL") and not os.environ.get("DISPLAY"):
        # without either, MuJoCo falls back to GLFW, whose failed start can abort later renderers
        raise CodesignError(f"codesign animate: no OpenGL context (neither MUJOCO_GL nor DISPLAY is set); {GL_HINT}")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # GLFW warns before MuJoCo raises when there is no display
            renderers = {label: mujoco.Renderer(model, height=settings.height, width=settings.width)
                         for label, model in models.items()}
    except (mujoco.FatalError, RuntimeError, ImportError, OSError, AttributeError) as error:
        raise CodesignError(f"codesign animate: no OpenGL context ({type(error).__name__}: {error}); {GL_HINT}") from None
    frames: list[np.ndarray] = []
    try:
        for name in tasks:
            times = np.asarray(loaded.array(f"{name}/times"))
            n = max(int(round(settings.fps * settings.min_duration_s)), int(round(settings.fps * (times[-1] - times[0]))))
            views = {label: _task_frames(loaded, name, label, settings, renderers[label], models[label], camera, n, weight)
                     for label in models}
            if side_by_side:
                frames += [np.hstack([a, b]) for a, b in zip(views["initial"], views["optimised"])]
            else:
                frames += views["initial"] + views["optimised"]
    finally:
        for renderer in renderers.values():
            renderer.close()
    out.parent.mkdir(parents=True, exist_ok=True)
    if out.suffix.lower() == ".gif":
        imageio.mimsave(out, frames, duration=1000.0 / settings.fps, loop=0)
    else:
        imageio.mimsave(out, frames, fps=settings.fps, macro_block_size=8)
    return out
