"""The motion captioner on synthetic clips it can be sure about: the rest pose (arms lowered)
carried forward, backward and sideways, turned, run, jumped; a crouch, a chair sit, lying down
and getting up; hands raised, arms pushing forward. No library needed."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
import torch

from hetskills_runtime.character.skeleton import NUM_BODIES, body_index
from hetskills_runtime.motion.captioner import (
    CaptionerConfig,
    analyse,
    caption_clip,
    direction_name,
    frame_postures,
    motion_signals,
)
from hetskills_runtime.motion.clip import MotionClip, derive
from hetskills_runtime.motion.foot import foot_sole_heights

FPS = 30.0


def axis_quat(axis: str, degrees) -> np.ndarray:
    """(..., 4) wxyz rotation about x, y or z by ``degrees`` (scalar or array)."""
    a = np.radians(np.asarray(degrees, dtype=np.float64)) / 2
    q = np.zeros(a.shape + (4,))
    q[..., 0] = np.cos(a)
    q[..., "xyz".index(axis) + 1] = np.sin(a)
    return q


def qmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    aw, ax, ay, az = np.moveaxis(a, -1, 0)
    bw, bx, by, bz = np.moveaxis(b, -1, 0)
    return np.stack([aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw], axis=-1)


def pose(n: int, arms: str = "down", bend: float = 0.0, sit: bool = False) -> np.ndarray:
    """(n, 24, 4) local rotations: arms down / up (overhead) / forward / out (T-pose) / left-up;
    legs straight, bent into a crouch of ``bend`` degrees at the hips, or seated (thighs level,
    shins vertical)."""
    rot = np.zeros((n, NUM_BODIES, 4))
    rot[..., 0] = 1.0
    # The rest pose holds the arms out along +-y; the shoulders swing them.
    arm = {"down": (("x", -90), ("x", 90)), "up": (("x", 90), ("x", -90)), "forward": (("z", -90), ("z", 90)),
           "out": (("x", 0), ("x", 0)), "left-up": (("x", 90), ("x", 90))}[arms]
    for side, (axis, deg) in zip("LR", arm):
        rot[:, body_index(f"{side}_Shoulder")] = axis_quat(axis, deg)
    hip, knee, ankle = (-90.0, 90.0, 0.0) if sit else (-bend, 2 * bend, -bend)
    for side in "LR":
        rot[:, body_index(f"{side}_Hip")] = axis_quat("y", hip)
        rot[:, body_index(f"{side}_Knee")] = axis_quat("y", knee)
        rot[:, body_index(f"{side}_Ankle")] = axis_quat("y", ankle)
    return rot


def grounded_clip(rot: np.ndarray, xy: np.ndarray, lift: np.ndarray | None = None, name: str = "synthetic") -> MotionClip:
    """A clip of local rotations ``rot`` (root rotation in rot[:, 0]) whose pelvis follows ``xy``,
    set at the height that puts its lowest sole (or, lying, its lowest other body centre less 8 cm) on
    the floor, plus ``lift`` (a jump)."""
    n = len(rot)
    flat = MotionClip(FPS, np.c_[xy, np.zeros(n)], rot, name=name)
    frames = derive(flat)
    soles = foot_sole_heights(torch.from_numpy(frames.body_pos).double(), torch.from_numpy(frames.body_rot).double()).numpy()
    feet = [body_index(b) for b in ("L_Ankle", "L_Toe", "R_Ankle", "R_Toe")]
    others = [i for i in range(NUM_BODIES) if i not in feet]
    lowest = np.minimum(soles.min(axis=1), frames.body_pos[:, others, 2].min(axis=1) - 0.08)
    z = -lowest + (0.0 if lift is None else lift)
    return MotionClip(FPS, np.c_[xy, z], rot, name=name)


def straight(seconds: float, velocity=(0.0, 0.0), yaw: float = 0.0, arms: str = "down") -> MotionClip:
    n = int(seconds * FPS) + 1
    rot = pose(n, arms)
    rot[:, 0] = axis_quat("z", yaw)
    xy = np.outer(np.arange(n) / FPS, velocity)
    return grounded_clip(rot, xy)


def concat(*parts: tuple[np.ndarray, np.ndarray]) -> MotionClip:
    """Rotations and pelvis paths of consecutive parts, each path continuing from the last."""
    rots, paths, at = [], [], np.zeros(2)
    for rot, xy in parts:
        rots.append(rot)
        paths.append(xy - xy[0] + at)
        at = paths[-1][-1] + (paths[-1][-1] - paths[-1][-2] if len(xy) > 1 else 0)
    return grounded_clip(np.concatenate(rots), np.concatenate(paths))


def walk_part(seconds: float, speed: float, yaw: float) -> tuple[np.ndarray, np.ndarray]:
    n = int(seconds * FPS)
    rot = pose(n)
    rot[:, 0] = axis_quat("z", yaw)
    step = speed / FPS * np.array([math.cos(math.radians(yaw)), math.sin(math.radians(yaw))])
    return rot, np.outer(np.arange(n), step)


def turn_part(seconds: float, yaw0: float, yaw1: float, speed: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    n = int(seconds * FPS)
    yaw = np.linspace(yaw0, yaw1, n)
    rot = pose(n)
    rot[:, 0] = axis_quat("z", yaw)
    heading = np.radians(yaw)
    xy = np.cumsum(speed / FPS * np.c_[np.cos(heading), np.sin(heading)], axis=0)
    return rot, xy


# --- locomotion ------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "velocity, yaw, expected",
    [
        ((1.2, 0.0), 0.0, "forward"),
        ((-1.2, 0.0), 0.0, "backward"),
        ((0.0, 1.2), 0.0, "left"),
        ((0.0, -1.2), 0.0, "right"),
        ((0.0, 1.2), 90.0, "forward"),  # the direction is the body's, not the world's
        ((1.2, 0.0), 90.0, "right"),
        ((0.85, 0.85), 0.0, "forward-left"),
    ],
)
def test_travel_direction_is_relative_to_the_facing(velocity, yaw, expected):
    analysis = analyse(straight(3.0, velocity, yaw))
    move = analysis.locomotion()
    assert move is not None and move.gait == "walk" and move.direction == expected
    assert not analysis.of("turn", "jump", "raise", "push")


def test_captions_name_the_direction_and_are_deterministic_per_id():
    clip = straight(3.0, (-1.2, 0.0))
    captions = caption_clip(clip, "clip_a")
    assert 2 <= len(captions) <= 4 and len(set(captions)) == len(captions)
    assert all("backwards" in c or "reverse" in c for c in captions)
    assert captions == caption_clip(clip, "clip_a")
    assert caption_clip(straight(3.0, (1.2, 0.0)), "walker")[0] .endswith("walks forward")


def test_standing_still_and_slow_and_fast_gaits():
    assert analyse(straight(3.0)).locomotion() is None
    assert caption_clip(straight(3.0), "stand")[0].endswith(("stands still", "stands in place", "stands"))
    assert analyse(straight(3.0, (0.35, 0.0))).locomotion().gait == "step"
    run = analyse(straight(3.0, (3.0, 0.0))).locomotion()
    assert (run.gait, run.direction) == ("run", "forward")


def test_direction_sectors():
    assert [direction_name(d) for d in (0, 14, -14, 30, 90, -90, 140, 179, -179, -30)] == [
        "forward", "forward", "forward", "forward-left", "left", "right", "backward-left", "backward", "backward", "forward-right"]


# --- turning ---------------------------------------------------------------------------------


@pytest.mark.parametrize("degrees, side", [(90.0, "left"), (-90.0, "right")])
def test_turning_while_walking(degrees, side):
    clip = concat(walk_part(1.5, 1.2, 0.0), turn_part(1.5, 0.0, degrees, speed=1.2), walk_part(1.5, 1.2, degrees))
    analysis = analyse(clip)
    turn = analysis.main_turn()
    assert turn is not None and turn.side == side and abs(turn.degrees - degrees) < 15
    caption = caption_clip(clip, "turner")[0]
    assert f"turns {side}" in caption and "walks forward" in caption


def test_walk_turn_around_and_walk_back_in_order():
    clip = concat(walk_part(3.0, 1.2, 0.0), turn_part(1.5, 0.0, 180.0), walk_part(3.0, 1.2, 180.0))
    words = caption_clip(clip, "there_and_back")[0]
    assert re.search(r"walks forward, turns around(,| and) then walks back$", words), words


def test_shoulder_sway_of_a_stride_is_no_turn():
    n = int(4 * FPS)
    rot = pose(n)
    rot[:, 0] = axis_quat("z", 30.0 * np.sin(2 * np.pi * np.arange(n) / FPS))  # +-30 degrees at 1 Hz
    analysis = analyse(grounded_clip(rot, np.outer(np.arange(n) / FPS, (1.2, 0.0))))
    assert not analysis.of("turn")
    assert analysis.locomotion().direction == "forward"


# --- posture ---------------------------------------------------------------------------------


def test_crouching_down_and_standing_back_up():
    n = int(2 * FPS)
    bend = np.r_[np.zeros(n), np.linspace(0, 55, n // 2), np.full(2 * n, 55.0), np.linspace(55, 0, n // 2), np.zeros(n)]
    rot = np.concatenate([pose(1, bend=b) for b in bend])
    clip = grounded_clip(rot, np.zeros((len(bend), 2)))
    sig = motion_signals(clip)
    assert sig.pelvis_z[0] > 0.85 and sig.pelvis_z[len(bend) // 2] < 0.7
    assert frame_postures(sig)[len(bend) // 2] == "crouch"
    kinds = [a.kind for a in analyse(clip).actions if a.kind != "move"]
    assert kinds == ["crouchdown", "standup"]
    caption = caption_clip(clip, "croucher")[0]
    assert "crouches down" in caption and caption.index("crouches down") < caption.index("stands back up")


def test_a_chair_sit_is_sitting_not_crouching():
    clip = grounded_clip(pose(int(3 * FPS), sit=True), np.zeros((int(3 * FPS), 2)))
    sig = motion_signals(clip)
    assert 0.35 < sig.pelvis_z[0] < 0.72
    assert set(frame_postures(sig)) == {"sit"}
    assert caption_clip(clip, "sitter")[0].endswith(("sits", "sits on a seat", "stays seated"))


@pytest.mark.parametrize("pitch, word", [(90.0, "face down"), (-90.0, "on the back")])
def test_lying_on_the_floor(pitch, word):
    n = int(3 * FPS)
    rot = pose(n)
    rot[:, 0] = axis_quat("y", pitch)
    clip = grounded_clip(rot, np.zeros((n, 2)))
    sig = motion_signals(clip)
    assert sig.pelvis_z[0] < 0.35 and set(frame_postures(sig)) == {"lie"}
    assert caption_clip(clip, "lying")[0].endswith(f"lies {word} on the ground" if word == "face down" else f"lies {word}")


def test_getting_up_from_the_ground():
    lie, rise, stand = int(2 * FPS), int(1.5 * FPS), int(2 * FPS)
    pitch = np.r_[np.full(lie, -90.0), np.linspace(-90, 0, rise), np.zeros(stand)]
    rot = pose(len(pitch))
    rot[:, 0] = axis_quat("y", pitch)
    clip = grounded_clip(rot, np.zeros((len(pitch), 2)))
    analysis = analyse(clip)
    assert [a.kind for a in analysis.actions if a.kind != "move"] == ["getup"]
    assert analysis.seconds_in("lie") > 1.5
    caption = caption_clip(clip, "riser")[0]
    assert caption.index("lies") < caption.index("gets up from the ground")


def test_falling_down():
    stand, fall, lie = int(2 * FPS), int(0.4 * FPS), int(2 * FPS)
    pitch = np.r_[np.zeros(stand), np.linspace(0, 90, fall), np.full(lie, 90.0)]
    rot = pose(len(pitch))
    rot[:, 0] = axis_quat("y", pitch)
    analysis = analyse(grounded_clip(rot, np.zeros((len(pitch), 2))))
    assert [a.kind for a in analysis.actions if a.kind != "move"] == ["fall"]


# --- jumps and arms --------------------------------------------------------------------------


def test_a_jump_is_both_feet_off_the_floor_with_the_pelvis_rising():
    n, air = int(3 * FPS), int(0.5 * FPS)
    t = np.arange(air) / FPS
    lift = np.zeros(n)
    lift[45:45 + air] = 0.5 * 9.81 * t * (0.5 - t)  # ballistic: 0.5 s in the air, 0.31 m high
    clip = grounded_clip(pose(n), np.zeros((n, 2)), lift=lift)
    analysis = analyse(clip)
    assert [a.kind for a in analysis.of("jump", "flip")] == ["jump"]
    assert "jump" in caption_clip(clip, "jumper")[0] or "leaps" in caption_clip(clip, "jumper")[0]
    # A running stride's short flight is no jump.
    lift[:] = 0
    lift[45:45 + 5] = 0.05
    assert not analyse(grounded_clip(pose(n), np.zeros((n, 2)), lift=lift)).of("jump")


@pytest.mark.parametrize("arms, sides", [("up", {"both"}), ("left-up", {"left"}), ("down", set()), ("out", set())])
def test_hands_raised_above_the_head(arms, sides):
    n = int(3 * FPS)
    rot = pose(n)
    rot[30:60] = pose(30, arms)
    analysis = analyse(grounded_clip(rot, np.zeros((n, 2))))
    assert analysis.raised_hands() == sides
    if arms == "out":  # the T-pose: arms out to the sides, not raised
        assert analysis.of("arms_out")


def test_raising_both_hands_is_captioned():
    n = int(3 * FPS)
    rot = pose(n)
    rot[30:75] = pose(45, "up")
    captions = caption_clip(grounded_clip(rot, np.zeros((n, 2))), "hands_up")
    assert any(w in captions[0] for w in ("raises both hands", "lifts both arms up", "puts both hands up"))


def test_pushing_forward_with_both_hands():
    clip = straight(2.0, (1.0, 0.0), arms="forward")
    assert analyse(clip).of("push") and not analyse(clip).raised_hands()  # straight ahead is not up
    assert not analyse(straight(2.0, arms="forward")).of("push")  # hands out in front, not moving forward
    assert not analyse(straight(2.0, (1.0, 0.0))).of("push")  # walking, arms down


def test_config_is_frozen_and_thresholds_change_decisions():
    cfg = CaptionerConfig()
    with pytest.raises(Exception):
        cfg.still_speed = 1.0  # type: ignore[misc]
    slow = straight(3.0, (0.6, 0.0))
    assert analyse(slow).locomotion().gait == "walk"
    assert analyse(slow, CaptionerConfig(still_speed=0.8, step_speed=0.9)).locomotion() is None
