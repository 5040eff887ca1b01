"""The in-betweening training task: the tracking task's episodes, a keyframe ahead for the student.

Episodes are the tracking task's (:class:`~skill_library.tracking.task.TrackingTask`, whose code
runs unchanged: a clip drawn by failure rate, started at a random frame with probability
``rsi_probability`` (0.8) else at its first frame, the tracking reward logged, terminated when any
body strays ``termination_distance`` (0.5 m) from the reference so the teacher's labels stay
meaningful, truncated at the clip's end). The student's target is the reference frame k control
steps ahead, k drawn uniformly in ``[min_offset, max_offset]`` = [5, 30] at the episode start and
drawn again when the character reaches it (paper: "once the character reaches it, a new target
frame is resampled from the same range"); a keyframe past the clip's end is the clip's last frame.
``keyframe_interval`` > 0 (evaluation) puts the keyframes every that many steps instead.

Observation groups:

* ``proprioception`` (289): ``s_t``;
* ``goal`` (433): the keyframe's pose against the character and the seconds left to it (:func:`.goal.keyframe_goal`);
* ``memory`` (3 x 289): ``H_t``, from a 30-step :class:`~skill_library.text_to_motion.history.StateHistory`,
  filled at the episode start with the clip's own frames before the start (the first frame
  repeated before the clip begins);
* ``privileged`` (K x 576): the tracker's goal, its K future frames, which only the frozen teacher sees.

Each step's info adds ``keyframe_reached`` (bool) and ``keyframe_error``: the mean body position
error (m) against the keyframe, where one was reached this step (0 elsewhere); ``keyframe_time``: the
clip time of the keyframe the step was aimed at (a keyframe held at the clip's end repeats it).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor

from hetskills_runtime.env.batched import BatchedEnv, EnvConfig
from hetskills_runtime.env.task import EpisodeStart, TaskStep
from hetskills_runtime.motion.library import MotionLibrary
from hetskills_runtime.sim.backend import SimReadout
from hetskills_runtime.sim.observations import GOAL_FRAME_DIM, PROPRIO_DIM, proprioception
from skill_library.text_to_motion.history import StateHistory, preceding_frames
from skill_library.tracking.task import TrackingTask, TrackingTaskConfig, restart_references, rows

from .goal import KEYFRAME_GOAL_DIM, keyframe_error, keyframe_goal


@dataclass
class InbetweeningTaskConfig(TrackingTaskConfig):
    min_offset: int = 5  # control steps to the keyframe, drawn uniformly in [min_offset, max_offset]
    max_offset: int = 30
    keyframe_interval: int = 0  # > 0: keyframes every this many steps from the episode start (evaluation)
    history_window: int = 30  # control steps of history kept (1 s)
    history_frames: int = 3  # frames of it the student sees

    def __post_init__(self) -> None:
        if not 1 <= self.min_offset <= self.max_offset:
            raise ValueError(f"need 1 <= min_offset <= max_offset, got {self.min_offset}, {self.max_offset}")


def _proprio(s) -> Tensor:
    return proprioception(s.body_pos, s.body_rot, s.body_vel, s.body_angvel)


class InbetweeningTask(TrackingTask):
    """``InbetweeningTask(library, config)``: the tracking task with a keyframe and a history for the student."""

    cfg: InbetweeningTaskConfig

    def __init__(self, library: MotionLibrary, config: InbetweeningTaskConfig | None = None):
        super().__init__(library, config or InbetweeningTaskConfig())
        self.keys: list = []  # [the keyframe pose of every env]

    def observation_sizes(self) -> dict[str, int]:
        return {"proprioception": PROPRIO_DIM, "goal": KEYFRAME_GOAL_DIM, "memory": self.cfg.history_frames * PROPRIO_DIM,
                "privileged": self.cfg.future_frames * GOAL_FRAME_DIM}

    def bind(self, env: BatchedEnv) -> None:
        super().bind(env)
        n = env.num_envs
        self.history = StateHistory(n, PROPRIO_DIM, self.cfg.history_window, self.cfg.history_frames)
        self.key_time = torch.zeros(n, dtype=torch.float64)  # clip time of each env's keyframe
        self.last_proprio = torch.zeros(n, PROPRIO_DIM)

    # -- keyframes ---------------------------------------------------------------------------
    def _offsets(self, n: int) -> Tensor:
        cfg = self.cfg
        if cfg.keyframe_interval > 0:
            return torch.full((n,), cfg.keyframe_interval, dtype=torch.long)
        return torch.randint(cfg.min_offset, cfg.max_offset + 1, (n,), generator=self.env.generator)

    def _draw_keyframes(self, ids: Tensor, clips: Tensor, times: Tensor) -> None:
        """New keyframes for ``ids`` (on ``clips``, now at clip ``times``): k steps ahead, at most the clip's end."""
        ahead = times + self._offsets(len(ids)).double() * self.env.dt
        self.key_time[ids] = torch.minimum(ahead, self.library.durations[clips].double())
        self.keys = restart_references(self.keys, [self.library.state(clips, self.key_time[ids])], ids, self.env.num_envs)

    def offset(self) -> Tensor:
        """(N,) seconds until each env's keyframe."""
        return (self.key_time - self.env.time).float()

    # -- episodes --------------------------------------------------------------------------
    def start(self, ids: Tensor, options: dict[str, Tensor] | None) -> EpisodeStart:
        start = super().start(ids, options)
        clips = start.episode["clip"]
        window = self.cfg.history_window
        past = self.library.state(*preceding_frames(clips, start.time, window, self.env.dt))
        self.history.fill(ids, _proprio(past).reshape(len(ids), window, PROPRIO_DIM))
        self.last_proprio[ids] = _proprio(rows(self.refs[0], ids))
        self._draw_keyframes(ids, clips, start.time)
        return start

    def observe(self, readout, index: Tensor | None = None) -> dict:
        teacher = super().observe(readout, index)
        state, key = (readout, self.keys[0]) if index is None else (rows(readout, index), rows(self.keys[0], index))
        offset, memory = self.offset(), self.history.sample()
        if index is not None:
            offset, memory = offset[index], memory[index]
        return {"proprioception": teacher["proprioception"], "goal": keyframe_goal(state, key, offset), "memory": memory,
                "privileged": teacher["goal"]}

    # -- stepping ----------------------------------------------------------------------------
    def evaluate(self, r: SimReadout, actions, prev_action) -> TaskStep:
        self.history.push(self.last_proprio)
        self.last_proprio = _proprio(r)
        step = super().evaluate(r, actions, prev_action)
        reached = self.offset() <= 0.5 * self.env.dt
        error = keyframe_error(r.body_pos, self.keys[0].body_pos)
        step.info["keyframe_reached"], step.info["keyframe_error"] = reached, torch.where(reached, error, torch.zeros_like(error))
        step.info["keyframe_time"] = self.key_time.clone()
        ids = reached.nonzero().squeeze(1)
        if len(ids):
            self._draw_keyframes(ids, self.clip[ids], self.env.time[ids])
        return step


def make_inbetweening_env(library: MotionLibrary, env: EnvConfig | None = None, task: InbetweeningTaskConfig | None = None,
                          seed: int = 0) -> BatchedEnv:
    """The batched env running the in-betweening task on ``library``."""
    return BatchedEnv(InbetweeningTask(library, task), env, seed=seed)
