"""Program recordings as MCAP files that open in Foxglove.

:class:`McapRecorder` writes one ``.mcap`` file per run with the ``mcap`` package. Every
channel is JSON encoded (``message_encoding="json"``) with a JSON Schema
(``schema_encoding="jsonschema"``); the Foxglove channels use Foxglove's schema names, so
Foxglove's 3D and Log panels recognise them. Channels:

==================  =========================  ===============================================
topic               schema                     content
==================  =========================  ===============================================
``/scene``          ``foxglove.SceneUpdate``   one message per recorded frame: an entity
                                               ``humanoid/<env>`` per environment (its MuJoCo
                                               geoms: capsules as a cylinder and two spheres,
                                               feet and hands as cubes, the head as a sphere,
                                               and a text label), one ``object/<name>`` per
                                               scene object (see below); frame ``world``, Z up
``/humanoid/qpos``  ``hetskills.HumanoidQpos``  per frame and environment: ``env``, ``time``,
                                               ``qpos`` (76: root position, root wxyz
                                               quaternion, 69 hinges) and ``object_qpos``
                                               (name: position + wxyz quaternion of each free
                                               object) -- what :mod:`.replay` re-renders
``/units``          ``hetskills.UnitEvent``     ``index``, ``name``, ``skill``, ``event``
                                               ("start" or "end"), ``reason``, ``success``,
                                               ``time``, ``env``
``/log``            ``foxglove.Log``           the same unit events as log lines (and
                                               :meth:`McapRecorder.log`)
``/latents``        ``hetskills.LatentNorms``  ``time``, ``env``, ``norms`` {part: L2 norm}
                                               (registered on first use)
``/routing``        ``hetskills.RoutingWeights``  ``time``, ``env``, ``weights`` {name: w}
                                               (registered on first use)
==================  =========================  ===============================================

Timestamps (log and publish time) are the simulated time in nanoseconds, so Foxglove's
timeline starts at 0 (shown as 1970-01-01). Scene objects: a static object (platform,
chair, path marker) is the entity ``object/<name>``; a free one (box, strike target) is
``object/<name>`` with one environment and ``object/<name>/<env>`` with several, posed from
``object_pos``/``object_rot`` (in :attr:`Scene.free_objects` order) or, when those are not
given, from its initial pose. Every entity carries ``metadata`` with its ``env`` (and
``object``/``kind``). Every frame re-sends every entity, so seeking anywhere shows the full
scene.

Finalization: the file is written to ``<path>.partial`` and renamed to ``path`` by
:meth:`McapRecorder.close` (idempotent), which ``with`` calls on any exit, exceptions and
``KeyboardInterrupt`` included, and which also runs at interpreter exit (or garbage
collection) for a recorder that was never closed. While a recorder is open in the main
thread, SIGINT and SIGTERM are routed through a handler that defers them while a record is
being written (so an interrupt never cuts a record in half) and then does what the previous
handler would have done; SIGTERM with the default handler becomes ``SystemExit(143)`` so that
``with`` blocks and exit handlers run. The closing status ("complete", "interrupted",
"error", "closed at exit") is stored as the ``hetskills.status`` metadata record.

The scene primitives (humanoid geoms, scene objects) are built in :mod:`.foxglove_scene` and the
channels' JSON Schemas live in :mod:`.foxglove_schemas`; their names are re-exported here.
"""

from __future__ import annotations

import json
import math
import os
import signal
import threading
import weakref
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from mcap.writer import CompressionType, Writer

from ..character.skeleton import BODY_NAMES, NUM_BODIES
from .foxglove_scene import (  # noqa: F401  (re-exported)
    _IDENTITY, ObjectShape, Primitives, _color, _pose, _quat_mul, _quat_rotate, _vec, _yaw_quat, humanoid_primitives,
    object_shape,
)
from .foxglove_schemas import (  # noqa: F401  (re-exported)
    LATENTS_SCHEMA, LOG_SCHEMA, QPOS_SCHEMA, QPOS_SIZE, ROUTING_SCHEMA, SCENE_UPDATE_SCHEMA, UNIT_SCHEMA,
)

