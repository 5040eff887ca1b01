"""The in-betweening goal: the next keyframe's pose against the character, and its time offset (pure batched torch).

``keyframe_goal(state, keyframe, offset)`` is the pose part of the tracking goal frame
(:func:`~hetskills_runtime.sim.observations.goal_frame`: everything in the current root's heading
frame, all 24 bodies) followed by the time left until the keyframe. A keyframe is a pose, so the
goal frame's velocity blocks are left out. ``KEYFRAME_GOAL_DIM`` = 433 values, each block over the
24 bodies in skeleton order::

    [  0: 72)  target positions relative to the character's root     24 x 3
    [ 72:144)  position errors (target - current)                    24 x 3
    [144:288)  target rotations (6D)                                 24 x 6
    [288:432)  rotation errors theta^ theta^-1 (6D)                  24 x 6
    [432]      time offset to the keyframe, s / OFFSET_SCALE (1 s)

The pose blocks are the first four blocks of a goal frame, so they are its first 432 columns.
"""

from __future__ import annotations

import torch
from torch import Tensor

from hetskills_runtime.character.skeleton import NUM_BODIES
from hetskills_runtime.sim.observations import goal_frame

BLOCKS = (("rel_target", 3), ("pos_err", 3), ("target_rot", 6), ("rot_err", 6))
POSE_DIM = NUM_BODIES * sum(width for _, width in BLOCKS)  # 432
KEYFRAME_GOAL_DIM = POSE_DIM + 1  # 433
OFFSET_SCALE = 1.0  # s: the offset is given in seconds over this
_FIELDS = ("body_pos", "body_rot", "body_vel", "body_angvel")


def keyframe_goal(state, keyframe, offset: Tensor) -> Tensor:
    """(N, 433): the pose of ``keyframe`` (MotionState-like, world frame) against ``state`` (the same
    fields) and ``offset`` (N,), the seconds until the character should match it."""
    frame = goal_frame(*(getattr(state, f) for f in _FIELDS), *(getattr(keyframe, f) for f in _FIELDS))
    return torch.cat([frame[:, :POSE_DIM], (offset.to(frame) / OFFSET_SCALE).reshape(-1, 1)], dim=-1)


def keyframe_error(body_pos: Tensor, key_body_pos: Tensor) -> Tensor:
    """(N,) mean body position error (m) against the keyframe: the in-betweening success measure."""
    return (body_pos - key_body_pos).norm(dim=-1).mean(-1)
