"""Stage 1: the part-wise tracking skill and the shared decoder, trained together with PPO.

The config tree (``training/configs/tracking_*.yaml``): ``data`` (which clips), ``env`` (the
batched env and its simulation), ``task`` (the tracking task: episodes, reward terms by name,
termination), ``model`` (encoder, decoder, critic), ``algorithm`` (PPO), ``runner`` (iterations,
checkpoints, threads) and an optional behaviour-cloning ``warmstart``. Runs on one process or
under ``torchrun --nproc_per_node N``: each rank steps its own environments (seed + 1000 rank).
"""

from __future__ import annotations

import os
import platform
from dataclasses import asdict, dataclass, field
from pathlib import Path

import torch

from hetskills_runtime.character.skeleton import NUM_DOFS
from hetskills_runtime.config import load_yaml_config
from hetskills_runtime.decoder import DecoderConfig, SharedDecoder
from hetskills_runtime.env.batched import EnvConfig
from hetskills_runtime.motion.build import portable_path
from hetskills_runtime.motion.library import MotionLibrary
from skill_library.tracking.encoder import TrackingEncoder, TrackingEncoderConfig
from skill_library.tracking.policy import TrackingPolicy
from skill_library.tracking.task import TrackingTaskConfig, make_tracking_env

from ..algorithms.ppo import PPO, PPOConfig
from ..critic import Critic
from ..runner import OnPolicyRunner, RunnerConfig, rank_world
from .legacy import upgrade_stage1_config


@dataclass
class DataConfig:
    library: str = ""  # library folder; empty = the default library
    split: str = "train"
    exclude_content: list[str] = field(default_factory=list)  # clips whose tags.content is listed are left out


@dataclass
class TrackingModelConfig:
    encoder: TrackingEncoderConfig = field(default_factory=TrackingEncoderConfig)
    decoder: DecoderConfig = field(default_factory=DecoderConfig)
    critic_hidden: list[int] = field(default_factory=lambda: [512, 256])


@dataclass
class WarmStartConfig:
    # Before PPO, on a fresh run: regress the policy onto the kinematic "expert" action (the next
    # reference frame's hinge angles) on states it visits. 0 env steps: off.
    env_steps: int = 0
    epochs: int = 20


@dataclass
class TrackingTrainConfig:
    seed: int = 0
    data: DataConfig = field(default_factory=DataConfig)
    env: EnvConfig = field(default_factory=lambda: EnvConfig(num_envs=64))
    task: TrackingTaskConfig = field(default_factory=TrackingTaskConfig)
    model: TrackingModelConfig = field(default_factory=TrackingModelConfig)
    algorithm: PPOConfig = field(default_factory=lambda: PPOConfig(policy_lr=5e-5, critic_lr=3e-4))
    runner: RunnerConfig = field(default_factory=RunnerConfig)
    warmstart: WarmStartConfig = field(default_factory=WarmStartConfig)
    # Train the tracking encoder alone: the shared decoder's weights and normalizer stay as loaded, so its
    # fingerprint, and every skill trained against it, stay valid (a better teacher without a new decoder).
    freeze_decoder: bool = False

    def check(self) -> None:
        enc, dec = self.model.encoder, self.model.decoder
        for key in ("num_parts", "latent_dim"):
            if getattr(enc, key) != getattr(dec, key):
                raise ValueError(f"model.encoder.{key} ({getattr(enc, key)}) != model.decoder.{key} ({getattr(dec, key)}); set both")
        if self.task.future_frames != enc.future_frames:
            raise ValueError(f"task.future_frames ({self.task.future_frames}) != model.encoder.future_frames ({enc.future_frames}); set both")


def load_train_config(path: str | Path | None, overrides: dict | None = None) -> TrackingTrainConfig:
    """The YAML at ``path`` (the tree, or a flat stage-1 config of before the tree) with ``--set``
    overrides (dotted keys of the tree) applied; errors name the file and the field."""
    # The upgrade also moves flat override keys (num_envs=..., ppo.epochs=...) into the tree.
    cfg = load_yaml_config(TrackingTrainConfig, path, overrides, upgrade=upgrade_stage1_config)
    cfg.check()
    return cfg


