"""What the three pick-and-place stages share (paper appendix "Downstream Task Rewards and Settings", Pick-and-Place).

Geometry (world frame, batched over the first axis):

- :func:`lowest_corner`: ``z_min``, the height of a box's lowest corner at a rotation;
- :func:`grasp_points`: the hands' grasp points: the centres of two *opposite* vertical faces of the box
  (its local +-x pair or its +-y pair), the pair and the hand-to-face assignment that put the hands
  nearest (least ``d_R + d_L``); ``d_R``, ``d_L`` are the hands' distances to their points;
- :func:`heading_frame`: points relative to the root in its heading frame (what the task observations use).

Reward terms (each in [0, 1] unless said):

- ``r_grasp = (exp(-3 d_R) + exp(-3 d_L)) / 2``;
- ``r_force = clamp(min(|F_R|, |F_L|) / 10, 0, 1) * 1[d_R < 0.1 and d_L < 0.1]`` (``F``: the hand contact
  forces on the box, ``SimReadout.hand_force``, right then left);
- ``r_face = clamp(d_face . d_box, 0, 1)`` (the heading and the horizontal direction from root to box);
- ``r_lift = clamp((z_min - h_src) / (h_target - h_src), 0, 1)`` (pick-up; ``h_target`` 0.8 m) and
  ``r_lift' = clamp(z_min / 1.0, 0, 1)`` (carry-to, put-down: keep it up);
- energy: ``-clip(lambda * P, 0, clip)`` with ``P = sum_i |tau_i qdot_i|`` over all joints (``joint_power``).

:func:`holding_pose` is the start pose of carry-to and put-down: the standing pose with the arms
bent by a small inverse kinematics so that the hands rest on two opposite faces of a box held in
front at ``hold_height`` (see its docstring).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import torch
from torch import Tensor

from hetskills_runtime.character import rotations as R
from hetskills_runtime.character.skeleton import BODY_NAMES, NUM_DOFS, smpl_skeleton

R_HAND, L_HAND = BODY_NAMES.index("R_Hand"), BODY_NAMES.index("L_Hand")
_FACES = torch.tensor([[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, -1.0, 0.0]])
# (right face, left face) of the four candidate assignments: +x/-x, -x/+x, +y/-y, -y/+y.
_PAIRS = ((0, 1), (1, 0), (2, 3), (3, 2))


def lowest_corner(box_pos: Tensor, box_rot: Tensor, size: Tensor) -> Tensor:
    """(N,) ``z_min``: the lowest corner's height of boxes of full extents ``size`` (3,) at ``box_pos`` (N, 3), wxyz ``box_rot``."""
    half = torch.as_tensor(size, dtype=box_pos.dtype) / 2
    return box_pos[:, 2] - (R.quat_to_matrix(box_rot)[..., 2, :].abs() * half).sum(-1)


def face_centres(box_pos: Tensor, box_rot: Tensor, size: Tensor) -> Tensor:
    """(N, 4, 3) world centres of the box's +x, -x, +y, -y faces."""
    half = torch.as_tensor(size, dtype=box_pos.dtype) / 2
    local = _FACES.to(box_pos.dtype) * half
    n = box_pos.shape[0]
    return box_pos[:, None] + R.quat_rotate(box_rot[:, None].expand(n, 4, 4), local.expand(n, 4, 3))


def grasp_points(box_pos: Tensor, box_rot: Tensor, size: Tensor, right: Tensor, left: Tensor) -> tuple[Tensor, Tensor, Tensor, Tensor]:
    """``(p_R, p_L, d_R, d_L)``: the grasp points (N, 3) of the right and left hands (N, 3) on opposite faces, and the
    hands' distances (N,) to them; of the four (pair, assignment) choices, the one of least ``d_R + d_L``."""
    faces = face_centres(box_pos, box_rot, size)
    d_right = (faces - right[:, None]).norm(dim=-1)  # (N, 4)
    d_left = (faces - left[:, None]).norm(dim=-1)
    ri, li = torch.tensor([p[0] for p in _PAIRS]), torch.tensor([p[1] for p in _PAIRS])
    best = (d_right[:, ri] + d_left[:, li]).argmin(1)
    rf, lf = ri[best], li[best]
    rows = torch.arange(len(box_pos))
    return faces[rows, rf], faces[rows, lf], d_right[rows, rf], d_left[rows, lf]


def hands(body_pos: Tensor) -> tuple[Tensor, Tensor]:
    """(right, left) hand positions (N, 3)."""
    return body_pos[:, R_HAND], body_pos[:, L_HAND]


def r_grasp(d_right: Tensor, d_left: Tensor) -> Tensor:
    return 0.5 * (torch.exp(-3.0 * d_right) + torch.exp(-3.0 * d_left))


