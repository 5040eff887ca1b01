"""Stage 4's strike: the reward terms on hand-built states, the target reset per episode, the task's end, the
latent-space PPO stage over a tiny untrained prior with fake prompt embeddings, the export with its style, and the
runtime skill (begin / goal / status, the style check, one unit in the executor)."""

import math
from types import SimpleNamespace

import pytest
import torch
from downstream_fixtures import fake_encode, tiny_prior
from program_fixtures import export_untrained_tracking

from hetskills_runtime.character import rotations as R
from hetskills_runtime.character.skeleton import NUM_DOFS
from hetskills_runtime.env.batched import EnvConfig
from hetskills_runtime.sim.observations import PROPRIO_DIM
from skill_library.strike.encoder import STRIKE_PROMPTS
from skill_library.strike.task import StrikeTaskConfig, make_strike_env, strike_terms, target_observation

TINY = {"env.num_envs": 2, "algorithm.steps_per_env": 4, "algorithm.minibatches": 2, "model.critic_hidden": [16],
        "model.hidden": [16], "task.history_window": 6, "task.history_frames": 3}
X, Z = torch.tensor([1.0, 0.0, 0.0]), torch.tensor([0.0, 0.0, 1.0])




def quat(axis: torch.Tensor, degrees: float, n: int = 1) -> torch.Tensor:
    return R.quat_from_axis_and_angle(axis.expand(n, 3), torch.full((n,), math.radians(degrees)))


# -- the reward ------------------------------------------------------------------------------------
def test_the_reward_terms_on_hand_built_states():
    root = torch.tensor([[0.0, 0.0, 0.9]])
    facing_x = quat(Z, 0.0)
    target = torch.tensor([[2.0, 0.0, 0.0]])
    force, vel = torch.zeros(1, NUM_DOFS), torch.zeros(1, NUM_DOFS)
    force[0, 5], vel[0, 5] = 100.0, 10.0  # P = 1000 -> 0.01
    no = torch.tensor([False])
    # Upright target 2 m ahead, halfway from 4 m, approaching at 2.5 m/s, facing it:
    # 0.6 * 0 + 0.2 * 1 + 0.1 * 0.5 + 0.1 * 1 - 0.01.
    terms = strike_terms(root, facing_x, torch.tensor([[2.5, 0.0, 0.0]]), target, quat(Z, 30.0), torch.tensor([4.0]), no, force, vel)
    assert set(terms) == {"rot", "vel", "prog", "toward", "energy"}
    assert float(sum(terms.values())) == pytest.approx(0.2 + 0.05 + 0.1 - 0.01, abs=1e-5)
    # Tilted 60 degrees: r_rot = 1 - cos 60 = 0.5; walking at 1.5 m/s: r_vel = exp(-4); facing 90 degrees off: r_toward = 0.
    terms = strike_terms(root, quat(Z, 90.0), torch.tensor([[1.5, 0.0, 0.0]]), target, quat(X, 60.0), torch.tensor([4.0]), no,
                         force, vel)
    assert float(terms["rot"]) == pytest.approx(0.3, abs=1e-5) and float(terms["vel"]) == pytest.approx(0.2 * math.exp(-4), abs=1e-6)
    assert float(terms["toward"]) == pytest.approx(0.0, abs=1e-6)
    # Moving away, farther than at the start: no velocity or progress reward; the energy penalty is clipped at 0.1.
    terms = strike_terms(root, facing_x, torch.tensor([[-2.0, 0.0, 0.0]]), target, quat(Z, 0.0), torch.tensor([1.0]), no,
                         force * 100, vel)
    assert float(terms["prog"]) == 0.0 and float(terms["vel"]) < 1e-8 and float(terms["energy"]) == pytest.approx(-0.1)
    # Knocked down: the strike part is 1 (each term at its weight), the energy still counts.
    terms = strike_terms(root, quat(Z, 180.0), torch.zeros(1, 3), target, quat(X, 85.0), torch.tensor([4.0]), torch.tensor([True]),
                         force, vel)
    assert {k: round(float(v), 6) for k, v in terms.items()} == {"rot": 0.6, "vel": 0.2, "prog": 0.1, "toward": 0.1, "energy": -0.01}


