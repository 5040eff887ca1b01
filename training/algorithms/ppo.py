"""PPO: rollout storage, GAE, clipped surrogate, value loss, minibatch epochs.

Exploration is a fixed diagonal Gaussian on the action (log std ``action_log_std``); the
policy's latents stay deterministic. The policy loss adds regularisers on the latents
(:mod:`.regularisers`); by default stage 1's ``L_mr`` and ``L_ar``, weighted by the
config's ``lambda_mr`` and ``lambda_ar``.

:class:`PPO` is the algorithm in rsl_rl's shape, driven by the runner::

    action = ppo.act(obs)
    obs, reward, terminated, truncated, info = env.step(action)
    ppo.process_env_step(reward, terminated, truncated, info)
    ...
    ppo.compute_returns(obs); stats = ppo.update()

Observations are the env's named groups (:class:`~hetskills_runtime.env.observation.Observation`);
the storage keeps each group apart, and the policy and critic read them by name.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import torch
import torch.distributed as dist
from torch import Tensor, nn

from torch.nn.parallel import DistributedDataParallel

from .regularisers import LatentBatch, Regulariser, add_regularisers, latent_regularisers
from .storage import ObservationBuffer, select


@dataclass
class PPOConfig:
    steps_per_env: int = 32
    epochs: int = 5
    minibatches: int = 4
    gamma: float = 0.99
    gae_lambda: float = 0.95
    clip: float = 0.2
    max_grad_norm: float = 1.0
    policy_lr: float = 2e-5
    critic_lr: float = 1e-4
    action_log_std: float = -2.9
    lambda_mr: float = 1e-3
    lambda_ar: float = 5e-3
    ar_phi: float = 0.99
    # None = the paper's fixed Adam rate. rsl_rl's adaptive schedule (a float target) collapses to its 1e-6 floor
    # with a fixed log std of -2.9: over 69 action dimensions a tiny mean shift already exceeds a KL of 0.01.
    desired_kl: float | None = None


def gaussian_log_prob(actions: Tensor, mean: Tensor, log_std: float) -> Tensor:
    var = math.exp(2 * log_std)
    return (-((actions - mean) ** 2) / (2 * var) - log_std - 0.5 * math.log(2 * math.pi)).sum(-1)


def clipped_surrogate_loss(log_prob: Tensor, old_log_prob: Tensor, advantages: Tensor, clip: float) -> tuple[Tensor, Tensor]:
    """PPO's ``-E[min(r A, clip(r, 1-eps, 1+eps) A)]`` and the ratio ``r``."""
    ratio = torch.exp(log_prob - old_log_prob)
    surrogate = torch.min(ratio * advantages, ratio.clamp(1 - clip, 1 + clip) * advantages)
    return -surrogate.mean(), ratio


def value_loss(values: Tensor, returns: Tensor) -> Tensor:
    return ((values - returns) ** 2).mean()


def generalized_advantages(rewards: Tensor, dones: Tensor, values: Tensor, last_values: Tensor, gamma: float, lam: float) -> Tensor:
    """(T, N) GAE(lambda) advantages of a rollout: ``rewards``, ``dones`` (1.0 where the episode ended at that step)
    and ``values`` (T, N), ``last_values`` (N,) the values of the states after the last step."""
    advantages = torch.zeros_like(values)
    advantage = torch.zeros_like(last_values)
    for t in reversed(range(len(values))):
        next_values = last_values if t == len(values) - 1 else values[t + 1]
        not_done = 1.0 - dones[t]
        delta = rewards[t] + gamma * next_values * not_done - values[t]
        advantage = delta + gamma * lam * not_done * advantage
        advantages[t] = advantage
    return advantages


