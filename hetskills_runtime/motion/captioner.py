"""Captions read off a clip's motion: what a clip or a segment shows, in a few short sentences.

The starter datasets come with labels (``captions.py`` turns them into text); LAFAN1 takes and
the SAMP clips do not, and a take's theme ("fallAndGetUp", "multipleActions") does not say what
one of its 10 s segments shows. This module describes a clip from its kinematics only:

1. **Signals** (:func:`motion_signals`): per-frame pelvis path and height, the facing direction
   (the shoulder line), trunk tilt, thigh pitch, sole, knee and hand heights.
2. **Frame labels**: a posture per frame (stand, bend, crouch, kneel, sit, sit on the ground, on
   all fours, lie), a gait (still, step, walk, run) and a direction of travel relative to the
   facing (forward, backward, left, right and the diagonals).
3. **Actions** (:func:`analyse`): the labels smoothed into runs of at least
   ``min_action_seconds``, plus events: turns, jumps and flips, posture changes (gets up, falls,
   sits down, stands up ...), hands raised above the head, pushing.
4. **Captions** (:func:`caption_clip`): the most salient actions in time order, as 2-4 sentences
   ("a person walks forward, turns around, then walks back"), worded deterministically per clip
   id (as :func:`..captions.make_captions` does).

Every threshold is in :class:`CaptionerConfig` with the reason for its value. Directions are
relative to the body (the humanoid faces +x in its own frame); the world frame of a capture
means nothing here. ``scripts/check_captioner.py`` measures agreement with the Bandai Namco and
DeepMimic labels.
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass, replace

import numpy as np
import torch

from ..character.skeleton import body_index
from .clip import MotionClip, MotionFrames, derive
from .foot import foot_sole_heights

# Bump when the captions of an unchanged clip can change (the build re-captions older entries).
CAPTIONER_VERSION = 1


@dataclass(frozen=True)
class CaptionerConfig:
    # --- time scales ---------------------------------------------------------------------------
    # Speed and direction are displacements over a centred window of one gait cycle (a walking
    # stride takes about 1 s), so the sway within a stride cancels out.
    window_seconds: float = 1.0
    # An action (a posture, a gait, a direction) shorter than this is merged into its neighbour:
    # shorter spans are transitions or noise, and too short to name in a caption.
    min_action_seconds: float = 1.0
    # ... except at either end of a clip, where a posture held this long is where the motion goes
    # to (or comes from): a get-up clip may end as soon as the person stands.
    edge_action_seconds: float = 0.3
    # A crouch, kneel or sit run no longer than this between two other postures is a transition
    # (the way down or up), not an action of its own.
    transition_seconds: float = 2.5

    # --- locomotion ----------------------------------------------------------------------------
    # Below this pelvis speed the person stands (or lies) in place: Bandai Namco's gestures sway
    # the pelvis by at most 0.05 m/s, its slowest walks move at 0.5 m/s.
    still_speed: float = 0.25
    # Between still_speed and this, a few slow steps rather than a walk.
    step_speed: float = 0.5
    # A run: fast, or with flight phases. Bandai Namco's fastest walks reach 2.1 m/s (angry) and
    # never leave the floor with both feet; its slowest runs move at 1.3 m/s but have flight.
    run_speed: float = 2.5
    # ... the share of a window's frames with both soles off the floor that makes it a run (runs:
    # 14-63% of the frames; walks: none).
    run_flight_share: float = 0.08
    # ... and the least speed of a run told by its flight (hopping in place is not running).
    run_flight_min_speed: float = 1.0
    # A sole higher than this is off the floor (contacts in clip.py use 5 cm with a speed test).
    flight_sole_height: float = 0.03
    # Travel within this angle of the facing is forward (backward within 180 - this): Bandai
    # Namco's straight walks and runs stay within 9 degrees, its walk-left/right clips (the
    # actor walks sideways with the shoulders half turned) start at 21 degrees.
    forward_degrees: float = 15.0
    # Travel between forward_degrees and this is diagonal ("forward and to the left"); beyond it
    # and up to 180 - this it is sideways.
    diagonal_degrees: float = 65.0

    # --- turning -------------------------------------------------------------------------------
    # Facing turning faster than this (averaged over window_seconds) is a turn in progress; a
    # straight walk sways the shoulders by less, averaged over a stride.
    turn_rate_degrees: float = 25.0
    # A turn of at least this much is named: Bandai Namco's walk-turn clips turn 77-109 degrees,
    # its straight walks drift by at most 30.
    turn_min_degrees: float = 45.0
    # ... this much is "turns around" ...
    turn_around_degrees: float = 135.0
    # ... and this much "spins around".
    spin_degrees: float = 300.0

    # --- posture -------------------------------------------------------------------------------
    # The SMPL humanoid's pelvis stands 0.93 m high; below this it crouches (a stealthy walk is
    # 0.78 m, a deep crouch 0.5-0.6 m).
    crouch_pelvis_height: float = 0.72
    # Trunk (pelvis to neck) tilt from vertical above which the body lies along the floor.
    lying_tilt_degrees: float = 60.0
    # ... above which an upright body bends forward (a bow).
    bend_tilt_degrees: float = 40.0
    # Pelvis below this with the trunk up: sitting on the floor (a chair sit puts the pelvis
    # joint 0.55-0.6 m high, sitting on the floor 0.1-0.3 m).
    ground_pelvis_height: float = 0.4
    # A knee lower than this rests on the floor (kneeling); the knee joint sits ~6 cm above it.
    knee_floor_height: float = 0.15
    # A hand lower than this rests on the floor (on all fours).
    hand_floor_height: float = 0.2
    # Sitting: both thighs within this many degrees of horizontal, the pelvis between
    # sit_pelvis_min and crouch_pelvis_height ...
    sit_thigh_degrees: float = 30.0
    sit_pelvis_min: float = 0.35
    # ... and the feet out in front: the ankles' midpoint this far from the pelvis, horizontally
    # (SAMP's seated frames: 0.25-0.75 m; LAFAN1's crouches keep the feet under the pelvis,
    # 95% of their frames under 0.31 m).
    sit_feet_ahead: float = 0.3
    # On all fours rather than lying: the hands on the floor with the chest this high.
    all_fours_chest_height: float = 0.3
    # A hand lower than this touches the floor (the hand joint sits 3-4 cm above the palm); a
    # jump needs both hands above it.
    hand_touch_height: float = 0.1
    # A lying body whose pelvis is below this lies on the floor; higher, on something (a bed).
    floor_lying_pelvis_height: float = 0.35
    # The pelvis dropping faster than this on the way down is a fall (getting down is slower).
    fall_speed: float = 1.0

    # --- jumps ---------------------------------------------------------------------------------
    # Both feet off the floor for at least this long, with the pelvis well above the floor ...
    # (a running stride's flight lasts 0.1-0.27 s; DeepMimic's jump 0.4 s).
    jump_air_seconds: float = 0.3
    # ... this long when running fast (a bounding stride of Bandai Namco's runs flies 0.3 s) ...
    running_jump_air_seconds: float = 0.45
    # ... and no longer than this (a lying body can hold its feet up for seconds).
    jump_max_air_seconds: float = 1.5
    # ... rising at least this much over the take-off (runs rise by at most 0.08 m).
    jump_rise: float = 0.1
    # ... with the pelvis above this all along (no body lying on the floor).
    jump_pelvis_height: float = 0.5

    # --- arms ----------------------------------------------------------------------------------
    # A hand raised: above the head joint less this (Bandai Namco's feminine style raises the hand
    # only to face height, 0.11-0.14 m under the head joint; pointing the way reaches 0.29 under).
    raise_below_head: float = 0.15
    # ... held at least this long, with the trunk within bend_tilt_degrees of vertical; dips
    # shorter than raise_gap_seconds (a wave's downswing) do not end it.
    raise_seconds: float = 0.3
    raise_gap_seconds: float = 0.3
    # Pushing: both hands this far ahead of their shoulders along the facing ...
    push_reach: float = 0.3
    # ... within this of shoulder height ...
    push_height: float = 0.25
    # ... for at least this long, the hands travelling forward by push_travel metres meanwhile.
    push_seconds: float = 0.3
    push_travel: float = 0.15

    # --- captions ------------------------------------------------------------------------------
    # Clauses per caption: a 10 s segment rarely shows more than four things worth naming, and
    # longer sentences read as lists.
    max_clauses: int = 4
    # Standing still counts this fraction of its duration towards a clause's salience: it is
    # named only when nothing else happens for long.
    still_salience: float = 0.3


DEFAULT_CONFIG = CaptionerConfig()

_SUBJECTS = ("a person", "someone", "the person", "a man", "a woman", "a character")

# Posture groups: standing upright, lowered (still on the feet), seated, down on the ground.
UPRIGHT = ("stand", "bend")
LOWERED = ("crouch",)
SEATED = ("sit",)
GROUNDED = ("kneel", "sit_ground", "all_fours", "lie")


def _idx(*names: str) -> list[int]:
    return [body_index(n) for n in names]


@dataclass
class MotionSignals:
    """Per-frame quantities (T frames) the captioner decides from; numpy, metres, degrees."""

    fps: float
    pelvis_xy: np.ndarray  # (T, 2)
    pelvis_z: np.ndarray  # (T,)
    facing: np.ndarray  # (T,) radians, unwrapped: yaw of the shoulder line's forward normal
    trunk_tilt: np.ndarray  # (T,) degrees between pelvis->neck and vertical
    thigh_pitch: np.ndarray  # (T, 2) degrees above horizontal of hip->knee (L, R); -90 standing
    shin_tilt: np.ndarray  # (T, 2) degrees of knee->ankle from vertical
    knee_z: np.ndarray  # (T, 2)
    sole_z: np.ndarray  # (T, 2) lowest sole point of each foot
    hand_z: np.ndarray  # (T, 2)
    hand_over_head: np.ndarray  # (T, 2) hand height less head height
    hand_over_shoulder: np.ndarray  # (T, 2)
    hand_reach: np.ndarray  # (T, 2) hand ahead of its shoulder along the facing
    hand_along_facing: np.ndarray  # (T, 2) world hand position along the facing direction
    feet_ahead: np.ndarray  # (T,) horizontal distance from the pelvis to the ankles' midpoint
    chest_z: np.ndarray  # (T,)
    front_z: np.ndarray  # (T,) up component of the chest's forward axis: -1 face down, +1 face up

    @property
    def num_frames(self) -> int:
        return len(self.pelvis_z)


def _angle_from_vertical(v: np.ndarray) -> np.ndarray:
    return np.degrees(np.arccos(np.clip(v[..., 2] / np.maximum(np.linalg.norm(v, axis=-1), 1e-9), -1.0, 1.0)))


def facing_angle(body_pos: np.ndarray) -> np.ndarray:
    """(T,) unwrapped yaw of the body's forward direction: the horizontal normal of the shoulder
    line (left shoulder minus right points left; forward is that turned by -90 degrees).

    The shoulders, not the pelvis: walking sideways, Bandai Namco's actors turn the hips towards
    the way they walk but keep the shoulders square to the front."""
    left, right = _idx("L_Shoulder", "R_Shoulder")
    across = body_pos[:, left, :2] - body_pos[:, right, :2]
    yaw = np.arctan2(-across[:, 0], across[:, 1])
    # A shoulder line that stands nearly vertical (lying on the side) has no horizontal normal:
    # the pelvis line takes over there.
    lh, rh = _idx("L_Hip", "R_Hip")
    hips = body_pos[:, lh, :2] - body_pos[:, rh, :2]
    weak = np.linalg.norm(across, axis=-1) < 0.1
    yaw = np.where(weak, np.arctan2(-hips[:, 0], hips[:, 1]), yaw)
    return np.unwrap(yaw)


def motion_signals(clip: MotionClip | MotionFrames) -> MotionSignals:
    frames = derive(clip) if isinstance(clip, MotionClip) else clip
    pos = frames.body_pos.astype(np.float64)
    soles = foot_sole_heights(torch.from_numpy(pos), torch.from_numpy(frames.body_rot.astype(np.float64))).numpy()
    pelvis, chest, neck, head = _idx("Pelvis", "Chest", "Neck", "Head")
    hips, knees, ankles = _idx("L_Hip", "R_Hip"), _idx("L_Knee", "R_Knee"), _idx("L_Ankle", "R_Ankle")
    shoulders, hands = _idx("L_Shoulder", "R_Shoulder"), _idx("L_Hand", "R_Hand")
    facing = facing_angle(pos)
    forward = np.stack([np.cos(facing), np.sin(facing)], axis=-1)  # (T, 2)
    thigh = pos[:, knees] - pos[:, hips]
    thigh_pitch = 90.0 - _angle_from_vertical(thigh)
    thigh_pitch = np.where(thigh[..., 2] < 0, -np.abs(thigh_pitch), np.abs(thigh_pitch))
    hand_xy = pos[:, hands, :2]
    return MotionSignals(
        fps=float(frames.fps),
        pelvis_xy=pos[:, pelvis, :2],
        pelvis_z=pos[:, pelvis, 2],
        facing=facing,
        trunk_tilt=_angle_from_vertical(pos[:, neck] - pos[:, pelvis]),
        thigh_pitch=thigh_pitch,
        shin_tilt=_angle_from_vertical(pos[:, knees] - pos[:, ankles]),
        knee_z=pos[:, knees, 2],
        sole_z=soles,
        hand_z=pos[:, hands, 2],
        hand_over_head=pos[:, hands, 2] - pos[:, [head], 2],
        hand_over_shoulder=pos[:, hands, 2] - pos[:, shoulders, 2],
        hand_reach=np.einsum("thc,tc->th", hand_xy - pos[:, shoulders, :2], forward),
        hand_along_facing=np.einsum("thc,tc->th", hand_xy, forward),
        feet_ahead=np.linalg.norm(pos[:, ankles, :2].mean(axis=1) - pos[:, pelvis, :2], axis=1),
        chest_z=pos[:, chest, 2],
        front_z=_forward_axis_z(frames.body_rot[:, chest].astype(np.float64)),
    )


def _forward_axis_z(q: np.ndarray) -> np.ndarray:
    """World z of the body +x axis of wxyz rotations ``q`` (..., 4)."""
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return 2.0 * (x * z - w * y)


# --- frame labels ------------------------------------------------------------------------------


def frame_postures(sig: MotionSignals, cfg: CaptionerConfig = DEFAULT_CONFIG) -> np.ndarray:
    """(T,) posture name per frame: stand, bend, crouch, kneel, sit, sit_ground, all_fours, lie."""
    z, tilt = sig.pelvis_z, sig.trunk_tilt
    hands_down = sig.hand_z.min(axis=1) < cfg.hand_floor_height
    knee_down = sig.knee_z.min(axis=1) < cfg.knee_floor_height
    thighs_flat = (np.abs(sig.thigh_pitch) < cfg.sit_thigh_degrees).all(axis=1)
    out = np.full(len(z), "stand", dtype=object)
    lowered = z < cfg.crouch_pelvis_height
    out[(tilt > cfg.bend_tilt_degrees) & ~lowered] = "bend"
    out[lowered] = "crouch"
    out[lowered & thighs_flat & (sig.feet_ahead > cfg.sit_feet_ahead) & (z >= cfg.sit_pelvis_min)] = "sit"
    out[lowered & knee_down] = "kneel"
    out[z < cfg.ground_pelvis_height] = "sit_ground"
    horizontal = tilt > cfg.lying_tilt_degrees
    out[horizontal & lowered] = "lie"
    out[horizontal & lowered & hands_down & (sig.chest_z > cfg.all_fours_chest_height)] = "all_fours"
    return out


def _window_half(sig: MotionSignals, cfg: CaptionerConfig) -> int:
    return max(1, int(round(cfg.window_seconds * sig.fps / 2)))


def _window_bounds(n: int, half: int) -> tuple[np.ndarray, np.ndarray]:
    t = np.arange(n)
    return np.clip(t - half, 0, n - 1), np.clip(t + half, 0, n - 1)


def travel(sig: MotionSignals, cfg: CaptionerConfig = DEFAULT_CONFIG) -> tuple[np.ndarray, np.ndarray]:
    """(speed m/s, direction relative to the facing in degrees, +left) per frame, from the pelvis
    displacement over a centred window."""
    a, b = _window_bounds(sig.num_frames, _window_half(sig, cfg))
    span = np.maximum(b - a, 1) / sig.fps
    d = sig.pelvis_xy[b] - sig.pelvis_xy[a]
    speed = np.linalg.norm(d, axis=1) / span
    facing = _window_mean(sig.facing, _window_half(sig, cfg))  # the facing unwrapped: a plain mean
    rel = np.degrees(_wrap(np.arctan2(d[:, 1], d[:, 0]) - facing))
    return speed, rel


def _wrap(a: np.ndarray) -> np.ndarray:
    return (a + np.pi) % (2 * np.pi) - np.pi


def _window_mean(x: np.ndarray, half: int) -> np.ndarray:
    c = np.concatenate([[0.0], np.cumsum(x.astype(np.float64))])
    a, b = _window_bounds(len(x), half)
    return (c[b + 1] - c[a]) / (b - a + 1)


def frame_gaits(sig: MotionSignals, speed: np.ndarray, cfg: CaptionerConfig = DEFAULT_CONFIG) -> np.ndarray:
    """(T,) still / step / walk / run per frame."""
    flight = _window_mean((sig.sole_z.min(axis=1) > cfg.flight_sole_height).astype(float), _window_half(sig, cfg))
    out = np.full(len(speed), "walk", dtype=object)
    out[speed < cfg.step_speed] = "step"
    out[speed < cfg.still_speed] = "still"
    out[(speed >= cfg.run_speed) | ((flight >= cfg.run_flight_share) & (speed >= cfg.run_flight_min_speed))] = "run"
    return out


def direction_name(degrees: float, cfg: CaptionerConfig = DEFAULT_CONFIG) -> str:
    """forward, forward-left, left, backward-left, backward (and the right-hand ones) for a travel
    direction relative to the facing (+ is left)."""
    a = abs(degrees)
    side = "left" if degrees > 0 else "right"
    if a <= cfg.forward_degrees:
        return "forward"
    if a >= 180.0 - cfg.forward_degrees:
        return "backward"
    if a <= cfg.diagonal_degrees:
        return f"forward-{side}"
    if a >= 180.0 - cfg.diagonal_degrees:
        return f"backward-{side}"
    return side


# --- runs and actions --------------------------------------------------------------------------


@dataclass(frozen=True)
class Action:
    """One thing the clip shows, from ``start`` to ``end`` seconds.

    kind: ``move`` (a posture held, still or travelling: posture, gait, direction), ``turn``
    (side left/right, degrees), ``jump``, ``flip``, ``raise`` (side left/right/both), ``push``,
    or a posture change: ``getup``, ``fall``, ``getdown``, ``liedown``, ``sitdown``, ``standup``,
    ``crouchdown``."""

    kind: str
    start: float
    end: float
    posture: str = ""
    gait: str = ""
    direction: str = ""
    side: str = ""
    degrees: float = 0.0
    after_turn: str = ""  # a move right after a turn: "around" (walks back) or "side" (keeps going)
    detail: str = ""  # on the ground: prone / supine / raised (lying on something) / roll / crawl / scoot

    @property
    def duration(self) -> float:
        return self.end - self.start


Run = tuple[str, int, int]  # (label, first frame, end frame exclusive)


def runs_of(labels: np.ndarray) -> list[Run]:
    out: list[Run] = []
    start = 0
    for i in range(1, len(labels) + 1):
        if i == len(labels) or labels[i] != labels[start]:
            out.append((labels[start], start, i))
            start = i
    return out


def merge_short_runs(runs: list[Run], min_frames: int, similar=None, edge_frames: int | None = None) -> list[Run]:
    """Runs shorter than ``min_frames`` (``edge_frames`` for the first and the last run) merged
    into a neighbour (the one ``similar`` prefers, else the longer one), shortest first, until
    none is left or one run remains."""
    runs = list(runs)
    edge = min_frames if edge_frames is None else edge_frames
    while len(runs) > 1:
        short = [k for k, (_, a, b) in enumerate(runs) if b - a < (edge if k in (0, len(runs) - 1) else min_frames)]
        if not short:
            break
        k = min(short, key=lambda i: runs[i][2] - runs[i][1])
        label, a, b = runs[k]
        left = runs[k - 1] if k > 0 else None
        right = runs[k + 1] if k + 1 < len(runs) else None

        def score(n):
            if n is None:
                return -1.0
            bonus = 1e6 if similar is not None and similar(label, n[0]) else 0.0
            return bonus + (n[2] - n[1])

        if score(left) >= score(right):
            runs[k - 1] = (left[0], left[1], b)
        else:
            runs[k + 1] = (right[0], a, right[2])
        del runs[k]
        runs = _join_equal(runs)
    return runs


def _join_equal(runs: list[Run]) -> list[Run]:
    out: list[Run] = []
    for r in runs:
        if out and out[-1][0] == r[0]:
            out[-1] = (r[0], out[-1][1], r[2])
        else:
            out.append(r)
    return out


def _majority(labels: np.ndarray, half: int) -> np.ndarray:
    """Each frame's label replaced by the most common label in a centred window (ties: own)."""
    names = sorted(set(labels))
    if len(names) == 1:
        return labels
    counts = np.stack([_window_mean((labels == n).astype(float), half) for n in names], axis=1)
    own = np.array([names.index(x) for x in labels])
    best = counts.argmax(axis=1)
    keep = counts[np.arange(len(labels)), own] >= counts[np.arange(len(labels)), best] - 1e-9
    return np.where(keep, labels, np.array(names, dtype=object)[best])