def test_the_task_observation_is_the_target_in_the_heading_frame():
    root = torch.tensor([[1.0, 1.0, 0.9]])
    target = torch.tensor([[1.0, 3.0, 0.0]])  # 2 m along +y: straight ahead of a character facing +y
    obs = target_observation(root, quat(Z, 90.0), target, quat(X, 90.0))
    # The target's axis tipped about world x points along -y: behind the character.
    torch.testing.assert_close(obs, torch.tensor([[2.0, 0.0, -0.9, -1.0, 0.0, 0.0]]), atol=1e-5, rtol=0)


# -- the task --------------------------------------------------------------------------------------
def test_each_episode_puts_the_target_upright_at_a_new_place_in_range():
    cfg = StrikeTaskConfig(history_window=6, history_frames=3)
    env = make_strike_env(EnvConfig(num_envs=4), cfg)
    obs = env.reset()
    assert obs.sizes() == {"proprioception": PROPRIO_DIM, "memory": 3 * PROPRIO_DIM, "task": 6, "history": NUM_DOFS}
    assert list(env.model.objects) == ["strike_target"]
    first = env.readout.object_pos[:, 0].clone()
    distance = (first[:, :2] - env.readout.body_pos[:, 0, :2]).norm(dim=-1)
    assert ((distance >= 0.5 - 1e-4) & (distance <= 10.0 + 1e-4)).all() and (first[:, 2].abs() < 1e-6).all()
    torch.testing.assert_close(env.task.start_distance, distance)
    torch.testing.assert_close(obs["task"][:, 3:], Z.expand(4, 3), atol=1e-5, rtol=0)  # upright
    env.reset()
    assert not torch.allclose(env.readout.object_pos[:, 0], first)  # redrawn
    # As the options say: a target lying on the floor (tilted 90 degrees) is knocked down at once; the strike part is 1,
    # and the episode ends down_seconds later.
    lying = torch.tensor([[1.0, 0.0, 0.15]]).expand(4, 3)
    env.task.cfg.down_seconds = 0.1
    env.reset(None, {"target_pos": lying, "target_rot": quat(X, 90.0, 4), "heading": torch.zeros(4)})
    torch.testing.assert_close(env.readout.object_pos[:, 0], lying)
    _, reward, terminated, truncated, info = env.step(env.readout.hinge_pos.clone())
    assert info["knocked_down"].all() and not terminated.any() and not truncated.any()
    torch.testing.assert_close(reward, 1.0 + info["reward_terms"]["energy"])
    for _ in range(3):
        _, _, _, truncated, info = env.step(env.readout.hinge_pos.clone())
        if truncated.all():
            break
    assert truncated.all()
    assert not env.task.knocked.any()  # the restarted episodes
    # A fall (the pelvis below 0.3 m) terminates.
    r = env.readout
    low = SimpleNamespace(**{k: getattr(r, k) for k in ("body_rot", "body_vel", "body_angvel", "object_pos", "object_rot",
                                                          "actuator_force", "hinge_vel")}, body_pos=r.body_pos.clone())
    low.body_pos[:2, 0, 2] = 0.2
    step = env.task.evaluate(low, r.hinge_pos, r.hinge_pos)
    assert step.terminated.tolist() == [True, True, False, False]


# -- the stage, the export, the skill --------------------------------------------------------------
def test_the_config_takes_the_style_prompts_and_refuses_another_style():
    from training.stages.strike import load_strike_config

    for style in ("kick", "push"):
        cfg = load_strike_config(f"training/configs/strike_{style}_cpu.yaml")
        assert cfg.style == style and cfg.model.prompts_arm == cfg.model.prompts_body == list(STRIKE_PROMPTS[style])
        assert cfg.task.min_distance == 0.5 and cfg.task.max_distance == 10.0 and (cfg.task.history_window, cfg.task.history_frames) == (60, 6)
    with pytest.raises(ValueError, match="style"):
        load_strike_config("training/configs/strike_kick_cpu.yaml", {"style": "punch"})


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    from training.stages.strike import StrikeStage, load_strike_config

    tmp = tmp_path_factory.mktemp("strike")
    root = export_untrained_tracking(tmp / "skills", seed=0)
    cfg = load_strike_config("training/configs/strike_kick_cpu.yaml", {**TINY, "skills": str(root), "runner.out": str(tmp / "run")})
    stage = StrikeStage(cfg, prior=tiny_prior(), encode=fake_encode)
    before = [p.clone() for p in stage.policy.mixture.parameters()]
    stats = stage.train(2)
    stage.export(root)
    return SimpleNamespace(stage=stage, stats=stats, before=before, root=root)


