"""Reading program recordings (:mod:`.mcap_recorder`) and re-rendering them to MP4.

:func:`read_recording` summarises an ``.mcap`` file with the ``mcap`` reader: its channels
(schema names, encodings, message counts), the unit events, the latent norms and routing
weights, the log lines and the ``/humanoid/qpos`` frames of every environment.
:func:`render_recording` re-renders one environment's qpos frames with
:class:`~.video.ClipRenderer` (with the recorded scene's objects, when there is one) and
:func:`~.video.write_mp4`; :func:`render_grid` renders several side by side (one labelled tile per
environment, failed ones tinted red), frame by frame; :func:`render_tracks` does the same for tracks
in memory (an evaluation's episodes, say), mocap bodies and path markers included.

A file that was cut off before its summary was written (the process was killed with
SIGKILL, say; the recorder then leaves ``<path>.partial``) is read up to the last complete
record, with ``Recording.status`` "truncated".
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from mcap.reader import SeekingReader
from mcap.records import Channel, Message, Metadata, Schema
from mcap.stream_reader import StreamReader

from .mcap_recorder import QPOS_SIZE, TOPIC_LATENTS, TOPIC_LOG, TOPIC_QPOS, TOPIC_ROUTING, TOPIC_SCENE, TOPIC_UNITS

if TYPE_CHECKING:  # pragma: no cover
    from ..sim.scene import Scene


@dataclass(frozen=True)
class ChannelInfo:
    topic: str
    schema_name: str
    schema_encoding: str
    message_encoding: str
    message_count: int


@dataclass
class QposTrack:
    """One environment's ``/humanoid/qpos`` frames."""

    env: int
    time: np.ndarray  # (T,) seconds
    qpos: np.ndarray  # (T, 76)
    object_qpos: dict[str, np.ndarray] = field(default_factory=dict)  # name -> (T, 7)
    mocap_pose: dict[str, np.ndarray] = field(default_factory=dict)  # mocap body name -> (T, 7) position, wxyz quaternion

    @property
    def num_frames(self) -> int:
        return int(self.time.shape[0])

    @property
    def fps(self) -> float:
        """Frame rate from the median time step (30 when there are fewer than 2 distinct times)."""
        steps = np.diff(self.time)
        steps = steps[steps > 1e-9]
        return float(1.0 / np.median(steps)) if steps.size else 30.0


@dataclass
class Recording:
    path: Path
    channels: dict[str, ChannelInfo]
    unit_events: list[dict]
    qpos: dict[int, QposTrack]
    latents: list[dict]
    routing: list[dict]
    logs: list[dict]
    metadata: dict[str, dict[str, str]]
    status: str  # "complete", "interrupted", "error", "closed at exit", "truncated" (no summary) or "unknown"
    start_time: float | None  # seconds
    end_time: float | None
    scene_updates: list[dict] | None = None  # decoded /scene messages, with read_recording(..., scene_updates=True)

    @property
    def message_counts(self) -> dict[str, int]:
        return {t: c.message_count for t, c in self.channels.items()}

    @property
    def envs(self) -> list[int]:
        return sorted(self.qpos)

    @property
    def num_envs(self) -> int:
        return int(self.metadata.get("hetskills.recording", {}).get("num_envs", len(self.qpos)))

    def scene(self) -> "Scene | None":
        """The recorded :class:`~..sim.scene.Scene`, if the recorder was given one."""
        data = self.metadata.get("hetskills.scene", {}).get("json")
        if not data:
            return None
        from ..sim.scene import Scene

        return Scene.model_validate_json(data)


_DECODED = (TOPIC_QPOS, TOPIC_UNITS, TOPIC_LATENTS, TOPIC_ROUTING, TOPIC_LOG)


def _scan_truncated(stream, metadata: dict[str, dict[str, str]]):
    """(schema, channel, message) of a file without a summary (cut off), in file order up to the
    last complete record; fills ``metadata`` on the way."""
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    stream.seek(0)
    try:
        for record in StreamReader(stream, skip_magic=False).records:
            if isinstance(record, Schema):
                schemas[record.id] = record
            elif isinstance(record, Channel):
                channels[record.id] = record
            elif isinstance(record, Metadata):
                metadata[record.name] = dict(record.metadata)
            elif isinstance(record, Message) and record.channel_id in channels:
                channel = channels[record.channel_id]
                yield schemas.get(channel.schema_id), channel, record
    except Exception:  # noqa: BLE001 - a cut-off file ends in any of several errors (EOF, bad chunk, zstd)
        return


