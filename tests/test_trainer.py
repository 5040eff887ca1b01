"""Stage-1 trainer: resumable from its checkpoint and from a committed resume point."""

import pytest
import torch
from program_fixtures import write_standing_library
from trainer_fixtures import TINY, still_library

from training.stages.tracking import TrackingStage, load_train_config


@pytest.fixture(scope="module")
def library():
    return still_library()


def test_a_flat_config_of_before_the_tree_loads_into_the_tree():
    """Committed checkpoints and manifests hold flat stage-1 configs (and old --set keys still work)."""
    flat = {"num_envs": 8, "ppo": {"epochs": 3}, "decoder": {"num_parts": 5}, "encoder": {"num_parts": 5},
            "reward": {"w_gp": 0.6}, "warmstart_env_steps": 7, "out": "runs/x", "sim": {"substeps": 4}}
    cfg = load_train_config(None, flat)
    assert (cfg.env.num_envs, cfg.algorithm.epochs, cfg.model.decoder.num_parts, cfg.warmstart.env_steps) == (8, 3, 5, 7)
    assert cfg.task.reward.scales["gp"] == 0.6 and cfg.task.reward.scales["gr"] == 0.3 and cfg.runner.out == "runs/x"
    assert cfg.env.sim.substeps == 4


def test_resume_point_restores_weights_and_counters(library, tmp_path):
    first = TrackingStage(load_train_config(None, {**TINY, "runner.out": str(tmp_path / "a")}), library)
    first.train(1)
    first.runner.save_resume_point(tmp_path / "point.pt")
    again = TrackingStage(load_train_config(None, {**TINY, "runner.out": str(tmp_path / "b"), "runner.resume_from": str(tmp_path / "point.pt")}), library)
    assert again.runner.resume()
    assert again.runner.iteration == 1 and again.runner.samples == first.runner.samples
    for (name, a), b in zip(first.policy.state_dict().items(), again.policy.state_dict().values()):
        assert torch.equal(a, b), name
    again.train(2)
    assert again.runner.iteration == 2 and (tmp_path / "b" / "checkpoint.pt").is_file()


def test_unknown_config_key_and_damaged_checkpoint_are_clear(library, tmp_path):
    with pytest.raises(ValueError, match=r"config\.algorithm: unknown key\(s\) stepz"):
        load_train_config(None, {"algorithm.stepz": 3})
    out = tmp_path / "c"
    out.mkdir()
    (out / "checkpoint.pt").write_bytes(b"not a checkpoint")
    trainer = TrackingStage(load_train_config(None, {**TINY, "runner.out": str(out)}), library)
    with pytest.raises(RuntimeError, match="checkpoint.pt: cannot resume from this checkpoint"):
        trainer.runner.resume()


def test_resume_takes_the_configs_learning_rates(library, tmp_path):
    """A checkpoint whose policy rate an adaptive schedule drove to its floor resumes at the config's
    fixed rate (the paper's), unless the config keeps the adaptive schedule."""
    out = tmp_path / "run"
    first = TrackingStage(load_train_config(None, {**TINY, "runner.out": str(out), "algorithm.desired_kl": 0.01}), library)
    first.train(1)
    for group in first.ppo.policy_opt.param_groups:
        group["lr"] = 1e-6
    first.runner.save()
    fixed = TrackingStage(load_train_config(None, {**TINY, "runner.out": str(out), "algorithm.policy_lr": 3e-5, "algorithm.critic_lr": 2e-4}), library)
    assert fixed.cfg.algorithm.desired_kl is None and fixed.runner.resume()
    assert [g["lr"] for g in fixed.ppo.policy_opt.param_groups] == [3e-5]
    assert [g["lr"] for g in fixed.ppo.critic_opt.param_groups] == [2e-4]
    adaptive = TrackingStage(load_train_config(None, {**TINY, "runner.out": str(out), "algorithm.desired_kl": 0.01}), library)
    assert adaptive.runner.resume()
    assert [g["lr"] for g in adaptive.ppo.policy_opt.param_groups] == [1e-6]  # the schedule owns the policy rate


def test_update_threads_apply_to_the_update_only(library, tmp_path, monkeypatch):
    import training.algorithms.ppo as ppo

    seen = []
    real_update = ppo.ppo_update

    def spy(*args, **kwargs):
        seen.append(torch.get_num_threads())
        return real_update(*args, **kwargs)

    monkeypatch.setattr(ppo, "ppo_update", spy)
    trainer = TrackingStage(load_train_config(None, {**TINY, "runner.out": str(tmp_path), "runner.torch_threads": 1, "runner.update_threads": 2}), library)
    trainer.train(2)
    assert seen == [2, 2]
    assert torch.get_num_threads() == 1  # collection (and whatever runs after) keeps torch_threads


def test_episode_reward_counts_the_episodes_own_rewards_not_the_truncation_bootstrap(library, tmp_path):
    """Truncated episodes add gamma * V(final state) to their last stored reward (GAE needs it);
    the logged episode reward must not: with a critic that says 100 everywhere, it would be > 99."""
    trainer = TrackingStage(load_train_config(None, {**TINY, "runner.out": str(tmp_path / "run"), "env.max_episode_seconds": 0.1,
                                                       "task.termination_distance": 1e9, "task.rsi_probability": 0.0}), library)
    with torch.no_grad():
        trainer.critic.net[-1].bias.fill_(100.0)
    stats = trainer.train(1)
    assert stats["failure_rate"] == 0.0  # every episode was truncated (0.1 s), none terminated
    per_step_max = sum(w for w in trainer.cfg.task.reward.scales.values() if w > 0)
    assert stats["episode_length"] >= 2
    assert 0 < stats["episode_reward"] <= per_step_max * stats["episode_length"]
    assert trainer.ppo.storage.rewards.max() > 99  # the stored (bootstrapped) reward still has it


