"""Stage 3, human-scene interaction distilled from the frozen tracker (DAgger): a warm start for the PPO stage.

The PPO stage (:mod:`.scene_interaction`) begins from the in-betweening encoder, which never saw a seat input nor
a chair lifted to another height, and its reward does not find sitting at this budget (``docs/motion_completion.md``).
Here the same policy, on the same env (SAMP furniture clips, random seat heights, the 439-value goal), learns from
the tracker instead: the tracker, seeing the (raised) reference's K future frames (the task's ``privileged`` group),
labels every visited state; the loss is stage 3's ``E||a - a_hat||_2 + L_mr + L_ar``. Its export is a
``scene_interaction`` skill, and the PPO stage starts from it with ``model.init_skill: scene_interaction``.

``teacher`` names the skill folder of the tracker (with its shared decoder, which must be the frozen one of
``skills``): a tracker fine-tuned over the frozen decoder (``training/configs/tracking_sit_cpu.yaml``) teaches
sitting without voiding the skills trained against that decoder.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from pathlib import Path

import torch

from hetskills_runtime.character.skeleton import NUM_DOFS
from hetskills_runtime.config import load_yaml_config
from hetskills_runtime.env.batched import EnvConfig
from hetskills_runtime.motion.library import MotionLibrary
from skill_library.scene_interaction.encoder import SceneInteractionEncoder
from skill_library.scene_interaction.policy import SceneInteractionPolicy
from skill_library.scene_interaction.task import SceneInteractionTaskConfig, interaction_library, make_scene_interaction_env

from ..algorithms.distill import Distill, DistillConfig
from ..runner import OnPolicyRunner, RunnerConfig, rank_world
from .scene_interaction import SceneInteractionModelConfig, SceneInteractionStage, check_encoder_fits
from .teacher_data import DistilledData, tracked_clip_ids
from .text_to_motion import TextToMotionStage, teacher_view


@dataclass
class SceneInteractionDistillConfig:
    seed: int = 0
    skills: str = ""  # folder with the frozen shared_decoder; empty = the registry's root
    teacher: str = ""  # folder with the teacher's tracking skill and its shared decoder; empty = skills
    data: DistilledData = field(default_factory=DistilledData)
    env: EnvConfig = field(default_factory=lambda: EnvConfig(num_envs=64))
    task: SceneInteractionTaskConfig = field(default_factory=SceneInteractionTaskConfig)
    model: SceneInteractionModelConfig = field(default_factory=SceneInteractionModelConfig)
    algorithm: DistillConfig = field(default_factory=lambda: DistillConfig(lr=2e-5, lambda_mr=1e-3, lambda_ar=5e-3))
    runner: RunnerConfig = field(default_factory=lambda: RunnerConfig(out="runs/scene_interaction_distill"))


def load_hsi_distill_config(path: str | Path | None, overrides: dict | None = None) -> SceneInteractionDistillConfig:
    return load_yaml_config(SceneInteractionDistillConfig, path, overrides)


class SceneInteractionDistillStage:
    """The env on the furniture clips, the student (HSI encoder + frozen decoder), the frozen tracker, DAgger, the runner."""

    algorithm_name = "dagger"

    def __init__(self, cfg: SceneInteractionDistillConfig, library: MotionLibrary | None = None):
        from hetskills_runtime.skills import load_decoder
        from skill_library.tracking.policy import policy_from_skills

        self.cfg, (rank, _) = cfg, rank_world()
        if cfg.runner.torch_threads > 0:
            torch.set_num_threads(cfg.runner.torch_threads)
        torch.manual_seed(cfg.seed)
        decoder, decoder_manifest = load_decoder(cfg.skills or None, frozen=True)
        self.decoder_fingerprint, enc = decoder_manifest["fingerprint"], cfg.model.encoder
        teacher_root = cfg.teacher or cfg.skills or None
        self.teacher = policy_from_skills(teacher_root)  # the tracker + the shared decoder it was trained with
        if self.teacher.decoder.fingerprint() != self.decoder_fingerprint:
            raise ValueError(f"teacher: the tracker of {teacher_root or 'the shipped skills'} runs another shared decoder "
                             f"({self.teacher.decoder.fingerprint()[:12]}...) than skills' ({self.decoder_fingerprint[:12]}...); "
                             "its actions would not be reachable through the frozen decoder")
        check_encoder_fits(enc, cfg.task, decoder)
        if cfg.task.future_frames != self.teacher.encoder.config.future_frames:
            raise ValueError(f"task.future_frames ({cfg.task.future_frames}) != the tracker's future_frames "
                             f"({self.teacher.encoder.config.future_frames}): the teacher reads that many frames")
        self.library = library if library is not None else _library(cfg)
        self.env = make_scene_interaction_env(self.library, cfg.env, cfg.task, seed=cfg.seed + 1000 * rank)
        self.policy = SceneInteractionPolicy(SceneInteractionEncoder(enc), decoder)
        self.generator = torch.Generator().manual_seed(cfg.seed + 17 * rank)
        sizes = {k: v for k, v in self.env.observation_sizes.items() if k != "privileged"}
        self.distill = Distill(self.policy, self.teacher, cfg.algorithm, cfg.env.num_envs, sizes, NUM_DOFS, enc.num_parts * enc.latent_dim,
                               num_parts=enc.num_parts, frozen=[decoder], generator=self.generator, teacher_view=teacher_view,
                               after_update=self.policy.encoder.update_normalizers)
        self.runner = OnPolicyRunner(self.env, self.distill, cfg.runner, {**asdict(cfg), "decoder_fingerprint": self.decoder_fingerprint},
                                     self.generator, check_resume=self._check_decoder)
        resumable = [self.runner.checkpoint_path] + [Path(p) for p in (cfg.runner.resume_from, cfg.runner.init_from) if p]
        if cfg.model.init_from and not any(p.is_file() for p in resumable):
            self._init_encoder(cfg.model.init_from, decoder_manifest)

    # Stage 2's decoder check on resume and runner loop; the PPO stage's encoder start and export.
    _check_decoder = TextToMotionStage._check_decoder
    train = TextToMotionStage.train
    _init_encoder = SceneInteractionStage._init_encoder
    export = SceneInteractionStage.export


def _library(cfg: SceneInteractionDistillConfig) -> MotionLibrary:
    from hetskills_runtime.motion.build import default_library_dir

    library = interaction_library(cfg.data.library or default_library_dir(), cfg.data.split, cfg.task.reward.contact_window,
                                  cfg.data.exclude_content)
    if not cfg.data.teacher_tracked:
        return library
    ids = [e.id for e in library.entries]
    return MotionLibrary(library.folder, clip_ids=tracked_clip_ids(ids, cfg.data.teacher_tracked), contact_window=cfg.task.reward.contact_window)
