"""Kinematic offscreen rendering of the humanoid and MP4 writing.

:class:`ClipRenderer` poses one MuJoCo model from ``qpos`` vectors and renders it with
MuJoCo's offscreen renderer, optionally with a translucent "ghost" humanoid (a second
pose of the same model) and extra stick-figure skeletons (:class:`SkeletonOverlay`).
:func:`render_clip` turns a :class:`~..motion.clip.MotionClip` into an H.264 MP4.

OpenGL backend: MuJoCo picks its GL backend from ``MUJOCO_GL`` when ``mujoco`` is first
imported, so the variable must be set before the first ``import mujoco`` in the process.
This module sets ``MUJOCO_GL=egl`` (headless; Mesa EGL also works without a GPU) unless
it is already set. If ``mujoco`` was imported earlier with the variable unset, the
renderer is switched to EGL here as long as no other OpenGL platform was loaded.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

import imageio.v2 as imageio
import numpy as np
import torch

from ..character.kinematics import local_rot_to_hinges
from ..character.mjcf import build_model
from ..motion.clip import MotionClip

os.environ.setdefault("MUJOCO_GL", "egl")  # before the first import of mujoco (see above)
import mujoco  # noqa: E402

Progress = Callable[[int, int], None]


def _use_egl_if_imported_too_early() -> None:
    """Switch MuJoCo's classic renderer to EGL when ``mujoco`` was imported before
    ``MUJOCO_GL=egl`` was set (it then chose GLFW, which needs a display)."""
    from mujoco.rendering.classic import gl_context

    chosen = getattr(gl_context, "_MUJOCO_GL", None)
    if os.environ.get("MUJOCO_GL", "").lower() == "egl" and chosen not in (None, "egl"):
        from mujoco.egl import GLContext  # raises ImportError if PyOpenGL is on another platform

        gl_context.GLContext = GLContext


_use_egl_if_imported_too_early()


@dataclass(frozen=True)
class RenderOptions:
    """Image size, video frame rate and camera of a render.

    ``fps=None`` keeps the clip's own rate. The camera looks at the pelvis (x, y) at
    ``lookat_height`` from ``camera_distance`` metres; azimuth 0 looks along +X (from
    behind a humanoid facing +X), 90 along +Y (its left side on the right of the image),
    so the default 135 shows it from the front right. With ``track`` the look-at point
    follows the pelvis, smoothed with time constant ``track_time_constant`` seconds;
    without it the camera stays where the first frame put it. ``shadow_size`` (shadow map
    pixels) and ``multisamples`` (anti-aliasing) trade quality for speed: on a CPU (Mesa
    llvmpipe) 4096 and 4, MuJoCo's defaults, make a 640x480 frame about 3x slower.
    """

    width: int = 640
    height: int = 480
    fps: float | None = 30.0
    camera_distance: float = 3.5
    camera_elevation: float = -15.0
    camera_azimuth: float = 135.0
    lookat_height: float = 0.9
    track: bool = True
    track_time_constant: float = 0.3
    ghost_rgba: tuple[float, float, float, float] = (0.35, 0.75, 1.0, 0.35)
    shadow_size: int = 1024
    multisamples: int = 0
    quality: float = 7.0  # imageio-ffmpeg quality, 0 (worst) to 10 (best)

    def __post_init__(self) -> None:
        if self.width <= 0 or self.height <= 0 or self.width % 2 or self.height % 2:
            raise ValueError(f"width and height must be positive and even (H.264), got {self.width}x{self.height}")
        if self.fps is not None and not self.fps > 0:
            raise ValueError(f"fps must be positive or None, got {self.fps}")


@dataclass(frozen=True)
class SkeletonOverlay:
    """A stick figure drawn over the scene: spheres at ``positions`` (J, 3, world metres)
    and capsules from each joint to its parent (``parents[j] < 0`` marks a root)."""

    positions: np.ndarray
    parents: np.ndarray
    rgba: tuple[float, float, float, float] = (0.9, 0.1, 0.1, 1.0)
    radius: float = 0.03

    def __post_init__(self) -> None:
        pos = np.asarray(self.positions, dtype=np.float64)
        par = np.asarray(self.parents, dtype=np.int64)
        if pos.ndim != 2 or pos.shape[1] != 3 or par.shape != (pos.shape[0],):
            raise ValueError(f"overlay needs positions (J, 3) and parents (J,), got {pos.shape} and {par.shape}")
        if (par >= pos.shape[0]).any():
            raise ValueError("overlay parents index past the last joint")
        object.__setattr__(self, "positions", pos)
        object.__setattr__(self, "parents", par)

    def shifted(self, offset: Sequence[float]) -> "SkeletonOverlay":
        """The same overlay moved by ``offset`` (3,) metres."""
        return SkeletonOverlay(self.positions + np.asarray(offset, dtype=np.float64), self.parents, self.rgba, self.radius)


def clip_qpos(clip: MotionClip) -> np.ndarray:
    """(T, 76) MuJoCo qpos of a clip: root position, root quaternion (wxyz), 69 hinges."""
    rot = clip.local_rot.astype(np.float64)
    rot = rot / np.linalg.norm(rot, axis=-1, keepdims=True)
    hinges = local_rot_to_hinges(torch.from_numpy(rot)).numpy()
    return np.concatenate([clip.root_pos.astype(np.float64), rot[:, 0], hinges], axis=1)


def _next_geom(scene: mujoco.MjvScene) -> mujoco.MjvGeom:
    if scene.ngeom >= scene.maxgeom:
        raise RuntimeError(f"render scene is full ({scene.maxgeom} geoms)")
    scene.ngeom += 1
    return scene.geoms[scene.ngeom - 1]


def add_overlay(scene: mujoco.MjvScene, overlay: SkeletonOverlay) -> None:
    """Append an overlay's joint spheres and bone capsules to ``scene`` as user geoms."""
    rgba = np.asarray(overlay.rgba, dtype=np.float32)
    eye, zero = np.eye(3).ravel(), np.zeros(3)
    sphere_size = np.array([overlay.radius, 0.0, 0.0])
    for j, pos in enumerate(overlay.positions):
        mujoco.mjv_initGeom(_next_geom(scene), mujoco.mjtGeom.mjGEOM_SPHERE, sphere_size, pos, eye, rgba)
        parent = overlay.parents[j]
        if parent >= 0 and np.linalg.norm(pos - overlay.positions[parent]) > 1e-6:
            geom = _next_geom(scene)
            mujoco.mjv_initGeom(geom, mujoco.mjtGeom.mjGEOM_CAPSULE, zero, zero, eye, rgba)
            mujoco.mjv_connector(geom, mujoco.mjtGeom.mjGEOM_CAPSULE, 0.6 * overlay.radius, overlay.positions[parent], pos)