def test_the_stage_trains_the_mixture_in_latent_space(trained):
    stage, stats = trained.stage, trained.stats
    assert stats["iteration"] == 2 and math.isfinite(stats["mean_reward"]) and "latent_bound" in stats
    assert stage.task_dim == 6 and stage.policy.prior.num_branches == 3 and stage.ppo.storage.actions.shape[-1] == 128
    torch.testing.assert_close(stage.policy.prior.prompts[0], fake_encode(list(STRIKE_PROMPTS["kick"])))
    assert not all(torch.equal(x, y) for x, y in zip(stage.policy.mixture.parameters(), trained.before))


def strike_state(n: int, target_rot: torch.Tensor | None = None, pelvis: float = 0.9):
    body_pos = torch.zeros(n, 24, 3)
    body_pos[:, :, 2] = pelvis
    body_rot = quat(Z, 0.0, n)[:, None].expand(n, 24, 4).clone()
    rot = quat(Z, 0.0, n) if target_rot is None else target_rot
    return SimpleNamespace(body_pos=body_pos, body_rot=body_rot, body_vel=torch.zeros(n, 24, 3), body_angvel=torch.zeros(n, 24, 3),
                           object_pos=torch.tensor([2.0, 0.0, 0.0]).expand(n, 1, 3), object_rot=rot[:, None])


def strike_unit(style: str):
    from hetskills_runtime.program.models import StrikeUnit

    return StrikeUnit.model_validate({"skill": "strike", "condition": {"target": "target", "style": style},
                                      "terminate": {"kind": "knocked_down", "object": "target"}})


def test_the_export_loads_as_the_skill_encoder_and_the_skill_strikes(trained):
    from hetskills_runtime.sim.scene import Scene, StrikeTarget
    from hetskills_runtime.skills.checkpoints import load_module
    from skill_library.strike.skill import StrikeSkill

    skill = StrikeSkill()
    encoder, manifest = load_module(trained.root / "strike", lambda m: skill.build_encoder(m["config"]))
    assert manifest["condition"] == "strike" and manifest["style"] == "kick" and encoder.config.style == "kick"
    assert manifest["decoder_fingerprint"] == trained.stage.decoder_fingerprint and encoder.config.task_dim == 6
    n = 2
    scene = Scene(objects=[StrikeTarget(name="target", position=(2.0, 0.0, 0.0))])
    state = strike_state(n)
    schedule = skill.begin(strike_unit("kick"), SimpleNamespace(state=state, scene=scene, encoder=encoder))
    torch.testing.assert_close(schedule.start_distance, torch.full((n,), 2.0))
    goal = skill.goal(state, schedule, 0.0)
    assert set(goal) == {"proprioception", "memory", "task"} and goal["memory"].shape == (n, 3 * PROPRIO_DIM)
    torch.testing.assert_close(goal["task"], torch.tensor([2.0, 0.0, -0.9, 0.0, 0.0, 1.0]).expand(n, 6), atol=1e-5, rtol=0)
    inputs = {**goal, "history": torch.zeros(n, NUM_DOFS)}
    z = encoder(inputs)
    torch.testing.assert_close(torch.cat([z["arm"], z["body"]], -1), trained.stage.policy(inputs)[0])
    status = skill.status(state, schedule, 0.1)
    assert not status.schedule_complete.any() and not status.lost.any()
    down = skill.status(strike_state(n, quat(X, 80.0, n)), schedule, 0.2)  # past the knocked_down predicate's 78 degrees
    assert down.schedule_complete.all() and down.progress == 1.0
    assert not skill.status(strike_state(n, quat(X, 70.0, n)), schedule, 0.2).schedule_complete.any()
    assert skill.status(strike_state(n, pelvis=0.2), schedule, 0.2).lost.all()
    # Touches (columns: humanoid, left leg, right leg, left hand, right hand): row 0 kicks, row 1 walks into the target
    # chest first; the kick checkpoint's legs strike, so row 1 is lost to a foul and its knock-down does not count.
    touched = strike_state(n)
    touched.object_touch = torch.tensor([[[2.0, 0, 2, 0, 0]], [[1.0, 0, 0, 0, 0]]])
    fresh = skill.begin(strike_unit("kick"), SimpleNamespace(state=state, scene=scene, encoder=encoder))
    status = skill.status(touched, fresh, 0.1)
    assert status.lost.tolist() == [False, True] and status.lost_reason == "foul"
    down = skill.status(strike_state(n, quat(X, 80.0, n)), fresh, 0.2)
    assert down.schedule_complete.tolist() == [True, False] and down.lost.tolist() == [False, True]
    # A state of the character alone: the target where the program scene put it.
    alone = SimpleNamespace(**{k: getattr(state, k) for k in ("body_pos", "body_rot", "body_vel", "body_angvel")})
    torch.testing.assert_close(skill.goal(alone, schedule, 0.1)["task"], goal["task"])


