"""The objects a library's clips were captured with, placed in each environment's world.

A clip's manifest entry may carry scene objects (``ClipEntry.scene``: the chair of a sitting
clip, fitted from its motion). One world serves every clip, so the model holds K mocap chairs
(K = the most any clip has), and each reset moves an environment's chairs to its new clip's
poses; an environment whose clip has fewer chairs parks the rest far below the floor. Mocap
bodies collide like static geometry but can move between episodes.

The fixed geometry is the default :class:`~..scene.Chair` (seat 0.45 x 0.45 m, back 0.45 m)
built at ``REFERENCE_SEAT_HEIGHT``; a clip's seat height moves the whole chair up or down.
"""

from __future__ import annotations

import math

import torch
from torch import Tensor

from ..backend import SimBackend
from ..scene import Chair, Scene

REFERENCE_SEAT_HEIGHT = 0.45
PARKED_POSITION = (0.0, 0.0, -20.0)


class ClipChairs:
    """Per-clip chair poses (C, K, 3)/(C, K, 4) and the K mocap bodies that carry them."""

    def __init__(self, scenes: list[list[dict]]):
        chairs = [[Chair.model_validate(o) for o in objects if o.get("kind") == "chair"] for objects in scenes]
        self.count = max((len(c) for c in chairs), default=0)
        self.names = [f"clip_chair{k}" for k in range(self.count)]
        num_clips = len(chairs)
        self.pos = torch.tensor(PARKED_POSITION).repeat(num_clips, self.count, 1)
        self.rot = torch.tensor([1.0, 0.0, 0.0, 0.0]).repeat(num_clips, self.count, 1)
        for c, clip_chairs in enumerate(chairs):
            for k, chair in enumerate(clip_chairs):
                x, y, z = chair.position
                self.pos[c, k] = torch.tensor([x, y, z + chair.seat_height - REFERENCE_SEAT_HEIGHT])
                self.rot[c, k] = torch.tensor([math.cos(chair.yaw / 2), 0.0, 0.0, math.sin(chair.yaw / 2)])
        self.has_chair = torch.tensor([bool(c) for c in chairs], dtype=torch.bool)

    def mjcf_worldbody(self) -> list[str]:
        return [
            Chair(name=name, position=PARKED_POSITION, seat_height=REFERENCE_SEAT_HEIGHT).mjcf(mocap=True)
            for name in self.names
        ]

    def place(self, sim: SimBackend, clip_of_env: Tensor) -> None:
        """Moves every environment's chairs to those of its clip."""
        for k, name in enumerate(self.names):
            sim.set_mocap(name, self.pos[clip_of_env, k], self.rot[clip_of_env, k])


class CombinedScene:
    """A program or task scene plus the clip chairs, as one object for :class:`~..model.SimModel`."""

    def __init__(self, scene: Scene | None, chairs: ClipChairs):
        self.scene, self.chairs = scene, chairs

    def mjcf_worldbody(self) -> list[str]:
        return (list(self.scene.mjcf_worldbody()) if self.scene is not None else []) + self.chairs.mjcf_worldbody()

    def __getattr__(self, name: str):  # free_objects, initial_object_pose, ... of the program scene
        if self.scene is None:
            raise AttributeError(name)
        return getattr(self.scene, name)
