"""An approach-and-strike rule for strike: walk toward the target (steering as path follow does), strike when close.

:class:`StrikeApproachRule` reads the task observation (the target's base in the heading frame, then its up axis):
within ``strike_distance`` of the target and facing it to within ``strike_bearing_deg``, the ``strike`` prompt
(a push or a kick); otherwise the straight walk, or the left or right turn when the target lies more than
``threshold_deg`` to that side. As a :class:`~skill_library.gate_rules.RuleMixture` it scores the prior alone
(``scripts/gate_rule_eval.py --task strike``) and warm-starts the strike gates (:mod:`training.stages.steering`).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor

from skill_library.path_follow.steering import bearing_choice

__all__ = ["StrikeApproachRule", "close_and_facing"]


def close_and_facing(target_xy: Tensor, distance: float, bearing_deg: float) -> Tensor:
    """(n,) bool: the target (n, 2, heading frame) within ``distance`` m and within ``bearing_deg`` of the heading."""
    bearing = torch.rad2deg(torch.atan2(target_xy[:, 1], target_xy[:, 0])).abs()
    return (target_xy.norm(dim=-1) < distance) & (bearing < bearing_deg)


@dataclass
class StrikeApproachRule:
    straight: int = 0  # prompt indices (model.prompts_*): the straight walk, the left and right turns, the strike
    left: int = 1
    right: int = 2
    strike: int = 3
    threshold_deg: float = 20.0
    strike_distance: float = 0.8  # m, horizontal, root to the target's axis
    strike_bearing_deg: float = 30.0

    def choice(self, task: Tensor) -> Tensor:
        target = task[:, :2]
        walk = bearing_choice(target, self.straight, self.left, self.right, self.threshold_deg)
        return torch.where(close_and_facing(target, self.strike_distance, self.strike_bearing_deg), self.strike, walk)

    def prompt_indices(self) -> tuple[int, ...]:
        return self.straight, self.left, self.right, self.strike
