"""The LAFAN1 in-betweening benchmark: metrics on hand-made arrays, takes rebuilt from overlapping segments,
the windowing, the baselines, and a physics run of an untrained skill."""

import math
from pathlib import Path

import numpy as np
import pytest

from hetskills_runtime.motion.clip import MotionClip
from hetskills_runtime.motion.library import ClipEntry, Manifest
from hetskills_runtime.sim.model import SimModel
from skill_library.inbetweening import lafan_benchmark as lb

ROOT = Path(__file__).resolve().parents[1]
LIBRARY = ROOT / ".cache" / "library"
TINY_ENCODER = {"token_dim": 16, "heads": 2, "feedforward": 16, "layers": 1}


def _identity(shape):
    q = np.zeros(shape + (4,))
    q[..., 0] = 1.0
    return q


def _yaw(angle):
    return np.stack([np.cos(angle / 2), np.zeros_like(angle), np.zeros_like(angle), np.sin(angle / 2)], -1)


# -- metrics ---------------------------------------------------------------------------------
def test_l2q_is_zero_for_identical_and_sign_flipped_quaternions_and_the_norm_of_a_known_difference():
    rng = np.random.default_rng(0)
    q = rng.normal(size=(3, 7, 24, 4))
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    assert lb.l2q(q, q) == 0.0
    flips = np.where(rng.random((3, 7, 24, 1)) < 0.5, -1.0, 1.0)
    assert lb.l2q(q * flips, q) == pytest.approx(0.0, abs=1e-12)  # q and -q are the same rotation
    assert lb.l2q(q, q * flips) == pytest.approx(0.0, abs=1e-12)  # a ground truth with sign jumps too
    gt = _identity((2, 5, 24))
    pred = gt.copy()
    pred[:, :, 3] = _yaw(np.array(math.pi / 2))  # one body a quarter turn off in every frame
    assert lb.l2q(pred, gt) == pytest.approx(math.sqrt(2 - 2 * math.cos(math.pi / 4)))
    assert lb.l2q(pred[:, :1], gt[:, :1]) == pytest.approx(math.sqrt(2 - 2 * math.cos(math.pi / 4)))  # one frame


def test_l2p_normalises_every_coordinate_by_the_training_std():
    gt = np.random.default_rng(1).normal(size=(4, 6, 24, 3))
    mean, std = np.zeros((24, 3)), np.ones((24, 3))
    assert lb.l2p(gt, gt, mean, std) == 0.0
    pred = gt.copy()
    pred[..., 5, 2] += 0.3
    pred[..., 7, 0] += 0.4
    assert lb.l2p(pred, gt, mean, std) == pytest.approx(0.5)
    assert lb.l2p(pred, gt, mean + 3.0, 2 * std) == pytest.approx(0.25)  # the mean cancels


def test_npss_is_zero_for_identical_spectra_and_positive_for_another_frequency():
    t = np.arange(30)[None, :, None]
    gt = np.concatenate([np.sin(2 * np.pi * 2 * t / 30), 1 + 0.1 * np.cos(2 * np.pi * 3 * t / 30)], -1)
    assert lb.npss(gt, gt) == pytest.approx(0.0, abs=1e-12)
    assert lb.npss(2.0 * gt, gt) == pytest.approx(0.0, abs=1e-12)  # spectra are normalised
    shifted = gt.copy()
    shifted[..., 0] = np.sin(2 * np.pi * 5 * t[..., 0] / 30)
    assert lb.npss(shifted, gt) > 0.1
    assert lb.npss(shifted, gt, spectrum="real") >= 0.0
    farther = gt.copy()
    farther[..., 0] = np.sin(2 * np.pi * 9 * t[..., 0] / 30)
    assert lb.npss(farther, gt) > lb.npss(shifted, gt)  # an earth mover's distance: farther frequencies cost more
    with pytest.raises(ValueError, match="spectrum"):
        lb.npss(gt, gt, spectrum="imag")


# -- a synthetic LAFAN1 library ----------------------------------------------------------------
def _take(frames: int, speed: float = 1.2, turn: float = 0.8):
    """A pelvis moving in a straight line and turning at a constant rate, every joint still: linear in time."""
    t = np.arange(frames) / 30.0
    root = np.stack([speed * t, 0.3 * t, np.full(frames, SimModel().standing_height)], -1)
    local = _identity((frames, 24))
    local[:, 0] = _yaw(turn * t)
    local[:, 16] = _yaw(0.5 * t)  # one arm joint turning too
    return root.astype(np.float32), local.astype(np.float32)


