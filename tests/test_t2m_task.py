"""The text-to-motion training task (Motion Intuition Distillation starts) and stage 2 on tiny networks."""

import hashlib

import numpy as np
import pytest
import torch
from program_fixtures import export_untrained_tracking

from hetskills_runtime.character import rotations as R
from hetskills_runtime.env.batched import BatchedEnv, EnvConfig
from hetskills_runtime.motion.clip import MotionClip
from hetskills_runtime.motion.library import MotionLibrary
from hetskills_runtime.sim.model import SimModel
from hetskills_runtime.sim.observations import GOAL_FRAME_DIM, PROPRIO_DIM, proprioception
from skill_library.text_to_motion.task import CaptionEmbeddings, TextToMotionTask, TextToMotionTaskConfig

FPS = 30.0


def walking_clip(name: str, seconds: float, speed: float, heading: float) -> MotionClip:
    """The rest pose gliding at ``speed`` m/s along ``heading`` (rad), facing it."""
    n = int(round(seconds * FPS)) + 1
    t = np.arange(n) / FPS
    q = np.array([np.cos(heading / 2), 0.0, 0.0, np.sin(heading / 2)], np.float32)
    rot = np.zeros((n, 24, 4), np.float32)
    rot[..., 0] = 1
    rot[:, 0] = q
    root = np.zeros((n, 3), np.float32)
    root[:, 2] = SimModel().standing_height
    root[:, 0], root[:, 1] = speed * t * np.cos(heading), speed * t * np.sin(heading) + 1.0
    return MotionClip(FPS, root, rot, name)


def fake_encode(sentences):
    """Unit vectors from the sentences' hashes: no text model needed."""
    seeds = [int(hashlib.sha1(s.encode()).hexdigest()[:8], 16) for s in sentences]
    v = torch.stack([torch.randn(384, generator=torch.Generator().manual_seed(s)) for s in seeds])
    return v / v.norm(dim=-1, keepdim=True)


@pytest.fixture(scope="module")
def library():
    lib = MotionLibrary.from_clips([walking_clip("ahead", 3.0, 1.0, 0.0), walking_clip("left", 2.5, 0.5, 1.2)])
    lib.entries[0].captions = ["a person walks forward", "someone walks ahead"]
    lib.entries[1].captions = ["a person walks to the left"]
    return lib


def make_env(library, n=3, **task):
    captions = CaptionEmbeddings.of([e.captions for e in library.entries], fake_encode)
    return BatchedEnv(TextToMotionTask(library, captions, TextToMotionTaskConfig(**task)), EnvConfig(num_envs=n))


def test_caption_embeddings_group_by_clip_and_refuse_a_clip_without_one(library):
    emb = CaptionEmbeddings.of([e.captions for e in library.entries], fake_encode)
    assert emb.first.tolist() == [0, 2] and emb.count.tolist() == [2, 1]
    drawn = emb.sample(torch.tensor([1, 1, 0]), torch.Generator().manual_seed(0))
    assert torch.equal(drawn[0], fake_encode(["a person walks to the left"])[0])
    with pytest.raises(ValueError, match="no caption"):
        CaptionEmbeddings.of([["x"], []], fake_encode)


def test_observation_groups_keep_the_reference_from_the_student(library):
    env = make_env(library)
    obs = env.reset(None, {"clip": torch.tensor([0, 1, 0]), "mode": "rsi", "time": torch.tensor([1.0, 0.5, 0.0])})
    assert obs.sizes() == {"proprioception": PROPRIO_DIM, "goal": 768, "history": 69, "memory": 6 * PROPRIO_DIM,
                           "privileged": 2 * GOAL_FRAME_DIM} == env.observation_sizes
    # RSI: the character starts on the reference at the drawn time, and remembers the clip's own past.
    assert (env.readout.body_pos[:, 0, :2] - env.task.refs[0].body_pos[:, 0, :2]).abs().max() < 1e-4
    past = library.state([0], [1.0 - 10 / FPS])  # the newest history frame: 10 steps back
    newest = proprioception(past.body_pos, past.body_rot, past.body_vel, past.body_angvel)[0]
    torch.testing.assert_close(obs["memory"][0, -PROPRIO_DIM:], newest)
    # Clip 0 at t = 0 has no past: its first frame repeated. Both clips get their own caption.
    assert torch.equal(obs["memory"][2, :PROPRIO_DIM], obs["memory"][2, -PROPRIO_DIM:])
    assert not torch.equal(obs["goal"][0], obs["goal"][1]) and torch.equal(obs["goal"][0, :384], obs["goal"][0, 384:])
    env.close()


