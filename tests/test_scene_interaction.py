"""Stage 3's human-scene interaction skill: the task (keyframes on furniture clips, the tracking reward without
rh / contact), the PPO stage on tiny networks over the frozen decoder, a ``scene_interaction`` unit in the executor,
the evaluation and the command line."""

import json
import math

import numpy as np
import pytest
import torch
from program_fixtures import export_untrained_tracking

from hetskills_runtime.env.batched import EnvConfig
from hetskills_runtime.motion.clip import MotionClip
from hetskills_runtime.motion.library import ClipEntry, Manifest, MotionLibrary
from hetskills_runtime.sim.observations import GOAL_FRAME_DIM, PROPRIO_DIM
from skill_library.inbetweening.encoder import InbetweeningEncoder
from skill_library.inbetweening.goal import keyframe_goal
from skill_library.scene_interaction.encoder import SceneInteractionEncoder, SceneInteractionEncoderConfig
from skill_library.scene_interaction.goal import SCENE_GOAL_DIM, scene_goal, seat_goal
from skill_library.scene_interaction.task import (
    HSI_SCALES, SceneInteractionTask, SceneInteractionTaskConfig, interaction_library, make_scene_interaction_env,
)
from skill_library.tracking.rewards import DEFAULT_SCALES, TERM_NAMES

TINY_ENCODER = {"token_dim": 16, "heads": 2, "feedforward": 16, "layers": 1}
CLIP_CHAIR = {"kind": "chair", "name": "chair", "position": [0.3, 0.0, 0.0], "yaw": 0.0, "seat_height": 0.4}


def sitting_clip(name: str = "sit", frames: int = 31) -> MotionClip:
    """Stands for 10 frames at 0.95 m, then sits (pelvis 0.56 m: 0.16 m above a 0.4 m seat), identity pose."""
    rot = np.zeros((frames, 24, 4), np.float32)
    rot[..., 0] = 1
    pos = np.zeros((frames, 3), np.float32)
    pos[:, 2] = [0.95] * 10 + [0.56] * (frames - 10)
    return MotionClip(30.0, pos, rot, name)


def write_sitting_library(folder, frames: int = 31):
    (folder / "clips").mkdir(parents=True)
    sitting_clip("sitter", frames).save(folder / "clips" / "sitter.npz")
    standing = sitting_clip("stander", frames)
    standing.root_pos[:, 2] = 0.95
    standing.save(folder / "clips" / "stander.npz")
    entries = [ClipEntry(id="sitter", file="clips/sitter.npz", source="t", dataset="samp", duration=(frames - 1) / 30.0,
                         num_frames=frames, fps=30.0, scene=[CLIP_CHAIR]),
               ClipEntry(id="stander", file="clips/stander.npz", source="t", dataset="t", duration=(frames - 1) / 30.0,
                         num_frames=frames, fps=30.0)]
    Manifest(clips=entries).write(folder)
    return folder


@pytest.fixture(scope="module")
def library():
    lib = MotionLibrary.from_clips([sitting_clip("a"), sitting_clip("b")])
    lib.entries[0].scene = [CLIP_CHAIR]
    lib.entries[1].scene = [{**CLIP_CHAIR, "position": [1.0, 2.0, 0.0], "yaw": 0.5}]
    return lib


# -- the task ----------------------------------------------------------------------------------
def test_the_task_keeps_the_tracking_terms_but_rh_and_contact_and_places_the_clip_furniture(library):
    assert HSI_SCALES == {**DEFAULT_SCALES, "rh": 0.0, "contact": 0.0}
    cfg = SceneInteractionTaskConfig()
    assert cfg.reward.scales == HSI_SCALES and (cfg.min_offset, cfg.max_offset, cfg.termination_distance) == (5, 30, 0.5)
    env = make_scene_interaction_env(library, EnvConfig(num_envs=2), SceneInteractionTaskConfig(random_seat_probability=0.0))
    obs = env.reset(None, {"clip": torch.tensor([0, 1]), "time": torch.tensor([0.0, 0.2])})
    assert obs.sizes() == {"proprioception": PROPRIO_DIM, "goal": 439, "memory": 3 * PROPRIO_DIM, "privileged": 2 * GOAL_FRAME_DIM,
                           "history": 69}
    task = env.task
    torch.testing.assert_close(obs["goal"][:, :433], keyframe_goal(env.readout, task.keys[0], task.offset()))
    assert task.furniture.names == ["clip_chair0"]
    k = env.model.mocap_index("clip_chair0")
    m = env.model.mj
    _, _, _, _, info = env.step(env.readout.hinge_pos.clone())
    mocap = env.sim.controls[:, -1, m.nu + 3 * k: m.nu + 3 * k + 3]
    np.testing.assert_allclose(mocap[0], [0.3, 0.0, 0.4 - 0.45], atol=1e-6)
    np.testing.assert_allclose(mocap[1], [1.0, 2.0, 0.4 - 0.45], atol=1e-6)
    step = task.evaluate(env.readout, env.readout.hinge_pos, env.readout.hinge_pos)
    assert set(step.terms) == set(TERM_NAMES)
    assert (step.terms["rh"] == 0).all() and (step.terms["contact"] == 0).all() and (step.terms["gp"] > 0).all()
    torch.testing.assert_close(step.reward, sum(step.terms.values()))
    # Termination as in tracking: any body 0.5 m off its reference.
    assert torch.equal(step.terminated, (env.readout.body_pos - task.refs[0].body_pos).norm(dim=-1).max(-1).values > 0.5)
    assert "keyframe_reached" in info
    env.close()
    bare = MotionLibrary.from_clips([sitting_clip("c")])
    with pytest.raises(ValueError, match="furniture"):
        SceneInteractionTask(bare)


