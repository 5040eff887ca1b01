"""The pick-and-place skills as the runtime sees them: ``pick_up``, ``carry_to``, ``put_down``.

Each ``begin`` finds the unit's box (a ``box`` of the program scene, its column among the scene's free
objects) and starts the prior's history (the current state repeated, as the text-to-motion skill);
``goal`` gives the proprioception, the history frames and the task observation its training task gives
(the box, its grasp points and the target, in the heading frame); ``status``:

- ``pick_up``: the schedule is complete when the box's lowest corner has risen the ``lifted`` predicate's
  default height (0.3 m) above where it was at the unit's start (the rule of ``predicates.py``); the
  source platform is the scene platform the box rests on (none: the floor).
- ``carry_to``: a straight timed path from the root to the target (an object's position, a point, or a
  point relative to an object; a platform named itself ends the path ``standoff`` m short of its centre),
  the target moving along it at ``max_speed`` from rest at ``max_acceleration``; complete when the path's
  target has reached the end and the pelvis is within the ``reached`` predicate's default radius (0.3 m)
  of it. The target platform is the target's object when that is a platform; for a point, a stand-in
  platform ``standoff`` m beyond it along the path, at the middle of the training's surface heights.
- ``put_down``: the placement point is the top's centre of the target platform moved by ``placement``
  (in its frame); complete by the ``placed`` rule with ``released`` (the centre over the top, the lowest
  corner within 5 cm of it, both hands farther than ``max(size) / 2 + 0.1`` m from the centre).

Lost: a fall (the pelvis below 0.3 m) or a dropped box (pick-up: its lowest corner 0.1 m below where it
started; carry-to: below ``drop_height``, 0.3 m; put-down: on the floor).

The box's pose is read from ``state.object_pos`` / ``state.object_rot`` ((n, K, 3) / (n, K, 4), the scene's
free objects in order; the executor's rows carry them). A state of the character alone is refused with a
``ValueError`` in ``goal``/``status``: these skills cannot act on a box they cannot see. ``begin`` falls
back to the box's pose in the program scene.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import torch
from torch import Tensor

from hetskills_runtime.character import rotations as R
from hetskills_runtime.program.models import CarryToUnit, Lifted, PickUpUnit, PutDownUnit, Reached
from hetskills_runtime.sim.observations import PROPRIO_DIM, proprioception
from hetskills_runtime.sim.scene import Box, Platform
from hetskills_runtime.skills import Skill, UnitStatus
from skill_library.path_follow.skill import location_xy
from skill_library.path_follow.task import arc_length, end_time, path_targets
from skill_library.text_to_motion.history import StateHistory

from . import common as C
from .encoder import (
    CarryToEncoder, CarryToEncoderConfig, PickUpEncoder, PickUpEncoderConfig, PutDownEncoder, PutDownEncoderConfig,
)
from .task_carry_to import CarryToTaskConfig
from .task_pick_up import PickUpTaskConfig
from .task_put_down import PutDownTaskConfig, placed_on

LIFT_HEIGHT = float(Lifted.model_fields["height"].default)  # m
REACH_RADIUS = float(Reached.model_fields["radius"].default)  # m
FALL_HEIGHT = 0.3


@dataclass
class PickPlaceSchedule:
    box: str
    index: int  # the box's column among the scene's free objects
    size: Tensor  # (3,)
    history: StateHistory
    last: Tensor  # (n, 289)
    start_z_min: Tensor  # (n,)
    top: Tensor  # (n, 3) the platform's top (pick-up: the source; else the target; put-down: the placement point)
    yaw: Tensor  # (n,)
    footprint: tuple[float, float] = (0.0, 0.0)
    extra: dict = field(default_factory=dict)  # carry-to: the path (points, cumulative, speed, acceleration, end); put-down: the top


def box_pose(state, c: PickPlaceSchedule) -> tuple[Tensor, Tensor]:
    pos, rot = getattr(state, "object_pos", None), getattr(state, "object_rot", None)
    if pos is None or rot is None:
        raise ValueError(f"the pick-and-place skills need the box's pose: the state must carry object_pos/object_rot "
                         f"(the scene's free objects; {c.box!r} is column {c.index})")
    return pos[:, c.index].float(), rot[:, c.index].float()


def platform_under(scene, box: Box, pos: Tensor) -> Platform | None:
    """The scene platform whose top the box at ``pos`` (3,) rests on (centre over the top, bottom within 10 cm)."""
    for obj in scene.objects:
        if not isinstance(obj, Platform):
            continue
        top = torch.tensor(obj.top)
        on = placed_on(pos[None], pos[None, 2] - box.size[2] / 2, top[None], torch.tensor([obj.yaw]), obj.size[:2], 0.1)
        if bool(on[0]):
            return obj
    return None


class _PickPlaceSkill(Skill):
    encoder_cls: type = PickUpEncoder

    def evaluation(self):
        from skill_library import downstream_eval

        return downstream_eval

    def encoder_class(self):
        return self.encoder_cls

    def _start(self, unit, context, box_name: str) -> tuple[PickPlaceSchedule, Tensor]:
        """The schedule's common part and the box's position (n, 3) at the start."""
        state, scene, encoder = context.state, context.scene, context.encoder
        if scene is None:
            raise ValueError(f"{self.name} needs the program scene's box {box_name!r}")
        box = scene.object(box_name)
        if not isinstance(box, Box):
            raise ValueError(f"{self.name}: {box_name!r} is a {box.kind}, not a box")
        if encoder is not None and encoder.config.task_dim != self.task_dim:
            raise ValueError(f"the {self.name} encoder reads {encoder.config.task_dim} task values, the skill gives {self.task_dim}")
        n = state.body_pos.shape[0]
        index = scene.free_objects.index(box_name)
        pos, rot = getattr(state, "object_pos", None), getattr(state, "object_rot", None)
        if pos is None or rot is None:
            pos = torch.tensor(box.position, dtype=torch.float32).expand(n, 3).clone()
            rot = torch.tensor(box.quat, dtype=torch.float32).expand(n, 4).clone()
        else:
            pos, rot = pos[:, index].float(), rot[:, index].float()
        size = torch.tensor(box.size, dtype=torch.float32)
        cfg = encoder.config.prior if encoder is not None else self.encoder_config().prior
        history = StateHistory(n, PROPRIO_DIM, cfg.history_window, cfg.history_frames)
        now = proprioception(state.body_pos, state.body_rot, state.body_vel, state.body_angvel)
        history.fill_constant(torch.arange(n), now)
        zeros = torch.zeros(n)
        return PickPlaceSchedule(box_name, index, size, history, now, C.lowest_corner(pos, rot, size), torch.zeros(n, 3), zeros), pos

    def _targets(self, state, c: PickPlaceSchedule, t: float) -> Tensor:
        return C.platform_observation(state.body_pos[:, 0], state.body_rot[:, 0], c.top, c.yaw)

    def goal(self, state, condition: PickPlaceSchedule, t: float) -> dict[str, Tensor]:
        now = proprioception(state.body_pos, state.body_rot, state.body_vel, state.body_angvel)
        if t > 0:  # the state of the step before joins the history (as in training)
            condition.history.push(condition.last)
        condition.last = now
        pos, rot = box_pose(state, condition)
        right, left = C.hands(state.body_pos)
        p_r, p_l, _, _ = C.grasp_points(pos, rot, condition.size, right, left)
        root, root_rot = state.body_pos[:, 0], state.body_rot[:, 0]
        task = torch.cat([C.box_observation(root, root_rot, pos, rot, p_r, p_l), self._targets(state, condition, t)], -1)
        return {"proprioception": now, "memory": condition.history.sample(), "task": task}


class PickUpSkill(_PickPlaceSkill):
    name = "pick_up"
    unit_model = PickUpUnit
    encoder_config = PickUpEncoderConfig
    encoder_cls = PickUpEncoder
    condition = PickUpEncoder.condition
    task_dim = C.BOX_OBSERVATION + C.PLATFORM_OBSERVATION

    def __init__(self, task: PickUpTaskConfig | None = None):
        self.task = task or PickUpTaskConfig()

    def begin(self, unit: PickUpUnit, context) -> PickPlaceSchedule:
        c, pos = self._start(unit, context, unit.condition.object)
        n = len(pos)
        box = context.scene.object(unit.condition.object)
        source = platform_under(context.scene, box, pos[0])
        if source is not None:
            c.top, c.yaw = torch.tensor(source.top).float().expand(n, 3).clone(), torch.full((n,), float(source.yaw))
        else:  # on the floor: the "platform" is the floor under the box
            c.top = torch.cat([pos[:, :2], torch.zeros(n, 1)], -1)
            c.yaw = R.heading_angle(torch.as_tensor(box.quat).float().expand(n, 4))
        return c

    def status(self, state, condition: PickPlaceSchedule, t: float) -> UnitStatus:
        pos, rot = box_pose(state, condition)
        rise = C.lowest_corner(pos, rot, condition.size) - condition.start_z_min
        dropped = rise < -0.1
        fallen = state.body_pos[:, 0, 2] < FALL_HEIGHT
        progress = float((rise / LIFT_HEIGHT).clamp(0, 1).min())
        return UnitStatus(schedule_complete=rise >= LIFT_HEIGHT, lost=fallen | dropped,
                          lost_reason="dropped the box" if bool(dropped.any()) else "fall", progress=progress)


class CarryToSkill(_PickPlaceSkill):
    name = "carry_to"
    unit_model = CarryToUnit
    encoder_config = CarryToEncoderConfig
    encoder_cls = CarryToEncoder
    condition = CarryToEncoder.condition

    def __init__(self, task: CarryToTaskConfig | None = None):
        self.task = task or CarryToTaskConfig()
        self.task_dim = C.BOX_OBSERVATION + 2 * self.task.future_points + C.PLATFORM_OBSERVATION

    def begin(self, unit: CarryToUnit, context) -> PickPlaceSchedule:
        cond, scene, task = unit.condition, context.scene, self.task
        box_name = cond.object or _held_box(context)
        c, pos = self._start(unit, context, box_name)
        n = len(pos)
        root = context.state.body_pos[:, 0, :2].float()
        target = cond.target
        name = target if isinstance(target, str) else getattr(target, "object", None)
        platform = scene.object(name) if name is not None else None
        end = torch.tensor(location_xy(target, scene), dtype=torch.float32).expand(n, 2).clone()
        if isinstance(target, str) and isinstance(platform, Platform):  # stop short of the platform itself
            d = end - root
            end = end - task.standoff * d / d.norm(dim=-1, keepdim=True).clamp_min(1e-6)
        points = torch.stack([root, end], 1)
        direction = points[:, 1] - points[:, 0]
        yaw = torch.atan2(direction[:, 1], direction[:, 0])
        if isinstance(platform, Platform):
            c.top, c.yaw = torch.tensor(platform.top).float().expand(n, 3).clone(), torch.full((n,), float(platform.yaw))
        else:
            ahead = end + task.standoff * torch.stack([torch.cos(yaw), torch.sin(yaw)], -1)
            c.top = torch.cat([ahead, torch.full((n, 1), 0.5 * (task.min_surface + task.max_surface))], -1)
            c.yaw = yaw
        cumulative = arc_length(points)
        speed = torch.full((n,), float(cond.max_speed))
        accel = float(cond.max_acceleration)
        c.extra = {"points": points, "cumulative": cumulative, "speed": speed, "acceleration": accel,
                  "end": end_time(cumulative, speed, accel)}
        return c

    def _path(self, c: PickPlaceSchedule, t: float) -> Tensor:
        p, n = c.extra, c.top.shape[0]
        return path_targets(p["points"], p["cumulative"], p["speed"], torch.full((n,), float(t)), p["acceleration"],
                            self.task.future_points, self.task.preview_seconds)

    def _targets(self, state, c: PickPlaceSchedule, t: float) -> Tensor:
        root, root_rot = state.body_pos[:, 0], state.body_rot[:, 0]
        path = self._path(c, t)
        level = torch.cat([path, root[:, None, 2:3].expand(-1, path.shape[1], 1)], -1)
        local = C.heading_frame(root, root_rot, level)[..., :2].reshape(len(root), -1)
        return torch.cat([local, C.platform_observation(root, root_rot, c.top, c.yaw)], -1)

    def status(self, state, condition: PickPlaceSchedule, t: float) -> UnitStatus:
        pos, rot = box_pose(state, condition)
        root = state.body_pos[:, 0, :2]
        target = self._path(condition, t)[:, 0]
        end = condition.extra["points"][:, -1]
        arrived = (torch.as_tensor(t) >= condition.extra["end"]) & ((root - end).norm(dim=-1) <= REACH_RADIUS)
        dropped = C.lowest_corner(pos, rot, condition.size) < self.task.drop_height
        off = (target - root).norm(dim=-1) > self.task.termination_distance
        fallen = state.body_pos[:, 0, 2] < FALL_HEIGHT
        reason = "dropped the box" if bool(dropped.any()) else ("off the path" if bool(off.any()) else "fall")
        progress = float((torch.as_tensor(t) / condition.extra["end"].clamp_min(1e-6)).clamp(max=1).min())
        return UnitStatus(schedule_complete=arrived, lost=fallen | dropped | off, lost_reason=reason, progress=progress)


class PutDownSkill(_PickPlaceSkill):
    name = "put_down"
    unit_model = PutDownUnit
    encoder_config = PutDownEncoderConfig
    encoder_cls = PutDownEncoder
    condition = PutDownEncoder.condition
    task_dim = C.BOX_OBSERVATION + C.PLATFORM_OBSERVATION

    def __init__(self, task: PutDownTaskConfig | None = None):
        self.task = task or PutDownTaskConfig()

    def begin(self, unit: PutDownUnit, context) -> PickPlaceSchedule:
        cond = unit.condition
        c, pos = self._start(unit, context, cond.object or _held_box(context))
        n = len(pos)
        platform = context.scene.object(cond.target)
        if not isinstance(platform, Platform):
            raise ValueError(f"put_down: {cond.target!r} is a {platform.kind}, not a platform")
        x, y, z = platform.top
        dx, dy = cond.placement or (0.0, 0.0)
        cy, sy = math.cos(platform.yaw), math.sin(platform.yaw)
        c.top = torch.tensor([x + dx * cy - dy * sy, y + dx * sy + dy * cy, z], dtype=torch.float32).expand(n, 3).clone()
        c.yaw = torch.full((n,), float(platform.yaw))
        c.extra = {"platform": torch.tensor(platform.top, dtype=torch.float32).expand(n, 3), "footprint": tuple(platform.size[:2])}
        c.footprint = tuple(platform.size[:2])
        return c

    def status(self, state, condition: PickPlaceSchedule, t: float) -> UnitStatus:
        pos, rot = box_pose(state, condition)
        z_min = C.lowest_corner(pos, rot, condition.size)
        on = placed_on(pos, z_min, condition.extra["platform"], condition.yaw, condition.footprint, 0.05)
        right, left = C.hands(state.body_pos)
        reach = float(condition.size.max()) / 2 + 0.1
        released = ((right - pos).norm(dim=-1) > reach) & ((left - pos).norm(dim=-1) > reach)
        dropped = z_min < self.task.floor_height
        fallen = state.body_pos[:, 0, 2] < FALL_HEIGHT
        distance = (pos[:, :2] - condition.top[:, :2]).norm(dim=-1)
        progress = float(torch.where(on & released, torch.ones_like(distance), 0.5 * torch.exp(-distance)).min())
        return UnitStatus(schedule_complete=on & released, lost=fallen | dropped,
                          lost_reason="dropped the box" if bool(dropped.any()) else "fall", progress=progress)


def _held_box(context) -> str:
    raise ValueError("carry_to / put_down: the unit names no box (condition.object); the program's latest pick_up box "
                     "is not passed to the skill, so name it in the condition")
