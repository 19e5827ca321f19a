"""Animations of a solve: the initial and optimised designs performing each task (``codesign animate``).

Each frame poses a MuJoCo model of the design at the planned motion of
``solution.npz`` (a kinematic playback of the plan, not a simulation; the
plans are read by :mod:`codesign_nlp.verify.plan`, evaluated between samples
as the verification does) and overlays the time [s] and the effort
accumulated so far [N^2 m^2 s] (``1/2 w dt sum_j tau_j^T tau_j`` over the
samples up to that time, thesis eq. 4.2.1 as the planner samples it).

* Fixed-base arms (:func:`codesign_nlp.verify.mujoco_model.build_mujoco_model`
  plus a light, a sky and a backdrop plane behind the motion): one clip per
  task, the arm at the planned joint angles, the target path as a green line
  of beads and the current target as a yellow sphere.
* Legged robots (the model of :func:`codesign_nlp.verify.legged_simulation.legged_mujoco_model`:
  foot spheres of radius r, the floor at ``z = -r``, plus a trunk box, a
  chequered floor and a light): the whole gait (or its first
  ``duration_s`` seconds), the trunk at the gait's pose, the legs at the
  planned angles, every foot's target path as a line of beads in the leg's
  colour, and the planned ground reactions as arrows from the feet
  (length proportional to the force, :data:`FORCE_ARROW_LENGTH` for the
  largest).

The initial design plays first, then the optimised one, or both side by
side (``side_by_side``). Frames are rendered offscreen with
``mujoco.Renderer``, which needs an OpenGL context: without a display set
``MUJOCO_GL=egl`` or ``MUJOCO_GL=osmesa`` (Debian: ``libosmesa6``) before
Python starts. Videos are written by imageio: MP4 through imageio-ffmpeg, GIF
through pillow.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import os
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator, Protocol

import imageio.v2 as imageio
import mujoco
import numpy as np
from PIL import Image, ImageDraw, ImageFont
from scipy.spatial.transform import Rotation, Slerp

from codesign_nlp.exceptions import CodesignError
from codesign_nlp.model.design import Design
from codesign_nlp.results.store import LoadedResult, load_result
from codesign_nlp.verify.legged_simulation import DEFAULT_FOOT_RADIUS, DEFAULT_LEGGED_SETTINGS
from codesign_nlp.verify.mujoco_model import MujocoSettings, build_mujoco_spec, compile_spec, relative_placement
from codesign_nlp.verify.plan import LeggedPlan, interpolate_rows, legged_plan_from_result, task_plan_from_result

__all__ = ["AnimationSettings", "FORCE_ARROW_LENGTH", "GAIT_TASK", "GL_HINT", "animate_result"]

GL_HINT = "set MUJOCO_GL=egl or MUJOCO_GL=osmesa (Debian: apt-get install libosmesa6) to render without a display"
GAIT_TASK = "gait"
"""The one task of a legged result (``--task gait``)."""
FORCE_ARROW_LENGTH = 0.3  # [m] the arrow of the largest planned ground reaction
_LEG_COLOURS = ((0.85, 0.3, 0.2), (0.2, 0.5, 0.85), (0.9, 0.65, 0.1), (0.55, 0.3, 0.75))


@dataclass(frozen=True)
class AnimationSettings:
    """How an animation is rendered.

    Attributes:
        fps: Frames per second of the video [1/s].
        height: Frame height [px] (of one design's view).
        width: Frame width [px] (of one design's view).
        min_duration_s: Each design's playback lasts at least this long [s]
            (slowed down if the motion is shorter).
        duration_s: Play only the first seconds of each motion [s] (None: all of it).
    """

    fps: int = 25
    height: int = 360
    width: int = 480
    min_duration_s: float = 2.0
    duration_s: float | None = None


class _Motion(Protocol):
    """One design performing one task, posed at any time."""

    times: np.ndarray  # (N,) sample times [s]
    effort_so_far: np.ndarray  # (N,) effort of the samples up to each [N^2 m^2 s]

    def qpos(self, t: float) -> np.ndarray:
        """MuJoCo ``qpos`` of the planned pose at time t [s]."""

    def decorate(self, scene: mujoco.MjvScene, data: mujoco.MjData, t: float) -> None:
        """Add the target paths (and forces) at time t to the scene's geoms."""


def _cumulative_effort(tau: np.ndarray, times: np.ndarray, weight: float) -> np.ndarray:
    """``1/2 w dt sum_{j <= k} tau_j^T tau_j`` for every sample k [N^2 m^2 s] (thesis eq. 4.2.1 sampled)."""
    dt = float(times[1] - times[0]) if times.size > 1 else 0.0
    return np.cumsum(0.5 * weight * dt * np.sum(tau * tau, axis=1))


def _add_geom(scene: mujoco.MjvScene, kind: int, size, position, rgba) -> mujoco.MjvGeom | None:
    if scene.ngeom >= scene.maxgeom:
        return None
    geom = scene.geoms[scene.ngeom]
    mujoco.mjv_initGeom(geom, kind, np.asarray(size, dtype=float), np.asarray(position, dtype=float),
                        np.eye(3).ravel(), np.asarray(rgba, dtype=np.float32))
    scene.ngeom += 1
    return geom


def _add_connector(scene: mujoco.MjvScene, kind: int, width: float, start, end, rgba) -> None:
    start, end = np.asarray(start, dtype=float), np.asarray(end, dtype=float)
    if np.linalg.norm(end - start) < 1e-9:
        return
    geom = _add_geom(scene, kind, np.zeros(3), np.zeros(3), rgba)
    if geom is not None:
        mujoco.mjv_connector(geom, kind, width, start, end)


def _thinned(path: np.ndarray, spacing: float) -> np.ndarray:
    """The points of a path at least spacing [m] apart (a resting foot's repeated points become one)."""
    kept = [path[0]]
    for point in path[1:]:
        if np.linalg.norm(point - kept[-1]) >= spacing:
            kept.append(point)
    if np.linalg.norm(path[-1] - kept[-1]) > 0.0:
        kept.append(path[-1])
    return np.asarray(kept)


def _add_path(scene: mujoco.MjvScene, path: np.ndarray, radius: float, rgba) -> None:
    """A path (thinned to beads 3 radii apart) as a line of beads."""
    points = _thinned(np.asarray(path, dtype=float), 3.0 * radius)
    for a, b in zip(points[:-1], points[1:]):
        _add_connector(scene, mujoco.mjtGeom.mjGEOM_LINE, 2.0, a, b, rgba)
    for point in points:
        _add_geom(scene, mujoco.mjtGeom.mjGEOM_SPHERE, [radius, 0, 0], point, rgba)


def _sample_index(times: np.ndarray, t: float) -> int:
    return int(np.clip(np.searchsorted(times, t + 1e-12, side="right") - 1, 0, times.size - 1))


# ---------------------------------------------------------------- models
def _decorate_spec(spec: mujoco.MjSpec, light_from: np.ndarray, light_at: np.ndarray) -> None:
    """A gradient sky, a soft headlight and a directional light shining from light_from at light_at."""
    spec.add_texture(name="sky", type=mujoco.mjtTexture.mjTEXTURE_SKYBOX, builtin=mujoco.mjtBuiltin.mjBUILTIN_GRADIENT,
                     rgb1=[0.75, 0.82, 0.9], rgb2=[0.25, 0.3, 0.38], width=16, height=16)
    spec.visual.quality.numslices, spec.visual.quality.numstacks = 16, 8  # coarse spheres render faster
    spec.visual.headlight.ambient = [0.35, 0.35, 0.35]
    spec.visual.headlight.diffuse = [0.45, 0.45, 0.45]
    spec.visual.headlight.specular = [0.1, 0.1, 0.1]
    direction = np.asarray(light_at, dtype=float) - np.asarray(light_from, dtype=float)
    spec.worldbody.add_light(name="sun", type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL, pos=light_from,
                             dir=direction / (np.linalg.norm(direction) or 1.0), diffuse=[0.6, 0.6, 0.6],
                             castshadow=False)  # software (OSMesa) shadows cost 3x the frame


def _add_chequered_plane(spec: mujoco.MjSpec, name: str, position: np.ndarray, normal: np.ndarray,
                         square: float) -> None:
    spec.add_texture(name=f"{name}_checker", type=mujoco.mjtTexture.mjTEXTURE_2D,
                     builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER, rgb1=[0.86, 0.87, 0.88],
                     rgb2=[0.76, 0.78, 0.8], width=300, height=300)
    textures = [""] * int(mujoco.mjtTextureRole.mjNTEXROLE)
    textures[int(mujoco.mjtTextureRole.mjTEXROLE_RGB)] = f"{name}_checker"
    spec.add_material(name=f"{name}_material", textures=textures, texrepeat=[1.0 / (2 * square)] * 2,
                      texuniform=True, reflectance=0.0)
    quat = np.zeros(4)
    mujoco.mju_quatZ2Vec(quat, np.asarray(normal, dtype=float))
    spec.worldbody.add_geom(name=name, type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0.0, 0.0, square], pos=position,
                            quat=quat, material=f"{name}_material", contype=0, conaffinity=0)


def _add_motors(spec: mujoco.MjSpec, design: Design, radius: float, half_length: float) -> None:
    """A cylinder along every joint axis (a motor)."""
    for joint in design.joint_names:
        spec.body(joint).add_geom(type=mujoco.mjtGeom.mjGEOM_CYLINDER, size=[radius, half_length, 0.0],
                                  contype=0, conaffinity=0, density=0.0, rgba=[0.85, 0.45, 0.15, 1.0], group=2)


def _view_normal(points: np.ndarray) -> int:
    """The axis (0, 1, 2) of least spread of the points: the arm camera looks along it."""
    return int(np.argmin(np.ptp(points, axis=0)))


def _arm_model(loaded: LoadedResult, label: str, points: np.ndarray) -> mujoco.MjModel:
    """The arm with a light, a sky and a chequered backdrop behind the points (seen from the arm camera)."""
    design = loaded.designs[label]
    extent = float(np.ptp(points, axis=0).max()) or 1.0
    spec = build_mujoco_spec(design, loaded.design_rule(label).joint_inertias(design), gravity=loaded.problem.gravity,
                             settings=MujocoSettings(visual_radius=0.012 * extent))
    _add_motors(spec, design, 0.035 * extent, 0.025 * extent)
    spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.022 * extent] * 3, contype=0, conaffinity=0,
                            rgba=[0.25, 0.27, 0.3, 1.0])  # the fixed base at the origin
    low, high = points.min(axis=0), points.max(axis=0)
    axis = _view_normal(points)
    normal = np.zeros(3)
    position = 0.5 * (low + high)
    if axis == 2:  # seen from above: the backdrop is a floor below
        normal[2], position[2] = 1.0, low[2] - 0.1 * extent
    else:  # seen along +x or +y: the backdrop stands behind
        normal[axis], position[axis] = -1.0, high[axis] + 0.1 * extent
    _add_chequered_plane(spec, "backdrop", position, normal, square=0.125 * extent)
    centre = 0.5 * (low + high)
    _decorate_spec(spec, centre - 2.0 * extent * normal + np.array([0.3, 0.3, 0.0]) * extent, centre)
    return compile_spec(spec, design, floating_base=False)