if TYPE_CHECKING:  # pragma: no cover
    from ..sim.backend import SimReadout
    from ..sim.scene import Scene

FRAME_ID = "world"
RECORDING_FORMAT = "hetskills.recording/1"

TOPIC_SCENE = "/scene"
TOPIC_QPOS = "/humanoid/qpos"
TOPIC_UNITS = "/units"
TOPIC_LOG = "/log"
TOPIC_LATENTS = "/latents"
TOPIC_ROUTING = "/routing"

LOG_DEBUG, LOG_INFO, LOG_WARNING, LOG_ERROR, LOG_FATAL = 1, 2, 3, 4, 5
_LOG_LEVELS = {"debug": LOG_DEBUG, "info": LOG_INFO, "warning": LOG_WARNING, "error": LOG_ERROR, "fatal": LOG_FATAL}

# Humanoid colours per environment (cycled).
ENV_COLORS: tuple[tuple[float, float, float, float], ...] = (
    (0.8, 0.55, 0.4, 1.0), (0.45, 0.65, 0.9, 1.0), (0.55, 0.8, 0.45, 1.0),
    (0.9, 0.75, 0.35, 1.0), (0.75, 0.5, 0.85, 1.0), (0.4, 0.8, 0.8, 1.0),
)


# -- channels ---------------------------------------------------------------------------------
CHANNELS: dict[str, dict] = {
    TOPIC_SCENE: SCENE_UPDATE_SCHEMA,
    TOPIC_QPOS: QPOS_SCHEMA,
    TOPIC_UNITS: UNIT_SCHEMA,
    TOPIC_LOG: LOG_SCHEMA,
    TOPIC_LATENTS: LATENTS_SCHEMA,
    TOPIC_ROUTING: ROUTING_SCHEMA,
}
"""Topic -> JSON schema (its ``title`` is the MCAP schema name)."""
_EAGER_TOPICS = (TOPIC_SCENE, TOPIC_QPOS, TOPIC_UNITS, TOPIC_LOG)


# -- small helpers ----------------------------------------------------------------------------
def _np(x: Any, dtype=np.float64) -> np.ndarray:
    if hasattr(x, "detach"):  # torch tensor, without importing torch here
        x = x.detach().cpu().numpy()
    return np.asarray(x, dtype=dtype)


def _scalar(x: Any) -> float:
    arr = _np(x)
    if arr.size != 1:
        raise ValueError(f"expected a scalar, got an array of shape {arr.shape}")
    return float(arr.reshape(()))


def to_ns(time_s: float) -> int:
    """Simulated seconds -> MCAP nanoseconds (>= 0)."""
    t = float(time_s)
    if not math.isfinite(t) or t < 0:
        raise ValueError(f"time must be finite and >= 0 seconds, got {time_s}")
    return int(round(t * 1e9))


def _dumps(message: Any) -> str:
    """The JSON text of every message: compact, no NaN or infinity."""
    return json.dumps(message, separators=(",", ":"), allow_nan=False)


def _stamp(ns: int) -> dict:
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


