"""A VR tracking unit's reference from a recorded head/hands file (``condition.file``).

:class:`FileSchedule` presents what :mod:`skill_library.vr_tracking.skill` reads of a clip's
:class:`~skill_library.tracking.skill.ClipSchedule` (``reference(t, k)``, ``start``, ``end``,
``speed``, ``dt``, ``future_frames``, ``transition``, ``aimed_at``, ``aimed_clip_time``) over a
:class:`~hetskills_runtime.motion.three_point.ThreePointMotion`. A reference has the MotionState
fields the sparse goal and the tracked error read (``body_pos``, ``body_rot``, ``body_vel``,
``body_angvel``, (n, 24, .)) with the file's head and hands at the Head, L_Hand and R_Hand rows;
every other row is NaN: nothing reads them (``sparse_goal`` and ``tracked_error`` take the
``TRACKED`` rows alone), and a future reader would see NaN rather than a made-up pose.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from types import SimpleNamespace

import torch
from torch import Tensor

from hetskills_runtime.character import rotations as R
from hetskills_runtime.motion.three_point import ThreePointMotion, load_three_point
from skill_library.tracking.goal import yaw_quat

from .goal import TRACKED

_HEAD = 0  # the head's index in ThreePointMotion's points (head, left_hand, right_hand), as TRACKED's order


@dataclass
class FileSchedule:
    """A file's head and hands, resolved for the episodes a unit runs in (``yaw``/``shift``: the turn
    about Z and the horizontal move that ``align: character`` gives, zeros for ``world``)."""

    motion: ThreePointMotion
    start: float  # file time at unit time 0, s
    end: float  # file time the unit stops at, s
    speed: float
    yaw: Tensor  # (n,)
    shift: Tensor  # (n, 2)
    dt: float
    future_frames: int = 1
    transition: None = None  # no blend-in for VR units
    aimed_at: SimpleNamespace | None = field(default=None, repr=False)
    aimed_clip_time: float = 0.0

    def __post_init__(self) -> None:
        self._turn = yaw_quat(self.yaw)

    def reference(self, t: float, k: int) -> SimpleNamespace:
        """The aligned head and hands k control steps after unit time ``t`` (file time clamped to ``end``)."""
        n = len(self.yaw)
        pos, rot, vel, ang = self.motion.state([min(self.start + (t + k * self.dt) * self.speed, self.end)])
        q = self._turn[:, None].expand(n, 3, 4)
        out = {name: torch.full((n, 24, width), float("nan")) for name, width in
               (("body_pos", 3), ("body_rot", 4), ("body_vel", 3), ("body_angvel", 3))}
        out["body_pos"][:, TRACKED] = R.quat_rotate(q, pos.expand(n, 3, 3))
        out["body_pos"][:, TRACKED, :2] += self.shift[:, None]
        out["body_rot"][:, TRACKED] = R.quat_mul(q, rot.expand(n, 3, 4))
        out["body_vel"][:, TRACKED] = R.quat_rotate(q, vel.expand(n, 3, 3))
        out["body_angvel"][:, TRACKED] = R.quat_rotate(q, ang.expand(n, 3, 3))
        return SimpleNamespace(**out)


def resolve_file(file: str, context) -> Path:
    """``file`` as given when absolute; else against the program's folder where the context carries
    one (``program_dir``), else the working directory."""
    path = Path(file).expanduser()
    base = getattr(context, "program_dir", None)
    return path if path.is_absolute() or base is None else Path(base) / path


def file_schedule(cond, context) -> FileSchedule:
    """The schedule of a VR condition whose source is a file: its range (``start``, ``end`` clamped to
    the file), ``speed``, and ``align``: ``character`` turns and moves the file's head path about Z so
    that its head at ``start`` sits at the character's head (x, y) and heading (heights stay the
    file's); ``world`` plays it where it was recorded. Bad files raise ``ValueError``."""
    motion = load_three_point(resolve_file(cond.file, context), 1.0 / context.dt)
    if cond.start >= motion.duration:
        raise ValueError(f"vr_tracking: start {cond.start:g} s is not before the end of {motion.source} ({motion.duration:g} s)")
    end = min(cond.end or motion.duration, motion.duration)
    state = context.state
    n = state.body_pos.shape[0]
    if cond.align == "character":
        pos, rot, _, _ = motion.state([cond.start])
        head = int(TRACKED[_HEAD])
        yaw = R.heading_angle(state.body_rot[:, head]) - R.heading_angle(rot[:, _HEAD]).expand(n)
        turned = R.quat_rotate(yaw_quat(yaw), pos[:, _HEAD].expand(n, 3))
        shift = state.body_pos[:, head, :2] - turned[:, :2]
    else:
        yaw, shift = torch.zeros(n), torch.zeros(n, 2)
    return FileSchedule(motion, float(cond.start), float(end), float(cond.speed), yaw, shift, context.dt)