def _legged_model(loaded: LoadedResult, label: str, centre: np.ndarray) -> mujoco.MjModel:
    """The legged verification model (foot spheres, floor at -r) with a trunk box, a chequered floor and a light."""
    radius = DEFAULT_FOOT_RADIUS
    design, rule = loaded.designs[label], loaded.design_rule(label)
    spec = build_mujoco_spec(
        design, rule.joint_inertias(design), floating_base=True,
        base_inertia=rule.base_body_inertia(design), gravity=loaded.problem.gravity,
        settings=dataclasses.replace(DEFAULT_LEGGED_SETTINGS, visual_radius=0.014), foot_radius=radius, floor=False, name="codesign_legged",
    )
    hips = np.array([relative_placement(design, j)[:3, 3] for j in design.joint_names if design.parent_joint(j) is None])
    low, high = hips.min(axis=0), hips.max(axis=0)
    half = np.maximum(0.5 * (high - low), 0.02) * np.array([1.1, 0.8, 1.0]) + np.array([0.0, 0.0, 0.03])
    spec.body(design.base_name).add_geom(
        type=mujoco.mjtGeom.mjGEOM_BOX, size=half, pos=0.5 * (low + high), contype=0, conaffinity=0,
        density=0.0, rgba=[0.35, 0.4, 0.5, 1.0], group=2,
    )
    _add_motors(spec, design, 0.028, 0.022)
    _add_chequered_plane(spec, "floor", np.array([centre[0], centre[1], -radius]), np.array([0.0, 0.0, 1.0]), 0.1)
    _decorate_spec(spec, centre + np.array([-1.0, 1.5, 3.0]), centre)
    return compile_spec(spec, design, floating_base=True)


