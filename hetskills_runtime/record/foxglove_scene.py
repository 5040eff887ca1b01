"""Foxglove ``SceneEntity`` primitives of the humanoid's MuJoCo geoms and of the scene objects.

:func:`humanoid_primitives` turns the humanoid model's geoms, and :func:`object_shape` a
:mod:`~..sim.scene` object, into :class:`Primitives` (cubes, spheres, cylinders in body frames)
that :meth:`Primitives.posed` places in the world and :meth:`Primitives.to_foxglove` writes as
the fields of a ``foxglove.SceneEntity``.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from ..character.skeleton import BODY_NAMES


# -- quaternions and Foxglove message fields -------------------------------------------------
def _quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    aw, ax, ay, az = a[..., 0], a[..., 1], a[..., 2], a[..., 3]
    bw, bx, by, bz = b[..., 0], b[..., 1], b[..., 2], b[..., 3]
    return np.stack([
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    ], axis=-1)


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``np.cross`` of (..., 3) arrays written out: the same products and differences in the same order (so the
    same numbers), without np.cross's per-call axis handling, which dominates for the few dozen rows here."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


def _quat_rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    w, u = q[..., :1], q[..., 1:]
    t = 2.0 * _cross(u, v)
    return v + w * t + _cross(u, t)


def _yaw_quat(yaw: float) -> np.ndarray:
    return np.array([math.cos(yaw / 2.0), 0.0, 0.0, math.sin(yaw / 2.0)])


_R = 5  # decimals kept in /scene poses (10 um); /humanoid/qpos keeps full precision


def _vec(v: Sequence[float]) -> dict:
    return {"x": round(float(v[0]), _R), "y": round(float(v[1]), _R), "z": round(float(v[2]), _R)}


def _pose(pos: Sequence[float], quat_wxyz: Sequence[float]) -> dict:
    w, x, y, z = (round(float(c), 6) for c in quat_wxyz)
    return {"position": _vec(pos), "orientation": {"x": x, "y": y, "z": z, "w": w}}


def _color(rgba: Sequence[float]) -> dict:
    r, g, b, a = (round(float(c), 4) for c in rgba)
    return {"r": r, "g": g, "b": b, "a": a}


# -- primitives in a body's frame -------------------------------------------------------------
@dataclass(frozen=True)
class Primitives:
    """Foxglove primitives of one rigid body (or a set of bodies), in their own frames.

    Row ``i`` is a primitive of kind ``kind[i]`` ("cube", "sphere" or "cylinder") on body
    ``body[i]`` at ``pos[i]`` (3) / ``quat[i]`` (4, wxyz) in that body's frame with full
    extents ``size[i]`` (3) and colour ``rgba[i]`` (4).
    """

    kind: tuple[str, ...]
    body: np.ndarray  # (P,) int
    pos: np.ndarray  # (P, 3)
    quat: np.ndarray  # (P, 4)
    size: np.ndarray  # (P, 3)
    rgba: np.ndarray  # (P, 4)

    @staticmethod
    def build(rows: list[tuple[str, int, Sequence[float], Sequence[float], Sequence[float], Sequence[float]]]) -> "Primitives":
        if not rows:
            z = np.zeros((0, 3))
            return Primitives((), np.zeros(0, dtype=np.int64), z, np.zeros((0, 4)), z, np.zeros((0, 4)))
        kind, body, pos, quat, size, rgba = zip(*rows)
        return Primitives(tuple(kind), np.asarray(body, dtype=np.int64), np.asarray(pos, dtype=np.float64),
                          np.asarray(quat, dtype=np.float64), np.asarray(size, dtype=np.float64),
                          np.asarray(rgba, dtype=np.float64))

    def posed(self, body_pos: np.ndarray, body_rot: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World (P, 3) positions and (P, 4) quaternions for bodies at ``body_pos`` (B, 3) / ``body_rot`` (B, 4)."""
        bp, bq = body_pos[self.body], body_rot[self.body]
        return bp + _quat_rotate(bq, self.pos), _quat_mul(bq, self.quat)

    def to_foxglove(self, pos: np.ndarray, quat: np.ndarray, rgba: Sequence[float] | None = None) -> dict[str, list]:
        """{"cubes": [...], "spheres": [...], "cylinders": [...]} at world poses ``pos``/``quat``;
        ``rgba`` overrides the colours."""
        out: dict[str, list] = {"cubes": [], "spheres": [], "cylinders": []}
        override = None if rgba is None else _color(rgba)
        pos_l = np.round(pos, _R).tolist()
        quat_l = np.round(quat, 6).tolist()
        size_l = np.round(self.size, _R).tolist()
        colors = self._colors()
        for i, kind in enumerate(self.kind):
            (px, py, pz), (qw, qx, qy, qz), (sx, sy, sz) = pos_l[i], quat_l[i], size_l[i]
            prim = {"pose": {"position": {"x": px, "y": py, "z": pz}, "orientation": {"x": qx, "y": qy, "z": qz, "w": qw}},
                    "size": {"x": sx, "y": sy, "z": sz}, "color": override or colors[i]}
            if kind == "cylinder":
                prim["bottom_scale"] = 1.0
                prim["top_scale"] = 1.0
            out[kind + "s"].append(prim)
        return out

    def to_foxglove_json(self, pos: np.ndarray, quat: np.ndarray, rgba: Sequence[float] | None = None) -> str:
        """The JSON members ``"cubes":[...],"spheres":[...],"cylinders":[...]`` of :meth:`to_foxglove`, byte for byte what
        ``json.dumps(..., separators=(",", ":"))`` writes for them, about twice as fast: sizes and colours are encoded
        once per ``rgba``, and each frame only fills the rounded poses into a format string (``%r`` of a float is
        the text json writes for it)."""
        fmt, order = self._json_format(rgba)
        poses = np.concatenate([np.round(pos, _R), np.round(quat, 6)[:, [1, 2, 3, 0]]], axis=1)  # x y z, qx qy qz qw
        if not np.isfinite(poses).all():  # what json.dumps(..., allow_nan=False) refuses
            raise ValueError("Out of range float values are not JSON compliant")
        return fmt % tuple(poses[order].ravel().tolist())

    def _json_format(self, rgba: Sequence[float] | None) -> tuple[str, list[int]]:
        """(format string of :meth:`to_foxglove_json`, primitive index of each pose in it), cached per ``rgba``."""
        cache = self.__dict__.setdefault("_json_cache", {})  # a frozen dataclass: the cache lives in its __dict__
        key = None if rgba is None else tuple(float(c) for c in rgba)
        if key not in cache:
            override = None if rgba is None else _color(rgba)
            colors, size_l = self._colors(), np.round(self.size, _R).tolist()
            pose = '{"pose":{"position":{"x":%r,"y":%r,"z":%r},"orientation":{"x":%r,"y":%r,"z":%r,"w":%r}},'
            members, order = [], []
            for kind in ("cube", "sphere", "cylinder"):  # to_foxglove's member order
                items = []
                for i in (i for i, k in enumerate(self.kind) if k == kind):
                    sx, sy, sz = size_l[i]
                    rest = {"size": {"x": sx, "y": sy, "z": sz}, "color": override or colors[i]}
                    if kind == "cylinder":
                        rest.update(bottom_scale=1.0, top_scale=1.0)
                    constant = json.dumps(rest, separators=(",", ":"))[1:].replace("%", "%%")  # '"size":...}', closing the primitive
                    items.append(pose + constant)
                    order.append(i)
                members.append(f'"{kind}s":[' + ",".join(items) + "]")
            cache[key] = (",".join(members), order)
        return cache[key]

    def _colors(self) -> list[dict]:
        cached = self.__dict__.get("_color_cache")
        if cached is None:
            cached = [_color(c) for c in self.rgba]
            object.__setattr__(self, "_color_cache", cached)
        return cached


