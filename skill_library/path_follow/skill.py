"""The path-follow skill as the runtime sees it: follow a timed path (waypoints, a path marker, or toward a target).

``begin`` makes the unit's path a polyline starting at the character's root (then the waypoints, the
path marker's points, or the target's position: an object's, a point, or a point relative to an
object), with a target moving along it from rest at ``max_acceleration`` up to ``max_speed`` (as in
training), and starts the prior's history (the current state repeated, as the text-to-motion skill).
``goal`` gives the proprioception, the history frames and the task observation (the target now and
every ``preview_seconds`` after, in the heading frame). ``status``: the schedule is complete
``hold_seconds`` after the target reached the end; the character has lost the path beyond
``termination_distance`` (1.5 m) from the target. ``shape: random`` (a generated random path toward a
target) is not supported yet.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch import Tensor

from hetskills_runtime.program.models import PathFollowUnit
from hetskills_runtime.sim.observations import PROPRIO_DIM, proprioception
from hetskills_runtime.skills import Skill, UnitStatus
from skill_library.text_to_motion.history import StateHistory

from .encoder import PathFollowEncoder, PathFollowEncoderConfig
from .task import PathFollowTaskConfig, arc_length, end_time, path_observation, path_targets


@dataclass
class PathSchedule:
    points: Tensor  # (n, P, 2) world xy, the first the root at the unit's start
    cumulative: Tensor  # (n, P)
    speed: Tensor  # (n,) cruising speed
    acceleration: float
    history: StateHistory
    last: Tensor  # (n, 289)
    end: Tensor  # (n,) s: the target reaches the path's end
    task: PathFollowTaskConfig


def location_xy(location, scene) -> tuple[float, float]:
    """World (x, y) of a Location: an object's position (a path marker's first point), a point, or a point relative to an object."""
    if isinstance(location, str):
        obj = scene.object(location)
        first = obj.points[0] if hasattr(obj, "points") else obj.position[:2]
        return float(first[0]), float(first[1])
    if hasattr(location, "object"):
        obj = scene.object(location.object)
        x, y = (obj.points[0] if hasattr(obj, "points") else obj.position[:2])[:2]
        yaw = float(getattr(obj, "yaw", 0.0))
        dx, dy = location.offset
        return float(x) + dx * math.cos(yaw) - dy * math.sin(yaw), float(y) + dx * math.sin(yaw) + dy * math.cos(yaw)
    pt = list(location)
    return float(pt[0]), float(pt[1])


class PathFollowSkill(Skill):
    name = "path_follow"
    unit_model = PathFollowUnit
    encoder_config = PathFollowEncoderConfig
    condition = PathFollowEncoder.condition

    def evaluation(self):
        from skill_library import downstream_eval

        return downstream_eval

    def __init__(self, task: PathFollowTaskConfig | None = None):
        self.task = task or PathFollowTaskConfig()

    def encoder_class(self):
        return PathFollowEncoder

    def begin(self, unit: PathFollowUnit, context) -> PathSchedule:
        cond, state = unit.condition, context.state
        n = state.body_pos.shape[0]
        if cond.waypoints is not None:
            way = [tuple(map(float, p[:2])) for p in cond.waypoints]
        elif cond.path is not None:
            if context.scene is None:
                raise ValueError(f"path_follow needs the program scene's path marker {cond.path!r}")
            way = [tuple(map(float, p[:2])) for p in context.scene.object(cond.path).points]
        else:
            if cond.shape != "straight":
                raise ValueError("path_follow: shape 'random' is not supported yet; use 'straight' or waypoints")
            way = [location_xy(cond.target, context.scene)]
        root = state.body_pos[:, 0, :2].float()
        points = torch.cat([root[:, None], torch.tensor(way, dtype=torch.float32).expand(n, -1, -1)], 1)
        cumulative = arc_length(points)
        speed = torch.full((n,), float(cond.max_speed))
        cfg = context.encoder.config.prior if context.encoder is not None else PathFollowEncoderConfig().prior
        history = StateHistory(n, PROPRIO_DIM, cfg.history_window, cfg.history_frames)
        now = proprioception(state.body_pos, state.body_rot, state.body_vel, state.body_angvel)
        history.fill_constant(torch.arange(n), now)
        accel = float(cond.max_acceleration)
        task = self.task
        if context.encoder is not None and context.encoder.config.task_dim != 2 * task.future_points:
            raise ValueError(f"the path_follow encoder reads {context.encoder.config.task_dim} task values, "
                             f"the skill gives {2 * task.future_points}")
        return PathSchedule(points, cumulative, speed, accel, history, now, end_time(cumulative, speed, accel), task)

    def _targets(self, c: PathSchedule, t: float) -> Tensor:
        n = c.points.shape[0]
        return path_targets(c.points, c.cumulative, c.speed, torch.full((n,), float(t)), c.acceleration, c.task.future_points,
                            c.task.preview_seconds)

    def goal(self, state, condition: PathSchedule, t: float) -> dict[str, Tensor]:
        now = proprioception(state.body_pos, state.body_rot, state.body_vel, state.body_angvel)
        if t > 0:  # the state of the step before joins the history (as in training)
            condition.history.push(condition.last)
        condition.last = now
        task = path_observation(state.body_pos[:, 0], state.body_rot[:, 0], self._targets(condition, t))
        return {"proprioception": now, "memory": condition.history.sample(), "task": task}

    def status(self, state, condition: PathSchedule, t: float) -> UnitStatus:
        target = self._targets(condition, t)[:, 0]
        distance = (target - state.body_pos[:, 0, :2]).norm(dim=-1)
        done = torch.as_tensor(t >= condition.end + condition.task.hold_seconds)
        progress = float((torch.as_tensor(t) / (condition.end + condition.task.hold_seconds)).clamp(max=1).min())
        return UnitStatus(schedule_complete=done, lost=distance > condition.task.termination_distance, lost_reason="off the path",
                          progress=progress)
