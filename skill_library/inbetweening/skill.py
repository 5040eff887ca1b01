"""The in-betweening skill as the runtime sees it: units reach keyframe poses at their time offsets.

``begin`` resolves the unit's keyframes into target poses at unit times: keyframe i is the frame
at ``time`` of its library clip, due ``offset_1 + .. + offset_i`` seconds after the unit starts. By
default the keyframes are turned and moved as a group so that the first one's root sits at the
character's root, facing its heading (the text-to-motion task's
:func:`~skill_library.text_to_motion.task.alignment`); a keyframe with ``position`` and/or
``heading`` is placed there instead (what it leaves out, as the group would place it). It also
starts the history the encoder remembers: the character's current state repeated (the executor
keeps no state history across units).

``goal`` gives the proprioception, the next keyframe still ahead (its pose against the character
and the seconds left to it, :func:`.goal.keyframe_goal`) and the three history frames. ``status``
(after the step that ``goal`` prepared): ``schedule_complete`` once the last keyframe's time is
reached; ``lost`` when, at a keyframe's time, the mean body error against it exceeds the paper's
0.5 m. A ``file`` source is refused: the executor reads library clips only (as for tracking).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import torch
from torch import Tensor, nn

from hetskills_runtime.character import rotations as R
from hetskills_runtime.constants import FAILURE_DISTANCE
from hetskills_runtime.motion.library import MotionState
from hetskills_runtime.program.models import InbetweeningUnit
from hetskills_runtime.sim.observations import PROPRIO_DIM, proprioception
from hetskills_runtime.skills import Skill, UnitContext, UnitStatus
from skill_library.text_to_motion.history import StateHistory
from skill_library.text_to_motion.task import alignment
from skill_library.tracking.goal import align_reference, yaw_quat

from .encoder import InbetweeningEncoder, InbetweeningEncoderConfig
from .goal import keyframe_error, keyframe_goal


@dataclass
class KeyframeSchedule:
    """An in-betweening unit's keyframes, resolved for the episodes it runs in."""

    keys: list[MotionState]  # each keyframe's target pose (n rows, world frame)
    times: list[float]  # unit time each is due at, s (increasing)
    history: StateHistory
    last: Tensor  # (n, 289) the proprioception goal() saw last
    dt: float
    aimed: int = 0  # the keyframe the step goal() prepared aims at
    errors: list[Tensor] = field(default_factory=list)  # (n,) mean body error at each keyframe reached so far

    def next_key(self, t: float) -> int:
        """The first keyframe still ahead at unit time ``t`` (the last one once all are due)."""
        return next((i for i, due in enumerate(self.times) if due - t > 0.5 * self.dt), len(self.times) - 1)


def _placed(pose: MotionState, yaw: Tensor, shift: Tensor, keyframe, n: int) -> MotionState:
    """``pose`` turned and moved by the group's ``yaw``/``shift``, then to the keyframe's own position/heading if it gives them."""
    grouped = align_reference(pose, yaw, shift)
    if keyframe.position is None and keyframe.heading is None:
        return grouped
    root = grouped.root_pos.clone()
    if keyframe.position is not None:
        root[:, :2] = torch.tensor(keyframe.position, dtype=root.dtype)
    heading = R.heading_angle(grouped.root_rot) if keyframe.heading is None else torch.full((n,), float(keyframe.heading))
    own_yaw, own_shift = alignment(root, yaw_quat(heading), pose)
    return align_reference(pose, own_yaw, own_shift)


class InbetweeningSkill(Skill):
    name = "inbetweening"
    unit_model = InbetweeningUnit
    encoder_config = InbetweeningEncoderConfig
    condition = InbetweeningEncoder.condition

    def encoder_class(self) -> type[nn.Module]:
        return InbetweeningEncoder

    def begin(self, unit: InbetweeningUnit, context: UnitContext) -> KeyframeSchedule:
        library, state = context.library, context.state
        n = state.body_pos.shape[0]
        frames = unit.condition.keyframes
        if any(k.clip is None for k in frames):
            raise ValueError("inbetweening keyframes must name library clips; clip files are not supported by the executor")
        poses = [library.state([library.index_of(k.clip)] * n, [k.time] * n) for k in frames]
        yaw, shift = alignment(state.body_pos[:, 0], state.body_rot[:, 0], poses[0])
        keys = [_placed(pose, yaw, shift, k, n) for pose, k in zip(poses, frames)]
        times = torch.cumsum(torch.tensor([k.offset for k in frames], dtype=torch.float64), 0).tolist()
        cfg = context.encoder.config if context.encoder is not None else InbetweeningEncoderConfig()
        now = proprioception(state.body_pos, state.body_rot, state.body_vel, state.body_angvel)
        history = StateHistory(n, PROPRIO_DIM, cfg.history_window, cfg.history_frames)
        history.fill_constant(torch.arange(n), now)
        return KeyframeSchedule(keys, times, history, now, context.dt)

    def goal(self, state, condition: KeyframeSchedule, t: float) -> dict[str, Tensor]:
        now = proprioception(state.body_pos, state.body_rot, state.body_vel, state.body_angvel)
        if t > 0:  # the state of the step before joins the history (as in training)
            condition.history.push(condition.last)
        condition.last = now
        condition.aimed = i = condition.next_key(t)
        offset = torch.full((now.shape[0],), max(condition.times[i] - t, 0.0))
        return {"proprioception": now, "goal": keyframe_goal(state, condition.keys[i], offset), "memory": condition.history.sample()}

    def status(self, state, condition: KeyframeSchedule, t: float) -> UnitStatus:
        n, i, reached_at = state.body_pos.shape[0], condition.aimed, t  # t: the unit time after the step
        lost = torch.zeros(n, dtype=torch.bool)
        if abs(condition.times[i] - reached_at) <= 0.5 * condition.dt:  # this step reached keyframe i's time
            error = keyframe_error(state.body_pos, condition.keys[i].body_pos)
            condition.errors.append(error)
            lost = error > FAILURE_DISTANCE
        done = reached_at >= condition.times[-1] - 0.5 * condition.dt
        return UnitStatus(schedule_complete=torch.full((n,), done), lost=lost,
                          lost_reason=f"off a keyframe (mean body error > {FAILURE_DISTANCE:g} m at its time)",
                          progress=min(reached_at / max(condition.times[-1], condition.dt), 1.0))

    # -- training and evaluation (the runtime CLI reaches them through the registry) ------------
    def evaluation(self):
        """The evaluation module: ``evaluate_inbetweening``, ``policy_from_skills``, ``run_lafan_benchmark``."""
        from . import eval as evaluation

        return evaluation

    def policy_from_skills(self, root=None):
        from .eval import policy_from_skills

        return policy_from_skills(root)

    def training_task(self, library, config=None):
        from .task import InbetweeningTask

        return InbetweeningTask(library, config)
