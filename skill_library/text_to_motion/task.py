"""The text-to-motion training task: Motion Intuition Distillation (paper §F^t2m, MID).

An episode follows one captioned clip. The student sees the proprioception, the previous action,
six history frames (``memory``) and the caption's embedding (``goal``), never the reference; the
frozen tracker that labels its states sees the reference future (``privileged``: the K tracking
goal frames). How an episode starts:

- ``rsi`` (p = 0.7): a uniform frame of the target clip, with the clip's own preceding frames as history;
- ``rmi`` (p = 0.2): the terminal frame of another clip, with the end of that clip as history, and the
  target clip from its first frame;
- ``neutral`` (p = ``neutral_probability``, 0 by default; and evaluation's neutral column): the standing
  rest pose, at rest, with that pose repeated as history, and the target clip from its first frame. A
  downstream task or a program's first unit starts there, so a prior that is to walk from a standing
  start has to have been taught it;
- ``first`` (otherwise): the target clip's first frame, the history that frame repeated.

The target clip is turned and moved so that its reference starts where and facing how the
character starts (position and heading), so the teacher's labels are meaningful; its furniture
moves with it. Episodes end early when any body strays ``termination_distance`` from that
reference, and at the clip's end; with ``reanchor_distance`` set (training), a pelvis that drifts that
far first has the rest of the clip re-aligned to it, so that only pose errors and falls end an episode.
The reward is the tracking reward against it (logged; DAgger does not use it).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor

from hetskills_runtime.character import rotations as R
from hetskills_runtime.character.skeleton import NUM_DOFS
from hetskills_runtime.constants import FUTURE_FRAMES, TERMINATION_DISTANCE
from hetskills_runtime.env.task import EpisodeStart, NoEpisodeMemory, TaskStep
from hetskills_runtime.motion.library import MotionLibrary, MotionState
from hetskills_runtime.sim.backend import HumanoidState, SimReadout, reference_to_sim_state
from hetskills_runtime.sim.clip_scene import ClipFurniture
from hetskills_runtime.sim.observations import GOAL_FRAME_DIM, PROPRIO_DIM, proprioception
from skill_library.tracking.goal import align_reference, tracking_goal
from skill_library.tracking.rewards import TrackingRewardConfig
from skill_library.tracking.task import place_furniture, restart_references, rows, tracking_reward_and_errors

from .history import StateHistory, preceding_frames

MODES = ("first", "rsi", "rmi", "neutral")
NEUTRAL = MODES.index("neutral")


@dataclass
class TextToMotionTaskConfig:
    rsi_probability: float = 0.7
    rmi_probability: float = 0.2
    neutral_probability: float = 0.0
    termination_distance: float = TERMINATION_DISTANCE  # m, any body against the aligned reference
    # A neutral start holds its arms out, 0.6-0.8 m from where a clip's hands are: the distance check
    # would end the episode at its first step. It starts after this grace (s) for those episodes.
    neutral_grace_seconds: float = 1.0
    # > 0 (m): when the pelvis strays this far horizontally from the aligned reference, the rest of the clip is
    # re-aligned to where and facing how the character is, instead of the episode ending on the drift. A caption
    # says nothing of the speed or the exact heading, so a walk that runs 0.3 m ahead of its clip is not wrong, and a
    # teacher chasing the clip's old position labels lunges, not walking. Training only (0: off; evaluation keeps
    # the clip where it started). Clips with furniture are never re-aligned (their chair stays put).
    reanchor_distance: float = 0.0
    future_frames: int = FUTURE_FRAMES  # the teacher's K
    history_window: int = 60  # control steps of history kept (2 s)
    history_frames: int = 6  # frames of it the student sees
    init_height_offset: float = 0.01
    end_at_clip_end: bool = True
    reward: TrackingRewardConfig = TrackingRewardConfig()

    def __post_init__(self) -> None:
        shares = {"rsi_probability": self.rsi_probability, "rmi_probability": self.rmi_probability,
                  "neutral_probability": self.neutral_probability}
        for name, p in shares.items():
            if not 0.0 <= p <= 1.0:
                raise ValueError(f"task.{name}: expected a probability in [0, 1], got {p}")
        if sum(shares.values()) > 1.0 + 1e-9:
            raise ValueError(f"task: rsi_probability + rmi_probability + neutral_probability = {sum(shares.values()):g}; "
                             "they share one draw and must add up to at most 1 (the rest start on the first frame)")


@dataclass
class CaptionEmbeddings:
    """Every caption's embedding, grouped by clip: ``vectors[first[c] : first[c] + count[c]]`` are clip c's."""

    vectors: Tensor  # (total captions, 384)
    first: Tensor  # (C,) long
    count: Tensor  # (C,) long

    @classmethod
    def of(cls, captions: list[list[str]], encode) -> "CaptionEmbeddings":
        """``encode(list[str]) -> (n, 384)`` over every clip's captions (each clip needs at least one)."""
        empty = [i for i, c in enumerate(captions) if not c]
        if empty:
            raise ValueError(f"{len(empty)} clip(s) have no caption (e.g. index {empty[0]}); the text-to-motion set needs one each")
        flat = [s for c in captions for s in c]
        count = torch.tensor([len(c) for c in captions])
        return cls(encode(flat).float(), torch.cumsum(count, 0) - count, count)

    def sample(self, clips: Tensor, generator: torch.Generator) -> Tensor:
        pick = (torch.rand(len(clips), generator=generator) * self.count[clips]).long()
        return self.vectors[self.first[clips] + pick]


