"""The VR tracking training task: the tracking task's episodes, the head and hands for the student.

Episodes are the tracking task's (:class:`~skill_library.tracking.task.TrackingTask`, whose code
runs unchanged): a clip drawn by failure rate (:class:`~hetskills_runtime.env.sampling.FailureRateSampler`),
started at a random frame with probability ``rsi_probability`` (0.8) else at its first frame; the
tracking reward against the reference (logged; DAgger does not use it); terminated when any body
strays ``termination_distance`` (0.5 m) from it (the teacher's labels stay meaningful), truncated
at the clip's end. The observation groups differ:

* ``proprioception`` (289): ``s_t``;
* ``goal`` (72): the sparse target, the next frame's head and hands (:func:`.goal.sparse_goal`);
* ``privileged`` (K x 576): the tracker's goal, its K = ``future_frames`` future frames, which
  only the frozen teacher sees (Distill leaves it out of the student's inputs).

Each step's info adds ``tracked_error``: the mean position error of the head and hands (m).
"""

from __future__ import annotations

from hetskills_runtime.env.batched import BatchedEnv, EnvConfig
from hetskills_runtime.env.task import TaskStep
from hetskills_runtime.motion.library import MotionLibrary
from hetskills_runtime.sim.backend import SimReadout
from hetskills_runtime.sim.observations import GOAL_FRAME_DIM, PROPRIO_DIM
from skill_library.tracking.task import TrackingTask, TrackingTaskConfig, rows

from .goal import SPARSE_GOAL_DIM, sparse_goal, tracked_error

VRTrackingTaskConfig = TrackingTaskConfig  # the same episodes, reward and termination; future_frames is the teacher's K


class VRTrackingTask(TrackingTask):
    """``VRTrackingTask(library, config)``: the tracking task with the VR observation groups."""

    def observation_sizes(self) -> dict[str, int]:
        return {"proprioception": PROPRIO_DIM, "goal": SPARSE_GOAL_DIM, "privileged": self.cfg.future_frames * GOAL_FRAME_DIM}

    def observe(self, readout, index=None) -> dict:
        teacher = super().observe(readout, index)
        state, target = (readout, self.refs[1]) if index is None else (rows(readout, index), rows(self.refs[1], index))
        return {"proprioception": teacher["proprioception"], "goal": sparse_goal(state, target), "privileged": teacher["goal"]}

    def evaluate(self, r: SimReadout, actions, prev_action) -> TaskStep:
        step = super().evaluate(r, actions, prev_action)
        step.info["tracked_error"] = tracked_error(r.body_pos, self.refs[0].body_pos)
        return step


def make_vr_env(library: MotionLibrary, env: EnvConfig | None = None, task: VRTrackingTaskConfig | None = None, seed: int = 0) -> BatchedEnv:
    """The batched env running the VR tracking task on ``library``."""
    return BatchedEnv(VRTrackingTask(library, task), env, seed=seed)