def read_recording(path: str | Path, scene_updates: bool = False) -> Recording:
    """Channels, message counts, unit events, latents, routing, logs and qpos frames of a recording.

    ``scene_updates`` also decodes every ``/scene`` message (large) into ``Recording.scene_updates``.
    """
    path = Path(path)
    if not path.is_file():
        partial = path.with_name(path.name + ".partial")
        hint = f" ({partial} exists: the recorder is still running or was killed)" if partial.is_file() else ""
        raise FileNotFoundError(f"{path}: no such recording{hint}")
    metadata: dict[str, dict[str, str]] = {}
    units: list[dict] = []
    latents: list[dict] = []
    routing: list[dict] = []
    logs: list[dict] = []
    updates: list[dict] | None = [] if scene_updates else None
    frames: dict[int, list[dict]] = {}
    counts: dict[str, int] = {}
    info: dict[str, tuple[str, str, str]] = {}
    times: list[int] = []
    with open(path, "rb") as stream:
        try:
            summary = SeekingReader(stream).get_summary()
        except Exception:  # noqa: BLE001 - no footer: a cut-off file
            summary = None
        truncated = summary is None
        if summary is not None:
            for md in SeekingReader(stream).iter_metadata():
                metadata[md.name] = dict(md.metadata)
        stream.seek(0)
        if truncated:
            source = _scan_truncated(stream, metadata)
        else:  # counts and times come from the summary; /scene is only read when asked for
            topics = None if scene_updates else list(_DECODED)
            source = SeekingReader(stream).iter_messages(topics=topics, log_time_order=True)
        for schema, channel, message in source:
            topic = channel.topic
            info.setdefault(topic, (schema.name if schema else "", schema.encoding if schema else "", channel.message_encoding))
            counts[topic] = counts.get(topic, 0) + 1
            times.append(message.log_time)
            if topic == TOPIC_SCENE:
                if updates is not None:
                    updates.append(json.loads(message.data))
                continue
            if topic not in _DECODED:
                continue
            data: dict[str, Any] = json.loads(message.data)
            if topic == TOPIC_QPOS:
                frames.setdefault(int(data["env"]), []).append(data)
            elif topic == TOPIC_UNITS:
                units.append(data)
            elif topic == TOPIC_LATENTS:
                latents.append(data)
            elif topic == TOPIC_ROUTING:
                routing.append(data)
            else:
                logs.append(data)
    if summary is not None:
        # Channels come from the summary, so channels without messages are listed too.
        stats = summary.statistics.channel_message_counts if summary.statistics else {}
        channels = {}
        for cid, ch in sorted(summary.channels.items()):
            schema = summary.schemas.get(ch.schema_id)
            channels[ch.topic] = ChannelInfo(ch.topic, schema.name if schema else "", schema.encoding if schema else "",
                                             ch.message_encoding, int(stats.get(cid, counts.get(ch.topic, 0))))
    else:
        channels = {t: ChannelInfo(t, *info[t], counts[t]) for t in info}
    if summary is not None and summary.statistics is not None and summary.statistics.message_count:
        start, end = summary.statistics.message_start_time / 1e9, summary.statistics.message_end_time / 1e9
    else:
        start, end = (min(times) / 1e9, max(times) / 1e9) if times else (None, None)
    status = "truncated" if truncated else metadata.get("hetskills.status", {}).get("status", "unknown")
    tracks = {env: _track(env, rows) for env, rows in sorted(frames.items())}
    return Recording(
        path=path, channels=channels, unit_events=units, qpos=tracks, latents=latents, routing=routing, logs=logs,
        metadata=metadata, status=status, start_time=start, end_time=end, scene_updates=updates,
    )


def _track(env: int, rows: list[dict]) -> QposTrack:
    rows = sorted(rows, key=lambda r: r["time"])
    qpos = np.array([r["qpos"] for r in rows], dtype=np.float64).reshape(len(rows), QPOS_SIZE)
    names = sorted({n for r in rows for n in r.get("object_qpos", {})})
    objects = {}
    for n in names:
        if all(n in r.get("object_qpos", {}) for r in rows):
            objects[n] = np.array([r["object_qpos"][n] for r in rows], dtype=np.float64).reshape(len(rows), 7)
    return QposTrack(env, np.array([r["time"] for r in rows], dtype=np.float64), qpos, objects)


