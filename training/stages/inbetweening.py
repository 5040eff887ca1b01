"""Stage 3, motion in-betweening: the keyframe skill distilled from the frozen tracker with DAgger.

The student (two part-wise Transformer encoders over the frozen shared decoder) sees the
proprioception, the previous action, three history frames from a 30-step window and the next
keyframe (the reference frame 5-30 steps ahead, drawn again once reached) with its time offset;
the frozen stage-1 tracker, seeing its own K-frame goal (the task's ``privileged`` group), labels
every visited state. The loss is ``E||a - a_hat||_2`` after the decoder plus ``L_mr`` and ``L_ar``
(the paper: "both L_mr and L_ar are applied ... temporally coherent transitions across
keyframes"; the appendix defaults 1e-3 and 5e-3). Adam at 2e-5. Config tree: ``data`` (the
tracking stage's: library, split, excluded content), ``env``, ``task`` (the tracking task's
episodes, the keyframe range, the history), ``model``, ``algorithm`` (Distill), ``runner``;
``skills`` names the folder of the frozen decoder and tracker.

The shape of the VR tracking stage (:mod:`.vr_tracking`), whose teacher check, decoder check on
resume and ``train`` are shared as they are.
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
from skill_library.inbetweening.encoder import InbetweeningEncoder, InbetweeningEncoderConfig
from skill_library.inbetweening.policy import InbetweeningPolicy
from skill_library.inbetweening.task import InbetweeningTaskConfig, make_inbetweening_env

from ..algorithms.distill import Distill, DistillConfig
from ..runner import OnPolicyRunner, RunnerConfig, rank_world
from .text_to_motion import teacher_view
from .teacher_data import DistilledData, distilled_library
from .vr_tracking import VRTrackingStage


@dataclass
class InbetweeningModelConfig:
    encoder: InbetweeningEncoderConfig = field(default_factory=InbetweeningEncoderConfig)


@dataclass
class InbetweeningTrainConfig:
    seed: int = 0
    skills: str = ""  # folder with the frozen shared_decoder and tracking teacher; empty = the registry's root
    data: DistilledData = field(default_factory=DistilledData)
    env: EnvConfig = field(default_factory=lambda: EnvConfig(num_envs=64))
    task: InbetweeningTaskConfig = field(default_factory=InbetweeningTaskConfig)
    model: InbetweeningModelConfig = field(default_factory=InbetweeningModelConfig)
    algorithm: DistillConfig = field(default_factory=lambda: DistillConfig(lr=2e-5, lambda_mr=1e-3, lambda_ar=5e-3))
    runner: RunnerConfig = field(default_factory=lambda: RunnerConfig(out="runs/inbetweening"))


def load_inbetween_config(path: str | Path | None, overrides: dict | None = None) -> InbetweeningTrainConfig:
    return load_yaml_config(InbetweeningTrainConfig, path, overrides)


class InbetweeningStage:
    def __init__(self, cfg: InbetweeningTrainConfig, library: MotionLibrary | None = None):
        from hetskills_runtime.skills import load_decoder
        from skill_library.tracking.policy import policy_from_skills

        self.cfg, (rank, _) = cfg, rank_world()
        if cfg.runner.torch_threads > 0:
            torch.set_num_threads(cfg.runner.torch_threads)
        torch.manual_seed(cfg.seed)
        self.teacher = policy_from_skills(cfg.skills or None)  # frozen tracker + the shared decoder it was trained with
        decoder, decoder_manifest = load_decoder(cfg.skills or None, frozen=True)
        self.decoder_fingerprint, enc = decoder_manifest["fingerprint"], cfg.model.encoder
        if (enc.num_parts, enc.latent_dim) != (decoder.config.num_parts, decoder.config.latent_dim):
            raise ValueError(f"model.encoder has {enc.num_parts} parts x {enc.latent_dim}, "
                             f"the shared decoder {decoder.config.num_parts} x {decoder.config.latent_dim}")
        if cfg.task.future_frames != self.teacher.encoder.config.future_frames:
            raise ValueError(f"task.future_frames ({cfg.task.future_frames}) != the tracker's future_frames "
                             f"({self.teacher.encoder.config.future_frames}): the teacher reads that many frames")
        if (cfg.task.history_window, cfg.task.history_frames) != (enc.history_window, enc.history_frames):
            raise ValueError("task.history_window/history_frames must match model.encoder's (the history the student reads)")
        self.library = library if library is not None else _library(cfg)
        self.env = make_inbetweening_env(self.library, cfg.env, cfg.task, seed=cfg.seed + 1000 * rank)
        self.policy = InbetweeningPolicy(InbetweeningEncoder(enc), decoder)
        self.generator = torch.Generator().manual_seed(cfg.seed + 17 * rank)
        self.distill = Distill(self.policy, self.teacher, cfg.algorithm, cfg.env.num_envs,
                               {k: v for k, v in self.env.observation_sizes.items() if k != "privileged"}, NUM_DOFS,
                               enc.num_parts * enc.latent_dim, num_parts=enc.num_parts, frozen=[decoder], generator=self.generator,
                               teacher_view=teacher_view, after_update=self.policy.encoder.update_normalizers)
        self.runner = OnPolicyRunner(self.env, self.distill, cfg.runner, {**asdict(cfg), "decoder_fingerprint": self.decoder_fingerprint},
                                     self.generator, check_resume=self._check_decoder)

    # The VR stage's (stage 2's): a checkpoint of another shared decoder is refused; the runner's loop.
    _check_decoder = VRTrackingStage._check_decoder
    train = VRTrackingStage.train

    def export(self, root: str | Path, weights: str = "last") -> None:
        """``<root>/inbetweening.{safetensors,json}``, recording the shared decoder's fingerprint."""
        from hetskills_runtime.motion.build import portable_path
        from hetskills_runtime.skills import save_module

        runner = self.runner
        encoder, folder = runner.exported_policy(weights).encoder, self.library.folder  # folder: None for a library built in memory
        training = {"iterations": runner.iteration, "weights": weights, "samples": runner.samples, "wall_time_s": round(runner.wall_time, 1),
                    "machine": f"{platform.machine()} x{os.cpu_count()}", "config": asdict(self.cfg)}
        data = {"library": portable_path(folder) if folder is not None else None, "clips": len(self.library), "split": self.cfg.data.split}
        save_module(Path(root) / "inbetweening", encoder, {
            "name": "inbetweening", "kind": "skill", "condition": InbetweeningEncoder.condition, "config": encoder.config.to_dict(),
            "decoder_fingerprint": self.decoder_fingerprint, "data": data, "training": training})


def _library(cfg: InbetweeningTrainConfig) -> MotionLibrary:
    return distilled_library(cfg.data, cfg.task.reward.contact_window)
