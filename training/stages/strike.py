"""Stage 4, strike: approach a target and knock it over, language-guided composition trained with PPO in latent space.

The shared machinery is :mod:`training.stages.downstream`; this module is the strike task's config and stage:
the ``style`` (``kick`` or ``push``) picks the paper's prompt set (:data:`~skill_library.strike.encoder.STRIKE_PROMPTS`,
the same three for arm and body; ``model.prompts_arm`` / ``prompts_body`` left empty take them) and the bodies that
may strike (``task.striking_parts`` left empty: the style's legs or hands), the env is :mod:`skill_library.strike.task`
(``steering.env_steps > 0``: the gates warm-started on the approach-and-strike rule), and the export is one ``strike`` checkpoint
(:class:`~skill_library.strike.encoder.StrikeEncoder`) recording the style in the encoder's config and the
manifest (``style``), so the runtime skill refuses units of the other style. Rollouts of 32, 4 epochs.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from hetskills_runtime.config import load_yaml_config
from hetskills_runtime.env.batched import EnvConfig
from skill_library.strike.encoder import STRIKE_PROMPTS, STRIKE_STYLES, StrikeEncoder
from skill_library.strike.task import STRIKING_PARTS, StrikeTaskConfig, make_strike_env

from ..algorithms.ppo import PPOConfig
from ..runner import RunnerConfig
from .downstream import DownstreamModelConfig, DownstreamStage, LatentExplorationConfig
from .steering import StrikeSteeringConfig

__all__ = ["StrikeTrainConfig", "StrikeStage", "load_strike_config"]


@dataclass
class StrikeTrainConfig:
    seed: int = 0
    skills: str = ""  # folder with the frozen shared_decoder and text_to_motion checkpoints; empty = the registry's root
    style: str = "kick"  # kick or push: the prompt set, stored in the exported checkpoint
    env: EnvConfig = field(default_factory=lambda: EnvConfig(num_envs=64, max_episode_seconds=10.0))
    task: StrikeTaskConfig = field(default_factory=StrikeTaskConfig)
    model: DownstreamModelConfig = field(default_factory=DownstreamModelConfig)  # empty prompts: the style's
    exploration: LatentExplorationConfig = field(default_factory=LatentExplorationConfig)
    algorithm: PPOConfig = field(default_factory=lambda: PPOConfig(steps_per_env=32, epochs=4, policy_lr=1e-4, critic_lr=1e-4,
                                                                   action_log_std=-2.5))
    runner: RunnerConfig = field(default_factory=lambda: RunnerConfig(out="runs/strike"))
    steering: StrikeSteeringConfig = field(default_factory=StrikeSteeringConfig)  # the gate warm start (off by default)

    def __post_init__(self) -> None:
        if self.style not in STRIKE_STYLES:
            raise ValueError(f"style must be one of {', '.join(STRIKE_STYLES)}, got {self.style!r}")
        if not self.task.striking_parts:
            self.task.striking_parts = list(STRIKING_PARTS[self.style])
        if not self.model.prompts_arm:
            self.model.prompts_arm = list(STRIKE_PROMPTS[self.style])
        if not self.model.prompts_body:
            self.model.prompts_body = list(STRIKE_PROMPTS[self.style])


def load_strike_config(path: str | Path | None, overrides: dict | None = None) -> StrikeTrainConfig:
    return load_yaml_config(StrikeTrainConfig, path, overrides)


class StrikeStage(DownstreamStage):
    """The strike env, the language-guided policy over the frozen prior and decoder, the critic, latent PPO, the runner."""

    skill_name = "strike"
    encoder_class = StrikeEncoder

    def make_env(self, cfg: StrikeTrainConfig):
        return make_strike_env(cfg.env, cfg.task, seed=self.env_seed)

    def encoder_extra(self) -> dict:
        return {"style": self.cfg.style}

    def manifest_extra(self) -> dict:
        return {"style": self.cfg.style}
