"""Body poses and velocities of the humanoid from generalized coordinates (pure torch kernels).

MuJoCo conventions: the free joint's ``qpos`` is (position, wxyz quaternion), its ``qvel``
is (world-frame linear velocity, body-frame angular velocity); a body's three hinges x, y,
z sit at its origin and compose in order. Hinges do not move a body's origin, so

    w_i = w_parent + R_parent e_x qdot_x + R_parent Rx e_y qdot_y + R_parent Rx Ry e_z qdot_z
    v_i = v_parent + w_parent x (p_i - p_parent)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor

from ..character import rotations as R
from ..character.kinematics import forward_kinematics, hinges_to_local_rot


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
    local = hinges_to_local_rot(hinge_pos, root_rot)
    pos, rot = forward_kinematics(parents, offsets, root_pos, local)
    num = local.shape[-2]
    angles = hinge_pos.reshape(hinge_pos.shape[:-1] + (-1, 3))
    rates = hinge_vel.reshape(angles.shape)
    dtype = hinge_pos.dtype
    ex, ey, ez = (torch.eye(3, dtype=dtype, device=hinge_pos.device)[k].expand(angles.shape[:-1] + (3,)) for k in range(3))
    qx = R.quat_from_axis_and_angle(ex, angles[..., 0])
    qxy = R.quat_mul(qx, R.quat_from_axis_and_angle(ey, angles[..., 1]))
    # Hinge axes in the parent frame (the body frame equals the parent frame at zero angles).
    axis_x = ex
    axis_y = R.quat_rotate(qx, ey)
    axis_z = R.quat_rotate(qxy, ez)
    local_w = axis_x * rates[..., 0:1] + axis_y * rates[..., 1:2] + axis_z * rates[..., 2:3]  # (N, J-1, 3)
    w: list[Tensor] = [R.quat_rotate(root_rot, root_angvel_local)]
    v: list[Tensor] = [root_vel]
    for i in range(1, num):
        p = int(parents[i])
        w.append(w[p] + R.quat_rotate(rot[..., p, :], local_w[..., i - 1, :]))
        v.append(v[p] + torch.cross(w[p], pos[..., i, :] - pos[..., p, :], dim=-1))
    return BodyState(pos, rot, torch.stack(v, -2), torch.stack(w, -2))
