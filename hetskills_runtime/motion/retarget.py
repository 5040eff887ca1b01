"""Retargeting a source skeleton's motion onto the SMPL humanoid by batched IK in torch.

The source arrives as world joint positions and rotations (metres, Z up) of its own
skeleton, plus a joint map (SMPL body -> source joint). The solver finds, for all frames
at once, the pelvis translation and the 24 local rotations (6D parameters) that

1. put every mapped SMPL body where its source joint is, after scaling the source to SMPL
   size (ratio of summed bone lengths between mapped joints) -- pass 1;
2. then also orient every mapped body like its source joint, up to a constant per-joint
   offset calibrated from pass 1 (this carries twists that positions cannot see: wrists,
   head, feet), keep the soles on and above the floor where the source foot is planted,
   keep a wholly planted foot flat (heel and toe on one height) and keep planted feet from
   sliding -- pass 2.

A free vertical offset of the source lets the floor constraint and the position targets
agree when the two skeletons' ankle heights differ. Rest poses need not match: nothing
copies source angles; everything is matched in world space.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import torch
from torch import Tensor

from ..character import rotations as R
from ..character.kinematics import forward_kinematics_matrix
from ..character.skeleton import BODY_NAMES, Skeleton, body_index, smpl_skeleton
from .clip import MotionClip
from .foot import heel_and_toe_heights, lowest_sole_heights, sole_points_matrix


@dataclass
class SourceMotion:
    """A source clip in the project's world frame (Z up), in metres, before SMPL scaling."""

    name: str
    path: str
    fps: float
    joint_names: list[str]
    parents: np.ndarray
    positions: Tensor  # (T, J, 3)
    rotations: Tensor  # (T, J, 4) world
    meta: dict = field(default_factory=dict)

    def index(self, joint: str) -> int:
        return self.joint_names.index(joint)


class JointMapError(ValueError):
    """The source skeleton lacks joints the map needs."""


@dataclass(frozen=True)
class JointMap:
    """SMPL body name -> source joint name. ``orient`` lists the SMPL bodies whose
    orientation is matched in pass 2 (default: all mapped ones). ``up`` is the up axis ("y"
    or "z") of the BVH files the map is written for, when it names one (a YAML's ``up:``)."""

    name: str
    pairs: dict[str, str]
    orient: tuple[str, ...] | None = None
    up: str | None = None

    def resolve(self, source: SourceMotion) -> tuple[list[int], list[int]]:
        unknown_bodies = [b for b in self.pairs if b not in BODY_NAMES]
        if unknown_bodies:
            raise JointMapError(f"joint map '{self.name}': {', '.join(unknown_bodies)} are not SMPL bodies ({', '.join(BODY_NAMES)})")
        missing = [f"{b} <- {j}" for b, j in self.pairs.items() if j not in source.joint_names]
        if missing:
            raise JointMapError(
                f"{source.path}: joint map '{self.name}' needs source joints that the file lacks: {'; '.join(missing)}. "
                f"The file has: {', '.join(source.joint_names)}. Give a mapping of your own, e.g. "
                "JointMap('mine', {'Pelvis': 'Hips', 'L_Knee': 'LeftLeg', ...}) or a YAML file "
                "'{Pelvis: Hips, L_Knee: LeftLeg, ...}' with --joint-map"
            )
        if "Pelvis" not in self.pairs:
            raise JointMapError(f"joint map '{self.name}': must map 'Pelvis'")
        bodies = sorted(body_index(b) for b in self.pairs)
        return bodies, [source.index(self.pairs[BODY_NAMES[b]]) for b in bodies]


@dataclass(frozen=True)
class RetargetConfig:
    iterations_position: int = 30
    iterations_full: int = 60
    learning_rate: float = 0.02
    adam_beta2: float = 0.99
    w_orientation: float = 0.005
    w_floor: float = 10.0
    w_contact: float = 1.0
    # Heel and toe at one height where the whole source foot is planted. Without it a source
    # whose toe joint sits lower under its ankle than SMPL's leaves the heel 1-2 cm up on every
    # planted frame (Bandai Namco: 16 mm median), a stance the physics cannot hold.
    w_flat: float = 10.0
    w_slide: float = 0.01
    w_smooth: float = 1e-3
    w_rest: float = 1e-4
    contact_height: float = 0.04  # above the joint's lowest height in the clip
    contact_speed: float = 0.35  # m/s


