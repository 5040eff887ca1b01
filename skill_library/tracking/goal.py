"""The tracking goal: the K future reference frames against the character's state (pure functions)."""

from __future__ import annotations

import torch
from torch import Tensor

from hetskills_runtime.character import rotations as R
from hetskills_runtime.motion.library import MotionState
from hetskills_runtime.sim.observations import tracking_features


def tracking_goal(state, references) -> dict[str, Tensor]:
    """``{"proprioception": (N, 289), "goal": (N, K * 576)}`` of ``state`` (body_pos/rot/vel/angvel)
    against the K reference states (a list, or one state of their K * N rows: see
    :func:`~hetskills_runtime.sim.observations.reference_frames`); one fused CPU kernel computes both where it applies."""
    proprio, goal = tracking_features(state, references)
    return {"proprioception": proprio, "goal": goal}


def yaw_quat(yaw: Tensor) -> Tensor:
    axis = torch.tensor([0.0, 0.0, 1.0]).expand(yaw.shape + (3,))
    return R.quat_from_axis_and_angle(axis, yaw)


def align_reference(ref: MotionState, yaw: Tensor, shift: Tensor) -> MotionState:
    """Turns a batch of reference states by ``yaw`` (N,) about Z and moves it by ``shift`` (N, 2)."""
    return turn_and_shift(ref, yaw_quat(yaw), shift)


def turn_and_shift(ref: MotionState, q: Tensor, shift: Tensor) -> MotionState:
    """:func:`align_reference` with the turn given as a quaternion ``q`` (N, 4) (``yaw_quat(yaw)``)."""
    n = q.shape[0]
    vectors = torch.cat([ref.body_pos, ref.body_vel, ref.body_angvel])  # (3N, 24, 3): one rotation turns all three
    pos, vel, ang = R.quat_rotate(q.repeat(3, 1)[:, None].expand(vectors.shape[:-1] + (4,)), vectors).split(n)
    pos[..., :2] += shift[:, None]
    rot = R.quat_mul(q[:, None].expand(ref.body_rot.shape), ref.body_rot)
    local = ref.local_rot.clone()
    local[:, 0] = rot[:, 0]
    return MotionState(pos[:, 0], rot[:, 0], pos, rot, vel, ang, local, ref.hinge_pos, ref.hinge_vel, ref.contacts, ref.contacts_smooth)
