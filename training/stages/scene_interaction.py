"""Stage 3, human-scene interaction: the HSI skill trained with PPO over the frozen shared decoder.

The policy (the in-betweening encoder, two part-wise Transformers, under the condition
``scene_interaction``, over the frozen shared decoder) sees the proprioception, the previous
action, three history frames from a 30-step window and the next keyframe (the reference frame 5-30
steps ahead of a SAMP sit / lie-down clip, its chair or couch placed in the world) with its time
offset and the seat's pose against the character (a 439-value goal, ``skill_library/scene_interaction/goal.py``);
chair episodes draw a seat height in ``task.seat_height_range`` ([0.40, 0.55] m) with probability
``task.random_seat_probability`` (0.8), the chair and the seated part of the reference raised to it. PPO (``training/algorithms/ppo.py``) with 6 mini-epochs per update, the tracking reward
without the root-height and contact terms, a critic over every observation group (the tracker's
goal, ``privileged``, included). Adam 2e-5 for the encoder alone (the decoder's parameters are
frozen and left out of the policy optimiser), 1e-4 for the critic. Config tree: ``data`` (the
tracking stage's; only the clips with furniture are used), ``env``, ``task``, ``model`` (encoder,
critic), ``algorithm`` (PPO), ``runner``; ``skills`` names the folder of the frozen decoder.
"""

from __future__ import annotations

import os
import platform
from dataclasses import asdict, dataclass, field
from pathlib import Path

import torch

from hetskills_runtime.character.skeleton import NUM_DOFS
from hetskills_runtime.config import load_yaml_config
from hetskills_runtime.env.batched import EnvConfig
from hetskills_runtime.motion.library import MotionLibrary
from skill_library.scene_interaction.encoder import SceneInteractionEncoder, SceneInteractionEncoderConfig
from skill_library.scene_interaction.policy import SceneInteractionPolicy
from skill_library.scene_interaction.task import SceneInteractionTaskConfig, interaction_library, make_scene_interaction_env

from ..algorithms.ppo import PPO, PPOConfig
from ..critic import Critic
from ..runner import OnPolicyRunner, RunnerConfig, rank_world
from .text_to_motion import TextToMotionStage
from .tracking import DataConfig


@dataclass
class SceneInteractionModelConfig:
    encoder: SceneInteractionEncoderConfig = field(default_factory=SceneInteractionEncoderConfig)
    critic_hidden: list[int] = field(default_factory=lambda: [512, 256])
    # A skill folder with a trained checkpoint (same decoder) to start a fresh run's encoder from; empty: a fresh
    # encoder. Not read when the runner has a checkpoint to resume from.
    init_from: str = ""
    # Which skill of init_from: `inbetweening` (its goal widened by the seat, whose columns start at zero) or
    # `scene_interaction` (e.g. the export of the DAgger warm start, training/stages/scene_interaction_distill.py).
    init_skill: str = "inbetweening"

    def __post_init__(self) -> None:
        if self.init_skill not in ("inbetweening", "scene_interaction"):
            raise ValueError(f"model.init_skill must be 'inbetweening' or 'scene_interaction', got {self.init_skill!r}")


@dataclass
class SceneInteractionTrainConfig:
    seed: int = 0
    skills: str = ""  # folder with the frozen shared_decoder; empty = the registry's root
    data: DataConfig = field(default_factory=DataConfig)
    env: EnvConfig = field(default_factory=lambda: EnvConfig(num_envs=64))
    task: SceneInteractionTaskConfig = field(default_factory=SceneInteractionTaskConfig)
    model: SceneInteractionModelConfig = field(default_factory=SceneInteractionModelConfig)
    algorithm: PPOConfig = field(default_factory=lambda: PPOConfig(epochs=6, policy_lr=2e-5, critic_lr=1e-4))
    runner: RunnerConfig = field(default_factory=lambda: RunnerConfig(out="runs/scene_interaction"))


def check_encoder_fits(enc: SceneInteractionEncoderConfig, task: SceneInteractionTaskConfig, decoder) -> None:
    """The encoder writes the decoder's latents and reads the history the task keeps."""
    if (enc.num_parts, enc.latent_dim) != (decoder.config.num_parts, decoder.config.latent_dim):
        raise ValueError(f"model.encoder has {enc.num_parts} parts x {enc.latent_dim}, "
                         f"the shared decoder {decoder.config.num_parts} x {decoder.config.latent_dim}")
    if (task.history_window, task.history_frames) != (enc.history_window, enc.history_frames):
        raise ValueError("task.history_window/history_frames must match model.encoder's (the history the policy reads)")


def load_hsi_config(path: str | Path | None, overrides: dict | None = None) -> SceneInteractionTrainConfig:
    return load_yaml_config(SceneInteractionTrainConfig, path, overrides)