def test_the_library_holds_only_the_clips_with_furniture(tmp_path):
    lib = interaction_library(write_sitting_library(tmp_path / "lib"))
    assert lib.ids == ["sitter"]
    with pytest.raises(ValueError, match="furniture"):
        interaction_library(tmp_path / "lib", split="test")


# -- the stage ---------------------------------------------------------------------------------
TINY = {"env.num_envs": 2, "algorithm.steps_per_env": 4, "algorithm.minibatches": 2, "model.critic_hidden": [16],
        "runner.resume_from": "", "model.init_from": "",  # a fresh start: not the committed resume point, not the shipped skill
        **{f"model.encoder.{k}": v for k, v in TINY_ENCODER.items()}}


def test_the_ppo_stage_trains_only_the_encoder_over_the_frozen_decoder_and_exports(library, tmp_path):
    from training.stages.scene_interaction import SceneInteractionStage, load_hsi_config

    skills = export_untrained_tracking(tmp_path / "skills")
    tiny = {**TINY, "skills": str(skills), "runner.out": str(tmp_path / "run")}
    cfg = load_hsi_config("training/configs/hsi_cpu.yaml", tiny)
    a = cfg.algorithm
    assert (a.epochs, a.policy_lr, a.critic_lr) == (6, 5e-6, 1e-4)
    assert cfg.task.reward.scales["rh"] == 0 and cfg.task.reward.scales["contact"] == 0
    stage = SceneInteractionStage(cfg, library)
    [group] = stage.ppo.policy_opt.param_groups
    assert {id(p) for p in group["params"]} == {id(p) for p in stage.policy.encoder.parameters()}
    assert not any(p.requires_grad for p in stage.policy.decoder.parameters())
    decoder_before = {k: v.clone() for k, v in stage.policy.decoder.state_dict().items()}
    encoder_before = [p.clone() for p in stage.policy.encoder.encoders.parameters()]
    stats = stage.train(2)
    assert stats["iteration"] == 2 and math.isfinite(stats["mean_reward"])
    assert all(torch.equal(v, decoder_before[k]) for k, v in stage.policy.decoder.state_dict().items())  # frozen
    assert not all(torch.equal(a, b) for a, b in zip(stage.policy.encoder.encoders.parameters(), encoder_before))  # learned
    assert float(stage.policy.encoder.goal_norm.count) == 2 * 4 * 2
    again = SceneInteractionStage(load_hsi_config("training/configs/hsi_cpu.yaml", tiny), library)
    assert again.runner.resume() and again.runner.iteration == 2
    stage.export(tmp_path / "skills")
    manifest = json.loads((tmp_path / "skills" / "scene_interaction.json").read_text())
    assert manifest["condition"] == "scene_interaction" and manifest["config"]["token_dim"] == 16


def test_the_stage_can_start_from_a_trained_inbetweening_encoder_that_ignores_the_seat_at_first(library, tmp_path):
    from hetskills_runtime.skills import load_decoder, save_module
    from skill_library.inbetweening.encoder import InbetweeningEncoderConfig
    from training.stages.scene_interaction import SceneInteractionStage, load_hsi_config

    skills = export_untrained_tracking(tmp_path / "skills")
    _, decoder_manifest = load_decoder(skills)
    torch.manual_seed(3)
    source = InbetweeningEncoder(InbetweeningEncoderConfig(**TINY_ENCODER))
    obs = {"proprioception": torch.randn(5, PROPRIO_DIM), "history": torch.randn(5, 69), "goal": torch.randn(5, SCENE_GOAL_DIM),
           "memory": torch.randn(5, 3 * PROPRIO_DIM)}
    source.update_normalizers({**obs, "goal": obs["goal"][:, :433]})  # trained-looking normaliser statistics
    save_module(skills / "inbetweening", source, {"name": "inbetweening", "kind": "skill", "condition": "inbetweening",
                                                  "config": source.config.to_dict(), "decoder_fingerprint": decoder_manifest["fingerprint"]})
    tiny = {**TINY, "skills": str(skills), "runner.out": str(tmp_path / "run"), "model.init_from": str(skills)}
    stage = SceneInteractionStage(load_hsi_config("training/configs/hsi_cpu.yaml", tiny), library)
    encoder = stage.policy.encoder.eval()
    source.eval()
    with torch.no_grad():
        ours, theirs = encoder(obs), source({**obs, "goal": obs["goal"][:, :433]})
    for part in theirs:  # the seat's columns start at zero weight: the in-betweening encoder's output exactly
        torch.testing.assert_close(ours[part], theirs[part])
    assert (encoder.encoders.arm.text_proj.weight[:, 433:] == 0).all()
    with pytest.raises(ValueError, match="model.encoder is"):
        SceneInteractionStage(load_hsi_config("training/configs/hsi_cpu.yaml", {**tiny, "model.encoder.token_dim": 32}), library)


