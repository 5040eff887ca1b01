"""Batched forward kinematics and hinge-angle conversion for the SMPL humanoid."""

from __future__ import annotations

import numpy as np
import torch
from torch import Tensor

from .rotations import euler_xyz_to_quat, quat_mul, quat_rotate, quat_to_euler_xyz
from .skeleton import Skeleton


def forward_kinematics(
    parents: np.ndarray | list[int],
    offsets: Tensor,
    root_pos: Tensor,
    local_rot: Tensor,
) -> tuple[Tensor, Tensor]:
    """Global body positions and rotations.

    ``offsets`` (J, 3) or (..., J, 3): rest offsets in the parent frame (offset 0 unused).
    ``root_pos`` (..., 3): world position of body 0.
    ``local_rot`` (..., J, 4): body 0's world rotation, then each body's rotation in its
    parent's frame. Requires ``parents[i] < i``.
    Returns ``(pos, rot)`` of shapes (..., J, 3) and (..., J, 4).
    """
    num = local_rot.shape[-2]
    offsets = offsets.to(local_rot.dtype).expand(local_rot.shape[:-1] + (3,))
    pos: list[Tensor] = [root_pos]
    rot: list[Tensor] = [local_rot[..., 0, :]]
    for i in range(1, num):
        p = int(parents[i])
        pos.append(pos[p] + quat_rotate(rot[p], offsets[..., i, :]))
        rot.append(quat_mul(rot[p], local_rot[..., i, :]))
    return torch.stack(pos, dim=-2), torch.stack(rot, dim=-2)


def skeleton_fk(skeleton: Skeleton, root_pos: Tensor, local_rot: Tensor) -> tuple[Tensor, Tensor]:
    offsets = torch.as_tensor(skeleton.offsets, dtype=local_rot.dtype, device=local_rot.device)
    return forward_kinematics(skeleton.parents, offsets, root_pos, local_rot)


def hinges_to_local_rot(hinges: Tensor, root_rot: Tensor | None = None) -> Tensor:
    """69 hinge angles (..., 69) -> local rotations (..., 24, 4).

    Body i>0 has hinges x, y, z at ``3(i-1) .. 3(i-1)+2``; MuJoCo composes joints in a body
    in order, so its local rotation is ``qx * qy * qz``. Body 0 gets ``root_rot`` (identity
    if not given).
    """
    angles = hinges.reshape(hinges.shape[:-1] + (-1, 3))
    joint_rot = euler_xyz_to_quat(angles)
    if root_rot is None:
        root_rot = torch.zeros(hinges.shape[:-1] + (4,), dtype=hinges.dtype, device=hinges.device)
        root_rot[..., 0] = 1.0
    return torch.cat([root_rot.unsqueeze(-2), joint_rot], dim=-2)


def local_rot_to_hinges(local_rot: Tensor) -> Tensor:
    """Local rotations (..., 24, 4) -> 69 hinge angles (root ignored); exact inverse of
    :func:`hinges_to_local_rot` while each middle (y) angle stays inside (-pi/2, pi/2)."""
    angles = quat_to_euler_xyz(local_rot[..., 1:, :])
    return angles.reshape(angles.shape[:-2] + (-1,))


def depth_levels(parents: np.ndarray | list[int]) -> list[list[int]]:
    """Bodies grouped by tree depth (level 0 holds the root)."""
    depth = []
    for i, p in enumerate(parents):
        depth.append(0 if p < 0 else depth[p] + 1)
    return [[i for i, d in enumerate(depth) if d == level] for level in range(max(depth) + 1)]


def forward_kinematics_matrix(
    parents: np.ndarray | list[int], offsets: Tensor, root_pos: Tensor, local_mat: Tensor
) -> tuple[Tensor, Tensor]:
    """Like :func:`forward_kinematics` with rotation matrices (..., J, 3, 3); processes a
    whole tree level per step, which makes it the fast path under autograd (IK)."""
    num = local_mat.shape[-3]
    pos: list[Tensor | None] = [None] * num
    rot: list[Tensor | None] = [None] * num
    pos[0], rot[0] = root_pos, local_mat[..., 0, :, :]
    offsets = offsets.to(local_mat.dtype)
    for level in depth_levels(parents)[1:]:
        par = [int(parents[i]) for i in level]
        p_rot = torch.stack([rot[p] for p in par], dim=-3)  # (..., L, 3, 3)
        p_pos = torch.stack([pos[p] for p in par], dim=-2)  # (..., L, 3)
        new_pos = p_pos + (p_rot @ offsets[level].unsqueeze(-1)).squeeze(-1)
        new_rot = p_rot @ local_mat[..., level, :, :]
        for k, i in enumerate(level):
            pos[i], rot[i] = new_pos[..., k, :], new_rot[..., k, :, :]
    return torch.stack(pos, dim=-2), torch.stack(rot, dim=-3)