@dataclass
class RetargetResult:
    clip: MotionClip
    scale: float
    source_targets: Tensor  # (T, M, 3) scaled, floor-aligned source joints
    mapped_bodies: list[int]
    smpl_positions: Tensor  # (T, 24, 3)
    smpl_rotations: Tensor  # (T, 24, 3, 3)
    lift: float  # metres added to the source's height to meet the floor
    source_contacts: Tensor  # (T, 2) planted flags of the source's left/right foot
    source_flat_contacts: Tensor  # (T, 2) the whole source foot (ankle and toe joints) planted
    source_joint_names: list[str]  # the source joint of each mapped body


def _bone_pairs(skel: Skeleton, bodies: list[int]) -> list[tuple[int, int]]:
    """(mapped body, its nearest mapped ancestor) pairs."""
    mapped = set(bodies)
    pairs = []
    for b in bodies:
        a = skel.parents[b]
        while a >= 0 and a not in mapped:
            a = skel.parents[a]
        if a >= 0:
            pairs.append((b, int(a)))
    return pairs


def source_scale(source: SourceMotion, jmap: JointMap, skel: Skeleton | None = None) -> float:
    skel = skel or smpl_skeleton()
    bodies, src = jmap.resolve(source)
    lookup = dict(zip(bodies, src))
    rest = skel.rest_positions()
    smpl_len = src_len = 0.0
    for b, a in _bone_pairs(skel, bodies):
        smpl_len += float(np.linalg.norm(rest[b] - rest[a]))
        src_len += float((source.positions[:, lookup[b]] - source.positions[:, lookup[a]]).norm(dim=-1).mean())
    if src_len <= 0:
        raise JointMapError(f"{source.path}: mapped source joints coincide; cannot scale")
    return smpl_len / src_len


def _frame_from_axes(left: Tensor, up: Tensor) -> Tensor:
    """Rotation whose y axis is ``left`` and z axis ~ ``up`` (orthonormalised), as a quaternion."""
    y = left / left.norm(dim=-1, keepdim=True).clamp_min(1e-9)
    z = up - (up * y).sum(-1, keepdim=True) * y
    z = z / z.norm(dim=-1, keepdim=True).clamp_min(1e-9)
    x = torch.cross(y, z, dim=-1)
    return R.matrix_to_quat(torch.stack([x, y, z], dim=-1))


def _initial_root_rotation(targets: Tensor, bodies: list[int], skel: Skeleton) -> Tensor:
    """Pelvis orientation from the hips (left axis) and the spine (up axis)."""
    col = {b: i for i, b in enumerate(bodies)}
    lh, rh, pelvis = body_index("L_Hip"), body_index("R_Hip"), 0
    spine = next((body_index(n) for n in ("Torso", "Spine", "Chest", "Neck") if body_index(n) in col), None)
    if lh not in col or rh not in col or spine is None:
        return R.quat_normalize(torch.tensor([1.0, 0, 0, 0]).expand(targets.shape[0], 4).clone())
    rest = torch.as_tensor(skel.rest_positions(), dtype=targets.dtype)
    src = _frame_from_axes(targets[:, col[lh]] - targets[:, col[rh]], targets[:, col[spine]] - targets[:, col[pelvis]])
    ref = _frame_from_axes(rest[lh] - rest[rh], rest[spine] - rest[pelvis])
    return R.quat_mul(src, R.quat_conjugate(ref).expand_as(src))