def both_hands_close(d_right: Tensor, d_left: Tensor, radius: float = 0.1) -> Tensor:
    return (d_right < radius) & (d_left < radius)


def r_force(hand_force: Tensor, d_right: Tensor, d_left: Tensor, radius: float = 0.1, scale: float = 10.0) -> Tensor:
    """``hand_force`` (N, 2): |F_R|, |F_L| (N)."""
    return (hand_force.min(dim=-1).values / scale).clamp(0.0, 1.0) * both_hands_close(d_right, d_left, radius).to(hand_force.dtype)


def r_face(root_pos: Tensor, root_rot: Tensor, point: Tensor) -> Tensor:
    """``clamp(d_face . d_point, 0, 1)`` with ``d_point`` the horizontal unit direction from the root to ``point`` (N, 3)."""
    yaw = R.heading_angle(root_rot)
    face = torch.stack([torch.cos(yaw), torch.sin(yaw)], -1)
    d = point[:, :2] - root_pos[:, :2]
    d = d / d.norm(dim=-1, keepdim=True).clamp_min(1e-6)
    return (face * d).sum(-1).clamp(0.0, 1.0)


def r_lift(z_min: Tensor, h_src: Tensor, h_target: float = 0.8) -> Tensor:
    return ((z_min - h_src) / (h_target - h_src).clamp_min(1e-3)).clamp(0.0, 1.0)


def r_lift_hold(z_min: Tensor, height: float = 1.0) -> Tensor:
    """``r_lift'`` of carry-to and put-down."""
    return (z_min / height).clamp(0.0, 1.0)


def energy(joint_power: Tensor, weight: float, clip: float) -> Tensor:
    """``-clip(lambda * P, 0, clip)`` (<= 0)."""
    return -(weight * joint_power).clamp(0.0, clip)


def yaw_quat(yaw: Tensor) -> Tensor:
    z = torch.zeros_like(yaw)
    return torch.stack([torch.cos(yaw / 2), z, z, torch.sin(yaw / 2)], -1)


def heading_frame(root_pos: Tensor, root_rot: Tensor, points: Tensor) -> Tensor:
    """(N, K, 3): ``points`` (N, K, 3) relative to the root, turned into its heading frame (x ahead, z up)."""
    q = yaw_quat(R.heading_angle(root_rot))
    n, k = points.shape[:2]
    return R.quat_rotate_inverse(q[:, None].expand(n, k, 4), points - root_pos[:, None])


def box_observation(root_pos: Tensor, root_rot: Tensor, box_pos: Tensor, box_rot: Tensor, grasp_right: Tensor,
                    grasp_left: Tensor) -> Tensor:
    """(N, 15): in the heading frame, the box centre (3), its rotation as 6-D (two matrix columns, 6), the right and left
    grasp points (6)."""
    local = heading_frame(root_pos, root_rot, torch.stack([box_pos, grasp_right, grasp_left], 1))
    q = yaw_quat(R.heading_angle(root_rot))
    rot = R.quat_to_6d(R.quat_mul(R.quat_conjugate(q), box_rot))
    return torch.cat([local[:, 0], rot.reshape(len(box_pos), -1), local[:, 1], local[:, 2]], -1)


BOX_OBSERVATION = 15


def platform_observation(root_pos: Tensor, root_rot: Tensor, top: Tensor, yaw: Tensor) -> Tensor:
    """(N, 5): a platform's top centre (3) in the heading frame and its yaw relative to the heading (cos, sin)."""
    local = heading_frame(root_pos, root_rot, top[:, None])[:, 0]
    rel = yaw - R.heading_angle(root_rot)
    return torch.cat([local, torch.cos(rel)[:, None], torch.sin(rel)[:, None]], -1)


PLATFORM_OBSERVATION = 5


# -- the holding pose --------------------------------------------------------------------------
# Forearm (the Elbow body's capsule starts at the elbow) and wrist body origins: at least this far outside the box's side.
_OUTSIDE = tuple((BODY_NAMES.index(b), m) for b, m in (("L_Elbow", 0.05), ("R_Elbow", 0.05), ("L_Wrist", 0.03), ("R_Wrist", 0.03)))
_ARM_BODIES = ("L_Thorax", "L_Shoulder", "L_Elbow", "L_Wrist", "R_Thorax", "R_Shoulder", "R_Elbow", "R_Wrist")


def _hinges(bodies) -> list[int]:
    return [3 * (BODY_NAMES.index(b) - 1) + a for b in bodies for a in range(3)]


@dataclass(frozen=True)
class HoldingPose:
    """A standing pose holding a box, for a character at the origin facing +x (its heading frame)."""

    hinge_pos: Tensor  # (69,)
    box_centre: Tensor  # (3,) where the box's centre goes (the hands' midpoint)
    box_yaw: float  # the box's rotation about +z (its local y along the right-to-left hand line)
    right: Tensor  # (3,) the fitted hand positions
    left: Tensor
    error: float  # m, the larger of the hands' distances to their targets