# -- the executor, the evaluation, the command line ----------------------------------------------
PROGRAM = """\
name: sit
scene:
  objects:
    - {kind: chair, name: seat, position: [1.0, 2.0, 0.0], yaw: 0.5, seat_height: 0.45}
units:
  - name: sit_down
    skill: scene_interaction
    initialization: {spawn: {pose: {clip: sitter, time: 0.0}}}
    condition:
      object: seat
      schedule:
        - {pose: turn, duration: 0.2}
        - {pose: sit, duration: 0.3}
        - {pose: {clip: sitter, time: 0.5}, duration: 0.2, offset: [0.1, 0.0, 0.6], heading: 3.14159}
"""


@pytest.fixture
def hsi_registered(tmp_path):
    from hetskills_runtime.skills import load_decoder, register, save_module, skills
    from hetskills_runtime.skills.registry import unregister
    from skill_library.scene_interaction.skill import SceneInteractionSkill

    was = "scene_interaction" in skills()
    register(SceneInteractionSkill())
    root = export_untrained_tracking(tmp_path / "skills")
    _, decoder_manifest = load_decoder(root)
    config = SceneInteractionEncoderConfig(**TINY_ENCODER)
    save_module(root / "scene_interaction", SceneInteractionEncoder(config),
                {"name": "scene_interaction", "kind": "skill", "condition": "scene_interaction", "config": config.to_dict(),
                 "decoder_fingerprint": decoder_manifest["fingerprint"]})
    write_sitting_library(tmp_path / "lib")
    yield root
    if not was:
        unregister("scene_interaction")


def test_a_scene_interaction_unit_sits_on_the_programs_chair_in_the_executor(hsi_registered, tmp_path):
    from hetskills_runtime.character import rotations as R
    from hetskills_runtime.program.compile import compile_program
    from hetskills_runtime.program.executor import ProgramExecutor
    from hetskills_runtime.program.loader import load_program
    from hetskills_runtime.skills import UnitContext, get

    (tmp_path / "p.yaml").write_text(PROGRAM)
    plan = compile_program(load_program(tmp_path / "p.yaml"), skills_root=hsi_registered, library_dir=tmp_path / "lib")
    encoder = plan.encoders["scene_interaction"]
    assert isinstance(encoder, SceneInteractionEncoder) and isinstance(encoder, InbetweeningEncoder)
    executor = ProgramExecutor(plan, episodes=2, end_on_fall=False, max_unit_seconds=2.0)
    outcomes = executor.run()
    assert [o.ended_by for o in outcomes] == ["schedule_complete"] * 2
    assert outcomes[0].seconds == pytest.approx(0.7, abs=0.04)
    # the sit rule's verdict on each episode (an untrained skill in a 0.7 s schedule: not seated for a second)
    assert [set(o.judged) for o in outcomes] == [{"sat", "stood", "seated_s"}] * 2 and outcomes[0].judged["sat"] == 0.0
    skill, unit = get("scene_interaction"), plan.program.units[0]
    state = executor.sim.readout()
    context = UnitContext(state, executor.library, plan.program.scene, False, 0.0, executor.dt, encoder)
    schedule = skill.begin(unit, context)
    assert schedule.times == pytest.approx([0.2, 0.5, 0.7])
    turn, sit, frame = schedule.keys
    # sit: the clip's seated frame (the middle of frames 10..30), its chair (0.3, 0) put on the program's (1, 2), turned 0.5 rad,
    # raised by the seat heights' difference (0.45 - 0.4).
    c, s = math.cos(0.5), math.sin(0.5)
    local = torch.tensor([0.0 - 0.3, 0.0])  # the clip's root relative to its chair
    expect = torch.tensor([1.0 + c * local[0] - s * local[1], 2.0 + s * local[0] + c * local[1], 0.56 + 0.05])
    torch.testing.assert_close(sit.root_pos, expect.expand(2, 3), atol=1e-5, rtol=0)
    torch.testing.assert_close(R.heading_angle(sit.root_rot), torch.full((2,), 0.5), atol=1e-5, rtol=0)
    # stood in front: frame 0 (0.5 s before frame 10), raised by the training task's share there: 10 of the ramp's 15 frames away
    assert float(turn.root_pos[0, 2]) == pytest.approx(0.95 + 0.05 * (1 - 10 / 15), abs=1e-5)
    # A clip frame placed by offset (object frame) and heading (relative to the object's forward).
    torch.testing.assert_close(frame.root_pos, torch.tensor([1.0 + 0.1 * c, 2.0 + 0.1 * s, 0.6]).expand(2, 3), atol=1e-5, rtol=0)
    torch.testing.assert_close(torch.cos(R.heading_angle(frame.root_rot) - (0.5 + 3.14159)), torch.ones(2), atol=1e-5, rtol=0)
    inputs = skill.goal(state, schedule, 0.0)
    torch.testing.assert_close(inputs["goal"][:, :433], keyframe_goal(state, turn, torch.full((2,), 0.2)))
    torch.testing.assert_close(inputs["goal"][:, 433:], seat_goal(state.body_pos[:, 0], state.body_rot[:, 0],
                                                                  torch.tensor([[1.0, 2.0, 0.45, 0.5]] * 2)))
    assert inputs["memory"].shape == (2, 3 * PROPRIO_DIM)


