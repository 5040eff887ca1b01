"""Sole geometry of the humanoid's feet, for contacts, ground alignment and the quality report."""

from __future__ import annotations

from functools import lru_cache

import numpy as np
import torch

from ..character.mjcf import FOOT_BOX_BODIES, foot_box_bounds
from ..character.rotations import quat_to_matrix
from ..character.skeleton import body_index, smpl_skeleton


@lru_cache(maxsize=1)
def _sole_corners() -> tuple[list[int], np.ndarray]:
    """Body index and the 4 bottom corners (body frame) of each foot box."""
    bounds = foot_box_bounds(smpl_skeleton())
    bodies, corners = [], []
    for name in FOOT_BOX_BODIES:
        lo, hi = bounds[name]
        bodies.append(body_index(name))
        corners.append([[x, y, lo[2]] for x in (lo[0], hi[0]) for y in (lo[1], hi[1])])
    return bodies, np.asarray(corners)


def sole_points(body_pos: torch.Tensor, body_rot: torch.Tensor) -> torch.Tensor:
    """World positions (..., 4 boxes, 4 corners, 3) of the sole corners; boxes in
    ``FOOT_BOX_BODIES`` order (L_Ankle, L_Toe, R_Ankle, R_Toe)."""
    return sole_points_matrix(body_pos, quat_to_matrix(body_rot))


def sole_points_matrix(body_pos: torch.Tensor, body_mat: torch.Tensor) -> torch.Tensor:
    """:func:`sole_points` with body rotation matrices (..., 24, 3, 3)."""
    bodies, corners = _sole_corners()
    c = torch.as_tensor(corners, dtype=body_pos.dtype)  # (4, 4, 3)
    pos = body_pos[..., bodies, :].unsqueeze(-2)  # (..., 4, 1, 3)
    mat = body_mat[..., bodies, :, :].unsqueeze(-3)  # (..., 4, 1, 3, 3)
    return pos + (mat @ c.unsqueeze(-1)).squeeze(-1)


def foot_sole_heights(body_pos: torch.Tensor, body_rot: torch.Tensor) -> torch.Tensor:
    """(..., 2): lowest sole point of the left and right foot (foot and toe boxes)."""
    return lowest_sole_heights(sole_points(body_pos, body_rot)[..., 2])


def lowest_sole_heights(sole_z: torch.Tensor) -> torch.Tensor:
    """(..., 2): lowest point of each foot (heel and toe box) from the sole corner heights
    (..., 4 boxes, 4 corners) of :func:`sole_points`."""
    heel, toe = heel_and_toe_heights(sole_z)
    return torch.minimum(heel, toe)


def heel_and_toe_heights(sole_z: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Lowest point (..., 2 feet) of each foot's heel (ankle) box and of its toe box, from the
    sole corner heights (..., 4 boxes, 4 corners) of :func:`sole_points`."""
    box = sole_z.amin(-1)
    return box[..., 0::2], box[..., 1::2]
