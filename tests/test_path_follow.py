"""Stage 4's path follow: the language prior (frozen t2m encoder x M prompts), the gate and residual mixture,
the path-follow task (heading-frame observation, reward, termination) and the latent-space PPO stage, on tiny
untrained networks with fake prompt embeddings (no text model)."""

import math

import pytest
import torch
from downstream_fixtures import fake_encode, tiny_prior
from program_fixtures import export_untrained_tracking

from hetskills_runtime.character.skeleton import NUM_DOFS
from hetskills_runtime.env.batched import EnvConfig
from hetskills_runtime.sim.observations import PROPRIO_DIM
from skill_library.language_prior import PATH_FOLLOW_PROMPTS, LanguagePrior, PriorMixture
from skill_library.path_follow.task import (
    LEG_DOFS, PathFollowTaskConfig, arc_length, make_path_follow_env, path_observation, point_on_path,
)





def obs_batch(n: int, frames: int = 3, task_dim: int = 10) -> dict:
    g = torch.Generator().manual_seed(1)
    return {"proprioception": torch.randn(n, PROPRIO_DIM, generator=g), "history": torch.randn(n, NUM_DOFS, generator=g),
            "memory": torch.randn(n, frames * PROPRIO_DIM, generator=g), "task": torch.randn(n, task_dim, generator=g)}


# -- the prior and the mixture --------------------------------------------------------------------
def test_the_prior_gives_one_candidate_per_prompt_and_part_equal_to_the_t2m_encoder():
    enc = tiny_prior()
    prompts = torch.stack([fake_encode(list(PATH_FOLLOW_PROMPTS)), fake_encode(["a", "b", "c"])])  # (2, 3, 8)
    prior = LanguagePrior(enc, prompts)
    obs = obs_batch(4)
    cand = prior(obs)
    assert set(cand) == {"arm", "body"} and cand["arm"].shape == (4, 3, 64) and cand["body"].shape == (4, 3, 64)
    for m in range(3):  # branch m is the encoder under prompt m of each part
        z = enc({**obs, "goal": torch.cat([prompts[0, m], prompts[1, m]]).expand(4, -1)})
        torch.testing.assert_close(cand["arm"][:, m], z["arm"])
        torch.testing.assert_close(cand["body"][:, m], z["body"])
    assert not any(p.requires_grad for p in prior.parameters()) and not prior.train().training
    assert "goal" not in prior.observation_sizes()


def test_the_gate_weights_sum_to_one_per_part_and_the_residual_starts_at_zero():
    mix = PriorMixture(["arm", "body"], 3, task_dim=10, latent_dim=64, hidden=[16])
    obs = obs_batch(5)
    cand = {p: torch.randn(5, 3, 64) for p in ("arm", "body")}
    z, alpha = mix(obs, cand)
    for p in ("arm", "body"):
        assert alpha[p].shape == (5, 3) and (alpha[p] >= 0).all()
        torch.testing.assert_close(alpha[p].sum(-1), torch.ones(5))
        torch.testing.assert_close(z[p], (alpha[p].unsqueeze(-1) * cand[p]).sum(1))  # residual initialised to 0
        torch.testing.assert_close(mix.weights(obs)[p], alpha[p])


# -- the task --------------------------------------------------------------------------------------
def test_points_on_the_path_follow_the_arc_length():
    pts = torch.tensor([[[0.0, 0.0], [2.0, 0.0], [2.0, 3.0]]])
    cum = arc_length(pts)
    torch.testing.assert_close(cum, torch.tensor([[0.0, 2.0, 5.0]]))
    got = point_on_path(pts, cum, torch.tensor([[0.0, 1.0, 2.5, 5.0, 9.0]]))
    torch.testing.assert_close(got, torch.tensor([[[0.0, 0.0], [1.0, 0.0], [2.0, 0.5], [2.0, 3.0], [2.0, 3.0]]]))