def test_the_evaluation_scores_sitting_and_the_command_line_exports(hsi_registered, tmp_path, capsys):
    from hetskills_runtime.skills import load_skill
    from skill_library.scene_interaction.eval import evaluate_scene_interaction, policy_from_skills
    from training.train_hsi import main

    policy = policy_from_skills(hsi_registered)
    result = evaluate_scene_interaction(policy, MotionLibrary(tmp_path / "lib"), num_envs=2, interval=6)
    [clip] = result.clips  # the standing clip carries no furniture
    assert clip.clip_id == "sitter" and clip.kind == "sit" and clip.interaction_frames == 21 and clip.keyframes >= 4
    assert not clip.success or (not clip.faulted and clip.pelvis_ok >= 0.9)
    assert 0.0 <= clip.pelvis_ok <= 1.0 and clip.keyframe_mm > 0
    assert set(result.to_dict()) >= {"success_rate", "interaction_share", "keyframe_mm", "clips"}
    assert "scene interaction: success" in result.summary()
    sets = [f"{k}={v}" for k, v in {**TINY, "algorithm.epochs": 1, "skills": hsi_registered, "data.library": tmp_path / "lib",
                                    "runner.out": tmp_path / "run"}.items()]
    code = main(["--config", "training/configs/hsi_cpu.yaml", *(a for s in sets for a in ("--set", s)), "--iterations", "1",
                 "--export", str(tmp_path / "out")])
    assert code == 0 and "exported scene_interaction" in capsys.readouterr().out
    encoder, manifest = load_skill("scene_interaction", tmp_path / "out")
    assert isinstance(encoder, SceneInteractionEncoder) and manifest["training"]["iterations"] == 1


def test_named_poses_are_frames_around_the_seated_run_and_surfaces_are_seat_or_top_heights():
    from skill_library.scene_interaction.skill import pose_frame, surface

    clip = sitting_clip("up", frames=60)
    clip.root_pos[40:, 2] = 0.95  # stands up again at frame 40
    lib = MotionLibrary.from_clips([clip])
    lib.entries[0].scene = [CLIP_CHAIR]
    assert [pose_frame(lib, 0, p) for p in ("turn", "sit", "stand")] == [0, 24, 55]  # 0.5 s = 15 frames around frames 10..39
    with pytest.raises(ValueError, match="lying"):
        pose_frame(lib, 0, "lie")
    assert surface(CLIP_CHAIR) == (0.3, 0.0, 0.4, 0.0)
    couch = {"kind": "platform", "name": "couch", "position": [1.0, 0.5, 0.0], "size": [2.0, 0.9, 0.4], "yaw": 1.0}
    assert surface(couch) == pytest.approx((1.0, 0.5, 0.4, 1.0))


