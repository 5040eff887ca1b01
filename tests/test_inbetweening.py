"""Stage 3's motion in-betweening skill: the keyframe goal, the encoder, the task, the Distill stage on
tiny networks, and an ``inbetweening`` unit through the compiler and the executor."""

import json

import pytest
import torch
from program_fixtures import export_untrained_tracking, write_standing_library
from test_vr_tracking import random_bodies, turned, walking_clip

from hetskills_runtime.character.skeleton import NUM_DOFS
from hetskills_runtime.env.batched import EnvConfig
from hetskills_runtime.motion.library import MotionLibrary
from hetskills_runtime.sim.observations import GOAL_FRAME_DIM, PROPRIO_DIM, goal_frame
from skill_library.inbetweening.encoder import InbetweeningEncoder, InbetweeningEncoderConfig
from skill_library.inbetweening.goal import KEYFRAME_GOAL_DIM, POSE_DIM, keyframe_error, keyframe_goal
from skill_library.inbetweening.task import InbetweeningTaskConfig, make_inbetweening_env
from skill_library.tracking.goal import tracking_goal

TINY_ENCODER = {"token_dim": 16, "heads": 2, "feedforward": 16, "layers": 1}


# -- the keyframe goal -----------------------------------------------------------------------------
def test_the_keyframe_goal_is_the_goal_frames_pose_and_the_offset_in_seconds():
    state, key = random_bodies(5, 0), random_bodies(5, 1)
    offset = torch.tensor([0.2, 0.5, 1.0, 0.17, 0.0])
    goal = keyframe_goal(state, key, offset)
    assert goal.shape == (5, KEYFRAME_GOAL_DIM) == (5, 433) and POSE_DIM == 432
    full = goal_frame(state.body_pos, state.body_rot, state.body_vel, state.body_angvel,
                      key.body_pos, key.body_rot, key.body_vel, key.body_angvel)
    torch.testing.assert_close(goal[:, :432], full[:, :432])  # positions, position errors, rotations, rotation errors
    torch.testing.assert_close(goal[:, 432], offset)
    # A keyframe is a pose: its velocities do not matter; a shared turn and move does not either.
    still = random_bodies(5, 1)
    still.body_vel.zero_(), still.body_angvel.zero_()
    assert torch.equal(keyframe_goal(state, still, offset), goal)
    torch.testing.assert_close(keyframe_goal(turned(state, 0.7, [1.0, 2.0, 0.0]), turned(key, 0.7, [1.0, 2.0, 0.0]), offset), goal,
                               atol=1e-5, rtol=1e-5)
    assert GOAL_FRAME_DIM - POSE_DIM == 24 * 6  # the velocity blocks left out
    moved = key.body_pos + torch.tensor([0.3, 0.0, 0.0])
    torch.testing.assert_close(keyframe_error(moved, key.body_pos), torch.full((5,), 0.3))


# -- the encoder -------------------------------------------------------------------------------
def test_the_encoder_is_two_part_transformers_over_state_keyframe_and_three_history_tokens():
    enc = InbetweeningEncoder()
    cfg = enc.config
    assert (cfg.token_dim, cfg.history_frames, cfg.history_window, cfg.num_tokens) == (256, 3, 30, 5)
    assert enc.observation_sizes() == {"proprioception": PROPRIO_DIM, "goal": 433, "history": NUM_DOFS, "memory": 3 * PROPRIO_DIM}
    assert list(enc.encoders) == ["arm", "body"]
    part = enc.encoders["arm"]
    assert (part.text_proj.in_features, part.position.shape) == (433, (1, 5, 256))
    obs = {k: torch.randn(4, v) for k, v in enc.observation_sizes().items()}
    z = enc(obs)
    assert all(v.shape == (4, 64) for v in z.values()) and not torch.equal(z["arm"], z["body"])
    enc.update_normalizers(obs)
    assert float(enc.goal_norm.count) == 4 and float(enc.history_norm.count) == 12
    changed = enc({**obs, "goal": obs["goal"] + torch.randn(4, 433)})
    assert not torch.equal(changed["arm"], enc(obs)["arm"])
    with pytest.raises(KeyError, match="memory"):
        enc({k: v for k, v in obs.items() if k != "memory"})
    with pytest.raises(ValueError, match="size 432"):
        enc({**obs, "goal": obs["goal"][:, :432]})
    assert set(InbetweeningEncoderConfig().to_dict()) == {"num_parts", "latent_dim", "token_dim", "layers", "heads", "feedforward",
                                                           "history_frames", "history_window", "activation"}
    with pytest.raises(ValueError, match="divisible"):
        InbetweeningEncoderConfig(token_dim=10, heads=4)


