"""The carry-to training task (paper appendix "Downstream Task Rewards and Settings", Pick-and-Place, carry-to).

Episode: the character stands at the origin with a random heading holding the box (:meth:`~.task_base.PickPlaceTask.holding`);
a random path (path follow's polyline, :meth:`~skill_library.path_follow.task.PathFollowTask.draw_paths` rule:
``num_waypoints`` points, ``min_length``-``max_length`` m, turns up to ``max_turn``) leads to the target platform,
which stands ``standoff`` m beyond the path's end along its last segment, facing back along it, its surface
``min_surface``-``max_surface`` m high. A target moves along the path from rest (``acceleration``) at a
cruising speed drawn in ``[min_speed, max_speed]``.

Task observation (heading frame): the box (15), the path target now and every ``preview_seconds`` after
(``2 * future_points``), the target platform's top (5).

Reward (the paper's): ``0.4 r_path + 0.1 r_face + 0.2 r_grasp + 0.15 r_force + 0.15 r_lift' - clip(2e-5 P, 0, 0.2)``
with ``r_path = exp(-2 ||p_target - p_root||^2)`` (the moving target, horizontally) and ``r_face`` toward the target
``preview_seconds`` ahead; terms ``path``, ``face``, ``grasp``, ``force``, ``lift``, ``energy`` (weighted).
Termination: a fall, the box dropped (its lowest corner below ``drop_height``), or the root more than
``termination_distance`` from the target. Truncation: the target reached the path's end ``hold_seconds`` ago.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch import Tensor

from hetskills_runtime.env.task import EpisodeStart, TaskStep
from skill_library.path_follow.task import arc_length, end_time, path_targets

from . import common as C
from .task_base import PickPlaceTask, PickPlaceTaskConfig

TARGET = "pp_target"


@dataclass
class CarryToTaskConfig(PickPlaceTaskConfig):
    energy_weight: float = 2e-5
    energy_clip: float = 0.2
    num_waypoints: int = 3
    min_length: float = 2.0  # m, the whole path
    max_length: float = 6.0
    max_turn: float = math.pi / 4
    min_speed: float = 0.5  # m/s
    max_speed: float = 1.0
    acceleration: float = 1.0  # m/s^2
    future_points: int = 5
    preview_seconds: float = 0.5
    standoff: float = 0.85  # m, from the path's end to the platform's centre (the programs' offset)
    target_footprint: tuple[float, float] = (0.7, 1.4)  # m, local x (along the path) and y
    min_surface: float = 0.4  # m
    max_surface: float = 0.9
    drop_height: float = 0.3  # m, the box's lowest corner
    termination_distance: float = 1.5  # m
    hold_seconds: float = 1.0
    weights: tuple[float, float, float, float, float] = (0.4, 0.1, 0.2, 0.15, 0.15)  # path, face, grasp, force, lift


class CarryToTask(PickPlaceTask):
    platform_names = (TARGET,)

    def __init__(self, config: CarryToTaskConfig | None = None):
        super().__init__(config or CarryToTaskConfig())
        self.task_dim = C.BOX_OBSERVATION + 2 * self.cfg.future_points + C.PLATFORM_OBSERVATION

    def platform_footprint(self, name: str) -> tuple[float, float]:
        return tuple(self.cfg.target_footprint)

    def bind(self, env) -> None:
        super().bind(env)
        n, p = env.num_envs, self.cfg.num_waypoints
        self.points, self.cumulative, self.speed = torch.zeros(n, p, 2), torch.zeros(n, p), torch.ones(n)

    def draw_paths(self, n: int, heading: Tensor) -> Tensor:
        cfg = self.cfg
        turns = self.uniform(n * (cfg.num_waypoints - 1), -cfg.max_turn, cfg.max_turn).reshape(n, -1)
        angles = heading[:, None] + turns.cumsum(1)
        total = self.uniform(n, cfg.min_length, cfg.max_length)
        share = 0.5 + torch.rand(n, cfg.num_waypoints - 1, generator=self.env.generator)
        steps = torch.stack([torch.cos(angles), torch.sin(angles)], -1) * (total[:, None] * share / share.sum(1, keepdim=True))[..., None]
        return torch.cat([torch.zeros(n, 1, 2), steps.cumsum(1)], 1)

    def start(self, ids: Tensor, options: dict | None) -> EpisodeStart:
        cfg, options, n = self.cfg, options or {}, len(ids)
        heading = self.headings(n, options)
        state = self.holding(n, heading)
        points = torch.as_tensor(options["points"]).float() if "points" in options else self.draw_paths(n, heading)
        self.points[ids], self.cumulative[ids] = points, arc_length(points)
        speed = options.get("speed")
        self.speed[ids] = torch.as_tensor(speed).float().reshape(n) if speed is not None else self.uniform(n, cfg.min_speed, cfg.max_speed)
        last = points[:, -1] - points[:, -2]
        yaw = torch.atan2(last[:, 1], last[:, 0])
        xy = points[:, -1] + cfg.standoff * torch.stack([torch.cos(yaw), torch.sin(yaw)], -1)
        surface = torch.as_tensor(options["surface"]).float() if "surface" in options else self.uniform(n, cfg.min_surface, cfg.max_surface)
        self.place(TARGET, ids, xy, surface, yaw)
        self.start_history(ids, state)
        return EpisodeStart(state, state.hinge_pos.clone(), torch.zeros(n, dtype=torch.float64), {})

    def targets(self, rows: Tensor | None = None) -> Tensor:
        """(n, K, 2) the path target now and ``preview_seconds`` apart after."""
        cfg, t = self.cfg, self.env.elapsed.float()
        pts, cum, speed = self.points, self.cumulative, self.speed
        if rows is not None:
            t, pts, cum, speed = t[rows], pts[rows], cum[rows], speed[rows]
        return path_targets(pts, cum, speed, t, cfg.acceleration, cfg.future_points, cfg.preview_seconds)

    def task_targets(self, r, rows, root_pos: Tensor, root_rot: Tensor) -> Tensor:
        path = self.targets(rows)
        level = torch.cat([path, root_pos[:, None, 2:3].expand(-1, path.shape[1], 1)], -1)  # at the root's height
        local = C.heading_frame(root_pos, root_rot, level)[..., :2]
        yaw = self.yaw[TARGET] if rows is None else self.yaw[TARGET][rows]
        return torch.cat([local.reshape(len(root_pos), -1), C.platform_observation(root_pos, root_rot, self.top(TARGET, rows), yaw)], -1)

    def evaluate(self, r, actions: Tensor, prev_action: Tensor) -> TaskStep:
        cfg = self.cfg
        c = self.common_terms(r)
        path = self.targets()
        root = r.body_pos[:, 0]
        distance = (path[:, 0] - root[:, :2]).norm(dim=-1)
        ahead = torch.cat([path[:, min(1, cfg.future_points - 1)], root[:, 2:3]], -1)
        w_path, w_face, w_grasp, w_force, w_lift = cfg.weights
        terms = {
            "path": w_path * torch.exp(-2.0 * distance**2),
            "face": w_face * C.r_face(root, r.body_rot[:, 0], ahead),
            "grasp": w_grasp * c["grasp"],
            "force": w_force * c["force"],
            "lift": w_lift * C.r_lift_hold(c["z_min"]),
            "energy": c["energy"],
        }
        dropped = c["z_min"] < cfg.drop_height
        terminated = c["fallen"] | dropped | (distance > cfg.termination_distance)
        truncated = self.env.elapsed >= end_time(self.cumulative, self.speed, cfg.acceleration) + cfg.hold_seconds
        return TaskStep(sum(terms.values()), terms, terminated, truncated,
                        {"target_distance": distance, "fallen": c["fallen"], "dropped": dropped})


def make_carry_to_env(env_config=None, task: CarryToTaskConfig | None = None, seed: int = 0):
    from hetskills_runtime.env.batched import BatchedEnv

    return BatchedEnv(CarryToTask(task), env_config, seed=seed)