def test_rmi_starts_at_another_clips_end_with_the_target_turned_and_moved_to_it(library):
    env = make_env(library, n=200)
    env.reset()
    modes = env.episode["mode"]
    share = [(modes == k).float().mean().item() for k in range(3)]
    assert share[2] == pytest.approx(0.2, abs=0.08) and share[1] == pytest.approx(0.7, abs=0.08)  # RMI 0.2, RSI 0.7
    rmi = (modes == 2).nonzero().flatten()
    start = env.readout.body_rot[rmi, 0], env.readout.body_pos[rmi, 0]
    ref = env.task.refs[0]  # the target at the episode's start time (t = 0 for RMI), aligned
    assert (env.time[rmi] == 0).all()
    torch.testing.assert_close(R.heading_angle(ref.root_rot[rmi]), R.heading_angle(start[0]), atol=1e-4, rtol=0)
    torch.testing.assert_close(ref.root_pos[rmi, :2], start[1][:, :2], atol=1e-3, rtol=0)
    env.close()


def test_a_neutral_start_stands_at_the_origin_and_the_clip_comes_to_it(library):
    env = make_env(library, n=2)
    env.reset(None, {"clip": torch.tensor([0, 1]), "mode": "neutral"})
    assert env.readout.body_pos[:, 0, :2].abs().max() < 1e-3
    ref = env.task.refs[0]
    assert ref.root_pos[:, :2].abs().max() < 1e-3  # clip "left" starts at (0, 1) facing 1.2 rad: moved and turned
    torch.testing.assert_close(R.heading_angle(ref.root_rot), torch.zeros(2), atol=1e-4, rtol=0)
    env.close()


def test_training_draws_neutral_starts_at_their_share_and_refuses_shares_over_one(library):
    env = make_env(library, n=400, rsi_probability=0.5, rmi_probability=0.2, neutral_probability=0.2)
    env.reset()
    modes = env.episode["mode"]
    share = [(modes == k).float().mean().item() for k in range(4)]
    assert share[3] == pytest.approx(0.2, abs=0.06) and share[0] == pytest.approx(0.1, abs=0.05)
    neutral = (modes == 3).nonzero().flatten()
    assert (env.time[neutral] == 0).all()  # the target clip from its first frame, brought to the standing character
    torch.testing.assert_close(env.task.refs[0].root_pos[neutral, :2], env.readout.body_pos[neutral, 0, :2], atol=1e-3, rtol=0)
    env.close()
    with pytest.raises(ValueError, match="add up to at most 1"):
        TextToMotionTaskConfig(rsi_probability=0.7, rmi_probability=0.2, neutral_probability=0.2)
    with pytest.raises(ValueError, match="task.neutral_probability"):
        TextToMotionTaskConfig(neutral_probability=-0.1)


def test_a_neutral_start_is_not_ended_by_the_distance_check_within_its_grace(library):
    """A real clip's lowered arms are 0.6-0.8 m from the rest pose's; this test's reference holds the rest pose,
    so a check of 0 m (every step fails it) stands in: without the grace the episode ends at its first step."""
    for grace, ended_at_once in ((0.0, True), (0.5, False)):
        env = make_env(library, n=2, termination_distance=0.0, neutral_grace_seconds=grace)
        env.reset(None, {"clip": torch.tensor([0, 1]), "mode": "neutral"})
        _, _, terminated, _, _ = env.step(torch.zeros(2, 69))
        assert bool(terminated.all()) is ended_at_once
        if not ended_at_once:  # after the grace the check applies again
            for _ in range(int(0.5 / env.dt)):
                _, _, terminated, _, _ = env.step(torch.zeros(2, 69))
            assert terminated.all()
        env.close()


def test_reanchoring_moves_the_rest_of_a_clip_to_a_character_that_fell_behind_instead_of_ending_the_episode(library):
    """Clip "ahead" glides away at 1 m/s in the rest pose; the character stands in the rest pose where it started, so
    its pelvis falls behind the reference by 1 m/s. Without re-anchoring, the 0.3 m check ends the episode within half
    a second; with it (0.15 m), the clip is re-aligned to the character whenever the gap reaches 0.15 m and the episode
    runs on."""
    steps = int(0.6 / (1 / 30))
    for reanchor, ends in ((0.0, True), (0.15, False)):
        env = make_env(library, n=2, termination_distance=0.3, neutral_grace_seconds=0.0, reanchor_distance=reanchor)
        env.reset(None, {"clip": torch.tensor([0, 0]), "mode": "neutral"})
        ended, moved = False, 0
        for _ in range(steps):
            _, _, terminated, _, _ = env.step(torch.zeros(2, 69))
            ended |= bool(terminated.any())
            moved += env.task.reanchored
            if env.task.reanchored:  # the reference's pelvis now at the character's, facing its way
                ref, body = env.task.refs[0], env.readout.body_pos[:, 0]
                torch.testing.assert_close(ref.root_pos[:, :2], body[:, :2], atol=1e-3, rtol=0)
                torch.testing.assert_close(R.heading_angle(ref.root_rot), R.heading_angle(env.readout.body_rot[:, 0]), atol=1e-3, rtol=0)
        assert ended is ends and (moved > 0) is (reanchor > 0)
        env.close()