def test_policy_average_follows_the_polyak_rule_resumes_and_exports(library, tmp_path, capsys):
    from hetskills_runtime.skills import load_decoder
    from training.runner import update_average
    from training.train_tracking import main

    average, current = torch.nn.Linear(2, 1), torch.nn.Linear(2, 1)
    before = average.weight.detach().clone()
    update_average(average, current, 0.75)
    assert torch.allclose(average.weight, 0.75 * before + 0.25 * current.weight)

    out = tmp_path / "run"
    on_disk = write_standing_library(tmp_path / "library", ["still"], 31)  # the CLI below reads a library folder
    cfg = {**TINY, "runner.out": str(out), "runner.policy_average_decay": 0.5, "data.library": str(on_disk)}
    trainer = TrackingStage(load_train_config(None, cfg), library)
    start = {k: v.clone() for k, v in trainer.policy.state_dict().items()}
    trainer.train(1)
    avg, last = trainer.runner.policy_average.state_dict(), trainer.policy.state_dict()
    name = next(k for k in avg if k.endswith("weight"))
    assert torch.allclose(avg[name], 0.5 * start[name] + 0.5 * last[name])  # one step from the initial weights
    assert not torch.equal(avg[name], last[name])
    norm = next(k for k in avg if k.endswith("mean"))
    assert torch.equal(avg[norm], last[norm])  # normalizer statistics are copied, not averaged

    again = TrackingStage(load_train_config(None, cfg), library)
    assert again.runner.resume() and again.runner.average_iterations == 1
    assert all(torch.equal(a, b) for a, b in zip(again.runner.policy_average.state_dict().values(), avg.values()))

    overrides = [f"--set={k}={v}" for k, v in cfg.items()]
    assert main([*overrides, "--iterations", "1", "--export", str(tmp_path / "skills"), "--weights", "average"]) == 0
    decoder, manifest = load_decoder(tmp_path / "skills")
    assert manifest["training"]["weights"] == "average (decay 0.5, over 1 iterations)"
    assert decoder.fingerprint() == again.runner.policy_average.decoder.fingerprint()
    assert decoder.fingerprint() != again.policy.decoder.fingerprint()

    plain = {**cfg, "runner.out": str(tmp_path / "plain"), "runner.policy_average_decay": 0.0}
    plain_args = [f"--set={k}={v}" for k, v in plain.items()]
    capsys.readouterr()
    assert main([*plain_args, "--iterations", "0", "--export", str(tmp_path / "x"), "--weights", "average"]) == 2
    assert "weights 'average' needs runner.policy_average_decay > 0" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()


def test_a_frozen_decoder_keeps_its_fingerprint_while_the_encoder_trains(library, tmp_path):
    cfg = {**TINY, "runner.out": str(tmp_path / "frozen"), "runner.policy_average_decay": 0.5, "freeze_decoder": True}
    trainer = TrackingStage(load_train_config(None, cfg), library)
    decoder_before = trainer.policy.decoder.fingerprint()
    encoder_before = {k: v.clone() for k, v in trainer.policy.encoder.state_dict().items()}
    trainer.train(2)
    assert trainer.policy.decoder.fingerprint() == decoder_before
    assert trainer.runner.policy_average.decoder.fingerprint() == decoder_before
    changed = [k for k, v in trainer.policy.encoder.state_dict().items() if not torch.equal(v, encoder_before[k])]
    assert any(k.endswith("weight") for k in changed) and any(k.endswith("mean") for k in changed)

    free = TrackingStage(load_train_config(None, {**cfg, "runner.out": str(tmp_path / "free"), "freeze_decoder": False}), library)
    free.train(1)
    assert free.policy.decoder.fingerprint() != decoder_before


def test_init_from_average_starts_from_the_polyak_average_not_the_last_iterate(library, tmp_path):
    first = TrackingStage(load_train_config(None, {**TINY, "runner.out": str(tmp_path / "a"), "runner.policy_average_decay": 0.5}), library)
    first.train(2)
    first.runner.save_resume_point(tmp_path / "point.pt")
    average = first.runner.policy_average.decoder.fingerprint()
    assert average != first.policy.decoder.fingerprint()
    cfg = {**TINY, "runner.out": str(tmp_path / "b"), "runner.init_from": str(tmp_path / "point.pt"), "runner.init_from_average": True,
           "runner.policy_average_decay": 0.5, "freeze_decoder": True}
    fine_tune = TrackingStage(load_train_config(None, cfg), library)
    assert fine_tune.runner.resume() and fine_tune.policy.decoder.fingerprint() == average
    fine_tune.train(3)  # resumes from its own checkpoint.pt from now on: the iterate it trained, decoder unchanged
    again = TrackingStage(load_train_config(None, cfg), library)
    assert again.runner.resume() and again.runner.iteration == 3 and again.policy.decoder.fingerprint() == average
    assert all(torch.equal(a, b) for a, b in zip(again.policy.encoder.state_dict().values(), fine_tune.policy.encoder.state_dict().values()))


def test_a_focus_on_content_the_library_lacks_is_refused_with_the_content_named(library, tmp_path):
    cfg = {**TINY, "runner.out": str(tmp_path / "focus"), "task.focus_content": ["sit"], "task.focus_share": 0.5}
    with pytest.raises(ValueError, match=r"task.focus_content \['sit'\]: no clip of the library .* has that tags.content"):
        TrackingStage(load_train_config(None, cfg), library)
