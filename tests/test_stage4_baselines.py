"""Stage 4's baselines: the scratch PPO on joint actions (constructs, trains, resumes, evaluates by the task's rule, exports
a checkpoint that is not a skill), the no-prior ablation (z = the residual, no gates, nothing of the prior optimised, the
export's flag), and the naturalness statistics on hand-made trajectories."""

import json
import math
from types import SimpleNamespace

import pytest
import torch
from downstream_fixtures import fake_encode, tiny_prior
from program_fixtures import export_untrained_tracking

from hetskills_runtime.character.skeleton import NUM_DOFS
from skill_library import downstream_eval as D
from skill_library import naturalness as N

TINY = {"env.num_envs": 2, "algorithm.steps_per_env": 4, "algorithm.minibatches": 2, "model.critic_hidden": [16],
        "model.hidden": [16], "task.history_window": 6, "task.history_frames": 3}


# -- the scratch baseline ---------------------------------------------------------------------------------------------
def _scratch(tmp_path, config="training/configs/pick_up_scratch_cpu.yaml"):
    from training.stages.scratch import ScratchStage, load_scratch_config

    return ScratchStage(load_scratch_config(config, {**TINY, "runner.out": str(tmp_path / "scratch")}))


def test_the_scratch_baseline_trains_resumes_evaluates_by_the_rule_and_is_not_a_skill(tmp_path, monkeypatch):
    from hetskills_runtime.skills import CheckpointError, load_skill
    from hetskills_runtime.skills.checkpoints import read_manifest
    from hetskills_runtime.skills.registry import available
    from training.stages.scratch import POLICY_GROUPS

    stage = _scratch(tmp_path)
    assert stage.cfg.skill == "pick_up" and type(stage.cfg.task).__name__ == "PickUpTaskConfig"
    assert "memory" in stage.env.observation_sizes and stage.policy.input_dim == sum(stage.env.observation_sizes[g] for g in POLICY_GROUPS)
    assert sorted(id(p) for p in stage.ppo.policy_opt.param_groups[0]["params"]) == sorted(id(p) for p in stage.policy.parameters())
    stats = stage.train(2)
    assert stats["iteration"] == 2 and math.isfinite(stats["mean_reward"])
    rows = [json.loads(line) for line in (tmp_path / "scratch" / "metrics.jsonl").read_text().splitlines()]
    assert [r["samples"] for r in rows] == [8, 16]
    stage.runner.save()
    weights = [p.clone() for p in stage.policy.parameters()]

    again = _scratch(tmp_path)  # resumes from runner.out
    assert again.runner.resume() and again.runner.iteration == 2 and again.runner.samples == 16
    assert all(torch.equal(a, b) for a, b in zip(again.policy.parameters(), weights))
    assert again.train(3)["iteration"] == 3

    result = again.evaluate(3, num_envs=2, max_episode_seconds=0.2)
    assert len(result.episodes) == 3 and [e.index for e in result.episodes] == [0, 1, 2]
    assert result.rule == D.RULES["pick_up"].text and result.success_rate == 0.0  # the box is never lifted in 0.2 s
    assert result.gates["parts"] == [] and result.to_dict()["naturalness"]["mean_joint_power_w"] > 0
    assert all(e.mean_joint_power > 0 and e.mean_jerk is not None for e in result.episodes)
    # the rule decides: one that holds at every step makes every episode a success
    always = D.SuccessRule("always", lambda task, r, step: torch.ones(task.env.num_envs, dtype=torch.bool))
    monkeypatch.setitem(D.RULES, "pick_up", always)
    result = again.evaluate(3, num_envs=2, max_episode_seconds=0.2)
    assert result.success_rate == 1.0 and result.reasons()["success"] == 3 and result.rule == "always"

    again.export(tmp_path / "skills")
    manifest = read_manifest(tmp_path / "skills" / "pick_up_scratch")
    assert manifest["kind"] == "baseline" and manifest["task"] == "pick_up"
    assert "pick_up_scratch" not in available(tmp_path / "skills")
    (tmp_path / "skills" / "pick_up_scratch.json").rename(tmp_path / "skills" / "pick_up.json")
    (tmp_path / "skills" / "pick_up_scratch.safetensors").rename(tmp_path / "skills" / "pick_up.safetensors")
    with pytest.raises(CheckpointError, match="baseline"):
        load_skill("pick_up", tmp_path / "skills")


