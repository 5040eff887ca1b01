"""Captioner, step 3: frame labels smoothed into runs, plus events: the actions of a clip (see the package doc)."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from ..clip import MotionClip, MotionFrames
from .signals import (
    CaptionerConfig,
    DEFAULT_CONFIG,
    GROUNDED,
    LOWERED,
    MotionSignals,
    SEATED,
    UPRIGHT,
    _TRAVEL,
    _window_bounds,
    _window_half,
    _window_mean,
    direction_name,
    frame_gaits,
    frame_postures,
    motion_signals,
    travel,
)


# --- runs and actions --------------------------------------------------------------------------


@dataclass(frozen=True)
class Action:
    """One thing the clip shows, from ``start`` to ``end`` seconds.

    kind: ``move`` (a posture held, still or travelling: posture, gait, direction), ``turn``
    (side left/right, degrees), ``jump``, ``flip``, ``raise`` (side left/right/both),
    ``arms_out``, ``push``, or a posture change (posture: the new one, side: the old one):
    ``getup``, ``fall``, ``getdown``, ``liedown``, ``sitdown``, ``standup``, ``crouchdown``."""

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
            prev is not None and prev.gait in _TRAVEL and act.gait in _TRAVEL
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
            flipped = bool((sig.trunk_tilt[max(0, s - int(0.2 * fps)):e + int(0.2 * fps)] > cfg.flip_tilt_degrees).any())
            out.append(Action("flip" if flipped else "jump", s / fps, e / fps))
    return out


def raise_actions(sig: MotionSignals, postures: np.ndarray, cfg: CaptionerConfig = DEFAULT_CONFIG) -> list[Action]:
    """Hands held up at head height or above (left, right or both at once), trunk upright."""
    fps = sig.fps
    # Upright and steady on the feet or seated: arms fly up in a fall, and lying down the head
    # is no higher than the hands.
    vz = np.gradient(sig.pelvis_z) * fps
    steady = (sig.trunk_tilt < cfg.bend_tilt_degrees) & np.isin(postures, ("stand", "crouch", "sit", "kneel")) & (np.abs(vz) < 0.5)
    # A hand at face height counts only near the body: arms held out to the sides (the T-pose
    # LAFAN1 takes open with) or straight ahead put the hands at shoulder height too, well away
    # from the shoulder; a hand raised to the face stays within 0.3 m of it.
    near = (np.hypot(sig.hand_out, sig.hand_reach) < cfg.arms_out_distance) | (sig.hand_over_head > 0.0)
    up = (sig.hand_over_head > -cfg.raise_below_head) & near & steady[:, None]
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


def arms_out_actions(sig: MotionSignals, postures: np.ndarray, cfg: CaptionerConfig = DEFAULT_CONFIG) -> list[Action]:
    """Both arms stretched out to the sides at shoulder height (a T-pose), standing."""
    fps = sig.fps
    out_ = (sig.hand_out > cfg.arms_out_distance).all(axis=1) & (np.abs(sig.hand_over_shoulder) < cfg.push_height).all(axis=1)
    out_ &= np.isin(postures, UPRIGHT)
    min_frames = max(1, int(round(cfg.raise_seconds * fps)))
    return [Action("arms_out", s / fps, e / fps) for s, e in _true_runs(out_) if e - s >= min_frames]


def push_actions(sig: MotionSignals, postures: np.ndarray, cfg: CaptionerConfig = DEFAULT_CONFIG) -> list[Action]:
    """Both hands out in front at shoulder height, travelling forward, on the feet (seated, the
    hands reach forward to push off the armrests)."""
    fps = sig.fps
    ahead = (sig.hand_reach > cfg.push_reach).all(axis=1) & (np.abs(sig.hand_over_shoulder) < cfg.push_height).all(axis=1)
    ahead &= np.isin(postures, UPRIGHT)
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
        moving = [a for a in self.of("move") if a.gait in _TRAVEL]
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
    moves = _mark_after_turns(_split_at_turns(moves, turns, cfg), turns, cfg)
    events = (
        turns + jump_actions(sig, cfg) + raise_actions(sig, postures, cfg) + arms_out_actions(sig, postures, cfg)
        + push_actions(sig, postures, cfg) + change_actions(sig, moves, cfg)
    )
    actions = sorted(moves + events, key=lambda a: (a.start, a.kind != "move"))
    return Analysis((sig.num_frames - 1) / sig.fps, actions, sig)


def _mark_after_turns(moves: list[Action], turns: list[Action], cfg: CaptionerConfig) -> list[Action]:
    """A travelling move that starts as a turn ends, after travelling into that turn (standing
    still through the turn or not), follows it: "walks forward, turns around, then walks back"."""
    out = list(moves)
    for i, m in enumerate(out):
        if m.gait not in _TRAVEL or m.after_turn:
            continue
        for t in turns:
            before = [p for p in out[:i] if p.gait in _TRAVEL and t.start - 1.5 <= p.end <= t.start + 0.5]
            if before and m.start - 1.0 <= t.end <= m.start + 0.5:
                out[i] = replace(m, after_turn="around" if abs(t.degrees) >= cfg.turn_around_degrees else "side")
    return out


def _split_at_turns(moves: list[Action], turns: list[Action], cfg: CaptionerConfig) -> list[Action]:
    """Travelling moves cut at the turns inside them; the part after a turn knows it follows one."""
    out = []
    for m in moves:
        pieces = [m]
        if m.gait in _TRAVEL:
            for t in turns:
                last = pieces[-1]
                if last.start + 0.5 < t.start and t.end < last.end - 0.5:
                    kind = "around" if abs(t.degrees) >= cfg.turn_around_degrees else "side"
                    pieces[-1:] = [replace(last, end=t.start), replace(last, start=t.end, after_turn=kind)]
        out.extend(pieces)
    return out


