"""Prioritized motion sampling: clips that fail more often are drawn more often (PHC-style)."""

from __future__ import annotations

import torch
from torch import Tensor


class FailureRateSampler:
    """Draws clip indices with probability proportional to ``failure_rate + floor``.

    The failure rate of a clip is an exponential moving average over its finished episodes
    (1 = the episode ended by early termination, 0 = it ran to the end), starting at
    ``initial`` so unseen clips are drawn often early on.
    """

    def __init__(self, num_clips: int, generator: torch.Generator, decay: float = 0.9, floor: float = 0.05, initial: float = 1.0):
        self.failure_rate = torch.full((num_clips,), float(initial))
        self.generator = generator
        self.decay = decay
        self.floor = floor

    def probabilities(self) -> Tensor:
        w = self.failure_rate + self.floor
        return w / w.sum()

    def sample(self, count: int) -> Tensor:
        return torch.multinomial(self.probabilities(), count, replacement=True, generator=self.generator)

    def update(self, clip_ids: Tensor, failed: Tensor) -> None:
        for clip, fail in zip(clip_ids.tolist(), failed.float().tolist()):
            self.failure_rate[clip] = self.decay * self.failure_rate[clip] + (1 - self.decay) * fail

    def state_dict(self) -> dict:
        return {"failure_rate": self.failure_rate.clone()}

    def load_state_dict(self, state: dict) -> None:
        self.failure_rate = state["failure_rate"].clone()