class TrackingStage:
    """What stage 1 builds: the env on the library, the policy (encoder + shared decoder), the critic, PPO, the runner."""

    def __init__(self, cfg: TrackingTrainConfig, library: MotionLibrary | None = None):
        cfg.check()
        self.cfg = cfg
        rank, _ = rank_world()
        if cfg.runner.torch_threads > 0:
            torch.set_num_threads(cfg.runner.torch_threads)
        torch.manual_seed(cfg.seed)  # identical initial weights on every rank
        if library is None:
            from hetskills_runtime.motion.build import default_library_dir

            library = MotionLibrary(cfg.data.library or default_library_dir(), split=cfg.data.split,
                                    contact_window=cfg.task.reward.contact_window, exclude_content=cfg.data.exclude_content)
        self.library = library
        self.env = make_tracking_env(library, cfg.env, cfg.task, seed=cfg.seed + 1000 * rank)
        self.policy = TrackingPolicy(TrackingEncoder(cfg.model.encoder), SharedDecoder(cfg.model.decoder))
        if cfg.freeze_decoder:
            self.policy.decoder.requires_grad_(False)  # Adam skips parameters without gradients
        sizes = self.env.observation_sizes
        self.critic = Critic(sum(sizes.values()), cfg.model.critic_hidden)
        self.generator = torch.Generator().manual_seed(cfg.seed + 17 * rank)
        latents = cfg.model.decoder.num_parts * cfg.model.decoder.latent_dim
        self.ppo = PPO(self.policy, self.critic, cfg.algorithm, cfg.env.num_envs, sizes, NUM_DOFS, latents, self.generator,
                       world=rank_world()[1], after_update=self._update_normalizers)
        self.runner = OnPolicyRunner(self.env, self.ppo, cfg.runner, asdict(cfg), self.generator, check_resume=self._check_same_networks)

    def _update_normalizers(self, batch) -> None:
        # Normalizer statistics move only between iterations: with a 0.055 rad action std, a
        # shift during collection would make the stored log-probabilities stale.
        self.policy.update_normalizers(batch, decoder=not self.cfg.freeze_decoder)
        self.critic.update_normalizer(batch)

    def _check_same_networks(self, path: Path, saved: dict) -> None:
        """The checkpoint's networks must have this config's shapes (a part ablation is a fresh run)."""
        saved_model = upgrade_stage1_config(saved).get("model", {})
        mine = asdict(self.cfg.model)
        diffs = []
        for key, b in mine.items():
            a = saved_model.get(key)
            if isinstance(a, dict) and isinstance(b, dict):
                diffs += [f"model.{key}.{k}: checkpoint {a.get(k)!r}, config {b[k]!r}" for k in b if a.get(k) != b[k]]
            elif a != b:
                diffs.append(f"model.{key}: checkpoint {a!r}, config {b!r}")
        if diffs:
            raise ValueError(
                f"{path}: its networks differ from the config's ({'; '.join(diffs)}); to train these networks from scratch, "
                f"use a new out folder and --set runner.resume_from= --set runner.init_from="
            )

    def train(self, iterations: int | None = None, log=None) -> dict:
        if self.runner.iteration == 0 and self.cfg.warmstart.env_steps > 0:
            from .warmstart import warm_start

            self.runner.samples += warm_start(self, log)
        return self.runner.learn(iterations, log)

    def manifest_common(self, weights: str = "last") -> dict:
        runner = self.runner
        if weights == "average":
            weights = f"average (decay {self.cfg.runner.policy_average_decay}, over {runner.average_iterations} iterations)"
        counts: dict[str, int] = {}
        for e in self.library.entries:
            counts[e.dataset] = counts.get(e.dataset, 0) + 1
        return {
            "data": {"library": portable_path(self.library.folder), "clips": len(self.library), "split": self.cfg.data.split,
                     "datasets": counts, "exclude_content": list(self.cfg.data.exclude_content)},
            "training": {"iterations": runner.iteration, "weights": weights, "samples": runner.samples,
                         "wall_time_s": round(runner.wall_time, 1), "machine": f"{platform.machine()} x{os.cpu_count()} ({platform.node()})",
                         "ranks": runner.world, "device": self.cfg.runner.device, "seed": self.cfg.seed, "config": asdict(self.cfg)},
        }