def _swing(u: Tensor, w: Tensor) -> Tensor:
    """Smallest rotation matrices taking directions ``u`` to ``w`` (..., 3)."""
    u = u / u.norm(dim=-1, keepdim=True).clamp_min(1e-9)
    w = w / w.norm(dim=-1, keepdim=True).clamp_min(1e-9)
    axis = torch.cross(u, w, dim=-1)
    sin = axis.norm(dim=-1, keepdim=True)
    cos = (u * w).sum(-1, keepdim=True)
    angle = torch.atan2(sin, cos)
    # Antiparallel directions: any axis orthogonal to u works.
    fallback = torch.cross(u, torch.tensor([0.0, 0.0, 1.0], dtype=u.dtype).expand_as(u), dim=-1)
    fallback = torch.where(fallback.norm(dim=-1, keepdim=True) < 1e-6, torch.cross(u, torch.tensor([1.0, 0.0, 0.0], dtype=u.dtype).expand_as(u), dim=-1), fallback)
    axis = torch.where(sin < 1e-6, fallback, axis)
    return R.axis_angle_to_matrix(axis / axis.norm(dim=-1, keepdim=True).clamp_min(1e-9) * angle)


def _swing_initialisation(targets: Tensor, bodies: list[int], root_mat: Tensor, skel: Skeleton) -> Tensor:
    """Local rotation matrices (T, 24, 3, 3) that point every body at its nearest mapped
    descendant (twist left at the parent's), walking the tree from the root."""
    col = {b: i for i, b in enumerate(bodies)}
    rest = torch.as_tensor(skel.rest_positions(), dtype=targets.dtype)
    offsets = torch.as_tensor(skel.offsets, dtype=targets.dtype)
    num_frames = targets.shape[0]
    eye = torch.eye(3, dtype=targets.dtype).expand(num_frames, 3, 3)
    glob: list[Tensor] = [root_mat]
    pos: list[Tensor] = [targets[:, col[0]]]
    local = [root_mat]

    def aim(i: int) -> int | None:
        for k in skel.children(i):
            if k in col:
                return k
            deeper = aim(k)
            if deeper is not None:
                return deeper
        return None

    for i in range(1, skel.num_bodies):
        p = int(skel.parents[i])
        g_p = glob[p]
        pos.append(pos[p] + (g_p @ offsets[i].unsqueeze(-1)).squeeze(-1))
        d = aim(i)
        if d is None:
            g_i = g_p
        else:
            u = (g_p @ (rest[d] - rest[i]).unsqueeze(-1)).squeeze(-1)
            g_i = _swing(u, targets[:, col[d]] - pos[i]) @ g_p
        glob.append(g_i)
        local.append(g_p.transpose(-1, -2) @ g_i if d is not None else eye)
    return torch.stack(local, 1)


def _source_contacts(targets: Tensor, bodies: list[int], fps: float, cfg: RetargetConfig, whole_foot: bool = False) -> Tensor:
    """(T, 2) planted flags of the source's left/right foot from its ankle/toe joints: either
    joint planted (low and slow), or with ``whole_foot`` both (a foot without a toe joint: its ankle)."""
    col = {b: i for i, b in enumerate(bodies)}
    flags = []
    for side in ("L", "R"):
        joints = [col[b] for b in (body_index(f"{side}_Ankle"), body_index(f"{side}_Toe")) if b in col]
        if not joints:
            flags.append(torch.zeros(targets.shape[0], dtype=torch.bool))
            continue
        p = targets[:, joints]  # (T, k, 3)
        low = (p[..., 2] - p[..., 2].amin(0)) < cfg.contact_height
        v = torch.zeros_like(p[..., 0])
        v[1:] = (p[1:, :, :2] - p[:-1, :, :2]).norm(dim=-1) * fps
        v[0] = v[1] if len(v) > 1 else 0
        planted = low & (v < cfg.contact_speed)
        flags.append(planted.all(-1) if whole_foot else planted.any(-1))
    return torch.stack(flags, -1)


