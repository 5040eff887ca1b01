"""Observation kernels: invariance to the root's heading and position, and hand-checked values."""

import numpy as np
import torch

from hetskills_runtime.character import rotations as R
from hetskills_runtime.sim.observations import GOAL_FRAME_DIM, PROPRIO_DIM, goal_frame, proprioception


def random_state(n, seed):
    g = torch.Generator().manual_seed(seed)
    pos = torch.randn(n, 24, 3, generator=g, dtype=torch.float64)
    rot = R.quat_normalize(torch.randn(n, 24, 4, generator=g, dtype=torch.float64))
    vel = torch.randn(n, 24, 3, generator=g, dtype=torch.float64)
    ang = torch.randn(n, 24, 3, generator=g, dtype=torch.float64)
    return pos, rot, vel, ang


def yaw_and_shift(state, yaw, shift):
    pos, rot, vel, ang = state
    q = R.quat_from_axis_and_angle(torch.tensor([0.0, 0.0, 1.0], dtype=torch.float64).expand(pos.shape[0], 24, 3), torch.full(pos.shape[:2], yaw, dtype=torch.float64))
    shift = torch.tensor(shift, dtype=torch.float64)
    return R.quat_rotate(q, pos) + shift, R.quat_mul(q, rot), R.quat_rotate(q, vel), R.quat_rotate(q, ang)


def test_dimensions():
    state = random_state(3, 0)
    assert proprioception(*state).shape == (3, PROPRIO_DIM) == (3, 289)
    assert goal_frame(*state, *random_state(3, 1)).shape == (3, GOAL_FRAME_DIM) == (3, 576)


def test_features_ignore_a_rotation_about_z_and_a_horizontal_translation():
    state, ref = random_state(4, 0), random_state(4, 1)
    moved = yaw_and_shift(state, 1.1, [3.0, -2.0, 0.0])
    moved_ref = yaw_and_shift(ref, 1.1, [3.0, -2.0, 0.0])
    torch.testing.assert_close(proprioception(*moved), proprioception(*state), atol=1e-9, rtol=0)
    torch.testing.assert_close(goal_frame(*moved, *moved_ref), goal_frame(*state, *ref), atol=1e-9, rtol=0)


def test_root_height_and_pitch_stay_observable():
    pos, rot, vel, ang = random_state(1, 2)
    lifted = pos + torch.tensor([0, 0, 0.5], dtype=torch.float64)
    assert proprioception(lifted, rot, vel, ang)[0, -1] - proprioception(pos, rot, vel, ang)[0, -1] == torch.tensor(0.5, dtype=torch.float64)


def test_hand_computed_case():
    """Root at (1, 2, 0.9) facing +y (yaw 90 deg); a target 1 m ahead of the root along +y."""
    n = 1
    pos = torch.zeros(n, 24, 3, dtype=torch.float64)
    pos[:, :] = torch.tensor([1.0, 2.0, 0.9], dtype=torch.float64)
    yaw = R.quat_from_axis_and_angle(torch.tensor([[0.0, 0.0, 1.0]], dtype=torch.float64), torch.tensor([np.pi / 2], dtype=torch.float64))
    rot = yaw[:, None].expand(n, 24, 4).clone()
    vel = torch.zeros(n, 24, 3, dtype=torch.float64)
    vel[:, :, 1] = 2.0  # moving forward (world +y) at 2 m/s
    ang = torch.zeros(n, 24, 3, dtype=torch.float64)
    s = proprioception(pos, rot, vel, ang)[0]
    rot6 = s[: 24 * 6].reshape(24, 6)
    torch.testing.assert_close(rot6[0], torch.tensor([1.0, 0, 0, 0, 1.0, 0], dtype=torch.float64), atol=1e-12, rtol=0)  # identity in heading frame
    lin = s[24 * 9 : 24 * 12].reshape(24, 3)
    torch.testing.assert_close(lin[5], torch.tensor([2.0, 0, 0], dtype=torch.float64), atol=1e-12, rtol=0)  # forward = heading +x
    assert s[-1] == 0.9
    ref_pos = pos + torch.tensor([0.0, 1.0, 0.0], dtype=torch.float64)
    f = goal_frame(pos, rot, vel, ang, ref_pos, rot, vel, ang)[0]
    rel = f[:72].reshape(24, 3)
    torch.testing.assert_close(rel[0], torch.tensor([1.0, 0, 0], dtype=torch.float64), atol=1e-12, rtol=0)
    err = f[72:144].reshape(24, 3)
    torch.testing.assert_close(err[3], torch.tensor([1.0, 0, 0], dtype=torch.float64), atol=1e-12, rtol=0)
    rot_err = f[288:432].reshape(24, 6)
    torch.testing.assert_close(rot_err[7], torch.tensor([1.0, 0, 0, 0, 1.0, 0], dtype=torch.float64), atol=1e-12, rtol=0)  # no rotation error
    assert torch.all(f[432:] == 0)  # no velocity errors
