"""Stage 3's VR tracking skill: the sparse goal, the encoder, the task, the Distill stage on tiny
networks, and a ``vr_tracking`` unit through the compiler and the executor."""

from types import SimpleNamespace

import numpy as np
import pytest
import torch
from program_fixtures import export_untrained_tracking, write_standing_library

from hetskills_runtime.character import rotations as R
from hetskills_runtime.character.skeleton import NUM_DOFS, body_index
from hetskills_runtime.env.batched import EnvConfig
from hetskills_runtime.motion.clip import MotionClip
from hetskills_runtime.motion.library import MotionLibrary
from hetskills_runtime.sim.model import SimModel
from hetskills_runtime.sim.observations import GOAL_FRAME_DIM, PROPRIO_DIM, goal_frame
from skill_library.tracking.goal import tracking_goal
from skill_library.vr_tracking.encoder import VRTrackingEncoder, VRTrackingEncoderConfig
from skill_library.vr_tracking.goal import BLOCKS, SPARSE_GOAL_DIM, TRACKED_BODIES, sparse_goal, tracked_error
from skill_library.vr_tracking.task import VRTrackingTaskConfig, make_vr_env

FPS = 30.0


def random_bodies(n: int, seed: int) -> SimpleNamespace:
    g = torch.Generator().manual_seed(seed)
    rot = torch.randn(n, 24, 4, generator=g)
    return SimpleNamespace(body_pos=torch.randn(n, 24, 3, generator=g), body_rot=rot / rot.norm(dim=-1, keepdim=True),
                           body_vel=torch.randn(n, 24, 3, generator=g), body_angvel=torch.randn(n, 24, 3, generator=g))


def turned(s: SimpleNamespace, yaw: float, shift) -> SimpleNamespace:
    q = R.quat_from_axis_and_angle(torch.tensor([0.0, 0.0, 1.0]), torch.tensor(yaw)).expand(s.body_rot.shape)
    return SimpleNamespace(body_pos=R.quat_rotate(q, s.body_pos) + torch.tensor(shift), body_rot=R.quat_mul(q, s.body_rot),
                           body_vel=R.quat_rotate(q, s.body_vel), body_angvel=R.quat_rotate(q, s.body_angvel))


# -- the sparse goal -----------------------------------------------------------------------------
def test_the_sparse_goal_is_the_tracking_goal_frame_of_the_head_and_hands():
    state, ref = random_bodies(5, 0), random_bodies(5, 1)
    goal = sparse_goal(state, ref)
    assert goal.shape == (5, SPARSE_GOAL_DIM) == (5, 72)
    full = goal_frame(state.body_pos, state.body_rot, state.body_vel, state.body_angvel,
                      ref.body_pos, ref.body_rot, ref.body_vel, ref.body_angvel)
    tracked = [body_index(b) for b in TRACKED_BODIES]
    expected, offset = [], 0
    for _, width in BLOCKS:  # each block: 24 bodies x width in the full frame, 3 x width here
        block = full[:, offset : offset + 24 * width].reshape(5, 24, width)
        expected.append(block[:, tracked].reshape(5, -1))
        offset += 24 * width
    assert offset == GOAL_FRAME_DIM
    torch.testing.assert_close(goal, torch.cat(expected, -1))


def test_the_sparse_goal_ignores_a_shared_turn_and_move_and_every_untracked_body():
    state, ref = random_bodies(4, 2), random_bodies(4, 3)
    goal = sparse_goal(state, ref)
    torch.testing.assert_close(sparse_goal(turned(state, 0.9, [1.5, -2.0, 0.0]), turned(ref, 0.9, [1.5, -2.0, 0.0])), goal,
                               atol=1e-5, rtol=1e-5)
    moved = random_bodies(4, 3)
    for name in ("L_Ankle", "R_Toe", "Pelvis", "Spine"):  # a foot, the reference's root, the torso
        i = body_index(name)
        moved.body_pos[:, i] += 1.0
        moved.body_rot[:, i] = torch.tensor([0.0, 1.0, 0.0, 0.0])
        moved.body_vel[:, i] -= 2.0
    assert torch.equal(sparse_goal(state, moved), goal)
    moved.body_pos[:, body_index("L_Hand"), 0] += 0.1
    changed = sparse_goal(state, moved) != goal
    assert changed.any() and not changed[:, 18:].any()  # only the positions of the one hand (blocks 0 and 1)
    assert tracked_error(ref.body_pos, moved.body_pos).allclose(torch.full((4,), 0.1 / 3))


