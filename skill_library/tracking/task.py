"""The tracking task: follow reference clips of a motion library (training and evaluation).

Episodes start on a clip drawn by failure rate (or the one asked for), at a random frame with
probability ``rsi_probability`` (reference state initialisation), else at its first frame.
The reward is the named terms of :mod:`.rewards` against the reference at the new time; an
episode ends early when any body strays more than ``termination_distance`` from its reference,
and is truncated at the clip's end. The goal is the K future reference frames.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields

import numpy as np
import torch
from torch import Tensor

from hetskills_runtime.character.skeleton import body_index
from hetskills_runtime.constants import FUTURE_FRAMES, TERMINATION_DISTANCE
from hetskills_runtime.env.batched import BatchedEnv, EnvConfig
from hetskills_runtime.env.sampling import FailureRateSampler
from hetskills_runtime.env.task import EpisodeStart, TaskStep
from hetskills_runtime.motion.library import MotionLibrary, MotionState
from hetskills_runtime.sim import fused_kernels
from hetskills_runtime.sim.backend import SimReadout, reference_to_sim_state
from hetskills_runtime.sim.clip_scene import ClipFurniture
from hetskills_runtime.sim.observations import GOAL_FRAME_DIM, PROPRIO_DIM

from . import fused_reward
from .goal import tracking_goal
from .rewards import TERM_NAMES, TrackingRewardConfig, tracking_reward

_FEET = np.array([[body_index(f"{s}_Ankle"), body_index(f"{s}_Toe")] for s in ("L", "R")])  # (foot, body)


@dataclass
class TrackingTaskConfig:
    future_frames: int = FUTURE_FRAMES  # K reference frames in the goal, at 1..K control steps ahead
    rsi_probability: float = 0.8
    termination_distance: float = TERMINATION_DISTANCE  # m, any body
    init_height_offset: float = 0.01  # m, lifts the reference start a little off the floor
    # Also put the root offset and root-relative error in the step's info (evaluation; training does not read them).
    error_parts: bool = False
    # This share of the draws spread evenly over the library's datasets (uniformly within each), the rest by
    # failure rate: keeps the clips it already tracks practised while the failing ones dominate (0: off).
    dataset_share: float = 0.0
    # This share of the draws goes to the clips whose tags.content is in focus_content (by failure rate among
    # them), e.g. [sit] for a fine-tune that practises sitting on the library's chairs (0 or []: off).
    focus_content: list[str] = field(default_factory=list)
    focus_share: float = 0.0
    end_at_clip_end: bool = True  # truncate at the clip's last frame (False: keep stepping, e.g. to record one clip)
    reward: TrackingRewardConfig = field(default_factory=TrackingRewardConfig)


def tracking_error_parts(body_pos: Tensor, ref_body_pos: Tensor) -> tuple[Tensor, Tensor]:
    """Where a body position error comes from: the root's offset from its reference (N, 3)
    and the mean root-relative body error (N,), the pose with both roots put together."""
    root_offset = body_pos[:, 0] - ref_body_pos[:, 0]
    relative = (body_pos - body_pos[:, :1]) - (ref_body_pos - ref_body_pos[:, :1])
    return root_offset, relative.norm(dim=-1).mean(-1)


def rows(state, index):
    """The same dataclass (MotionState or SimReadout) restricted to ``index``."""
    return type(state)(**{f.name: getattr(state, f.name)[index] for f in fields(state)})


def _patch(state, index: Tensor, part) -> None:
    for f in fields(state):
        getattr(state, f.name)[index] = getattr(part, f.name)


def restart_references(refs: list, fresh: list, ids: Tensor, num_envs: int) -> list:
    """The cached references (k = 0..K, every env) with rows ``ids`` replaced by ``fresh`` (a new episode's)."""
    if not refs:
        refs = [rows(r, torch.zeros(num_envs, dtype=torch.long)) for r in fresh]
    for full, part in zip(refs, fresh):
        _patch(full, ids, part)
    return refs


def place_furniture(furniture: ClipFurniture, env, ids: Tensor, clips: Tensor, yaw: Tensor | None = None, shift: Tensor | None = None) -> None:
    """Every env's furniture where its clip has it, ``ids`` now on ``clips`` (turned and moved by ``yaw``/``shift``)."""
    if not furniture.count:
        return
    placed = env.episode["clip"].clone() if "clip" in env.episode else torch.zeros(env.num_envs, dtype=torch.long)
    placed[ids] = clips
    furniture.place(env.sim, placed, yaw, shift)


class TrackingTask:
    def __init__(self, library: MotionLibrary, config: TrackingTaskConfig | None = None):
        self.cfg = config or TrackingTaskConfig()
        self.library = library
        # The chairs and couches of sitting and lying clips (ClipEntry.scene), moved to each episode's clip at reset.
        self.furniture = ClipFurniture([e.scene for e in library.entries])
        self.sampler: FailureRateSampler | None = None
        self.refs: list[MotionState] = []  # the references at the env's time + k dt, k = 0..K

    def observation_sizes(self) -> dict[str, int]:
        return {"proprioception": PROPRIO_DIM, "goal": self.cfg.future_frames * GOAL_FRAME_DIM}

    def scene(self):
        return self.furniture if self.furniture.count else None

    def bind(self, env: BatchedEnv) -> None:
        self.env = env
        datasets = sorted({e.dataset for e in self.library.entries})
        groups = torch.tensor([datasets.index(e.dataset) for e in self.library.entries])
        focus = None
        if self.cfg.focus_share > 0:
            focus = torch.tensor([e.tags.get("content") in self.cfg.focus_content for e in self.library.entries])
            if not bool(focus.any()):
                raise ValueError(f"task.focus_content {self.cfg.focus_content}: no clip of the library "
                                 f"({self.library.folder}, {len(self.library)} clips) has that tags.content")
        self.sampler = FailureRateSampler(len(self.library), env.generator, groups=groups, group_share=self.cfg.dataset_share,
                                          focus=focus, focus_share=self.cfg.focus_share)

    @property
    def clip(self) -> Tensor:
        return self.env.episode["clip"]

    # -- episodes --------------------------------------------------------------------------
    def start(self, ids: Tensor, options: dict[str, Tensor] | None) -> EpisodeStart:
        env, options = self.env, options or {}
        clips = self.sampler.sample(len(ids)) if "clip" not in options else torch.as_tensor(options["clip"], dtype=torch.long)
        times = options.get("time")
        times = self._start_times(clips) if times is None else torch.as_tensor(times, dtype=torch.float64)
        fresh = self._references(clips, times)
        self.refs = restart_references(self.refs, fresh, ids, env.num_envs)
        place_furniture(self.furniture, env, ids, clips)
        return EpisodeStart(reference_to_sim_state(fresh[0], self.cfg.init_height_offset), fresh[0].hinge_pos, times, {"clip": clips})

    def reference(self, ahead: int = 0) -> MotionState:
        return self.library.state(self.clip, self.env.time + ahead * self.env.dt)

    def _start_times(self, clips: Tensor) -> Tensor:
        """(n,) float64 s: reference state init, a uniform frame of each clip with probability ``rsi_probability``, else 0."""
        env = self.env
        span = (self.library.durations[clips] - self.cfg.future_frames * env.dt).clamp_min(0.0)
        rsi = torch.rand(len(clips), generator=env.generator) < self.cfg.rsi_probability
        # On the clip's frame grid: with the control rate a multiple of the clip rate, every
        # later reference query also lands on a stored frame (no interpolation).
        fps = self.library.fps[clips].double()
        start_frame = (torch.rand(len(clips), generator=env.generator, dtype=torch.float64) * span.double() * fps).floor()
        return torch.where(rsi, start_frame / fps, torch.zeros(len(clips), dtype=torch.float64))

    def _references(self, clips: Tensor, times: Tensor) -> list[MotionState]:
        """Reference states at ``times + k dt`` for k = 0..K, in one library query."""
        steps = self.cfg.future_frames + 1
        all_times = torch.cat([times + k * self.env.dt for k in range(steps)])
        both = self.library.state(clips.repeat(steps), all_times)
        n = len(clips)
        return [rows(both, slice(k * n, (k + 1) * n)) for k in range(steps)]

    def observe(self, readout, index: Tensor | None = None) -> dict[str, Tensor]:
        if index is None:
            return tracking_goal(readout, self.refs[1:])
        return tracking_goal(rows(readout, index), [rows(f, index) for f in self.refs[1:]])

    def end(self, episode: dict[str, Tensor], terminated: Tensor) -> None:
        self.sampler.update(episode["clip"], terminated)

    def state_dict(self) -> dict:
        return {"sampler": self.sampler.state_dict()}

    def load_state_dict(self, state: dict) -> None:
        self.sampler.load_state_dict(state["sampler"])

    # -- stepping ----------------------------------------------------------------------------
    def evaluate(self, r: SimReadout, actions: Tensor, prev_action: Tensor) -> TaskStep:
        env = self.env
        self.refs = self._references(self.clip, env.time)
        ref = self.refs[0]
        reward, terms, worst_error, mean_error = tracking_reward_and_errors(self.cfg.reward, r, ref, actions, prev_action)
        terminated = worst_error > self.cfg.termination_distance
        truncated = env.time >= self.library.durations[self.clip] - 1e-6
        if not self.cfg.end_at_clip_end:
            truncated = torch.zeros_like(truncated)
        info = {"mean_body_error": mean_error}
        if self.cfg.error_parts:
            info["root_offset"], info["root_relative_error"] = tracking_error_parts(r.body_pos, ref.body_pos)
        return TaskStep(reward, terms, terminated, truncated, info)



def tracking_reward_and_errors(cfg: TrackingRewardConfig, r: SimReadout, ref: MotionState, actions: Tensor, prev_action: Tensor):
    """(reward, weighted terms, largest and mean body position error) of each environment against ``ref``:
    the fused CPU kernel where it applies, else the torch terms of :mod:`.rewards`."""
    if fused_kernels.available(r.body_pos, actions):
        stacked, worst, mean = fused_reward.tracking_reward(cfg, r, ref, _FEET, actions, prev_action)
        return stacked.sum(0), dict(zip(TERM_NAMES, stacked)), worst, mean
    feet = torch.stack([r.in_contact[:, torch.from_numpy(f)].any(-1) for f in _FEET], -1)
    reward, terms = tracking_reward(cfg, r, ref, feet, ref.contacts_smooth, actions, prev_action)
    deviation = (r.body_pos - ref.body_pos).norm(dim=-1)
    return reward, terms, deviation.max(-1).values, deviation.mean(-1)


def make_tracking_env(library: MotionLibrary, env: EnvConfig | None = None, task: TrackingTaskConfig | None = None,
                      scene=None, seed: int = 0) -> BatchedEnv:
    """The batched env running the tracking task on ``library``."""
    return BatchedEnv(TrackingTask(library, task), env, scene, seed=seed)
