"""Terminate predicates evaluated on the batched simulation state, once per control step.

:class:`TerminateEvaluator` holds one unit's predicate tree and the per-environment
"consecutive frames" counters; :meth:`TerminateEvaluator.update` returns, per environment,
whether the unit ended, whether that is a failure (a timeout) and the predicate's name.
"""

from __future__ import annotations

from dataclasses import dataclass

import math

import torch
from torch import Tensor

from ..character.rotations import quat_to_matrix
from ..character.skeleton import body_index
from ..sim.scene import Scene, StrikeTarget
from .models import AllOf, AnyOf, Duration, KnockedDown, Lifted, Never, Placed, Reached, RelativeLocation, ScheduleComplete, Timeout


@dataclass
class StepContext:
    """What the predicates look at, for N environments."""

    body_pos: Tensor  # (N, 24, 3)
    object_pos: dict[str, Tensor]  # free object name -> (N, 3)
    object_rot: dict[str, Tensor]  # free object name -> (N, 4)
    elapsed: Tensor  # (N,) seconds since the unit started
    schedule_done: Tensor  # (N,) bool
    start_object_pos: dict[str, Tensor]  # free object positions at the unit start
    # free object rotations at the unit start; None (or an object missing) falls back to the scene's
    # initial rotation of that object
    start_object_rot: dict[str, Tensor] | None = None


def _box_drop(box, rot: Tensor) -> Tensor:
    """(N,) how far the lowest corner of ``box`` lies below its centre, at wxyz rotations ``rot`` (N, 4).

    The corners are at ``R @ (±hx, ±hy, ±hz)``; the lowest has ``z = -sum_j |R[2, j]| h_j``."""
    half = torch.tensor(box.size, dtype=rot.dtype, device=rot.device) / 2
    return (quat_to_matrix(rot)[..., 2, :].abs() * half).sum(-1)