# -- the encoder -------------------------------------------------------------------------------
def test_the_encoder_is_the_papers_four_layer_mlp_split_into_the_parts_latents():
    enc = VRTrackingEncoder()
    linears = [m for m in enc.prior if isinstance(m, torch.nn.Linear)]
    assert [(m.in_features, m.out_features) for m in linears] == [(430, 1024), (1024, 1024), (1024, 1024), (1024, 128)]
    assert sum(p.numel() for p in enc.parameters()) == 2_671_744
    assert enc.observation_sizes() == {"proprioception": PROPRIO_DIM, "goal": 72, "history": NUM_DOFS}
    obs = {"proprioception": torch.randn(3, PROPRIO_DIM), "goal": torch.randn(3, 72), "history": torch.randn(3, NUM_DOFS)}
    z = enc(obs)
    assert list(z) == ["arm", "body"] and all(v.shape == (3, 64) for v in z.values())
    flat = enc.prior(enc.input_norm(enc.inputs(obs)))
    assert torch.equal(torch.cat([z["arm"], z["body"]], -1), flat)
    enc.update_normalizers(obs)
    assert float(enc.input_norm.count) == 3
    with pytest.raises(KeyError, match="goal"):
        enc({k: v for k, v in obs.items() if k != "goal"})
    with pytest.raises(ValueError, match="size 71"):
        enc({**obs, "goal": obs["goal"][:, :71]})
    assert VRTrackingEncoderConfig(hidden=[16]).to_dict() == {"num_parts": 2, "latent_dim": 64, "hidden": [16]}


# -- the task ----------------------------------------------------------------------------------
def walking_clip(name: str, seconds: float, speed: float, heading: float) -> MotionClip:
    """The rest pose gliding at ``speed`` m/s along ``heading`` (rad), facing it, arms swinging a little."""
    n = int(round(seconds * FPS)) + 1
    t = np.arange(n) / FPS
    rot = np.zeros((n, 24, 4), np.float32)
    rot[..., 0] = 1
    rot[:, 0] = [np.cos(heading / 2), 0.0, 0.0, np.sin(heading / 2)]
    swing = 0.3 * np.sin(2 * np.pi * t)
    rot[:, body_index("L_Shoulder")] = np.stack([np.cos(swing / 2), np.sin(swing / 2), 0 * t, 0 * t], -1)
    root = np.zeros((n, 3), np.float32)
    root[:, 2] = SimModel().standing_height
    root[:, 0], root[:, 1] = speed * t * np.cos(heading), speed * t * np.sin(heading)
    return MotionClip(FPS, root, rot, name)


@pytest.fixture(scope="module")
def library():
    return MotionLibrary.from_clips([walking_clip("ahead", 2.0, 1.0, 0.0), walking_clip("left", 1.5, 0.5, 1.2)])


def test_the_task_gives_the_student_the_head_and_hands_and_the_teacher_the_tracker_goal(library):
    env = make_vr_env(library, EnvConfig(num_envs=3))
    obs = env.reset(None, {"clip": torch.tensor([0, 1, 0]), "time": torch.tensor([0.5, 0.2, 0.0])})
    assert obs.sizes() == {"proprioception": PROPRIO_DIM, "goal": 72, "privileged": 2 * GOAL_FRAME_DIM, "history": 69}
    assert obs.sizes() == env.observation_sizes
    refs = env.task.refs
    teacher = tracking_goal(env.readout, refs[1:])
    torch.testing.assert_close(obs["goal"], sparse_goal(env.readout, refs[1]))
    torch.testing.assert_close(obs["privileged"], teacher["goal"])
    torch.testing.assert_close(obs["proprioception"], teacher["proprioception"])
    some = env.observe(torch.tensor([2]))
    torch.testing.assert_close(some["goal"], obs["goal"][2:])
    obs, reward, terminated, truncated, info = env.step(env.readout.hinge_pos.clone())
    assert info["tracked_error"].shape == (3,) and (info["tracked_error"] < 0.2).all() and set(info["reward_terms"])
    torch.testing.assert_close(info["tracked_error"], tracked_error(env.readout.body_pos, env.task.refs[0].body_pos))
    assert VRTrackingTaskConfig().rsi_probability == 0.8
    env.close()


