"""The human-scene interaction goal: the in-betweening keyframe goal plus the seat's pose (pure batched torch).

``scene_goal(state, keyframe, offset, seat)`` is :func:`~skill_library.inbetweening.goal.keyframe_goal`
(433 values: the next target pose against the character and the seconds left to it) followed by the
seat's pose relative to the character (``SEAT_DIM`` = 6), ``SCENE_GOAL_DIM`` = 439 values::

    [  0:433)  the keyframe goal (keyframe_goal's layout)
    [433:436)  seat-top centre - root position, in the root's heading frame (x ahead, y left, z up), m
    [436:438)  the seat's forward direction in the heading frame: (cos, sin) of (seat yaw - heading)
    [438]      the seat-top height above the floor, m

A seat is ``(x, y, surface height, yaw)`` in the world (:func:`surface`): a chair's seat-top centre
and the direction a sitter faces; for a couch (a platform, the lie-down clips) its top surface's
centre and its yaw, the same way. The floor is at z = 0.
"""

from __future__ import annotations

import math

import torch
from torch import Tensor

from hetskills_runtime.character import rotations as R
from hetskills_runtime.sim.clip_scene import KINDS
from skill_library.inbetweening.goal import KEYFRAME_GOAL_DIM, keyframe_goal

SEAT_DIM = 6
SCENE_GOAL_DIM = KEYFRAME_GOAL_DIM + SEAT_DIM  # 439


def _scene_object(obj):
    """A chair or platform scene object from itself or its dict."""
    return next(k for k in KINDS if k.kind == obj.get("kind")).parse(obj) if isinstance(obj, dict) else obj


def surface(obj) -> tuple[float, float, float, float]:
    """(x, y, surface height, yaw) of a chair (its seat) or a platform (its top), a scene object or a dict."""
    obj = _scene_object(obj)
    x, y, z = obj.position
    return float(x), float(y), float(z + (obj.seat_height if obj.kind == "chair" else obj.size[2])), float(obj.yaw)


def seat_anchor(obj) -> tuple[float, float]:
    """(x, y) where a pose is pinned to a seat: a chair's backrest edge of the seat (a sitter's pelvis rests at a
    fixed distance ahead of the back, whatever the seat's depth), a platform's top centre. A scene object or a dict."""
    obj = _scene_object(obj)
    x, y, _ = obj.position
    if obj.kind != "chair":
        return float(x), float(y)
    half = obj.seat_size[0] / 2
    return float(x - half * math.cos(obj.yaw)), float(y - half * math.sin(obj.yaw))


def seat_of(scene: list[dict]) -> tuple[float, float, float, float] | None:
    """The seat of a clip's furniture (``ClipEntry.scene``): its first chair, else its first couch (None: neither)."""
    for kind in ("chair", "platform"):
        obj = next((o for o in scene if o.get("kind") == kind), None)
        if obj is not None:
            return surface(obj)
    return None


def seat_goal(root_pos: Tensor, root_rot: Tensor, seat: Tensor) -> Tensor:
    """(N, 6): ``seat`` (N, 4: x, y, surface height, yaw; world) against the character's root (N, 3) / (N, 4, wxyz)."""
    seat = seat.to(root_pos)
    heading = R.heading_angle(root_rot)
    c, s = torch.cos(heading), torch.sin(heading)
    dx, dy = seat[:, 0] - root_pos[:, 0], seat[:, 1] - root_pos[:, 1]
    turn = seat[:, 3] - heading
    return torch.stack([c * dx + s * dy, -s * dx + c * dy, seat[:, 2] - root_pos[:, 2], torch.cos(turn), torch.sin(turn), seat[:, 2]], -1)


def scene_goal(state, keyframe, offset: Tensor, seat: Tensor) -> Tensor:
    """(N, 439): the keyframe goal of ``keyframe`` against ``state`` (MotionState-like: ``body_pos``, ``body_rot``,
    ``body_vel``, ``body_angvel``) with ``offset`` (N,) seconds left, then the seat's pose (:func:`seat_goal`)."""
    key = keyframe_goal(state, keyframe, offset)
    return torch.cat([key, seat_goal(state.body_pos[:, 0], state.body_rot[:, 0], seat).to(key)], -1)
