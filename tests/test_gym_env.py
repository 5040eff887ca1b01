"""The gymnasium VectorEnv adapter: autoreset modes, gymnasium's vector wrappers and a
CleanRL-shaped PPO loop on it (the conformance check for outside RL code)."""

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium.vector import AutoresetMode
from torch import nn
from torch.distributions import Normal
from trainer_fixtures import still_library

from hetskills_runtime.motion.clip import MotionClip
from hetskills_runtime.motion.library import MotionLibrary
from hetskills_runtime.env.batched import EnvConfig
from hetskills_runtime.env.gym_env import SkillVectorEnv
from hetskills_runtime.sim.model import SimModel
from skill_library.tracking.task import make_tracking_env

N = 3


def _clip(name: str, seconds: float, speed: float) -> MotionClip:
    """A standing pose whose root moves forward at ``speed`` m/s (30 fps)."""
    n = int(seconds * 30) + 1
    rot = np.zeros((n, 24, 4), np.float32)
    rot[..., 0] = 1
    root = np.zeros((n, 3), np.float32)
    root[:, 2] = SimModel().standing_height
    root[:, 0] = speed * np.arange(n) / 30
    return MotionClip(30.0, root, rot, name)


@pytest.fixture(scope="module")
def library() -> MotionLibrary:
    """Standing (episodes end by truncation) and gliding (a standing humanoid is left behind:
    early termination)."""
    return MotionLibrary.from_clips([_clip("stand", 0.5, 0.0), _clip("glide", 1.0, 2.0)])


def _zeros() -> np.ndarray:
    return np.zeros((N, 69), np.float32)


def test_autoreset_mode_defaults_to_next_step(library):
    env = SkillVectorEnv(make_tracking_env(library, EnvConfig(num_envs=N)))
    same = SkillVectorEnv(make_tracking_env(library, EnvConfig(num_envs=N)), autoreset_mode="SameStep")
    assert env.metadata["autoreset_mode"] is AutoresetMode.NEXT_STEP is env.autoreset_mode
    assert same.metadata["autoreset_mode"] is AutoresetMode.SAME_STEP
    assert SkillVectorEnv.metadata["autoreset_mode"] is AutoresetMode.NEXT_STEP  # the class is untouched
    with pytest.raises(ValueError, match="NEXT_STEP or SAME_STEP"):
        SkillVectorEnv(make_tracking_env(library, EnvConfig(num_envs=N)), autoreset_mode=AutoresetMode.DISABLED)
    env.close()
    same.close()


def test_next_step_ends_then_resets_like_same_step(library):
    """Same seed, same actions: NEXT_STEP's ending step gives SAME_STEP's final observation,
    its next step SAME_STEP's first observation of the new episode (reward 0, no flags),
    whatever the actions of the restarting environments."""
    nxt = SkillVectorEnv(make_tracking_env(library, EnvConfig(num_envs=N)))
    same = SkillVectorEnv(make_tracking_env(library, EnvConfig(num_envs=N)), autoreset_mode=AutoresetMode.SAME_STEP)
    np.testing.assert_array_equal(nxt.reset(seed=3)[0], same.reset(seed=3)[0])
    for _ in range(60):
        obs, reward, terminated, truncated, info = nxt.step(_zeros())
        s_obs, s_reward, s_terminated, s_truncated, s_info = same.step(_zeros())
        np.testing.assert_array_equal(terminated, s_terminated)
        np.testing.assert_array_equal(truncated, s_truncated)
        np.testing.assert_allclose(reward, s_reward, atol=1e-5)
        done = terminated | truncated
        if done.any():
            break
        np.testing.assert_allclose(obs, s_obs, atol=1e-5)
    assert done.any() and "final_obs" not in info
    np.testing.assert_allclose(obs[done], s_info["final_obs"][done], atol=1e-5)
    np.testing.assert_allclose(obs[~done], s_obs[~done], atol=1e-5)
    new_clips = same.env.episode["clip"].numpy().copy()

    actions = _zeros()
    actions[done] = np.nan  # ignored: these environments only restart
    obs, reward, terminated, truncated, info = nxt.step(actions)
    np.testing.assert_allclose(obs[done], s_obs[done], atol=1e-5)
    assert (reward[done] == 0).all() and not terminated[done].any() and not truncated[done].any()
    assert not info["faulted"].any() and (info["clip"][done] == new_clips[done]).all()
    s_obs, s_reward, *_ = same.step(_zeros())
    running = ~done & ~terminated & ~truncated  # an episode ending here has different obs in the two modes
    np.testing.assert_allclose(obs[running], s_obs[running], atol=1e-5)
    np.testing.assert_allclose(reward[~done], s_reward[~done], atol=1e-5)
    obs, reward, *_ = nxt.step(_zeros())  # the new episodes run on
    assert (reward[done] > 0).all() and np.isfinite(obs).all()
    nxt.close()
    same.close()