# -- the stage ---------------------------------------------------------------------------------
TINY = {"env.num_envs": 2, "algorithm.steps_per_env": 4, "algorithm.minibatches": 2, "algorithm.epochs": 1,
        "model.encoder.hidden": [16]}


def test_stage_three_trains_without_l_ar_resumes_and_refuses_another_decoder(library, tmp_path):
    from training.stages.vr_tracking import VRTrackingStage, load_vr_config

    skills = export_untrained_tracking(tmp_path / "skills")
    tiny = {**TINY, "skills": str(skills), "runner.out": str(tmp_path / "run")}
    cfg = load_vr_config("training/configs/vr_cpu.yaml", tiny)
    assert (cfg.algorithm.lr, cfg.algorithm.lambda_mr, cfg.algorithm.lambda_ar) == (2e-5, 1e-3, 0.0)
    stage = VRTrackingStage(cfg, library)
    assert {r.name: r.weight for r in stage.distill.regularisers} == {"latent_magnitude": 1e-3, "latent_ar": 0.0}
    assert "privileged" not in stage.distill.storage.obs
    decoder_before = {k: v.clone() for k, v in stage.policy.decoder.state_dict().items()}
    encoder_before = [p.clone() for p in stage.policy.encoder.prior.parameters()]
    stats = stage.train(2)
    assert stats["iteration"] == 2 and stats["action_loss"] > 0 and "latent_magnitude" in stats
    assert all(torch.equal(v, decoder_before[k]) for k, v in stage.policy.decoder.state_dict().items())  # frozen
    assert not all(torch.equal(a, b) for a, b in zip(stage.policy.encoder.prior.parameters(), encoder_before))  # learned
    assert float(stage.policy.encoder.input_norm.count) == 2 * 2 * 4  # 2 iterations x 4 steps x 2 envs
    again = VRTrackingStage(load_vr_config("training/configs/vr_cpu.yaml", tiny), library)
    assert again.runner.resume() and again.runner.iteration == 2
    assert all(torch.equal(a, b) for a, b in zip(again.policy.encoder.state_dict().values(), stage.policy.encoder.state_dict().values()))
    other = export_untrained_tracking(tmp_path / "other", seed=1)
    refused = VRTrackingStage(load_vr_config(None, {**tiny, "skills": str(other)}), library)
    with pytest.raises(ValueError, match="trained against shared decoder"):
        refused.runner.resume()
    stage.export(tmp_path / "skills")
    import json

    manifest = json.loads((tmp_path / "skills" / "vr_tracking.json").read_text())
    assert manifest["condition"] == "vr_tracking" and manifest["config"]["hidden"] == [16]
    with pytest.raises(ValueError, match="future_frames"):
        VRTrackingStage(load_vr_config(None, {**tiny, "task.future_frames": 1}), library)


# -- the executor ------------------------------------------------------------------------------
PROGRAM = """\
name: vr
units:
  - name: follow
    skill: vr_tracking
    initialization: {spawn: {pose: {clip: still, time: 0.0}}}
    condition: {clip: still, start: 0.1}
"""


@pytest.fixture
def vr_registered(tmp_path):
    from hetskills_runtime.skills import load_decoder, register, save_module, skills
    from hetskills_runtime.skills.registry import unregister
    from skill_library.vr_tracking.skill import VRTrackingSkill

    was = "vr_tracking" in skills()
    register(VRTrackingSkill())
    root = export_untrained_tracking(tmp_path / "skills")
    _, decoder_manifest = load_decoder(root)
    config = VRTrackingEncoderConfig(hidden=[16])
    save_module(root / "vr_tracking", VRTrackingEncoder(config),
                {"name": "vr_tracking", "kind": "skill", "condition": "vr_tracking", "config": config.to_dict(),
                 "decoder_fingerprint": decoder_manifest["fingerprint"]})
    write_standing_library(tmp_path / "lib", ["still"], frames=16)
    yield root
    if not was:
        unregister("vr_tracking")