def test_the_task_observation_is_invariant_to_a_shared_yaw_and_shift():
    from skill_library.tracking.goal import yaw_quat

    g = torch.Generator().manual_seed(3)
    n = 6
    root = torch.randn(n, 3, generator=g)
    heading = (torch.rand(n, generator=g) * 2 - 1) * math.pi
    rot = yaw_quat(heading)
    targets = torch.randn(n, 5, 2, generator=g) * 3
    base = path_observation(root, rot, targets)
    yaw, shift = 0.9, torch.tensor([4.0, -2.0])
    c, s = math.cos(yaw), math.sin(yaw)
    turn = torch.tensor([[c, -s], [s, c]])
    root2 = root.clone()
    root2[:, :2] = root[:, :2] @ turn.T + shift
    turned = path_observation(root2, yaw_quat(heading + yaw), targets @ turn.T + shift)
    torch.testing.assert_close(turned, base, atol=1e-5, rtol=1e-5)
    # A target straight ahead of the character is at (+d, 0) in its heading frame.
    ahead = root[:, None, :2] + 2.0 * torch.stack([torch.cos(heading), torch.sin(heading)], -1)[:, None]
    local = path_observation(root, rot, ahead)
    torch.testing.assert_close(local, torch.tensor([2.0, 0.0]).expand(n, 2), atol=1e-5, rtol=1e-5)


def test_the_env_gives_the_groups_the_paper_reward_and_ends_off_the_path():
    cfg = PathFollowTaskConfig(history_window=6, history_frames=3)
    env = make_path_follow_env(EnvConfig(num_envs=2), cfg)
    obs = env.reset()
    assert obs.sizes() == {"proprioception": PROPRIO_DIM, "memory": 3 * PROPRIO_DIM, "task": 10, "history": NUM_DOFS}
    task = env.task
    length = task.cumulative[:, -1]
    assert ((length >= cfg.min_length - 1e-4) & (length <= cfg.max_length + 1e-4)).all() and len(LEG_DOFS) == 24
    torch.testing.assert_close(obs["task"][:, :2], torch.zeros(2, 2), atol=0.05, rtol=0)  # the target starts at the root
    _, reward, terminated, _, info = env.step(env.readout.hinge_pos.clone())
    terms = info["reward_terms"]
    assert set(terms) == {"track", "energy"}
    assert ((terms["energy"] <= 0) & (terms["energy"] >= -0.1)).all() and ((terms["track"] > 0.9) & (terms["track"] <= 1)).all()
    torch.testing.assert_close(reward, terms["track"] + terms["energy"])
    assert not terminated.any()
    # A path that starts 3 m away: terminated at once (1.5 m off the current target).
    far = torch.tensor([[[3.0, 0.0], [5.0, 0.0], [7.0, 0.0], [9.0, 0.0], [11.0, 0.0]]]).expand(2, -1, -1)
    env.reset(None, {"points": far, "heading": torch.zeros(2), "speed": torch.ones(2)})
    _, _, terminated, _, info = env.step(env.readout.hinge_pos.clone())
    assert terminated.all() and (info["target_distance"] > 1.5).all()


# -- the stage -------------------------------------------------------------------------------------
TINY = {"env.num_envs": 2, "algorithm.steps_per_env": 4, "algorithm.minibatches": 2, "model.critic_hidden": [16],
        "model.hidden": [16], "task.history_window": 6, "task.history_frames": 3,
        "task.moving_start_probability": 0.0, "runner.resume_from": ""}  # standing starts: no library needed; no real resume point


def test_latent_log_std_anneals_between_500_and_1000():
    from training.stages.path_follow import LatentExplorationConfig, latent_log_std

    ex = LatentExplorationConfig()
    assert [latent_log_std(ex, i) for i in (0, 500, 750, 1000, 5000)] == [-2.5, -2.5, -2.75, -3.0, -3.0]


