"""The VR tracking skill as the runtime sees it: units follow the head and hands of a library clip.

``begin`` resolves the unit's clip schedule exactly as a tracking unit's (the tracking skill's
:meth:`~skill_library.tracking.skill.TrackingSkill.begin`: time range, playback speed,
``align``; a VR condition has no blend-in) with one future frame. ``goal`` gives the encoder the
proprioception and the sparse goal of the schedule's next reference frame (its Head, L_Hand and
R_Hand alone). ``status``: ``schedule_complete`` when the clip has played out (as tracking);
``lost`` when the mean position error of the three *tracked* bodies exceeds the paper's 0.5 m
(the rest of the body is the skill's own, so its error does not count; the paper's VR failure
criterion). A ``file`` source is a recorded head/hands trajectory (``.npz`` or ``.csv``, read by
:mod:`hetskills_runtime.motion.three_point`, resampled to the control rate):
:func:`~skill_library.vr_tracking.file_schedule.file_schedule` gives a schedule with the same
range, speed and ``align`` (the file's head stands in for the clip's root) and the same ``status``.
"""

from __future__ import annotations

from types import SimpleNamespace

import torch
from torch import Tensor, nn

from hetskills_runtime.constants import FAILURE_DISTANCE
from hetskills_runtime.program.models import VRTrackingUnit
from hetskills_runtime.sim.observations import proprioception
from hetskills_runtime.skills import Skill, UnitContext, UnitStatus
from skill_library.tracking.skill import ClipSchedule, TrackingSkill

from .encoder import VRTrackingEncoder, VRTrackingEncoderConfig
from .file_schedule import FileSchedule, file_schedule
from .goal import TRACKED_BODIES, sparse_goal, tracked_error

_TRACKING = TrackingSkill()


class VRTrackingSkill(Skill):
    name = "vr_tracking"
    unit_model = VRTrackingUnit
    encoder_config = VRTrackingEncoderConfig
    condition = VRTrackingEncoder.condition

    def encoder_class(self) -> type[nn.Module]:
        return VRTrackingEncoder

    def begin(self, unit: VRTrackingUnit, context: UnitContext) -> ClipSchedule | FileSchedule:
        cond = unit.condition
        if cond.file is not None:
            return file_schedule(cond, context)
        if context.library is None or cond.clip not in context.library.ids:
            raise ValueError(f"vr_tracking: clip {cond.clip!r} is not in the program's motion library "
                             "(the compiler loads the clips that tracking units and spawn poses name)")
        # The tracking skill's schedule, one future frame (the encoder config says so), no blend-in, no re-anchoring.
        playback = SimpleNamespace(**dict(cond), blend_in=0.0, reanchor=None)
        return _TRACKING.begin(SimpleNamespace(condition=playback), context)

    def goal(self, state, condition: ClipSchedule | FileSchedule, t: float) -> dict[str, Tensor]:
        ref = condition.reference(t, 1)
        condition.aimed_at, condition.aimed_clip_time = ref, condition.start + (t + condition.dt) * condition.speed
        now = proprioception(state.body_pos, state.body_rot, state.body_vel, state.body_angvel)
        return {"proprioception": now, "goal": sparse_goal(state, ref)}

    def status(self, state, condition: ClipSchedule | FileSchedule, t: float) -> UnitStatus:
        """After the step that :meth:`goal` prepared: the tracking skill's schedule and progress; lost
        when the mean error of the head and hands against their reference exceeds 0.5 m."""
        lost = tracked_error(state.body_pos, condition.aimed_at.body_pos) > FAILURE_DISTANCE
        reason = f"off the {', '.join(TRACKED_BODIES)} targets (mean error > {FAILURE_DISTANCE:g} m)"
        if isinstance(condition, FileSchedule):  # the tracking status reads the whole body, which a file lacks
            played_out = condition.aimed_clip_time >= condition.end - 1e-6
            span = max((condition.end - condition.start) / condition.speed, condition.dt)
            return UnitStatus(schedule_complete=torch.full((len(lost),), played_out), lost=lost, lost_reason=reason,
                              progress=min(t / span, 1.0))
        status = _TRACKING.status(state, condition, t)
        status.lost, status.lost_reason = lost, reason
        return status

    # -- training and evaluation (the runtime CLI reaches them through the registry) ------------
    def evaluation(self):
        """The evaluation module: ``evaluate_vr``, ``policy_from_skills``."""
        from . import eval as evaluation

        return evaluation

    def policy_from_skills(self, root=None):
        from .eval import policy_from_skills

        return policy_from_skills(root)

    def training_task(self, library, config=None):
        from .task import VRTrackingTask

        return VRTrackingTask(library, config)