# -- signal-safe file state --------------------------------------------------------------------
class _FileState:
    """The open file and writer, kept apart from the recorder so that ``weakref.finalize``
    (run at interpreter exit or on garbage collection) can close it."""

    def __init__(self, path: Path, handle_signals: bool) -> None:
        self.path = path
        self.partial = path.with_name(path.name + ".partial")
        self.lock = threading.RLock()
        self.busy = 0
        self.pending: list[int] = []
        self.closed = False
        self.status: str | None = None
        self.prev_handlers: dict[int, Any] = {}
        self.stream = open(self.partial, "wb")  # noqa: SIM115 - closed in close()
        self.writer = Writer(self.stream, compression=CompressionType.ZSTD)
        if handle_signals:
            self._install_handlers()

    # signals ---------------------------------------------------------------------------
    def _install_handlers(self) -> None:
        if threading.current_thread() is not threading.main_thread():
            return
        for sig in (signal.SIGINT, signal.SIGTERM):
            prev = signal.getsignal(sig)
            if prev is None or prev == signal.SIG_IGN:
                continue  # a handler installed outside Python, or an ignored signal: leave it alone
            self.prev_handlers[sig] = prev
            signal.signal(sig, self._on_signal)

    def _restore_handlers(self) -> None:
        if threading.current_thread() is not threading.main_thread():
            return
        for sig, prev in list(self.prev_handlers.items()):
            try:
                if signal.getsignal(sig) == self._on_signal:
                    signal.signal(sig, prev)
            except (ValueError, OSError):  # pragma: no cover - interpreter shutting down
                pass

    def _on_signal(self, signum: int, frame) -> None:
        if self.busy:  # also while close() finishes the file
            self.pending.append(signum)  # delivered when the record in progress is complete
            return
        self.pending.clear()
        self._forward(signum, frame)

    def _forward(self, signum: int, frame) -> None:
        prev = self.prev_handlers.get(signum, signal.SIG_DFL)
        if callable(prev):
            prev(signum, frame)  # e.g. signal.default_int_handler: raises KeyboardInterrupt
        elif prev == signal.SIG_DFL:
            if signum == signal.SIGINT:
                raise KeyboardInterrupt
            raise SystemExit(128 + signum)

    @contextmanager
    def critical(self) -> Iterator[None]:
        """Writes inside are not cut by SIGINT/SIGTERM (they are delivered afterwards)."""
        with self.lock:
            self.busy += 1
            try:
                yield
            finally:
                self.busy -= 1
                if not self.busy and self.pending:
                    signum = self.pending[0]
                    self.pending.clear()
                    self._forward(signum, None)

    # closing ---------------------------------------------------------------------------
    def close(self, status: str = "complete", detail: str = "", summary: Mapping[str, str] | None = None) -> bool:
        """Finish the MCAP file and rename it into place; False if it was already closed."""
        with self.critical():
            if self.closed:
                return False
            self.closed = True
            self.status = status
            try:
                try:
                    info = {"status": status, "detail": detail, **(summary or {})}
                    self.writer.add_metadata("hetskills.status", {k: str(v) for k, v in info.items()})
                    self.writer.finish()
                finally:
                    self.stream.close()
                os.replace(self.partial, self.path)
            finally:
                self._restore_handlers()
        return True

    def close_at_exit(self, summary: dict) -> None:
        try:
            self.close("closed at exit", "the recorder was not closed; finalized at interpreter exit or garbage collection",
                       summary)
        except Exception:  # pragma: no cover - nothing to report to at exit
            pass