def _render_model(scene: "Scene | Any | None"):
    """The humanoid (with the objects of ``scene``, anything with ``mjcf_worldbody()``) and the qpos addresses of
    its root and free objects."""
    import mujoco

    from ..character.mjcf import HumanoidSpec, humanoid_mjcf

    spec = HumanoidSpec(extra_worldbody=scene.mjcf_worldbody() if scene is not None else [])
    model = mujoco.MjModel.from_xml_string(humanoid_mjcf(spec=spec))
    root = int(model.joint("root").qposadr[0])
    objects = {}  # the free objects: a free joint "<name>_joint" besides the root's
    for j in range(model.njnt):
        name = model.joint(j).name
        if j != model.joint("root").id and model.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE and name.endswith("_joint"):
            objects[name[: -len("_joint")]] = int(model.jnt_qposadr[j])
    return model, root, objects


def render_recording(
    path: str | Path,
    out_mp4: str | Path,
    env: int = 0,
    width: int = 640,
    height: int = 480,
    fps: float | None = None,
    scene: bool = True,
    progress: Callable[[int, int], None] | None = None,
) -> Path:
    """Re-render environment ``env``'s ``/humanoid/qpos`` frames of a recording as an MP4.

    One video frame per recorded frame, at ``fps`` (default: the recording's frame rate from
    its median time step). With ``scene`` the recorded scene's objects are drawn too (the free
    ones where the recording put them). ``progress(i, n)`` is called after each frame.
    """
    from .video import ClipRenderer, RenderOptions, write_mp4

    rec = read_recording(path)
    if env not in rec.qpos:
        have = ", ".join(map(str, rec.envs)) or "none"
        raise KeyError(f"{rec.path}: no /humanoid/qpos frames for env {env} (envs with frames: {have})")
    track = rec.qpos[env]
    rate = float(fps) if fps is not None else track.fps
    if not rate > 0:
        raise ValueError(f"fps must be positive, got {rate}")
    model, root, objects = _render_model(rec.scene() if scene else None)
    options = RenderOptions(width=width, height=height, fps=rate)
    base = model.qpos0.copy()

    def frames(renderer: ClipRenderer):
        renderer.reset_camera()
        for i in range(track.num_frames):
            q = base.copy()
            q[root : root + QPOS_SIZE] = track.qpos[i]
            for name, adr in objects.items():
                if name in track.object_qpos:
                    q[adr : adr + 7] = track.object_qpos[name][i]
            yield renderer.frame(q, dt=1.0 / rate)
            if progress is not None:
                progress(i + 1, track.num_frames)

    with ClipRenderer(options, model=model) as renderer:
        return write_mp4(frames(renderer), out_mp4, rate, options.quality)


def grid_shape(count: int) -> tuple[int, int]:
    """(rows, columns) of a near-square grid of ``count`` tiles."""
    cols = max(1, int(np.ceil(np.sqrt(count))))
    return int(np.ceil(count / cols)), cols


def render_grid(
    path: str | Path,
    out_mp4: str | Path,
    envs: list[int] | None = None,
    failures: dict[int, tuple[float, str]] | None = None,
    tile_width: int | None = None,
    tile_height: int | None = None,
    fps: float | None = None,
    scene: bool = True,
    progress: Callable[[int, int], None] | None = None,
) -> Path:
    """Render several environments of a recording side by side: one tile per environment, a grid MP4.

    Each tile is what :func:`render_recording` shows of that environment (its own tracking camera),
    labelled with its episode index; ``failures`` {env: (time_s, reason)} tints a tile red and draws
    a red border from ``time_s`` on, with the reason under the label. Tiles default to 320x240,
    shrunk so the grid stays within 1280x960. Frames are rendered and encoded one at a time (one
    renderer, the tiles of a frame composed into one image), so memory does not grow with the run.
    """
    rec = read_recording(path)
    envs = rec.envs if envs is None else list(envs)
    missing = [e for e in envs if e not in rec.qpos]
    if not envs or missing:
        raise KeyError(f"{rec.path}: no /humanoid/qpos frames for env(s) {missing or envs} (envs with frames: {rec.envs})")
    return render_tracks([rec.qpos[e] for e in envs], out_mp4, rec.scene() if scene else None, failures,
                         tile_width=tile_width, tile_height=tile_height, fps=fps, progress=progress)


