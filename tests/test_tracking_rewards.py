"""Each tracking reward term on hand-made inputs."""

import math
from types import SimpleNamespace

import torch

from hetskills_runtime.character import rotations as R
from hetskills_runtime.sim.tasks import tracking_rewards as T


def test_position_term_uses_mean_squared_body_distance():
    pos = torch.zeros(2, 24, 3)
    ref = pos.clone()
    ref[1, :, 0] = 0.1  # every body 10 cm off
    r = T.reward_global_position(100.0, pos, ref)
    assert r[0] == 1.0 and math.isclose(r[1].item(), math.exp(-100 * 0.01), rel_tol=1e-5)


def test_rotation_term_uses_the_angle():
    rot = torch.zeros(1, 24, 4)
    rot[..., 0] = 1
    ref = R.quat_from_axis_and_angle(torch.tensor([1.0, 0, 0]).expand(1, 24, 3), torch.full((1, 24), 0.3))
    assert math.isclose(T.reward_global_rotation(5.0, rot, ref).item(), math.exp(-5 * 0.09), rel_tol=1e-5)


def test_velocity_height_and_penalties():
    v = torch.zeros(1, 24, 3)
    ref = torch.ones(1, 24, 3)
    assert math.isclose(T.reward_velocity(0.5, v, ref).item(), math.exp(-0.5 * 3), rel_tol=1e-5)
    assert math.isclose(T.reward_angular_velocity(0.1, v, ref).item(), math.exp(-0.1 * 3), rel_tol=1e-5)
    assert math.isclose(T.reward_root_height(100.0, torch.tensor([0.9]), torch.tensor([1.0])).item(), math.exp(-1.0), rel_tol=1e-5)
    assert T.penalty_contact_mismatch(torch.tensor([[True, False]]), torch.tensor([[0.5, 0.0]])).item() == 0.25
    assert T.penalty_action_smoothness(torch.ones(1, 69), torch.zeros(1, 69)).item() == 69.0


def test_total_weights_and_energy_clip():
    cfg = T.TrackingRewardConfig()
    n = 2
    rot = torch.zeros(n, 24, 4)
    rot[..., 0] = 1
    zeros = torch.zeros(n, 24, 3)
    sim = SimpleNamespace(body_pos=zeros, body_rot=rot, body_vel=zeros, body_angvel=zeros, joint_power=torch.tensor([0.0, 1e6]))
    ref = SimpleNamespace(body_pos=zeros, body_rot=rot, body_vel=zeros, body_angvel=zeros)
    total, terms = T.tracking_reward(cfg, sim, ref, torch.ones(n, 2, dtype=torch.bool), torch.ones(n, 2), torch.zeros(n, 69), torch.zeros(n, 69))
    assert math.isclose(total[0].item(), 0.5 + 0.3 + 0.1 + 0.1 + 0.2, rel_tol=1e-6)
    assert terms["energy"][1].item() == -0.5  # -1e-5 * 1e6 = -10, clipped
    assert math.isclose(total[1].item(), 1.2 - 0.5, rel_tol=1e-6)