def _write_library(folder: Path, segments: dict[str, list[tuple[int, int]]], frames: int = 170) -> Path:
    """Takes ``name -> [(first, end), ...]`` cut from :func:`_take` (subject = the name's last part)."""
    (folder / "clips").mkdir(parents=True)
    root, local = _take(frames)
    entries = []
    for take, cuts in segments.items():
        subject = take.split("_")[-1]
        for k, (a, b) in enumerate(cuts):
            cid = f"{take}_s{k:03d}"
            MotionClip(30.0, root[a:b], local[a:b], cid).save(folder / "clips" / f"{cid}.npz")
            entries.append(ClipEntry(id=cid, file=f"clips/{cid}.npz", source="t", dataset="lafan1", tags={"subject": subject},
                                     split="test" if subject == "subject5" else "train", duration=(b - a - 1) / 30.0,
                                     num_frames=b - a, fps=30.0, take=take, take_start=a / 30.0))
    Manifest(clips=entries).write(folder)
    return folder


@pytest.fixture
def library(tmp_path):
    return _write_library(tmp_path / "lib", {"lafan_walk_subject1": [(0, 100), (70, 170)], "lafan_walk_subject5": [(0, 100), (69, 170)]})


def test_takes_are_rebuilt_from_overlapping_segments_and_windowed_every_40_frames(library, tmp_path):
    root, local = _take(170)
    [test] = lb.load_takes(library, {"subject5"})
    assert test.name == "lafan_walk_subject5" and test.root_pos.shape == (170, 3)
    np.testing.assert_allclose(test.root_pos, root, atol=1e-6)
    np.testing.assert_allclose(test.local_rot, local, atol=1e-6)
    windows = lb.extract_windows([test])
    assert len(windows) == 3 and windows.start.tolist() == [0, 40, 80]  # 80 + 65 <= 170 < 120 + 65
    assert windows.body_pos.shape == (3, 65, 24, 3) and windows.body_rot.shape == (3, 65, 24, 4)
    np.testing.assert_allclose(windows.root_pos[2], root[80:145], atol=1e-6)
    assert len(lb.extract_windows([test], window=65, offset=20)) == 6
    [train] = lb.load_takes(library, exclude={"subject5"})
    assert train.subject == "subject1"
    gapped = _write_library(tmp_path / "gap", {"lafan_walk_subject5": [(0, 80), (90, 170)]})
    assert [t.name for t in lb.load_takes(gapped)] == ["lafan_walk_subject5#0", "lafan_walk_subject5#1"]
    bad = _write_library(tmp_path / "bad", {"lafan_walk_subject5": [(0, 100), (60, 170)]})
    entry = Manifest.read(bad).clips[1]
    entry.take_start = 50 / 30.0  # says it starts 10 frames earlier than its frames do
    Manifest(clips=[Manifest.read(bad).clips[0], entry]).write(bad)
    with pytest.raises(ValueError, match="shared with the previous segment"):
        lb.load_takes(bad)


def test_the_baselines_on_a_linearly_moving_clip_interpolation_is_exact_and_zero_velocity_is_not(library):
    windows = lb.extract_windows(lb.load_takes(library, {"subject5"}))
    mean, std = lb.position_stats(windows)
    for length in (5, 30):
        frames = lb.transition_frames(length)
        pos, rot = lb.interpolation(windows, length)
        np.testing.assert_allclose(pos, windows.body_pos[:, frames], atol=1e-5)
        assert lb.score(pos, rot, windows, length, mean, std) == pytest.approx((0, 0, 0), abs=1e-4)
        held_pos, held_rot = lb.zero_velocity(windows, length)
        assert (held_pos == windows.body_pos[:, 9:10]).all()
        assert all(v > 0 for v in lb.score(held_pos, held_rot, windows, length, mean, std)[:2])
    result = lb.run_benchmark(library, lengths=(5, 15))
    assert [r.method for r in result.rows] == ["zero-velocity", "interpolation"]
    assert result.windows == 3 and result.train_windows == 3 and result.takes == ["lafan_walk_subject5"]
    assert result.row("interpolation").l2p[15] == pytest.approx(0.0, abs=1e-4)
    assert result.row("zero-velocity").l2q[15] > result.row("zero-velocity").l2q[5] > 0
    data = result.to_dict()
    assert data["lengths"] == [5, 15] and data["rows"][0]["l2q"][5] == result.rows[0].l2q[5]
    table = result.table()
    assert "L2Q@5" in table and "NPSS@15" in table and "physics" not in table
    with pytest.raises(ValueError, match="transition length"):
        lb.run_benchmark(library, lengths=(55,))