# --------------------------------------------------------------- motions
@dataclass(frozen=True, eq=False)
class _ArmMotion:
    """An arm's planned joint motion along a task path."""

    times: np.ndarray
    effort_so_far: np.ndarray
    plan: object  # verify.plan.JointPlan
    qpos_index: np.ndarray
    nq: int
    path: np.ndarray
    bead: float  # [m]

    def qpos(self, t: float) -> np.ndarray:
        qpos = np.zeros(self.nq)
        qpos[self.qpos_index] = self.plan.evaluate(np.array([t]))[0][0]
        return qpos

    def decorate(self, scene: mujoco.MjvScene, data: mujoco.MjData, t: float) -> None:
        _add_path(scene, self.path, self.bead, (0.05, 0.6, 0.2, 1.0))
        k = _sample_index(self.times, t)
        target = self.path[k] if k + 1 >= self.times.size else self.path[k] + (self.path[k + 1] - self.path[k]) * (
            (t - self.times[k]) / (self.times[k + 1] - self.times[k]))
        _add_geom(scene, mujoco.mjtGeom.mjGEOM_SPHERE, [2.2 * self.bead, 0, 0], target, (1.0, 0.85, 0.1, 1.0))


def _arm_motion(loaded: LoadedResult, task: str, label: str, model: mujoco.MjModel, bead: float) -> _ArmMotion:
    spec = next(t for t in loaded.problem.tasks if t.name == task)
    plan = task_plan_from_result(loaded, spec, label)
    times = np.asarray(plan.motion.times, dtype=float)
    return _ArmMotion(
        times=times,
        effort_so_far=_cumulative_effort(plan.motion.tau, times, float(loaded.problem.objective.weight)),
        plan=plan.motion,
        qpos_index=np.array([model.joint(j).qposadr[0] for j in plan.motion.joint_names], dtype=int),
        nq=model.nq,
        path=np.asarray(plan.reference, dtype=float),
        bead=bead,
    )


