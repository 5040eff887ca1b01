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
from torch import Tensor, nn

from skill_library.gate_rules import RuleMixture
from skill_library.language_prior import LanguageGuidedPolicy
from skill_library.path_follow.steering import SteeringRule
from skill_library.strike.steering import StrikeApproachRule

from ..algorithms.ppo import generalized_advantages
from ..algorithms.storage import select
from ..critic import flat

__all__ = ["GateWarmStart", "SteeringConfig", "StrikeSteeringConfig", "RuleRollout", "rule_rollout", "fit_gates", "fit_critic",
           "warm_start_gates", "gate_choices", "steered_rollout", "TeacherRollout", "teacher_rollout", "fit_mixture", "distil_teacher", "approach_teacher"]


@dataclass
class GateWarmStart:
    env_steps: int = 0  # steps of the rule-steered rollout (x num_envs samples); 0: no warm start
    epochs: int = 30
    learning_rate: float = 1.0e-3
    # The critic's warm start on the same rollout (0: none): rounds of fitting it to the GAE(lambda) returns of the
    # rule's rewards under its own values, critic_epochs each, so PPO's first advantages are not an untrained critic's.
    critic_rounds: int = 0
    critic_epochs: int = 10
    # DAgger rounds after the first fit: env_steps more under the fitted gates, labelled by the rule, added to the data,
    # and the gates refitted. The rule's own rollout never shows the states where the fitted gates go wrong (a blend
    # of walk and push near the target, a late turn), which is where a closed loop of fitted gates drifts off it.
    dagger_rounds: int = 0
    refit_epochs: int = 0  # epochs of each DAgger refit over all the data so far, from the fit before (0: epochs)


@dataclass
class SteeringConfig(GateWarmStart, SteeringRule):
    """Path follow's: the steering rule's fields, then the warm start's."""


@dataclass
class StrikeSteeringConfig(GateWarmStart, StrikeApproachRule):
    """Strike's: the approach-and-strike rule's fields, then the warm start's. ``teacher: path_follow`` distils
    :class:`~skill_library.strike.approach.PathFollowApproach` instead of the rule: the path-follow skill of
    ``teacher_skills`` (empty: the registry's root) walks up (``lead``, ``speed``, ``stop_gap``, ``max_bearing_deg``),
    then the ``strike`` prompt within ``strike_distance`` and ``strike_bearing_deg``; the gates and the residuals
    both regress the teacher's latents (:func:`distil_teacher`)."""

    teacher: str = "rule"  # rule | path_follow
    teacher_skills: str = ""
    lead: float = 0.3
    speed: float = 1.2
    stop_gap: float = 0.6
    max_bearing_deg: float = 90.0

    def __post_init__(self) -> None:
        if self.teacher not in ("rule", "path_follow"):
            raise ValueError(f"steering.teacher must be 'rule' or 'path_follow', got {self.teacher!r}")


@dataclass
class RuleRollout:
    gate_inputs: dict[str, Tensor]  # (T * N, ...) the mixture's observation groups, step-major
    choices: Tensor  # (T * N,) the rule's prompt
    critic_inputs: Tensor  # (T, N, D) flat observations
    rewards: Tensor  # (T, N)
    dones: Tensor  # (T, N) 1.0 where an episode ended (terminated or truncated)
    finals: list[tuple[int, Tensor, Tensor]]  # per step with truncations: (t, env ids, their last flat observations)
    last: Tensor  # (N, D) the observation after the last step


