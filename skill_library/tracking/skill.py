"""The tracking skill as the runtime sees it: units follow a clip of the motion library.

``begin`` resolves a unit's clip, its time range and playback speed, turns and moves the clip
to the character (``align: character``) and sets up the blend-in from a moving character.
``goal`` gives the encoder the proprioception and the K future reference frames; ``status``
says when the clip has played out and when the character has lost it (the mean body error
against the reference above the paper's 0.5 m).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import torch
from torch import Tensor, nn

from hetskills_runtime.character import rotations as R
from hetskills_runtime.constants import FAILURE_DISTANCE, FUTURE_FRAMES
from hetskills_runtime.motion.library import MotionLibrary, MotionState
from hetskills_runtime.program.models import TrackingUnit
from hetskills_runtime.program.transition import Transition
from hetskills_runtime.skills import Skill, UnitContext, UnitStatus

from .encoder import TrackingEncoder, TrackingEncoderConfig
from .goal import align_reference, tracking_goal, yaw_quat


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

    def reference(self, t: float, k: int) -> MotionState:
        """The aligned (and blended) reference k control steps after unit time ``t``."""
        n = len(self.yaw)
        clip_t = self.start + t * self.speed
        ref = align_reference(self.library.state([self.clip] * n, [min(clip_t + k * self.dt * self.speed, self.end)] * n), self.yaw, self.shift)
        return self.transition.apply(ref, t + k * self.dt) if self.transition is not None else ref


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
        refs = [condition.reference(t, k) for k in range(1, condition.future_frames + 1)]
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
