"""A steering rule for path follow: the prompt a walker should follow, from where the path's target is.

The rule (:func:`steering_choice`) reads the task observation, the path's targets in the root's heading frame:
a target more than ``threshold_deg`` to the left takes the ``left`` prompt (a walk that turns left), as far to the
right the ``right`` prompt, otherwise the ``straight`` one. :class:`SteeringRuleMixture` is that rule as a mixture
(one-hot weights over the frozen prior's candidates, no residual), so the prior alone can be scored under it
(``scripts/path_follow_steering_rule.py``), and the path-follow stage can warm-start its gates on it
(:mod:`training.stages.steering`).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor, nn

__all__ = ["SteeringRule", "steering_choice", "SteeringRuleMixture"]


@dataclass
class SteeringRule:
    straight: int = 0  # prompt indices (model.prompts_*) of the straight walk and the left and right turns
    left: int = 1
    right: int = 2
    threshold_deg: float = 20.0
    lookahead: int = 1  # which of the task's targets the rule looks at (0: the target now; k: k * preview_seconds ahead)


def steering_choice(task: Tensor, cfg: SteeringRule) -> Tensor:
    """(n,) prompt index from the task observation (n, 2K): (x, y) of the K targets in the heading frame."""
    target = task.reshape(len(task), -1, 2)[:, cfg.lookahead]
    bearing = torch.rad2deg(torch.atan2(target[:, 1], target[:, 0]))
    straight = torch.full_like(bearing, cfg.straight, dtype=torch.long)
    return torch.where(bearing > cfg.threshold_deg, cfg.left, torch.where(bearing < -cfg.threshold_deg, cfg.right, straight))


class SteeringRuleMixture(nn.Module):
    """A :class:`~skill_library.language_prior.PriorMixture` stand-in: every part follows the rule's prompt, no residual."""

    use_prior = True

    def __init__(self, part_names: list[str], num_branches: int, cfg: SteeringRule):
        super().__init__()
        if max(cfg.straight, cfg.left, cfg.right) >= num_branches:
            raise ValueError(f"steering: prompt indices {cfg.straight}, {cfg.left}, {cfg.right} must be below M = {num_branches}")
        self.part_names, self.num_branches, self.cfg = list(part_names), num_branches, cfg

    def forward(self, obs, candidates) -> tuple[dict[str, Tensor], dict[str, Tensor]]:
        weights = nn.functional.one_hot(steering_choice(obs["task"], self.cfg), self.num_branches).to(obs["task"].dtype)
        z = {p: (weights.unsqueeze(-1) * candidates[p]).sum(1) for p in self.part_names}
        return z, {p: weights for p in self.part_names}


