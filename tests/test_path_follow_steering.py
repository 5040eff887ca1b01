"""Path follow's gate warm start: the steering rule reads the task observation, the rule as a mixture follows the
rule's prompt with no residual, and the warm start fits the gates to it on a fresh run only (tiny untrained
networks, fake prompt embeddings)."""

import pytest
import torch
from downstream_fixtures import fake_encode, tiny_prior
from program_fixtures import export_untrained_tracking
from test_path_follow import TINY, obs_batch

from skill_library.gate_rules import RuleMixture
from skill_library.path_follow.steering import SteeringRule, steering_choice


def targets(*xy) -> torch.Tensor:
    """A task observation (n, 10): target k of row i at xy[i] * (k + 1)."""
    return torch.stack([torch.tensor(p, dtype=torch.float32).repeat(5) * torch.arange(1, 6).repeat_interleave(2) for p in xy])


def test_the_rule_turns_toward_a_target_off_to_the_side_and_walks_straight_at_one_ahead():
    cfg = SteeringRule(straight=0, left=1, right=2, threshold_deg=20.0)
    task = targets((1.0, 0.0), (1.0, 0.2), (1.0, 0.5), (1.0, -0.5), (-1.0, 0.1), (0.0, -1.0))
    assert steering_choice(task, cfg).tolist() == [0, 0, 1, 2, 1, 2]  # 0, 11, 27, -27, 174, -90 degrees


def test_the_rule_as_a_mixture_takes_the_chosen_candidate_whole():
    rule = RuleMixture(["arm", "body"], 4, SteeringRule(straight=3, left=0, right=1))
    obs = obs_batch(3)
    obs["task"] = targets((1.0, 0.0), (0.2, 1.0), (0.2, -1.0))
    candidates = {p: torch.randn(3, 4, 8) for p in ("arm", "body")}
    z, alpha = rule(obs, candidates)
    for p in ("arm", "body"):
        assert torch.equal(z[p], candidates[p][torch.arange(3), torch.tensor([3, 0, 1])])
        assert alpha[p].tolist() == [[0, 0, 0, 1], [1, 0, 0, 0], [0, 1, 0, 0]]
    with pytest.raises(ValueError, match="prompt indices 0, 1, 5 must be below M = 4"):
        RuleMixture(["arm"], 4, SteeringRule(right=5))


def tiny_stage(tmp_path, **steering):
    from training.stages.path_follow import PathFollowStage, load_path_follow_config

    skills = export_untrained_tracking(tmp_path / "skills", seed=0)
    overrides = {**TINY, "skills": str(skills), "runner.out": str(tmp_path / "run"), "env.num_envs": 4,
                 **{f"steering.{k}": v for k, v in steering.items()}}
    return PathFollowStage(load_path_follow_config("training/configs/path_follow_cpu.yaml", overrides), prior=tiny_prior(),
                           encode=fake_encode)


def test_a_fresh_run_fits_its_gates_to_the_rule_and_a_resumed_one_does_not(tmp_path):
    settings = {"env_steps": 40, "epochs": 60, "learning_rate": 3e-3}
    stage = tiny_stage(tmp_path, **settings)
    lines = []
    stage.train(1, log=lines.append)
    agreement = [line["steering_agreement"] for line in lines if "warmstart_epoch" in line]
    assert len(agreement) == 60 and agreement[-1] > 0.9 and agreement[-1] > agreement[0]
    assert stage.runner.samples == 160 + 4 * 4  # the warm start's samples count, then one iteration of 4 envs x 4 steps
    again = tiny_stage(tmp_path, **settings)
    lines.clear()
    again.train(2, log=lines.append)
    assert lines and not any("warmstart_epoch" in line for line in lines)  # resumed: no second warm start


def test_the_critic_warm_start_fits_the_rule_returns(tmp_path):
    from training.algorithms.ppo import generalized_advantages
    from training.stages.steering import fit_critic, rule_rollout

    stage = tiny_stage(tmp_path, critic_rounds=3, critic_epochs=40, learning_rate=3e-3)
    data = rule_rollout(stage, stage.cfg.steering, 30)
    assert data.critic_inputs.shape[:2] == data.rewards.shape == data.dones.shape == (30, 4) and len(data.choices) == 120
    steps, n = data.rewards.shape
    inputs = data.critic_inputs.reshape(steps * n, -1)

    def return_error() -> float:  # against the returns under the critic's own values (the fit's target)
        with torch.no_grad():
            values = stage.critic(inputs).reshape(steps, n)
            rewards = data.rewards.clone()
            for t, ids, final in data.finals:
                rewards[t, ids] += 0.99 * stage.critic(final)
            target = generalized_advantages(rewards, data.dones, values, stage.critic(data.last), 0.99, 0.95) + values
            return float(((values - target) ** 2).mean())

    before = return_error()
    lines = []
    fit_critic(stage, data, stage.cfg.steering, log=lines.append)
    assert [line["critic_warmstart_round"] for line in lines] == [1, 2, 3]
    assert return_error() < 0.5 * before


def test_dagger_rounds_label_the_fitted_gates_states_with_the_rule_and_refit(tmp_path):
    from training.stages.steering import gate_choices, rule_rollout

    settings = {"env_steps": 30, "epochs": 40, "learning_rate": 3e-3, "dagger_rounds": 2}
    stage = tiny_stage(tmp_path, **settings)
    lines = []
    stage.train(0, log=lines.append)
    assert stage.runner.samples == 3 * 30 * 4  # the rule's rollout and two rounds under the gates
    rounds = [line for line in lines if "dagger_round" in line]
    assert [line["dagger_round"] for line in rounds] == [1, 2] and all(0.0 <= line["gates_as_rule"] <= 1.0 for line in rounds)
    fits = [line for line in lines if "warmstart_epoch" in line]
    assert len(fits) == 3 * 40  # one fit, then one refit per round on all the data so far
    prompts = {k for line in fits for k in line if k.startswith("agreement_prompt")}
    assert prompts and all(0.0 <= line[k] <= 1.0 for line in fits for k in prompts if k in line)
    # Under the gates, the labels are still the rule's: the rule's choice on each visited state.
    data = rule_rollout(stage, stage.cfg.steering, 10, steer_with_gates=True)
    assert torch.equal(data.choices, stage.cfg.steering.choice(data.gate_inputs["task"]))
    assert gate_choices(stage, data).shape == data.choices.shape
