"""The tracking goal: the K future reference frames against the character's state (pure functions)."""

from __future__ import annotations

import torch
from torch import Tensor

from hetskills_runtime.character import rotations as R
from hetskills_runtime.motion.library import MotionState
from hetskills_runtime.sim.observations import tracking_features


def tracking_goal(state, references: list) -> dict[str, Tensor]:
    """``{"proprioception": (N, 289), "goal": (N, K * 576)}`` of ``state`` (body_pos/rot/vel/angvel)
    against the K reference states (one fused CPU kernel computes both where it applies)."""
    proprio, goal = tracking_features(state, references)
    return {"proprioception": proprio, "goal": goal}


def yaw_quat(yaw: Tensor) -> Tensor:
    axis = torch.tensor([0.0, 0.0, 1.0]).expand(yaw.shape + (3,))
    return R.quat_from_axis_and_angle(axis, yaw)


def align_reference(ref: MotionState, yaw: Tensor, shift: Tensor) -> MotionState:
    """Turns a batch of reference states by ``yaw`` (N,) about Z and moves it by ``shift`` (N, 2)."""
    q = yaw_quat(yaw)
    qb = q[:, None].expand(ref.body_rot.shape)
    pos = R.quat_rotate(qb, ref.body_pos)
    pos[..., :2] += shift[:, None]
    rot = R.quat_mul(qb, ref.body_rot)
    vel = R.quat_rotate(qb, ref.body_vel)
    ang = R.quat_rotate(qb, ref.body_angvel)
    local = ref.local_rot.clone()
    local[:, 0] = rot[:, 0]
    return MotionState(pos[:, 0], rot[:, 0], pos, rot, vel, ang, local, ref.hinge_pos, ref.hinge_vel, ref.contacts, ref.contacts_smooth)
