"""The human-scene interaction skill as the runtime sees it: a schedule of poses relative to a chair or platform.

``begin`` turns the unit's schedule into target keyframes (the in-betweening skill's
:class:`~skill_library.inbetweening.skill.KeyframeSchedule`, whose ``goal`` and ``status`` run
unchanged): target i is due ``duration_1 + .. + duration_i`` seconds after the unit starts, and is

* a named pose (``turn``, ``sit``, ``stand``: of the first library clip with a chair it sits on;
  ``lie``: of the first with a couch it lies on) -- a frame of that SAMP clip's reference (``sit``: the middle of its first
  seated run; ``turn``: 0.5 s before it, stood in front of the chair; ``stand``: 0.5 s after it;
  ``lie``: the middle of the first lying run), moved with the clip's furniture onto the program's
  object: turned by the yaw difference, the clip's chair put on the object by the back edge of its seat (a couch by
  its centre: :func:`.goal.seat_anchor`), raised by the
  difference of the seat (top) heights as the training task raises a clip for a drawn seat height
  (a chair clip's frame by ``w`` times it: all of it seated, none 0.5 s or more from the seated run;
  a couch's frame by all of it);
* a clip frame (``{clip, time}``), placed by ``offset``/``heading``.

``offset`` (root position in the object's frame) and ``heading`` (root heading relative to the
object's forward direction) move a named pose too. ``goal`` is the in-betweening skill's with the
object's seat (top) appended (:func:`.goal.scene_goal`: 439 values, as the training task gives them). The clips come from the program's library, else
from the library folder (the program's, else the default one).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor

from hetskills_runtime.character import rotations as R
from hetskills_runtime.motion.scene_fit import true_runs
from hetskills_runtime.motion.library import Manifest, MotionLibrary, MotionState
from hetskills_runtime.program.models import SceneInteractionUnit
from hetskills_runtime.sim.observations import PROPRIO_DIM, proprioception
from skill_library.inbetweening.skill import InbetweeningSkill, KeyframeSchedule
from skill_library.text_to_motion.history import StateHistory
from skill_library.text_to_motion.task import alignment
from skill_library.tracking.goal import align_reference, yaw_quat

from .encoder import SceneInteractionEncoder, SceneInteractionEncoderConfig
from .goal import seat_anchor, seat_goal, surface
from .task import SceneInteractionTaskConfig, seated_weight

__all__ = ["SceneInteractionSkill", "SeatSchedule", "pose_frame", "surface"]

POSE_KIND = {"turn": "chair", "sit": "chair", "stand": "chair", "lie": "platform"}
STEP_AWAY_SECONDS = 0.5  # turn / stand: this long before / after the seated run
RAMP_SECONDS = SceneInteractionTaskConfig.seat_ramp_seconds  # the seat lift's ramp, as in training


def _pose_mask(library: MotionLibrary, index: int, lying: bool) -> np.ndarray | None:
    from hetskills_runtime.motion.scene_fit import lying_frames
    from skill_library.tracking.eval import _seated_frames

    return lying_frames(library.clips[index]) if lying else _seated_frames(library, index)


def _lift_share(library: MotionLibrary, index: int, kind: str, frame: int) -> float:
    """How much of a seat-height difference a chair clip's ``frame`` takes: the training task's ``w``
    (1 seated, ramping to 0 over ``RAMP_SECONDS`` around the seated run; so ``turn`` / ``stand`` keep
    their feet on the floor). A couch's whole height difference."""
    if kind != "chair":
        return 1.0
    return float(seated_weight(_pose_mask(library, index, False), RAMP_SECONDS * float(library.fps[index]))[frame])


def has_pose_run(library: MotionLibrary, index: int, kind: str) -> bool:
    """Whether clip ``index`` sits on its chair (``kind`` chair) or lies on its couch (platform) in some frames."""
    mask = _pose_mask(library, index, kind == "platform")
    return mask is not None and bool(np.any(mask))


def pose_frame(library: MotionLibrary, index: int, pose: str) -> int:
    """The frame of clip ``index`` that stands for the named ``pose`` (see the module doc)."""
    clip = library.clips[index]
    mask = _pose_mask(library, index, pose == "lie")
    runs = true_runs(np.asarray(mask, dtype=bool)) if mask is not None else []
    if not runs:
        raise ValueError(f"clip {library.ids[index]!r} has no {'lying' if pose == 'lie' else 'seated'} frames for the pose {pose!r}")
    (a, b), away, last = runs[0], round(STEP_AWAY_SECONDS * clip.fps), clip.num_frames - 1
    if pose in ("sit", "lie"):
        return (a + b - 1) // 2
    before = max(a - away, 0)
    if pose == "stand" and b + away <= last:
        return b + away
    return before


