"""The path-follow skill's encoder: the frozen language prior and the trained gates and residuals, one checkpoint.

``PathFollowEncoder(config)(obs) -> {part: z_hat_p}`` with ``z_hat_p = sum_m alpha_p^m z_p^m + R_p``
(:mod:`skill_library.language_prior`). Its state dict holds the text-to-motion encoder it was trained
over (``prior.encoder.*``), the prompt embeddings (``prior.prompts``) and the mixture (``mixture.*``),
so the skill runs without the text model. Reads ``proprioception``, ``history``, ``memory``, ``task``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict, dataclass, field

import torch
from torch import Tensor, nn

from skill_library.language_prior import LanguagePrior, PriorMixture
from skill_library.text_to_motion.encoder import TextToMotionEncoder, TextToMotionEncoderConfig


@dataclass
class PathFollowEncoderConfig:
    prior: TextToMotionEncoderConfig = field(default_factory=TextToMotionEncoderConfig)
    num_branches: int = 3  # M prompts per part
    task_dim: int = 10  # the task observation (2 x future points)
    hidden: list[int] = field(default_factory=lambda: [256, 256])

    def __post_init__(self) -> None:
        if isinstance(self.prior, Mapping):
            self.prior = TextToMotionEncoderConfig(**self.prior)

    def to_dict(self) -> dict:
        return asdict(self)


class PathFollowEncoder(nn.Module):
    condition = "path_follow"

    def __init__(self, config: PathFollowEncoderConfig | None = None):
        super().__init__()
        self.config = cfg = config or PathFollowEncoderConfig()
        prompts = torch.zeros(cfg.prior.num_parts, cfg.num_branches, cfg.prior.text_dim)
        self.prior = LanguagePrior(TextToMotionEncoder(cfg.prior), prompts)
        self.mixture = PriorMixture(self.prior.part_names, cfg.num_branches, cfg.task_dim, cfg.prior.latent_dim, cfg.hidden)

    def forward(self, obs: Mapping[str, Tensor]) -> dict[str, Tensor]:
        z, _ = self.mixture(obs, self.prior(obs))
        return z
