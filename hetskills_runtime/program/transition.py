"""The reference of a tracking unit that starts from a moving character.

A unit that starts from the previous unit's final state gets its clip moved to the
character (``align: character``), but the character still carries the previous clip's
momentum and pose: a walk that ends mid-stride at 1.3 m/s is 0.5 m past a standing clip's
root after 0.4 s, which the fall criterion (mean body error > 0.5 m) reads as a fall.

With ``blend_in: T`` (opt-in; 0 by default) the reference goes from the character's own
state into the clip over T seconds:

- the reference root path carries on the part of the character's horizontal velocity
  that the clip's first frame lacks (``v0 = v_character - v_clip``: a walk into a walk
  carries nothing, a walk into a standing clip carries the whole walk) and lets it decay
  with time constant ``blend_in / 2``, so the clip settles ``v0 * blend_in / 2`` ahead of
  where the unit started, as a person slows to a stop in a step or two;
- the pose blends from the character's pose at the start into the clip's, by a smoothstep
  weight (root position lerped, every local rotation slerped, then forward kinematics, so
  the blended pose keeps the skeleton's bone lengths).

It does not make an impossible handoff possible: the tracker still has to do what the
blended reference asks, and no clip of the starter library shows a walk coming to a stop.
Over 28 random pairs of train clips that the iteration-3782 tracker tracks alone (4
episodes each; 106 second units whose first unit succeeded), the second unit succeeded 53
times with no blend and 57 with ``blend_in: 0.3``; longer blends did worse (0.8 s: 21 of
47 on the first 12 pairs, against 27 with none; 0.5 s: 24 of 59 on the other 16, against 26).
Measured with ``python -m training.eval_handoffs --clips-from docs/results/train_2step.json``
and ``--seed 0 --pairs 12 --blend 0 0.3 0.8``, then ``--seed 1 --pairs 16 --blend 0 0.3 0.5``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import torch
from torch import Tensor

from ..character import rotations as R
from ..character.kinematics import local_rot_to_hinges, skeleton_fk
from ..character.skeleton import Skeleton, smpl_skeleton
from ..motion.library import MotionState


def smoothstep(x: float) -> float:
    x = min(max(x, 0.0), 1.0)
    return x * x * (3.0 - 2.0 * x)


def local_rotations(body_rot: Tensor, parents) -> Tensor:
    """World body rotations (..., J, 4) -> body 0's world rotation, then each body's in its parent's frame."""
    local = body_rot.clone()
    for i in range(1, body_rot.shape[-2]):
        local[..., i, :] = R.quat_mul(R.quat_conjugate(body_rot[..., int(parents[i]), :]), body_rot[..., i, :])
    return local


@dataclass
class Transition:
    """The blend into a clip for one batch of characters (B rows)."""

    start_root: Tensor  # (B, 3) the characters' root positions when the unit starts
    start_local: Tensor  # (B, 24, 4) and their local rotations (see :func:`local_rotations`)
    velocity: Tensor  # (B, 2) horizontal root velocity the clip lacks at the start, carried on and damped
    seconds: float
    skeleton: Skeleton

    @classmethod
    def from_character(cls, body_pos: Tensor, body_rot: Tensor, body_vel: Tensor, clip_start: MotionState,
                       seconds: float, skeleton: Skeleton | None = None) -> "Transition":
        """The characters' bodies (B, 24, ...) when the unit starts; ``clip_start`` the clip's
        (aligned) reference at that moment."""
        if seconds <= 0:
            raise ValueError(f"blend_in must be > 0 s, got {seconds:g}")
        skeleton = skeleton or smpl_skeleton()
        return cls(body_pos[:, 0].clone(), local_rotations(body_rot, skeleton.parents),
                   body_vel[:, 0, :2] - clip_start.body_vel[:, 0, :2], seconds, skeleton)

    @property
    def settle(self) -> float:
        """Time constant of the carried velocity (s)."""
        return self.seconds / 2.0

    def carry(self, tau: float) -> tuple[Tensor, Tensor]:
        """Horizontal offset (B, 2) of the reference root path ``tau`` seconds in, and its rate."""
        decay = math.exp(-max(tau, 0.0) / self.settle)
        return self.velocity * self.settle * (1.0 - decay), self.velocity * decay

    def apply(self, ref: MotionState, tau: float) -> MotionState:
        """The clip's (already aligned) reference ``ref`` ``tau`` seconds into the unit, made
        to start from the character."""
        offset, rate = self.carry(tau)
        body_pos = ref.body_pos.clone()
        body_pos[..., :2] += offset[:, None]
        body_vel = ref.body_vel.clone()
        body_vel[..., :2] += rate[:, None]
        ref = replace(ref, root_pos=body_pos[:, 0], body_pos=body_pos, body_vel=body_vel)
        w = smoothstep(tau / self.seconds)
        if w >= 1.0:
            return ref
        held_root = self.start_root.clone()
        held_root[:, :2] += offset
        root = held_root + (ref.root_pos - held_root) * w
        local = R.quat_slerp(self.start_local, ref.local_rot, torch.tensor(w))
        pos, rot = skeleton_fk(self.skeleton, root, local)
        held_vel = torch.zeros_like(ref.body_vel)
        held_vel[..., :2] = rate[:, None]
        return MotionState(
            root_pos=pos[:, 0], root_rot=rot[:, 0], body_pos=pos, body_rot=rot,
            body_vel=held_vel + (ref.body_vel - held_vel) * w, body_angvel=ref.body_angvel * w,
            local_rot=local, hinge_pos=local_rot_to_hinges(local), hinge_vel=ref.hinge_vel * w,
            contacts=ref.contacts, contacts_smooth=ref.contacts_smooth,
        )