# -- the task ----------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def library():
    return MotionLibrary.from_clips([walking_clip("ahead", 2.0, 1.0, 0.0), walking_clip("left", 1.5, 0.5, 1.2)])


def test_the_task_aims_at_a_frame_5_to_30_steps_ahead_and_draws_again_when_reached(library):
    no_resets = InbetweeningTaskConfig(termination_distance=1e9, end_at_clip_end=False)
    env = make_inbetweening_env(library, EnvConfig(num_envs=3), no_resets)
    obs = env.reset(None, {"clip": torch.tensor([0, 1, 0]), "time": torch.tensor([0.5, 0.2, 0.0])})
    assert obs.sizes() == env.observation_sizes == {"proprioception": PROPRIO_DIM, "goal": 433, "memory": 3 * PROPRIO_DIM,
                                                    "privileged": 2 * GOAL_FRAME_DIM, "history": 69}
    task, dt = env.task, env.dt
    torch.testing.assert_close(obs["privileged"], tracking_goal(env.readout, task.refs[1:])["goal"])
    steps = (task.offset() / dt).round()
    assert ((steps >= 5) & (steps <= 30)).all()
    torch.testing.assert_close(obs["goal"], keyframe_goal(env.readout, task.keys[0], task.offset()))
    torch.testing.assert_close(task.keys[0].body_pos, library.state(torch.tensor([0, 1, 0]), task.key_time).body_pos)
    # The history: the clip's own frames before the start (the first frame repeated before time 0).
    memory = obs["memory"].reshape(3, 3, PROPRIO_DIM)
    torch.testing.assert_close(memory[2, 0], memory[2, 2])
    assert not torch.equal(memory[0, 0], memory[0, 2])
    torch.testing.assert_close(env.observe(torch.tensor([1]))["goal"], obs["goal"][1:2])
    reached = torch.zeros(3, dtype=torch.bool)
    for _ in range(31):
        before = task.key_time.clone()
        obs, _, _, _, info = env.step(env.readout.hinge_pos.clone())
        hit = info["keyframe_reached"]
        reached |= hit
        assert torch.equal(hit, (before - env.time).abs() < 0.5 * dt)
        assert (info["keyframe_error"][hit] > 0).all() and (info["keyframe_error"][~hit] == 0).all()
        assert (task.offset()[hit] > 0).all()  # drawn again, still ahead
    assert reached.all()
    env.close()
    fixed = make_inbetweening_env(library, EnvConfig(num_envs=1), InbetweeningTaskConfig(keyframe_interval=30))
    fixed.reset(None, {"clip": torch.tensor([0]), "time": torch.tensor([0.0])})
    assert float(fixed.task.offset()) == pytest.approx(1.0)
    fixed.close()
    with pytest.raises(ValueError, match="min_offset"):
        InbetweeningTaskConfig(min_offset=10, max_offset=5)


# -- the stage ---------------------------------------------------------------------------------
TINY = {"env.num_envs": 2, "algorithm.steps_per_env": 4, "algorithm.minibatches": 2, "algorithm.epochs": 1,
        "runner.resume_from": "",  # a fresh start, not the committed resume point
        **{f"model.encoder.{k}": v for k, v in TINY_ENCODER.items()}}


