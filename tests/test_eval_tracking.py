"""Tracking evaluation (training/eval_tracking.py) and its CLI, with a tiny untrained policy."""

import math

import numpy as np
import pytest
import torch
from typer.testing import CliRunner

from hetskills_runtime.cli import app
from hetskills_runtime.decoder import DecoderConfig, SharedDecoder
from hetskills_runtime.motion.clip import MotionClip
from hetskills_runtime.motion.library import MotionLibrary
from hetskills_runtime.sim.model import SimConfig, SimModel
from skill_library.tracking import TrackingEncoder, TrackingEncoderConfig
from skill_library.tracking.eval import ClipResult, TrackingEval, evaluate_tracking, track_clip
from skill_library.tracking.policy import TrackingPolicy

FPS = 30.0


def clip(name: str, seconds: float, speed: float = 0.0) -> MotionClip:
    n = int(round(seconds * FPS)) + 1
    rot = np.zeros((n, 24, 4), np.float32)
    rot[..., 0] = 1
    root = np.zeros((n, 3), np.float32)
    root[:, 2] = SimModel().standing_height
    root[:, 0] = speed * np.arange(n) / FPS
    return MotionClip(FPS, root, rot, name)


@pytest.fixture(scope="module")
def library():
    return MotionLibrary.from_clips([clip("stand", 1.0), clip("move", 1.5, speed=1.5)])


@pytest.fixture(scope="module")
def policy():
    torch.manual_seed(0)
    decoder = SharedDecoder(DecoderConfig(latent_dim=8, state_feature_dim=32, state_hidden=[32], controller_hidden=[32]))
    encoder = TrackingEncoder(TrackingEncoderConfig(latent_dim=8, hidden=[32]))
    return TrackingPolicy(encoder, decoder)


def _frames(seconds: float) -> int:
    return round(seconds / SimConfig().control_dt)


@pytest.mark.parametrize("steps", [1, 2])
def test_every_clip_is_tracked_to_its_end_and_the_moving_one_fails(policy, library, steps):
    result = evaluate_tracking(policy, library, steps=steps, num_envs=2)
    assert result.steps == steps and result.split == "train"
    assert [c.clip_id for c in result.clips] == ["stand", "move"]
    assert [c.frames for c in result.clips] == [_frames(1.0), _frames(1.5)]
    stand, move = result.clips
    # The reference root leaves at 1.5 m/s; the humanoid stays put: the mean body error passes 0.5 m.
    assert not move.success and move.max_error_m > 0.5
    for c in result.clips:
        assert c.success == (c.max_error_m <= 0.5) and c.mpjpe_mm <= 1000 * c.max_error_m + 1e-6
    assert result.success_rate == sum(c.success for c in result.clips) / 2
    total = sum(c.frames for c in result.clips)
    assert math.isclose(result.mpjpe_mm, sum(c.mpjpe_mm * c.frames for c in result.clips) / total, rel_tol=1e-9)
    if stand.success:
        assert math.isclose(result.mpjpe_success_mm, stand.mpjpe_mm, rel_tol=1e-9)
    else:
        assert math.isnan(result.mpjpe_success_mm) and result.to_dict()["mpjpe_success_mm"] is None
    # The reference walks away at 1.5 m/s and the untrained humanoid stays (or falls) where it was.
    assert move.root_drift_mm > 200 > stand.root_drift_mm
    if stand.success:
        assert math.isclose(result.success_error_parts_mm["root_drift_mm"], stand.root_drift_mm, rel_tol=1e-9)
    d = result.to_dict()
    assert len(d["clips"]) == 2 and d["clips"][1]["clip_id"] == "move"
    assert set(d["clips"][0]) >= {"root_relative_mm", "root_drift_mm", "root_height_mm"}
    assert result.worst()[0].clip_id == "move"
    assert result.table(worst=1).row_count == 1
    assert {(c.dataset, c.content) for c in result.clips} == {("memory", "")}  # an in-memory library has no tags


def _result(clip_id: str, dataset: str, content: str, success: bool, mpjpe: float, frames: int = 10) -> ClipResult:
    return ClipResult(clip_id, frames, success, mpjpe, 0.1 if success else 0.9, dataset=dataset, content=content)


def test_groups_count_successes_per_dataset_and_content_worst_first():
    result = TrackingEval.from_clips("test", 2, [
        _result("bn_walk_1", "bn", "walk", True, 50.0, frames=10),
        _result("bn_walk_2", "bn", "walk", True, 80.0, frames=30),
        _result("bn_run_1", "bn", "run", False, 900.0),
        _result("bn_run_2", "bn", "run", True, 60.0),
        _result("dm_flip", "dm", "backflip", False, 700.0),
    ], wall_time_s=1.0)
    by_content = result.groups("content")
    assert [(g.name, g.clips, g.successes) for g in by_content] == [("backflip", 1, 0), ("run", 2, 1), ("walk", 2, 2)]
    assert by_content[1].failed == ["bn_run_1"] and by_content[1].success_rate == 0.5
    assert math.isclose(by_content[2].mpjpe_success_mm, (50 * 10 + 80 * 30) / 40)  # frame-weighted, successful clips only
    assert math.isnan(by_content[0].mpjpe_success_mm)
    assert [(g.name, g.clips, g.successes) for g in result.groups("dataset")] == [("dm", 1, 0), ("bn", 4, 3)]
    assert result.group_table("dataset").row_count == 2
    with pytest.raises(ValueError, match="dataset, content"):
        result.groups("style")