# -- the recorder ------------------------------------------------------------------------------
class McapRecorder:
    """Writes a program run as an MCAP file (see the module docstring for the channels).

    ``scene`` (a :class:`~..sim.scene.Scene`) adds its objects to ``/scene`` and is stored
    in the ``hetskills.scene`` metadata record so :func:`~.replay.render_recording` can
    render them. ``num_envs`` is the number of environments (rows) the frames hold.
    Use as a context manager, or call :meth:`close`.
    """

    def __init__(self, path: str | Path, scene: "Scene | None" = None, num_envs: int = 1, *,
                 handle_signals: bool = True, labels: bool = True) -> None:
        if num_envs < 1:
            raise ValueError(f"num_envs must be >= 1, got {num_envs}")
        self.path = Path(path)
        self.scene = scene
        self.num_envs = int(num_envs)
        self.labels = labels
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._shapes = [object_shape(o) for o in scene.objects] if scene is not None else []
        self._free_index = {name: i for i, name in enumerate(scene.free_objects)} if scene is not None else {}
        self._humanoid = humanoid_primitives()
        self._channels: dict[str, int] = {}
        self._counts: dict[str, int] = {}
        self._last_ns = 0
        self._frames = 0
        self._current_unit: dict[int | None, str] = {}
        self._state = _FileState(self.path, handle_signals)
        self._info = {"frames": "0", "end_time_ns": "0"}  # shared with the exit finalizer
        self._finalizer = weakref.finalize(self, _FileState.close_at_exit, self._state, self._info)
        with self._state.critical():
            w = self._state.writer
            w.start(profile="", library=f"hetskills/{RECORDING_FORMAT}")
            meta = {"format": RECORDING_FORMAT, "num_envs": str(self.num_envs), "frame_id": FRAME_ID,
                    "body_names": json.dumps(list(BODY_NAMES)), "qpos_size": str(QPOS_SIZE)}
            w.add_metadata("hetskills.recording", meta)
            if scene is not None:
                w.add_metadata("hetskills.scene", {"json": scene.model_dump_json()})
            for topic in _EAGER_TOPICS:
                self._channel(topic)

    # -- context manager / closing ----------------------------------------------------------
    def __enter__(self) -> "McapRecorder":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.close()
        elif issubclass(exc_type, (KeyboardInterrupt, SystemExit)):
            self.close("interrupted", exc_type.__name__ + (f": {exc}" if str(exc) else ""))
        else:
            self.close("error", f"{exc_type.__name__}: {exc}")

    @property
    def closed(self) -> bool:
        return self._state.closed

    @property
    def partial_path(self) -> Path:
        return self._state.partial

    @property
    def message_counts(self) -> dict[str, int]:
        return dict(self._counts)

    def close(self, status: str = "complete", detail: str = "") -> Path:
        """Finish the file and rename ``<path>.partial`` to ``path`` (once; later calls do nothing)."""
        if self._state.close(status, detail, self._summary()):
            self._finalizer.detach()
        return self.path

    def _summary(self) -> dict[str, str]:
        return dict(self._info)

    # -- writing ----------------------------------------------------------------------------
    def _channel(self, topic: str) -> int:
        if topic not in self._channels:
            schema = CHANNELS[topic]
            w = self._state.writer
            sid = w.register_schema(name=schema["title"], encoding="jsonschema", data=json.dumps(schema).encode())
            self._channels[topic] = w.register_channel(topic=topic, message_encoding="json", schema_id=sid)
            self._counts.setdefault(topic, 0)
        return self._channels[topic]

    def _write(self, topic: str, ns: int, message: dict) -> None:
        self._write_json(topic, ns, _dumps(message))

    def _write_json(self, topic: str, ns: int, text: str) -> None:
        """:meth:`_write` of a message already encoded as :func:`_dumps` would encode it."""
        data = text.encode()
        with self._state.critical():
            if self._state.closed:
                raise ValueError(f"{self.path}: the recorder is closed")
            cid = self._channel(topic)
            self._state.writer.add_message(cid, log_time=ns, data=data, publish_time=ns, sequence=self._counts[topic])
            self._counts[topic] += 1

    def _time_ns(self, time_s: float | None) -> int:
        return self._last_ns if time_s is None else to_ns(_scalar(time_s))

    def _env_rows(self, rows: int, env_ids) -> tuple[list[int], list[int]]:
        """(env ids, row of each) for arrays with ``rows`` rows.

        Without ``env_ids`` the rows are environments 0..rows-1. With ``env_ids``: if the arrays
        hold all ``num_envs`` environments, the listed ones are picked; otherwise row i is
        environment ``env_ids[i]``.
        """
        if env_ids is None:
            if rows > self.num_envs:
                raise ValueError(f"got {rows} environments, the recorder was opened with num_envs={self.num_envs}")
            return list(range(rows)), list(range(rows))
        ids = [int(e) for e in _np(env_ids, np.int64).reshape(-1)]
        bad = [e for e in ids if not 0 <= e < self.num_envs]
        if bad:
            raise ValueError(f"env_ids {bad} outside 0..{self.num_envs - 1}")
        if rows == self.num_envs:
            return ids, ids
        if rows == len(ids):
            return ids, list(range(rows))
        raise ValueError(f"arrays have {rows} rows: expected num_envs={self.num_envs} or len(env_ids)={len(ids)}")

    def frame(self, time_s: float, body_pos, body_rot, qpos=None, object_pos=None, object_rot=None, env_ids=None) -> None:
        """Record one frame: a ``/scene`` update and one ``/humanoid/qpos`` message per environment.

        ``body_pos`` (N, 24, 3) and ``body_rot`` (N, 24, 4, wxyz) are the body frames
        (``SimReadout.body_pos``/``body_rot``), ``qpos`` (N, 76) the humanoid's MuJoCo qpos
        (None: no ``/humanoid/qpos`` messages), ``object_pos``/``object_rot`` (N, K, 3/4) the
        free objects in ``scene.free_objects`` order. Torch tensors or numpy arrays; a single
        environment may drop the leading axis. ``env_ids``: see :meth:`_env_rows`.
        """
        ns = to_ns(_scalar(time_s))
        bp, br = _np(body_pos), _np(body_rot)
        if bp.ndim == 2:
            bp, br = bp[None], br[None]
        if bp.shape[1:] != (NUM_BODIES, 3) or br.shape != bp.shape[:2] + (4,):
            raise ValueError(f"body_pos must be (N, {NUM_BODIES}, 3) and body_rot (N, {NUM_BODIES}, 4), got {bp.shape} and {br.shape}")
        envs, rows = self._env_rows(bp.shape[0], env_ids)
        q = None
        if qpos is not None:
            q = _np(qpos)
            if q.ndim == 1:
                q = q[None]
            if q.shape != (bp.shape[0], QPOS_SIZE):
                raise ValueError(f"qpos must be ({bp.shape[0]}, {QPOS_SIZE}), got {q.shape}")
        opos = orot = None
        nfree = len(self._free_index)
        if object_pos is not None and nfree:
            opos, orot = _np(object_pos), _np(object_rot)
            if opos.ndim == 2:
                opos, orot = opos[None], orot[None]
            if opos.shape != (bp.shape[0], nfree, 3) or orot.shape != (bp.shape[0], nfree, 4):
                raise ValueError(f"object_pos/object_rot must be ({bp.shape[0]}, {nfree}, 3/4) for the scene's free objects "
                                 f"{list(self._free_index)}, got {opos.shape} and {orot.shape}")
        for arr, what in ((bp, "body_pos"), (br, "body_rot"), (q, "qpos"), (opos, "object_pos"), (orot, "object_rot")):
            if arr is not None and not np.isfinite(arr).all():
                raise ValueError(f"{what} contains NaN or infinite values")

        stamp = _stamp(ns)
        # The /scene message as _dumps({"deletions": [], "entities": [...]}) writes it, the humanoids' entities pre-encoded.
        entities = [self._humanoid_entity_json(env, stamp, bp[row], br[row]) for env, row in zip(envs, rows)]
        entities += [_dumps(entity) for entity in self._object_entities(stamp, envs, rows, opos, orot)]
        with self._state.critical():  # a signal waits for the whole frame: /scene and /humanoid/qpos agree
            self._write_json(TOPIC_SCENE, ns, '{"deletions":[],"entities":[' + ",".join(entities) + "]}")
            if q is not None:
                t = ns / 1e9
                for env, row in zip(envs, rows):
                    msg: dict[str, Any] = {"env": env, "time": t, "qpos": q[row].tolist()}
                    if nfree:
                        msg["object_qpos"] = self._object_qpos(row, opos, orot)
                    self._write(TOPIC_QPOS, ns, msg)
            self._last_ns = max(self._last_ns, ns)
            self._frames += 1
            self._info.update(frames=str(self._frames), end_time_ns=str(self._last_ns))

    def readout(self, time_s: float, readout: "SimReadout", env_ids=None) -> None:
        """:meth:`frame` from a :class:`~..sim.backend.SimReadout` (qpos from the pelvis pose and hinges)."""
        bp, br, hinges = _np(readout.body_pos), _np(readout.body_rot), _np(readout.hinge_pos)
        qpos = np.concatenate([bp[:, 0], br[:, 0], hinges], axis=1)
        self.frame(time_s, bp, br, qpos, readout.object_pos, readout.object_rot, env_ids=env_ids)

    def _humanoid_entity_json(self, env: int, stamp: dict, body_pos: np.ndarray, body_rot: np.ndarray) -> str:
        """The JSON text of the humanoid's ``SceneEntity`` (the dict's members in this order: the fields before the
        primitives, the primitives (:meth:`Primitives.to_foxglove_json`), the fields after)."""
        prims = self._humanoid
        rot = body_rot / np.maximum(np.linalg.norm(body_rot, axis=-1, keepdims=True), 1e-12)
        pos, quat = prims.posed(body_pos, rot)
        color = ENV_COLORS[env % len(ENV_COLORS)]
        before = {"timestamp": stamp, "frame_id": FRAME_ID, "id": f"humanoid/{env}", "lifetime": {"sec": 0, "nsec": 0},
                  "frame_locked": False, "metadata": [{"key": "env", "value": str(env)}]}
        after: dict[str, list] = {"lines": [], "arrows": [], "texts": []}
        if self.labels:
            unit = self._current_unit.get(env) or self._current_unit.get(None)
            text = f"env {env}" + (f": {unit}" if unit else "")
            head = body_pos[BODY_NAMES.index("Head")] + np.array([0.0, 0.0, 0.35])
            after["texts"].append({"pose": _pose(head, _IDENTITY), "billboard": True, "font_size": 0.1,
                                   "scale_invariant": False, "color": _color((1, 1, 1, 1)), "text": text})
        members = prims.to_foxglove_json(pos, quat, rgba=None if env == 0 else color)
        return _dumps(before)[:-1] + "," + members + "," + _dumps(after)[1:]  # "{" + members + "}" of each dict

    def _object_entities(self, stamp: dict, envs: list[int], rows: list[int], opos, orot) -> list[dict]:
        out = []
        for shape in self._shapes:
            if shape.free:
                k = self._free_index[shape.name]
                targets = [(env, row) for env, row in zip(envs, rows)]
            else:
                targets = [(None, None)]
            for env, row in targets:
                if shape.free and opos is not None:
                    p, q = opos[row, k], orot[row, k]
                    q = q / max(np.linalg.norm(q), 1e-12)
                else:
                    p, q = shape.static_pos, shape.static_quat
                ident = f"object/{shape.name}" + (f"/{env}" if shape.free and self.num_envs > 1 else "")
                wpos, wquat = shape.prims.posed(p[None], q[None])
                meta = [{"key": "object", "value": shape.name}, {"key": "kind", "value": shape.kind}]
                if env is not None:
                    meta.append({"key": "env", "value": str(env)})
                entity = {"timestamp": stamp, "frame_id": FRAME_ID, "id": ident, "lifetime": {"sec": 0, "nsec": 0},
                          "frame_locked": False, "metadata": meta, **shape.prims.to_foxglove(wpos, wquat),
                          "lines": [], "arrows": [], "texts": []}
                if shape.line_points is not None:
                    entity["lines"].append({
                        "type": 0, "pose": _pose(p, q), "thickness": shape.line_thickness, "scale_invariant": False,
                        "points": [_vec(v) for v in shape.line_points], "color": _color(shape.line_rgba),
                        "colors": [], "indices": []})
                out.append(entity)
        return out

    def _object_qpos(self, row: int, opos, orot) -> dict[str, list[float]]:
        out = {}
        for shape in self._shapes:
            if not shape.free:
                continue
            if opos is not None:
                k = self._free_index[shape.name]
                out[shape.name] = opos[row, k].tolist() + orot[row, k].tolist()
            else:
                out[shape.name] = shape.static_pos.tolist() + shape.static_quat.tolist()
        return out

    def unit_event(self, index: int, name: str, skill: str, event: str, reason: str = "", success: bool | None = None,
                   time_s: float | None = None, env: int | None = None) -> None:
        """A program unit started or ended: a ``/units`` message and a ``/log`` line.

        ``time_s`` defaults to the time of the latest frame; ``env`` None means all environments.
        """
        if event not in ("start", "end"):
            raise ValueError(f"event must be 'start' or 'end', got {event!r}")
        ns = self._time_ns(time_s)
        ok = None if success is None else bool(success)
        msg = {"time": ns / 1e9, "index": int(index), "name": str(name), "skill": str(skill), "event": event,
               "reason": str(reason), "success": ok, "env": None if env is None else int(env)}
        self._write(TOPIC_UNITS, ns, msg)
        if event == "start":
            self._current_unit[env] = f"{name} ({skill})"
            text, level = f"unit {index} '{name}' ({skill}) start", LOG_INFO
        else:
            self._current_unit.pop(env, None)
            outcome = "" if ok is None else (" success" if ok else " failure")
            text = f"unit {index} '{name}' ({skill}) end{':' + outcome if outcome else ''}" + (f" ({reason})" if reason else "")
            level = LOG_WARNING if ok is False else LOG_INFO
        if env is not None:
            text = f"[env {env}] {text}"
        self._log(ns, text, level)

    def log(self, message: str, level: str = "info", time_s: float | None = None) -> None:
        """A free-form line on ``/log`` (level debug, info, warning, error or fatal)."""
        if level not in _LOG_LEVELS:
            raise ValueError(f"level must be one of {', '.join(_LOG_LEVELS)}, got {level!r}")
        self._log(self._time_ns(time_s), str(message), _LOG_LEVELS[level])

    def _log(self, ns: int, text: str, level: int) -> None:
        self._write(TOPIC_LOG, ns, {"timestamp": _stamp(ns), "level": level, "message": text, "name": "hetskills.program",
                                    "file": "", "line": 0})

    @staticmethod
    def _numbers(values: Mapping[str, Any], norm: bool) -> dict[str, float]:
        """{key: float}; with ``norm`` a value with several elements becomes its L2 norm."""
        out = {}
        for key, value in values.items():
            arr = _np(value)
            if arr.size == 1:
                number = float(arr.reshape(()))
            elif norm:
                number = float(np.linalg.norm(arr))
            else:
                raise ValueError(f"{key!r}: expected a number, got an array of shape {arr.shape}")
            if not math.isfinite(number):
                raise ValueError(f"{key!r}: not a finite number ({number})")
            out[str(key)] = number
        return out

    def latents(self, time_s: float | None, norms: Mapping[str, Any], env: int = 0) -> None:
        """Per-part latent L2 norms on ``/latents``; a vector value is reduced to its norm."""
        ns = self._time_ns(time_s)
        self._write(TOPIC_LATENTS, ns, {"time": ns / 1e9, "env": int(env), "norms": self._numbers(norms, norm=True)})

    def routing(self, time_s: float | None, weights: Mapping[str, Any], env: int = 0) -> None:
        """Routing (mixing) weights on ``/routing``."""
        ns = self._time_ns(time_s)
        self._write(TOPIC_ROUTING, ns, {"time": ns / 1e9, "env": int(env), "weights": self._numbers(weights, norm=False)})