@dataclass(frozen=True, eq=False)
class _GaitMotion:
    """A legged robot's planned gait: trunk pose, leg angles and ground reactions."""

    times: np.ndarray
    effort_so_far: np.ndarray
    plan: LeggedPlan
    qpos_index: np.ndarray
    nq: int
    feet: tuple[int, ...]  # MuJoCo site ids in leg order
    rotations: Slerp
    force_scale: float  # [m/N]

    def qpos(self, t: float) -> np.ndarray:
        qpos = np.zeros(self.nq)
        t = float(np.clip(t, self.times[0], self.times[-1]))
        qpos[:3] = interpolate_rows(self.times, self.plan.trunk_position, np.array([t]))[0]
        x, y, z, w = self.rotations([t]).as_quat()[0]
        qpos[3:7] = (w, x, y, z)
        qpos[self.qpos_index] = self.plan.evaluate(np.array([t])).q[0]
        return qpos

    def decorate(self, scene: mujoco.MjvScene, data: mujoco.MjData, t: float) -> None:
        forces = interpolate_rows(self.times, self.plan.forces, np.array([float(t)]))[0]
        for leg, colour, site, force in zip(self.plan.legs, _LEG_COLOURS, self.feet, forces):
            _add_path(scene, leg.foot_positions, 0.004, (*colour, 0.9))
            start = data.site_xpos[site]
            _add_connector(scene, mujoco.mjtGeom.mjGEOM_ARROW, 0.012, start, start + self.force_scale * force,
                           (*colour, 1.0))


def _gait_motion(loaded: LoadedResult, plan: LeggedPlan, model: mujoco.MjModel, force_scale: float) -> _GaitMotion:
    times = np.asarray(plan.times, dtype=float)
    return _GaitMotion(
        times=times,
        effort_so_far=_cumulative_effort(plan.samples().tau, times, float(loaded.problem.objective.weight)),
        plan=plan,
        qpos_index=np.array([model.joint(j).qposadr[0] for j in plan.joint_names], dtype=int),
        nq=model.nq,
        feet=tuple(model.site(leg.foot).id for leg in plan.legs),
        rotations=Slerp(times, Rotation.from_matrix(plan.trunk_rotation)),
        force_scale=force_scale,
    )


# ---------------------------------------------------------------- render
def _fitting_camera(model: mujoco.MjModel, points: np.ndarray, azimuth: float, elevation: float,
                    margin: float = 1.15) -> mujoco.MjvCamera:
    """A free camera at the given azimuth and elevation [deg] with all points in view."""
    low, high = points.min(axis=0), points.max(axis=0)
    camera = mujoco.MjvCamera()
    mujoco.mjv_defaultFreeCamera(model, camera)
    camera.lookat[:] = 0.5 * (low + high)
    radius = 0.5 * float(np.linalg.norm(high - low)) + 0.05
    camera.distance = margin * radius / math.tan(math.radians(model.vis.global_.fovy) / 2.0)
    camera.azimuth, camera.elevation = azimuth, elevation
    return camera