def test_gymnasium_vector_wrappers_accept_it(library):
    """CleanRL's wrapper stack; RecordEpisodeStatistics counts exactly the steps of each
    episode (the reset steps belong to none)."""
    env = SkillVectorEnv(make_tracking_env(library, EnvConfig(num_envs=N)))
    wrapped = gym.wrappers.vector.ClipAction(env)
    wrapped = gym.wrappers.vector.NormalizeObservation(wrapped)
    wrapped = gym.wrappers.vector.NormalizeReward(wrapped, gamma=0.99)
    wrapped = gym.wrappers.vector.RecordEpisodeStatistics(wrapped)
    wrapped.reset(seed=0)
    lengths, resetting, episodes = np.zeros(N, int), np.zeros(N, bool), 0
    for step in range(40):
        obs, reward, terminated, truncated, info = wrapped.step(np.full((N, 69), 1e3 if step == 0 else 0, np.float32))
        if step == 0:
            assert env.env.prev_action.max() <= env.single_action_space.high.max()  # clipped
        assert np.isfinite(obs).all() and np.isfinite(reward).all()
        lengths = np.where(resetting, 0, lengths + 1)
        resetting = terminated | truncated
        if resetting.any():
            np.testing.assert_array_equal(info["episode"]["l"][resetting], lengths[resetting])
            episodes += resetting.sum()
    assert episodes >= N
    wrapped.close()


class _Agent(nn.Module):
    """CleanRL's continuous-action agent, shrunk: a critic and a Gaussian actor."""

    def __init__(self, obs_dim: int, act_dim: int, hidden: int = 16):
        super().__init__()
        self.critic = nn.Sequential(nn.Linear(obs_dim, hidden), nn.Tanh(), nn.Linear(hidden, 1))
        self.actor_mean = nn.Sequential(nn.Linear(obs_dim, hidden), nn.Tanh(), nn.Linear(hidden, act_dim))
        self.actor_logstd = nn.Parameter(torch.full((1, act_dim), -1.0))

    def get_value(self, x: torch.Tensor) -> torch.Tensor:
        return self.critic(x)

    def get_action_and_value(self, x: torch.Tensor, action: torch.Tensor | None = None):
        mean = self.actor_mean(x)
        probs = Normal(mean, self.actor_logstd.expand_as(mean).exp())
        if action is None:
            action = probs.sample()
        return action, probs.log_prob(action).sum(1), probs.entropy().sum(1), self.critic(x)


def _cleanrl_envs(num_envs: int) -> gym.vector.VectorEnv:
    """ppo_continuous_action.py's wrappers, on the vector env instead of per environment."""
    envs = SkillVectorEnv(make_tracking_env(still_library(7), EnvConfig(num_envs=num_envs)))
    envs = gym.wrappers.vector.RecordEpisodeStatistics(envs)
    envs = gym.wrappers.vector.ClipAction(envs)
    envs = gym.wrappers.vector.NormalizeObservation(envs)
    envs = gym.wrappers.vector.TransformObservation(envs, lambda obs: np.clip(obs, -10, 10))
    envs = gym.wrappers.vector.NormalizeReward(envs, gamma=0.99)
    return gym.wrappers.vector.TransformReward(envs, lambda reward: np.clip(reward, -10, 10))


def _ppo_update(agent, optimizer, batch: dict, minibatches: int, clip_coef: float = 0.2) -> list[float]:
    """One epoch of CleanRL's clipped PPO update; the losses of each minibatch."""
    size = len(batch["obs"])
    losses = []
    for mb in np.array_split(np.random.default_rng(0).permutation(size), minibatches):
        _, logprob, entropy, value = agent.get_action_and_value(batch["obs"][mb], batch["actions"][mb])
        ratio = (logprob - batch["logprobs"][mb]).exp()
        adv = batch["advantages"][mb]
        adv = (adv - adv.mean()) / (adv.std() + 1e-8)
        pg_loss = torch.max(-adv * ratio, -adv * ratio.clamp(1 - clip_coef, 1 + clip_coef)).mean()
        v_loss = 0.5 * ((value.flatten() - batch["returns"][mb]) ** 2).mean()
        loss = pg_loss - 0.01 * entropy.mean() + 0.5 * v_loss
        optimizer.zero_grad()
        loss.backward()
        nn.utils.clip_grad_norm_(agent.parameters(), 0.5)
        optimizer.step()
        losses.append(loss.item())
    return losses


