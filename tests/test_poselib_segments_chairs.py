"""poselib SkeletonMotion import, long takes cut into segments, chairs fitted to sitting clips
and placed in the tracking world."""

import math
from collections import OrderedDict
from pathlib import Path

import numpy as np
import pytest
import torch

from hetskills_runtime.motion.build import BuildConfig, build_library
from hetskills_runtime.motion.clip import ClipError, MotionClip, segment_bounds
from hetskills_runtime.motion.importers.poselib import poselib_source, read_skeleton_motion
from hetskills_runtime.motion.library import MotionLibrary
from hetskills_runtime.motion.presets import detect_preset
from hetskills_runtime.motion.sources import SAMP_UNIHSI
from hetskills_runtime.env.batched import EnvConfig
from skill_library.tracking.task import make_tracking_env

DATA = Path(__file__).resolve().parents[2] / "shared" / "data"
AMP_NAMES = ["pelvis", "torso", "head", "right_upper_arm", "right_lower_arm", "right_hand", "left_upper_arm", "left_lower_arm",
             "left_hand", "right_thigh", "right_shin", "right_foot", "left_thigh", "left_shin", "left_foot"]
AMP_PARENTS = [-1, 0, 1, 1, 3, 4, 1, 6, 7, 0, 9, 10, 0, 12, 13]
AMP_OFFSETS = [[0, 0, 1], [0, 0, 0.236], [0, 0, 0.224], [-0.024, -0.183, 0.244], [0, 0, -0.275], [0, 0, -0.259],
               [-0.024, 0.183, 0.244], [0, 0, -0.275], [0, 0, -0.259], [0, -0.085, 0], [0, 0, -0.422], [0, 0, -0.41],
               [0, 0.085, 0], [0, 0, -0.422], [0, 0, -0.41]]


def write_skeleton_motion(path: Path, frames: int = 60, fps: int = 30, knee_deg: float = 0.0) -> Path:
    """A poselib SkeletonMotion dict as numpy.save writes it: standing, walking along +x at 1 m/s."""
    rot = np.zeros((frames, 15, 4), np.float32)
    rot[..., 3] = 1.0  # x, y, z, w
    half = math.radians(knee_deg) / 2
    for knee in (10, 13):
        rot[:, knee] = [0.0, math.sin(half), 0.0, math.cos(half)]
    root = np.zeros((frames, 3), np.float32)
    root[:, 0] = np.arange(frames) / fps
    root[:, 2] = 0.89
    data = OrderedDict(
        rotation={"arr": rot, "context": {"dtype": "float32"}},
        root_translation={"arr": root, "context": {"dtype": "float32"}},
        global_velocity={"arr": np.zeros((frames, 15, 3), np.float32), "context": {"dtype": "float32"}},
        global_angular_velocity={"arr": np.zeros((frames, 15, 3), np.float32), "context": {"dtype": "float32"}},
        skeleton_tree=OrderedDict(
            node_names=AMP_NAMES, parent_indices={"arr": np.array(AMP_PARENTS), "context": {"dtype": "int64"}},
            local_translation={"arr": np.array(AMP_OFFSETS, np.float32), "context": {"dtype": "float32"}},
        ),
        is_local=True, fps=fps, __name__="SkeletonMotion",
    )
    np.save(path, data, allow_pickle=True)
    return path


class NotData:
    """An object whose pickle names this test module: a restricted unpickler must refuse it."""


def test_poselib_source_walks_the_tree_and_adds_virtual_joints(tmp_path):
    src = poselib_source(write_skeleton_motion(tmp_path / "walk.npy", knee_deg=90.0))
    assert src.fps == 30.0 and src.positions.shape == (60, 18, 3)
    assert src.joint_names[-3:] == ["left_toe", "right_toe", "head_top"]
    pos = {n: src.positions[:, i] for i, n in enumerate(src.joint_names)}
    assert torch.allclose(pos["pelvis"][:, 0], torch.arange(60, dtype=torch.float64) / 30, atol=1e-6)
    assert torch.allclose(pos["head"][0], torch.tensor([0.0, 0.0, 0.89 + 0.236 + 0.224], dtype=torch.float64), atol=1e-5)
    # A 90 degree knee about +y swings the shin's -z bone to -x: the foot sits 0.41 m behind the knee.
    assert torch.allclose(pos["right_foot"][0] - pos["right_shin"][0], torch.tensor([-0.41, 0.0, 0.0], dtype=torch.float64), atol=1e-5)
    assert detect_preset(src.joint_names).name == "amp_humanoid"