class SceneInteractionStage:
    """The env on the furniture clips, the policy (HSI encoder + frozen decoder), the critic, PPO, the runner."""

    algorithm_name = "ppo"

    def __init__(self, cfg: SceneInteractionTrainConfig, library: MotionLibrary | None = None):
        from hetskills_runtime.skills import load_decoder

        self.cfg, (rank, world) = cfg, rank_world()
        if cfg.runner.torch_threads > 0:
            torch.set_num_threads(cfg.runner.torch_threads)
        torch.manual_seed(cfg.seed)
        decoder, decoder_manifest = load_decoder(cfg.skills or None, frozen=True)  # eval, requires_grad False
        self.decoder_fingerprint, enc = decoder_manifest["fingerprint"], cfg.model.encoder
        check_encoder_fits(enc, cfg.task, decoder)
        self.library = library if library is not None else _library(cfg)
        self.env = make_scene_interaction_env(self.library, cfg.env, cfg.task, seed=cfg.seed + 1000 * rank)
        self.policy = SceneInteractionPolicy(SceneInteractionEncoder(enc), decoder)
        sizes = self.env.observation_sizes
        self.critic = Critic(sum(sizes.values()), cfg.model.critic_hidden)
        self.generator = torch.Generator().manual_seed(cfg.seed + 17 * rank)
        self.ppo = PPO(self.policy, self.critic, cfg.algorithm, cfg.env.num_envs, sizes, NUM_DOFS, enc.num_parts * enc.latent_dim,
                       self.generator, world=world, after_update=self._update_normalizers)
        # Only the encoder learns: the policy optimiser holds its parameters alone.
        self.ppo.policy_opt = torch.optim.Adam(self.policy.encoder.parameters(), lr=cfg.algorithm.policy_lr)
        self.runner = OnPolicyRunner(self.env, self.ppo, cfg.runner, {**asdict(cfg), "decoder_fingerprint": self.decoder_fingerprint},
                                     self.generator, check_resume=self._check_decoder)
        resumable = [self.runner.checkpoint_path] + [Path(p) for p in (cfg.runner.resume_from, cfg.runner.init_from) if p]
        if cfg.model.init_from and not any(p.is_file() for p in resumable):  # a resume would replace the weights anyway
            self._init_encoder(cfg.model.init_from, decoder_manifest)

    def _init_encoder(self, root: str, decoder_manifest: dict) -> None:
        """The encoder from ``root``'s ``model.init_skill`` checkpoint (trained against the same decoder)."""
        from hetskills_runtime.skills import check_compatible, load_skill

        name = self.cfg.model.init_skill
        trained, manifest = load_skill(name, root, frozen=True)
        check_compatible(decoder_manifest, manifest)
        if trained.config.to_dict() != {**self.cfg.model.encoder.to_dict()}:
            raise ValueError(f"model.init_from: {root}'s {name} encoder has config {trained.config.to_dict()}, "
                             f"model.encoder is {self.cfg.model.encoder.to_dict()}")
        if name == "inbetweening":
            self.policy.encoder.load_inbetweening_weights(trained.state_dict())
        else:
            self.policy.encoder.load_state_dict(trained.state_dict())

    def _update_normalizers(self, batch) -> None:
        self.policy.update_normalizers(batch)  # the encoder's; the frozen decoder's normalizer stays
        self.critic.update_normalizer(batch)

    # Stage 2's: a checkpoint of another shared decoder is refused; the runner's loop.
    _check_decoder = TextToMotionStage._check_decoder
    train = TextToMotionStage.train

    def export(self, root: str | Path, weights: str = "last") -> None:
        """``<root>/scene_interaction.{safetensors,json}``, recording the shared decoder's fingerprint."""
        from hetskills_runtime.motion.build import portable_path
        from hetskills_runtime.skills import save_module

        runner = self.runner
        encoder, folder = runner.exported_policy(weights).encoder, self.library.folder  # folder: None for a library built in memory
        training = {"iterations": runner.iteration, "weights": weights, "samples": runner.samples, "wall_time_s": round(runner.wall_time, 1),
                    "machine": f"{platform.machine()} x{os.cpu_count()}", "algorithm": self.algorithm_name, "config": asdict(self.cfg)}
        data = {"library": portable_path(folder) if folder is not None else None, "clips": len(self.library), "split": self.cfg.data.split}
        save_module(Path(root) / "scene_interaction", encoder, {
            "name": "scene_interaction", "kind": "skill", "condition": SceneInteractionEncoder.condition, "config": encoder.config.to_dict(),
            "decoder_fingerprint": self.decoder_fingerprint, "data": data, "training": training})


def _library(cfg: SceneInteractionTrainConfig) -> MotionLibrary:
    from hetskills_runtime.motion.build import default_library_dir

    return interaction_library(cfg.data.library or default_library_dir(), cfg.data.split, cfg.task.reward.contact_window,
                               cfg.data.exclude_content)