def _gae(rewards, values, dones, next_value, next_done, gamma: float = 0.99, lam: float = 0.95):
    """CleanRL's generalized advantage estimate over a (T, N) rollout."""
    advantages = torch.zeros_like(rewards)
    last = torch.zeros_like(next_value)
    for t in reversed(range(len(rewards))):
        nonterminal = 1.0 - (next_done if t == len(rewards) - 1 else dones[t + 1])
        value_next = next_value if t == len(rewards) - 1 else values[t + 1]
        delta = rewards[t] + gamma * value_next * nonterminal - values[t]
        advantages[t] = last = delta + gamma * lam * nonterminal * last
    return advantages, advantages + values


def test_cleanrl_ppo_loop_runs():
    """A few iterations of ppo_continuous_action.py's loop: no error, finite losses, episodes recorded."""
    torch.manual_seed(0)
    num_envs, num_steps = 4, 8
    envs = _cleanrl_envs(num_envs)
    obs_dim, act_dim = envs.single_observation_space.shape[0], envs.single_action_space.shape[0]
    agent = _Agent(obs_dim, act_dim)
    optimizer = torch.optim.Adam(agent.parameters(), lr=3e-4, eps=1e-5)
    next_obs = torch.tensor(envs.reset(seed=1)[0])
    next_done = torch.zeros(num_envs)
    losses, returns = [], []
    for _ in range(3):
        roll = {k: [] for k in ("obs", "actions", "logprobs", "rewards", "dones", "values")}
        for _ in range(num_steps):
            with torch.no_grad():
                action, logprob, _, value = agent.get_action_and_value(next_obs)
            obs, reward, terminated, truncated, info = envs.step(action.numpy())
            for key, item in zip(roll, (next_obs, action, logprob, torch.tensor(reward, dtype=torch.float32), next_done, value.flatten())):
                roll[key].append(item)
            next_obs, next_done = torch.tensor(obs), torch.tensor(terminated | truncated, dtype=torch.float32)
            if "episode" in info:
                returns.extend(info["episode"]["r"][info["_episode"]].tolist())
        rollout = {k: torch.stack(v) for k, v in roll.items()}
        with torch.no_grad():
            advantages, rets = _gae(rollout["rewards"], rollout["values"], rollout["dones"], agent.get_value(next_obs).flatten(), next_done)
        batch = {"obs": rollout["obs"].reshape(-1, obs_dim), "actions": rollout["actions"].reshape(-1, act_dim),
                 "logprobs": rollout["logprobs"].reshape(-1), "advantages": advantages.reshape(-1), "returns": rets.reshape(-1)}
        losses += _ppo_update(agent, optimizer, batch, minibatches=2)
    assert len(losses) == 6 and np.isfinite(losses).all()
    assert returns and np.isfinite(returns).all()  # the 0.2 s clip ends episodes within the loop
    envs.close()


def test_discarded_episode_ends_leave_the_clip_sampler_alone(library):
    """A restarting environment whose discarded step ended: only the other ends update failure rates."""
    env = SkillVectorEnv(make_tracking_env(library, EnvConfig(num_envs=N)))
    env.reset(seed=0)
    sampler = env.env.task.sampler
    before = env.env.task.state_dict()
    info = {"done_ids": torch.tensor([0, 2]), "clip": torch.tensor([1, 0, 1])}
    terminated = torch.tensor([True, False, True])
    sampler.update(info["clip"][info["done_ids"]], terminated[info["done_ids"]])
    env._undo_task_updates(before, info, terminated, torch.tensor([2]))
    sampler = env.env.task.sampler
    expected = before["sampler"]["failure_rate"].clone()
    expected[1] = sampler.decay * expected[1] + (1 - sampler.decay)  # env 0's failed clip 1, once
    torch.testing.assert_close(sampler.failure_rate, expected)
    env.close()