def _untrained_inbetweening(folder: Path) -> Path:
    from program_fixtures import export_untrained_tracking

    from hetskills_runtime.skills import load_decoder, save_module
    from skill_library.inbetweening.encoder import InbetweeningEncoder, InbetweeningEncoderConfig

    root = export_untrained_tracking(folder, seed=0)
    _, decoder_manifest = load_decoder(root)
    config = InbetweeningEncoderConfig(**TINY_ENCODER)
    save_module(root / "inbetweening", InbetweeningEncoder(config),
                {"name": "inbetweening", "kind": "skill", "condition": "inbetweening", "config": config.to_dict(),
                 "decoder_fingerprint": decoder_manifest["fingerprint"]})
    return root


def test_an_untrained_skill_rolls_out_every_window_from_its_last_seed_frame(library, tmp_path):
    from skill_library.inbetweening.eval import policy_from_skills

    policy = policy_from_skills(_untrained_inbetweening(tmp_path / "skills"))
    windows = lb.extract_windows(lb.load_takes(library, {"subject5"}))
    pos, rot, faulted = lb.physics_transitions(policy, windows, 5, num_envs=2)  # 3 windows: two batches, the last padded
    assert pos.shape == (3, 5, 24, 3) and rot.shape == (3, 5, 24, 4) and faulted.shape == (3,)
    assert np.isfinite(pos).all() and np.isfinite(rot).all()
    start = windows.body_pos[:, 9]
    assert (np.linalg.norm(pos[:, 0] - start, axis=-1).mean(-1) < 0.2).all()  # one step on from the seed frame
    result = lb.run_benchmark(library, policy, lengths=(5,), num_envs=2, max_windows=2)
    row = result.row("physics-skill")
    assert result.windows == 2 and all(math.isfinite(v) for v in (row.l2q[5], row.l2p[5], row.npss[5])) and row.faulted[5] >= 0
    assert "physics-skill" in result.table()


@pytest.mark.skipif(not (LIBRARY / "manifest.json").is_file(), reason="no motion library at .cache/library")
def test_the_subject_5_takes_are_contiguous_and_interpolation_beats_holding_the_last_frame():
    takes = lb.load_takes(LIBRARY, {"subject5"}, fps=30.0)
    assert len(takes) == 3 and not any("#" in t.name for t in takes)
    windows = lb.extract_windows(takes)
    assert len(windows) == sum((len(t.root_pos) - 65) // 40 + 1 for t in takes)
    few = windows.subset(np.arange(0, len(windows), 10))
    mean, std = lb.position_stats(few)
    for length in (5, 30):
        held = lb.score(*lb.zero_velocity(few, length), few, length, mean, std)
        interpolated = lb.score(*lb.interpolation(few, length), few, length, mean, std)
        assert interpolated[0] < held[0] and interpolated[1] < held[1]


def test_the_command_line_prints_the_table_and_writes_the_json(library, tmp_path):
    import json

    from typer.testing import CliRunner

    from hetskills_runtime.cli import app

    runner = CliRunner()
    out = runner.invoke(app, ["eval", "lafan", "--no-policy", "--library", str(library), "--lengths", "5,15",
                              "--json", str(tmp_path / "lafan.json")], env={"COLUMNS": "200"})
    assert out.exit_code == 0, out.output
    assert "interpolation" in out.output and "L2P@15" in out.output and "physics-skill" not in out.output
    data = json.loads((tmp_path / "lafan.json").read_text())
    assert data["lengths"] == [5, 15] and [r["method"] for r in data["rows"]] == ["zero-velocity", "interpolation"]
    skills = _untrained_inbetweening(tmp_path / "skills")
    out = runner.invoke(app, ["eval", "lafan", "--skills", str(skills), "--library", str(library), "--lengths", "5",
                              "--num-envs", "3"], env={"COLUMNS": "200"})
    assert out.exit_code == 0, out.output
    assert "physics-skill" in out.output
    bad = runner.invoke(app, ["eval", "lafan", "--no-policy", "--library", str(library), "--lengths", "5,x"])
    assert bad.exit_code == 2 and "--lengths" in bad.output
