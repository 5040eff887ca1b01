"""The text-to-motion encoder over the frozen shared decoder: observation groups -> PD targets."""

from __future__ import annotations

from collections.abc import Mapping

import torch
from torch import Tensor, nn

from hetskills_runtime.decoder import SharedDecoder

from .encoder import TextToMotionEncoder


class TextToMotionPolicy(nn.Module):
    """``(PD targets, concatenated latents)`` from the groups proprioception, history, goal, memory."""

    def __init__(self, encoder: TextToMotionEncoder, decoder: SharedDecoder):
        super().__init__()
        self.encoder, self.decoder = encoder, decoder
        self.num_parts = len(decoder.part_names)

    def forward(self, obs: Mapping[str, Tensor]) -> tuple[Tensor, Tensor]:
        latents = self.encoder(obs)
        action = self.decoder(obs["proprioception"], latents)
        return action, torch.cat([latents[p] for p in self.decoder.part_names], dim=-1)