def test_a_sit_pose_is_pinned_to_the_back_of_the_seat_so_a_deeper_chair_keeps_the_sitter_off_its_front_edge():
    from types import SimpleNamespace

    from skill_library.scene_interaction.goal import seat_anchor
    from skill_library.scene_interaction.skill import SceneInteractionSkill

    lib = MotionLibrary.from_clips([sitting_clip("a")])
    lib.entries[0].scene = [{**CLIP_CHAIR, "seat_size": [0.65, 0.45]}]  # the clip's chair: 0.65 deep, its centre 0.3 m ahead
    assert seat_anchor(lib.entries[0].scene[0]) == pytest.approx((0.3 - 0.325, 0.0))
    context, sit = SimpleNamespace(library=lib, library_dir=None), SimpleNamespace(pose="sit", offset=None, heading=None)
    pelvis = {}
    for depth in (0.45, 0.65):
        chair = {"kind": "chair", "name": "seat", "position": [2.0, 1.0, 0.0], "yaw": math.pi / 2, "seat_height": 0.4,
                 "seat_size": [depth, 0.45]}
        pelvis[depth] = SceneInteractionSkill()._target(sit, context, chair, 1).root_pos[0]
    # The clip's pelvis (at the origin) sits 0.025 m ahead of its chair's back edge; on a chair facing +y whose back
    # edge is at y = 1 - depth / 2, the pose sits that far ahead of it, whatever the depth.
    for depth, p in pelvis.items():
        assert float(p[0]) == pytest.approx(2.0, abs=1e-5) and float(p[1]) == pytest.approx(1.0 - depth / 2 + 0.025, abs=1e-5)


# -- the seat in the goal, seat heights, the sit evaluation ---------------------------------------
def _turned(yaw: float, shift, pos: torch.Tensor) -> torch.Tensor:
    c, s = math.cos(yaw), math.sin(yaw)
    return torch.stack([c * pos[..., 0] - s * pos[..., 1] + shift[0], s * pos[..., 0] + c * pos[..., 1] + shift[1], pos[..., 2]], -1)


def test_the_seat_goal_is_the_seat_in_the_characters_heading_frame():
    from hetskills_runtime.character import rotations as R
    from skill_library.tracking.goal import yaw_quat

    root, rot = torch.tensor([[0.0, 0.0, 0.9]]), torch.tensor([[1.0, 0.0, 0.0, 0.0]])  # facing +x
    seat = torch.tensor([[1.0, 0.0, 0.45, 0.0]])  # 1 m ahead, facing +x too
    torch.testing.assert_close(seat_goal(root, rot, seat), torch.tensor([[1.0, 0.0, 0.45 - 0.9, 1.0, 0.0, 0.45]]))
    side = seat_goal(root, rot, torch.tensor([[0.0, 2.0, 0.5, math.pi / 2]]))  # 2 m to the left, facing left
    torch.testing.assert_close(side, torch.tensor([[0.0, 2.0, 0.5 - 0.9, 0.0, 1.0, 0.5]]), atol=1e-6, rtol=0)
    # A shared turn and shift of the character and the seat changes nothing.
    gen = torch.Generator().manual_seed(3)
    root = torch.rand(5, 3, generator=gen) + torch.tensor([0.0, 0.0, 0.5])
    rot = R.quat_normalize(torch.randn(5, 4, generator=gen))
    seat = torch.cat([torch.rand(5, 3, generator=gen), torch.randn(5, 1, generator=gen)], -1)
    yaw, shift = 0.7, (2.0, -1.0)
    moved_seat = torch.cat([_turned(yaw, shift, seat[:, :3]), seat[:, 3:] + yaw], -1)
    moved = seat_goal(_turned(yaw, shift, root), R.quat_mul(yaw_quat(torch.full((5,), yaw)), rot), moved_seat)
    torch.testing.assert_close(moved, seat_goal(root, rot, seat), atol=1e-5, rtol=0)
    assert SCENE_GOAL_DIM == 439


def up_library() -> MotionLibrary:
    """A clip that stands (frames 0-9), sits on CLIP_CHAIR (10-39) and stands again (40-59)."""
    clip = sitting_clip("up", frames=60)
    clip.root_pos[40:, 2] = 0.95
    lib = MotionLibrary.from_clips([clip])
    lib.entries[0].scene = [CLIP_CHAIR]
    return lib


