"""Stage 3, VR tracking: the sparse-goal skill distilled from the frozen tracker with DAgger.

The student (one four-layer MLP prior over the frozen shared decoder) sees the proprioception, the
previous action and the next reference frame's head and hands; the frozen stage-1 tracker, seeing
its own K-frame goal (the task's ``privileged`` group), labels every visited state. The loss is
``E||a - a_hat||_2`` after the decoder plus ``L_mr``; the paper omits ``L_ar`` here (``lambda_ar = 0``:
logged, not weighted). Adam at 2e-5. Config tree: ``data`` (the tracking stage's: library, split,
excluded content), ``env``, ``task`` (the tracking task's episodes), ``model``, ``algorithm``
(Distill), ``runner``; ``skills`` names the folder of the frozen decoder and tracker.

The shape of stage 2 (:mod:`.text_to_motion`): its teacher view, decoder check on resume and
``train`` are shared as they are.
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
from skill_library.vr_tracking.encoder import VRTrackingEncoder, VRTrackingEncoderConfig
from skill_library.vr_tracking.policy import VRTrackingPolicy
from skill_library.vr_tracking.task import VRTrackingTaskConfig, make_vr_env

from ..algorithms.distill import Distill, DistillConfig
from ..runner import OnPolicyRunner, RunnerConfig, rank_world
from .text_to_motion import TextToMotionStage, teacher_view
from .teacher_data import DistilledData, distilled_library


@dataclass
class VRTrackingModelConfig:
    encoder: VRTrackingEncoderConfig = field(default_factory=VRTrackingEncoderConfig)


@dataclass
class VRTrackingTrainConfig:
    seed: int = 0
    skills: str = ""  # folder with the frozen shared_decoder and tracking teacher; empty = the registry's root
    data: DistilledData = field(default_factory=DistilledData)
    env: EnvConfig = field(default_factory=lambda: EnvConfig(num_envs=64))
    task: VRTrackingTaskConfig = field(default_factory=VRTrackingTaskConfig)
    model: VRTrackingModelConfig = field(default_factory=VRTrackingModelConfig)
    algorithm: DistillConfig = field(default_factory=lambda: DistillConfig(lr=2e-5, lambda_mr=1e-3, lambda_ar=0.0))
    runner: RunnerConfig = field(default_factory=lambda: RunnerConfig(out="runs/vr_tracking"))


def load_vr_config(path: str | Path | None, overrides: dict | None = None) -> VRTrackingTrainConfig:
    return load_yaml_config(VRTrackingTrainConfig, path, overrides)


class VRTrackingStage:
    def __init__(self, cfg: VRTrackingTrainConfig, library: MotionLibrary | None = None):
        from hetskills_runtime.skills import load_decoder
        from skill_library.tracking.policy import policy_from_skills

        self.cfg = cfg
        rank, _ = rank_world()
        if cfg.runner.torch_threads > 0:
            torch.set_num_threads(cfg.runner.torch_threads)
        torch.manual_seed(cfg.seed)
        skills = cfg.skills or None
        self.teacher = policy_from_skills(skills)  # frozen tracker + the shared decoder it was trained with
        decoder, decoder_manifest = load_decoder(skills, frozen=True)
        self.decoder_fingerprint = decoder_manifest["fingerprint"]
        enc, dec = cfg.model.encoder, decoder.config
        if (enc.num_parts, enc.latent_dim) != (dec.num_parts, dec.latent_dim):
            raise ValueError(f"model.encoder has {enc.num_parts} parts x {enc.latent_dim}, the shared decoder {dec.num_parts} x {dec.latent_dim}")
        if cfg.task.future_frames != self.teacher.encoder.config.future_frames:
            raise ValueError(f"task.future_frames ({cfg.task.future_frames}) != the tracker's future_frames "
                             f"({self.teacher.encoder.config.future_frames}): the teacher reads that many frames")
        if library is None:
            library = distilled_library(cfg.data, cfg.task.reward.contact_window)
        self.library = library
        self.env = make_vr_env(library, cfg.env, cfg.task, seed=cfg.seed + 1000 * rank)
        self.policy = VRTrackingPolicy(VRTrackingEncoder(enc), decoder)
        sizes = {k: v for k, v in self.env.observation_sizes.items() if k != "privileged"}
        self.generator = torch.Generator().manual_seed(cfg.seed + 17 * rank)
        self.distill = Distill(self.policy, self.teacher, cfg.algorithm, cfg.env.num_envs, sizes, NUM_DOFS, enc.num_parts * enc.latent_dim,
                               num_parts=enc.num_parts, frozen=[decoder], generator=self.generator, teacher_view=teacher_view,
                               after_update=self.policy.encoder.update_normalizers)
        config = {**asdict(cfg), "decoder_fingerprint": self.decoder_fingerprint}
        self.runner = OnPolicyRunner(self.env, self.distill, cfg.runner, config, self.generator, check_resume=self._check_decoder)

    # Stage 2's: a checkpoint of another shared decoder is refused; the runner's loop.
    _check_decoder = TextToMotionStage._check_decoder
    train = TextToMotionStage.train

    def export(self, root: str | Path, weights: str = "last") -> None:
        """``<root>/vr_tracking.{safetensors,json}``, recording the shared decoder's fingerprint."""
        from hetskills_runtime.motion.build import portable_path
        from hetskills_runtime.skills import save_module

        policy, runner = self.runner.exported_policy(weights), self.runner
        folder = self.library.folder  # None for a library built in memory (tests)
        save_module(Path(root) / "vr_tracking", policy.encoder, {
            "name": "vr_tracking", "kind": "skill", "condition": VRTrackingEncoder.condition,
            "config": policy.encoder.config.to_dict(), "decoder_fingerprint": self.decoder_fingerprint,
            "data": {"library": portable_path(folder) if folder is not None else None, "clips": len(self.library), "split": self.cfg.data.split},
            "training": {"iterations": runner.iteration, "weights": weights, "samples": runner.samples,
                         "wall_time_s": round(runner.wall_time, 1), "machine": f"{platform.machine()} x{os.cpu_count()}",
                         "config": asdict(self.cfg)},
        })