def test_poselib_reader_refuses_code_and_names_bad_fields(tmp_path):
    bad = tmp_path / "code.npy"
    np.save(bad, np.array(NotData(), dtype=object), allow_pickle=True)
    with pytest.raises(ClipError, match=r"code\.npy: not a readable poselib SkeletonMotion file \(refers to .*NotData"):
        read_skeleton_motion(bad)
    listed = tmp_path / "list.npy"
    np.save(listed, np.array([1.0, 2.0]))
    with pytest.raises(ClipError, match=r"list\.npy: holds a ndarray, not a dict"):
        read_skeleton_motion(listed)
    path = write_skeleton_motion(tmp_path / "ok.npy")
    data = np.load(path, allow_pickle=True).item()
    del data["fps"]
    np.save(tmp_path / "nofps.npy", data, allow_pickle=True)
    with pytest.raises(ClipError, match=r"nofps\.npy: missing 'fps'"):
        read_skeleton_motion(tmp_path / "nofps.npy")


def test_segments_are_at_most_ten_seconds_overlap_one_and_cover_the_take():
    fps, frames = 30.0, 4918  # a LAFAN1 take of 164 s
    bounds = segment_bounds(frames, fps, 10.0, 1.0)
    assert bounds[0][0] == 0 and bounds[-1][1] == frames
    assert all((end - start - 1) / fps <= 10.0 + 1e-9 for start, end in bounds)
    overlaps = [(a_end - 1 - b_start) / fps for (_, a_end), (b_start, _) in zip(bounds, bounds[1:])]
    assert all(abs(o - 1.0) <= 1.5 / fps for o in overlaps)
    assert segment_bounds(200, fps, 10.0, 1.0) == [(0, 200)]
    with pytest.raises(ValueError, match="max_seconds > overlap_seconds"):
        segment_bounds(200, fps, 1.0, 1.0)


def test_build_cuts_a_long_take_into_segments_that_name_it_and_reuses_them(tmp_path):
    clips = tmp_path / "src" / SAMP_UNIHSI / "clips"
    clips.mkdir(parents=True)
    write_skeleton_motion(clips / "reach_test_001_reaching_001_reaching.npy", frames=25 * 30 + 1)  # a 25 s take
    library = tmp_path / "lib"
    summary = build_library(BuildConfig(tmp_path / "src", library, workers=1))
    entries = summary.entries
    assert [e.id for e in entries] == [f"samp_reach_reach_test_s{k:03d}" for k in range(3)]
    assert {e.take for e in entries} == {"samp_reach_reach_test"}
    assert [round(e.take_start, 3) for e in entries] == [0.0, 8.0, 16.0]
    assert all(e.duration <= 10.0 and e.dataset == SAMP_UNIHSI and e.tags["content"] == "reach" for e in entries)
    assert entries[0].split == "test"  # the one reaching clip is the 10% (at least one) of its kind
    again = build_library(BuildConfig(tmp_path / "src", library, workers=1))
    assert again.reused == ["samp_reach_reach_test"] and not again.built
    assert [e.id for e in again.entries] == [e.id for e in entries]



def test_a_rebuild_with_other_segment_lengths_cuts_the_take_again(tmp_path, monkeypatch):
    from hetskills_runtime.motion import sources

    clips = tmp_path / "src" / SAMP_UNIHSI / "clips"
    clips.mkdir(parents=True)
    write_skeleton_motion(clips / "reach_test_001_reaching_001_reaching.npy", frames=25 * 30 + 1)
    library = tmp_path / "lib"
    first = build_library(BuildConfig(tmp_path / "src", library, workers=1))
    assert len(first.entries) == 3 and first.entries[0].tags["segments"] == f"{sources.SEGMENT_SECONDS:g}/1"
    monkeypatch.setattr(sources, "SEGMENT_SECONDS", 6.0)
    again = build_library(BuildConfig(tmp_path / "src", library, workers=1))
    assert again.built == ["samp_reach_reach_test"] and not again.reused
    assert len(again.entries) == 5 and all(e.duration <= 6.0 + 1e-6 for e in again.entries)


