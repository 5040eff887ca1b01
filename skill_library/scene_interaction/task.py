"""The human-scene interaction training task: keyframes on the sit / lie-down clips, furniture in place, PPO reward.

The in-betweening task (:class:`~skill_library.inbetweening.task.InbetweeningTask`, whose code runs
unchanged: a clip drawn by failure rate, RSI with probability 0.8, the next keyframe the reference
frame 5-30 control steps ahead, drawn again once reached, a 30-step history, termination when any
body strays 0.5 m from the reference as in tracking, truncation at the clip's end), run only on
clips that carry furniture (``ClipEntry.scene``: the SAMP chairs and couches, which
:class:`~hetskills_runtime.sim.clip_scene.ClipFurniture` moves to each episode's clip at reset).

The reward is the tracking reward (:func:`~skill_library.tracking.task.tracking_reward_and_errors`,
terms by name) with the paper's HSI terms: gp, gr, jv, jav, smooth, energy; the root-height (``rh``)
and contact-mismatch (``contact``) scales are 0 (the paper: "removes the root-height and contact
mismatch terms"). The ``privileged`` group (the tracker's K-frame goal) is for the critic only.

**The seat in the goal.** ``goal`` is :func:`.goal.scene_goal` (439): the keyframe goal and the
pose of the episode's seat (the clip's first chair's seat top, else its first couch's top,
:func:`.goal.seat_of`) against the character.

**Seat heights.** At each episode start on a chair clip, with probability ``random_seat_probability``
(0.8) the seat height is drawn uniformly in ``seat_height_range`` ([0.40, 0.55] m); the rest keep
the clip's. The clip's chairs are lifted by ``delta`` = drawn - clip seat height (``ClipFurniture.place``'s
``lift``), and every reference query (the tracker's frames, so the reward, termination, start state
and the critic's goal; the keyframes; the history the episode starts with) is raised by
``delta * w(t)``: w = 1 on the clip's seated frames (:func:`~skill_library.tracking.eval._seated_frames`)
and ramps linearly to 0 over ``seat_ramp_seconds`` (0.5 s) before and after them, so standing and
walking frames far from the seat stay as captured (the reference's vertical velocity gets
``delta * dw/dt``). Couch clips keep their heights.

**Seat poses.** A random global yaw or shift of an episode (clip, chair and character together)
changes nothing the policy observes: the proprioception, the keyframe goal and the seat goal are in
the character's heading frame relative to its root (the seat height and the root height are above
the floor, which a yaw or horizontal shift keeps), so a program's chair at any pose already looks
like some clip's; only the chair's height relative to the clip's motion is new, hence the heights.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import torch
from torch import Tensor

from hetskills_runtime.env.batched import BatchedEnv, EnvConfig
from hetskills_runtime.env.task import EpisodeStart
from hetskills_runtime.motion.library import Manifest, MotionLibrary, MotionState
from hetskills_runtime.motion.scene_fit import true_runs
from hetskills_runtime.sim.observations import PROPRIO_DIM
from skill_library.inbetweening.task import InbetweeningTask, InbetweeningTaskConfig, _proprio
from skill_library.tracking.rewards import DEFAULT_SCALES, TrackingRewardConfig
from skill_library.tracking.task import restart_references, rows
from skill_library.text_to_motion.history import preceding_frames

from .goal import SCENE_GOAL_DIM, seat_goal, seat_of

REMOVED_TERMS = ("rh", "contact")  # tracking terms the HSI reward leaves out
HSI_SCALES = {**DEFAULT_SCALES, **{name: 0.0 for name in REMOVED_TERMS}}


def hsi_reward() -> TrackingRewardConfig:
    return TrackingRewardConfig(scales=dict(HSI_SCALES))


@dataclass
class SceneInteractionTaskConfig(InbetweeningTaskConfig):
    reward: TrackingRewardConfig = field(default_factory=hsi_reward)
    seat_height_range: list[float] = field(default_factory=lambda: [0.40, 0.55])  # m, seat top above the floor
    random_seat_probability: float = 0.8  # chair episodes with a drawn seat height (the rest: the clip's)
    seat_ramp_seconds: float = 0.5  # the reference's lift ramps to 0 over this long before / after the seated frames
    # Episodes started seated, shortly before the clip stands up (the end of a seated run with standing after it), up to
    # stand_up_start_seconds before it, instead of a uniform frame: where the sit evaluation's students fail.
    stand_up_start_probability: float = 0.0
    stand_up_start_seconds: float = 1.5

    def __post_init__(self) -> None:
        super().__post_init__()
        if not 0 <= self.stand_up_start_probability <= 1:
            raise ValueError(f"stand_up_start_probability must be in [0, 1], got {self.stand_up_start_probability}")
        if self.stand_up_start_seconds < 0:
            raise ValueError(f"stand_up_start_seconds must be >= 0, got {self.stand_up_start_seconds}")
        low, high = self.seat_height_range
        if not 0 < low <= high:
            raise ValueError(f"seat_height_range must be 0 < low <= high, got {self.seat_height_range}")
        if not 0 <= self.random_seat_probability <= 1:
            raise ValueError(f"random_seat_probability must be in [0, 1], got {self.random_seat_probability}")


def furniture_clips(library: MotionLibrary) -> list[int]:
    """Indices of the clips of ``library`` that carry scene objects (a chair or couch)."""
    return [i for i, e in enumerate(library.entries) if e.scene]


def interaction_library(folder: str | Path, split: str | None = None, contact_window: int = 7,
                        exclude_content: tuple[str, ...] | list[str] = ()) -> MotionLibrary:
    """The clips of the library at ``folder`` (of ``split``) that carry furniture: the SAMP sit / lie-down clips."""
    entries = [e for e in Manifest.read(Path(folder)).clips if e.scene and (split is None or e.split == split)
               and e.tags.get("content") not in set(exclude_content)]
    if not entries:
        raise ValueError(f"{folder}: no clip of split {split} carries furniture (ClipEntry.scene); HSI trains on sit / lie-down clips")
    return MotionLibrary(folder, clip_ids=[e.id for e in entries], contact_window=contact_window)


def seated_weight(seated: np.ndarray, ramp_frames: float) -> np.ndarray:
    """(T,) 1 on the ``seated`` frames, ramping linearly to 0 over ``ramp_frames`` frames before and after them."""
    seated = np.asarray(seated, dtype=bool)
    where = np.flatnonzero(seated)
    if not len(where):
        return np.zeros(len(seated))
    frames = np.arange(len(seated))
    k = np.clip(np.searchsorted(where, frames), 1, len(where)) - 1
    nearest = np.minimum(np.abs(frames - where[k]), np.abs(frames - where[np.minimum(k + 1, len(where) - 1)]))
    return np.clip(1.0 - nearest / max(ramp_frames, 1e-9), 0.0, 1.0)


def stand_up_frames(seated: np.ndarray) -> list[int]:
    """The frames at which a clip stands up: the first frame after each run of ``seated`` frames that is not the clip's end."""
    seated = np.asarray(seated, dtype=bool)
    return [end for _, end in true_runs(seated) if end < len(seated)]


