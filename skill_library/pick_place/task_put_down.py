"""The put-down training task (paper appendix "Downstream Task Rewards and Settings", Pick-and-Place, put-down).

Episode: the character stands at the origin with a random heading holding the box (:meth:`~.task_base.PickPlaceTask.holding`);
the target platform stands ``min_distance``-``max_distance`` (0.8-1.5 m) from the root to its centre, within
``max_bearing`` of the heading, turned to face the character, its surface ``min_surface``-``max_surface`` m high.
The placement point is the centre of its top.

Task observation (heading frame): the box (15), the target platform's top (5).

Reward (the paper's): ``0.3 r_prog + 0.2 r_place + 0.2 r_succ + 0.1 r_grasp + 0.1 r_force + 0.1 r_lift' - clip(2e-5 P, 0, 0.2)``:

- ``r_prog = clamp((D_0 - D_t) / (D_0 + eps), 0, 1)``, ``D`` the box centre's horizontal distance to the placement
  point (``D_0`` at the episode's start);
- ``r_place = exp(-5 |z_min - z_top|)`` within ``place_radius`` (0.5 m) of the placement point, else 0;
- ``r_succ``: 1 once the box rests on the top (the program language's ``placed`` rule: its centre over the top, its
  lowest corner within 5 cm of the surface), moves slower than ``still_speed``, and both hands are more than
  ``max(box size) / 2 + 0.1`` m from its centre (released). From then on every term is frozen at its maximum
  (the reward is the weights' sum less the energy) and the episode ends ``success_hold_seconds`` later.

Terms ``prog``, ``place``, ``succ``, ``grasp``, ``force``, ``lift``, ``energy`` (weighted). Termination: a fall, or the box
on the floor.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch import Tensor

from hetskills_runtime.env.task import EpisodeStart, TaskStep

from . import common as C
from .task_base import PickPlaceTask, PickPlaceTaskConfig

TARGET = "pp_target"


@dataclass
class PutDownTaskConfig(PickPlaceTaskConfig):
    energy_weight: float = 2e-5
    energy_clip: float = 0.2
    min_distance: float = 0.8  # m, root to the platform's centre
    max_distance: float = 1.5
    max_bearing: float = math.pi / 4  # rad, the platform's direction from the heading
    min_surface: float = 0.4  # m
    max_surface: float = 0.9
    target_footprint: tuple[float, float] = (0.6, 0.8)  # m, local x (away from the character) and y
    place_radius: float = 0.5  # m, r_place is active within it
    rest_tolerance: float = 0.05  # m, the lowest corner to the surface
    still_speed: float = 0.1  # m/s, "stably placed"
    release_margin: float = 0.1  # m, beyond the box's half size
    success_hold_seconds: float = 1.0
    weights: tuple[float, ...] = (0.3, 0.2, 0.2, 0.1, 0.1, 0.1)  # prog, place, succ, grasp, force, lift


def placed_on(box_pos: Tensor, z_min: Tensor, top: Tensor, yaw: Tensor, footprint: tuple[float, float], tolerance: float) -> Tensor:
    """(N,) the box centre over the top (in the platform's frame) and its lowest corner within ``tolerance`` of it."""
    d = box_pos[:, :2] - top[:, :2]
    c, s = torch.cos(yaw), torch.sin(yaw)
    local = torch.stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]], -1)
    inside = (local.abs() <= torch.tensor(footprint) / 2).all(-1)
    return inside & ((z_min - top[:, 2]).abs() < tolerance)


