"""The furniture a library's clips were captured with, placed in each environment's world.

A clip's manifest entry may carry scene objects (``ClipEntry.scene``, fitted from its motion by
``motion/scene_fit.py``): the chair of a sitting clip, the couch (a platform) of a lying one.
One world serves every clip, so the model holds, per kind, K mocap bodies (K = the most any
clip has), and each reset moves an environment's bodies to its new clip's poses; an
environment whose clip has fewer parks the rest far below the floor. Mocap bodies collide like
static geometry but can move between episodes.

Each kind has one fixed geometry, built at a reference height; a clip's height moves the
whole body up or down (the rest of it sinks under the floor, where nothing touches it):

- chair: a :class:`~..scene.Chair` (back 0.45 m) at seat height ``REFERENCE_SEAT_HEIGHT`` with the
  seat size of the clip's chair (``seat_size``; the fit gives every seat the default 0.6 x 0.45 m,
  ``motion/scene_fit.py``): one mocap body per chair slot and seat size present, ``clip_chair<k>`` for
  the default size and ``clip_chair<k>d<depth cm>w<width cm>`` for others (a library fitted with other
  seats); a clip uses the body of its chair's size and parks the rest;
- couch: a :class:`~..scene.Platform` of the clip's footprint (the fit uses one fixed
  footprint) and ``REFERENCE_COUCH_HEIGHT`` tall.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch import Tensor

from ..character import rotations as R
from .backend import SimBackend
from .scene import Chair, Platform, Scene

REFERENCE_SEAT_HEIGHT = 0.45
_DEFAULT_SEAT = tuple(Chair.model_fields["seat_size"].default)
REFERENCE_COUCH_HEIGHT = 1.0
PARKED_POSITION = (0.0, 0.0, -20.0)


@dataclass(frozen=True)
class _Kind:
    kind: str  # the scene object kind in ClipEntry.scene
    prefix: str  # mocap body names: <prefix><k>

    def parse(self, obj: dict):
        return Chair.model_validate(obj) if self.kind == "chair" else Platform.model_validate(obj)

    def lift(self, obj) -> float:
        """How far the fixed geometry moves up to put this object's surface where the clip has it."""
        if self.kind == "chair":
            return obj.seat_height - REFERENCE_SEAT_HEIGHT
        return obj.size[2] - REFERENCE_COUCH_HEIGHT

    def variant(self, obj) -> tuple[int, int] | None:
        """Which body of a slot ``obj`` takes: a chair's seat size in cm; None: one body per slot (couches)."""
        if self.kind != "chair":
            return None
        return round(100 * obj.seat_size[0]), round(100 * obj.seat_size[1])

    def body_name(self, k: int, variant: tuple[int, int] | None) -> str:
        if variant is None or variant == tuple(round(100 * v) for v in _DEFAULT_SEAT):
            return f"{self.prefix}{k}"
        return f"{self.prefix}{k}d{variant[0]}w{variant[1]}"

    def mjcf(self, name: str, template, variant: tuple[int, int] | None = None) -> str:
        if self.kind == "chair":
            size = _DEFAULT_SEAT if variant is None else (variant[0] / 100, variant[1] / 100)
            return Chair(name=name, position=PARKED_POSITION, seat_height=REFERENCE_SEAT_HEIGHT, seat_size=size).mjcf(mocap=True)
        size = (template.size[0], template.size[1], REFERENCE_COUCH_HEIGHT)
        return Platform(name=name, position=PARKED_POSITION, size=size, rgba=(0.45, 0.5, 0.62, 1.0)).mjcf(mocap=True)


KINDS = (_Kind("chair", "clip_chair"), _Kind("platform", "clip_couch"))


class ClipFurniture:
    """Per-clip poses (C, K, 3)/(C, K, 4) of each kind's K mocap bodies."""

    def __init__(self, scenes: list[list[dict]]):
        self.names: list[str] = []
        self._bodies: list[str] = []
        self._xml: list[str] = []
        pos_rows, rot_rows = [], []
        for kind in KINDS:
            objects = [[kind.parse(o) for o in objs if o.get("kind") == kind.kind] for objs in scenes]
            template = next((o[0] for o in objects if o), None)
            slots = sorted({(k, kind.variant(o)) for objs in objects for k, o in enumerate(objs)},
                           key=lambda s: (s[0], kind.body_name(s[0], s[1]) != f"{kind.prefix}{s[0]}", s[1] or (0, 0)))  # the default first
            for k, variant in slots:
                name = kind.body_name(k, variant)
                self.names.append(name)
                self._xml.append(kind.mjcf(name, template, variant))
                pos = torch.tensor(PARKED_POSITION).repeat(len(scenes), 1)
                rot = torch.tensor([1.0, 0.0, 0.0, 0.0]).repeat(len(scenes), 1)
                for c, clip_objects in enumerate(objects):
                    if k < len(clip_objects) and kind.variant(clip_objects[k]) == variant:
                        obj = clip_objects[k]
                        x, y, z = obj.position
                        pos[c] = torch.tensor([x, y, z + kind.lift(obj)])
                        rot[c] = torch.tensor([math.cos(obj.yaw / 2), 0.0, 0.0, math.sin(obj.yaw / 2)])
                pos_rows.append(pos)
                rot_rows.append(rot)
        self.count = len(self.names)
        self.pos = torch.stack(pos_rows, 1) if pos_rows else torch.zeros(len(scenes), 0, 3)
        self.rot = torch.stack(rot_rows, 1) if rot_rows else torch.zeros(len(scenes), 0, 4)

    def mjcf_worldbody(self) -> list[str]:
        return list(self._xml)

    def place(self, sim: SimBackend, clip_of_env: Tensor, yaw: Tensor | None = None, shift: Tensor | None = None,
              lift: Tensor | None = None) -> None:
        """Moves every environment's furniture to that of its clip; with ``yaw`` (N,) and ``shift`` (N, 2),
        turned about Z and moved as the clip's reference was (a clip aligned to where an episode starts);
        with ``lift`` (N,), each environment's chairs raised that much more (m: another seat height; couches stay)."""
        for k, name in enumerate(self.names):
            pos, rot = self.pos[clip_of_env, k], self.rot[clip_of_env, k]
            if lift is not None and name.startswith(KINDS[0].prefix):
                pos = pos.clone()
                pos[:, 2] += lift.to(pos)
            if yaw is not None:
                q = torch.stack([torch.cos(yaw / 2), torch.zeros_like(yaw), torch.zeros_like(yaw), torch.sin(yaw / 2)], -1)
                pos = R.quat_rotate(q, pos)
                pos[:, :2] += shift
                rot = R.quat_mul(q, rot)
            sim.set_mocap(name, pos, rot)


class CombinedScene:
    """A program or task scene plus the clip furniture, as one object for :class:`~..model.SimModel`."""

    def __init__(self, scene: Scene | None, furniture: ClipFurniture):
        self.scene, self.furniture = scene, furniture

    def mjcf_worldbody(self) -> list[str]:
        return (list(self.scene.mjcf_worldbody()) if self.scene is not None else []) + self.furniture.mjcf_worldbody()

    def __getattr__(self, name: str):  # free_objects, initial_object_pose, ... of the program scene
        if self.scene is None:
            raise AttributeError(name)
        return getattr(self.scene, name)