@dataclass
class SeatSchedule(KeyframeSchedule):
    """The unit's targets (a :class:`KeyframeSchedule`) and the seat they are placed on."""

    seat: Tensor | None = None  # (n, 4) x, y, surface height, yaw of the object's seat (top), world frame


class SceneInteractionSkill(InbetweeningSkill):
    name = "scene_interaction"
    unit_model = SceneInteractionUnit
    encoder_config = SceneInteractionEncoderConfig
    condition = SceneInteractionEncoder.condition

    def __init__(self):
        self._clips: dict[tuple, tuple[MotionLibrary, int]] = {}  # (folder, clip or kind) -> (library, index)
        self._rest_points: dict[int, tuple[Tensor, float] | None] = {}  # id(unit) -> the last begin's (rest xy (n, 2), seat top)

    def encoder_class(self):
        return SceneInteractionEncoder

    # -- clips ---------------------------------------------------------------------------------
    @staticmethod
    def _folder(context):
        from hetskills_runtime.motion.build import default_library_dir

        folder = getattr(context.library, "folder", None) or getattr(context, "library_dir", None)
        return folder if folder is not None else default_library_dir()

    def _clip(self, context, clip_id: str) -> tuple[MotionLibrary, int]:
        lib = context.library
        if lib is not None and clip_id in lib.ids:
            return lib, lib.ids.index(clip_id)
        key = (str(self._folder(context)), clip_id)
        if key not in self._clips:
            self._clips[key] = (MotionLibrary(self._folder(context), clip_ids=[clip_id]), 0)
        return self._clips[key]

    def _furniture_clip(self, context, kind: str) -> tuple[MotionLibrary, int]:
        """The first clip with furniture of ``kind`` (chair / platform) and a seated (lying) run: the program's
        library's, else the folder's."""
        lib = context.library
        if lib is not None:
            for i, e in enumerate(lib.entries):
                if any(o.get("kind") == kind for o in e.scene) and has_pose_run(lib, i, kind):
                    return lib, i
        folder = self._folder(context)
        key = (str(folder), f"<{kind}>")
        if key not in self._clips:
            for entry in (e for e in Manifest.read(folder).clips if any(o.get("kind") == kind for o in e.scene)):
                one = MotionLibrary(folder, clip_ids=[entry.id])
                if has_pose_run(one, 0, kind):
                    self._clips[key] = (one, 0)
                    break
            else:
                raise ValueError(f"{folder}: no clip carries a {kind} (ClipEntry.scene) it is {'lying' if kind == 'platform' else 'seated'} "
                                 "on; the named poses need SAMP sit / lie-down clips")
        return self._clips[key]

    # -- targets -------------------------------------------------------------------------------
    def _target(self, target, context, obj, n: int) -> MotionState:
        ox, oy, oh, oyaw = surface(obj)
        if isinstance(target.pose, str):
            kind = POSE_KIND[target.pose]
            lib, index = self._furniture_clip(context, kind)
            frame = pose_frame(lib, index, target.pose)
            pose = lib.state([index] * n, [frame / float(lib.fps[index])] * n)
            clip_object = next(o for o in lib.entries[index].scene if o.get("kind") == kind)
            _, _, ch, cyaw = surface(clip_object)
            (cx, cy), anchor = seat_anchor(clip_object), seat_anchor(obj)
            yaw = torch.full((n,), oyaw - cyaw)
            turned = R.quat_rotate(yaw_quat(yaw), torch.tensor([[cx, cy, 0.0]]).expand(n, 3))
            placed = align_reference(pose, yaw, torch.tensor(anchor) - turned[:, :2])
            placed = _raised(placed, (oh - ch) * _lift_share(lib, index, kind, frame))
        else:
            if target.pose.clip is None:
                raise ValueError("scene_interaction clip-frame poses must name library clips; clip files are not supported by the executor")
            lib, index = self._clip(context, target.pose.clip)
            placed = lib.state([index] * n, [target.pose.time] * n)
            if target.heading is None:  # a clip frame faces the object's forward direction unless told
                placed = align_reference(placed, torch.full((n,), oyaw) - R.heading_angle(placed.root_rot), torch.zeros(n, 2))
        if target.offset is None and target.heading is None:
            return placed
        root = placed.root_pos.clone()
        if target.offset is not None:
            c, s = math.cos(oyaw), math.sin(oyaw)
            dx, dy, dz = target.offset
            root[:] = torch.tensor([ox + c * dx - s * dy, oy + s * dx + c * dy, obj.position[2] + dz])
        heading = R.heading_angle(placed.root_rot) if target.heading is None else torch.full((n,), oyaw + float(target.heading))
        own_yaw, own_shift = alignment(root, yaw_quat(heading), placed)
        moved = align_reference(placed, own_yaw, own_shift)
        return _raised(moved, float(root[0, 2] - moved.root_pos[0, 2]))

    def begin(self, unit: SceneInteractionUnit, context) -> KeyframeSchedule:
        state = context.state
        n = state.body_pos.shape[0]
        if context.scene is None:
            raise ValueError(f"scene_interaction needs the program scene's object {unit.condition.object!r}")
        obj = context.scene.object(unit.condition.object)
        keys = [self._target(target, context, obj, n) for target in unit.condition.schedule]
        times = torch.cumsum(torch.tensor([t.duration for t in unit.condition.schedule], dtype=torch.float64), 0).tolist()
        cfg = context.encoder.config if context.encoder is not None else SceneInteractionEncoderConfig()
        now = proprioception(state.body_pos, state.body_rot, state.body_vel, state.body_angvel)
        history = StateHistory(n, PROPRIO_DIM, cfg.history_window, cfg.history_frames)
        history.fill_constant(torch.arange(n), now)
        seat = torch.tensor(surface(obj), dtype=torch.float32).expand(n, 4).clone()
        sit = next((i for i, t in enumerate(unit.condition.schedule) if t.pose == "sit"), None)
        # What judge() needs of this attempt: the rest point (the first sit target's pelvis) and the seat top.
        self._rest_points[id(unit)] = None if sit is None else (keys[sit].root_pos[:, :2].clone(), float(seat[0, 2]))
        return SeatSchedule(keys, times, history, now, context.dt, seat=seat)

    def judge(self, unit: SceneInteractionUnit, body_pos: Tensor, dt: float, lengths: Tensor) -> list[dict | None] | None:
        """The sit evaluation's rule on each episode of the attempt (:func:`.sitting.sitting_success`): ``sat`` (1: the
        pelvis within 10 cm of the rest point, above the seat, for 1 s), ``stood`` (1: afterwards back up 0.25 m above the
        seat), ``seated_s`` (the longest on-seat run); None for a schedule without a ``sit`` pose."""
        from .sitting import sitting_success

        rest = self._rest_points.get(id(unit))
        if rest is None:
            return None
        point, top = rest
        verdicts: list[dict | None] = []
        for k in range(body_pos.shape[1]):
            pelvis = body_pos[:int(lengths[k]), k, 0].double()
            rule = sitting_success((pelvis[:, :2] - point[k].double()).norm(dim=-1).numpy(), pelvis[:, 2].numpy(), top, dt)
            verdicts.append({"sat": float(rule["sat"]), "stood": float(rule["stood"]), "seated_s": round(rule["seated_seconds"], 4)})
        return verdicts

    def goal(self, state, condition: SeatSchedule, t: float) -> dict[str, Tensor]:
        """The in-betweening skill's inputs, the goal widened by the seat (:func:`.goal.scene_goal`'s 439 layout)."""
        inputs = super().goal(state, condition, t)
        seat = seat_goal(state.body_pos[:, 0], state.body_rot[:, 0], condition.seat)
        inputs["goal"] = torch.cat([inputs["goal"], seat.to(inputs["goal"])], -1)
        return inputs

    # -- training and evaluation ---------------------------------------------------------------
    def evaluation(self):
        """The evaluation module: ``evaluate_sitting`` (random chairs), ``evaluate_scene_interaction`` (clip replay), ``policy_from_skills``."""
        from . import eval as evaluation

        return evaluation

    def policy_from_skills(self, root=None):
        from .eval import policy_from_skills

        return policy_from_skills(root)

    def training_task(self, library, config=None):
        from .task import SceneInteractionTask

        return SceneInteractionTask(library, config)


def _raised(pose: MotionState, dz: float) -> MotionState:
    """``pose`` moved up by ``dz`` (m)."""
    if dz == 0:
        return pose
    body = pose.body_pos.clone()
    body[..., 2] += dz
    return MotionState(body[:, 0], pose.root_rot, body, pose.body_rot, pose.body_vel, pose.body_angvel, pose.local_rot, pose.hinge_pos,
                       pose.hinge_vel, pose.contacts, pose.contacts_smooth)
