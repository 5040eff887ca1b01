"""The tracking task in the batched env, and the env's gymnasium VectorEnv, on small synthetic clips."""

import numpy as np
import pytest
import torch
from gymnasium.vector import AutoresetMode

from hetskills_runtime.motion.clip import MotionClip
from hetskills_runtime.motion.library import MotionLibrary
from hetskills_runtime.env.batched import EnvConfig
from hetskills_runtime.env.gym_env import SkillVectorEnv
from hetskills_runtime.env.sampling import FailureRateSampler
from hetskills_runtime.sim.model import SimModel
from skill_library.tracking.task import TrackingTaskConfig, make_tracking_env, tracking_error_parts


def tracking_env(library, num_envs, **task):
    return make_tracking_env(library, EnvConfig(num_envs=num_envs), TrackingTaskConfig(**task))


def start(env, clips, times):
    return env.reset(None, {"clip": torch.tensor(clips), "time": torch.tensor(times, dtype=torch.float64)})


def standing_clip(name="stand", seconds=1.5, fps=30.0, speed=0.0):
    n = int(seconds * fps) + 1
    rot = np.zeros((n, 24, 4), np.float32)
    rot[..., 0] = 1
    root = np.zeros((n, 3), np.float32)
    root[:, 2] = SimModel().standing_height
    root[:, 0] = speed * np.arange(n) / fps
    return MotionClip(fps, root, rot, name)


@pytest.fixture(scope="module")
def library():
    return MotionLibrary.from_clips([standing_clip("stand"), standing_clip("glide", 1.0, speed=2.0)])


def test_reset_puts_the_humanoid_on_its_reference(library):
    env = tracking_env(library, 2, init_height_offset=0.0)
    obs = start(env, [0, 1], [0.5, 0.2])
    assert obs.sizes() == env.observation_sizes == {"proprioception": 289, "goal": 2 * 576, "history": 69}
    assert obs.flat().shape == (2, 289 + 2 * 576 + 69)
    ref = env.task.reference()
    assert (env.readout.body_pos - ref.body_pos).abs().max() < 1e-4
    env.close()


def test_following_a_standing_reference_earns_near_full_reward(library):
    env = tracking_env(library, 2)
    start(env, [0, 0], [0.0, 0.0])
    rewards = []
    for _ in range(20):
        _, reward, terminated, truncated, info = env.step(env.task.reference(1).hinge_pos)
        assert not terminated.any() and not truncated.any()
        rewards.append(reward)
    assert torch.stack(rewards).mean() > 1.0  # of 1.2 at most
    assert set(info["reward_terms"]) == {"gp", "gr", "jv", "jav", "rh", "contact", "smooth", "energy"}


def test_straying_terminates_and_resets_in_the_same_step(library):
    env = tracking_env(library, 2, rsi_probability=0.0)
    start(env, [1, 0], [0.0, 0.0])
    # The humanoid stands still while the "glide" reference moves away at 2 m/s: > 0.5 m in ~8 steps.
    for step in range(15):
        obs, reward, terminated, truncated, info = env.step(torch.zeros(2, 69))
        if terminated[0]:
            break
    assert terminated[0] and not terminated[1] and 6 <= step <= 10
    assert "final_observation" in info and info["done_ids"].tolist() == [0]
    assert env.elapsed[0] == 0.0 and env.time[0] == 0.0  # restarted (no RSI) in the same call


def test_clip_end_truncates(library):
    env = tracking_env(library, 1)
    start(env, [0], [1.45])
    _, _, terminated, truncated, _ = env.step(env.task.reference(1).hinge_pos)
    _, _, terminated, truncated, _ = env.step(env.task.reference(1).hinge_pos)
    assert truncated.item() and not terminated.item()


def test_error_parts_separate_the_root_offset_from_the_pose():
    torch.manual_seed(0)
    ref = torch.randn(3, 24, 3)
    shift = torch.tensor([0.03, 0.04, -0.02])
    offset, relative = tracking_error_parts(ref + shift, ref)
    assert torch.allclose(offset, shift.expand(3, 3), atol=1e-6) and torch.allclose(relative, torch.zeros(3), atol=1e-6)
    bent = ref.clone()
    bent[:, 5] += torch.tensor([0.0, 0.0, 0.24])  # one body of 24 moved 0.24 m, the root kept
    offset, relative = tracking_error_parts(bent, ref)
    assert torch.allclose(offset, torch.zeros(3, 3)) and torch.allclose(relative, torch.full((3,), 0.01), atol=1e-6)


