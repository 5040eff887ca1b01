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

WINDOW_STEPS = 32  # control steps whose references one library query and one alignment prepare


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
    reanchor: float | None = None  # m, see TrackingCondition.reanchor
    aimed_at: MotionState | None = field(default=None, repr=False)  # the reference of the step goal() prepared
    aimed_clip_time: float = 0.0

    def __post_init__(self) -> None:
        self._turn = yaw_quat(self.yaw)  # (n, 4), once per unit
        self._window: MotionState | None = None  # aligned references of the prepared query times (see _prepare)
        self._window_t = 0.0  # the unit time they were prepared at
        self._window_frames = 0  # how many query times they hold

    def reference(self, t: float, k: int) -> MotionState:
        """The aligned (and blended) reference k control steps after unit time ``t``."""
        begin, end = self._aligned_rows(t, k, 1)
        ref = _rows(self._window, begin, end)
        return self.transition.apply(ref, t + k * self.dt) if self.transition is not None else ref

    def references(self, t: float) -> list[MotionState]:
        """``[reference(t, k) for k = 1..K]``."""
        begin, end = self._aligned_rows(t, 1, self.future_frames)
        refs = [_rows(self._window, b, b + len(self.yaw)) for b in range(begin, end, len(self.yaw))]
        if self.transition is not None:
            refs = [self.transition.apply(ref, t + k * self.dt) for k, ref in enumerate(refs, 1)]
        return refs

    def stacked_references(self, t: float) -> MotionState:
        """:meth:`references` as one state, frame k's n rows at (k - 1) * n .. k * n - 1: without a
        transition, views of the prepared references (read-only), no copies."""
        if self.transition is not None:
            refs = self.references(t)
            return MotionState(**{f.name: torch.cat([getattr(r, f.name) for r in refs]) for f in fields(MotionState)})
        begin, end = self._aligned_rows(t, 1, self.future_frames)
        return _rows(self._window, begin, end)

    def reanchor_to(self, root_xy: Tensor, t: float) -> Tensor:
        """Moves the rest of the clip, for the episodes whose reference root is more than ``reanchor`` m (horizontally)
        from their character's ``root_xy`` (n, 2) at unit time ``t``, by that gap (the blend-in's held root with it, so
        the blended reference moves by the whole gap); returns which episodes moved. The reference now is the one the
        last step aimed at (the next step's before the first)."""
        now = self.aimed_at.root_pos if self.aimed_at is not None else self.reference(t, 1).root_pos
        gap = root_xy - now[:, :2]
        moved = gap.norm(dim=-1) > self.reanchor
        if moved.any():
            gap = gap * moved[:, None]
            self.shift = self.shift + gap
            if self.transition is not None:  # its start_root is its own copy (Transition.from_character)
                self.transition.start_root[:, :2] += gap
            self._window = None  # the prepared references are at the old place
        return moved

    def _aligned_rows(self, t: float, first: int, count: int) -> tuple[int, int]:
        """The rows of the prepared references that hold the aligned references ``first .. first + count - 1``
        control steps after unit time ``t``; prepared anew at ``t`` when ``t`` is not whole control steps past
        the time they were prepared at or they do not reach that far."""
        steps = (t - self._window_t) / self.dt
        m = round(steps)
        if self._window is None or abs(steps - m) > 1e-6 or m < 0 or m + first + count - 1 > self._window_frames:
            self._prepare(t, max(WINDOW_STEPS + self.future_frames - 1, first + count - 1))
            m = 0
        n = len(self.yaw)
        return (m + first - 1) * n, (m + first + count - 1) * n

    def _prepare(self, t: float, frames: int) -> None:
        """Aligns the references 1 .. ``frames`` control steps after unit time ``t`` (row (k - 1) * n + e:
        episode e, k steps on), for the steps that follow: one library query and one alignment for many
        steps in place of one per step. The query times go to the library in two groups, those on stored
        frames and the others, as a query of each time alone would read them (a :meth:`MotionLibrary.state`
        call reads stored frames only when all its times lie on one)."""
        n = len(self.yaw)
        times = torch.tensor([self._clip_time(t, k) for k in range(1, frames + 1)], dtype=torch.float64)
        on_frame = self.library.on_stored_frame([self.clip] * frames, times)
        groups = [g for g in (on_frame.nonzero().flatten(), (~on_frame).nonzero().flatten()) if len(g)]
        parts = [self.library.state(torch.full((len(g) * n,), self.clip), times[g].repeat_interleave(n)) for g in groups]
        state = parts[0] if len(parts) == 1 else _in_time_order(parts, groups, n)
        self._window = turn_and_shift(state, self._turn.repeat(frames, 1), self.shift.repeat(frames, 1))
        self._window_t, self._window_frames = t, frames

    def _clip_time(self, t: float, k: int) -> float:
        """Clip time k control steps after unit time ``t`` (clamped to the unit's end)."""
        return min(self.start + t * self.speed + k * self.dt * self.speed, self.end)


def _in_time_order(parts: list[MotionState], groups: list[Tensor], n: int) -> MotionState:
    """One state of the query times' states ``parts`` (blocks of ``n`` rows, one block per time of ``groups``), in time order."""
    order = torch.cat(groups).argsort()
    rows = (order[:, None] * n + torch.arange(n)).flatten()
    merged = {f.name: torch.cat([getattr(p, f.name) for p in parts])[rows] for f in fields(MotionState)}
    return MotionState(**merged)


def _rows(state: MotionState, begin: int, end: int) -> MotionState:
    """Rows ``begin .. end - 1`` of ``state`` (views)."""
    return MotionState(**{f.name: getattr(state, f.name)[begin:end] for f in fields(MotionState)})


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
        schedule = ClipSchedule(library, clip, start, end, cond.speed, yaw, shift, frames, context.dt, reanchor=cond.reanchor)
        if cond.blend_in > 0.0 and context.starts_from_previous and context.program_time > 0.0:
            clip_start = align_reference(first, yaw, shift)
            schedule.transition = Transition.from_character(state.body_pos, state.body_rot, state.body_vel, clip_start, cond.blend_in)
        return schedule

    def goal(self, state, condition: ClipSchedule, t: float) -> dict[str, Tensor]:
        if condition.reanchor is not None:
            condition.reanchor_to(state.body_pos[:, 0, :2], t)
        refs = condition.stacked_references(t)
        condition.aimed_at = _rows(refs, 0, state.body_pos.shape[0])
        condition.aimed_clip_time = condition.start + t * condition.speed + condition.dt * condition.speed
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
