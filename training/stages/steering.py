"""The optional gate warm start of a downstream task: the gates first learn to pick the prompt that a rule picks.

:func:`warm_start_gates` rolls out a gate rule (:mod:`skill_library.gate_rules`; path follow's steering rule,
:mod:`skill_library.path_follow.steering`, or strike's approach-and-strike rule, :mod:`skill_library.strike.steering`)
as one-hot weights over the frozen prior's candidates (no residual) with the latent exploration noise, then fits
every part's gate to the rule's choices (cross-entropy on the states visited) and leaves the residuals at zero;
PPO goes on from there. A stage runs it on a fresh run when its config's ``steering.env_steps`` > 0. Why: with
2,048 samples per iteration PPO did not find the steering itself (its gates stayed near uniform and the character
walked about 70 degrees off the target's direction, ``docs/downstream.md``); the rule is the few lines of knowledge
"turn toward the target" that the paper's GPU-scale PPO discovers on its own ("walk up to it, then strike" for strike). The
gates, residuals and critic still learn only from the task reward after.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

from skill_library.gate_rules import RuleMixture
from skill_library.language_prior import LanguageGuidedPolicy
from skill_library.path_follow.steering import SteeringRule
from skill_library.strike.steering import StrikeApproachRule

__all__ = ["GateWarmStart", "SteeringConfig", "StrikeSteeringConfig", "warm_start_gates"]


@dataclass
class GateWarmStart:
    env_steps: int = 0  # steps of the rule-steered rollout (x num_envs samples); 0: no warm start
    epochs: int = 30
    learning_rate: float = 1.0e-3


@dataclass
class SteeringConfig(GateWarmStart, SteeringRule):
    """Path follow's: the steering rule's fields, then the warm start's."""


@dataclass
class StrikeSteeringConfig(GateWarmStart, StrikeApproachRule):
    """Strike's: the approach-and-strike rule's fields, then the warm start's."""


def warm_start_gates(stage, cfg: GateWarmStart, log=None) -> int:
    """Fits the gates of ``stage.policy`` (a LanguageGuidedPolicy) to the rule on a rule-steered rollout of
    ``cfg.env_steps`` steps (latent noise of the stage's exploration start); returns the samples used."""
    policy, env, generator = stage.policy, stage.env, stage.generator
    mixture = policy.mixture
    if not mixture.use_prior:
        raise ValueError("steering warm start: the no-prior ablation has no gates")
    # The same frozen prior and decoder, the rule in place of the trainable mixture.
    steered = LanguageGuidedPolicy(policy.prior, RuleMixture(policy.part_names, mixture.num_branches, cfg), policy.decoder)
    std = float(torch.exp(torch.tensor(stage.cfg.exploration.log_std_start)))
    observations, choices = [], []
    obs = env.reset()
    with torch.no_grad():
        for _ in range(cfg.env_steps):
            mixture.update_normalizers(obs)
            stage.critic.update_normalizer(obs)
            latent, alpha = steered.latents(obs)
            observations.append({k: obs[k] for k in ("proprioception", "history", "task")})
            choices.append(alpha[policy.part_names[0]].argmax(-1))  # one-hot, the same prompt for every part
            obs = env.step(policy.decode(obs, latent + std * torch.randn(latent.shape, generator=generator)))[0]
    data = {k: torch.cat([o[k] for o in observations]) for k in observations[0]}
    labels = torch.cat(choices)
    gates = [p for net in mixture.gates.values() for p in net.parameters()]
    opt = torch.optim.Adam(gates, lr=cfg.learning_rate)
    batch, total = 512, len(labels)
    for epoch in range(cfg.epochs):
        order = torch.randperm(total, generator=generator)
        agree = 0.0
        for k in range(0, total, batch):
            idx = order[k : k + batch]
            weights = mixture.weights({key: v[idx] for key, v in data.items()})
            loss = sum(nn.functional.nll_loss(torch.log(w.clamp_min(1e-8)), labels[idx]) for w in weights.values()) / len(weights)
            opt.zero_grad()
            loss.backward()
            opt.step()
            agree += float(sum((w.argmax(-1) == labels[idx]).float().sum() for w in weights.values())) / len(weights)
        if log:
            log({"warmstart_epoch": epoch + 1, "steering_loss": float(loss.detach()), "steering_agreement": agree / total})
    return total
