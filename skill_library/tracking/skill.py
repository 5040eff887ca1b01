"""The tracking skill as the runtime sees it: units follow a clip of the motion library.

``begin`` resolves a unit's clip, its time range and playback speed, turns and moves the clip
to the character (``align: character``) and sets up the blend-in from a moving character.
``goal`` gives the encoder the proprioception and the K future reference frames; ``status``
says when the clip has played out and when the character has lost it (the mean body error
against the reference above the paper's 0.5 m).
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields

import torch
from torch import Tensor, nn

from hetskills_runtime.character import rotations as R
from hetskills_runtime.constants import FAILURE_DISTANCE, FUTURE_FRAMES
from hetskills_runtime.motion.library import MotionLibrary, MotionState
from hetskills_runtime.program.models import TrackingUnit
from hetskills_runtime.program.transition import Transition
from hetskills_runtime.skills import Skill, UnitContext, UnitStatus

from .encoder import TrackingEncoder, TrackingEncoderConfig
from .goal import align_reference, tracking_goal, turn_and_shift, yaw_quat


@dataclass
class ClipSchedule:
    """A tracking unit's reference, resolved for the episodes it runs in."""

    library: MotionLibrary
    clip: int
    start: float  # clip time at unit time 0, s
    end: float  # clip time the unit stops at, s
    speed: float
    yaw: Tensor  # (n,) turn of the clip about Z
    shift: Tensor  # (n, 2) horizontal move of the clip
    future_frames: int
    dt: float
    transition: Transition | None = None
    aimed_at: MotionState | None = field(default=None, repr=False)  # the reference of the step goal() prepared
    aimed_clip_time: float = 0.0

    def __post_init__(self) -> None:
        # The turn and the move of the clip, once per unit, for the K future frames' rows (k-major: row (k - 1) * n + e).
        n = len(self.yaw)
        self._turn = yaw_quat(self.yaw).repeat(self.future_frames, 1)
        self._shift = self.shift.repeat(self.future_frames, 1)
        self._clips = torch.full((n * self.future_frames,), self.clip, dtype=torch.long)
        frames_per_step = self.speed * self.dt * float(self.library.fps[self.clip])
        self._whole_frames_apart = frames_per_step >= 1.0 - 1e-9 and abs(frames_per_step - round(frames_per_step)) < 1e-9

    def reference(self, t: float, k: int) -> MotionState:
        """The aligned (and blended) reference k control steps after unit time ``t``."""
        n = len(self.yaw)
        ref = turn_and_shift(self.library.state([self.clip] * n, [self._clip_time(t, k)] * n), self._turn[:n], self._shift[:n])
        return self.transition.apply(ref, t + k * self.dt) if self.transition is not None else ref

    def references(self, t: float) -> list[MotionState]:
        """``[reference(t, k) for k = 1..K]``; one library query and one alignment for all K frames where
        :meth:`_one_query_per_step` allows, else one query per frame."""
        n, frames = len(self.yaw), self.future_frames
        if self._one_query_per_step(t):
            times = torch.tensor([self._clip_time(t, k) for k in range(1, frames + 1)], dtype=torch.float64).repeat_interleave(n)
            refs = _row_blocks(turn_and_shift(self.library.state(self._clips, times), self._turn, self._shift), n)
        else:
            refs = [turn_and_shift(self.library.state([self.clip] * n, [self._clip_time(t, k)] * n), self._turn[:n], self._shift[:n])
                    for k in range(1, frames + 1)]
        if self.transition is not None:
            refs = [self.transition.apply(ref, t + k * self.dt) for k, ref in enumerate(refs, 1)]
        return refs

    def _one_query_per_step(self, t: float) -> bool:
        """Whether one library query of the K frames gives each frame's own query: a query returns
        stored frames only when all its times lie on one, else interpolates them all
        (:meth:`MotionLibrary.state`), so the K times must lie on stored frames alike: whole frames
        apart, none of them held at the unit's end unless all are."""
        if not self._whole_frames_apart:
            return False
        last = self.start + t * self.speed + self.future_frames * self.dt * self.speed
        first = self.start + t * self.speed + self.dt * self.speed
        return last <= self.end or first >= self.end

    def _clip_time(self, t: float, k: int) -> float:
        """Clip time k control steps after unit time ``t`` (clamped to the unit's end)."""
        return min(self.start + t * self.speed + k * self.dt * self.speed, self.end)