def test_failure_rate_sampler_prefers_failing_clips():
    sampler = FailureRateSampler(3, torch.Generator().manual_seed(0), decay=0.5, floor=0.01)
    for _ in range(8):
        sampler.update(torch.tensor([0, 1, 2]), torch.tensor([True, False, False]))
    p = sampler.probabilities()
    assert p[0] > 0.9 and torch.isclose(p.sum(), torch.tensor(1.0))
    assert (sampler.sample(200) == 0).float().mean() > 0.8


def test_vector_env_conforms(library):
    env = SkillVectorEnv(tracking_env(library, 3), autoreset_mode=AutoresetMode.SAME_STEP)
    obs, info = env.reset(seed=7)
    assert obs.dtype == np.float32 and env.observation_space.contains(obs)
    assert env.single_action_space.shape == (69,) and env.action_space.shape == (3, 69)
    actions = np.zeros((3, 69), np.float32)
    seen_final = False
    for _ in range(40):
        obs, reward, terminated, truncated, info = env.step(actions)
        assert obs.shape == (3, env.obs_dim) and reward.shape == (3,) and terminated.dtype == bool
        if "final_obs" in info:
            seen_final = True
            assert info["_final_obs"].dtype == bool and info["final_obs"].shape == obs.shape
    assert seen_final  # the gliding clip makes a standing humanoid fail, episodes end and restart
    again = SkillVectorEnv(tracking_env(library, 3), autoreset_mode=AutoresetMode.SAME_STEP)
    obs2, _ = again.reset(seed=7)
    np.testing.assert_array_equal(env.reset(seed=7)[0], obs2)
    env.close()
    again.close()


def test_a_dataset_share_keeps_every_group_drawn():
    groups = torch.tensor([0, 0, 0, 1])  # clip 3 is a group of its own and never fails
    sampler = FailureRateSampler(4, torch.Generator().manual_seed(0), floor=0.0, groups=groups, group_share=0.4)
    sampler.failure_rate = torch.tensor([1.0, 1.0, 1.0, 0.0])
    p = sampler.probabilities()
    torch.testing.assert_close(p, torch.tensor([0.6 / 3 + 0.4 / 6] * 3 + [0.4 / 2]))
    assert torch.isclose(p.sum(), torch.tensor(1.0))
    plain = FailureRateSampler(4, torch.Generator().manual_seed(0), floor=0.0)
    plain.failure_rate = sampler.failure_rate.clone()
    assert plain.probabilities()[3] == 0.0
    with pytest.raises(ValueError, match="group_share"):
        FailureRateSampler(4, torch.Generator(), groups=groups, group_share=1.5)


def test_a_focus_share_goes_to_the_focus_clips_by_failure_rate():
    focus = torch.tensor([False, False, True, True])
    sampler = FailureRateSampler(4, torch.Generator().manual_seed(0), floor=0.0, focus=focus, focus_share=0.5)
    sampler.failure_rate = torch.tensor([1.0, 1.0, 0.5, 0.0])
    p = sampler.probabilities()
    # 0.5 by failure rate over all four (rates sum to 2.5), 0.5 over the focus clips alone (only clip 2 fails)
    torch.testing.assert_close(p, torch.tensor([0.5 / 2.5, 0.5 / 2.5, 0.5 * 0.5 / 2.5 + 0.5, 0.0]))
    grouped = FailureRateSampler(4, torch.Generator(), floor=0.0, groups=torch.tensor([0, 0, 1, 1]), group_share=0.2,
                                 focus=focus, focus_share=0.5)
    grouped.failure_rate = sampler.failure_rate.clone()
    assert torch.isclose(grouped.probabilities().sum(), torch.tensor(1.0))
    with pytest.raises(ValueError, match=r"focus_share must be in \[0, 1 - group_share = 0.6\], got 0.7"):
        FailureRateSampler(4, torch.Generator(), groups=torch.tensor([0, 0, 1, 1]), group_share=0.4, focus=focus, focus_share=0.7)
    with pytest.raises(ValueError, match="no clip is in the focus"):
        FailureRateSampler(4, torch.Generator(), focus=torch.zeros(4, dtype=torch.bool), focus_share=0.3)
