"""Stage 4, pick-and-place: the three stages pick-up, carry-to and put-down, each its own skill trained with PPO in
latent space over the frozen text-to-motion prior and shared decoder (language-guided composition).

The shared machinery is :mod:`training.stages.downstream`. Every stage uses the paper's pick-and-place prompt
set (appendix table "instructions", the same for all three): arm "Lift" and "Carry", body "Right", "Left" and
"Stand" (:data:`~skill_library.pick_place.encoder.PICK_PLACE_ARM_PROMPTS` / ``PICK_PLACE_BODY_PROMPTS``). The
mixture takes one M for every part, so the two arm prompts become three by repeating "Carry"
(:func:`~skill_library.pick_place.encoder.padded_prompts`; the gate can still mix exactly the convex hull of the
two). ``model.prompts_arm`` / ``prompts_body`` left empty take them. The envs are
:mod:`skill_library.pick_place.task_pick_up`, ``task_carry_to``, ``task_put_down``; the exports are the
``pick_up``, ``carry_to`` and ``put_down`` checkpoints. Rollouts of 32, 4 epochs.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from hetskills_runtime.config import load_yaml_config
from hetskills_runtime.env.batched import EnvConfig
from skill_library.pick_place.encoder import (
    PICK_PLACE_ARM_PROMPTS, PICK_PLACE_BODY_PROMPTS, CarryToEncoder, PickUpEncoder, PutDownEncoder, padded_prompts,
)
from skill_library.pick_place.task_carry_to import CarryToTaskConfig, make_carry_to_env
from skill_library.pick_place.task_pick_up import PickUpTaskConfig, make_pick_up_env
from skill_library.pick_place.task_put_down import PutDownTaskConfig, make_put_down_env

from ..algorithms.ppo import PPOConfig
from ..runner import RunnerConfig
from .downstream import DownstreamModelConfig, DownstreamStage, LatentExplorationConfig

__all__ = ["PickUpTrainConfig", "CarryToTrainConfig", "PutDownTrainConfig", "PickUpStage", "CarryToStage", "PutDownStage",
           "PickPlaceModelConfig", "TASKS", "load_pick_place_config", "pick_place_stage"]


@dataclass
class PickPlaceModelConfig(DownstreamModelConfig):
    """The paper's pick-and-place prompts by default (the arm set padded to the body set's size)."""

    def __post_init__(self) -> None:
        arm = list(self.prompts_arm) or list(PICK_PLACE_ARM_PROMPTS)
        body = list(self.prompts_body) or list(PICK_PLACE_BODY_PROMPTS)
        self.prompts_arm, self.prompts_body = padded_prompts(arm, body)


def _ppo() -> PPOConfig:
    return PPOConfig(steps_per_env=32, epochs=4, policy_lr=1e-4, critic_lr=1e-4, action_log_std=-2.5)


@dataclass
class PickUpTrainConfig:
    seed: int = 0
    skills: str = ""  # folder with the frozen shared_decoder and text_to_motion checkpoints; empty = the registry's root
    env: EnvConfig = field(default_factory=lambda: EnvConfig(num_envs=64, max_episode_seconds=10.0))
    task: PickUpTaskConfig = field(default_factory=PickUpTaskConfig)
    model: PickPlaceModelConfig = field(default_factory=PickPlaceModelConfig)
    exploration: LatentExplorationConfig = field(default_factory=LatentExplorationConfig)
    algorithm: PPOConfig = field(default_factory=_ppo)
    runner: RunnerConfig = field(default_factory=lambda: RunnerConfig(out="runs/pick_up"))


@dataclass
class CarryToTrainConfig(PickUpTrainConfig):
    env: EnvConfig = field(default_factory=lambda: EnvConfig(num_envs=64, max_episode_seconds=15.0))
    task: CarryToTaskConfig = field(default_factory=CarryToTaskConfig)
    runner: RunnerConfig = field(default_factory=lambda: RunnerConfig(out="runs/carry_to"))


@dataclass
class PutDownTrainConfig(PickUpTrainConfig):
    env: EnvConfig = field(default_factory=lambda: EnvConfig(num_envs=64, max_episode_seconds=8.0))
    task: PutDownTaskConfig = field(default_factory=PutDownTaskConfig)
    runner: RunnerConfig = field(default_factory=lambda: RunnerConfig(out="runs/put_down"))


class PickUpStage(DownstreamStage):
    skill_name = "pick_up"
    encoder_class = PickUpEncoder

    def make_env(self, cfg: PickUpTrainConfig):
        return make_pick_up_env(cfg.env, cfg.task, seed=self.env_seed)


class CarryToStage(DownstreamStage):
    skill_name = "carry_to"
    encoder_class = CarryToEncoder

    def make_env(self, cfg: CarryToTrainConfig):
        return make_carry_to_env(cfg.env, cfg.task, seed=self.env_seed)


class PutDownStage(DownstreamStage):
    skill_name = "put_down"
    encoder_class = PutDownEncoder

    def make_env(self, cfg: PutDownTrainConfig):
        return make_put_down_env(cfg.env, cfg.task, seed=self.env_seed)


TASKS: dict[str, tuple[type, type[DownstreamStage]]] = {
    "pick_up": (PickUpTrainConfig, PickUpStage),
    "carry_to": (CarryToTrainConfig, CarryToStage),
    "put_down": (PutDownTrainConfig, PutDownStage),
}


def load_pick_place_config(task: str, path: str | Path | None, overrides: dict | None = None):
    if task not in TASKS:
        raise ValueError(f"unknown pick-and-place task {task!r} (one of {', '.join(TASKS)})")
    return load_yaml_config(TASKS[task][0], path, overrides)


def pick_place_stage(task: str, cfg, prior=None, encode=None) -> DownstreamStage:
    """The stage of ``task`` (pick_up, carry_to or put_down) for its train config."""
    return TASKS[task][1](cfg, prior=prior, encode=encode)