def test_stage_three_in_betweening_trains_with_both_regularisers_freezes_the_decoder_and_resumes(library, tmp_path):
    from training.stages.inbetweening import InbetweeningStage, load_inbetween_config

    skills = export_untrained_tracking(tmp_path / "skills")
    tiny = {**TINY, "skills": str(skills), "runner.out": str(tmp_path / "run")}
    cfg = load_inbetween_config("training/configs/inbetween_cpu.yaml", tiny)
    assert (cfg.algorithm.lr, cfg.algorithm.lambda_mr, cfg.algorithm.lambda_ar) == (2e-5, 1e-3, 5e-3)
    assert (cfg.task.min_offset, cfg.task.max_offset, cfg.task.history_window, cfg.task.history_frames) == (5, 30, 30, 3)
    stage = InbetweeningStage(cfg, library)
    assert {r.name: r.weight for r in stage.distill.regularisers} == {"latent_magnitude": 1e-3, "latent_ar": 5e-3}
    assert "privileged" not in stage.distill.storage.obs
    decoder_before = {k: v.clone() for k, v in stage.policy.decoder.state_dict().items()}
    encoder_before = [p.clone() for p in stage.policy.encoder.encoders.parameters()]
    stats = stage.train(2)
    assert stats["iteration"] == 2 and stats["action_loss"] > 0 and "latent_magnitude" in stats
    assert all(torch.equal(v, decoder_before[k]) for k, v in stage.policy.decoder.state_dict().items())  # frozen
    assert not all(torch.equal(a, b) for a, b in zip(stage.policy.encoder.encoders.parameters(), encoder_before))  # learned
    assert float(stage.policy.encoder.goal_norm.count) == 2 * 2 * 4  # 2 iterations x 4 steps x 2 envs
    again = InbetweeningStage(load_inbetween_config("training/configs/inbetween_cpu.yaml", tiny), library)
    assert again.runner.resume() and again.runner.iteration == 2
    assert all(torch.equal(a, b) for a, b in zip(again.policy.encoder.state_dict().values(), stage.policy.encoder.state_dict().values()))
    other = export_untrained_tracking(tmp_path / "other", seed=1)
    refused = InbetweeningStage(load_inbetween_config(None, {**tiny, "skills": str(other)}), library)
    with pytest.raises(ValueError, match="trained against shared decoder"):
        refused.runner.resume()
    stage.export(tmp_path / "skills")
    manifest = json.loads((tmp_path / "skills" / "inbetweening.json").read_text())
    assert manifest["condition"] == "inbetweening" and manifest["config"]["token_dim"] == 16
    with pytest.raises(ValueError, match="history"):
        InbetweeningStage(load_inbetween_config(None, {**tiny, "task.history_frames": 2}), library)


# -- the executor ------------------------------------------------------------------------------
PROGRAM = """\
name: inbetween
units:
  - name: reach
    skill: inbetweening
    initialization: {spawn: {pose: {clip: still, time: 0.0}}}
    condition:
      keyframes:
        - {clip: still, time: 0.2, offset: 0.2}
        - {clip: still, time: 0.4, offset: 0.3, position: [1.0, 2.0], heading: 1.5}
"""


@pytest.fixture
def inbetween_registered(tmp_path):
    from hetskills_runtime.skills import load_decoder, register, save_module, skills
    from hetskills_runtime.skills.registry import unregister
    from skill_library.inbetweening.skill import InbetweeningSkill

    was = "inbetweening" in skills()
    register(InbetweeningSkill())
    root = export_untrained_tracking(tmp_path / "skills")
    _, decoder_manifest = load_decoder(root)
    config = InbetweeningEncoderConfig(**TINY_ENCODER)
    save_module(root / "inbetweening", InbetweeningEncoder(config),
                {"name": "inbetweening", "kind": "skill", "condition": "inbetweening", "config": config.to_dict(),
                 "decoder_fingerprint": decoder_manifest["fingerprint"]})
    write_standing_library(tmp_path / "lib", ["still"], frames=16)
    yield root
    if not was:
        unregister("inbetweening")


def test_an_inbetweening_unit_resolves_its_keyframes_and_runs_to_the_last_one(inbetween_registered, tmp_path):
    from hetskills_runtime.character import rotations as R
    from hetskills_runtime.program.compile import compile_program
    from hetskills_runtime.program.executor import ProgramExecutor
    from hetskills_runtime.program.loader import load_program
    from hetskills_runtime.skills import UnitContext, get

    (tmp_path / "p.yaml").write_text(PROGRAM)
    plan = compile_program(load_program(tmp_path / "p.yaml"), skills_root=inbetween_registered, library_dir=tmp_path / "lib")
    assert isinstance(plan.encoders["inbetweening"], InbetweeningEncoder)
    executor = ProgramExecutor(plan, episodes=2, end_on_fall=False, max_unit_seconds=2.0)
    outcomes = executor.run()
    assert [o.ended_by for o in outcomes] == ["schedule_complete"] * 2
    assert outcomes[0].seconds == pytest.approx(0.5, abs=0.04)  # the last keyframe, 0.2 + 0.3 s in
    skill, unit = get("inbetweening"), plan.program.units[0]
    state = executor.sim.readout()
    context = UnitContext(state, executor.library, plan.program.scene, False, 0.0, executor.dt, plan.encoders["inbetweening"])
    schedule = skill.begin(unit, context)
    assert schedule.times == pytest.approx([0.2, 0.5])
    # The first keyframe goes with the group: its root at the character's, facing its heading; the second where it says.
    first, second = schedule.keys
    torch.testing.assert_close(first.root_pos[:, :2], state.body_pos[:, 0, :2], atol=1e-5, rtol=0)
    torch.testing.assert_close(R.heading_angle(first.root_rot), R.heading_angle(state.body_rot[:, 0]), atol=1e-5, rtol=0)
    torch.testing.assert_close(second.root_pos[:, :2], torch.tensor([[1.0, 2.0]] * 2), atol=1e-5, rtol=0)
    torch.testing.assert_close(R.heading_angle(second.root_rot), torch.full((2,), 1.5), atol=1e-5, rtol=0)
    inputs = skill.goal(state, schedule, 0.0)
    assert inputs["memory"].shape == (2, 3 * PROPRIO_DIM)
    torch.testing.assert_close(inputs["goal"], keyframe_goal(state, first, torch.full((2,), 0.2)))
    assert not skill.status(state, schedule, executor.dt).schedule_complete.any()
    later = skill.goal(state, schedule, 0.3)  # past the first keyframe: the second, 0.2 s ahead
    torch.testing.assert_close(later["goal"], keyframe_goal(state, second, torch.full((2,), 0.2)))
    status = skill.status(state, schedule, 0.5)
    assert status.schedule_complete.all() and status.lost.all()  # 1 m and more from the second keyframe at its time
    with pytest.raises(ValueError, match="clip files"):
        bad = unit.condition.keyframes[0].model_copy(update={"clip": None, "file": "x.npz"})
        skill.begin(unit.model_copy(update={"condition": unit.condition.model_copy(update={"keyframes": [bad]})}), context)