class ClipRenderer:
    """One model, its MjData (and a second one for the ghost) and an offscreen renderer.

    Reuse one instance for many frames; call :meth:`reset_camera` between clips (so the
    tracking camera snaps to the new pelvis) and :meth:`close` (or use ``with``) at the end.
    ``model`` defaults to the project humanoid; any model whose qpos starts with the
    humanoid's free joint and has a body named ``Pelvis`` works, e.g. one with extra world
    geometry.
    The model's visual settings (offscreen buffer size, shadow map, samples) are set from
    the options; nothing that affects physics is changed.
    """

    def __init__(self, options: RenderOptions | None = None, model: mujoco.MjModel | None = None) -> None:
        self.options = options or RenderOptions()
        self.model = model if model is not None else build_model()
        glob = self.model.vis.global_
        glob.offwidth, glob.offheight = max(glob.offwidth, self.options.width), max(glob.offheight, self.options.height)
        self.model.vis.quality.shadowsize = self.options.shadow_size
        self.model.vis.quality.offsamples = self.options.multisamples
        self.data = mujoco.MjData(self.model)
        self._ghost_data = mujoco.MjData(self.model)
        self._renderer = mujoco.Renderer(self.model, height=self.options.height, width=self.options.width)
        self.scene_option = mujoco.MjvOption()
        self.scene_option.sitegroup[:] = 0  # joint sites would show as dots on the body
        self._pelvis = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, "Pelvis")
        if self._pelvis < 0:
            raise ValueError("the model has no body named 'Pelvis' for the camera to follow")
        self.camera = mujoco.MjvCamera()
        self.camera.type = mujoco.mjtCamera.mjCAMERA_FREE
        self.look_shift = np.zeros(3)  # added to the tracked look-at point (e.g. to frame a side-by-side view)
        self._lookat: np.ndarray | None = None

    def close(self) -> None:
        self._renderer.close()

    def __enter__(self) -> "ClipRenderer":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def reset_camera(self) -> None:
        """Make the next frame place the camera on its pelvis without smoothing."""
        self._lookat = None

    def _pose(self, data: mujoco.MjData, qpos: np.ndarray) -> None:
        qpos = np.asarray(qpos, dtype=np.float64)
        if qpos.shape != (self.model.nq,):
            raise ValueError(f"qpos must have shape ({self.model.nq},), got {qpos.shape}")
        data.qpos[:] = qpos
        mujoco.mj_kinematics(self.model, data)
        mujoco.mj_comPos(self.model, data)
        mujoco.mj_camlight(self.model, data)  # world light directions are computed here

    def _aim(self, dt: float) -> None:
        target = np.array([*self.data.xpos[self._pelvis, :2], self.options.lookat_height])
        if self._lookat is None:
            self._lookat = target
        elif self.options.track:
            alpha = 1.0 - math.exp(-dt / max(self.options.track_time_constant, 1e-6))
            self._lookat = self._lookat + alpha * (target - self._lookat)
        cam, opt = self.camera, self.options
        cam.lookat[:] = self._lookat + self.look_shift
        cam.distance, cam.azimuth, cam.elevation = opt.camera_distance, opt.camera_azimuth, opt.camera_elevation

    def _add_ghost(self, ghost_qpos: np.ndarray) -> None:
        """Append the humanoid posed at ``ghost_qpos`` with the translucent ghost colour."""
        self._pose(self._ghost_data, ghost_qpos)
        scene = self._renderer.scene
        first = scene.ngeom
        cat = mujoco.mjtCatBit.mjCAT_DYNAMIC.value
        mujoco.mjv_addGeoms(self.model, self._ghost_data, self.scene_option, mujoco.MjvPerturb(), cat, scene)
        rgba = np.asarray(self.options.ghost_rgba, dtype=np.float32)
        for i in range(first, scene.ngeom):
            scene.geoms[i].rgba[:] = rgba
            scene.geoms[i].transparent = int(rgba[3] < 1.0)

    def frame(
        self,
        qpos: np.ndarray,
        ghost_qpos: np.ndarray | None = None,
        overlays: Sequence[SkeletonOverlay] = (),
        dt: float | None = None,
    ) -> np.ndarray:
        """Render the humanoid at ``qpos`` (nq,) as an (H, W, 3) uint8 image.

        ``ghost_qpos`` adds a translucent second humanoid, ``overlays`` stick figures;
        ``dt`` is the time since the previous frame for the camera smoothing (default
        ``1 / options.fps``, or 1/30 s when that is None).
        """
        self._pose(self.data, qpos)
        self._aim(dt if dt is not None else 1.0 / (self.options.fps or 30.0))
        self._renderer.update_scene(self.data, self.camera, self.scene_option)
        if ghost_qpos is not None:
            self._add_ghost(ghost_qpos)
        for overlay in overlays:
            add_overlay(self._renderer.scene, overlay)
        return self._renderer.render()


