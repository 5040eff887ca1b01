"""The tracking skill's encoder ``F^trc``: part-wise future encoders (paper eq. 2).

``z_p = F_p(s_t, g_t, a_{t-1})`` for each body part p, deterministic, ``latent_dim`` each;
``g_t`` holds K = 2 future reference frames. It reads the observation groups
``proprioception``, ``goal`` and ``history``. For 1-step inference the single known frame
is duplicated into both slots (:func:`duplicate_first_frame`).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict, dataclass, field

import torch
from torch import Tensor, nn

from hetskills_runtime import mlp_kernel
from hetskills_runtime.character.skeleton import NUM_DOFS, part_dof_indices
from hetskills_runtime.constants import FUTURE_FRAMES
from hetskills_runtime.decoder import mlp
from hetskills_runtime.normalizer import RunningNorm
from hetskills_runtime.sim.observations import GOAL_FRAME_DIM, PROPRIO_DIM


@dataclass
class TrackingEncoderConfig:
    num_parts: int = 2
    latent_dim: int = 64
    future_frames: int = FUTURE_FRAMES
    hidden: list[int] = field(default_factory=lambda: [512, 256])

    @classmethod
    def paper(cls, num_parts: int = 2) -> "TrackingEncoderConfig":
        return cls(num_parts, 64, 2, [1024, 1024, 512])

    @property
    def input_dim(self) -> int:
        return PROPRIO_DIM + self.future_frames * GOAL_FRAME_DIM + NUM_DOFS

    def to_dict(self) -> dict:
        return asdict(self)


class TrackingEncoder(nn.Module):
    condition = "tracking"

    def __init__(self, config: TrackingEncoderConfig | None = None):
        super().__init__()
        self.config = cfg = config or TrackingEncoderConfig()
        self.part_names = list(part_dof_indices(cfg.num_parts))
        self.input_norm = RunningNorm(cfg.input_dim)
        self.encoders = nn.ModuleDict({p: mlp([cfg.input_dim, *cfg.hidden, cfg.latent_dim]) for p in self.part_names})

    def inputs(self, obs: Mapping[str, Tensor]) -> Tensor:
        return torch.cat(self.input_pieces(obs), dim=-1)

    def input_pieces(self, obs: Mapping[str, Tensor]) -> tuple[Tensor, Tensor, Tensor]:
        return obs["proprioception"], obs["goal"], obs["history"]

    def forward(self, obs: Mapping[str, Tensor]) -> dict[str, Tensor]:
        pieces = self.input_pieces(obs)
        if pieces[0].shape[0] == 1 and not torch.is_grad_enabled():  # one row: every part in one compiled call
            latents = mlp_kernel.heads(self.encoders, list(self.encoders.values()), pieces, norm=self.input_norm)
            if latents is not None:
                return dict(zip(self.encoders, latents.split(self.config.latent_dim, dim=-1)))
        x = self.input_norm(torch.cat(pieces, dim=-1))
        return {p: enc(x) for p, enc in self.encoders.items()}


def duplicate_first_frame(goal: Tensor, future_frames: int = FUTURE_FRAMES) -> Tensor:
    """(N, K*576) goal with every slot replaced by the first frame: 1-step inference."""
    first = goal[:, :GOAL_FRAME_DIM]
    return first.repeat(1, future_frames)