def test_a_drawn_seat_height_lifts_the_chair_and_the_seated_reference_only():
    from skill_library.scene_interaction.task import seated_weight

    np.testing.assert_allclose(seated_weight(np.array([0, 0, 0, 1, 1, 0, 0, 0, 0], bool), 2.0), [0, 0, 0.5, 1, 1, 0.5, 0, 0, 0])
    lib = up_library()
    cfg = SceneInteractionTaskConfig()
    assert (cfg.seat_height_range, cfg.random_seat_probability) == ([0.40, 0.55], 0.8)
    env = make_scene_interaction_env(lib, EnvConfig(num_envs=3))
    times = torch.tensor([20.0, 56.0, 20.0], dtype=torch.float64) / 30.0  # seated; 16 frames after the seated run; seated
    env.reset(None, {"clip": torch.zeros(3, dtype=torch.long), "time": times, "seat_height": torch.tensor([0.5, 0.5, float("nan")])})
    task = env.task
    torch.testing.assert_close(task.seat_delta, torch.tensor([0.1, 0.1, 0.0]))
    torch.testing.assert_close(task.seat[:, 2], torch.tensor([0.5, 0.5, 0.4]))
    k = env.model.mocap_index("clip_chair0")
    m = env.model.mj
    np.testing.assert_allclose(env.sim.controls[:, -1, m.nu + 3 * k + 2], [0.4 - 0.45 + 0.1, 0.4 - 0.45 + 0.1, 0.4 - 0.45], atol=1e-6)
    clip = lib.state(torch.zeros(3, dtype=torch.long), times)
    lift = task.refs[0].body_pos - clip.body_pos
    torch.testing.assert_close(lift[0, :, 2], torch.full((24,), 0.1))  # the seated frame: raised with the chair
    torch.testing.assert_close(lift[1:], torch.zeros(2, 24, 3))  # far from the seated run / the clip's own height: unchanged
    torch.testing.assert_close(lift[..., :2], torch.zeros(3, 24, 2))
    assert float(env.readout.body_pos[0, 0, 2]) == pytest.approx(0.56 + 0.1 + 0.01, abs=1e-4)  # the seated start raised too
    w, _ = task.seat_weight(torch.zeros(3, dtype=torch.long), task.key_time)
    key = lib.state(torch.zeros(3, dtype=torch.long), task.key_time)
    torch.testing.assert_close(task.keys[0].body_pos[:, 0, 2] - key.body_pos[:, 0, 2], task.seat_delta * w)
    # The ramp: 0.5 s = 15 frames after the last seated frame (39), half way at frame 46.5.
    w, rate = task.seat_weight(torch.zeros(2, dtype=torch.long), torch.tensor([46.5, 60.0], dtype=torch.float64) / 30)
    torch.testing.assert_close(w, torch.tensor([0.5, 0.0]))
    torch.testing.assert_close(rate, torch.tensor([-2.0, 0.0]))
    env.close()


def test_stand_up_starts_begin_seated_shortly_before_the_clip_stands():
    from skill_library.scene_interaction.task import stand_up_frames

    assert stand_up_frames(np.array([0, 1, 1, 0, 0, 1, 1], bool)) == [3]  # a seated run at the clip's end: no stand-up
    lib = up_library()  # seated frames 10-39: it stands up at frame 40
    cfg = SceneInteractionTaskConfig(stand_up_start_probability=1.0, stand_up_start_seconds=0.5, rsi_probability=0.0)
    env = make_scene_interaction_env(lib, EnvConfig(num_envs=64), cfg)
    env.reset()
    frames = (env.time * 30).round()
    assert bool(((frames >= 25) & (frames <= 40)).all()) and len(frames.unique()) > 5  # within 0.5 s (15 frames) before
    assert SceneInteractionTaskConfig().stand_up_start_probability == 0.0  # off unless asked: RSI as before
    env.close()
    with pytest.raises(ValueError, match="stand_up_start_probability must be in"):
        SceneInteractionTaskConfig(stand_up_start_probability=1.5)


def test_the_skills_goal_in_a_program_equals_the_tasks_for_the_same_chair(library):
    from skill_library.inbetweening.task import _proprio
    from skill_library.scene_interaction.skill import SceneInteractionSkill, SeatSchedule, surface
    from skill_library.text_to_motion.history import StateHistory
    from skill_library.tracking.task import rows

    env = make_scene_interaction_env(library, EnvConfig(num_envs=2), SceneInteractionTaskConfig(random_seat_probability=0.0))
    obs = env.reset(None, {"clip": torch.tensor([0, 1]), "time": torch.tensor([0.0, 0.2])})
    task, one = env.task, torch.tensor([1])
    state = rows(env.readout, one)
    schedule = SeatSchedule([rows(task.keys[0], one)], [float(task.offset()[1])], StateHistory(1, PROPRIO_DIM, 30, 3), _proprio(state),
                            env.dt, seat=torch.tensor([surface(library.entries[1].scene[0])]))
    goal = SceneInteractionSkill().goal(state, schedule, 0.0)["goal"]
    torch.testing.assert_close(goal, obs["goal"][1:])
    torch.testing.assert_close(goal, scene_goal(state, rows(task.keys[0], one), task.offset()[one], task.seat[one]))
    env.close()


def test_the_interaction_share_leaves_out_clips_with_no_interaction_frames():
    from skill_library.evaluation import weighted_mean
    from skill_library.scene_interaction.eval import InteractionClipResult, InteractionEval

    assert weighted_mean([float("nan"), 0.5, 1.0], [0, 2, 2]) == 0.75 and math.isnan(weighted_mean([float("nan")], [0]))
    clips = [InteractionClipResult("stands", 30, "sit", False, 0, float("nan"), 1, 100.0, 50.0),
             InteractionClipResult("sits", 30, "sit", True, 20, 0.9, 1, 100.0, 50.0)]
    assert InteractionEval(clips, 1.0, {}).interaction_share == pytest.approx(0.9)