class RolloutStorage:
    """T steps of N environments; ``obs_sizes`` names the observation groups (or one int: a flat ``obs``).

    ``policy_inputs`` (name -> size): per-step tensors the policy computed while acting and takes again, as keyword
    arguments, in the update, so that nothing fixed during the rollout is recomputed per minibatch (stage 4's frozen
    language-prior candidates)."""

    def __init__(self, steps: int, num_envs: int, obs_sizes: dict[str, int] | int, action_dim: int, latent_dim: int,
                 policy_inputs: dict[str, int] | None = None):
        self.steps, self.num_envs = steps, num_envs
        self.policy_inputs = {k: torch.zeros(steps, num_envs, size) for k, size in (policy_inputs or {}).items()}
        self.observations = ObservationBuffer(steps, num_envs, obs_sizes)
        self.actions = torch.zeros(steps, num_envs, action_dim)
        self.log_probs = torch.zeros(steps, num_envs)
        self.values = torch.zeros(steps, num_envs)
        self.rewards = torch.zeros(steps, num_envs)
        self.dones = torch.zeros(steps, num_envs)  # episode ended after this step
        self.prev_latents = torch.zeros(steps, num_envs, latent_dim)  # z at t-1 (all parts, concatenated)
        self.has_prev = torch.zeros(steps, num_envs)  # 0 on an episode's first step
        self.returns = torch.zeros(steps, num_envs)
        self.advantages = torch.zeros(steps, num_envs)
        self.step = 0

    def add(self, obs, actions, log_probs, values, rewards, dones, prev_latents, has_prev, policy_inputs=None) -> None:
        given = policy_inputs or {}
        if set(given) != set(self.policy_inputs):
            raise KeyError(f"policy inputs {sorted(given)} given, the storage keeps {sorted(self.policy_inputs)}")
        t = self.step
        self.observations.put(t, obs)
        for name, value in given.items():
            self.policy_inputs[name][t] = value
        self.actions[t], self.log_probs[t], self.values[t] = actions, log_probs, values
        self.rewards[t], self.dones[t], self.prev_latents[t], self.has_prev[t] = rewards, dones, prev_latents, has_prev
        self.step += 1

    @property
    def obs(self):
        """The stored observations, (T, N, ...): a tensor for a flat obs, else an Observation of groups."""
        return self.observations.stored()

    def flat_observations(self):
        """Every stored observation, (T * N, ...), in the form the policy takes."""
        return self.observations.flattened()

    def compute_returns(self, last_values: Tensor, gamma: float, lam: float) -> None:
        self.advantages = generalized_advantages(self.rewards, self.dones, self.values, last_values, gamma, lam)
        self.returns = self.advantages + self.values
        self.step = 0

    def minibatches(self, count: int, generator: torch.Generator):
        total = self.steps * self.num_envs
        order = torch.randperm(total, generator=generator)
        adv = self.advantages.flatten()
        adv = (adv - adv.mean()) / (adv.std() + 1e-8)
        obs = self.flat_observations()
        inputs = {name: value.flatten(0, 1) for name, value in self.policy_inputs.items()}
        flat = {
            "actions": self.actions.flatten(0, 1), "log_probs": self.log_probs.flatten(),
            "returns": self.returns.flatten(), "advantages": adv, "prev_latents": self.prev_latents.flatten(0, 1),
            "has_prev": self.has_prev.flatten(),
        }
        size = total // count
        for k in range(count):
            idx = order[k * size : (k + 1) * size]
            yield {"obs": select(obs, idx), "policy_inputs": {name: value[idx] for name, value in inputs.items()},
                   **{name: value[idx] for name, value in flat.items()}}