class TerminateEvaluator:
    def __init__(self, predicate, scene: Scene, num_envs: int):
        self.root = predicate
        self.scene = scene
        self.counters: dict[int, Tensor] = {}
        self.num_envs = num_envs

    def _held(self, pred, now: Tensor, frames: int) -> Tensor:
        count = self.counters.get(id(pred), torch.zeros(self.num_envs, dtype=torch.long))
        count = torch.where(now, count + 1, torch.zeros_like(count))
        self.counters[id(pred)] = count
        return count >= frames

    def _point(self, location, ctx: StepContext) -> Tensor:
        """(N, 2) world xy of a Location."""
        if isinstance(location, str):
            return self._object_xy(location, ctx)
        if isinstance(location, RelativeLocation):
            obj = self.scene.object(location.object)
            base = self._object_xy(location.object, ctx)
            yaw = getattr(obj, "yaw", 0.0)
            dx, dy = location.offset
            off = torch.tensor([dx * math.cos(yaw) - dy * math.sin(yaw), dx * math.sin(yaw) + dy * math.cos(yaw)])
            return base + off
        xy = torch.tensor(list(location)[:2], dtype=torch.float32)
        return xy.expand(self.num_envs, 2)

    def _object_xy(self, name: str, ctx: StepContext) -> Tensor:
        if name in ctx.object_pos:
            return ctx.object_pos[name][:, :2]
        obj = self.scene.object(name)
        first = obj.points[0] if hasattr(obj, "points") else obj.position[:2]
        return torch.tensor(list(first)[:2], dtype=torch.float32).expand(self.num_envs, 2)

    def _start_rot(self, name: str, ctx: StepContext) -> Tensor:
        """(N, 4) wxyz rotation of free object ``name`` at the unit start."""
        if ctx.start_object_rot is not None and name in ctx.start_object_rot:
            return ctx.start_object_rot[name]
        like = ctx.object_rot[name]
        quat = torch.tensor(self.scene.object(name).quat, dtype=like.dtype, device=like.device)
        return quat.expand(like.shape[0], 4)

    def _eval(self, pred, ctx: StepContext) -> tuple[Tensor, Tensor, list[str]]:
        """(ended, failed, reason per env) for one predicate node."""
        n = self.num_envs
        no = torch.zeros(n, dtype=torch.bool)
        if isinstance(pred, (AnyOf, AllOf)):
            parts = [self._eval(p, ctx) for p in pred.of]
            ended = torch.stack([p[0] for p in parts])  # (K, N)
            failed = torch.stack([p[1] & p[0] for p in parts])
            if isinstance(pred, AnyOf):
                # the first member that holds names the end and says whether it is a failure
                first = ended.to(torch.uint8).argmax(0)  # (N,): the first maximum, 0 where none holds
                any_ended = ended.any(0)
                fail = failed.gather(0, first[None])[0] & any_ended
                reasons = [parts[k][2][e] if hit else "" for e, (k, hit) in enumerate(zip(first.tolist(), any_ended.tolist()))]
                return any_ended, fail, reasons
            all_ended = ended.all(0)
            return all_ended, failed.any(0) & all_ended, ["all(" + ", ".join(p.kind for p in pred.of) + ")"] * n
        if isinstance(pred, Timeout):
            ended = ctx.elapsed >= pred.seconds - 1e-6
            return ended, ended.clone(), ["timeout"] * n
        if isinstance(pred, Duration):
            return ctx.elapsed >= pred.seconds - 1e-6, no, ["duration"] * n
        if isinstance(pred, ScheduleComplete):
            return ctx.schedule_done.clone(), no, ["schedule_complete"] * n
        if isinstance(pred, Never):
            return no, no, ["never"] * n
        if isinstance(pred, Reached):
            target = self._point(pred.target, ctx)
            near = (ctx.body_pos[:, body_index(pred.body), :2] - target).norm(dim=-1) <= pred.radius
            return self._held(pred, near, pred.frames), no, ["reached"] * n
        if isinstance(pred, Lifted):
            # the lowest corner now against the lowest corner at the unit start
            box = self.scene.object(pred.object)
            drop = _box_drop(box, ctx.object_rot[pred.object])
            start_drop = _box_drop(box, self._start_rot(pred.object, ctx))
            rise = (ctx.object_pos[pred.object][:, 2] - ctx.start_object_pos[pred.object][:, 2]) - (drop - start_drop)
            return self._held(pred, rise >= pred.height, pred.frames), no, ["lifted"] * n
        if isinstance(pred, Placed):
            platform = self.scene.object(pred.on)
            top = torch.tensor(platform.top, dtype=torch.float32)
            box = self.scene.object(pred.object)
            pos = ctx.object_pos[pred.object]
            # the box centre in the platform's frame (turned by its yaw), against the top's half extents
            half = torch.tensor(platform.size[:2], dtype=torch.float32) / 2
            yaw = getattr(platform, "yaw", 0.0)
            c, s = math.cos(yaw), math.sin(yaw)
            d = pos[:, :2] - top[:2]
            local = torch.stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]], -1)
            inside = (local.abs() <= half).all(-1)
            # the box's lowest corner (rotated) rests on the top, within 5 cm
            lowest = pos[:, 2] - _box_drop(box, ctx.object_rot[pred.object])
            resting = (lowest - top[2]).abs() < 0.05
            on = inside & resting
            if pred.released:
                hands = ctx.body_pos[:, [body_index("L_Hand"), body_index("R_Hand")]]
                on &= ((hands - pos[:, None]).norm(dim=-1) > max(box.size) / 2 + 0.1).all(-1)
            return self._held(pred, on, pred.frames), no, ["placed"] * n
        if isinstance(pred, KnockedDown):
            tilt = StrikeTarget.tilt_angle(ctx.object_rot[pred.object])
            down = tilt >= math.radians(pred.angle)
            return self._held(pred, down, pred.frames), no, ["knocked_down"] * n
        raise TypeError(f"unsupported terminate predicate {type(pred).__name__}")

    def update(self, ctx: StepContext) -> tuple[Tensor, Tensor, list[str]]:
        return self._eval(self.root, ctx)