def neutral_state(n: int, height: float) -> HumanoidState:
    rot = torch.zeros(n, 4)
    rot[:, 0] = 1
    pos = torch.tensor([[0.0, 0.0, height]]).repeat(n, 1)
    zeros = torch.zeros(n, NUM_DOFS)
    return HumanoidState(pos, rot, torch.zeros(n, 3), torch.zeros(n, 3), zeros, zeros.clone())


def alignment(start_root_pos: Tensor, start_root_rot: Tensor, ref: MotionState) -> tuple[Tensor, Tensor]:
    """(yaw (n,), shift (n, 2)) that turn and move ``ref`` so its root starts at the start state's
    position (horizontally) and heading."""
    yaw = R.heading_angle(start_root_rot) - R.heading_angle(ref.root_rot)
    axis = torch.tensor([0.0, 0.0, 1.0]).expand(yaw.shape + (3,))
    turned = R.quat_rotate(R.quat_from_axis_and_angle(axis, yaw), ref.root_pos)
    return yaw, start_root_pos[:, :2] - turned[:, :2]


class TextToMotionTask(NoEpisodeMemory):
    def __init__(self, library: MotionLibrary, captions: CaptionEmbeddings, config: TextToMotionTaskConfig | None = None):
        self.cfg = config or TextToMotionTaskConfig()
        self.library = library
        self.captions = captions
        self.furniture = ClipFurniture([e.scene for e in library.entries])
        self.has_furniture = torch.tensor([bool(e.scene) for e in library.entries], dtype=torch.bool)
        self.refs: list[MotionState] = []

    def observation_sizes(self) -> dict[str, int]:
        return {"proprioception": PROPRIO_DIM, "goal": 2 * self.captions.vectors.shape[1],
                "memory": self.cfg.history_frames * PROPRIO_DIM, "privileged": self.cfg.future_frames * GOAL_FRAME_DIM}

    def scene(self):
        return self.furniture if self.furniture.count else None

    def bind(self, env) -> None:
        self.env = env
        n = env.num_envs
        self.history = StateHistory(n, PROPRIO_DIM, self.cfg.history_window, self.cfg.history_frames)
        self.yaw, self.shift = torch.zeros(n), torch.zeros(n, 2)
        self.text = torch.zeros(n, self.captions.vectors.shape[1])
        self.last_proprio = torch.zeros(n, PROPRIO_DIM)
        self.reanchored = 0  # envs whose clip the last step re-aligned (reanchor_distance)

    # -- episodes --------------------------------------------------------------------------
    def _modes(self, n: int) -> Tensor:
        """0 first, 1 rsi, 2 rmi, 3 neutral per env (index into MODES)."""
        u = torch.rand(n, generator=self.env.generator)
        cfg = self.cfg
        rmi, rsi, neutral = cfg.rmi_probability, cfg.rsi_probability, cfg.neutral_probability
        # One draw, consecutive bands: with neutral_probability 0 its band is empty and the draw is as before.
        return torch.where(u < rmi, 2, torch.where(u < rmi + rsi, 1, torch.where(u < rmi + rsi + neutral, NEUTRAL, 0)))

    def start(self, ids: Tensor, options: dict | None) -> EpisodeStart:
        env, lib, options, n = self.env, self.library, options or {}, len(ids)
        g = env.generator
        clips = torch.as_tensor(options["clip"], dtype=torch.long) if "clip" in options else torch.randint(len(lib), (n,), generator=g)
        if "mode" in options:
            modes = torch.full((n,), MODES.index(options["mode"]), dtype=torch.long)
        else:
            modes = self._modes(n)
        dt = env.dt
        span = (lib.durations[clips] - self.cfg.future_frames * dt).clamp_min(0.0)
        fps = lib.fps[clips].double()
        frame = (torch.rand(n, generator=g, dtype=torch.float64) * span.double() * fps).floor()
        times = torch.where(modes == 1, frame / fps, torch.zeros(n, dtype=torch.float64))
        if "time" in options:
            times = torch.as_tensor(options["time"], dtype=torch.float64)
        # Where the character starts and what history it remembers: the target itself, another clip's end, or standing.
        other = torch.randint(len(lib), (n,), generator=g)
        source_clip = torch.where(modes == 2, other, clips)
        source_time = torch.where(modes == 2, lib.durations[other].double(), times)
        window = self.cfg.history_window
        past = lib.state(*preceding_frames(source_clip, source_time, window, dt))
        frames = proprioception(past.body_pos, past.body_rot, past.body_vel, past.body_angvel).reshape(n, window, PROPRIO_DIM)
        start_ref = lib.state(source_clip, source_time)
        state = reference_to_sim_state(start_ref, self.cfg.init_height_offset)
        state = HumanoidState(*(t.clone() for t in (state.root_pos, state.root_rot, state.root_vel, state.root_angvel,
                                                    state.hinge_pos, state.hinge_vel)))
        neutral = modes == NEUTRAL
        if neutral.any():
            standing = neutral_state(int(neutral.sum()), env.model.standing_height)
            state.assign(neutral, standing)
        now = proprioception(start_ref.body_pos, start_ref.body_rot, start_ref.body_vel, start_ref.body_angvel)
        if neutral.any():
            now[neutral] = standing_proprioception(int(neutral.sum()), env.model.standing_height)
            frames[neutral] = now[neutral][:, None].expand(-1, window, -1)
        first = modes == 0
        if first.any():  # before the first frame there is nothing: that frame, repeated
            frames[first] = now[first][:, None].expand(-1, window, -1)
        target = lib.state(clips, times)
        yaw, shift = alignment(state.root_pos, state.root_rot, target)
        on_target = (modes == 0) | (modes == 1)
        yaw[on_target], shift[on_target] = 0.0, 0.0  # started on the reference itself: no turn, no move
        self.yaw[ids], self.shift[ids] = yaw, shift
        self.history.fill(ids, frames)
        self.last_proprio[ids] = now
        if "caption" in options:  # which of each clip's captions (evaluation); else one drawn per episode
            self.text[ids] = self.captions.vectors[self.captions.first[clips] + torch.as_tensor(options["caption"], dtype=torch.long)]
        else:
            self.text[ids] = self.captions.sample(clips, g)
        self.refs = restart_references(self.refs, self._references(clips, times, yaw, shift), ids, env.num_envs)
        place_furniture(self.furniture, env, ids, clips, self.yaw, self.shift)
        return EpisodeStart(state, state.hinge_pos.clone(), times, {"clip": clips, "mode": modes})

    def _references(self, clips: Tensor, times: Tensor, yaw: Tensor, shift: Tensor) -> list[MotionState]:
        """The aligned target references at ``times + k dt``, k = 0..K, in one library query."""
        steps, dt, n = self.cfg.future_frames + 1, self.env.dt, len(clips)
        both = self.library.state(clips.repeat(steps), torch.cat([times + k * dt for k in range(steps)]))
        both = align_reference(both, yaw.repeat(steps), shift.repeat(steps, 1))
        return [rows(both, slice(k * n, (k + 1) * n)) for k in range(steps)]

    def observe(self, readout, index: Tensor | None = None) -> dict[str, Tensor]:
        state = readout if index is None else rows(readout, index)
        refs = self.refs[1:] if index is None else [rows(r, index) for r in self.refs[1:]]
        teacher = tracking_goal(state, refs)
        if index is None:  # every env's current state: it joins the history at the next step
            self.last_proprio = teacher["proprioception"]
        memory = self.history.sample() if index is None else self.history.sample()[index]
        text = self.text if index is None else self.text[index]
        return {"proprioception": teacher["proprioception"], "goal": torch.cat([text, text], -1), "memory": memory,
                "privileged": teacher["goal"]}


    # -- stepping ----------------------------------------------------------------------------
    def evaluate(self, r: SimReadout, actions: Tensor, prev_action: Tensor) -> TaskStep:
        env = self.env
        self.history.push(self.last_proprio)  # the state the step started from (set by the last full observe)
        self.refs = self._references(env.episode["clip"], env.time, self.yaw, self.shift)
        if self.cfg.reanchor_distance > 0:
            self._reanchor(r)
        reward, terms, worst, mean = tracking_reward_and_errors(self.cfg.reward, r, self.refs[0], actions, prev_action)
        terminated = worst > self.cfg.termination_distance
        if self.cfg.neutral_grace_seconds > 0:
            terminated &= ~((env.episode["mode"] == NEUTRAL) & (env.time < self.cfg.neutral_grace_seconds))
        truncated = env.time >= self.library.durations[env.episode["clip"]] - 1e-6
        if not self.cfg.end_at_clip_end:
            truncated = torch.zeros_like(truncated)
        return TaskStep(reward, terms, terminated, truncated, {"mean_body_error": mean})

    def _reanchor(self, r: SimReadout) -> None:
        """Re-aligns the clip of every env whose pelvis is ``reanchor_distance`` or more from the reference's
        (horizontally) to the character's pelvis and heading now; counts them in ``self.reanchored``."""
        env = self.env
        clips = env.episode["clip"]
        drift = (r.body_pos[:, 0, :2] - self.refs[0].root_pos[:, :2]).norm(dim=-1)
        ids = torch.nonzero((drift >= self.cfg.reanchor_distance) & ~self.has_furniture[clips]).flatten()
        self.reanchored = len(ids)
        if not len(ids):
            return
        raw = self.library.state(clips[ids], env.time[ids])
        self.yaw[ids], self.shift[ids] = alignment(r.body_pos[ids, 0], r.body_rot[ids, 0], raw)
        fresh = self._references(clips[ids], env.time[ids], self.yaw[ids], self.shift[ids])
        self.refs = restart_references(self.refs, fresh, ids, env.num_envs)


def standing_proprioception(n: int, height: float) -> Tensor:
    """(n, 289) proprioception of the neutral standing pose, at rest: every body unrotated (the rest pose
    of zero hinge angles), no velocity, the pelvis at ``height``."""
    pos = torch.zeros(n, 24, 3)
    pos[:, 0, 2] = height
    rot = torch.zeros(n, 24, 4)
    rot[..., 0] = 1
    return proprioception(pos, rot, torch.zeros(n, 24, 3), torch.zeros(n, 24, 3))