def test_a_unit_of_the_other_style_is_refused_by_name(trained):
    from hetskills_runtime.sim.scene import Scene, StrikeTarget
    from hetskills_runtime.skills.checkpoints import load_module
    from skill_library.strike.skill import StrikeSkill

    skill = StrikeSkill()
    encoder, _ = load_module(trained.root / "strike", lambda m: skill.build_encoder(m["config"]))
    scene = Scene(objects=[StrikeTarget(name="target", position=(2.0, 0.0, 0.0))])
    with pytest.raises(ValueError, match=r"asks for a 'push' strike but the strike checkpoint was trained for 'kick'"):
        skill.begin(strike_unit("push"), SimpleNamespace(state=strike_state(1), scene=scene, encoder=encoder))
    # ... and found before anything runs (hetskills validate, exec's compile step), at the unit's field
    (problem,) = skill.unit_problems(strike_unit("push"), encoder)
    assert problem[0] == ("condition", "style") and "strike_push_cpu.yaml, or ask for style: kick" in problem[1]
    assert skill.unit_problems(strike_unit("kick"), encoder) == []


PROGRAM = """\
name: strike
scene:
  objects:
    - {kind: strike_target, name: target, position: [1.5, 0.0, 0.0]}
units:
  - name: strike
    skill: strike
    initialization: {spawn: {position: [0.0, 0.0], heading: 0.0}}
    condition: {target: target, style: kick}
    terminate:
      kind: any
      of:
        - {kind: knocked_down, object: target}
        - {kind: timeout, seconds: 0.5}
"""


def test_a_strike_unit_runs_in_the_executor(trained, tmp_path):
    from hetskills_runtime.program.compile import compile_program
    from hetskills_runtime.program.executor import ProgramExecutor
    from hetskills_runtime.program.loader import load_program
    from skill_library.strike.encoder import StrikeEncoder

    (tmp_path / "p.yaml").write_text(PROGRAM)
    plan = compile_program(load_program(tmp_path / "p.yaml"), skills_root=trained.root)
    assert isinstance(plan.encoders["strike"], StrikeEncoder)
    [outcome] = ProgramExecutor(plan, episodes=1, end_on_fall=False, max_unit_seconds=2.0).run()
    assert outcome.ended_by in ("timeout", "knocked_down") and outcome.seconds <= 0.55


# -- which bodies strike, and the approach-and-strike rule ----------------------------------------------
def test_a_first_touch_by_another_part_than_the_striking_ones_fouls():
    from skill_library.strike.task import first_touch_fouls

    # columns: humanoid, left leg, right leg, left hand, right hand; the hands strike
    touch = torch.tensor([[0.0, 0, 0, 0, 0], [2, 0, 0, 1, 1], [3, 0, 0, 1, 1], [1, 1, 0, 0, 0], [1, 0, 0, 0, 0]])
    fouled, struck = first_touch_fouls(touch, [3, 4], torch.tensor([False, False, False, False, True]))
    # no touch; both hands only; the hands and the chest at once; a leg first; the chest after the hands struck
    assert fouled.tolist() == [False, False, True, True, False]
    assert struck.tolist() == [False, True, True, False, True]