def test_the_skill_judges_an_attempt_by_the_sit_rule_at_its_rest_point():
    from types import SimpleNamespace

    from hetskills_runtime.skills import get

    skill, dt = get("scene_interaction"), 1 / 30
    unit = SimpleNamespace()
    skill._rest_points[id(unit)] = (torch.tensor([[1.0, 2.0], [1.0, 2.0]]), 0.45)
    body = torch.zeros(90, 2, 24, 3)
    body[:, :, 0, :2] = torch.tensor([1.05, 2.0])  # 5 cm from the rest point
    body[:, :, 0, 2] = 0.6
    body[:20, 0, 0] = body[70:, 0, 0] = torch.tensor([1.5, 2.0, 0.95])  # episode 0: sits frames 20-69 (1.67 s), then stands in front
    body[:, 1, 0, 0] = 1.3  # episode 1: 30 cm off the rest point throughout
    (a, b) = skill.judge(unit, body, dt, torch.tensor([90, 90]))
    assert (a["sat"], a["stood"], b["sat"], b["stood"]) == (1.0, 1.0, 0.0, 0.0) and a["seated_s"] == pytest.approx(50 * dt, abs=1e-3)
    (short,) = skill.judge(unit, body[:, :1], dt, torch.tensor([50]))  # the rows after an episode's end are not its own
    assert (short["sat"], short["stood"]) == (1.0, 0.0)
    skill._rest_points[id(unit)] = None  # a schedule without a sit pose
    assert skill.judge(unit, body, dt, torch.tensor([90, 90])) is None


def test_the_sit_rule_needs_a_second_on_the_seat_then_standing_without_a_fall():
    from skill_library.scene_interaction.eval import sitting_success

    dt, seat = 1 / 30, 0.45

    def trace(*parts):  # (steps, pelvis height, distance to the seat centre)
        z = np.concatenate([[h] * k for k, h, _ in parts])
        d = np.concatenate([[r] * k for k, _, r in parts])
        return d, z

    ok = sitting_success(*trace((30, 0.95, 0.8), (36, 0.55, 0.03), (30, 0.9, 0.2)), seat, dt)
    assert ok == {"success": True, "sat": True, "stood": True, "fell": False, "seated_seconds": pytest.approx(1.2)}
    short = sitting_success(*trace((30, 0.95, 0.8), (24, 0.55, 0.03), (30, 0.9, 0.2)), seat, dt)
    assert not short["success"] and not short["sat"] and short["seated_seconds"] == pytest.approx(0.8)
    fell = sitting_success(*trace((30, 0.95, 0.8), (36, 0.55, 0.03), (10, 0.9, 0.2), (20, 0.15, 0.5)), seat, dt)
    assert fell["sat"] and fell["stood"] and fell["fell"] and not fell["success"]
    beside = sitting_success(*trace((30, 0.95, 0.8), (36, 0.55, 0.15), (30, 0.9, 0.2)), seat, dt)  # 15 cm off the centre
    assert not beside["sat"]
    stayed = sitting_success(*trace((30, 0.95, 0.8), (60, 0.55, 0.03)), seat, dt)
    assert stayed["sat"] and not stayed["stood"] and not stayed["success"]
    faulted = sitting_success(*trace((30, 0.95, 0.8), (36, 0.55, 0.03), (30, 0.9, 0.2)), seat, dt, np.arange(96) == 50)
    assert faulted["fell"] and not faulted["success"]


def test_the_sit_evaluation_runs_random_chairs_with_an_untrained_skill(hsi_registered, tmp_path):
    from skill_library.scene_interaction.eval import SittingEval, evaluate_sitting, policy_from_skills

    policy = policy_from_skills(hsi_registered)
    result = evaluate_sitting(policy, MotionLibrary(tmp_path / "lib"), chairs=3, num_envs=2, seed=1,
                              durations={"turn": 0.2, "sit": 0.3, "stand": 0.2}, hold=0.1)
    assert isinstance(result, SittingEval) and len(result.clips) == 3 and [c.chair for c in result.clips] == [0, 1, 2]
    assert all(0.40 <= c.seat_height <= 0.55 and 0.6 <= c.start_distance <= 1.0 for c in result.clips)
    assert len({c.seat_height for c in result.clips}) == 3
    assert all(0.0 <= getattr(result, name) <= 1.0 for name in ("success_rate", "sat_rate", "stood_rate"))
    assert 0.0 <= result.mean_seated_s <= 0.8 + 1e-6  # at most the whole 0.8 s schedule
    data = result.to_dict()
    assert set(data) >= {"success_rate", "sat_rate", "stood_rate", "mean_seated_s", "height_bins", "clips"}
    assert sum(b["episodes"] for b in data["height_bins"]) == 3 and len(data["height_bins"]) == 3
    assert data["extra"]["schedule"] == [["turn", 0.2], ["sit", 0.3], ["sit", 0.1], ["stand", 0.2]]
    assert "sitting: success" in result.summary()
    json.dumps(data)