def test_the_stage_trains_only_the_gates_and_residuals_over_the_frozen_prior_and_decoder(tmp_path):
    from training.algorithms.regularisers import LatentBound, LatentSmooth
    from training.stages.path_follow import PathFollowStage, load_path_follow_config

    skills = export_untrained_tracking(tmp_path / "skills", seed=0)
    tiny = {**TINY, "skills": str(skills), "runner.out": str(tmp_path / "run")}
    cfg = load_path_follow_config("training/configs/path_follow_cpu.yaml", tiny)
    a = cfg.algorithm
    assert (a.steps_per_env, a.epochs) == (4, 4) and cfg.model.prompts_arm == list(PATH_FOLLOW_PROMPTS)
    stage = PathFollowStage(cfg, prior=tiny_prior(), encode=fake_encode)
    ppo = stage.ppo
    assert [(type(r), r.weight) for r in ppo.regularisers] == [(LatentBound, 10.0), (LatentSmooth, 0.1)]
    assert ppo.regularisers[0].bound == 0.1 and ppo.cfg.action_log_std == -2.5
    [group] = ppo.policy_opt.param_groups
    assert {id(p) for p in group["params"]} == {id(p) for p in stage.policy.mixture.parameters()}
    frozen = {**{f"prior.{k}": v.clone() for k, v in stage.policy.prior.state_dict().items()},
              **{f"decoder.{k}": v.clone() for k, v in stage.policy.decoder.state_dict().items()}}
    mixture_before = [p.clone() for p in stage.policy.mixture.parameters()]
    stats = stage.train(2)
    assert stats["iteration"] == 2 and math.isfinite(stats["mean_reward"]) and "latent_bound" in stats and "latent_smooth" in stats
    now = {**{f"prior.{k}": v for k, v in stage.policy.prior.state_dict().items()},
           **{f"decoder.{k}": v for k, v in stage.policy.decoder.state_dict().items()}}
    assert all(torch.equal(v, frozen[k]) for k, v in now.items())  # the prior (and its normalisers) and the decoder unchanged
    assert not all(torch.equal(x, y) for x, y in zip(stage.policy.mixture.parameters(), mixture_before))  # learned
    assert ppo.storage.actions.shape[-1] == 128  # the stored "action" is the sampled latent
    assert ppo.iterations_done == 2
    again = PathFollowStage(load_path_follow_config("training/configs/path_follow_cpu.yaml", tiny), prior=tiny_prior(), encode=fake_encode)
    assert again.runner.resume() and again.runner.iteration == 2 and again.ppo.iterations_done == 2
    for x, y in zip(again.policy.mixture.parameters(), stage.policy.mixture.parameters()):
        assert torch.equal(x, y)


def test_the_update_reuses_the_prior_candidates_of_the_rollout_and_gives_what_recomputing_them_gives(tmp_path):
    from training.stages.path_follow import PathFollowStage, load_path_follow_config

    skills = export_untrained_tracking(tmp_path / "skills", seed=0)
    cfg = load_path_follow_config("training/configs/path_follow_cpu.yaml", {**TINY, "skills": str(skills), "runner.out": str(tmp_path / "run")})
    stage = PathFollowStage(cfg, prior=tiny_prior(), encode=fake_encode)
    prior, calls = stage.policy.prior, []
    forward = prior.forward

    def counted(obs):
        calls.append(obs["proprioception"].shape[0])
        return forward(obs)

    prior.forward = counted
    stage.train(1)
    steps, envs = cfg.algorithm.steps_per_env, cfg.env.num_envs
    assert calls == [envs] * steps  # once per rollout step; none in the 4 epochs x 2 minibatches of the update
    stored = stage.ppo.storage.policy_inputs["prior_candidates"]
    assert stored.shape == (steps, envs, 2 * 3 * 64)
    obs = stage.ppo.storage.flat_observations()
    with torch.no_grad():
        z_cached, _ = stage.policy(obs, stored.flatten(0, 1))
        z_recomputed, _ = stage.policy(obs)
    torch.testing.assert_close(z_cached, z_recomputed)
    with pytest.raises(KeyError, match="prior_candidates"):
        stage.ppo.storage.add(obs.rows(slice(0, envs)), *[torch.zeros(envs)] * 7)


def test_the_stage_refuses_a_prior_with_another_history(tmp_path):
    from training.stages.path_follow import PathFollowStage, load_path_follow_config

    skills = export_untrained_tracking(tmp_path / "skills", seed=0)
    cfg = load_path_follow_config("training/configs/path_follow_cpu.yaml", {"skills": str(skills), "runner.out": str(tmp_path / "run"),
                                                                              "task.moving_start_probability": 0.0, "runner.resume_from": ""})
    assert (cfg.task.history_window, cfg.task.history_frames) == (60, 6)  # the paper's prior reads 6 frames of 60
    with pytest.raises(ValueError, match="history"):
        PathFollowStage(cfg, prior=tiny_prior(), encode=fake_encode)


