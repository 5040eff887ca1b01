"""Body poses and velocities of the humanoid from generalized coordinates (pure torch kernels).

MuJoCo conventions: the free joint's ``qpos`` is (position, wxyz quaternion), its ``qvel``
is (world-frame linear velocity, body-frame angular velocity); a body's three hinges x, y,
z sit at its origin and compose in order. Hinges do not move a body's origin, so

    w_i = w_parent + R_parent e_x qdot_x + R_parent Rx e_y qdot_y + R_parent Rx Ry e_z qdot_z
    v_i = v_parent + w_parent x (p_i - p_parent)
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import torch
from torch import Tensor

from ..character import rotations as R
from ..character.kinematics import depth_levels, hinges_to_local_rot
from . import fused_kernels


@dataclass
class BodyState:
    pos: Tensor  # (N, J, 3)
    rot: Tensor  # (N, J, 4)
    vel: Tensor  # (N, J, 3) world
    angvel: Tensor  # (N, J, 3) world


def body_state(
    parents: np.ndarray, offsets: Tensor, root_pos: Tensor, root_rot: Tensor, root_vel: Tensor, root_angvel_local: Tensor,
    hinge_pos: Tensor, hinge_vel: Tensor,
) -> BodyState:
    """Body states from generalized coordinates: the fused CPU kernel where it applies
    (:mod:`.fused_kernels`, float32), else :func:`body_state_torch`."""
    if fused_kernels.available(root_pos, hinge_pos):
        return BodyState(*fused_kernels.body_state(parents, offsets, root_pos, root_rot, root_vel, root_angvel_local, hinge_pos, hinge_vel))
    return body_state_torch(parents, offsets, root_pos, root_rot, root_vel, root_angvel_local, hinge_pos, hinge_vel)


def body_state_torch(
    parents: np.ndarray, offsets: Tensor, root_pos: Tensor, root_rot: Tensor, root_vel: Tensor, root_angvel_local: Tensor,
    hinge_pos: Tensor, hinge_vel: Tensor,
) -> BodyState:
    """Inference-only (writes in place): walks the tree one depth level at a time."""
    local = hinges_to_local_rot(hinge_pos, root_rot)
    n, num = local.shape[0], local.shape[-2]
    angles = hinge_pos.reshape(n, -1, 3)
    rates = hinge_vel.reshape(n, -1, 3)
    eye = torch.eye(3, dtype=hinge_pos.dtype, device=hinge_pos.device)
    ex, ey, ez = (eye[k].expand(angles.shape[:-1] + (3,)) for k in range(3))
    qx = R.quat_from_axis_and_angle(ex, angles[..., 0])
    qxy = R.quat_mul(qx, R.quat_from_axis_and_angle(ey, angles[..., 1]))
    # Hinge axes in the parent frame (the body frame equals the parent frame at zero angles).
    local_w = ex * rates[..., 0:1] + R.quat_rotate(qx, ey) * rates[..., 1:2] + R.quat_rotate(qxy, ez) * rates[..., 2:3]
    local_w = torch.cat([torch.zeros_like(local_w[:, :1]), local_w], dim=1)  # index by body
    pos = torch.empty(n, num, 3, dtype=hinge_pos.dtype)
    rot = torch.empty(n, num, 4, dtype=hinge_pos.dtype)
    vel = torch.empty_like(pos)
    angvel = torch.empty_like(pos)
    pos[:, 0], rot[:, 0], vel[:, 0] = root_pos, local[:, 0], root_vel
    angvel[:, 0] = R.quat_rotate(root_rot, root_angvel_local)
    offsets = offsets.to(hinge_pos.dtype)
    for level, par in _levels(tuple(int(p) for p in parents)):
        q_par = rot[:, par]
        pos[:, level] = pos[:, par] + R.quat_rotate(q_par, offsets[level].expand(n, len(level), 3))
        rot[:, level] = R.quat_mul(q_par, local[:, level])
        angvel[:, level] = angvel[:, par] + R.quat_rotate(q_par, local_w[:, level])
        vel[:, level] = vel[:, par] + torch.cross(angvel[:, par], pos[:, level] - pos[:, par], dim=-1)
    return BodyState(pos, rot, vel, angvel)


@lru_cache(maxsize=4)
def _levels(parents: tuple[int, ...]) -> list[tuple[Tensor, Tensor]]:
    """(bodies, their parents) per depth level below the root, as index tensors."""
    return [(torch.tensor(level), torch.tensor([parents[i] for i in level])) for level in depth_levels(parents)[1:]]