def lifted(state: MotionState, dz: Tensor, dz_rate: Tensor | None = None) -> MotionState:
    """``state`` raised by ``dz`` (B,) m, its vertical velocity by ``dz_rate`` (B,) m/s."""
    body = state.body_pos.clone()
    body[..., 2] += dz.to(body)[:, None]
    vel = state.body_vel
    if dz_rate is not None:
        vel = vel.clone()
        vel[..., 2] += dz_rate.to(vel)[:, None]
    return replace(state, root_pos=body[:, 0].clone(), body_pos=body, body_vel=vel)


class SceneInteractionTask(InbetweeningTask):
    """``SceneInteractionTask(library, config)``: in-betweening keyframes on furniture clips, the seat in the goal,
    drawn seat heights, the HSI reward."""

    cfg: SceneInteractionTaskConfig

    def __init__(self, library: MotionLibrary, config: SceneInteractionTaskConfig | None = None):
        from skill_library.tracking.eval import _seated_frames

        if not furniture_clips(library):
            raise ValueError("the human-scene interaction task needs clips with furniture (ClipEntry.scene: a chair or couch)")
        super().__init__(library, config or SceneInteractionTaskConfig())
        seats = [seat_of(e.scene) or (0.0, 0.0, 0.0, 0.0) for e in library.entries]
        self.clip_seats = torch.tensor(seats, dtype=torch.float32)  # (C, 4) x, y, surface height, yaw
        masks = [_seated_frames(library, c) for c in range(len(library))]
        self.chair_clip = torch.tensor([any(o.get("kind") == "chair" for o in e.scene) and m is not None and bool(np.any(m))
                                        for e, m in zip(library.entries, masks)])
        frames = int(library.num_frames.max())
        table = np.zeros((len(library), frames + 1))  # w per clip frame (padded: 0)
        for c, m in enumerate(masks):
            if m is not None and self.chair_clip[c]:
                table[c, :len(m)] = seated_weight(m, self.cfg.seat_ramp_seconds * float(library.fps[c]))
        self.weights = torch.from_numpy(table)
        self.stand_ups = [stand_up_frames(m) if m is not None and self.chair_clip[c] else [] for c, m in enumerate(masks)]
        self._starting: Tensor | None = None

    def observation_sizes(self) -> dict[str, int]:
        return {**super().observation_sizes(), "goal": SCENE_GOAL_DIM}

    def bind(self, env: BatchedEnv) -> None:
        super().bind(env)
        self.seat_delta = torch.zeros(env.num_envs)  # m: each env's chairs (and seated reference) raised this much
        self.seat = torch.zeros(env.num_envs, 4)  # each env's seat: x, y, surface height, yaw (world)

    # -- seat heights --------------------------------------------------------------------------
    def seat_weight(self, clips: Tensor, times: Tensor) -> tuple[Tensor, Tensor]:
        """(w, dw/dt) of ``clips`` at clip ``times``: the share of the seat lift the reference takes there."""
        fps = self.library.fps[clips].double()
        last = (self.library.durations[clips].double() * fps).round().long()
        at = (times.double() * fps).clamp_min(0.0)
        f0 = torch.minimum(at.floor().long(), last)
        f1 = torch.minimum(f0 + 1, last)
        a = (at - f0.double()).clamp(0.0, 1.0)
        w0, w1 = self.weights[clips, f0], self.weights[clips, f1]
        return (w0 * (1 - a) + w1 * a).float(), ((w1 - w0) * fps).float()

    def _lift(self, state: MotionState, clips: Tensor, times: Tensor, delta: Tensor) -> MotionState:
        if not bool((delta != 0).any()):
            return state
        w, rate = self.seat_weight(clips, times)
        return lifted(state, delta * w, delta * rate)

    def _draw_seats(self, ids: Tensor, clips: Tensor, options: dict | None) -> None:
        cfg, n = self.cfg, len(ids)
        base = self.clip_seats[clips]
        low, high = cfg.seat_height_range
        drawn = low + (high - low) * torch.rand(n, generator=self.env.generator)
        chosen = torch.rand(n, generator=self.env.generator) < cfg.random_seat_probability
        if options is not None and "seat_height" in options:  # forced (NaN: the clip's)
            drawn = torch.as_tensor(options["seat_height"], dtype=torch.float32)
            chosen = ~torch.isnan(drawn)
        delta = torch.where(chosen & self.chair_clip[clips], drawn - base[:, 2], torch.zeros(n))
        self.seat_delta[ids] = delta
        self.seat[ids] = base + torch.stack([torch.zeros(n), torch.zeros(n), delta, torch.zeros(n)], -1)

    def _start_times(self, clips: Tensor) -> Tensor:
        times = super()._start_times(clips)
        cfg, gen = self.cfg, self.env.generator
        if cfg.stand_up_start_probability <= 0:  # no draws: the episodes of a run without it stay as they were
            return times
        n = len(clips)
        chosen = torch.rand(n, generator=gen) < cfg.stand_up_start_probability
        which, back = torch.rand(n, generator=gen, dtype=torch.float64), torch.rand(n, generator=gen, dtype=torch.float64)
        for k in chosen.nonzero().flatten().tolist():
            ends = self.stand_ups[int(clips[k])]
            if ends:
                fps = float(self.library.fps[clips[k]])
                end = ends[min(int(which[k] * len(ends)), len(ends) - 1)]
                times[k] = max(end - math.floor(float(back[k]) * cfg.stand_up_start_seconds * fps), 0) / fps
        return times

    def _references(self, clips: Tensor, times: Tensor) -> list[MotionState]:
        refs = super()._references(clips, times)
        delta = self.seat_delta if self._starting is None else self.seat_delta[self._starting]
        return [self._lift(r, clips, times + k * self.env.dt, delta) for k, r in enumerate(refs)]

    def _draw_keyframes(self, ids: Tensor, clips: Tensor, times: Tensor) -> None:
        super()._draw_keyframes(ids, clips, times)
        key = self._lift(rows(self.keys[0], ids), clips, self.key_time[ids], self.seat_delta[ids])
        self.keys = restart_references(self.keys, [key], ids, self.env.num_envs)

    # -- episodes --------------------------------------------------------------------------
    def start(self, ids: Tensor, options: dict[str, Tensor] | None) -> EpisodeStart:
        options = options or {}
        if "clip" not in options:  # drawn here so that the seat is known before the references are built
            options = {**options, "clip": self.sampler.sample(len(ids))}
        clips = torch.as_tensor(options["clip"], dtype=torch.long)
        self._draw_seats(ids, clips, options)
        self._starting = ids
        try:
            start = super().start(ids, {k: v for k, v in options.items() if k != "seat_height"})
        finally:
            self._starting = None
        delta = self.seat_delta[ids]
        if bool((delta != 0).any()):  # the history the episode starts with, raised as its reference is
            window = self.cfg.history_window
            many, times = preceding_frames(clips, start.time, window, self.env.dt)
            past = self._lift(self.library.state(many, times), many, times, delta.repeat_interleave(window))
            self.history.fill(ids, _proprio(past).reshape(len(ids), window, PROPRIO_DIM))
        placed = self.env.episode["clip"].clone() if "clip" in self.env.episode else torch.zeros(self.env.num_envs, dtype=torch.long)
        placed[ids] = clips
        if self.furniture.count:
            self.furniture.place(self.env.sim, placed, lift=self.seat_delta)
        return start

    def observe(self, readout, index: Tensor | None = None) -> dict:
        obs = super().observe(readout, index)
        state, seat = (readout, self.seat) if index is None else (rows(readout, index), self.seat[index])
        obs["goal"] = torch.cat([obs["goal"], seat_goal(state.body_pos[:, 0], state.body_rot[:, 0], seat).to(obs["goal"])], -1)
        return obs


def make_scene_interaction_env(library: MotionLibrary, env: EnvConfig | None = None, task: SceneInteractionTaskConfig | None = None,
                               seed: int = 0) -> BatchedEnv:
    """The batched env running the HSI task on ``library`` (its furniture in the world)."""
    return BatchedEnv(SceneInteractionTask(library, task), env, seed=seed)