def _row_blocks(state: MotionState, n: int) -> list[MotionState]:
    """``state`` cut into blocks of ``n`` rows (views)."""
    names = [f.name for f in fields(state)]
    return [MotionState(**{name: getattr(state, name)[b : b + n] for name in names}) for b in range(0, state.body_pos.shape[0], n)]


class TrackingSkill(Skill):
    name = "tracking"
    unit_model = TrackingUnit
    encoder_config = TrackingEncoderConfig
    condition = TrackingEncoder.condition

    def encoder_class(self) -> type[nn.Module]:
        return TrackingEncoder

    def begin(self, unit: TrackingUnit, context: UnitContext) -> ClipSchedule:
        library = context.library
        cond = unit.condition
        clip = library.index_of(cond.clip)
        duration = float(library.durations[clip])
        start, end = cond.start, min(cond.end or duration, duration)
        state = context.state
        n = state.body_pos.shape[0]
        first = library.state([clip] * n, [start] * n)
        if cond.align == "character":
            yaw = R.heading_angle(state.body_rot[:, 0]) - R.heading_angle(first.root_rot)
            turned = R.quat_rotate(yaw_quat(yaw), first.root_pos)
            shift = state.body_pos[:, 0, :2] - turned[:, :2]
        else:
            yaw, shift = torch.zeros(n), torch.zeros(n, 2)
        frames = context.encoder.config.future_frames if context.encoder is not None else FUTURE_FRAMES
        schedule = ClipSchedule(library, clip, start, end, cond.speed, yaw, shift, frames, context.dt)
        if cond.blend_in > 0.0 and context.starts_from_previous and context.program_time > 0.0:
            clip_start = align_reference(first, yaw, shift)
            schedule.transition = Transition.from_character(state.body_pos, state.body_rot, state.body_vel, clip_start, cond.blend_in)
        return schedule

    def goal(self, state, condition: ClipSchedule, t: float) -> dict[str, Tensor]:
        refs = condition.references(t)
        condition.aimed_at, condition.aimed_clip_time = refs[0], condition.start + t * condition.speed + condition.dt * condition.speed
        return tracking_goal(state, refs)

    def status(self, state, condition: ClipSchedule, t: float) -> UnitStatus:
        """After the step that :meth:`goal` prepared: lost when the mean body error to its reference exceeds 0.5 m."""
        ref = condition.aimed_at
        n = state.body_pos.shape[0]
        error = (state.body_pos - ref.body_pos).norm(dim=-1).mean(-1)
        played_out = condition.aimed_clip_time >= condition.end - 1e-6
        span = max((condition.end - condition.start) / condition.speed, condition.dt)
        return UnitStatus(
            schedule_complete=torch.full((n,), played_out), lost=error > FAILURE_DISTANCE,
            lost_reason=f"off reference (mean body error > {FAILURE_DISTANCE:g} m)", progress=min(t / span, 1.0),
        )

    # -- training and evaluation (the runtime CLI reaches them through the registry) ------------
    def evaluation(self):
        """The evaluation module: ``evaluate_tracking``, ``track_clip``, ``GROUP_KEYS``."""
        from . import eval as evaluation

        return evaluation

    def policy_from_checkpoint(self, path):
        from .policy import policy_from_checkpoint

        return policy_from_checkpoint(path)

    def policy_from_skills(self, root=None):
        from .policy import policy_from_skills

        return policy_from_skills(root)

    def training_task(self, library, config=None):
        from .task import TrackingTask

        return TrackingTask(library, config)
