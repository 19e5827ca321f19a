"""PNG snapshots of simulated arm motions (``codesign verify --render``).

Rendering needs an OpenGL context (``MUJOCO_GL=egl`` or ``osmesa`` without a
display, set before Python starts); PNG files are encoded with matplotlib.
"""

from __future__ import annotations

import io
import math
import sys
import warnings
from pathlib import Path

import matplotlib.image
import mujoco
import numpy as np

from codesign_nlp.io import write_bytes_atomic
from codesign_nlp.verify.arm_simulation import SimulationResult

__all__ = [
    "RENDER_FRAMES",
    "RENDER_SIZE",
    "render_all",
    "render_frames",
]

RENDER_SIZE = (480, 640)  # (height, width) [px]
RENDER_FRAMES = 4


def _camera(model: mujoco.MjModel, points: np.ndarray) -> mujoco.MjvCamera:
    """Free camera looking at all points along the axis of least spread."""
    low, high = points.min(axis=0), points.max(axis=0)
    camera = mujoco.MjvCamera()
    mujoco.mjv_defaultFreeCamera(model, camera)
    camera.lookat[:] = 0.5 * (low + high)
    radius = 0.5 * float(np.linalg.norm(high - low)) + 0.1
    camera.distance = 1.2 * radius / math.tan(math.radians(model.vis.global_.fovy) / 2.0)
    normal = int(np.argmin(high - low))
    camera.azimuth, camera.elevation = {0: (0.0, 0.0), 1: (90.0, 0.0), 2: (90.0, -89.9)}[normal]
    return camera


def _pose(model: mujoco.MjModel, data: mujoco.MjData, simulation: SimulationResult, step: int) -> None:
    """Put the simulated joint angles of a step into ``data.qpos`` (other joints at zero)."""
    data.qpos[:] = 0.0
    data.qpos[[model.joint(n).qposadr[0] for n in simulation.joint_names]] = simulation.q[step]


def render_frames(
    simulation: SimulationResult,
    directory: str | Path,
    stem: str,
    *,
    n_frames: int = RENDER_FRAMES,
    size: tuple[int, int] = RENDER_SIZE,
) -> list[Path]:
    """Save PNG snapshots of a simulation, evenly spaced in time.

    Args:
        simulation: A :func:`~codesign_nlp.verify.arm_simulation.simulate_task` result.
        directory: Output folder (created if missing).
        stem: File name prefix; files are ``<stem>_<k>.png``.
        n_frames: Number of snapshots (first and last time included).
        size: (height, width) [px].

    Returns:
        The written files.

    Raises:
        mujoco.FatalError, RuntimeError, ImportError, OSError: no usable
            OpenGL context, or the files cannot be written.
    """
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    model = simulation.model
    data = mujoco.MjData(model)
    valid = np.flatnonzero(np.all(np.isfinite(simulation.q), axis=1))
    picks = valid[np.linspace(0, valid.size - 1, max(1, n_frames)).round().astype(int)] if valid.size else []
    points = []
    for k in valid[:: max(1, valid.size // 50)]:
        _pose(model, data, simulation, k)
        mujoco.mj_kinematics(model, data)
        points.append(np.vstack([data.xpos, data.site_xpos]))
    if not points:
        return []
    camera = _camera(model, np.vstack(points))
    written = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # GLFW warns before MuJoCo raises when there is no display
        renderer = mujoco.Renderer(model, height=size[0], width=size[1])
    try:
        for index, k in enumerate(picks):
            _pose(model, data, simulation, k)
            mujoco.mj_forward(model, data)
            renderer.update_scene(data, camera=camera)
            buffer = io.BytesIO()
            matplotlib.image.imsave(buffer, renderer.render(), format="png")
            written.append(write_bytes_atomic(directory / f"{stem}_{index}.png", buffer.getvalue()))
    finally:
        renderer.close()
    return written


def render_all(directory: Path, simulations: dict[tuple[str, str], SimulationResult]) -> dict:
    """Render every simulation (``(design label, task) -> result``); without OpenGL skip with a message.

    Returns:
        ``{"files": [...], "skipped": reason or None}``.
    """
    files = []
    try:
        for (label, task), simulation in simulations.items():
            files += [str(p) for p in render_frames(simulation, directory, f"{label}_{task}")]
    except (mujoco.FatalError, RuntimeError, ImportError, OSError) as error:
        reason = f"{type(error).__name__}: {error}"
        print(
            f"codesign verify: rendering skipped ({reason}); set MUJOCO_GL=egl or MUJOCO_GL=osmesa to render offscreen",
            file=sys.stderr,
        )
        return {"files": files, "skipped": reason}
    return {"files": files, "skipped": None}