def test_the_sim_counts_touches_per_part_and_a_push_target_hit_with_the_body_fouls():
    # Row 0: the target stands between the legs, against the pelvis (it touches at once); row 1: 5 m ahead.
    options = {"heading": torch.zeros(2), "target_pos": torch.tensor([[0.1, 0.0, 0.0], [5.0, 0.0, 0.0]])}
    env = make_strike_env(EnvConfig(num_envs=2), StrikeTaskConfig(history_window=6, history_frames=3))  # any body strikes
    env.reset(None, options)
    _, _, terminated, _, info = env.step(env.readout.hinge_pos.clone())
    touch = env.readout.object_touch[:, 0]  # humanoid, left leg, right leg, left hand, right hand
    assert touch.shape == (2, 5) and touch[0, 0] > touch[0, 1] > 0 and touch[0, 2] > 0 and touch[0, 3:].sum() == 0
    assert touch[1].sum() == 0 and not info["fouled"].any() and not terminated.any()
    push = make_strike_env(EnvConfig(num_envs=2), StrikeTaskConfig(history_window=6, history_frames=3,
                                                                    striking_parts=["left_hand", "right_hand"]))
    push.reset(None, options)
    _, _, terminated, _, info = push.step(push.readout.hinge_pos.clone())
    assert info["fouled"].tolist() == [True, False] and terminated.tolist() == [True, False]
    with pytest.raises(ValueError, match="striking_parts: unknown part"):
        StrikeTaskConfig(striking_parts=["head"])


def test_the_approach_rule_walks_toward_the_target_and_strikes_when_close_and_facing_it():
    from skill_library.gate_rules import RuleMixture
    from skill_library.strike.steering import StrikeApproachRule

    rule = StrikeApproachRule(straight=0, left=1, right=2, strike=3, threshold_deg=20.0, strike_distance=0.8, strike_bearing_deg=30.0)
    xy = torch.tensor([[5.0, 0.0], [2.0, 2.0], [2.0, -2.0], [0.6, 0.1], [0.3, 0.5], [-0.5, 0.0]])
    task = torch.cat([xy, torch.zeros(6, 1), Z.expand(6, 3)], -1)
    # ahead; left; right; close and ahead: strike; close but 59 degrees left: turn; close behind: turn (atan2 -> 180)
    assert rule.choice(task).tolist() == [0, 1, 2, 3, 1, 1]
    with pytest.raises(ValueError, match="prompt indices 0, 1, 2, 3 must be below M = 3"):
        RuleMixture(["arm", "body"], 3, rule)


def test_the_style_sets_the_striking_parts():
    from training.stages.strike import load_strike_config

    assert load_strike_config("training/configs/strike_kick_cpu.yaml").task.striking_parts == ["left_leg", "right_leg"]
    assert load_strike_config("training/configs/strike_push_cpu.yaml").task.striking_parts == ["left_hand", "right_hand"]


def test_the_approach_path_runs_straight_to_short_of_the_target_and_turns_toward_one_behind():
    from skill_library.strike.approach import ApproachConfig, approach_path

    cfg = ApproachConfig(lead=0.3, speed=1.2, stop_gap=0.6, max_bearing_deg=90.0)
    targets = torch.tensor([[3.0, 0.0], [0.5, 0.0], [-2.0, 1e-4], [0.0, -3.0]])
    path = approach_path(targets, cfg, future_points=5, preview_seconds=0.5).reshape(4, 5, 2)
    torch.testing.assert_close(path[0], torch.tensor([[0.3, 0.0], [0.9, 0.0], [1.5, 0.0], [2.1, 0.0], [2.4, 0.0]]))
    torch.testing.assert_close(path[1], torch.zeros(5, 2))  # already within the stop gap: stand
    # Behind, a hair to the left: along the line 90 degrees left, 2 m - 0.6 m long.
    torch.testing.assert_close(path[2], torch.tensor([[0.0, 0.3], [0.0, 0.9], [0.0, 1.4], [0.0, 1.4], [0.0, 1.4]]), atol=1e-5, rtol=0)
    torch.testing.assert_close(path[3], torch.tensor([[0.0, -0.3], [0.0, -0.9], [0.0, -1.5], [0.0, -2.1], [0.0, -2.4]]), atol=1e-5, rtol=0)