def proportioned_targets(source: SourceMotion, jmap: JointMap, skel: Skeleton | None = None) -> tuple[Tensor, float]:
    """Mapped source joints (T, M, 3) re-proportioned to SMPL.

    The pelvis path is scaled uniformly by the summed-bone-length ratio. A bone from a
    branching joint (pelvis -> hips and spine, chest -> neck and collars) is placed rigidly
    by the orientation of that joint's segment (from its left, right and middle children),
    since such bones point in different directions in different skeletons' rest poses.
    Every other mapped bone keeps its source direction and takes SMPL's rest length.
    """
    skel = skel or smpl_skeleton()
    bodies, src = jmap.resolve(source)
    scale = source_scale(source, jmap, skel)
    rest = torch.as_tensor(skel.rest_positions(), dtype=source.positions.dtype)
    col = {b: i for i, b in enumerate(bodies)}
    raw = source.positions[:, src]
    ancestor = dict(_bone_pairs(skel, bodies))
    segment = _segment_rotations(raw, bodies, ancestor, rest)
    out: list[Tensor | None] = [None] * len(bodies)
    for b in bodies:  # ascending body index: ancestors come first
        i = col[b]
        if b not in ancestor:
            out[i] = raw[:, i] * scale
            continue
        a = ancestor[b]
        rest_bone = rest[b] - rest[a]
        if a in segment:
            out[i] = out[col[a]] + (segment[a] @ rest_bone.unsqueeze(-1)).squeeze(-1)
        else:
            bone = raw[:, i] - raw[:, col[a]]
            out[i] = out[col[a]] + bone / bone.norm(dim=-1, keepdim=True).clamp_min(1e-9) * rest_bone.norm()
    return torch.stack(out, 1), scale


def _segment_rotations(raw: Tensor, bodies: list[int], ancestor: dict[int, int], rest: Tensor) -> dict[int, Tensor]:
    """World rotation (T, 3, 3) of each branching joint whose mapped children include a
    left, a right and a middle one: the source segment frame times SMPL's rest frame^T."""
    col = {b: i for i, b in enumerate(bodies)}
    out = {}
    for a in set(ancestor.values()):
        kids = [b for b, anc in ancestor.items() if anc == a]
        left = [b for b in kids if BODY_NAMES[b].startswith("L_")]
        right = [b for b in kids if BODY_NAMES[b].startswith("R_")]
        middle = [b for b in kids if b not in left and b not in right]
        if not (left and right and middle):
            continue
        l, r, m = left[0], right[0], middle[0]
        src = _frame_from_axes(raw[:, col[l]] - raw[:, col[r]], raw[:, col[m]] - raw[:, col[a]])
        ref = _frame_from_axes(rest[l] - rest[r], rest[m] - rest[a])
        out[a] = R.quat_to_matrix(R.quat_mul(src, R.quat_conjugate(ref).expand_as(src)))
    return out