def test_results_do_not_depend_on_the_number_of_envs_and_match_a_single_run(policy, library):
    one = evaluate_tracking(policy, library, num_envs=1)  # clips one after another in the same env
    both = evaluate_tracking(policy, library, num_envs=8)
    for a, b in zip(one.clips, both.clips):
        assert a.frames == b.frames and math.isclose(a.max_error_m, b.max_error_m, rel_tol=1e-4, abs_tol=1e-5)
    sim_q, ref_q, err = track_clip(policy, library, "move")
    assert sim_q.shape == ref_q.shape == (_frames(1.5), 76) and len(err) == _frames(1.5)
    assert math.isclose(err.max(), both.clips[1].max_error_m, rel_tol=1e-4, abs_tol=1e-5)


def test_eval_cli_with_a_missing_checkpoint_says_so_in_one_line(tmp_path):
    result = CliRunner().invoke(app, ["eval", "tracking", "--split", "test", "--checkpoint", str(tmp_path / "nope" / "checkpoint.pt")])
    assert result.exit_code == 2
    lines = [line for line in result.output.splitlines() if line.strip()]
    assert len(lines) == 1 and "checkpoint" in lines[0] and "Traceback" not in result.output


def test_eval_cli_rejects_an_unknown_grouping_before_loading_anything(tmp_path):
    result = CliRunner().invoke(app, ["eval", "tracking", "--by", "style", "--checkpoint", str(tmp_path / "nope.pt")])
    assert result.exit_code == 2 and "--by must be one of dataset, content, got 'style'" in result.output


def test_track_cli_with_missing_skills_exits_2(tmp_path):
    result = CliRunner().invoke(app, ["track", "some_clip", "--out", str(tmp_path / "run.mp4"), "--skills", str(tmp_path)])
    assert result.exit_code == 2
    assert len([line for line in result.output.splitlines() if line.strip()]) == 1


def test_action_noise_is_seeded_and_changes_the_rollout(policy, library):
    clean = evaluate_tracking(policy, library, num_envs=2)
    noisy = evaluate_tracking(policy, library, num_envs=2, action_noise=0.05, seed=3)
    again = evaluate_tracking(policy, library, num_envs=2, action_noise=0.05, seed=3)
    other = evaluate_tracking(policy, library, num_envs=2, action_noise=0.05, seed=4)
    stand = [r.clips[0].mpjpe_mm for r in (clean, noisy, again, other)]
    assert stand[1] == stand[2] and stand[1] != stand[0] and stand[1] != stand[3]
    assert noisy.extra["action_noise"] == 0.05 and noisy.extra["seed"] == 3 and "action_noise" not in clean.extra
    with pytest.raises(ValueError, match="action_noise must be a finite standard deviation >= 0, got -0.1"):
        evaluate_tracking(policy, library, action_noise=-0.1)


@pytest.fixture(scope="module")
def library_folder(tmp_path_factory):
    """A two-clip library folder (one train, one test clip) and a trainer checkpoint next to it."""
    from hetskills_runtime.motion.library import ClipEntry, Manifest
    from trainer_fixtures import TINY
    from training.stages.tracking import TrackingStage, load_train_config

    folder = tmp_path_factory.mktemp("lib")
    (folder / "clips").mkdir()
    entries = []
    for name, split in (("stand", "train"), ("move", "test")):
        c = clip(name, 1.0, speed=0.0 if name == "stand" else 1.5)
        c.save(folder / "clips" / f"{name}.npz")
        entries.append(ClipEntry(id=name, file=f"clips/{name}.npz", source="test", dataset="test", duration=c.duration,
                                 num_frames=c.num_frames, fps=FPS, split=split))
    Manifest(clips=entries).write(folder)
    trainer = TrackingStage(load_train_config(None, {**TINY, "runner.out": str(folder / "run"), "data.library": str(folder), "data.split": "train"}))
    trainer.runner.save()
    return folder


def test_eval_cli_tracks_only_the_named_clips_of_any_split(library_folder, tmp_path):
    args = ["eval", "tracking", "--library", str(library_folder), "--checkpoint", str(library_folder / "run" / "checkpoint.pt")]
    out = tmp_path / "r.json"
    result = CliRunner().invoke(app, [*args, "--clip", "stand", "--json", str(out), "--action-noise", "0.05", "--seed", "2"])
    assert result.exit_code == 0, result.output
    import json

    written = json.loads(out.read_text())
    assert [c["clip_id"] for c in written["clips"]] == ["stand"] and written["split"] == "train"
    assert written["extra"]["action_noise"] == 0.05 and written["extra"]["seed"] == 2
    wrong = CliRunner().invoke(app, [*args, "--clip", "stand", "--split", "test"])
    assert wrong.exit_code == 2 and "--clip stand is in the train split, not test" in wrong.output
    unknown = CliRunner().invoke(app, [*args, "--clip", "jump"])
    assert unknown.exit_code == 2 and "unknown clip id 'jump' (2 clips in the library" in unknown.output
    record = CliRunner().invoke(app, ["eval", "tracking", "--clip", "stand", "--record"])
    assert record.exit_code == 2 and "does not apply with --clip, --action-noise, --dataset or --exclude-content" in record.output
    lafan = CliRunner().invoke(app, [*args, "--dataset", "lafan1"])
    assert lafan.exit_code == 2 and "--dataset lafan1: not in the library; its datasets: " in lafan.output