def test_the_path_follow_approach_walks_with_the_walker_and_strikes_with_the_strike_prompt(trained):
    from skill_library.language_prior import LanguageGuidedPolicy, LanguagePrior, PriorMixture
    from skill_library.strike.approach import ApproachConfig, PathFollowApproach, approach_path

    striker = trained.stage.policy.eval()
    parts, latent = list(striker.part_names), striker.latent_dim
    prompts = fake_encode(["w0", "w1", "w2", "w3"])[None].expand(len(parts), -1, -1).contiguous()
    walker = LanguageGuidedPolicy(LanguagePrior(tiny_prior(), prompts), PriorMixture(parts, 4, 10, latent), striker.decoder).eval()
    cfg = ApproachConfig(strike=2)
    approach = PathFollowApproach(walker, striker, cfg)
    n = 3
    xy = torch.tensor([[4.0, 1.0], [0.6, 0.1], [0.5, 0.5]])  # far; close and facing it; close but 45 degrees aside
    torch.manual_seed(1)
    obs = {"proprioception": torch.randn(n, PROPRIO_DIM), "history": torch.randn(n, NUM_DOFS),
           "memory": torch.randn(n, 3 * PROPRIO_DIM), "task": torch.cat([xy, torch.zeros(n, 1), Z.expand(n, 3)], -1)}
    z, striking = approach.choose(obs)
    assert striking.tolist() == [False, True, False] and z.shape == (n, len(parts) * latent)
    walk, _ = walker.latents({**obs, "task": approach_path(xy, cfg, 5, 0.5)})
    torch.testing.assert_close(z[[0, 2]], walk[[0, 2]])
    strike = striker.prior(obs)
    torch.testing.assert_close(z[1], torch.cat([strike[p][1, 2] for p in parts]))
    torch.testing.assert_close(approach.choose(obs, striker.prior_candidates(obs))[0], z)  # candidates given: the same
    targets, _ = approach.act(obs)
    assert targets.shape == (n, NUM_DOFS)
    with pytest.raises(ValueError, match="strike prompt 5 is not one of the strike policy's 3 prompts"):
        PathFollowApproach(walker, striker, ApproachConfig(strike=5))


def test_the_mixture_distils_the_path_follow_approach_teacher(tmp_path):
    from skill_library.language_prior import LanguageGuidedPolicy, LanguagePrior, PriorMixture
    from skill_library.strike.approach import ApproachConfig, PathFollowApproach
    from training.stages.steering import distil_teacher, student_error, teacher_rollout
    from training.stages.strike import StrikeStage, load_strike_config

    root = export_untrained_tracking(tmp_path / "skills", seed=0)
    overrides = {**TINY, "skills": str(root), "runner.out": str(tmp_path / "run"), "steering.teacher": "path_follow",
                 "steering.env_steps": 6, "steering.epochs": 40, "steering.dagger_rounds": 1, "steering.strike": 2}
    cfg = load_strike_config("training/configs/strike_push_cpu.yaml", overrides)
    stage = StrikeStage(cfg, prior=tiny_prior(), encode=fake_encode)
    policy = stage.policy
    parts = list(policy.part_names)
    prompts = fake_encode(["w0", "w1", "w2", "w3"])[None].expand(len(parts), -1, -1).contiguous()
    walker_mixture = PriorMixture(parts, 4, 10, policy.latent_dim, [16], residual_init_scale=1.0)
    walker = LanguageGuidedPolicy(LanguagePrior(tiny_prior(), prompts), walker_mixture, policy.decoder).eval()
    teacher = PathFollowApproach(walker, policy, ApproachConfig(strike=2))
    data = teacher_rollout(stage, teacher, 6)
    assert data.targets.shape == (6 * 2, len(parts) * policy.latent_dim) and data.candidates.shape[0] == 12
    before = student_error(stage, data)
    lines = []
    samples = distil_teacher(stage, teacher, cfg.steering, log=lines.append)
    assert samples == 2 * 6 * 2  # the teacher's rollout and one DAgger round, 6 steps of 2 envs each
    assert any("closed_loop_teacher_mse" in line for line in lines)
    fitted = [line["teacher_mse"] for line in lines if "teacher_mse" in line]
    assert fitted[-1] < 0.5 * fitted[0] and student_error(stage, data) < before
    with pytest.raises(ValueError, match="steering.teacher must be 'rule' or 'path_follow', got 'tracker'"):
        load_strike_config("training/configs/strike_push_cpu.yaml", {"steering.teacher": "tracker"})