def test_stage_two_trains_resumes_and_refuses_another_decoder(library, tmp_path):
    from training.stages.text_to_motion import TextToMotionStage, load_t2m_config

    skills = export_untrained_tracking(tmp_path / "skills")
    tiny = {"skills": str(skills), "env.num_envs": 2, "algorithm.steps_per_env": 4, "algorithm.minibatches": 2, "algorithm.epochs": 1,
            "model.encoder.token_dim": 16, "model.encoder.heads": 2, "model.encoder.feedforward": 16, "model.encoder.layers": 1,
            "runner.out": str(tmp_path / "run")}
    stage = TextToMotionStage(load_t2m_config(None, tiny), library, encode=fake_encode)
    decoder_before = {k: v.clone() for k, v in stage.policy.decoder.state_dict().items()}
    stats = stage.train(2)
    assert stats["iteration"] == 2 and stats["action_loss"] > 0 and "latent_ar" in stats
    assert all(torch.equal(v, decoder_before[k]) for k, v in stage.policy.decoder.state_dict().items())  # frozen
    again = TextToMotionStage(load_t2m_config(None, tiny), library, encode=fake_encode)
    assert again.runner.resume() and again.runner.iteration == 2
    assert all(torch.equal(a, b) for a, b in zip(again.policy.encoder.state_dict().values(), stage.policy.encoder.state_dict().values()))
    other = export_untrained_tracking(tmp_path / "other", seed=1)
    refused = TextToMotionStage(load_t2m_config(None, {**tiny, "skills": str(other)}), library, encode=fake_encode)
    with pytest.raises(ValueError, match="trained against shared decoder"):
        refused.runner.resume()


def test_a_text_to_motion_unit_runs_in_the_executor_with_its_prompts(tmp_path):
    """The real frozen text encoder embeds the unit's arm and body prompts; the executor's one loop runs it."""
    from hetskills_runtime.program.compile import compile_program
    from hetskills_runtime.program.executor import ProgramExecutor
    from hetskills_runtime.program.loader import load_program
    from hetskills_runtime.skills import UnitContext, get, load_decoder, save_module
    from skill_library.text_to_motion.encoder import TextToMotionEncoder, TextToMotionEncoderConfig
    from skill_library.text_to_motion.skill import text_encoder

    skills = export_untrained_tracking(tmp_path / "skills")
    _, decoder_manifest = load_decoder(skills)
    config = TextToMotionEncoderConfig(token_dim=16, heads=2, feedforward=16, layers=1)
    save_module(skills / "text_to_motion", TextToMotionEncoder(config),
                {"name": "text_to_motion", "kind": "skill", "condition": "text_to_motion", "config": config.to_dict(),
                 "decoder_fingerprint": decoder_manifest["fingerprint"]})
    (tmp_path / "p.yaml").write_text(
        "name: wave\nunits:\n  - skill: text_to_motion\n"
        "    condition: {arm_prompt: a person waves both hands, body_prompt: a person stands still}\n"
        "    terminate: {kind: duration, seconds: 0.1}\n")
    plan = compile_program(load_program(tmp_path / "p.yaml"), skills_root=skills)
    executor = ProgramExecutor(plan, episodes=2, end_on_fall=False)
    state = executor.sim.readout()
    unit = plan.program.units[0]
    condition = get("text_to_motion").begin(unit, UnitContext(state, None, plan.program.scene, False, 0.0, executor.dt,
                                                              plan.encoders["text_to_motion"]))
    arm, body = text_encoder().encode(["a person waves both hands", "a person stands still"])
    torch.testing.assert_close(condition.text[1], torch.cat([arm, body]))
    outcomes = executor.run()
    assert [(o.ended_by, o.success) for o in outcomes] == [("duration", True)] * 2


def test_the_residual_ablation_lets_the_student_see_the_reference_future(library, tmp_path):
    from training.stages.text_to_motion import TextToMotionStage, load_t2m_config

    skills = export_untrained_tracking(tmp_path / "skills")
    tiny = {"skills": str(skills), "env.num_envs": 2, "algorithm.steps_per_env": 2, "algorithm.minibatches": 1, "algorithm.epochs": 1,
            "model.encoder.token_dim": 16, "model.encoder.heads": 2, "model.encoder.feedforward": 16, "model.encoder.layers": 1,
            "model.encoder.residual_future": True, "runner.out": str(tmp_path / "run")}
    stage = TextToMotionStage(load_t2m_config(None, tiny), library, encode=fake_encode)
    stage.train(1)
    assert "privileged" in stage.distill.storage.obs  # stored for the student, which reads it
    obs = stage.env.observe()
    z = stage.policy.encoder(obs)
    moved = {**obs, "privileged": obs["privileged"] + 1.0}
    assert not torch.equal(stage.policy.encoder(moved)["arm"], z["arm"])