def test_the_scratch_cli_evaluates_the_checkpoint_and_a_strike_config_builds_the_strike_env(tmp_path, capsys):
    from training.train_scratch import main

    stage = _scratch(tmp_path)
    stage.train(1)
    stage.runner.save()
    out = tmp_path / "eval.json"
    args = ["--config", "training/configs/pick_up_scratch_cpu.yaml", "--set", f"runner.out={tmp_path / 'scratch'}",
            "--set", "model.hidden=[16]", "--set", "model.critic_hidden=[16]", "--set", "env.num_envs=2",
            "--set", "task.history_window=6", "--set", "task.history_frames=3",
            "--evaluate", "2", "--num-envs", "2", "--max-seconds", "0.1", "--json", str(out)]
    assert main(args) == 0
    report = json.loads(out.read_text())
    assert report["episodes"] == 2 and report["skill"] == "pick_up" and "mean jerk" in capsys.readouterr().out
    assert report["extra"]["baseline"] == "ppo_scratch" and report["extra"]["iterations"] == 1
    strike = _scratch(tmp_path / "strike", "training/configs/strike_scratch_cpu.yaml")
    assert type(strike.env.task).__name__ == "StrikeTask" and strike.cfg.env.max_episode_seconds == 10.0


# -- the no-prior ablation --------------------------------------------------------------------------------------------
def test_the_no_prior_ablation_is_the_residual_alone_and_its_export_runs_as_the_skill(tmp_path):
    from hetskills_runtime.skills.checkpoints import load_module
    from skill_library.pick_place.skill import PickUpSkill
    from training.stages.pick_place import load_pick_place_config, pick_place_stage

    skills = export_untrained_tracking(tmp_path / "skills", seed=0)
    cfg = load_pick_place_config("pick_up", "training/configs/pick_up_no_prior_cpu.yaml",
                                 {**TINY, "skills": str(skills), "runner.out": str(tmp_path / "run"),
                                  "runner.resume_from": ""})  # a fresh start, not the committed resume point
    assert cfg.model.use_prior is False
    stage = pick_place_stage("pick_up", cfg, prior=tiny_prior(), encode=fake_encode)
    mixture, prior = stage.policy.mixture, stage.policy.prior
    assert len(mixture.gates) == 0
    opt = {id(p) for g in stage.ppo.policy_opt.param_groups for p in g["params"]}
    assert opt == {id(p) for p in mixture.residuals.parameters()}
    assert not opt & {id(p) for p in prior.parameters()} and not opt & {id(p) for p in stage.policy.decoder.parameters()}

    def refuse(obs):
        raise AssertionError("the prior must not be evaluated without use_prior")

    prior.forward = refuse
    with torch.no_grad():  # a non-zero residual, so that the comparison means something
        for net in mixture.residuals.values():
            for p in net.parameters():
                p.normal_(0.0, 0.1)
    obs = stage.env.reset()
    z, alpha = stage.policy.latents(obs)
    x = mixture.norm(torch.cat([obs["proprioception"], obs["history"], obs["task"]], -1))
    torch.testing.assert_close(z, torch.cat([mixture.residuals[p](x) for p in stage.policy.part_names], -1))
    assert alpha == {}
    assert stage.train(1)["iteration"] == 1

    stage.export(skills)
    skill = PickUpSkill()
    encoder, manifest = load_module(skills / "pick_up", lambda m: skill.build_encoder(m["config"]))
    assert manifest["ablation"] == "no_prior" and manifest["training"]["use_prior"] is False
    assert encoder.config.use_prior is False and len(encoder.mixture.gates) == 0
    encoder.prior.forward = refuse
    zs = encoder(obs)
    torch.testing.assert_close(torch.cat([zs[p] for p in stage.policy.part_names], -1), stage.policy.latents(obs)[0])
    # the evaluation runs it (no gate weights to record) and the program skill builds it from its manifest
    policy, manifest = D.load_downstream_policy("pick_up", skills)
    result = D.evaluate_downstream(policy, D.make_eval_env("pick_up", manifest, 1, 0, 0.1), "pick_up", 1)
    assert len(result.episodes) == 1 and result.gates["parts"] == [] and result.episodes[0].mean_joint_power is not None