_IDENTITY = (1.0, 0.0, 0.0, 0.0)


@lru_cache(maxsize=1)
def humanoid_primitives() -> Primitives:
    """The humanoid's MuJoCo geoms as Foxglove primitives in their body frames (body = index in
    ``BODY_NAMES``): a capsule becomes a cylinder and a sphere at each end, a box a cube."""
    import mujoco

    from ..character.mjcf import build_model

    model = build_model()
    rows: list = []
    for g in range(model.ngeom):
        body_id = int(model.geom_bodyid[g])
        if body_id == 0:
            continue  # the floor
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, body_id)
        b = BODY_NAMES.index(name)
        gtype, size = int(model.geom_type[g]), model.geom_size[g]
        pos, quat, rgba = model.geom_pos[g].copy(), model.geom_quat[g].copy(), model.geom_rgba[g].copy()
        if gtype == mujoco.mjtGeom.mjGEOM_CAPSULE:
            r, h = float(size[0]), float(size[1])
            rows.append(("cylinder", b, pos, quat, (2 * r, 2 * r, 2 * h), rgba))
            axis = _quat_rotate(quat, np.array([0.0, 0.0, h]))
            rows.append(("sphere", b, pos + axis, quat, (2 * r,) * 3, rgba))
            rows.append(("sphere", b, pos - axis, quat, (2 * r,) * 3, rgba))
        elif gtype == mujoco.mjtGeom.mjGEOM_CYLINDER:
            r, h = float(size[0]), float(size[1])
            rows.append(("cylinder", b, pos, quat, (2 * r, 2 * r, 2 * h), rgba))
        elif gtype == mujoco.mjtGeom.mjGEOM_BOX:
            rows.append(("cube", b, pos, quat, 2 * size, rgba))
        elif gtype == mujoco.mjtGeom.mjGEOM_SPHERE:
            rows.append(("sphere", b, pos, quat, (2 * float(size[0]),) * 3, rgba))
        else:  # pragma: no cover - the generated humanoid has no other geom types
            raise ValueError(f"humanoid geom {g} on {name}: unsupported geom type {gtype}")
    return Primitives.build(rows)


