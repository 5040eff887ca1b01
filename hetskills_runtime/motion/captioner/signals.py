"""Captioner, step 1-2: the configuration, per-frame motion signals and frame labels (see the package doc)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from ...character.skeleton import body_index
from ..clip import MotionClip, MotionFrames, derive
from ..foot import foot_sole_heights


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
    # the pelvis by at most 0.05 m/s, its slowest walks average 0.6 m/s.
    still_speed: float = 0.25
    # Between still_speed and this, a few slow steps rather than a walk.
    step_speed: float = 0.5
    # A run: fast, or with flight phases. Bandai Namco's fastest walks reach 2.1 m/s (angry) and
    # never leave the floor with both feet. Its stylised slow runs (elderly, exhausted, tired:
    # 1.3-2.1 m/s) keep a foot down, like a brisk walk, and are read as walks.
    run_speed: float = 2.5
    # ... the share of a window's frames with both soles off the floor that makes it a run (its
    # other runs and dashes: 14-63% of their moving frames; walks: none).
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
    # its straight walks drift by at most 30 over a clip (and slowly).
    turn_min_degrees: float = 45.0
    # ... this much is "turns around" ...
    turn_around_degrees: float = 135.0
    # ... and this much "spins around".
    spin_degrees: float = 300.0

    # --- posture -------------------------------------------------------------------------------
    # The SMPL humanoid's pelvis stands 0.93 m high; below this it crouches (a stealthy walk is
    # 0.78 m, a deep crouch 0.5-0.6 m).
    crouch_pelvis_height: float = 0.72
    # Trunk (pelvis to neck) tilt from vertical above which the body lies along the floor (lying
    # on the floor: 70-95 degrees; reclining in an armchair: up to 60).
    lying_tilt_degrees: float = 65.0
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
    # A jump during which the trunk tilts past this (upside down) is a flip.
    flip_tilt_degrees: float = 120.0

    # --- arms ----------------------------------------------------------------------------------
    # A hand raised: above the head joint less this (Bandai Namco's feminine style raises the hand
    # only to face height, 0.11-0.14 m under the head joint; pointing the way reaches 0.29 under).
    raise_below_head: float = 0.15
    # ... held at least this long, with the trunk within bend_tilt_degrees of vertical; dips
    # shorter than raise_gap_seconds (a wave's downswing) do not end it.
    raise_seconds: float = 0.3
    raise_gap_seconds: float = 0.3
    # Arms held out to the sides: both hands this far out from their shoulders, at shoulder
    # height (within push_height), for raise_seconds or longer (the T-pose: 0.55-0.6 m). A hand
    # at face height counts as raised only within this distance of its shoulder, horizontally.
    arms_out_distance: float = 0.4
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

_TRAVEL = ("step", "walk", "run")  # the gaits that go somewhere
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
    knee_z: np.ndarray  # (T, 2)
    sole_z: np.ndarray  # (T, 2) lowest sole point of each foot
    hand_z: np.ndarray  # (T, 2)
    hand_over_head: np.ndarray  # (T, 2) hand height less head height
    hand_over_shoulder: np.ndarray  # (T, 2)
    hand_reach: np.ndarray  # (T, 2) hand ahead of its shoulder along the facing
    hand_out: np.ndarray  # (T, 2) hand out to its own side of its shoulder (left hand: to the left)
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
    left_of = np.stack([-forward[:, 1], forward[:, 0]], axis=-1)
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
        knee_z=pos[:, knees, 2],
        sole_z=soles,
        hand_z=pos[:, hands, 2],
        hand_over_head=pos[:, hands, 2] - pos[:, [head], 2],
        hand_over_shoulder=pos[:, hands, 2] - pos[:, shoulders, 2],
        hand_reach=np.einsum("thc,tc->th", hand_xy - pos[:, shoulders, :2], forward),
        hand_out=np.einsum("thc,tc->th", hand_xy - pos[:, shoulders, :2], left_of) * np.array([1.0, -1.0]),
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


