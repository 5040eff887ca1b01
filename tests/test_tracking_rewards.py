"""Each tracking reward term on hand-made inputs; the config keyed by term name, and the upgrade of
the old flat (w_gp, k_gp, ...) form that saved checkpoints hold."""

import math
from dataclasses import asdict
from types import SimpleNamespace

import pytest
import torch

from hetskills_runtime.character import rotations as R
from skill_library.tracking import rewards as T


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


OLD_DEFAULT = {  # TrackingRewardConfig's fields before the weights were keyed by term name (saved checkpoints hold this)
    "w_gp": 0.5, "w_gr": 0.3, "w_jv": 0.1, "w_jav": 0.1, "w_rh": 0.2,
    "k_gp": 100.0, "k_gr": 5.0, "k_jv": 0.5, "k_jav": 0.1, "k_rh": 100.0,
    "w_contact": -0.1, "w_smooth": -0.02, "w_energy": -1e-05, "energy_floor": -0.5, "contact_window": 7,
}


def test_config_keys_the_weights_by_term_name():
    cfg = T.TrackingRewardConfig()
    assert tuple(cfg.scales) == T.TERM_NAMES and tuple(cfg.coefficients) == T.EXP_TERM_NAMES == T.TERM_NAMES[:5]
    assert cfg.scales == {"gp": 0.5, "gr": 0.3, "jv": 0.1, "jav": 0.1, "rh": 0.2, "contact": -0.1, "smooth": -0.02, "energy": -1e-5}
    assert cfg.coefficients == {"gp": 100.0, "gr": 5.0, "jv": 0.5, "jav": 0.1, "rh": 100.0}
    assert (cfg.energy_floor, cfg.contact_window) == (-0.5, 7)
    assert T.TrackingRewardConfig().scales is not cfg.scales  # no shared default dict


def test_config_fills_missing_names_and_rejects_unknown_ones():
    given = {"gp": 0.6}
    cfg = T.TrackingRewardConfig(scales=given, coefficients={"rh": 50})
    assert cfg.scales == {**T.DEFAULT_SCALES, "gp": 0.6} and tuple(cfg.scales) == T.TERM_NAMES
    assert cfg.coefficients == {**T.DEFAULT_COEFFICIENTS, "rh": 50.0} and isinstance(cfg.coefficients["rh"], float)
    assert given == {"gp": 0.6}  # the caller's dict is not changed
    with pytest.raises(ValueError, match=r"scales: unknown term name\(s\) pos.*known: gp, gr, jv, jav, rh, contact, smooth, energy"):
        T.TrackingRewardConfig(scales={"pos": 1.0})
    with pytest.raises(ValueError, match=r"coefficients: unknown term name\(s\) contact.*known: gp, gr, jv, jav, rh$"):
        T.TrackingRewardConfig(coefficients={"contact": 1.0})  # a penalty has no exp coefficient


def test_a_yaml_can_override_one_scale():
    from hetskills_runtime.config import from_dict

    cfg = from_dict(T.TrackingRewardConfig, {"scales": {"gp": 0.6}}, where="reward")
    assert cfg.scales == {**T.DEFAULT_SCALES, "gp": 0.6} and cfg.coefficients == dict(T.DEFAULT_COEFFICIENTS)


def test_upgrade_translates_the_old_default_dict():
    new = T.upgrade_reward_config(OLD_DEFAULT)
    assert new == asdict(T.TrackingRewardConfig())
    assert T.TrackingRewardConfig(**new) == T.TrackingRewardConfig()
    assert OLD_DEFAULT["w_gp"] == 0.5 and "scales" not in OLD_DEFAULT  # the input is not changed
    assert T.upgrade_reward_config(new) == new  # a new-form dict comes back unchanged
    partial = {"scales": {"gp": 0.6}}
    assert T.upgrade_reward_config(partial) == partial
    assert T.upgrade_reward_config({"w_energy": -2e-5, "k_rh": 50.0}) == {"scales": {"energy": -2e-5}, "coefficients": {"rh": 50.0}}
    with pytest.raises(ValueError, match="w_gp and scales.gp"):
        T.upgrade_reward_config({"w_gp": 0.5, "scales": {"gp": 0.6}})


def test_old_form_weights_give_the_same_rewards():
    old = {**OLD_DEFAULT, "w_gp": 0.7, "k_gr": 3.0, "w_energy": -3e-5, "energy_floor": -0.2}
    cfg = T.TrackingRewardConfig(**T.upgrade_reward_config(old))
    assert cfg.scales["gp"] == 0.7 and cfg.coefficients["gr"] == 3.0 and cfg.scales["energy"] == -3e-5 and cfg.energy_floor == -0.2
    g = torch.Generator().manual_seed(2)
    n = 5
    rot = R.quat_normalize(torch.randn(n, 24, 4, generator=g))
    pos = torch.randn(n, 24, 3, generator=g)
    sim = SimpleNamespace(body_pos=pos, body_rot=rot, body_vel=pos, body_angvel=pos, joint_power=torch.linspace(0, 2e4, n))
    ref = SimpleNamespace(body_pos=pos + 0.05, body_rot=R.quat_normalize(rot + 0.1), body_vel=pos * 0.9, body_angvel=pos * 1.1)
    args = (sim, ref, torch.rand(n, 2, generator=g) < 0.5, torch.rand(n, 2, generator=g), torch.randn(n, 69, generator=g), torch.zeros(n, 69))
    total, terms = T.tracking_reward(cfg, *args)
    assert tuple(terms) == T.TERM_NAMES
    _, base = T.tracking_reward(T.TrackingRewardConfig(), *args)
    torch.testing.assert_close(terms["gp"], 1.4 * base["gp"], rtol=1e-6, atol=0)
    assert torch.equal(terms["jv"], base["jv"]) and torch.equal(terms["contact"], base["contact"])
    assert not torch.allclose(terms["gr"], base["gr"])
    assert torch.equal(terms["energy"], (-3e-5 * sim.joint_power).clamp_min(-0.2)) and terms["energy"].min() == -0.2