def steered_rollout(stage, env_steps: int, act) -> tuple[dict[str, Tensor], tuple]:
    """``env_steps`` steps of the stage's env under ``act(obs) -> (latent, record)`` with the exploration start's latent
    noise, the mixture's and the critic's normalisers updated on the way. Returns the records (each key concatenated
    step-major) and the critic's data: (flat observations (T, N, D), rewards (T, N), dones (T, N), finals, last)."""
    policy, env, generator = stage.policy, stage.env, stage.generator
    std = float(torch.exp(torch.tensor(stage.cfg.exploration.log_std_start)))
    records, critic_inputs, rewards, dones, finals = [], [], [], [], []
    obs = env.reset()
    with torch.no_grad():
        for t in range(env_steps):
            policy.mixture.update_normalizers(obs)
            stage.critic.update_normalizer(obs)
            latent, record = act(obs)
            records.append({"mixture_inputs": {k: obs[k] for k in ("proprioception", "history", "task")}, **record})
            critic_inputs.append(flat(obs))
            obs, reward, terminated, truncated, info = env.step(policy.decode(obs, latent + std * torch.randn(latent.shape, generator=generator)))
            rewards.append(reward.float())
            dones.append((terminated | truncated).float())
            if truncated.any():
                ids, rows = info["done_ids"], truncated[info["done_ids"]]
                finals.append((t, ids[rows], flat(select(info["final_observation"], rows))))
    joined = {k: torch.cat([r[k] for r in records]) for k in records[0] if k != "mixture_inputs"}
    joined["mixture_inputs"] = {k: torch.cat([r["mixture_inputs"][k] for r in records]) for k in records[0]["mixture_inputs"]}
    return joined, (torch.stack(critic_inputs), torch.stack(rewards), torch.stack(dones), finals, flat(obs))


def rule_rollout(stage, rule, env_steps: int, steer_with_gates: bool = False) -> RuleRollout:
    """Rolls the frozen prior out under ``rule`` (one-hot gates, no residual, the exploration start's latent noise), or
    with ``steer_with_gates`` under the stage's own mixture (its gates as they are now), labelled with the rule's
    choices all the same (a DAgger round: the states the fitted gates reach, with what the rule would pick there)."""
    policy = stage.policy
    steered = policy if steer_with_gates else \
        LanguageGuidedPolicy(policy.prior, RuleMixture(policy.part_names, policy.mixture.num_branches, rule), policy.decoder)

    def act(obs):
        return steered.latents(obs)[0], {"choices": rule.choice(obs["task"])}  # the same prompt for every part

    records, critic = steered_rollout(stage, env_steps, act)
    return RuleRollout(records["mixture_inputs"], records["choices"], *critic)


def fit_gates(stage, gate_inputs: dict[str, Tensor], labels: Tensor, cfg: GateWarmStart, log=None) -> None:
    """Cross-entropy of every part's gate on the rule's choices ``labels`` at the states ``gate_inputs``."""
    mixture, generator = stage.policy.mixture, stage.generator
    gates = [p for net in mixture.gates.values() for p in net.parameters()]
    opt = torch.optim.Adam(gates, lr=cfg.learning_rate)
    batch, total = 512, len(labels)
    counts = torch.bincount(labels, minlength=mixture.num_branches).float()
    for epoch in range(cfg.epochs):
        order = torch.randperm(total, generator=generator)
        hits = torch.zeros(mixture.num_branches)  # per prompt the rule chose: samples where a part's gate agreed
        for k in range(0, total, batch):
            idx = order[k : k + batch]
            weights = mixture.weights({key: v[idx] for key, v in gate_inputs.items()})
            loss = sum(nn.functional.nll_loss(torch.log(w.clamp_min(1e-8)), labels[idx]) for w in weights.values()) / len(weights)
            opt.zero_grad()
            loss.backward()
            opt.step()
            for w in weights.values():
                hits += torch.bincount(labels[idx], weights=(w.argmax(-1) == labels[idx]).float(), minlength=len(hits)) / len(weights)
        if log:
            # A rare choice (strike's strike prompt) can be missed at a high overall agreement: its own share is logged too.
            log({"warmstart_epoch": epoch + 1, "steering_loss": float(loss.detach()), "steering_agreement": float(hits.sum()) / total,
                 **{f"agreement_prompt{m}": round(float(hits[m] / counts[m]), 4) for m in range(len(hits)) if counts[m]}})


