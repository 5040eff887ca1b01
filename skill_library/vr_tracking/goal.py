"""The VR tracking goal: one future reference frame of the head and both hands (pure batched torch).

``sparse_goal(state, reference)`` is the tracking goal frame (:func:`~hetskills_runtime.sim.observations.goal_frame`)
restricted to the three tracked bodies ``TRACKED_BODIES`` = (Head, L_Hand, R_Hand): everything in the
current root's heading frame, exactly as the tracking goal builds it. ``SPARSE_GOAL_DIM`` = 72
values, six blocks, each body in ``TRACKED_BODIES`` order within a block::

    [  0: 9)  target positions relative to the character's root     3 bodies x 3
    [  9:18)  position errors (target - current)                    3 x 3
    [ 18:36)  target rotations (6D)                                 3 x 6
    [ 36:54)  rotation errors theta^ theta^-1 (6D)                  3 x 6
    [ 54:63)  linear velocity errors                                3 x 3
    [ 63:72)  angular velocity errors                               3 x 3

Nothing else of the reference is read (its root and the other 20 bodies do not matter); the
character's root gives the frame (its heading and position).
"""

from __future__ import annotations

import torch
from torch import Tensor

from hetskills_runtime.character.skeleton import body_index
from hetskills_runtime.sim.observations import goal_frame

TRACKED_BODIES = ("Head", "L_Hand", "R_Hand")
TRACKED = torch.tensor([body_index(b) for b in TRACKED_BODIES])
BLOCKS = (("rel_target", 3), ("pos_err", 3), ("target_rot", 6), ("rot_err", 6), ("vel_err", 3), ("angvel_err", 3))
SPARSE_GOAL_DIM = len(TRACKED_BODIES) * sum(width for _, width in BLOCKS)  # 72
_FIELDS = ("body_pos", "body_rot", "body_vel", "body_angvel")


def _tracked_columns() -> Tensor:
    """The columns of a goal frame over [root, Head, L_Hand, R_Hand] that belong to the tracked bodies."""
    rows, columns, offset = 1 + len(TRACKED_BODIES), [], 0
    for _, width in BLOCKS:
        columns.append(torch.arange(offset + width, offset + rows * width))  # row 0 of each block is the root's
        offset += rows * width
    return torch.cat(columns)


_COLUMNS = _tracked_columns()
_OWN_ROWS = torch.cat([torch.tensor([0]), TRACKED])  # the character's root gives the frame


def sparse_goal(state, reference) -> Tensor:
    """(N, 72): the tracked bodies of ``reference`` (MotionState-like: body_pos/rot/vel/angvel, world
    frame) against ``state`` (the same fields), in the layout of the module doc. The tracking goal's
    kernel runs on the root and the three bodies; the reference's root row there is a placeholder
    (the character's own root), whose columns are dropped."""
    own = [getattr(state, f)[:, _OWN_ROWS] for f in _FIELDS]
    target = [torch.cat([mine[:, :1], getattr(reference, f)[:, TRACKED]], dim=1) for mine, f in zip(own, _FIELDS)]
    return goal_frame(*own, *target)[:, _COLUMNS]


def tracked_error(body_pos: Tensor, ref_body_pos: Tensor) -> Tensor:
    """(N,) mean position error (m) of the tracked bodies (head and hands): the paper's VR failure measure."""
    return (body_pos[:, TRACKED] - ref_body_pos[:, TRACKED]).norm(dim=-1).mean(-1)
