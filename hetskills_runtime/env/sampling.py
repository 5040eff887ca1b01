"""Prioritized motion sampling: clips that fail more often are drawn more often (PHC-style)."""

from __future__ import annotations

import torch
from torch import Tensor


class FailureRateSampler:
    """Draws clip indices with probability proportional to ``failure_rate + floor``.

    The failure rate of a clip is an exponential moving average over its finished episodes
    (1 = the episode ended by early termination, 0 = it ran to the end), starting at
    ``initial`` so unseen clips are drawn often early on.

    With ``groups`` (a group index per clip, e.g. its dataset) and ``group_share`` > 0, that share
    of the draws is spread evenly over the groups (uniformly within each), so a group the others
    out-fail keeps being practised: ``p = (1 - share) p_failure + share p_groups``.

    With ``focus`` (a mask of clips) and ``focus_share`` > 0, that share of the draws goes to the focus
    clips alone, by failure rate among them: a fine-tune that practises one kind of motion (sitting)
    more than the failure rates alone would, without leaving the rest of the library.
    """

    def __init__(self, num_clips: int, generator: torch.Generator, decay: float = 0.9, floor: float = 0.05, initial: float = 1.0,
                 groups: Tensor | None = None, group_share: float = 0.0, focus: Tensor | None = None, focus_share: float = 0.0):
        if not 0.0 <= group_share <= 1.0:
            raise ValueError(f"group_share must be in [0, 1], got {group_share}")
        if not 0.0 <= focus_share <= 1.0 - group_share:
            raise ValueError(f"focus_share must be in [0, 1 - group_share = {1.0 - group_share:g}], got {focus_share}")
        if focus is not None:
            focus = torch.as_tensor(focus, dtype=torch.bool)
            if focus.shape != (num_clips,):
                raise ValueError(f"focus must hold one flag per clip ({num_clips}), got shape {tuple(focus.shape)}")
            if focus_share > 0 and not bool(focus.any()):
                raise ValueError("focus_share > 0 but no clip is in the focus")
        self.failure_rate = torch.full((num_clips,), float(initial))
        self.generator = generator
        self.decay = decay
        self.floor = floor
        self.group_share = group_share if groups is not None else 0.0
        self.even = None
        if groups is not None:
            groups = torch.as_tensor(groups, dtype=torch.long)
            sizes = torch.bincount(groups).float()
            used = int((sizes > 0).sum())
            self.even = 1.0 / (used * sizes[groups])  # each group 1/used, uniform inside it
        self.focus = focus
        self.focus_share = focus_share if focus is not None else 0.0

    def probabilities(self) -> Tensor:
        w = self.failure_rate + self.floor
        p = w / w.sum()
        rest = 1.0 - self.group_share - self.focus_share
        mixed = rest * p
        if self.group_share > 0:
            mixed = mixed + self.group_share * self.even
        if self.focus_share > 0:
            focused = w * self.focus
            mixed = mixed + self.focus_share * focused / focused.sum()
        return mixed

    def sample(self, count: int) -> Tensor:
        return torch.multinomial(self.probabilities(), count, replacement=True, generator=self.generator)

    def update(self, clip_ids: Tensor, failed: Tensor) -> None:
        for clip, fail in zip(clip_ids.tolist(), failed.float().tolist()):
            self.failure_rate[clip] = self.decay * self.failure_rate[clip] + (1 - self.decay) * fail

    def state_dict(self) -> dict:
        return {"failure_rate": self.failure_rate.clone()}

    def load_state_dict(self, state: dict) -> None:
        self.failure_rate = state["failure_rate"].clone()