class PutDownTask(PickPlaceTask):
    platform_names = (TARGET,)
    task_dim = C.BOX_OBSERVATION + C.PLATFORM_OBSERVATION

    def __init__(self, config: PutDownTaskConfig | None = None):
        super().__init__(config or PutDownTaskConfig())

    def platform_footprint(self, name: str) -> tuple[float, float]:
        return tuple(self.cfg.target_footprint)

    def bind(self, env) -> None:
        super().bind(env)
        n = env.num_envs
        self.start_distance = torch.ones(n)
        self.success_time = torch.full((n,), math.inf)  # s of episode time the box was first placed and released

    def start(self, ids: Tensor, options: dict | None) -> EpisodeStart:
        cfg, options, n = self.cfg, options or {}, len(ids)
        heading = self.headings(n, options)
        state = self.holding(n, heading)
        distance = torch.as_tensor(options["distance"]).float() if "distance" in options else self.uniform(n, cfg.min_distance,
                                                                                                           cfg.max_distance)
        bearing = torch.as_tensor(options["bearing"]).float() if "bearing" in options else self.uniform(n, -cfg.max_bearing,
                                                                                                        cfg.max_bearing)
        surface = torch.as_tensor(options["surface"]).float() if "surface" in options else self.uniform(n, cfg.min_surface,
                                                                                                        cfg.max_surface)
        direction = heading + bearing
        xy = distance[:, None] * torch.stack([torch.cos(direction), torch.sin(direction)], -1)
        self.place(TARGET, ids, xy, surface, direction)
        self.start_distance[ids] = (state.object_pos[:, 0, :2] - xy).norm(dim=-1)
        self.success_time[ids] = math.inf
        self.start_history(ids, state)
        return EpisodeStart(state, state.hinge_pos.clone(), torch.zeros(n, dtype=torch.float64), {})

    def task_targets(self, r, rows, root_pos: Tensor, root_rot: Tensor) -> Tensor:
        yaw = self.yaw[TARGET] if rows is None else self.yaw[TARGET][rows]
        return C.platform_observation(root_pos, root_rot, self.top(TARGET, rows), yaw)

    def evaluate(self, r, actions: Tensor, prev_action: Tensor) -> TaskStep:
        cfg, env = self.cfg, self.env
        c = self.common_terms(r)
        top = self.top(TARGET)
        box_pos = c["box_pos"]
        horizontal = (box_pos[:, :2] - top[:, :2]).norm(dim=-1)
        prog = ((self.start_distance - horizontal) / (self.start_distance + 1e-6)).clamp(0.0, 1.0)
        place = torch.where(horizontal < cfg.place_radius, torch.exp(-5.0 * (c["z_min"] - top[:, 2]).abs()), torch.zeros_like(prog))
        resting = placed_on(box_pos, c["z_min"], top, self.yaw[TARGET], tuple(cfg.target_footprint), cfg.rest_tolerance)
        still = r.object_vel[:, self.box_index].norm(dim=-1) < cfg.still_speed
        right, left = C.hands(r.body_pos)
        reach = max(cfg.box_size) / 2 + cfg.release_margin
        released = ((right - box_pos).norm(dim=-1) > reach) & ((left - box_pos).norm(dim=-1) > reach)
        now = resting & still & released
        self.success_time = torch.where(now & torch.isinf(self.success_time), env.elapsed, self.success_time)
        done = torch.isfinite(self.success_time)
        one = torch.ones_like(prog)
        raw = {"prog": prog, "place": place, "succ": now.float(), "grasp": c["grasp"], "force": c["force"],
               "lift": C.r_lift_hold(c["z_min"])}
        terms = {k: w * torch.where(done, one, v) for (k, v), w in zip(raw.items(), cfg.weights)}
        terms["energy"] = c["energy"]
        terminated = c["fallen"] | c["on_floor"]
        truncated = done & (env.elapsed >= self.success_time + cfg.success_hold_seconds - 1e-6)
        return TaskStep(sum(terms.values()), terms, terminated, truncated,
                        {"placed": done, "box_distance": horizontal, "fallen": c["fallen"], "dropped": c["on_floor"]})


def make_put_down_env(env_config=None, task: PutDownTaskConfig | None = None, seed: int = 0):
    from hetskills_runtime.env.batched import BatchedEnv

    return BatchedEnv(PutDownTask(task), env_config, seed=seed)
