"""A steering rule for path follow: the prompt a walker should follow, from where the path's target is.

The rule (:func:`steering_choice`) reads the task observation, the path's targets in the root's heading frame:
a target more than ``threshold_deg`` to the left takes the ``left`` prompt (a walk that turns left), as far to the
right the ``right`` prompt, otherwise the ``straight`` one. As a :class:`~skill_library.gate_rules.RuleMixture` it
scores the prior alone (``scripts/gate_rule_eval.py``) and warm-starts the path-follow gates
(:mod:`training.stages.steering`).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor

__all__ = ["SteeringRule", "steering_choice", "bearing_choice"]


@dataclass
class SteeringRule:
    straight: int = 0  # prompt indices (model.prompts_*) of the straight walk and the left and right turns
    left: int = 1
    right: int = 2
    threshold_deg: float = 20.0
    lookahead: int = 1  # which of the task's targets the rule looks at (0: the target now; k: k * preview_seconds ahead)

    def choice(self, task: Tensor) -> Tensor:
        return steering_choice(task, self)

    def prompt_indices(self) -> tuple[int, ...]:
        return self.straight, self.left, self.right


def bearing_choice(target_xy: Tensor, straight: int, left: int, right: int, threshold_deg: float) -> Tensor:
    """(n,) the left prompt for a target (n, 2) in the heading frame more than ``threshold_deg`` to the left, the
    right prompt as far to the right, otherwise the straight one."""
    bearing = torch.rad2deg(torch.atan2(target_xy[:, 1], target_xy[:, 0]))
    ahead = torch.full_like(bearing, straight, dtype=torch.long)
    return torch.where(bearing > threshold_deg, left, torch.where(bearing < -threshold_deg, right, ahead))


def steering_choice(task: Tensor, cfg: SteeringRule) -> Tensor:
    """(n,) prompt index from the task observation (n, 2K): (x, y) of the K targets in the heading frame."""
    target = task.reshape(len(task), -1, 2)[:, cfg.lookahead]
    return bearing_choice(target, cfg.straight, cfg.left, cfg.right, cfg.threshold_deg)
