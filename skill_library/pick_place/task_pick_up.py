"""The pick-up training task (paper appendix "Downstream Task Rewards and Settings", Pick-and-Place, pick-up).

Episode: the character stands at the origin with a random heading; the source platform (a
``source_footprint`` top) stands ``min_distance``-``max_distance`` (0.5-1.5 m) from the root to its
centre, in a random direction, turned to face the character (its local +x pointing away), its surface
``min_surface``-``max_surface`` (0.1-0.5 m) high; the box rests on its centre, turned by up to
``box_yaw_range`` from the platform's yaw.

Task observation (heading frame): the box (:func:`~.common.box_observation`, 15) and the source
platform's top (:func:`~.common.platform_observation`, 5): 20 values.

Reward (the paper's): ``0.4 r_lift + 0.3 r_grasp + 0.2 r_force + 0.1 r_face - clip(1e-5 P, 0, 0.1)``, terms
``lift``, ``grasp``, ``force``, ``face``, ``energy`` (weighted). ``r_lift`` rises from the source surface
``h_src`` to ``target_height`` (0.8 m) of the box's lowest corner. Termination: a fall, or the box on the
floor (knocked off).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch import Tensor

from hetskills_runtime.env.task import EpisodeStart, TaskStep

from . import common as C
from .task_base import PickPlaceTask, PickPlaceTaskConfig

SOURCE = "pp_source"


@dataclass
class PickUpTaskConfig(PickPlaceTaskConfig):
    min_distance: float = 0.5  # m, root to the source platform's centre
    max_distance: float = 1.5
    min_surface: float = 0.1  # m, the source surface height
    max_surface: float = 0.5
    source_footprint: tuple[float, float] = (0.4, 0.6)  # m, local x (toward the character) and y
    box_yaw_range: float = math.pi / 6  # rad, the box on the platform
    target_height: float = 0.8  # m, h_target
    weights: tuple[float, float, float, float] = (0.4, 0.3, 0.2, 0.1)  # lift, grasp, force, face


class PickUpTask(PickPlaceTask):
    platform_names = (SOURCE,)
    task_dim = C.BOX_OBSERVATION + C.PLATFORM_OBSERVATION

    def __init__(self, config: PickUpTaskConfig | None = None):
        super().__init__(config or PickUpTaskConfig())

    def platform_footprint(self, name: str) -> tuple[float, float]:
        return tuple(self.cfg.source_footprint)

    def start(self, ids: Tensor, options: dict | None) -> EpisodeStart:
        cfg, options, n = self.cfg, options or {}, len(ids)
        heading = self.headings(n, options)
        state = self.standing(n, heading)
        distance = torch.as_tensor(options["distance"]).float() if "distance" in options else self.uniform(n, cfg.min_distance,
                                                                                                           cfg.max_distance)
        direction = (torch.as_tensor(options["direction"]).float() if "direction" in options
                     else self.uniform(n, -math.pi, math.pi))  # world angle, root to platform
        surface = torch.as_tensor(options["surface"]).float() if "surface" in options else self.uniform(n, cfg.min_surface,
                                                                                                        cfg.max_surface)
        xy = distance[:, None] * torch.stack([torch.cos(direction), torch.sin(direction)], -1)
        self.place(SOURCE, ids, xy, surface, direction)
        box_yaw = direction + (self.uniform(n, -cfg.box_yaw_range, cfg.box_yaw_range) if "box_yaw" not in options
                               else torch.as_tensor(options["box_yaw"]).float())
        box_pos = torch.cat([xy, (surface + cfg.box_size[2] / 2 + 1e-3)[:, None]], -1)
        state = self.with_box(state, box_pos, box_yaw)
        self.start_history(ids, state)
        return EpisodeStart(state, state.hinge_pos.clone(), torch.zeros(n, dtype=torch.float64), {})

    def task_targets(self, r, rows, root_pos: Tensor, root_rot: Tensor) -> Tensor:
        yaw = self.yaw[SOURCE] if rows is None else self.yaw[SOURCE][rows]
        return C.platform_observation(root_pos, root_rot, self.top(SOURCE, rows), yaw)

    def evaluate(self, r, actions: Tensor, prev_action: Tensor) -> TaskStep:
        cfg = self.cfg
        c = self.common_terms(r)
        w_lift, w_grasp, w_force, w_face = cfg.weights
        terms = {
            "lift": w_lift * C.r_lift(c["z_min"], self.surface[SOURCE], cfg.target_height),
            "grasp": w_grasp * c["grasp"],
            "force": w_force * c["force"],
            "face": w_face * C.r_face(r.body_pos[:, 0], r.body_rot[:, 0], c["box_pos"]),
            "energy": c["energy"],
        }
        reward = sum(terms.values())
        terminated = c["fallen"] | c["on_floor"]
        return TaskStep(reward, terms, terminated, torch.zeros_like(terminated),
                        {"box_height": c["z_min"] - self.surface[SOURCE], "fallen": c["fallen"], "dropped": c["on_floor"]})


def make_pick_up_env(env_config=None, task: PickUpTaskConfig | None = None, seed: int = 0):
    from hetskills_runtime.env.batched import BatchedEnv

    return BatchedEnv(PickUpTask(task), env_config, seed=seed)