@lru_cache(maxsize=8)
def holding_pose(box_size: tuple[float, float, float], root_height: float, hold_height: float = 0.8, reach: float = 0.4,
                 clearance: float = -0.01, iterations: int = 60, rounds: int = 3) -> HoldingPose:
    """The :class:`HoldingPose` of a box of full extents ``box_size``, for a character standing at the origin facing +x.

    The standing pose (zero hinges, the pelvis at ``root_height``) with the 24 hinges of the collars, shoulders,
    elbows and wrists fitted by L-BFGS (``iterations`` steps, on the forward kinematics of
    :func:`~hetskills_runtime.sim.body_kinematics.body_state_torch`): the right and left hands at the centres of the
    box's local -y and +y faces, ``clearance`` outside them (the default, 1 cm inside, has the 3 cm thick hand geoms
    press 2.5 cm into the faces: some 35 N a hand at the start), their flat side (the hand geom's thin local z)
    across the box, the forearms and wrists outside its sides; the box centre ``reach`` m ahead of the pelvis and
    ``hold_height`` m up; a small penalty keeps the angles small. The fit is a compromise, so it runs ``rounds``
    times, moving the hands' aims by their lateral misses; the hands end about 4 cm off their targets ahead/up
    (laterally within 1 mm), and the box goes where the fitted hands are: its centre at their midpoint, its
    local y along the line from the right hand to the left. Under the pose's PD targets alone the 5 kg box
    slides out of the hands within about 0.3 s: keeping it up is the policy's work."""
    from hetskills_runtime.sim.body_kinematics import body_state_torch

    skel = smpl_skeleton()
    offsets = torch.as_tensor(skel.offsets, dtype=torch.float32)
    half_y = box_size[1] / 2 + clearance
    centre = torch.tensor([reach, 0.0, hold_height])
    target_r, target_l = centre + torch.tensor([0.0, -half_y, 0.0]), centre + torch.tensor([0.0, half_y, 0.0])
    index = torch.tensor(_hinges(_ARM_BODIES))
    angles = torch.zeros(len(index), requires_grad=True)
    root_pos = torch.tensor([[0.0, 0.0, root_height]])
    root_rot = torch.tensor([[1.0, 0.0, 0.0, 0.0]])
    zero3 = torch.zeros(1, 3)

    def fk(a: Tensor):
        hinge = torch.zeros(1, NUM_DOFS).index_put((torch.zeros_like(index), index), a)
        return body_state_torch(skel.parents, offsets, root_pos, root_rot, zero3, zero3, hinge, torch.zeros(1, NUM_DOFS))

    lateral, up = torch.tensor([0.0, 1.0, 0.0]), torch.tensor([0.0, 0.0, 1.0])
    aim_r, aim_l = target_r.clone(), target_l.clone()

    def closure():
        opt.zero_grad()
        state = fk(angles)
        err = (state.pos[0, R_HAND] - aim_r).square().sum() + (state.pos[0, L_HAND] - aim_l).square().sum()
        z_r, z_l = R.quat_rotate(state.rot[0, R_HAND], up), R.quat_rotate(state.rot[0, L_HAND], up)
        facing = (1 - (z_r @ lateral) ** 2) + (1 - (z_l @ lateral) ** 2)
        # the forearms and wrists stay outside the box's sides
        inside = sum(torch.relu(box_size[1] / 2 + margin - state.pos[0, b, 1].abs()).square() for b, margin in _OUTSIDE)
        loss = 1000.0 * (err + inside) + 0.05 * facing + 1e-4 * angles.square().sum()
        loss.backward()
        return loss

    for _ in range(rounds):  # the fit is a compromise: move the aims by the hands' lateral misses and fit again
        opt = torch.optim.LBFGS([angles], lr=1.0, max_iter=iterations, line_search_fn="strong_wolfe")
        opt.step(closure)
        with torch.no_grad():
            state = fk(angles)
            aim_r[1] -= state.pos[0, R_HAND, 1] - target_r[1]
            aim_l[1] -= state.pos[0, L_HAND, 1] - target_l[1]
    with torch.no_grad():
        state = fk(angles)
        right, left = state.pos[0, R_HAND], state.pos[0, L_HAND]
        error = float(max((right - target_r).norm(), (left - target_l).norm()))
        hinge = torch.zeros(NUM_DOFS)
        hinge[index] = angles.detach()
        across = left - right
        yaw = float(torch.atan2(across[1], across[0])) - math.pi / 2
    return HoldingPose(hinge, (right + left) / 2, yaw, right.clone(), left.clone(), error)