def test_a_vr_tracking_unit_compiles_and_runs_to_its_clips_end(vr_registered, tmp_path):
    from hetskills_runtime.program.compile import compile_program
    from hetskills_runtime.program.executor import ProgramExecutor
    from hetskills_runtime.program.loader import load_program
    from hetskills_runtime.skills import UnitContext, get
    from skill_library.vr_tracking.encoder import VRTrackingEncoder as Encoder

    (tmp_path / "p.yaml").write_text(PROGRAM)
    plan = compile_program(load_program(tmp_path / "p.yaml"), skills_root=vr_registered, library_dir=tmp_path / "lib")
    assert isinstance(plan.encoders["vr_tracking"], Encoder)
    executor = ProgramExecutor(plan, episodes=2, end_on_fall=False, max_unit_seconds=2.0)
    outcomes = executor.run()
    assert [(o.ended_by, o.success) for o in outcomes] == [("schedule_complete", True)] * 2
    assert outcomes[0].seconds == pytest.approx(0.4, abs=0.04)  # a 0.5 s clip from 0.1 s
    # The goal is the schedule's next frame of the head and hands; a file source is refused.
    skill, unit = get("vr_tracking"), plan.program.units[0]
    state = executor.sim.readout()
    context = UnitContext(state, executor.library, plan.program.scene, False, 0.0, executor.dt, plan.encoders["vr_tracking"])
    schedule = skill.begin(unit, context)
    assert schedule.future_frames == 1 and schedule.transition is None
    inputs = skill.goal(state, schedule, 0.0)
    torch.testing.assert_close(inputs["goal"], sparse_goal(state, schedule.reference(0.0, 1)))
    assert inputs["proprioception"].shape == (2, PROPRIO_DIM)
    status = skill.status(state, schedule, executor.dt)
    assert not status.lost.any() and "Head" in status.lost_reason
    # Lost counts the tracked points alone: the feet 1 m off are the skill's own business, the hands are not.
    for bodies, lost in ((("L_Ankle", "R_Ankle", "L_Toe", "R_Toe"), False), (("Head", "L_Hand", "R_Hand"), True)):
        off = SimpleNamespace(**{k: getattr(state, k).clone() for k in ("body_pos", "body_rot", "body_vel", "body_angvel")})
        off.body_pos[:, [body_index(b) for b in bodies], 0] += 1.0
        assert skill.status(off, schedule, executor.dt).lost.tolist() == [lost] * 2
    with pytest.raises(ValueError, match=r"x.npz: no such file \(a .npz head/hands file was expected\)"):
        skill.begin(unit.model_copy(update={"condition": unit.condition.model_copy(update={"clip": None, "file": "x.npz"})}), context)


def test_the_evaluation_scores_the_tracked_points_and_the_full_body(vr_registered, tmp_path):
    from skill_library.vr_tracking.eval import evaluate_vr, policy_from_skills

    policy = policy_from_skills(vr_registered)
    result = evaluate_vr(policy, MotionLibrary(tmp_path / "lib"), num_envs=4)
    [clip] = result.clips
    assert clip.clip_id == "still" and clip.frames == 15 and not clip.faulted  # ceil(0.5 s / (1/30 s))
    assert clip.success == (clip.max_tracked_error_m <= 0.5) and 0 < clip.tracked_mm and 0 < clip.mpjpe_mm
    assert result.success_rate == float(clip.success) and result.mpjpe_mm == pytest.approx(clip.mpjpe_mm)
    assert set(result.to_dict()) >= {"success_rate", "body_success_rate", "tracked_mm", "mpjpe_mm", "clips"}
    assert "VR tracking: success" in result.summary()


def test_the_command_line_trains_and_exports_a_checkpoint_the_registry_loads(vr_registered, tmp_path, capsys):
    from hetskills_runtime.skills import load_skill
    from training.train_vr import main

    sets = [f"{k}={v}" for k, v in {**TINY, "skills": vr_registered, "data.library": tmp_path / "lib", "data.teacher_tracked": "", "runner.resume_from": "",
                                    "runner.out": tmp_path / "run"}.items()]
    code = main(["--config", "training/configs/vr_cpu.yaml", *(a for s in sets for a in ("--set", s)), "--iterations", "1",
                 "--export", str(tmp_path / "out")])
    assert code == 0 and "exported vr_tracking" in capsys.readouterr().out
    encoder, manifest = load_skill("vr_tracking", tmp_path / "out")
    assert isinstance(encoder, VRTrackingEncoder) and manifest["training"]["iterations"] == 1
    assert manifest["data"]["clips"] == 1