@pytest.fixture(scope="module")
def sitting_clip():
    path = DATA / SAMP_UNIHSI / "clips" / "chair_mo.npy"
    if not path.is_file():
        pytest.skip("needs ../shared/data/samp-unihsi")
    from hetskills_runtime.motion.presets import preset
    from hetskills_runtime.motion.retarget import retarget

    src = poselib_source(path)
    keep = slice(0, None, 2)  # 30 fps is enough here and halves the IK
    src.positions, src.rotations, src.fps = src.positions[keep], src.rotations[keep], src.fps / 2
    return retarget(src, preset("amp_humanoid")).clip


def test_chair_is_fitted_under_the_seated_pelvis_facing_the_sitter(sitting_clip):
    from hetskills_runtime.motion.scene_fit import fit_chairs, seated_runs
    from hetskills_runtime.sim.scene import Chair

    runs = seated_runs(sitting_clip)
    assert len(runs) == 1 and (runs[0][1] - runs[0][0]) / sitting_clip.fps > 8.0  # sits about 13 s
    (fitted,) = fit_chairs(sitting_clip)
    chair = Chair.model_validate(fitted)
    assert 0.35 < chair.seat_height < 0.5
    a, b = runs[0]
    pelvis = sitting_clip.root_pos[a:b].mean(0)
    # The seated pelvis lies over the seat (in its rear half) and above its surface.
    local = np.array([[math.cos(chair.yaw), math.sin(chair.yaw)], [-math.sin(chair.yaw), math.cos(chair.yaw)]]) @ (pelvis[:2] - chair.position[:2])
    assert -chair.seat_size[0] / 2 < local[0] < 0.05 and abs(local[1]) < 0.1
    # Under the buttocks: the pelvis joint sits 0.1-0.18 m above the seat (its capsule reaches 0.13 m down).
    assert 0.1 < pelvis[2] - chair.seat_height < 0.18


def test_fitted_seats_are_deep_enough_to_carry_the_sitter_ahead_of_the_pelvis(sitting_clip):
    from hetskills_runtime.motion.scene_fit import SEAT_DEPTH, fit_chairs, seated_runs
    from hetskills_runtime.sim.scene import Chair

    (fitted,) = fit_chairs(sitting_clip)
    chair = Chair.model_validate(fitted)
    assert chair.seat_size == (SEAT_DEPTH, 0.45) == Chair.model_fields["seat_size"].default and SEAT_DEPTH == 0.6
    a, b = seated_runs(sitting_clip)[0]
    forward = np.array([math.cos(chair.yaw), math.sin(chair.yaw)])
    front = np.asarray(chair.position[:2]) @ forward + chair.seat_size[0] / 2
    # The seated pelvis joint rests at least 0.15 m behind the front edge: the thighs lie on the seat.
    assert front - sitting_clip.root_pos[a:b, :2].mean(0) @ forward > 0.15


def test_clip_chairs_of_another_seat_size_get_their_own_mocap_bodies():
    from hetskills_runtime.sim.clip_scene import PARKED_POSITION, ClipFurniture

    chair = {"kind": "chair", "name": "chair", "position": [1.0, 2.0, 0.0], "yaw": 0.0, "seat_height": 0.45}
    # A library fitted with 0.45 m seats (scene fit 2) beside the default 0.6 m one.
    furniture = ClipFurniture([[], [chair], [{**chair, "seat_size": [0.45, 0.45]}], [{**chair, "seat_size": [0.6, 0.45]}]])
    # Each clip's chair takes the body of its seat size; the others are parked under the floor.
    assert furniture.names == ["clip_chair0", "clip_chair0d45w45"]
    placed = furniture.pos[:, :, 2] > PARKED_POSITION[2] / 2
    assert placed.tolist() == [[False, False], [True, False], [False, True], [True, False]]
    assert 'size="0.225 0.225' in furniture.mjcf_worldbody()[1]  # the 0.45 m seat's half depth and half width


