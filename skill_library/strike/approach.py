"""Approach with the path-follow skill, then strike: a composite strike policy built from two shipped skills.

:class:`PathFollowApproach` walks the character to the target with the trained path-follow policy and hands over to the
strike prior's strike prompt when it is close. Each step it turns the strike task's observation (the target's base in
the heading frame) into a path-follow observation (:func:`approach_path`): a straight path from the root toward a
stop point ``stop_gap`` short of the target, with the moving target ``lead`` m ahead of the root and the preview
points ``speed * preview_seconds`` apart after it, clamped to the stop point. Within ``strike_distance`` of the
target's axis and facing it to within ``strike_bearing_deg``, every part follows the strike prompt of the strike
policy's prior (one-hot, no residual), as :class:`~skill_library.strike.steering.StrikeApproachRule` does.

It is stateless (a function of each step's observation), so it runs in any batched strike env, and deterministic;
``act(obs) -> (PD targets, z)`` as :func:`~skill_library.downstream_eval.evaluate_downstream` expects. Used as a
teacher for the strike skill's own gates and residuals and scored by ``scripts/gate_rule_eval.py --task strike
--approach path_follow``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import torch
from torch import Tensor, nn

from skill_library.language_prior import LanguageGuidedPolicy
from skill_library.strike.steering import close_and_facing

__all__ = ["ApproachConfig", "PathFollowApproach", "approach_path"]


@dataclass
class ApproachConfig:
    lead: float = 0.3  # m, the path's moving target ahead of the root
    speed: float = 1.2  # m/s, spacing of the preview points (path follow's cruising speeds are 0.8-1.6)
    stop_gap: float = 0.6  # m, the path ends this far short of the target's axis
    max_bearing_deg: float = 90.0  # a target further off the heading is walked toward along a line this far off it
    strike: int = 3  # the strike prompt's index in the strike policy's prompts
    strike_distance: float = 0.8  # m, root to the target's axis
    strike_bearing_deg: float = 30.0


def approach_path(target_xy: Tensor, cfg: ApproachConfig, future_points: int, preview_seconds: float) -> Tensor:
    """(n, 2 * future_points): path follow's task observation for a target at ``target_xy`` (n, 2), heading frame: the
    points ``lead``, then every ``speed * preview_seconds`` m, along the straight line toward the target up to
    ``stop_gap`` short of it. A target more than ``max_bearing_deg`` off the heading is walked toward along the line
    that far off the heading instead (at least ``lead + 1`` m long), so that the walk turns as it goes."""
    distance = target_xy.norm(dim=-1)
    bearing = torch.atan2(target_xy[:, 1], target_xy[:, 0])
    limit = math.radians(cfg.max_bearing_deg)
    aside = bearing.abs() > limit
    angle = bearing.clamp(-limit, limit)
    direction = torch.stack([angle.cos(), angle.sin()], -1)
    end = torch.where(aside, distance.clamp_min(cfg.stop_gap + cfg.lead + 1.0), distance) - cfg.stop_gap
    ahead = cfg.lead + cfg.speed * preview_seconds * torch.arange(future_points, dtype=target_xy.dtype)
    along = torch.minimum(ahead[None], end.clamp_min(0.0)[:, None])  # (n, K) m along the line
    return (direction[:, None] * along[..., None]).reshape(len(target_xy), -1)


class PathFollowApproach(nn.Module):
    """``walker``: the path-follow policy; ``striker``: the strike policy (its prior's candidates give the strike prompt)."""

    def __init__(self, walker: LanguageGuidedPolicy, striker: LanguageGuidedPolicy, config: ApproachConfig | None = None,
                 future_points: int = 5, preview_seconds: float = 0.5):
        super().__init__()
        if list(walker.part_names) != list(striker.part_names):
            raise ValueError(f"path follow's parts {walker.part_names} differ from strike's {striker.part_names}")
        self.cfg = config or ApproachConfig()
        if not 0 <= self.cfg.strike < striker.prior.num_branches:
            raise ValueError(f"approach: strike prompt {self.cfg.strike} is not one of the strike policy's "
                             f"{striker.prior.num_branches} prompts")
        self.walker, self.striker = walker, striker
        self.part_names = list(striker.part_names)
        self.future_points, self.preview_seconds = future_points, preview_seconds

    def striking(self, task: Tensor) -> Tensor:
        """(n,) bool: close to the target and facing it."""
        return close_and_facing(task[:, :2], self.cfg.strike_distance, self.cfg.strike_bearing_deg)

    @torch.no_grad()
    def choose(self, obs: Mapping[str, Tensor], striker_candidates: Tensor | None = None) -> tuple[Tensor, Tensor]:
        """(z (n, parts * latent), striking (n,) bool). ``striker_candidates``: the strike policy's
        ``prior_candidates(obs)`` if already computed (a distillation rollout has them), else the prior runs on the
        striking rows."""
        task = obs["task"]
        walk_obs = dict(obs)
        walk_obs["task"] = approach_path(task[:, :2], self.cfg, self.future_points, self.preview_seconds)
        z, _ = self.walker.latents(walk_obs)
        strike = self.striking(task)
        if bool(strike.any()):
            if striker_candidates is None:
                candidates = self.striker.prior({k: v[strike] for k, v in obs.items()})
                chosen = torch.cat([candidates[p][:, self.cfg.strike] for p in self.part_names], dim=-1)
            else:
                prior = self.striker.prior
                parts = striker_candidates[strike].reshape(-1, len(self.part_names), prior.num_branches, prior.latent_dim)
                chosen = parts[:, :, self.cfg.strike].flatten(1)
            z[strike] = chosen
        return z, strike

    @torch.no_grad()
    def act(self, obs: Mapping[str, Tensor]) -> tuple[Tensor, Tensor]:
        z, _ = self.choose(obs)
        return self.striker.decode(obs, z), z