def frame_indices(num_frames: int, clip_fps: float, fps: float | None) -> np.ndarray:
    """Source frame of each output frame when resampling ``clip_fps`` to ``fps`` by nearest frame."""
    if fps is None or abs(fps - clip_fps) < 1e-6:
        return np.arange(num_frames)
    duration = (num_frames - 1) / clip_fps
    count = int(math.floor(duration * fps + 1e-6)) + 1
    return np.clip(np.rint(np.arange(count) * clip_fps / fps).astype(int), 0, num_frames - 1)


def write_mp4(frames: Iterable[np.ndarray], path: str | Path, fps: float, quality: float = 7.0) -> Path:
    """Write (H, W, 3) uint8 frames as an H.264 MP4 at ``path``.

    The video is written to a temporary file in the same folder and renamed when complete,
    so an error (in encoding or in the frame iterator) never leaves a partial ``path``.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.partial-{os.getpid()}.mp4")
    count = 0
    try:
        writer = imageio.get_writer(
            tmp, format="FFMPEG", mode="I", fps=float(fps), codec="libx264", quality=quality,
            pixelformat="yuv420p", macro_block_size=2, ffmpeg_log_level="error",
        )
        try:
            for image in frames:
                writer.append_data(np.ascontiguousarray(image, dtype=np.uint8))
                count += 1
        finally:
            writer.close()
        if count == 0:
            raise ValueError(f"{path}: no frames to write")
        tmp.replace(path)
    finally:
        tmp.unlink(missing_ok=True)
    return path


def render_clip(
    clip: MotionClip,
    out_path: str | Path,
    options: RenderOptions | None = None,
    overlays_per_frame: Sequence[Sequence[SkeletonOverlay]] | None = None,
    side_by_side_offset: Sequence[float] | None = None,
    progress: Progress | None = None,
    renderer: ClipRenderer | None = None,
) -> Path:
    """Render ``clip`` to an MP4 at ``out_path`` and return the path.

    Output frames are taken at ``options.fps`` (nearest clip frame) or at the clip's rate
    when that is None. ``overlays_per_frame`` holds one sequence of overlays per *clip*
    frame, drawn where they are. ``side_by_side_offset`` (3,) says where the caller put
    them relative to the humanoid: the camera then looks halfway between the two.
    ``progress(i, n)`` is called after each of the ``n`` output frames. ``renderer`` may be
    an open :class:`ClipRenderer` to reuse (its options then apply; it is not closed).
    """
    if overlays_per_frame is not None and len(overlays_per_frame) != clip.num_frames:
        raise ValueError(f"overlays_per_frame has {len(overlays_per_frame)} entries, clip has {clip.num_frames} frames")
    own = renderer is None
    rend = renderer if renderer is not None else ClipRenderer(options)
    fps = rend.options.fps or clip.fps
    indices = frame_indices(clip.num_frames, clip.fps, rend.options.fps)
    qpos = clip_qpos(clip)
    shift = np.zeros(3) if side_by_side_offset is None else 0.5 * np.asarray(side_by_side_offset, dtype=np.float64)

    def frames() -> Iterable[np.ndarray]:
        rend.reset_camera()
        rend.look_shift = shift
        for i, src in enumerate(indices):
            overlays = overlays_per_frame[src] if overlays_per_frame is not None else ()
            yield rend.frame(qpos[src], overlays=overlays, dt=1.0 / fps)
            if progress is not None:
                progress(i + 1, len(indices))

    try:
        return write_mp4(frames(), out_path, fps, rend.options.quality)
    finally:
        rend.look_shift = np.zeros(3)
        if own:
            rend.close()