def _group(posture: str) -> str:
    for name, group in (("upright", UPRIGHT), ("lowered", LOWERED), ("seated", SEATED), ("grounded", GROUNDED)):
        if posture in group:
            return name
    return posture


def _move_label(posture: str, gait: str, direction: str) -> str:
    """A frame's move label "posture|gait|direction"; travelling bent over (a hunched walk, a
    dash leaning forward) is travelling on the feet all the same."""
    if posture in ("stand", "crouch", "bend") and gait != "still":
        return f"{'crouch' if posture == 'crouch' else 'stand'}|{gait}|{direction}"
    moving = "move" if gait != "still" and posture in ("all_fours", "lie", "sit_ground") else "still"
    return f"{posture}|{moving}|"


def _similar(a: str, b: str) -> bool:
    return a.split("|")[0] == b.split("|")[0]


def posture_runs(sig: MotionSignals, postures: np.ndarray, cfg: CaptionerConfig = DEFAULT_CONFIG) -> list[Run]:
    """Posture runs of at least min_action_seconds; short crouch/kneel/sit runs between two other
    postures are absorbed (the way down or up)."""
    fps = sig.fps
    smoothed = _majority(postures, max(1, int(0.25 * fps)))
    runs = merge_short_runs(
        runs_of(smoothed), int(round(cfg.min_action_seconds * fps)), similar=lambda a, b: _group(a) == _group(b),
        edge_frames=int(round(cfg.edge_action_seconds * fps)),
    )
    changed = True
    while changed and len(runs) > 2:
        changed = False
        for k in range(1, len(runs) - 1):
            label, a, b = runs[k]
            if label in ("crouch", "kneel", "sit") and (b - a) / fps <= cfg.transition_seconds and runs[k - 1][0] != runs[k + 1][0]:
                before, after = _group(runs[k - 1][0]), _group(runs[k + 1][0])
                if before != after and {before, after} <= {"upright", "grounded", "seated"}:  # the way up or down
                    runs[k - 1] = (runs[k - 1][0], runs[k - 1][1], a + (b - a) // 2)
                    runs[k + 1] = (runs[k + 1][0], a + (b - a) // 2, runs[k + 1][2])
                    del runs[k]
                    changed = True
                    break
    return _join_equal(runs)


def move_actions(sig: MotionSignals, cfg: CaptionerConfig = DEFAULT_CONFIG) -> list[Action]:
    """The clip as consecutive ``move`` actions: a posture, still or travelling in a direction."""
    fps = sig.fps
    postures = frame_postures(sig, cfg)
    speed, rel = travel(sig, cfg)
    gaits = frame_gaits(sig, speed, cfg)
    out: list[Action] = []
    for posture, a, b in posture_runs(sig, postures, cfg):
        labels = np.array([_move_label(posture, gaits[t], direction_name(rel[t], cfg)) for t in range(a, b)], dtype=object)
        labels = _majority(labels, _window_half(sig, cfg))
        runs = merge_short_runs(runs_of(labels), int(round(cfg.min_action_seconds * fps)), similar=_similar)
        for label, s, e in runs:
            posture_, gait, _ = label.split("|")
            s, e = s + a, e + a
            direction, detail = "", ""
            if gait not in ("still", "move"):
                direction = direction_name(_mean_direction(sig, s, e), cfg)
                gait = _run_gait(gaits[s:e])
            elif posture_ in ("lie", "sit_ground", "all_fours"):
                detail = _ground_detail(sig, s, e, gait, cfg)
            out.append(Action("move", s / fps, (e - 1) / fps if e - s > 1 else e / fps, posture=posture_, gait=gait, direction=direction, detail=detail))
    return _join_travel(sig, _join_moves(out), gaits, cfg)


_SECTORS = ("forward", "forward-left", "left", "backward-left", "backward", "backward-right", "right", "forward-right")


def _neighbours(a: str, b: str) -> bool:
    i, j = _SECTORS.index(a), _SECTORS.index(b)
    return min((i - j) % 8, (j - i) % 8) <= 1


def _join_travel(sig: MotionSignals, moves: list[Action], gaits: np.ndarray, cfg: CaptionerConfig) -> list[Action]:
    """Consecutive travelling moves of one posture whose directions are neighbours (forward and
    forward-left) and whose gaits are alike (a few steps and a walk) are one move: the direction
    and gait then come from the whole span. Keeps "walks forward, then walks diagonally to the
    left, then walks forward" out of the captions of a walk that wavers about 15 degrees."""
    alike = {frozenset({"step", "walk"})}
    out: list[Action] = []
    for act in moves:
        prev = out[-1] if out else None
        if (
            prev is not None and prev.gait in ("step", "walk", "run") and act.gait in ("step", "walk", "run")
            and prev.posture == act.posture and _neighbours(prev.direction, act.direction)
            and (prev.gait == act.gait or frozenset({prev.gait, act.gait}) in alike)
        ):
            s, e = int(round(prev.start * sig.fps)), int(round(act.end * sig.fps)) + 1
            out[-1] = replace(prev, end=act.end, direction=direction_name(_mean_direction(sig, s, e), cfg), gait=_run_gait(gaits[s:e]))
        else:
            out.append(act)
    return out


def _ground_detail(sig: MotionSignals, s: int, e: int, gait: str, cfg: CaptionerConfig) -> str:
    """How a body on the ground lies or moves: face down / on the back / raised (lying on
    something, not the floor); rolling / crawling."""
    front = sig.front_z[s:e]
    if gait == "move":
        if front.max() - front.min() > 1.2 and front.max() > 0.3 and front.min() < -0.3:
            return "roll"  # the chest turned from facing down to facing up, or back
        return "crawl" if np.median(front) < 0.3 else "scoot"
    if float(np.median(sig.pelvis_z[s:e])) > cfg.floor_lying_pelvis_height:
        return "raised"
    median = float(np.median(front))
    return "prone" if median < -0.6 else ("supine" if median > 0.6 else "")


def _mean_direction(sig: MotionSignals, s: int, e: int) -> float:
    """Travel direction over frames [s, e) relative to the facing, weighted by distance."""
    step = np.diff(sig.pelvis_xy[s:e], axis=0)
    if len(step) == 0:
        return 0.0
    facing = 0.5 * (sig.facing[s:e - 1] + sig.facing[s + 1:e])
    ang = np.arctan2(step[:, 1], step[:, 0]) - facing
    w = np.linalg.norm(step, axis=1)
    return float(np.degrees(math.atan2((w * np.sin(ang)).sum(), (w * np.cos(ang)).sum())))


def _run_gait(gaits: np.ndarray) -> str:
    """The gait most frames of a travelling run show (standing frames aside)."""
    moving = [g for g in gaits if g != "still"] or ["step"]
    names, counts = np.unique(np.array(moving, dtype=object), return_counts=True)
    return str(names[counts.argmax()])


def _join_moves(actions: list[Action]) -> list[Action]:
    out: list[Action] = []
    for act in actions:
        prev = out[-1] if out else None
        if prev and (prev.posture, prev.gait, prev.direction, prev.detail) == (act.posture, act.gait, act.direction, act.detail):
            out[-1] = replace(prev, end=act.end)
        else:
            out.append(act)
    return out


def _true_runs(mask: np.ndarray) -> list[tuple[int, int]]:
    return [(a, b) for label, a, b in runs_of(mask) if label]


def turn_actions(sig: MotionSignals, postures: np.ndarray, cfg: CaptionerConfig = DEFAULT_CONFIG) -> list[Action]:
    """Turns of the facing of at least turn_min_degrees while on the feet."""
    fps, half = sig.fps, _window_half(sig, cfg)
    # The facing averaged over a stride: the shoulders of a swaggering walk swing by +-35 degrees
    # at every step, which averages out over the stride but not between two single frames.
    smooth = _window_mean(sig.facing, half)
    a, b = _window_bounds(sig.num_frames, half)
    rate = np.degrees(smooth[b] - smooth[a]) / (np.maximum(b - a, 1) / fps)
    on_feet = np.isin(postures, UPRIGHT + LOWERED)
    out = []
    for sign in (1.0, -1.0):
        turning = (sign * rate > cfg.turn_rate_degrees) & on_feet
        turning = _close_gaps(turning, int(0.3 * fps))
        for s, e in _true_runs(turning):
            degrees = float(np.degrees(smooth[min(e + half, sig.num_frames - 1)] - smooth[max(s - half, 0)]))
            if sign * degrees >= cfg.turn_min_degrees:
                out.append(Action("turn", s / fps, e / fps, side="left" if degrees > 0 else "right", degrees=degrees))
    return sorted(out, key=lambda x: x.start)


def _close_gaps(mask: np.ndarray, gap: int) -> np.ndarray:
    out = mask.copy()
    runs = _true_runs(mask)
    for (_, e), (s, _) in zip(runs, runs[1:]):
        if s - e <= gap:
            out[e:s] = True
    return out


def jump_actions(sig: MotionSignals, cfg: CaptionerConfig = DEFAULT_CONFIG) -> list[Action]:
    """Both feet off the floor for a jump's time, the pelvis rising; a flip when the trunk goes
    upside down meanwhile."""
    fps = sig.fps
    speed, _ = travel(sig, cfg)
    airborne = (sig.sole_z.min(axis=1) > cfg.flight_sole_height) & (sig.pelvis_z > cfg.jump_pelvis_height)
    airborne &= (sig.hand_z.min(axis=1) > cfg.hand_touch_height) & (sig.knee_z.min(axis=1) > cfg.knee_floor_height)
    out = []
    for s, e in _true_runs(airborne):
        seconds = (e - s) / fps
        rise = float(sig.pelvis_z[s:e].max() - sig.pelvis_z[s])
        least = cfg.running_jump_air_seconds if speed[s:e].mean() >= cfg.run_speed else cfg.jump_air_seconds
        if least <= seconds <= cfg.jump_max_air_seconds and rise >= cfg.jump_rise:
            flipped = bool((sig.trunk_tilt[max(0, s - int(0.2 * fps)):e + int(0.2 * fps)] > 120.0).any())
            out.append(Action("flip" if flipped else "jump", s / fps, e / fps))
    return out


def raise_actions(sig: MotionSignals, postures: np.ndarray, cfg: CaptionerConfig = DEFAULT_CONFIG) -> list[Action]:
    """Hands held up at head height or above (left, right or both at once), trunk upright."""
    fps = sig.fps
    # Upright and steady on the feet or seated: arms fly up in a fall, and lying down the head
    # is no higher than the hands.
    vz = np.gradient(sig.pelvis_z) * fps
    steady = (sig.trunk_tilt < cfg.bend_tilt_degrees) & np.isin(postures, ("stand", "crouch", "sit", "kneel")) & (np.abs(vz) < 0.5)
    up = (sig.hand_over_head > -cfg.raise_below_head) & steady[:, None]
    gap = int(round(cfg.raise_gap_seconds * fps))
    up = np.stack([_close_gaps(up[:, 0], gap), _close_gaps(up[:, 1], gap)], axis=1)
    min_frames = max(1, int(round(cfg.raise_seconds * fps)))
    both = [(s, e) for s, e in _true_runs(up.all(axis=1)) if e - s >= min_frames]
    out = [Action("raise", s / fps, e / fps, side="both") for s, e in both]
    covered = np.zeros(sig.num_frames, bool)
    for s, e in both:
        covered[max(0, s - int(0.5 * fps)):e + int(0.5 * fps)] = True
    for k, side in enumerate(("left", "right")):
        for s, e in _true_runs(up[:, k] & ~covered):
            if e - s >= min_frames:
                out.append(Action("raise", s / fps, e / fps, side=side))
    return sorted(out, key=lambda x: x.start)


def push_actions(sig: MotionSignals, cfg: CaptionerConfig = DEFAULT_CONFIG) -> list[Action]:
    """Both hands out in front at shoulder height, travelling forward."""
    fps = sig.fps
    ahead = (sig.hand_reach > cfg.push_reach).all(axis=1) & (np.abs(sig.hand_over_shoulder) < cfg.push_height).all(axis=1)
    ahead &= sig.trunk_tilt < cfg.lying_tilt_degrees
    out = []
    for s, e in _true_runs(ahead):
        travel_m = float((sig.hand_along_facing[e - 1] - sig.hand_along_facing[s]).mean())
        if (e - s) / fps >= cfg.push_seconds and travel_m >= cfg.push_travel:
            out.append(Action("push", s / fps, e / fps))
    return out


def change_actions(sig: MotionSignals, moves: list[Action], cfg: CaptionerConfig = DEFAULT_CONFIG) -> list[Action]:
    """Posture changes between consecutive moves: gets up, falls, gets down, sits down ..."""
    out = []
    for prev, nxt in zip(moves, moves[1:]):
        a, b = _group(prev.posture), _group(nxt.posture)
        t = nxt.start
        kind = None
        if a == "grounded" and b in ("upright", "lowered"):
            kind = "getup"
        elif a in ("upright", "lowered") and b == "grounded":
            kind = "fall" if _drop_speed(sig, prev.end, nxt.start + 0.5) > cfg.fall_speed else ("liedown" if nxt.posture == "lie" else "getdown")
        elif b == "grounded" and nxt.posture == "lie" and prev.posture != "lie":
            kind = "liedown"
        elif a == "seated" and b in ("upright", "lowered"):
            kind = "standup"
        elif b == "seated" and a != "seated":
            kind = "sitdown"
        elif a == "upright" and b == "lowered":
            kind = "crouchdown"
        elif a == "lowered" and b == "upright":
            kind = "standup"
        elif a == "grounded" and b == "seated":
            kind = "getup"
        if kind:
            out.append(Action(kind, max(prev.start, t - 0.5), t + 0.5, posture=nxt.posture, side=prev.posture, detail=prev.detail))
    return out


def _drop_speed(sig: MotionSignals, t0: float, t1: float) -> float:
    """Fastest pelvis descent (m/s, over 0.25 s) between t0 - 1 s and t1."""
    fps = sig.fps
    a, b = max(0, int((t0 - 1.0) * fps)), min(sig.num_frames, int(t1 * fps) + 1)
    k = max(1, int(0.25 * fps))
    z = sig.pelvis_z[a:b]
    if len(z) <= k:
        return 0.0
    return float(((z[:-k] - z[k:]) * fps / k).max())


@dataclass
class Analysis:
    """What a clip shows: its actions in time order, and the signals they come from."""

    duration: float
    actions: list[Action]
    signals: MotionSignals

    def of(self, *kinds: str) -> list[Action]:
        return [a for a in self.actions if a.kind in kinds]

    def locomotion(self) -> Action | None:
        """The travelling move that lasts longest (None: the clip never travels on its feet)."""
        moving = [a for a in self.of("move") if a.gait in ("step", "walk", "run")]
        return max(moving, key=lambda a: a.duration) if moving else None

    def main_turn(self) -> Action | None:
        turns = self.of("turn")
        return max(turns, key=lambda a: abs(a.degrees)) if turns else None

    def raised_hands(self) -> set[str]:
        return {a.side for a in self.of("raise")}

    def seconds_in(self, *postures: str) -> float:
        return sum(a.duration for a in self.of("move") if a.posture in postures)


def analyse(clip: MotionClip | MotionFrames, cfg: CaptionerConfig = DEFAULT_CONFIG) -> Analysis:
    sig = motion_signals(clip)
    postures = frame_postures(sig, cfg)
    moves = move_actions(sig, cfg)
    turns = turn_actions(sig, postures, cfg)
    moves = _split_at_turns(moves, turns, cfg)
    events = turns + jump_actions(sig, cfg) + raise_actions(sig, postures, cfg) + push_actions(sig, cfg) + change_actions(sig, moves, cfg)
    actions = sorted(moves + events, key=lambda a: (a.start, a.kind != "move"))
    return Analysis((sig.num_frames - 1) / sig.fps, actions, sig)


def _split_at_turns(moves: list[Action], turns: list[Action], cfg: CaptionerConfig) -> list[Action]:
    """Travelling moves cut at the turns inside them; the part after a turn knows it follows one."""
    out = []
    for m in moves:
        pieces = [m]
        if m.gait in ("step", "walk", "run"):
            for t in turns:
                last = pieces[-1]
                if last.start + 0.5 < t.start and t.end < last.end - 0.5:
                    kind = "around" if abs(t.degrees) >= cfg.turn_around_degrees else "side"
                    pieces[-1:] = [replace(last, end=t.start), replace(last, start=t.end, after_turn=kind)]
        out.extend(pieces)
    return out


# --- words ---------------------------------------------------------------------------------------

_DIRECTION_WORDS: dict[str, tuple[str, ...]] = {
    "forward": ("forward", "straight ahead", "ahead"),
    "backward": ("backwards", "backwards", "in reverse"),
    "left": ("sideways to the left", "to the left", "sideways to the left"),
    "right": ("sideways to the right", "to the right", "sideways to the right"),
    "forward-left": ("forward and to the left", "diagonally to the left", "ahead and to the left"),
    "forward-right": ("forward and to the right", "diagonally to the right", "ahead and to the right"),
    "backward-left": ("backwards and to the left", "diagonally back to the left", "back and to the left"),
    "backward-right": ("backwards and to the right", "diagonally back to the right", "back and to the right"),
}
_GAIT_VERBS = {"step": ("takes a few steps", "steps", "takes some slow steps"), "walk": ("walks", "walks", "moves"), "run": ("runs", "runs", "jogs")}
_POSTURE_PHRASES: dict[str, tuple[str, ...]] = {
    "stand": ("stands still", "stands in place", "stands"),
    "bend": ("bends forward", "leans forward", "bends over"),
    "crouch": ("crouches", "stays crouched", "squats down low"),
    "kneel": ("kneels", "kneels on the floor", "is on their knees"),
    "sit": ("sits", "sits on a seat", "stays seated"),
    "sit_ground": ("sits on the ground", "sits on the floor", "is sitting on the ground"),
    "all_fours": ("is on all fours", "stays on hands and knees", "kneels on all fours"),
    "lie": ("lies on the ground", "lies on the floor", "lies down on the ground"),
    "lie_raised": ("lies down", "lies stretched out", "reclines"),
    "lie_prone": ("lies face down on the ground", "lies on the stomach", "lies prone on the floor"),
    "lie_supine": ("lies on the back", "lies on the ground face up", "lies on the floor on the back"),
}
_EVENT_PHRASES: dict[str, tuple[str, ...]] = {
    "jump": ("jumps", "jumps up", "leaps"),
    "flip": ("does a flip", "flips over in the air", "does an acrobatic flip"),
    "push": ("pushes forward with both hands", "pushes something with both hands", "shoves forward with both arms"),
    "getup": ("gets up from the ground", "stands up from the floor", "gets back up on their feet"),
    "fall": ("falls down", "falls to the ground", "falls over"),
    "getdown": ("gets down on the ground", "lowers themselves to the floor", "goes down to the ground"),
    "liedown": ("lies down", "lies down on the ground", "lowers themselves to lie down"),
    "sitdown": ("sits down", "takes a seat", "sits down on a seat"),
    "standup": ("stands up", "rises to standing", "stands back up"),
    "crouchdown": ("crouches down", "squats down", "ducks down into a crouch"),
}


def _turn_words(a: Action, cfg: CaptionerConfig) -> tuple[str, ...]:
    deg = abs(a.degrees)
    if deg >= cfg.spin_degrees:
        return ("spins around", "turns a full circle", "spins in place")
    if deg >= cfg.turn_around_degrees:
        return ("turns around", "turns back", "turns around")
    return (f"turns {a.side}", f"turns to the {a.side}", f"turns {a.side}")


def _move_words(a: Action, cfg: CaptionerConfig) -> tuple[str, ...]:
    if a.gait in ("step", "walk", "run"):
        if a.after_turn == "around" and a.direction == "forward":
            back = {"step": "steps back", "walk": "walks back", "run": "runs back"}[a.gait]
            return (back, f"{back} the way they came", back)
        if a.after_turn == "side" and a.direction == "forward":
            keep = {"step": "keeps stepping", "walk": "keeps walking", "run": "keeps running"}[a.gait]
            return (keep, keep.replace("keeps ", "carries on ").replace("stepping", "stepping"), keep)
        dirs = _DIRECTION_WORDS[a.direction]
        verbs = _GAIT_VERBS[a.gait]
        if a.posture == "crouch":
            return tuple(f"moves {d} in a crouch" for d in dirs)
        return tuple(f"{v} {d}" for v, d in zip(verbs, dirs))
    if a.gait == "move":
        if a.posture == "all_fours":
            return ("crawls on all fours", "crawls on hands and knees", "crawls along on all fours")
        return {
            "roll": ("rolls over on the ground", "rolls on the floor", "rolls over"),
            "crawl": ("crawls along the ground", "crawls on the floor", "crawls low along the ground"),
        }.get(a.detail, ("shifts around on the ground", "moves about on the floor", "shuffles along the ground"))
    if a.posture == "lie" and a.detail in ("raised", "prone", "supine"):
        return _POSTURE_PHRASES[f"lie_{a.detail}"]
    if a.posture == "sit_ground" and a.detail == "raised":
        return _POSTURE_PHRASES["sit"]
    return _POSTURE_PHRASES[a.posture]


def _raise_words(a: Action) -> tuple[str, ...]:
    if a.side == "both":
        return ("raises both hands", "lifts both arms up", "puts both hands up")
    return (f"raises the {a.side} hand", f"lifts the {a.side} arm up", f"puts the {a.side} hand up")


def phrases(action: Action, cfg: CaptionerConfig = DEFAULT_CONFIG) -> tuple[str, ...]:
    """Verb phrases (without subject) that can name ``action``."""
    if action.kind == "move":
        return _move_words(action, cfg)
    if action.kind == "turn":
        return _turn_words(action, cfg)
    if action.kind == "raise":
        return _raise_words(action)
    if action.kind == "getup" and action.detail == "raised":  # from a bed or a sofa, not the floor
        return _EVENT_PHRASES["standup"]
    return _EVENT_PHRASES[action.kind]


_EVENT_SALIENCE = {"raise": 6.0, "push": 6.0, "crouchdown": 6.0}


def _salience(a: Action, cfg: CaptionerConfig) -> float:
    if a.kind == "turn":  # a turn while walking matters less than getting up or falling
        return 4.0 + abs(a.degrees) / 90.0
    if a.kind != "move":
        return _EVENT_SALIENCE.get(a.kind, 10.0) + 0.01 * a.duration  # what a caption must not leave out
    if a.gait == "still" and a.posture in ("stand", "bend"):
        return a.duration * cfg.still_salience * (3.0 if a.posture == "bend" else 1.0)
    return a.duration


def clauses(analysis: Analysis, cfg: CaptionerConfig = DEFAULT_CONFIG, limit: int | None = None) -> list[Action]:
    """The actions a caption names: the most salient ``limit`` (default max_clauses), in time order."""
    limit = limit or cfg.max_clauses
    acts = list(analysis.actions)
    # A move right after a posture change it follows from reads better as part of it
    # ("gets up from the ground" says the person then stands).
    acts = [a for a in acts if not (a.kind == "move" and a.gait == "still" and _follows_change(a, acts))]
    if len(acts) > 1:
        rest = [a for a in acts if not (a.kind == "move" and a.gait == "still" and a.posture == "stand")]
        acts = rest or acts
    chosen = sorted(sorted(acts, key=lambda a: -_salience(a, cfg))[:limit], key=lambda a: a.start)
    out: list[Action] = []
    for a in chosen:
        if out and phrases(out[-1], cfg) == phrases(a, cfg):
            continue
        out.append(a)
    return out


def _follows_change(a: Action, acts: list[Action]) -> bool:
    return any(c.kind in ("getup", "standup", "sitdown", "liedown", "fall", "getdown", "crouchdown") and c.posture == a.posture and abs(c.end - 0.5 - a.start) < 0.6 for c in acts) and a.posture in ("stand", "sit", "lie", "crouch")


def _pick(options: tuple[str, ...], key: str) -> str:
    return options[int(hashlib.sha1(key.encode()).hexdigest()[:8], 16) % len(options)]


def _sentence(subject: str, verbs: list[str], key: str) -> str:
    if len(verbs) == 1:
        return f"{subject} {verbs[0]}"
    then = _pick((", then ", " and then ", ", then "), key)
    return f"{subject} {', '.join(verbs[:-1])}{then}{verbs[-1]}"


def caption_analysis(analysis: Analysis, clip_id: str, count: int = 3, cfg: CaptionerConfig = DEFAULT_CONFIG) -> list[str]:
    """``count`` distinct captions (2-4 sensible) for an analysed clip, deterministic per id."""
    full = clauses(analysis, cfg)
    if not full:
        return []
    short = clauses(analysis, cfg, limit=1)
    seed = int(hashlib.sha1(clip_id.encode()).hexdigest()[:8], 16)
    out: list[str] = []
    for k in range(4 * count):
        use = short if (k % 3 == 2 and len(full) > 1) else full
        subject = _SUBJECTS[(seed + k) % len(_SUBJECTS)]
        verbs = [_pick(phrases(a, cfg), f"{clip_id}/{k}/{i}") if k else phrases(a, cfg)[0] for i, a in enumerate(use)]
        text = _sentence(subject, verbs, f"{clip_id}/{k}")
        if text not in out:
            out.append(text)
        if len(out) == count:
            break
    return out


def caption_clip(clip: MotionClip, clip_id: str | None = None, count: int = 3, cfg: CaptionerConfig = DEFAULT_CONFIG) -> list[str]:
    """Captions of what ``clip`` shows (``clip_id`` picks the wording; default the clip's name)."""
    return caption_analysis(analyse(clip, cfg), clip_id or clip.name, count, cfg)