# -- the skill: export, begin / goal / status -----------------------------------------------------
def test_the_export_loads_as_the_skill_encoder_and_the_skill_follows_waypoints(tmp_path):
    from types import SimpleNamespace

    from hetskills_runtime.program.models import PathFollowUnit
    from hetskills_runtime.skills.checkpoints import load_module
    from skill_library.path_follow.skill import PathFollowSkill
    from training.stages.path_follow import PathFollowStage, load_path_follow_config

    skills = export_untrained_tracking(tmp_path / "skills", seed=0)
    overrides = {**TINY, "skills": str(skills), "runner.out": str(tmp_path / "run")}
    cfg = load_path_follow_config("training/configs/path_follow_cpu.yaml", overrides)
    stage = PathFollowStage(cfg, prior=tiny_prior(), encode=fake_encode)
    stage.export(tmp_path / "skills")
    skill = PathFollowSkill()
    encoder, manifest = load_module(tmp_path / "skills" / "path_follow", lambda m: skill.build_encoder(m["config"]))
    assert manifest["condition"] == "path_follow" and manifest["decoder_fingerprint"] == stage.decoder_fingerprint
    obs = obs_batch(3)
    torch.testing.assert_close(torch.cat([encoder(obs)[p] for p in ("arm", "body")], -1), stage.policy(obs)[0])

    from skill_library.tracking.goal import yaw_quat

    n = 2
    body_pos = torch.zeros(n, 24, 3)
    body_pos[:, :, 2] = 0.9
    body_rot = yaw_quat(torch.zeros(n))[:, None].expand(n, 24, 4).clone()
    state = SimpleNamespace(body_pos=body_pos, body_rot=body_rot, body_vel=torch.zeros(n, 24, 3), body_angvel=torch.zeros(n, 24, 3))
    unit = PathFollowUnit.model_validate({"skill": "path_follow", "condition": {"waypoints": [[2.0, 0.0], [2.0, 2.0]], "max_speed": 1.0,
                                                                               "max_acceleration": 1.0},
                                          "terminate": {"kind": "schedule_complete"}})
    context = SimpleNamespace(state=state, scene=None, encoder=encoder)
    schedule = skill.begin(unit, context)
    assert schedule.points.shape == (n, 3, 2) and float(schedule.cumulative[0, -1]) == pytest.approx(4.0)
    goal = skill.goal(state, schedule, 0.0)
    assert set(goal) == {"proprioception", "memory", "task"} and goal["task"].shape == (n, 10)
    z = encoder({**goal, "history": torch.zeros(n, NUM_DOFS)})
    assert z["arm"].shape == (n, 64)
    assert not skill.status(state, schedule, 0.0).lost.any()
    late = skill.status(state, schedule, 100.0)  # the target is at the end, 2.8 m away; the schedule is over
    assert late.lost.all() and late.schedule_complete.all()


PROGRAM = """\
name: walk
scene:
  objects:
    - {kind: path_marker, name: route, points: [[0.5, 0.0], [1.0, 0.5]]}
units:
  - name: follow
    skill: path_follow
    initialization: {spawn: {position: [0.0, 0.0]}}
    condition: {path: route, max_speed: 1.0, max_acceleration: 2.0}
    terminate: {kind: schedule_complete}
"""


@pytest.fixture
def path_follow_registered(tmp_path):
    from hetskills_runtime.skills import register, skills
    from hetskills_runtime.skills.registry import unregister
    from skill_library.path_follow.skill import PathFollowSkill
    from training.stages.path_follow import PathFollowStage, load_path_follow_config

    was = "path_follow" in skills()
    register(PathFollowSkill(), replace=True)
    root = export_untrained_tracking(tmp_path / "skills", seed=0)
    overrides = {**TINY, "skills": str(root), "runner.out": str(tmp_path / "run")}
    cfg = load_path_follow_config("training/configs/path_follow_cpu.yaml", overrides)
    PathFollowStage(cfg, prior=tiny_prior(), encode=fake_encode).export(root)
    yield root
    if not was:
        unregister("path_follow")


