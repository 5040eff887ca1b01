"""The blend of a tracking unit's reference from the character's own state into its clip."""

import math

import pytest
import torch
from pydantic import ValidationError

from hetskills_runtime.character.kinematics import hinges_to_local_rot, skeleton_fk
from hetskills_runtime.character.skeleton import NUM_DOFS, smpl_skeleton
from hetskills_runtime.motion.library import MotionState
from hetskills_runtime.program.builder import from_previous, program, schedule_complete, seq, spawn, tracking
from hetskills_runtime.program.conditions import TrackingCondition
from hetskills_runtime.program.transition import Transition, local_rotations
from hetskills_runtime.sim.backend import HumanoidState
from hetskills_runtime.sim.mujoco_backend import MujocoBackend
from hetskills_runtime.sim.model import SimModel


def _pose(hinges: torch.Tensor, root: torch.Tensor) -> MotionState:
    """A reference state of the SMPL skeleton with these hinge angles (B, 69) and root positions (B, 3)."""
    b = hinges.shape[0]
    local = hinges_to_local_rot(hinges)
    pos, rot = skeleton_fk(smpl_skeleton(), root, local)
    zeros = torch.zeros(b, 24, 3)
    return MotionState(pos[:, 0], rot[:, 0], pos, rot, zeros.clone(), zeros.clone(), local, hinges, torch.zeros(b, NUM_DOFS),
                       torch.ones(b, 2), torch.ones(b, 2))


def _bone_lengths(pos: torch.Tensor) -> torch.Tensor:
    parents = smpl_skeleton().parents
    return torch.stack([(pos[:, i] - pos[:, int(parents[i])]).norm(dim=-1) for i in range(1, 24)], -1)


@pytest.fixture()
def poses():
    g = torch.Generator().manual_seed(0)
    start = _pose(0.3 * torch.randn(3, NUM_DOFS, generator=g), torch.tensor([[0.0, 0.0, 0.9]] * 3))
    clip = _pose(0.3 * torch.randn(3, NUM_DOFS, generator=g), torch.tensor([[0.1, -0.2, 0.85]] * 3))
    vel = torch.zeros(3, 24, 3)
    vel[:, :, 0] = torch.tensor([1.2, 0.0, -0.5])[:, None]
    start.body_vel = vel
    return start, clip


def test_local_rotations_invert_forward_kinematics(poses):
    start, _ = poses
    assert torch.allclose(local_rotations(start.body_rot, smpl_skeleton().parents).abs(), start.local_rot.abs(), atol=1e-5)


def test_sim_humanoid_has_the_skeleton_offsets():
    """The blend rebuilds poses with the SMPL skeleton's offsets; they must be the simulated body's."""
    model = SimModel()
    sim = MujocoBackend(model, 1)
    hinges = 0.4 * torch.randn(1, NUM_DOFS, generator=torch.Generator().manual_seed(1))
    rot = torch.tensor([[math.cos(0.3), 0.0, 0.0, math.sin(0.3)]])
    r = sim.reset(torch.tensor([0]), HumanoidState(torch.tensor([[0.5, 0.2, 1.0]]), rot, torch.zeros(1, 3), torch.zeros(1, 3),
                                                  hinges, torch.zeros(1, NUM_DOFS)))
    local = local_rotations(r.body_rot, smpl_skeleton().parents)
    pos, _ = skeleton_fk(smpl_skeleton(), r.body_pos[:, 0], local)
    assert (pos - r.body_pos).norm(dim=-1).max() < 1e-4


def test_starts_at_the_character_and_ends_on_the_moved_clip(poses):
    start, clip = poses
    t = Transition.from_character(start.body_pos, start.body_rot, start.body_vel, clip, seconds=0.8)
    first = t.apply(clip, 0.0)
    assert torch.allclose(first.body_pos, start.body_pos, atol=1e-5)
    assert torch.allclose(first.body_vel[:, 0, 0], torch.tensor([1.2, 0.0, -0.5]), atol=1e-6)
    later = t.apply(clip, 2.0)  # past the blend: the clip, carried on by the damped start velocity
    carried = 1.2 * 0.4 * (1 - math.exp(-2.0 / 0.4))
    assert torch.allclose(later.body_pos[0, :, 0] - clip.body_pos[0, :, 0], torch.full((24,), carried), atol=1e-5)
    assert torch.allclose(later.body_pos[1], clip.body_pos[1], atol=1e-6)  # a character at rest: the clip itself
    assert torch.equal(later.body_rot, clip.body_rot)


def test_midway_pose_keeps_the_bones_and_moves_monotonically(poses):
    start, clip = poses
    t = Transition.from_character(start.body_pos, start.body_rot, start.body_vel, clip, seconds=0.8)
    lengths = _bone_lengths(start.body_pos)
    errors = []
    for tau in (0.0, 0.2, 0.4, 0.6, 0.8):
        ref = t.apply(clip, tau)
        assert torch.allclose(_bone_lengths(ref.body_pos), lengths, atol=1e-5)
        target = t.apply(clip, 10.0)
        errors.append(float((ref.body_pos[1] - target.body_pos[1]).norm(dim=-1).mean()))
    assert errors[-1] < 1e-5 and all(a > b for a, b in zip(errors, errors[1:]))


def test_blend_in_field():
    assert TrackingCondition(clip="a").blend_in == 0.0
    assert TrackingCondition(clip="a", blend_in=0).blend_in == 0
    with pytest.raises(ValidationError, match="blend_in"):
        TrackingCondition(clip="a", blend_in=-0.1)
    prog = program("p", units=seq(tracking("a", init=spawn(), until=schedule_complete()),
                                  tracking("b", init=from_previous(), blend_in=0.3, until=schedule_complete())))
    assert prog.units[1].condition.blend_in == 0.3
    with pytest.raises(ValueError, match="blend_in must be > 0"):
        Transition.from_character(torch.zeros(1, 24, 3), torch.zeros(1, 24, 4), torch.zeros(1, 24, 3), None, 0.0)
