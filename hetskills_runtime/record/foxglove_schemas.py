"""JSON Schemas of the recording's channels (``schema_encoding="jsonschema"``): Foxglove's
``SceneUpdate`` and ``Log`` under Foxglove's schema names, and the ``hetskills.*`` ones.
Each schema's ``title`` is its MCAP schema name; :data:`.mcap_recorder.CHANNELS` maps topics to them."""

from __future__ import annotations

from typing import Any

from ..character.skeleton import NUM_DOFS

QPOS_SIZE = 7 + NUM_DOFS  # 76


def _obj(title: str | None, **props: Any) -> dict:
    out: dict[str, Any] = {"type": "object", "properties": props}
    if title:
        out["title"] = title
    return out


_NUM = {"type": "number"}
_INT = {"type": "integer"}
_STR = {"type": "string"}
_BOOL = {"type": "boolean"}
_TIME = {"type": "object", "title": "time", "properties": {
    "sec": {"type": "integer", "minimum": 0}, "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999}}}
_DURATION = {"type": "object", "title": "duration", "properties": {
    "sec": {"type": "integer"}, "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999}}}
_VEC3 = _obj("foxglove.Vector3", x=_NUM, y=_NUM, z=_NUM)
_POINT3 = _obj("foxglove.Point3", x=_NUM, y=_NUM, z=_NUM)
_QUAT = _obj("foxglove.Quaternion", x=_NUM, y=_NUM, z=_NUM, w=_NUM)
_POSE = _obj("foxglove.Pose", position=_VEC3, orientation=_QUAT)
_COLOR = _obj("foxglove.Color", r=_NUM, g=_NUM, b=_NUM, a=_NUM)
_KV = _obj("foxglove.KeyValuePair", key=_STR, value=_STR)


def _array(items: dict) -> dict:
    return {"type": "array", "items": items}


_ENTITY = _obj(
    "foxglove.SceneEntity",
    timestamp=_TIME, frame_id=_STR, id=_STR, lifetime=_DURATION, frame_locked=_BOOL, metadata=_array(_KV),
    arrows=_array(_obj("foxglove.ArrowPrimitive", pose=_POSE, shaft_length=_NUM, shaft_diameter=_NUM,
                       head_length=_NUM, head_diameter=_NUM, color=_COLOR)),
    cubes=_array(_obj("foxglove.CubePrimitive", pose=_POSE, size=_VEC3, color=_COLOR)),
    spheres=_array(_obj("foxglove.SpherePrimitive", pose=_POSE, size=_VEC3, color=_COLOR)),
    cylinders=_array(_obj("foxglove.CylinderPrimitive", pose=_POSE, size=_VEC3, bottom_scale=_NUM, top_scale=_NUM,
                          color=_COLOR)),
    lines=_array(_obj("foxglove.LinePrimitive",
                      type={"title": "foxglove.LineType", "oneOf": [
                          {"title": "LINE_STRIP", "const": 0}, {"title": "LINE_LOOP", "const": 1},
                          {"title": "LINE_LIST", "const": 2}]},
                      pose=_POSE, thickness=_NUM, scale_invariant=_BOOL, points=_array(_POINT3), color=_COLOR,
                      colors=_array(_COLOR), indices=_array({"type": "integer", "minimum": 0}))),
    texts=_array(_obj("foxglove.TextPrimitive", pose=_POSE, billboard=_BOOL, font_size=_NUM, scale_invariant=_BOOL,
                      color=_COLOR, text=_STR)),
)
SCENE_UPDATE_SCHEMA = _obj(
    "foxglove.SceneUpdate",
    deletions=_array(_obj("foxglove.SceneEntityDeletion", timestamp=_TIME,
                          type={"title": "foxglove.SceneEntityDeletionType", "oneOf": [
                              {"title": "MATCHING_ID", "const": 0}, {"title": "ALL", "const": 1}]},
                          id=_STR)),
    entities=_array(_ENTITY),
)
LOG_SCHEMA = _obj(
    "foxglove.Log", timestamp=_TIME,
    level={"title": "foxglove.LogLevel", "oneOf": [
        {"title": t, "const": i} for i, t in enumerate(("UNKNOWN", "DEBUG", "INFO", "WARNING", "ERROR", "FATAL"))]},
    message=_STR, name=_STR, file=_STR, line={"type": "integer", "minimum": 0},
)
QPOS_SCHEMA = _obj(
    "hetskills.HumanoidQpos", env=_INT, time=_NUM,
    qpos={"type": "array", "items": _NUM, "minItems": QPOS_SIZE, "maxItems": QPOS_SIZE,
          "description": "root position (3), root quaternion wxyz (4), 69 hinge angles in BODY_NAMES order"},
    object_qpos={"type": "object", "additionalProperties": {"type": "array", "items": _NUM, "minItems": 7, "maxItems": 7},
                 "description": "free objects: position (3) and wxyz quaternion (4)"},
)
UNIT_SCHEMA = _obj(
    "hetskills.UnitEvent", time=_NUM, index=_INT, name=_STR, skill=_STR,
    event={"type": "string", "enum": ["start", "end"]}, reason=_STR, success={"type": ["boolean", "null"]},
    env={"type": ["integer", "null"]},
)
LATENTS_SCHEMA = _obj("hetskills.LatentNorms", time=_NUM, env=_INT,
                      norms={"type": "object", "additionalProperties": _NUM, "description": "L2 norm of each part's latent"})
ROUTING_SCHEMA = _obj("hetskills.RoutingWeights", time=_NUM, env=_INT,
                      weights={"type": "object", "additionalProperties": _NUM})
