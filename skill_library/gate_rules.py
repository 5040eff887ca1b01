"""Hand-written gate rules: a prompt chosen per step from the task observation, as a stand-in for a trained mixture.

A rule is any object with ``choice(task) -> (n,) prompt index`` and ``prompt_indices() -> the indices it may pick``
(:class:`~skill_library.path_follow.steering.SteeringRule`: turn toward the path's target;
:class:`~skill_library.strike.steering.StrikeApproachRule`: walk up to a target, then strike). :class:`RuleMixture`
is a rule as a :class:`~skill_library.language_prior.PriorMixture` stand-in (one-hot weights over the frozen
prior's candidates, the same prompt for every part, no residual): the prior alone can be scored under a rule
(``scripts/gate_rule_eval.py``), and a downstream stage can warm-start its gates on one (:mod:`training.stages.steering`).
"""

from __future__ import annotations

from typing import Protocol

from torch import Tensor, nn

__all__ = ["GateRule", "RuleMixture"]


class GateRule(Protocol):
    def choice(self, task: Tensor) -> Tensor: ...

    def prompt_indices(self) -> tuple[int, ...]: ...


class RuleMixture(nn.Module):
    """Every part follows the rule's prompt, no residual."""

    use_prior = True

    def __init__(self, part_names: list[str], num_branches: int, rule: GateRule):
        super().__init__()
        if max(rule.prompt_indices()) >= num_branches:
            raise ValueError(f"gate rule: prompt indices {', '.join(map(str, rule.prompt_indices()))} must be below M = {num_branches}")
        self.part_names, self.num_branches, self.rule = list(part_names), num_branches, rule

    def forward(self, obs, candidates) -> tuple[dict[str, Tensor], dict[str, Tensor]]:
        weights = nn.functional.one_hot(self.rule.choice(obs["task"]), self.num_branches).to(obs["task"].dtype)
        z = {p: (weights.unsqueeze(-1) * candidates[p]).sum(1) for p in self.part_names}
        return z, {p: weights for p in self.part_names}