def ppo_update(
    policy: nn.Module,
    critic: nn.Module,
    policy_opt,
    critic_opt,
    storage: RolloutStorage,
    cfg: PPOConfig,
    generator: torch.Generator,
    regularisers: Sequence[Regulariser] | None = None,
) -> dict[str, float]:
    """``policy(obs, **policy_inputs) -> (mean action, latents (N, parts*latent))``; ``critic(obs) -> (N,)``.

    ``regularisers`` (None: stage 1's ``L_mr``, ``L_ar`` from ``cfg``) are added to the policy loss
    and logged by name.
    """
    if regularisers is None:
        regularisers = latent_regularisers(cfg.lambda_mr, cfg.lambda_ar, cfg.ar_phi)
    num_parts = getattr(policy, "num_parts", 1)
    sums: dict[str, float] = {}
    batches = 0
    for _ in range(cfg.epochs):
        for mb in storage.minibatches(cfg.minibatches, generator):
            mean, z = policy(mb["obs"], **mb["policy_inputs"])
            log_prob = gaussian_log_prob(mb["actions"], mean, cfg.action_log_std)
            policy_loss, ratio = clipped_surrogate_loss(log_prob, mb["log_probs"], mb["advantages"], cfg.clip)
            latents = LatentBatch.from_flat(z, mb["prev_latents"], mb["has_prev"], num_parts)
            loss, terms = add_regularisers(policy_loss, regularisers, latents)
            with torch.no_grad():
                kl = (mb["log_probs"] - log_prob).mean()
            if cfg.desired_kl is not None:
                _adapt_learning_rate(policy_opt, _mean_over_ranks(kl), cfg.desired_kl)
            policy_opt.zero_grad()
            loss.backward()
            nn.utils.clip_grad_norm_(policy.parameters(), cfg.max_grad_norm)
            policy_opt.step()

            critic_loss = value_loss(critic(mb["obs"]), mb["returns"])
            critic_opt.zero_grad()
            critic_loss.backward()
            nn.utils.clip_grad_norm_(critic.parameters(), cfg.max_grad_norm)
            critic_opt.step()
            with torch.no_grad():
                clipped = ((ratio - 1).abs() > cfg.clip).float().mean()
            logged = {"policy_loss": policy_loss, "value_loss": critic_loss, **terms, "clip_fraction": clipped, "approx_kl": kl}
            for name, value in logged.items():
                sums[name] = sums.get(name, 0.0) + float(value.detach())
            batches += 1
    out = {k: v / batches for k, v in sums.items()}
    out["policy_lr"] = policy_opt.param_groups[0]["lr"]
    return out


def _mean_over_ranks(value: Tensor) -> float:
    """The same number on every rank (the learning rate must not drift apart between replicas)."""
    if dist.is_available() and dist.is_initialized():
        value = value.detach().clone()
        dist.all_reduce(value)
        value /= dist.get_world_size()
    return float(value)


def _adapt_learning_rate(optimizer, kl: float, desired: float, low: float = 1e-6, high: float = 1e-3) -> None:
    """Shrink the step when the policy moved too far (KL above twice the target), grow it when it barely moved."""
    for group in optimizer.param_groups:
        if kl > 2.0 * desired:
            group["lr"] = max(low, group["lr"] / 1.5)
        elif 0.0 < kl < desired / 2.0:
            group["lr"] = min(high, group["lr"] * 1.5)