def test_tracking_world_moves_each_envs_chairs_to_its_clip():
    rot = np.zeros((31, 24, 4), np.float32)
    rot[..., 0] = 1
    pos = np.zeros((31, 3), np.float32)
    pos[:, 2] = 0.95
    library = MotionLibrary.from_clips([MotionClip(30.0, pos, rot, "stand"), MotionClip(30.0, pos, rot, "sit")])
    library.entries[1].scene = [{"kind": "chair", "name": "chair", "position": [1.0, 2.0, 0.0], "yaw": 0.5, "seat_height": 0.4}]
    env = make_tracking_env(library, EnvConfig(num_envs=3))
    assert env.task.furniture.names == ["clip_chair0"]
    env.reset(None, {"clip": torch.tensor([0, 1, 1]), "time": torch.zeros(3)})
    env.step(env.task.reference(1).hinge_pos)
    m = env.model.mj
    k = env.model.mocap_index("clip_chair0")
    mocap = env.sim.controls[:, -1, m.nu + 3 * k : m.nu + 3 * k + 3]
    assert mocap[0, 2] < -10  # no chair in this clip: parked under the floor
    np.testing.assert_allclose(mocap[1], [1.0, 2.0, 0.4 - 0.45], atol=1e-6)
    np.testing.assert_allclose(mocap[2], mocap[1])
    env.close()


def test_seated_share_counts_reference_seated_frames_with_the_pelvis_on_the_seat():
    from hetskills_runtime.motion.scene_fit import seated_on
    from skill_library.tracking.eval import _seated_result

    frames = 11
    rot = np.zeros((frames, 24, 4), np.float32)
    rot[..., 0] = 1
    pos = np.zeros((frames, 3), np.float32)
    pos[:, 2] = [0.95] * 3 + [0.56] * 8  # stands for 3 frames, then sits on a 0.4 m seat
    seated = seated_on(MotionClip(30.0, pos, rot, "sit"), seat_height=0.4)
    assert seated.tolist() == [False] * 3 + [True] * 8
    # 10 tracked steps (frames 1..10); the pelvis drifts 0.3 m away on the last two seated frames.
    distance = [0.02] * 8 + [0.3, 0.3]
    result = _seated_result(seated, distance)
    assert result == {"seated_frames": 8, "seated_pelvis_ok": 6 / 8}
    # A fault after 5 steps: the seated frames it never reached count as off the seat.
    assert _seated_result(seated, [0.02] * 5) == {"seated_frames": 8, "seated_pelvis_ok": 3 / 8}  # frames 3-5 reached
    assert _seated_result(None, distance) == {}


def test_couch_is_fitted_under_a_lying_body_and_placed_with_its_top_at_the_fitted_height():
    from hetskills_runtime.motion.scene_fit import COUCH_LENGTH, COUCH_WIDTH, fit_couch, lying_frames

    frames = 61
    rot = np.zeros((frames, 24, 4), np.float32)
    rot[..., 0] = 1
    # Lying face down along +x at 0.4 m: the pelvis turned 90 degrees about y points the body's +z (head) along +x.
    half = math.radians(90) / 2
    rot[30:, 0] = [math.cos(half), 0.0, math.sin(half), 0.0]
    pos = np.zeros((frames, 3), np.float32)
    pos[:30, 2] = 0.95
    pos[30:] = [0.5, 0.0, 0.4]
    clip = MotionClip(30.0, pos, rot, "lie")
    assert lying_frames(clip).tolist() == [False] * 31 + [True] * 30  # frame 30 jumps there: not slow
    (couch,) = fit_couch(clip)
    assert couch["kind"] == "platform" and couch["size"][:2] == [COUCH_LENGTH, COUCH_WIDTH]
    assert abs(couch["yaw"]) < 0.05  # the body's long axis: pelvis -> head along +x
    assert 0.2 < couch["size"][2] < 0.4  # under the back: the pelvis at 0.4 m lies on its 0.1 m capsule
    # Centred on the lying body: the legs reach about 0.9 m behind the pelvis (at x = 0.5), the head 0.7 m ahead.
    assert 0.2 < couch["position"][0] < 0.7 and abs(couch["position"][1]) < 0.05
    library = MotionLibrary.from_clips([clip])
    library.entries[0].scene = [couch]
    env = make_tracking_env(library, EnvConfig(num_envs=1))
    assert env.task.furniture.names == ["clip_couch0"]
    env.reset(None, {"clip": torch.tensor([0]), "time": torch.zeros(1)})
    env.step(env.task.reference(1).hinge_pos)
    m = env.model.mj
    k = env.model.mocap_index("clip_couch0")
    np.testing.assert_allclose(env.sim.controls[0, -1, m.nu + 3 * k + 2], couch["size"][2] - 1.0, atol=1e-6)
    env.close()
