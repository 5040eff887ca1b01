"""Stage 4, path follow: language-guided composition trained with PPO in latent space (paper §F^tsk*, Algorithm 1).

The shared machinery (the latent PPO, the exploration schedule, the prior loading, the stage itself) is
:mod:`training.stages.downstream`; this module is the path-follow task's config and stage: the paper's three
path-follow prompts per part (:data:`~skill_library.language_prior.PATH_FOLLOW_PROMPTS`) and the path-follow env
(:mod:`skill_library.path_follow.task`), exported as ``path_follow``
(:class:`~skill_library.path_follow.encoder.PathFollowEncoder`). Rollouts of 32, 4 epochs. ``steering.env_steps > 0``
warm-starts the gates on the steering rule on a fresh run (:mod:`training.stages.steering`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from hetskills_runtime.config import load_yaml_config
from hetskills_runtime.env.batched import EnvConfig
from skill_library.language_prior import PATH_FOLLOW_PROMPTS
from skill_library.path_follow.encoder import PathFollowEncoder
from skill_library.path_follow.task import PathFollowTaskConfig, make_path_follow_env

from ..algorithms.ppo import PPOConfig
from ..runner import RunnerConfig
from .downstream import (  # the moved names stay importable from here
    DownstreamModelConfig, DownstreamStage, LatentExplorationConfig, LatentPPO, latent_log_std, load_prior_encoder, prompt_tensor,
)
from .steering import SteeringConfig

__all__ = ["PathFollowModelConfig", "PathFollowTrainConfig", "load_path_follow_config", "PathFollowStage", "DownstreamModelConfig",
           "DownstreamStage", "LatentExplorationConfig", "LatentPPO", "latent_log_std", "load_prior_encoder", "prompt_tensor"]


@dataclass
class PathFollowModelConfig(DownstreamModelConfig):
    prompts_arm: list[str] = field(default_factory=lambda: list(PATH_FOLLOW_PROMPTS))
    prompts_body: list[str] = field(default_factory=lambda: list(PATH_FOLLOW_PROMPTS))


@dataclass
class PathFollowTrainConfig:
    seed: int = 0
    skills: str = ""  # folder with the frozen shared_decoder and text_to_motion checkpoints; empty = the registry's root
    env: EnvConfig = field(default_factory=lambda: EnvConfig(num_envs=64, max_episode_seconds=12.0))
    task: PathFollowTaskConfig = field(default_factory=PathFollowTaskConfig)
    model: PathFollowModelConfig = field(default_factory=PathFollowModelConfig)
    exploration: LatentExplorationConfig = field(default_factory=LatentExplorationConfig)
    algorithm: PPOConfig = field(default_factory=lambda: PPOConfig(steps_per_env=32, epochs=4, policy_lr=1e-4, critic_lr=1e-4,
                                                                   action_log_std=-2.5))
    runner: RunnerConfig = field(default_factory=lambda: RunnerConfig(out="runs/path_follow"))
    steering: SteeringConfig = field(default_factory=SteeringConfig)  # the gate warm start (off by default)


def load_path_follow_config(path: str | Path | None, overrides: dict | None = None) -> PathFollowTrainConfig:
    return load_yaml_config(PathFollowTrainConfig, path, overrides)


class PathFollowStage(DownstreamStage):
    """The path-follow env, the language-guided policy over the frozen prior and decoder, the critic, latent PPO, the runner.

    ``prior`` (a TextToMotionEncoder) and ``encode`` (``list[str] -> (n, text_dim)``) replace the
    ``text_to_motion`` checkpoint and the frozen text encoder (tests: untrained tiny networks, fake embeddings).
    """

    skill_name = "path_follow"
    encoder_class = PathFollowEncoder

    def make_env(self, cfg: PathFollowTrainConfig):
        return make_path_follow_env(cfg.env, cfg.task, seed=self.env_seed)
