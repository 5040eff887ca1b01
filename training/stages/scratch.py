"""Stage 4's baseline: PPO from scratch on joint actions, on exactly the downstream task's env and reward.

No shared decoder, no text-to-motion priors, no latent space: a plain Gaussian MLP policy (:class:`JointPolicy`) maps
the normalised ``[proprioception, history (a_{t-1}), task]`` groups of the task's env to the 69 PD targets (the env's
action, as stage 1's tracking policy acts), exploring with a fixed diagonal Gaussian on the action
(``algorithm.action_log_std``, stage 1's -2.9 by default). The critic and its input (every observation group) are
the downstream stage's; the rollout length, epochs and minibatches are its too, the policy's learning rate is stage
1's rate for joint actions (5e-5). The env is built by the same factory, from the same ``env`` / ``task`` config, as
the downstream stage of the task names (:data:`~skill_library.downstream_eval.SKILLS`), so the reward, the
observations and the terminations are the same.

``skill`` names the task (path_follow, strike, pick_up, carry_to, put_down; strike's kick and push differ only in
the prompts, so one strike baseline serves both). Resumable through the :class:`~training.runner.OnPolicyRunner`
(``<runner.out>/checkpoint.pt``, ``metrics.jsonl`` with ``samples`` and ``episode_reward``). :meth:`ScratchStage.export`
writes ``<root>/<skill>_scratch.{safetensors,json}`` of kind ``baseline``: not a skill (the registry and
``hetskills eval task`` refuse it); :meth:`ScratchStage.evaluate` measures it by the task's success rule
(:func:`~skill_library.downstream_eval.evaluate_downstream`, with the naturalness statistics).
"""

from __future__ import annotations

import copy
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import torch
from torch import Tensor, nn

from hetskills_runtime.character.skeleton import NUM_DOFS
from hetskills_runtime.config import from_dict, load_yaml_config
from hetskills_runtime.decoder import mlp
from hetskills_runtime.env.batched import EnvConfig
from hetskills_runtime.normalizer import RunningNorm
from skill_library.downstream_eval import SKILLS, evaluate_downstream

from ..algorithms.ppo import PPO, PPOConfig
from ..critic import Critic
from ..runner import OnPolicyRunner, RunnerConfig, rank_world

__all__ = ["ScratchModelConfig", "ScratchTrainConfig", "JointPolicy", "ScratchStage", "load_scratch_config", "POLICY_GROUPS"]

POLICY_GROUPS = ("proprioception", "history", "task")  # the policy's input; not the prior's memory H_t


@dataclass
class ScratchModelConfig:
    hidden: list[int] = field(default_factory=lambda: [512, 256])
    critic_hidden: list[int] = field(default_factory=lambda: [512, 256])
    init_scale: float = 0.01  # the last layer's initial weights scale: the mean starts near the zero pose


def _ppo() -> PPOConfig:
    return PPOConfig(steps_per_env=32, epochs=4, minibatches=4, policy_lr=5e-5, critic_lr=1e-4, action_log_std=-2.9)


@dataclass
class ScratchTrainConfig:
    seed: int = 0
    skill: str = "pick_up"  # the downstream task: path_follow, strike, pick_up, carry_to or put_down
    env: EnvConfig = field(default_factory=lambda: EnvConfig(num_envs=64, max_episode_seconds=10.0))
    task: Any = None  # the task's config (the class SKILLS[skill] names); None: its defaults
    model: ScratchModelConfig = field(default_factory=ScratchModelConfig)
    algorithm: PPOConfig = field(default_factory=_ppo)
    runner: RunnerConfig = field(default_factory=lambda: RunnerConfig(out="runs/scratch"))

    def __post_init__(self) -> None:
        if self.skill not in SKILLS:
            raise ValueError(f"skill must be one of {', '.join(SKILLS)}, got {self.skill!r}")
        task_class = SKILLS[self.skill][0]
        if self.task is None:
            self.task = task_class()
        elif isinstance(self.task, dict):
            self.task = from_dict(task_class, self.task, "task")
        elif not isinstance(self.task, task_class):
            raise ValueError(f"task must be a {task_class.__name__} for skill {self.skill!r}")


def load_scratch_config(path: str | Path | None, overrides: dict | None = None) -> ScratchTrainConfig:
    return load_yaml_config(ScratchTrainConfig, path, overrides)


class JointPolicy(nn.Module):
    """``obs -> (mean PD targets (N, 69), the same)``: an MLP over the normalised ``POLICY_GROUPS``."""

    num_parts = 1  # PPO's latent bookkeeping: the "latent" is the action mean itself (no regularisers use it)

    def __init__(self, input_dim: int, hidden: list[int], init_scale: float = 0.01):
        super().__init__()
        self.input_dim = input_dim
        self.norm = RunningNorm(input_dim)
        self.net = mlp([input_dim, *hidden, NUM_DOFS])
        with torch.no_grad():
            last = [m for m in self.net.modules() if isinstance(m, nn.Linear)][-1]
            last.weight.mul_(init_scale)
            last.bias.zero_()

    def _input(self, obs) -> Tensor:
        return torch.cat([obs[g] for g in POLICY_GROUPS], dim=-1)

    def forward(self, obs) -> tuple[Tensor, Tensor]:
        mean = self.net(self.norm(self._input(obs)))
        return mean, mean

    def act(self, obs) -> tuple[Tensor, Tensor]:
        """Deterministic: ``(PD targets, PD targets)`` (the evaluation)."""
        with torch.no_grad():
            return self.forward(obs)

    @torch.no_grad()
    def update_normalizers(self, obs) -> None:
        self.norm.update(self._input(obs))


