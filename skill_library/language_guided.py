"""The checkpointed encoder of a stage-4 downstream skill: the frozen language prior and the trained gates and residuals.

``LanguageGuidedEncoder(config)(obs) -> {part: z_hat_p}`` with ``z_hat_p = sum_m alpha_p^m z_p^m + R_p``
(:mod:`skill_library.language_prior`). Its state dict holds the text-to-motion encoder it was trained
over (``prior.encoder.*``), the prompt embeddings (``prior.prompts``) and the mixture (``mixture.*``),
so the skill runs without the text model. Reads ``proprioception``, ``history``, ``memory``, ``task``. A config with
``use_prior: false`` (the no-prior ablation) has no gates and returns the residuals alone.

A downstream skill subclasses it to set its ``condition`` (the name checked against the manifest), e.g.
:class:`~skill_library.path_follow.encoder.PathFollowEncoder`; ``config_class`` is the config it is built from
(:class:`LanguageGuidedEncoderConfig`, whose ``task_dim`` is the size of the task's ``task`` group).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict, dataclass, field

import torch
from torch import Tensor, nn

from skill_library.language_prior import LanguagePrior, PriorMixture
from skill_library.text_to_motion.encoder import TextToMotionEncoder, TextToMotionEncoderConfig

__all__ = ["LanguageGuidedEncoder", "LanguageGuidedEncoderConfig"]


@dataclass
class LanguageGuidedEncoderConfig:
    prior: TextToMotionEncoderConfig = field(default_factory=TextToMotionEncoderConfig)
    num_branches: int = 3  # M prompts per part
    task_dim: int = 10  # the task observation
    hidden: list[int] = field(default_factory=lambda: [256, 256])
    use_prior: bool = True  # False: the no-prior ablation, z_hat_p = R_p alone (no gates; the prior is carried, never run)

    def __post_init__(self) -> None:
        if isinstance(self.prior, Mapping):
            self.prior = TextToMotionEncoderConfig(**self.prior)

    def to_dict(self) -> dict:
        return asdict(self)


class LanguageGuidedEncoder(nn.Module):
    condition = "language_guided"  # a skill's subclass names its own
    config_class = LanguageGuidedEncoderConfig

    def __init__(self, config: LanguageGuidedEncoderConfig | None = None):
        super().__init__()
        self.config = cfg = config or self.config_class()
        prompts = torch.zeros(cfg.prior.num_parts, cfg.num_branches, cfg.prior.text_dim)
        self.prior = LanguagePrior(TextToMotionEncoder(cfg.prior), prompts)
        self.mixture = PriorMixture(self.prior.part_names, cfg.num_branches, cfg.task_dim, cfg.prior.latent_dim, cfg.hidden,
                                    use_prior=cfg.use_prior)

    def forward(self, obs: Mapping[str, Tensor]) -> dict[str, Tensor]:
        z, _ = self.mixture(obs, self.prior(obs) if self.mixture.use_prior else None)
        return z