def retarget(source: SourceMotion, jmap: JointMap, cfg: RetargetConfig | None = None, skel: Skeleton | None = None) -> RetargetResult:
    cfg = cfg or RetargetConfig()
    skel = skel or smpl_skeleton()
    bodies, src_idx = jmap.resolve(source)
    dtype = torch.float32
    targets, scale = proportioned_targets(source, jmap, skel)
    targets = targets.to(dtype)
    src_mat = R.quat_to_matrix(source.rotations[:, src_idx].to(dtype))
    num_frames = targets.shape[0]
    offsets = torch.as_tensor(skel.offsets, dtype=dtype)
    parents = skel.parents

    root_mat0 = R.quat_to_matrix(_initial_root_rotation(targets, bodies, skel))
    local6 = R.matrix_to_6d(_swing_initialisation(targets, bodies, root_mat0, skel)).clone().requires_grad_(True)
    root = targets[:, 0].clone().requires_grad_(True)
    lift = torch.zeros(1, dtype=dtype, requires_grad=True)  # vertical offset of the source
    cmask = _source_contacts(targets, bodies, source.fps, cfg).to(dtype)
    flat_mask = _source_contacts(targets, bodies, source.fps, cfg, whole_foot=True).to(dtype)
    identity6 = R.quat_to_6d(torch.tensor([1.0, 0, 0, 0], dtype=dtype))
    orient_cols = [i for i, b in enumerate(bodies) if jmap.orient is None or BODY_NAMES[b] in jmap.orient]
    up = torch.tensor([0.0, 0.0, 1.0], dtype=dtype)

    def fk():
        return forward_kinematics_matrix(parents, offsets, root, R.rot6d_to_matrix(local6))

    def lifted():
        return targets + lift * up

    def regularizers():
        loss = cfg.w_rest * ((local6[:, 1:] - identity6) ** 2).sum(-1).mean()
        if num_frames >= 3:
            acc6 = local6[2:] - 2 * local6[1:-1] + local6[:-2]
            acc_root = root[2:] - 2 * root[1:-1] + root[:-2]
            loss = loss + cfg.w_smooth * ((acc6**2).sum(-1).mean() + (acc_root**2).sum(-1).mean())
        return loss

    def position_loss(pos):
        return ((pos[:, bodies] - lifted()) ** 2).sum(-1).mean()

    def optimizer(lr: float) -> torch.optim.Adam:
        # Rotations move in 6D units, the root and lift in metres: a centimetre-scale step for those.
        return torch.optim.Adam([{"params": [local6], "lr": lr}, {"params": [root, lift], "lr": lr * 0.1}], betas=(0.9, cfg.adam_beta2))

    opt = optimizer(cfg.learning_rate)
    for _ in range(cfg.iterations_position):
        opt.zero_grad()
        pos, _ = fk()
        (position_loss(pos) + regularizers()).backward()
        opt.step()

    def align_to_floor() -> None:
        """Shift the solution and the source together so planted soles sit on the floor."""
        with torch.no_grad():
            pos, rot = fk()
            z = sole_points_matrix(pos, rot)[..., 2]
            lowest = lowest_sole_heights(z)
            planted = lowest[cmask.bool()]
            delta = planted.median() if planted.numel() else lowest.min()
            root[:, 2].sub_(delta)
            lift.sub_(delta)

    align_to_floor()
    with torch.no_grad():
        _, rot = fk()
        rel = R.matrix_to_quat(src_mat.transpose(-1, -2) @ rot[:, bodies])  # (T, M, 4)
        calib = R.quat_to_matrix(R.quat_mean(rel, dim=0))  # (M, 3, 3)
        orient_target = (src_mat @ calib)[:, orient_cols]

    opt = optimizer(cfg.learning_rate * 0.5)
    both = cmask[1:] * cmask[:-1]
    for _ in range(cfg.iterations_full):
        opt.zero_grad()
        pos, rot = fk()
        orient = ((rot[:, bodies][:, orient_cols] - orient_target) ** 2).sum((-1, -2)).mean()
        soles = sole_points_matrix(pos, rot)  # (T, 4 boxes, 4 corners, 3)
        z = soles[..., 2]
        floor = (torch.relu(-z) ** 2).mean()
        heel, toe = heel_and_toe_heights(z)  # (T, 2) each
        contact = ((torch.minimum(heel, toe) ** 2) * cmask).sum() / cmask.sum().clamp_min(1.0)
        flat = (((heel - toe) ** 2) * flat_mask).sum() / flat_mask.sum().clamp_min(1.0)
        vel = (soles[1:, ..., :2] - soles[:-1, ..., :2]).norm(dim=-1) * source.fps  # (T-1, 4, 4)
        per_foot = torch.stack([vel[:, 0:2].flatten(1).mean(-1), vel[:, 2:4].flatten(1).mean(-1)], -1)
        slide = ((per_foot**2) * both).sum() / both.sum().clamp_min(1.0)
        loss = (
            position_loss(pos)
            + cfg.w_orientation * orient
            + cfg.w_floor * floor
            + cfg.w_contact * contact
            + cfg.w_flat * flat
            + cfg.w_slide * slide
            + regularizers()
        )
        loss.backward()
        opt.step()

    align_to_floor()
    with torch.no_grad():
        pos, rot = fk()
        local = R.quat_positive_w(R.rot6d_to_quat(local6))
        clip = MotionClip(source.fps, root.numpy(), local.numpy(), source.name, source.path, dict(source.meta))
        return RetargetResult(clip, scale, lifted(), bodies, pos, rot, float(lift), cmask.bool(), flat_mask.bool(),
                              [source.joint_names[i] for i in src_idx])


__all__ = ["JointMap", "JointMapError", "RetargetConfig", "RetargetResult", "SourceMotion", "proportioned_targets", "retarget", "source_scale"]
