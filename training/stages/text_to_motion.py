"""Stage 2: the text-to-motion skill, distilled from the frozen tracker with DAgger (Motion Intuition Distillation).

The student (two part-wise Transformer encoders over the frozen shared decoder) acts; the frozen
stage-1 tracker, seeing the aligned reference future, labels every visited state; the loss is
``E||a - a_hat||_2`` after the decoder plus ``L_mr`` and ``L_ar`` (``training/algorithms/distill.py``).
Config tree: ``data`` (the captioned clips, 2-9 s), ``env``, ``task`` (RSI / RMI), ``model``,
``algorithm`` (Distill), ``runner``; ``skills`` names the folder of the frozen decoder and tracker.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from pathlib import Path

import torch

from hetskills_runtime.character.skeleton import NUM_DOFS
from hetskills_runtime.config import load_yaml_config
from hetskills_runtime.env.batched import BatchedEnv, EnvConfig
from hetskills_runtime.env.observation import Observation
from hetskills_runtime.motion.library import Manifest, MotionLibrary
from skill_library.text_to_motion.encoder import TextToMotionEncoder, TextToMotionEncoderConfig
from skill_library.text_to_motion.policy import TextToMotionPolicy
from skill_library.text_to_motion.task import CaptionEmbeddings, TextToMotionTask, TextToMotionTaskConfig

from ..algorithms.distill import Distill, DistillConfig
from ..runner import OnPolicyRunner, RunnerConfig, rank_world
from .teacher_data import tracked_clip_ids


@dataclass
class CaptionedClips:
    library: str = ""  # library folder; empty = the default library
    split: str = "train"
    min_seconds: float = 2.0  # the paper drops clips shorter than 2 s or longer than 9 s for this stage
    max_seconds: float = 9.0
    text_cache: str = ""  # caption embeddings, computed once; empty: text_embeddings.safetensors in the library folder
    teacher_tracked: str = ""  # the teacher's tracking evaluation: train on the clips it tracks (training/stages/teacher_data.py)


@dataclass
class TextToMotionModelConfig:
    encoder: TextToMotionEncoderConfig = field(default_factory=TextToMotionEncoderConfig)


@dataclass
class TextToMotionTrainConfig:
    seed: int = 0
    skills: str = ""  # folder with the frozen shared_decoder and tracking teacher; empty = the registry's root
    data: CaptionedClips = field(default_factory=CaptionedClips)
    env: EnvConfig = field(default_factory=lambda: EnvConfig(num_envs=64))
    task: TextToMotionTaskConfig = field(default_factory=TextToMotionTaskConfig)
    model: TextToMotionModelConfig = field(default_factory=TextToMotionModelConfig)
    algorithm: DistillConfig = field(default_factory=DistillConfig)
    runner: RunnerConfig = field(default_factory=lambda: RunnerConfig(out="runs/text_to_motion"))


def load_t2m_config(path: str | Path | None, overrides: dict | None = None) -> TextToMotionTrainConfig:
    return load_yaml_config(TextToMotionTrainConfig, path, overrides)


def captioned_clip_ids(folder: Path, split: str, min_seconds: float, max_seconds: float, teacher_tracked: str | Path = "") -> list[str]:
    entries = Manifest.read(folder).clips
    ids = [e.id for e in entries if e.split == split and e.captions and min_seconds <= e.duration <= max_seconds]
    if not ids:
        raise ValueError(f"{folder}: no {split} clips with captions between {min_seconds:g} and {max_seconds:g} s")
    return tracked_clip_ids(ids, teacher_tracked) if teacher_tracked else ids


def teacher_view(obs: Observation) -> Observation:
    """What the tracker sees: the proprioception, the reference future and the previous action."""
    return Observation(proprioception=obs["proprioception"], goal=obs["privileged"], history=obs["history"])


class TextToMotionStage:
    def __init__(self, cfg: TextToMotionTrainConfig, library: MotionLibrary | None = None, encode=None):
        from hetskills_runtime.skills import load_decoder
        from skill_library.tracking.policy import policy_from_skills

        self.cfg = cfg
        rank, world = rank_world()
        if cfg.runner.torch_threads > 0:
            torch.set_num_threads(cfg.runner.torch_threads)
        torch.manual_seed(cfg.seed)
        skills = cfg.skills or None
        self.teacher = policy_from_skills(skills)  # frozen tracker + the shared decoder it was trained with
        decoder, decoder_manifest = load_decoder(skills, frozen=True)
        self.decoder_fingerprint = decoder_manifest["fingerprint"]
        if library is None:
            from hetskills_runtime.motion.build import default_library_dir

            folder = Path(cfg.data.library or default_library_dir())
            ids = captioned_clip_ids(folder, cfg.data.split, cfg.data.min_seconds, cfg.data.max_seconds, cfg.data.teacher_tracked)
            library = MotionLibrary(folder, clip_ids=ids, contact_window=cfg.task.reward.contact_window)
        self.library = library
        if encode is None:
            from skill_library.text_to_motion.skill import text_encoder

            from skill_library.text_to_motion.eval import default_text_cache

            cache = cfg.data.text_cache or default_text_cache(library.folder)

            def encode(sentences):
                return text_encoder().encode_cached(sentences, cache=cache)
        captions = CaptionEmbeddings.of([e.captions for e in library.entries], encode)
        self.env = BatchedEnv(TextToMotionTask(library, captions, cfg.task), cfg.env, seed=cfg.seed + 1000 * rank)
        self.policy = TextToMotionPolicy(TextToMotionEncoder(cfg.model.encoder), decoder)
        residual = cfg.model.encoder.residual_future
        sizes = {k: v for k, v in self.env.observation_sizes.items() if k != "privileged" or residual}
        self.generator = torch.Generator().manual_seed(cfg.seed + 17 * rank)
        latents = decoder.config.num_parts * decoder.config.latent_dim
        self.distill = Distill(self.policy, self.teacher, cfg.algorithm, cfg.env.num_envs, sizes, NUM_DOFS, latents,
                               num_parts=decoder.config.num_parts, frozen=[decoder], generator=self.generator,
                               teacher_view=teacher_view, after_update=self.policy.encoder.update_normalizers,
                               student_sees_privileged=residual)
        config = {**asdict(cfg), "decoder_fingerprint": self.decoder_fingerprint}
        self.runner = OnPolicyRunner(self.env, self.distill, cfg.runner, config, self.generator, check_resume=self._check_decoder)

    def _check_decoder(self, path: Path, saved: dict) -> None:
        theirs = saved.get("decoder_fingerprint")
        if theirs != self.decoder_fingerprint:
            raise ValueError(f"{path}: trained against shared decoder {str(theirs)[:12]}, not this one ({self.decoder_fingerprint[:12]}); "
                             "a new decoder needs a new run (a new runner.out, --set runner.resume_from=)")

    def train(self, iterations: int | None = None, log=None) -> dict:
        return self.runner.learn(iterations, log)

    def export(self, root: str | Path, weights: str = "last") -> None:
        """``<root>/text_to_motion.{safetensors,json}``, recording the shared decoder's fingerprint."""
        import os
        import platform

        from hetskills_runtime.motion.build import portable_path
        from hetskills_runtime.skills import save_module

        policy = self.runner.exported_policy(weights)
        runner = self.runner
        save_module(Path(root) / "text_to_motion", policy.encoder, {
            "name": "text_to_motion", "kind": "skill", "condition": TextToMotionEncoder.condition,
            "config": policy.encoder.config.to_dict(), "decoder_fingerprint": self.decoder_fingerprint,
            "data": {"library": portable_path(self.library.folder), "clips": len(self.library), "split": self.cfg.data.split,
                     "teacher_tracked": self.cfg.data.teacher_tracked},
            "training": {"iterations": runner.iteration, "weights": weights, "samples": runner.samples,
                         "wall_time_s": round(runner.wall_time, 1), "machine": f"{platform.machine()} x{os.cpu_count()}",
                         "config": asdict(self.cfg)},
        })