def fit_critic(stage, data: RuleRollout, cfg: GateWarmStart, log=None) -> None:
    """``critic_rounds`` rounds: the GAE(lambda) returns of the rule's rewards under the critic's values now (a
    truncated episode bootstraps from its last state, as PPO does), then ``critic_epochs`` of regression on them."""
    critic, generator, ppo = stage.critic, stage.generator, stage.cfg.algorithm
    opt = torch.optim.Adam(critic.parameters(), lr=cfg.learning_rate)
    steps, n = data.rewards.shape
    inputs = data.critic_inputs.reshape(steps * n, -1)
    batch = 512
    for round_ in range(cfg.critic_rounds):
        with torch.no_grad():
            values = critic(inputs).reshape(steps, n)
            rewards = data.rewards.clone()
            for t, ids, final in data.finals:
                rewards[t, ids] += ppo.gamma * critic(final)
            returns = (generalized_advantages(rewards, data.dones, values, critic(data.last), ppo.gamma, ppo.gae_lambda) + values).flatten()
        for _ in range(cfg.critic_epochs):
            order = torch.randperm(len(returns), generator=generator)
            for k in range(0, len(returns), batch):
                idx = order[k : k + batch]
                loss = nn.functional.mse_loss(critic(inputs[idx]), returns[idx])
                opt.zero_grad()
                loss.backward()
                opt.step()
        if log:
            log({"critic_warmstart_round": round_ + 1, "critic_loss": float(loss.detach()), "mean_return": float(returns.mean())})


def warm_start_gates(stage, cfg: GateWarmStart, log=None) -> int:
    """Fits the gates of ``stage.policy`` (a LanguageGuidedPolicy) to the rule (``cfg``) on a rule-steered rollout of
    ``cfg.env_steps`` steps, and the critic to its returns if ``cfg.critic_rounds``; returns the samples used.
    ``cfg.teacher == "path_follow"``: :func:`distil_teacher` instead."""
    if not stage.policy.mixture.use_prior:
        raise ValueError("steering warm start: the no-prior ablation has no gates")
    if getattr(cfg, "teacher", "rule") != "rule":
        return distil_teacher(stage, approach_teacher(stage, cfg), cfg, log)
    data = rule_rollout(stage, cfg, cfg.env_steps)
    gate_inputs, choices = data.gate_inputs, data.choices
    fit_gates(stage, gate_inputs, choices, cfg, log)
    samples = len(choices)
    for round_ in range(cfg.dagger_rounds):
        data = rule_rollout(stage, cfg, cfg.env_steps, steer_with_gates=True)
        samples += len(data.choices)
        gate_inputs = {k: torch.cat([v, data.gate_inputs[k]]) for k, v in gate_inputs.items()}
        choices = torch.cat([choices, data.choices])
        if log:
            log({"dagger_round": round_ + 1, "gates_as_rule": round(float((data.choices == gate_choices(stage, data)).float().mean()), 4)})
        fit_gates(stage, gate_inputs, choices, cfg, log)
    if cfg.critic_rounds > 0:  # on the last rollout: the gates PPO starts from, after any DAgger round
        fit_critic(stage, data, cfg, log)
    return samples


@torch.no_grad()
def gate_choices(stage, data: RuleRollout) -> Tensor:
    """The first part's gate argmax on the rollout's states."""
    return stage.policy.mixture.weights(data.gate_inputs)[stage.policy.part_names[0]].argmax(-1)


# -- distilling a teacher policy (strike: walk up with the path-follow skill, then strike) ----------------------------------
@dataclass
class TeacherRollout:
    mixture_inputs: dict[str, Tensor]  # (T * N, ...) the mixture's observation groups, step-major
    candidates: Tensor  # (T * N, parts * M * latent) the student's prior candidates there
    targets: Tensor  # (T * N, parts * latent) the teacher's latents there
    critic_inputs: Tensor  # as RuleRollout's, for fit_critic
    rewards: Tensor
    dones: Tensor
    finals: list[tuple[int, Tensor, Tensor]]
    last: Tensor


def approach_teacher(stage, cfg: StrikeSteeringConfig):
    """The teacher of ``steering.teacher: path_follow``: the path-follow skill walks up, the stage's own prior strikes."""
    from skill_library import downstream_eval
    from skill_library.strike.approach import ApproachConfig, PathFollowApproach

    walker, manifest = downstream_eval.load_downstream_policy("path_follow", cfg.teacher_skills or None)
    if manifest.get("decoder_fingerprint") != stage.decoder_fingerprint:
        raise ValueError(f"steering.teacher_skills: the path-follow skill was trained over decoder {manifest.get('decoder_fingerprint')}, "
                         f"this stage runs {stage.decoder_fingerprint}")
    task = manifest["training"]["config"]["task"]
    approach = ApproachConfig(lead=cfg.lead, speed=cfg.speed, stop_gap=cfg.stop_gap, max_bearing_deg=cfg.max_bearing_deg,
                              strike=cfg.strike, strike_distance=cfg.strike_distance, strike_bearing_deg=cfg.strike_bearing_deg)
    return PathFollowApproach(walker, stage.policy, approach, task["future_points"], task["preview_seconds"])


