"""The motion tracking task: follow reference clips of a motion library in simulation.

One object holds N environments. ``step(actions)`` applies PD targets, computes the
reward against the reference at the new time, ends episodes (early termination when a
body strays more than ``termination_distance`` from its reference, the clip's end, a
fault) and resets finished environments in the same call (reference state
initialisation with probability ``rsi_probability``, else the clip's first frame; clips
drawn by failure rate). Observations are the paper's proprioception, K goal frames and
the previous action.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields

import numpy as np
import torch
from torch import Tensor

from ...character.skeleton import NUM_DOFS, body_index
from ...constants import FUTURE_FRAMES, TERMINATION_DISTANCE
from ...motion.library import MotionLibrary, MotionState
from ..backend import HumanoidState, SimReadout, make_backend
from ..model import SimConfig, SimModel
from .. import fused_kernels
from ..observations import GOAL_FRAME_DIM, PROPRIO_DIM, tracking_features
from .clip_scene import ClipFurniture, CombinedScene
from .sampling import FailureRateSampler
from .tracking_rewards import TERM_NAMES, TrackingRewardConfig, tracking_reward

_FEET = np.array([[body_index(f"{s}_Ankle"), body_index(f"{s}_Toe")] for s in ("L", "R")])  # (foot, body)


@dataclass
class TrackingConfig:
    num_envs: int = 16
    backend: str = "mujoco"
    future_frames: int = FUTURE_FRAMES  # K reference frames in the goal, at 1..K control steps ahead
    rsi_probability: float = 0.8
    termination_distance: float = TERMINATION_DISTANCE  # m, any body
    max_episode_seconds: float = 10.0
    init_height_offset: float = 0.01  # m, lifts the reference start a little off the floor
    # Also put the root offset and root-relative error in ``step``'s info (evaluation; training does not read them).
    error_parts: bool = False
    sim: SimConfig = field(default_factory=SimConfig)
    reward: TrackingRewardConfig = field(default_factory=TrackingRewardConfig)
    seed: int = 0


@dataclass
class TrackingObservation:
    proprio: Tensor  # (N, 289)
    goal: Tensor  # (N, K * 576)
    prev_action: Tensor  # (N, 69)

    def flat(self) -> Tensor:
        return torch.cat([self.proprio, self.goal, self.prev_action], dim=-1)


def observation_dim(future_frames: int) -> int:
    return PROPRIO_DIM + future_frames * GOAL_FRAME_DIM + NUM_DOFS


def tracking_error_parts(body_pos: Tensor, ref_body_pos: Tensor) -> tuple[Tensor, Tensor]:
    """Where a body position error comes from: the root's offset from its reference (N, 3)
    and the mean root-relative body error (N,), the pose with both roots put together."""
    root_offset = body_pos[:, 0] - ref_body_pos[:, 0]
    relative = (body_pos - body_pos[:, :1]) - (ref_body_pos - ref_body_pos[:, :1])
    return root_offset, relative.norm(dim=-1).mean(-1)


def _rows(state, index):
    """The same dataclass (MotionState or SimReadout) restricted to ``index``."""
    return type(state)(**{f.name: getattr(state, f.name)[index] for f in fields(state)})


def _patch(state, index: Tensor, part) -> None:
    for f in fields(state):
        getattr(state, f.name)[index] = getattr(part, f.name)


def reference_to_sim_state(ref: MotionState, height_offset: float = 0.0) -> HumanoidState:
    root_pos = ref.root_pos.clone()
    root_pos[:, 2] += height_offset
    return HumanoidState(root_pos, ref.root_rot, ref.body_vel[:, 0], ref.body_angvel[:, 0], ref.hinge_pos, ref.hinge_vel)


class TrackingTask:
    def __init__(self, library: MotionLibrary, config: TrackingConfig | None = None, scene=None):
        self.cfg = config or TrackingConfig()
        self.library = library
        # The chairs and couches of sitting and lying clips (ClipEntry.scene), moved to each episode's clip at reset.
        self.furniture = ClipFurniture([e.scene for e in library.entries])
        self.model = SimModel(self.cfg.sim, CombinedScene(scene, self.furniture) if self.furniture.count else scene)
        self.num_envs = self.cfg.num_envs
        self.sim = make_backend(self.cfg.backend, self.model, self.num_envs, self.cfg.seed)
        self.dt = self.cfg.sim.control_dt
        self.generator = torch.Generator().manual_seed(self.cfg.seed)
        self.sampler = FailureRateSampler(len(library), self.generator)
        n = self.num_envs
        self.clip = torch.zeros(n, dtype=torch.long)
        self.time = torch.zeros(n, dtype=torch.float64)  # float64: exact frame times over long episodes
        self.elapsed = torch.zeros(n)
        self.prev_action = torch.zeros(n, NUM_DOFS)
        self.readout: SimReadout | None = None
        self.obs_dim = observation_dim(self.cfg.future_frames)

    # -- episode control ----------------------------------------------------------------
    def reset(self, env_ids: Tensor | None = None, clip_ids: Tensor | None = None, times: Tensor | None = None) -> TrackingObservation:
        """Starts new episodes in ``env_ids`` (default all); clips and start times are drawn
        unless given."""
        ids = torch.arange(self.num_envs) if env_ids is None else torch.as_tensor(env_ids, dtype=torch.long)
        if len(ids):
            self._start(ids, clip_ids, times)
        return self.observe()

    def _start(self, ids: Tensor, clip_ids: Tensor | None, times: Tensor | None) -> list[MotionState]:
        """Starts episodes in ``ids``; returns their references at k = 0..K control steps ahead."""
        clips = self.sampler.sample(len(ids)) if clip_ids is None else torch.as_tensor(clip_ids, dtype=torch.long)
        if times is None:
            span = (self.library.durations[clips] - self.cfg.future_frames * self.dt).clamp_min(0.0)
            rsi = torch.rand(len(ids), generator=self.generator) < self.cfg.rsi_probability
            # On the clip's frame grid: with the control rate a multiple of the clip rate, every
            # later reference query also lands on a stored frame (no interpolation).
            fps = self.library.fps[clips].double()
            start_frame = (torch.rand(len(ids), generator=self.generator, dtype=torch.float64) * span.double() * fps).floor()
            times = torch.where(rsi, start_frame / fps, torch.zeros(len(ids), dtype=torch.float64))
        times = torch.as_tensor(times, dtype=torch.float64)
        self.clip[ids], self.time[ids], self.elapsed[ids] = clips, times, 0.0
        refs = self._references(clips, times)
        if self.furniture.count:
            self.furniture.place(self.sim, self.clip)
        self.readout = self.sim.reset(ids, reference_to_sim_state(refs[0], self.cfg.init_height_offset))
        self.prev_action[ids] = refs[0].hinge_pos
        return refs

    def reference(self, ahead: int = 0) -> MotionState:
        return self.library.state(self.clip, self.time + ahead * self.dt)

    def _references(self, clips: Tensor, times: Tensor) -> list[MotionState]:
        """Reference states at ``times + k dt`` for k = 0..K, in one library query."""
        steps = self.cfg.future_frames + 1
        all_times = torch.cat([times + k * self.dt for k in range(steps)])
        both = self.library.state(clips.repeat(steps), all_times)
        n = len(clips)
        return [_rows(both, slice(k * n, (k + 1) * n)) for k in range(steps)]

    def _observation(self, readout, future: list[MotionState], prev_action: Tensor) -> TrackingObservation:
        proprio, goal = tracking_features(readout, future)
        return TrackingObservation(proprio, goal, prev_action.clone())

    def observe(self) -> TrackingObservation:
        return self._observation(self.readout, self._references(self.clip, self.time)[1:], self.prev_action)

    # -- stepping ------------------------------------------------------------------------
    def step(self, actions: Tensor) -> tuple[TrackingObservation, Tensor, Tensor, Tensor, dict]:
        """Returns ``(obs, reward, terminated, truncated, info)``; finished environments are
        already reset in ``obs`` (``info["final_observation"]`` holds the last observation
        of the environments in ``info["done_ids"]``)."""
        self.readout = r = self.sim.step(actions)
        self.time += self.dt
        self.elapsed += self.dt
        refs = self._references(self.clip, self.time)
        ref = refs[0]
        reward, terms, worst_error, mean_error = self._reward(r, ref, actions)
        self.prev_action = actions.detach().clone()
        terminated = (worst_error > self.cfg.termination_distance) | r.faulted
        truncated = ~terminated & (
            (self.time >= self.library.durations[self.clip] - 1e-6) | (self.elapsed >= self.cfg.max_episode_seconds - 1e-6)
        )
        reward = torch.where(r.faulted, torch.zeros_like(reward), reward)
        done = terminated | truncated
        info = {"reward_terms": terms, "faulted": r.faulted.clone(), "mean_body_error": mean_error, "clip": self.clip.clone()}
        if self.cfg.error_parts:
            info["root_offset"], info["root_relative_error"] = tracking_error_parts(r.body_pos, ref.body_pos)
        if done.any():
            ids = done.nonzero().flatten()
            info["final_observation"] = self._observation(_rows(r, ids), [_rows(f, ids) for f in refs[1:]], self.prev_action[ids])
            info["done_ids"] = ids
            self.sampler.update(self.clip[ids], terminated[ids])
            fresh = self._start(ids, None, None)
            for full, part in zip(refs, fresh):
                _patch(full, ids, part)
        return self._observation(self.readout, refs[1:], self.prev_action), reward, terminated, truncated, info

    def _reward(self, r: SimReadout, ref: MotionState, actions: Tensor) -> tuple[Tensor, dict[str, Tensor], Tensor, Tensor]:
        """(reward, weighted terms, largest and mean body position error) of each environment."""
        if fused_kernels.available(r.body_pos, actions):
            stacked, worst, mean = fused_kernels.tracking_reward(self.cfg.reward, r, ref, _FEET, actions, self.prev_action)
            return stacked.sum(0), dict(zip(TERM_NAMES, stacked)), worst, mean
        feet = torch.stack([r.in_contact[:, torch.from_numpy(f)].any(-1) for f in _FEET], -1)
        reward, terms = tracking_reward(self.cfg.reward, r, ref, feet, ref.contacts_smooth, actions, self.prev_action)
        deviation = (r.body_pos - ref.body_pos).norm(dim=-1)
        return reward, terms, deviation.max(-1).values, deviation.mean(-1)

    def close(self) -> None:
        self.sim.close()