class ScratchStage:
    """The task's env, the joint-action policy, the critic, PPO, the runner (attributes as :class:`DownstreamStage`'s)."""

    def __init__(self, cfg: ScratchTrainConfig):
        self.cfg, (rank, world) = cfg, rank_world()
        self.rank, self.env_seed = rank, cfg.seed + 1000 * rank
        if cfg.runner.torch_threads > 0:
            torch.set_num_threads(cfg.runner.torch_threads)
        torch.manual_seed(cfg.seed)
        self.env = self.make_env(cfg.env, self.env_seed)
        sizes = self.env.observation_sizes
        missing = [g for g in POLICY_GROUPS if g not in sizes]
        if missing:
            raise ValueError(f"the {cfg.skill} env has no observation group(s) {', '.join(missing)}")
        self.policy = JointPolicy(sum(sizes[g] for g in POLICY_GROUPS), list(cfg.model.hidden), cfg.model.init_scale)
        self.critic = Critic(sum(sizes.values()), cfg.model.critic_hidden)
        self.generator = torch.Generator().manual_seed(cfg.seed + 17 * rank)
        self.ppo = PPO(self.policy, self.critic, cfg.algorithm, cfg.env.num_envs, sizes, NUM_DOFS, NUM_DOFS, self.generator,
                       world=world, regularisers=[], after_update=self._update_normalizers)
        self.runner = OnPolicyRunner(self.env, self.ppo, cfg.runner, {**asdict(cfg), "baseline": "ppo_scratch"}, self.generator,
                                     check_resume=self._check_same)

    def make_env(self, env_cfg: EnvConfig, seed: int):
        """The task's BatchedEnv, built as its downstream stage builds it (``make_<task>_env(env, task, seed=...)``)."""
        return SKILLS[self.cfg.skill][1](env_cfg, self.cfg.task, seed=seed)

    def _update_normalizers(self, batch) -> None:
        self.policy.update_normalizers(batch)
        self.critic.update_normalizer(batch)

    def _check_same(self, path: Path, saved: dict) -> None:
        if saved.get("baseline") != "ppo_scratch":
            raise ValueError(f"{path}: not a scratch-baseline checkpoint; use another runner.out")
        mine = {"skill": self.cfg.skill, "model": asdict(self.cfg.model)}
        theirs = {"skill": saved.get("skill"), "model": saved.get("model")}
        if mine != theirs:
            raise ValueError(f"{path}: trained for {theirs}, the config says {mine}; use another runner.out")

    def train(self, iterations: int | None = None, log=None) -> dict:
        self.runner.resume()
        return self.runner.learn(iterations, log)

    def evaluate(self, episodes: int, num_envs: int | None = None, seed: int = 0, max_episode_seconds: float | None = None,
                 progress=None):
        """``episodes`` deterministic episodes (the action mean) in a fresh env of the task, judged by the task's rule
        (:data:`~skill_library.downstream_eval.RULES`): a :class:`~skill_library.downstream_eval.DownstreamEval`."""
        env_cfg = copy.deepcopy(self.cfg.env)
        env_cfg.num_envs = min(num_envs or self.cfg.env.num_envs, episodes)
        if max_episode_seconds is not None:
            env_cfg.max_episode_seconds = max_episode_seconds
        torch.manual_seed(seed)
        result = evaluate_downstream(self.policy, self.make_env(env_cfg, seed), self.cfg.skill, episodes, progress=progress)
        result.extra.update(seed=seed, baseline="ppo_scratch", iterations=self.runner.iteration, samples=self.runner.samples)
        return result

    def export(self, root: str | Path) -> Path:
        """``<root>/<skill>_scratch.{safetensors,json}``, kind ``baseline`` (not loadable as a skill)."""
        from hetskills_runtime.skills import save_module

        runner, name = self.runner, f"{self.cfg.skill}_scratch"
        training = {"iterations": runner.iteration, "samples": runner.samples, "wall_time_s": round(runner.wall_time, 1),
                    "algorithm": "ppo_joint_actions", "config": asdict(self.cfg)}
        config = {"input_dim": self.policy.input_dim, "groups": list(POLICY_GROUPS), **asdict(self.cfg.model)}
        return save_module(Path(root) / name, self.policy, {
            "name": name, "kind": "baseline", "task": self.cfg.skill, "config": config, "training": training,
            "note": "PPO from scratch on joint actions (stage 4's baseline); not a skill: evaluate it with "
                    "python -m training.train_scratch --config ... --evaluate N"})