def test_the_evaluation_scores_the_keyframes_every_30_frames(inbetween_registered, tmp_path):
    from skill_library.inbetweening.eval import evaluate_inbetweening, policy_from_skills

    policy = policy_from_skills(inbetween_registered)
    result = evaluate_inbetweening(policy, MotionLibrary(tmp_path / "lib"), num_envs=2, interval=6)
    [clip] = result.clips
    assert clip.clip_id == "still" and clip.frames == 15 and not clip.faulted
    assert clip.keyframes == 3  # frames 6, 12 and the clip's end (0.5 s)
    assert clip.success == (clip.max_keyframe_error_m <= 0.5) and 0 < clip.keyframe_mm and 0 <= clip.keyframe_pose_mm
    assert set(result.to_dict()) >= {"success_rate", "keyframe_mm", "keyframe_pose_mm", "clips"}
    assert "in-betweening: success" in result.summary()


def test_the_command_line_trains_and_exports_a_checkpoint_the_registry_loads(inbetween_registered, tmp_path, capsys):
    from hetskills_runtime.skills import load_skill
    from training.train_inbetween import main

    sets = [f"{k}={v}" for k, v in {**TINY, "skills": inbetween_registered, "data.library": tmp_path / "lib", "data.teacher_tracked": "",
                                    "runner.out": tmp_path / "run"}.items()]
    code = main(["--config", "training/configs/inbetween_cpu.yaml", *(a for s in sets for a in ("--set", s)), "--iterations", "1",
                 "--export", str(tmp_path / "out")])
    assert code == 0 and "exported inbetweening" in capsys.readouterr().out
    encoder, manifest = load_skill("inbetweening", tmp_path / "out")
    assert isinstance(encoder, InbetweeningEncoder) and manifest["training"]["iterations"] == 1


def test_keyframe_clips_are_loaded_and_checked_like_any_clip_the_program_names(inbetween_registered, tmp_path):
    from hetskills_runtime.program.compile import compile_program, runnable_problems
    from hetskills_runtime.program.executor import ProgramExecutor
    from hetskills_runtime.program.loader import load_program

    write_standing_library(tmp_path / "lib2", ["still", "other"], frames=16)
    text = PROGRAM.replace("initialization: {spawn: {pose: {clip: still, time: 0.0}}}", "initialization: {spawn: {pose: stand}}")
    (tmp_path / "p.yaml").write_text(text.replace("- {clip: still, time: 0.4", "- {clip: other, time: 0.4"))
    plan = compile_program(load_program(tmp_path / "p.yaml"), skills_root=inbetween_registered, library_dir=tmp_path / "lib2")
    assert plan.clip_ids == ["still", "other"]  # no tracking unit and no clip spawn: the keyframes alone name them
    outcomes = ProgramExecutor(plan, episodes=1, end_on_fall=False, max_unit_seconds=2.0).run()
    assert [o.ended_by for o in outcomes] == ["schedule_complete"]
    (tmp_path / "q.yaml").write_text(text.replace("- {clip: still, time: 0.4", "- {clip: stil, time: 0.4"))
    problems, _ = runnable_problems(load_program(tmp_path / "q.yaml"), skills_root=inbetween_registered, library_dir=tmp_path / "lib2")
    assert problems == [f"{tmp_path / 'q.yaml'}:9:18 units[0].condition.keyframes[1].clip: 'stil' is not a clip of the library "
                        f"{tmp_path / 'lib2'} (similar ids: still)"]