def test_a_path_follow_unit_runs_in_the_executor(path_follow_registered, tmp_path):
    from hetskills_runtime.program.compile import compile_program
    from hetskills_runtime.program.executor import ProgramExecutor
    from hetskills_runtime.program.loader import load_program
    from skill_library.path_follow.encoder import PathFollowEncoder

    (tmp_path / "p.yaml").write_text(PROGRAM)
    plan = compile_program(load_program(tmp_path / "p.yaml"), skills_root=path_follow_registered)
    assert isinstance(plan.encoders["path_follow"], PathFollowEncoder)
    executor = ProgramExecutor(plan, episodes=2, end_on_fall=False, max_unit_seconds=4.0)
    outcomes = executor.run()
    # The path is 0.5 + sqrt(0.5) m from the spawn; the target ramps up to 1 m/s in 0.5 s (0.25 m), then cruises:
    # it reaches the end after 0.5 + (1.207 - 0.25) s, and the schedule ends hold_seconds (1 s) later.
    assert [o.ended_by for o in outcomes] == ["schedule_complete"] * 2
    assert outcomes[0].seconds == pytest.approx(0.5 + (0.5 + math.sqrt(0.5) - 0.25) + 1.0, abs=0.04)


# -- moving starts and the target's start speed -------------------------------------------------------
def test_the_target_starting_at_speed_covers_the_path_when_end_time_says():
    from skill_library.path_follow.task import end_time, target_distance

    speed, v0 = torch.tensor([1.5, 1.5, 1.0]), torch.tensor([0.0, 1.0, 1.0])
    for length in (0.2, 5.0):  # inside the ramp and beyond it
        cum = torch.tensor([[0.0, length]] * 3)
        t_end = end_time(cum, speed, 2.0, v0)
        torch.testing.assert_close(target_distance(t_end, speed, 2.0, v0), torch.full((3,), length))
    # from 1 m/s at 2 m/s^2 to 1.5 m/s: 0.25 s of ramp (0.3125 m), then cruise
    torch.testing.assert_close(target_distance(torch.tensor([0.25, 1.25]), torch.tensor(1.5), 2.0, 1.0), torch.tensor([0.3125, 1.8125]))
    assert float(end_time(torch.tensor([[0.0, 5.0]]), torch.tensor([1.0]), 2.0, torch.tensor([1.0]))) == pytest.approx(5.0)


def gliding_library():
    from hetskills_runtime.motion.library import MotionLibrary
    from test_t2m_task import walking_clip

    return MotionLibrary.from_clips([walking_clip("glide", 4.0, 1.2, 0.7)])


def test_moving_starts_begin_mid_clip_with_its_past_as_history_and_the_target_at_walking_speed():
    cfg = PathFollowTaskConfig(history_window=6, history_frames=3, moving_start_probability=1.0)
    env = make_path_follow_env(EnvConfig(num_envs=4), cfg, seed=0, library=gliding_library())
    env.reset()
    task = env.task
    assert bool(env.episode["moving"].all())
    # the glide's speed, capped at the episode's cruising speed
    torch.testing.assert_close(task.start_speed, task.speed.clamp(max=1.2), atol=0.02, rtol=0)
    # the root faces the clip's heading, and the path's first segment leaves within max_turn of it
    first = task.points[:, 1] - task.points[:, 0]
    angle = torch.atan2(first[:, 1], first[:, 0])
    assert bool(((angle - 0.7).abs() <= cfg.max_turn + 1e-4).all())
    # the history is the clip's past: gliding frames (root speed 1.2 m/s in the heading frame), not the standing pose
    standing = make_path_follow_env(EnvConfig(num_envs=4), PathFollowTaskConfig(history_window=6, history_frames=3), seed=0)
    standing.reset()
    assert not torch.allclose(task.history.sample(), standing.task.history.sample())
    assert not bool(standing.episode["moving"].any()) and bool((standing.task.start_speed == 0).all())


def test_moving_starts_need_a_library():
    from skill_library.path_follow.task import PathFollowTask

    with pytest.raises(ValueError, match="moving_start_probability > 0 needs a motion library"):
        PathFollowTask(PathFollowTaskConfig(moving_start_probability=0.5))