def render_tracks(
    tracks: list[QposTrack],
    out_mp4: str | Path,
    scene=None,
    failures: dict[int, tuple[float, str]] | None = None,
    notes: dict[int, tuple[float, str]] | None = None,
    overlays: dict[int, Any] | None = None,
    tile_width: int | None = None,
    tile_height: int | None = None,
    fps: float | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> Path:
    """:func:`render_grid`'s renderer on tracks in memory: one tile per track, labelled ``ep <track.env>``.

    ``scene`` (a :class:`~..sim.scene.Scene` or anything with ``mjcf_worldbody()``) adds its objects: the free ones
    where each track's ``object_qpos`` puts them, the mocap bodies where its ``mocap_pose`` does.
    ``failures`` as :func:`render_grid`'s; ``notes`` {env: (time_s, text)} adds ``text`` to the label from
    ``time_s`` on without the tint; ``overlays`` {env: :class:`~.video.SkeletonOverlay`} draws a static
    marker in that tile (a path, say). The grid has as many frames as the longest track; a shorter one
    holds its last frame.
    """
    from PIL import Image, ImageDraw

    from .video import ClipRenderer, RenderOptions, write_mp4

    if not tracks:
        raise ValueError("no tracks to render")
    failures, notes, overlays = failures or {}, notes or {}, overlays or {}
    envs = [t.env for t in tracks]
    rows, cols = grid_shape(len(envs))
    tw = tile_width or max(96, min(320, 1280 // cols) // 2 * 2)
    th = tile_height or max(72, min(240, 960 // rows) // 2 * 2)
    times = max(tracks, key=lambda t: t.num_frames).time
    rate = float(fps) if fps is not None else tracks[0].fps
    if not rate > 0:
        raise ValueError(f"fps must be positive, got {rate}")
    model, root, objects = _render_model(scene)
    mocap = {int(model.body(i).mocapid[0]): model.body(i).name for i in range(model.nbody) if model.body(i).mocapid[0] >= 0}
    options = RenderOptions(width=tw, height=th, fps=rate)
    base = model.qpos0.copy()
    border = max(2, tw // 80)

    def frames(renderer: ClipRenderer):
        lookats: list[np.ndarray | None] = [None] * len(envs)  # each tile's own tracking camera
        canvas = np.zeros((rows * th, cols * tw, 3), np.uint8)
        for i in range(len(times)):
            for k, (env, track) in enumerate(zip(envs, tracks)):
                j = min(i, track.num_frames - 1)
                q = base.copy()
                q[root : root + QPOS_SIZE] = track.qpos[j]
                for name, adr in objects.items():
                    if name in track.object_qpos:
                        q[adr : adr + 7] = track.object_qpos[name][j]
                for m, name in mocap.items():
                    if name in track.mocap_pose:
                        renderer.data.mocap_pos[m], renderer.data.mocap_quat[m] = track.mocap_pose[name][j, :3], track.mocap_pose[name][j, 3:]
                renderer._lookat = lookats[k]
                tile = renderer.frame(q, overlays=[overlays[env]] if env in overlays else (), dt=1.0 / rate).astype(np.float32)
                lookats[k] = renderer._lookat
                failed = env in failures and times[i] >= failures[env][0] - 1e-9
                noted = env in notes and times[i] >= notes[env][0] - 1e-9
                if failed:
                    tile = 0.6 * tile + 0.4 * np.array([255.0, 40.0, 40.0])
                    tile[:border], tile[-border:], tile[:, :border], tile[:, -border:] = (255, 0, 0), (255, 0, 0), (255, 0, 0), (255, 0, 0)
                image = Image.fromarray(tile.clip(0, 255).astype(np.uint8))
                draw = ImageDraw.Draw(image)
                label = f"ep {env}" + (f": {failures[env][1]}" if failed else "") + (f": {notes[env][1]}" if noted else "")
                label = label[: max(4, (tw - 2 * border - 6) // 6)]
                draw.rectangle((border, border, border + 6 * len(label) + 6, border + 13), fill=(0, 0, 0))
                draw.text((border + 3, border + 1), label, fill=(255, 255, 255))
                r, c = divmod(k, cols)
                canvas[r * th : (r + 1) * th, c * tw : (c + 1) * tw] = np.asarray(image)
            yield canvas
            if progress is not None:
                progress(i + 1, len(times))

    with ClipRenderer(options, model=model) as renderer:
        return write_mp4(frames(renderer), out_mp4, rate, options.quality)