@dataclass(frozen=True)
class ObjectShape:
    """A scene object's primitives (body 0 = the object's frame) and optional line strip."""

    name: str
    kind: str
    free: bool
    prims: Primitives
    line_points: np.ndarray | None  # (M, 3) in the object frame
    line_rgba: tuple[float, float, float, float] | None
    line_thickness: float
    static_pos: np.ndarray  # (3,) object frame in the world when static / initially
    static_quat: np.ndarray  # (4,)


def object_shape(obj) -> ObjectShape:
    """Foxglove primitives of one :mod:`~..sim.scene` object, in its body frame (the MJCF body's)."""
    from ..sim.scene import Box, Chair, PathMarker, Platform, StrikeTarget

    rgba = tuple(obj.rgba)
    rows: list = []
    line = None
    thickness = 0.0
    pos, quat = np.zeros(3), np.array(_IDENTITY)
    if isinstance(obj, Box):
        rows.append(("cube", 0, (0, 0, 0), _IDENTITY, obj.size, rgba))
        pos, quat = np.asarray(obj.position, dtype=np.float64), np.asarray(obj.quat)
    elif isinstance(obj, StrikeTarget):
        rows.append(("cylinder", 0, (0, 0, obj.height / 2), _IDENTITY, (2 * obj.radius, 2 * obj.radius, obj.height), rgba))
        pos, quat = np.asarray(obj.position, dtype=np.float64), np.asarray(obj.quat)
    elif isinstance(obj, Platform):
        sx, sy, sz = obj.size
        rows.append(("cube", 0, (0, 0, sz / 2), _IDENTITY, (sx, sy, sz), rgba))
        pos, quat = np.asarray(obj.position, dtype=np.float64), _yaw_quat(obj.yaw)
    elif isinstance(obj, Chair):
        from ..sim.scene import CHAIR_BACK_THICKNESS, CHAIR_LEG_WIDTH, CHAIR_SEAT_THICKNESS

        d, w = obj.seat_size
        h, t, bt, lw = obj.seat_height, CHAIR_SEAT_THICKNESS, CHAIR_BACK_THICKNESS, CHAIR_LEG_WIDTH
        rows.append(("cube", 0, (0, 0, h - t / 2), _IDENTITY, (d, w, t), rgba))
        if obj.back_height > 0:
            rows.append(("cube", 0, (-d / 2 + bt / 2, 0, h + obj.back_height / 2), _IDENTITY, (bt, w, obj.back_height), rgba))
        leg_h = h - t
        for sx, sy in ((1, 1), (1, -1), (-1, 1), (-1, -1)):
            rows.append(("cube", 0, (sx * (d / 2 - lw / 2), sy * (w / 2 - lw / 2), leg_h / 2), _IDENTITY, (lw, lw, leg_h), rgba))
        pos, quat = np.asarray(obj.position, dtype=np.float64), _yaw_quat(obj.yaw)
    elif isinstance(obj, PathMarker):
        for x, y in obj.points:
            rows.append(("cylinder", 0, (x, y, obj.height), _IDENTITY, (2 * obj.radius, 2 * obj.radius, 0.004), rgba))
        if obj.segments and len(obj.points) > 1:
            line = np.array([[x, y, obj.height] for x, y in obj.points], dtype=np.float64)
            thickness = obj.radius / 2
    else:
        raise TypeError(f"unsupported scene object {type(obj).__name__}")
    return ObjectShape(obj.name, obj.kind, bool(obj.free), Primitives.build(rows), line, rgba if line is not None else None,
                       thickness, pos, quat)