# -- the naturalness statistics ---------------------------------------------------------------------------------------
def test_jerk_is_zero_at_constant_velocity_and_6a_on_a_cubic():
    dt, t = 0.1, torch.arange(10, dtype=torch.float64) * 0.1
    v = torch.tensor([0.3, -1.0, 2.0], dtype=torch.float64)
    constant = (t[:, None, None] * v + torch.tensor([1.0, 2.0, 0.9], dtype=torch.float64)).expand(10, 24, 3)
    torch.testing.assert_close(N.jerk(constant, dt), torch.zeros(7, dtype=torch.float64), atol=1e-9, rtol=0)
    a = 2.5  # x = a t^3 + t^2 on body 0; body 1 at rest: the mean over the two bodies is 6a / 2
    cubic = torch.zeros(10, 2, 3, dtype=torch.float64)
    cubic[:, 0, 0] = a * t**3 + t**2
    torch.testing.assert_close(N.jerk(cubic, dt), torch.full((7,), 3 * a, dtype=torch.float64))
    assert N.jerk(cubic[:3], dt).shape == (0,)
    stats = N.episode_naturalness(cubic, torch.tensor([1.0, 3.0]), dt)
    assert stats["mean_jerk"] == pytest.approx(3 * a) and stats["mean_joint_power"] == pytest.approx(2.0)


def test_joint_power_and_the_meter_over_a_batched_episode():
    torque = torch.zeros(2, NUM_DOFS)
    velocity = torch.zeros(2, NUM_DOFS)
    torque[0, :3], velocity[0, :3] = torch.tensor([10.0, -2.0, 4.0]), torch.tensor([0.5, 3.0, -1.0])
    torch.testing.assert_close(N.joint_power(torque, velocity), torch.tensor([15.0, 0.0]))  # 5 + 6 + 4

    dt, a = 0.05, 1.5
    meter = N.NaturalnessMeter(2, dt)
    for k in range(6):
        pos = torch.zeros(2, 24, 3)
        pos[0, :, 2] = a * (k * dt) ** 3  # env 0: every body on the cubic, jerk 6a
        pos[1, :, 0] = 0.2 * k * dt  # env 1: constant velocity
        faulted = torch.tensor([False, k == 5])  # env 1's last step faulted (its readout is the restart): skipped
        power = torch.tensor([float(k), 2.0 if k < 5 else 1e6])
        if k == 5:
            pos[1] = 7.0
        meter.update(SimpleNamespace(body_pos=pos, joint_power=power, faulted=faulted))
    first, second = meter.finish(0), meter.finish(1)
    assert first["mean_joint_power"] == pytest.approx(2.5) and first["mean_jerk"] == pytest.approx(6 * a, rel=1e-4)
    assert second["mean_joint_power"] == pytest.approx(2.0) and second["mean_jerk"] == pytest.approx(0.0, abs=1e-3)
    assert meter.finish(0) == {"mean_joint_power": None, "mean_jerk": None}  # cleared
    # without joint_power in the readout: sum |actuator_force * hinge_vel|
    meter.update(SimpleNamespace(body_pos=torch.zeros(2, 24, 3), actuator_force=torque, hinge_vel=velocity, faulted=None))
    assert meter.finish(0)["mean_joint_power"] == pytest.approx(15.0) and meter.finish(1)["mean_jerk"] is None


# -- the figure and the comparison table ------------------------------------------------------------------------------
def _script(name):
    import importlib
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))
    try:
        return importlib.import_module(name)
    finally:
        sys.path.pop(0)


def test_one_png_labels_the_three_runs_and_the_table_compares_naturalness(tmp_path, capsys):
    plot_curves, compare = _script("plot_curves"), _script("compare_naturalness")
    runs = []
    for k, name in enumerate(("pick_up", "pick_up_no_prior", "pick_up_scratch")):
        run = tmp_path / name
        run.mkdir()
        (run / "metrics.jsonl").write_text("".join(json.dumps({"samples": 64 * (i + 1), "episode_reward": i - k}) + "\n" for i in range(5)))
        runs.append(str(run))
    out = tmp_path / "curves.png"
    labels = ["--label", "ours", "--label", "no prior", "--label", "PPO from scratch"]
    assert plot_curves.main([*runs, "--out", str(out), *labels]) == 0 and out.is_file()
    assert "ours: 5 points" in capsys.readouterr().out
    with pytest.raises(SystemExit):
        plot_curves.main([*runs, "--out", str(out), "--label", "ours"])
    reports = []
    for k, (power, jerk) in enumerate(((100.0, 20.0), (250.0, 80.0))):
        path = tmp_path / f"r{k}.json"
        path.write_text(json.dumps({"episodes": 4, "success_rate": 0.5 * k, "mean_reward": 1.0,
                                    "naturalness": {"mean_joint_power_w": power, "mean_jerk_m_s3": jerk}}))
        reports.append(str(path))
    md = tmp_path / "table.md"
    assert compare.main([*reports, "--label", "ours", "--label", "scratch", "--markdown", str(md)]) == 0
    table = md.read_text().splitlines()
    assert table[2].startswith("| ours | 4 | 0.0% |") and table[3].endswith("| 250.0 | 80.0 | 2.50 | 4.00 |")