def teacher_rollout(stage, teacher, env_steps: int, steer_with_student: bool = False) -> TeacherRollout:
    """``env_steps`` steps steered by ``teacher`` (or, a DAgger round, by the stage's mixture as it is now) with the
    exploration start's latent noise, labelled with the teacher's latents at every state visited."""
    policy = stage.policy

    def act(obs):
        candidates = policy.prior_candidates(obs)
        target, _ = teacher.choose(obs, candidates)
        latent = policy.latents(obs, candidates)[0] if steer_with_student else target
        return latent, {"candidates": candidates, "targets": target}

    records, critic = steered_rollout(stage, env_steps, act)
    return TeacherRollout(records["mixture_inputs"], records["candidates"], records["targets"], *critic)


def fit_mixture(stage, inputs: dict[str, Tensor], candidates: Tensor, targets: Tensor, cfg: GateWarmStart, log=None,
                epochs: int | None = None) -> float:
    """``epochs`` (default ``cfg.epochs``) of the mean squared error of the mixture's latents (gates and residuals)
    against the teacher's ``targets``; returns the last epoch's mean loss."""
    policy, generator = stage.policy, stage.generator
    opt = torch.optim.Adam(policy.mixture.parameters(), lr=cfg.learning_rate)
    batch, total = 512, len(targets)
    for epoch in range(cfg.epochs if epochs is None else epochs):
        order, loss_sum = torch.randperm(total, generator=generator), 0.0
        for k in range(0, total, batch):
            idx = order[k : k + batch]
            z, _ = policy.latents({key: v[idx] for key, v in inputs.items()}, candidates[idx])
            loss = nn.functional.mse_loss(z, targets[idx])
            opt.zero_grad()
            loss.backward()
            opt.step()
            loss_sum += float(loss.detach()) * len(idx)
        if log:
            log({"warmstart_epoch": epoch + 1, "teacher_mse": loss_sum / total})
    return loss_sum / total


@torch.no_grad()
def student_error(stage, data: TeacherRollout) -> float:
    """The mixture's mean squared error to the teacher on a rollout's states."""
    z, _ = stage.policy.latents(data.mixture_inputs, data.candidates)
    return float(nn.functional.mse_loss(z, data.targets))


def distil_teacher(stage, teacher, cfg: GateWarmStart, log=None) -> int:
    """The mixture fitted to ``teacher`` on a teacher-steered rollout of ``cfg.env_steps`` steps, then
    ``cfg.dagger_rounds`` rounds under the mixture (labelled by the teacher, added, refitted); the critic to the last
    rollout's returns if ``cfg.critic_rounds``. Returns the samples used."""
    data = teacher_rollout(stage, teacher, cfg.env_steps)
    inputs, candidates, targets = data.mixture_inputs, data.candidates, data.targets
    fit_mixture(stage, inputs, candidates, targets, cfg, log)
    samples = len(targets)
    for round_ in range(cfg.dagger_rounds):
        data = teacher_rollout(stage, teacher, cfg.env_steps, steer_with_student=True)
        samples += len(data.targets)
        if log:
            log({"dagger_round": round_ + 1, "closed_loop_teacher_mse": round(student_error(stage, data), 6)})
        inputs = {k: torch.cat([v, data.mixture_inputs[k]]) for k, v in inputs.items()}
        candidates, targets = torch.cat([candidates, data.candidates]), torch.cat([targets, data.targets])
        fit_mixture(stage, inputs, candidates, targets, cfg, log, cfg.refit_epochs or cfg.epochs)
    if cfg.critic_rounds > 0:
        fit_critic(stage, data, cfg, log)
    return samples