def test_eval_hsi_sits_on_random_chairs_by_default_and_replays_clips_with_replay(hsi_registered, tmp_path):
    from typer.testing import CliRunner

    from hetskills_runtime.cli import app

    base = ["eval", "hsi", "--split", "train", "--skills", str(hsi_registered), "--library", str(tmp_path / "lib"), "--num-envs", "2"]
    result = CliRunner().invoke(app, [*base, "--chairs", "2", "--seed", "3", "--json", str(tmp_path / "sit.json")], env={"COLUMNS": "200"})
    assert result.exit_code == 0, result.output
    assert "sitting down on 2 random chairs" in result.output and "sitting: success" in result.output
    rows = json.loads((tmp_path / "sit.json").read_text())
    assert len(rows["clips"]) == 2 and rows["extra"]["seed"] == 3 and rows["extra"]["chairs"] == 2
    replay = CliRunner().invoke(app, [*base, "--replay"], env={"COLUMNS": "200"})
    assert replay.exit_code == 0 and "scene interaction: success" in replay.output, replay.output
    # --record: the sit evaluation is metrics.<split>, the replay metrics.replay_<split>; neither overwrites the other
    for extra in (["--chairs", "2"], ["--replay"]):
        assert CliRunner().invoke(app, [*base, *extra, "--record"], env={"COLUMNS": "200"}).exit_code == 0
    metrics = json.loads((hsi_registered / "scene_interaction.json").read_text())["metrics"]
    assert "sat_rate" in metrics["train"] and "interaction_share" in metrics["replay_train"]


def test_the_dagger_warm_start_learns_from_the_tracker_and_hands_its_encoder_to_ppo(library, tmp_path):
    from hetskills_runtime.skills import load_skill
    from training.stages.scene_interaction import SceneInteractionStage, load_hsi_config
    from training.stages.scene_interaction_distill import SceneInteractionDistillStage, load_hsi_distill_config

    skills = export_untrained_tracking(tmp_path / "skills")
    tiny = {"env.num_envs": 2, "algorithm.steps_per_env": 4, "algorithm.minibatches": 2, "model.encoder": {**TINY_ENCODER},
            "model.init_from": "", "skills": str(skills), "runner.out": str(tmp_path / "distill")}
    stage = SceneInteractionDistillStage(load_hsi_distill_config("training/configs/hsi_distill_cpu.yaml", tiny), library)
    assert not any(p.requires_grad for p in stage.policy.decoder.parameters())
    before = [p.clone() for p in stage.policy.encoder.encoders.parameters()]
    stats = stage.train(2)
    assert stats["iteration"] == 2 and math.isfinite(stats["action_loss"])
    assert not all(torch.equal(a, b) for a, b in zip(stage.policy.encoder.encoders.parameters(), before))
    stage.export(tmp_path / "skills")
    encoder, manifest = load_skill("scene_interaction", tmp_path / "skills")
    assert manifest["training"]["algorithm"] == "dagger"

    ppo_cfg = {**TINY, "model.encoder": {**TINY_ENCODER}, "skills": str(skills), "runner.out": str(tmp_path / "ppo"),
               "runner.resume_from": "", "model.init_from": str(tmp_path / "skills"), "model.init_skill": "scene_interaction"}
    ppo = SceneInteractionStage(load_hsi_config("training/configs/hsi_cpu.yaml", ppo_cfg), library)
    assert all(torch.equal(a, b) for a, b in zip(ppo.policy.encoder.state_dict().values(), encoder.state_dict().values()))
    with pytest.raises(ValueError, match="model.init_skill must be 'inbetweening' or 'scene_interaction', got 'tracking'"):
        load_hsi_config("training/configs/hsi_cpu.yaml", {**ppo_cfg, "model.init_skill": "tracking"})


def test_the_dagger_warm_start_refuses_a_teacher_over_another_decoder(library, tmp_path):
    from training.stages.scene_interaction_distill import SceneInteractionDistillStage, load_hsi_distill_config

    skills = export_untrained_tracking(tmp_path / "skills")
    torch.manual_seed(11)
    other = export_untrained_tracking(tmp_path / "other")
    tiny = {"env.num_envs": 2, "model.encoder": {**TINY_ENCODER}, "model.init_from": "", "skills": str(skills),
            "teacher": str(other), "runner.out": str(tmp_path / "distill")}
    with pytest.raises(ValueError, match="teacher: the tracker of .*other runs another shared decoder"):
        SceneInteractionDistillStage(load_hsi_distill_config("training/configs/hsi_distill_cpu.yaml", tiny), library)