class PPO:
    """PPO over a policy ``obs -> (mean action, latents)`` and a critic ``obs -> value``.

    Under DDP (``world > 1``) both are wrapped, gradients averaged; ``after_update(batch)`` (e.g.
    the normalizers' statistics, which move only between iterations) runs on the whole rollout.
    """

    def __init__(self, policy: nn.Module, critic: nn.Module, cfg: PPOConfig, num_envs: int, obs_sizes: dict[str, int] | int,
                 action_dim: int, latent_dim: int, generator: torch.Generator, world: int = 1,
                 regularisers: Sequence[Regulariser] | None = None, after_update=None, policy_inputs: dict[str, int] | None = None):
        self.cfg, self.policy, self.critic, self.generator = cfg, policy, critic, generator
        self.policy_ddp = DistributedDataParallel(policy) if world > 1 else policy
        self.critic_ddp = DistributedDataParallel(critic) if world > 1 else critic
        if world > 1:
            self.policy_ddp.num_parts = getattr(policy, "num_parts", 1)
        self.policy_opt = torch.optim.Adam(policy.parameters(), lr=cfg.policy_lr)
        self.critic_opt = torch.optim.Adam(critic.parameters(), lr=cfg.critic_lr)
        self.regularisers = regularisers
        self.after_update = after_update
        self.storage = RolloutStorage(cfg.steps_per_env, num_envs, obs_sizes, action_dim, latent_dim, policy_inputs)
        self.std = float(torch.exp(torch.tensor(cfg.action_log_std)))
        self.prev_z = torch.zeros(num_envs, latent_dim)
        self.has_prev = torch.zeros(num_envs)
        self._pending: tuple | None = None

    @torch.no_grad()
    def act(self, obs) -> Tensor:
        mean, z = self.policy(obs)
        action = mean + self.std * torch.randn(mean.shape, generator=self.generator)
        log_prob = gaussian_log_prob(action, mean, self.cfg.action_log_std)
        value = self.critic(obs)
        prev_z = torch.where(self.has_prev[:, None] > 0, self.prev_z, z)
        self._pending = (obs, action, log_prob, value, z, prev_z, {})
        return action

    @torch.no_grad()
    def process_env_step(self, reward: Tensor, terminated: Tensor, truncated: Tensor, info: dict) -> None:
        """Stores the step ``act`` prepared; a truncated episode bootstraps from the value of its last state."""
        if self._pending is None:
            raise RuntimeError("process_env_step() before act()")
        (obs, action, log_prob, value, z, prev_z, policy_inputs), self._pending = self._pending, None
        reward = reward.clone()
        if truncated.any():
            ids = info["done_ids"]
            final = info["final_observation"]
            rows = truncated[ids]
            reward[ids[rows]] += self.cfg.gamma * self.critic(select(final, rows))
        done = terminated | truncated
        self.storage.add(obs, action, log_prob, value, reward, done.float(), prev_z, self.has_prev, policy_inputs)
        self.prev_z = z
        self.has_prev = (~done).float()

    @torch.no_grad()
    def compute_returns(self, last_obs) -> None:
        self.storage.compute_returns(self.critic(last_obs), self.cfg.gamma, self.cfg.gae_lambda)

    def reset_episode_memory(self) -> None:
        self.prev_z.zero_()
        self.has_prev.zero_()

    def update(self) -> dict[str, float]:
        mean_reward = float(self.storage.rewards.mean())
        stats = ppo_update(self.policy_ddp, self.critic_ddp, self.policy_opt, self.critic_opt, self.storage, self.cfg,
                           self.generator, self.regularisers)
        if self.after_update is not None:
            with torch.no_grad():
                self.after_update(self.storage.flat_observations())
        return {"mean_reward": mean_reward, **stats}

    # -- checkpoints (the keys stage 1's checkpoints have always had) ------------------------
    def state_dict(self, optimizers: bool = True) -> dict:
        state = {"policy": self.policy.state_dict(), "critic": self.critic.state_dict()}
        if optimizers:
            state.update(policy_opt=self.policy_opt.state_dict(), critic_opt=self.critic_opt.state_dict())
        return state

    def load_state_dict(self, state: dict) -> None:
        """Networks always; optimisers when the state has them (the config's learning rates win,
        except a policy rate the adaptive schedule owns)."""
        self.policy.load_state_dict(state["policy"])
        self.critic.load_state_dict(state["critic"])
        if "policy_opt" in state:
            self.policy_opt.load_state_dict(state["policy_opt"])
            self.critic_opt.load_state_dict(state["critic_opt"])
            if self.cfg.desired_kl is None:
                for group in self.policy_opt.param_groups:
                    group["lr"] = self.cfg.policy_lr
            for group in self.critic_opt.param_groups:
                group["lr"] = self.cfg.critic_lr