def _arm_camera(model: mujoco.MjModel, points: np.ndarray) -> mujoco.MjvCamera:
    """Looking along the axis of least spread of the points (a planar arm face on)."""
    azimuth, elevation = {0: (0.0, 0.0), 1: (90.0, 0.0), 2: (90.0, -89.9)}[_view_normal(points)]
    return _fitting_camera(model, points, azimuth, elevation)


def _overlay(image: np.ndarray, lines: list[str]) -> np.ndarray:
    """The lines of text, white on a dark band, in the top-left corner."""
    picture = Image.fromarray(image)
    draw = ImageDraw.Draw(picture, "RGBA")
    size = max(9, min(16, image.shape[0] // 24))  # [px]
    font = ImageFont.load_default(size=size)
    width = max(draw.textlength(line, font=font) for line in lines) + 12
    draw.rectangle((0, 0, width, 8 + (size + 3) * len(lines)), fill=(0, 0, 0, 140))
    for k, line in enumerate(lines):
        draw.text((6, 4 + (size + 3) * k), line, fill=(255, 255, 255, 255), font=font)
    return np.asarray(picture.convert("RGB"))


def _render_clip(motion: _Motion, renderer: mujoco.Renderer, model: mujoco.MjModel, camera: mujoco.MjvCamera,
                 frame_times: np.ndarray, title: str) -> Iterator[np.ndarray]:
    """The frames of one motion at the given times [s], rendered as they are asked for."""
    data = mujoco.MjData(model)
    for t in frame_times:
        data.qpos[:] = motion.qpos(float(t))
        mujoco.mj_kinematics(model, data)
        renderer.update_scene(data, camera=camera)
        motion.decorate(renderer.scene, data, float(t))
        effort = motion.effort_so_far[_sample_index(motion.times, float(t))]
        yield _overlay(renderer.render().copy(), [title, f"t = {t:5.2f} s   effort so far {effort:8.1f} N^2 m^2 s"])


def _frame_times(times: np.ndarray, settings: AnimationSettings) -> np.ndarray:
    end = times[-1] if settings.duration_s is None else min(times[-1], times[0] + float(settings.duration_s))
    n = max(int(round(settings.fps * settings.min_duration_s)), int(round(settings.fps * (end - times[0]))), 2)
    return np.linspace(times[0], end, n)


def _make_renderers(models: dict[str, mujoco.MjModel], settings: AnimationSettings) -> dict[str, mujoco.Renderer]:
    if not os.environ.get("MUJOCO_GL") and not os.environ.get("DISPLAY"):
        # without either, MuJoCo falls back to GLFW, whose failed start can abort later renderers
        raise CodesignError(f"codesign animate: no OpenGL context (neither MUJOCO_GL nor DISPLAY is set); {GL_HINT}")
    renderers: dict[str, mujoco.Renderer] = {}
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # GLFW warns before MuJoCo raises when there is no display
            for label, model in models.items():
                model.vis.global_.offwidth = max(model.vis.global_.offwidth, settings.width)
                model.vis.global_.offheight = max(model.vis.global_.offheight, settings.height)
                renderers[label] = mujoco.Renderer(model, height=settings.height, width=settings.width, max_geom=4000)
    except (mujoco.FatalError, RuntimeError, ImportError, OSError, AttributeError) as error:
        for renderer in renderers.values():
            renderer.close()
        raise CodesignError(f"codesign animate: no OpenGL context ({type(error).__name__}: {error}); {GL_HINT}") from None
    return renderers


def _arm_clips(loaded: LoadedResult, tasks: list[str], settings: AnimationSettings,
               side_by_side: bool) -> tuple[dict[str, mujoco.Renderer], Iterator[np.ndarray]]:
    """The renderers and the frames of every task of an arm, initial then optimised (or side by side)."""
    points = np.vstack([np.asarray(loaded.array(f"{t}/reference")) for t in tasks]
                       + [d.placements_array()[:, :3, 3] for d in loaded.designs.values()])
    bead = 0.006 * (float(np.ptp(points, axis=0).max()) or 1.0) + 0.003
    models = {label: _arm_model(loaded, label, points) for label in loaded.designs}
    camera = _arm_camera(models["initial"], points)
    renderers = _make_renderers(models, settings)

    def frames() -> Iterator[np.ndarray]:
        for task in tasks:
            views = {}
            for label, model in models.items():
                motion = _arm_motion(loaded, task, label, model, bead)
                views[label] = _render_clip(motion, renderers[label], model, camera,
                                            _frame_times(motion.times, settings),
                                            f"{loaded.problem.name}: {task}, {label} design")
            yield from _arrange(views, side_by_side)

    return renderers, frames()


def _legged_clips(loaded: LoadedResult, settings: AnimationSettings,
                  side_by_side: bool) -> tuple[dict[str, mujoco.Renderer], Iterator[np.ndarray]]:
    """The renderers and the frames of the gait of a legged robot, initial then optimised (or side by side)."""
    plans = {label: legged_plan_from_result(loaded, label) for label in loaded.designs}
    feet = np.vstack([leg.foot_positions for plan in plans.values() for leg in plan.legs])
    trunk = np.vstack([plan.trunk_position for plan in plans.values()])
    everything = np.vstack([feet, trunk])
    centre = 0.5 * (everything.min(axis=0) + everything.max(axis=0))
    largest = max(float(np.linalg.norm(plan.forces, axis=2).max()) for plan in plans.values()) or 1.0
    models = {label: _legged_model(loaded, label, centre) for label in loaded.designs}
    points = np.vstack([feet, trunk + np.array([0.0, 0.0, 0.1])])
    camera = _fitting_camera(models["initial"], points, azimuth=140.0, elevation=-18.0, margin=1.2)
    renderers = _make_renderers(models, settings)
    motions = {label: _gait_motion(loaded, plans[label], model, FORCE_ARROW_LENGTH / largest) for label, model in models.items()}
    views = {label: _render_clip(motions[label], renderers[label], model, camera,
                                 _frame_times(motions[label].times, settings),
                                 f"{loaded.problem.name}: {label} design, ground forces as arrows")
             for label, model in models.items()}
    return renderers, _arrange(views, side_by_side)


def _arrange(views: dict[str, Iterator[np.ndarray]], side_by_side: bool) -> Iterator[np.ndarray]:
    if side_by_side:
        return (np.hstack([a, b]) for a, b in zip(views["initial"], views["optimised"]))
    return itertools.chain(views["initial"], views["optimised"])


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
        result_dir: A ``codesign solve`` folder (arm or legged).
        out: Video file, ``.mp4`` or ``.gif`` (default ``DIR/animation.mp4``).
        task: Only this task (default every task, one after the other; a
            legged result has one, :data:`GAIT_TASK`).
        side_by_side: Initial (left) and optimised (right) in one frame.
        settings: Frame rate, size, the least duration per design and the
            part of the motion played.

    Returns:
        The file written.

    Raises:
        CodesignError: an unknown task, an unsupported file type, or no
            OpenGL context (the message says how to get one).
    """
    loaded = load_result(result_dir)
    out = Path(out) if out is not None else Path(result_dir) / "animation.mp4"
    if out.suffix.lower() not in (".mp4", ".gif"):
        raise CodesignError(f"codesign animate: '{out}': the video must end in .mp4 or .gif")
    legged = loaded.problem.gait is not None
    tasks = [GAIT_TASK] if legged else [t.name for t in loaded.problem.tasks]
    if task is not None:
        if task not in tasks:
            raise CodesignError(f"codesign animate: no task '{task}' in {result_dir} (tasks: {', '.join(tasks)})")
        tasks = [task]
    if settings.duration_s is not None and not settings.duration_s > 0.0:
        raise CodesignError(f"codesign animate: the duration must be positive, got {settings.duration_s} s")
    renderers, frames = (_legged_clips(loaded, settings, side_by_side) if legged
                         else _arm_clips(loaded, tasks, settings, side_by_side))
    out.parent.mkdir(parents=True, exist_ok=True)
    video = ({"duration": 1000.0 / settings.fps, "loop": 0} if out.suffix.lower() == ".gif"
             else {"fps": settings.fps, "macro_block_size": 8})
    try:
        with imageio.get_writer(out, **video) as writer:
            for frame in frames:  # streamed: a long gait never sits in memory
                writer.append_data(frame)
    finally:
        for renderer in renderers.values():
            renderer.close()
    return out
