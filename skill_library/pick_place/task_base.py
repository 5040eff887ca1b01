"""The episode machinery the three pick-and-place training tasks share.

World: one free :class:`~hetskills_runtime.sim.scene.Box` and the task's platforms. A platform is static
geometry, so each is a *mocap* body (as the clip chairs of ``sim/clip_scene.py``): it collides like a
fixed one and each reset moves it (:meth:`~hetskills_runtime.sim.backend.SimBackend.set_mocap`). Its
box geom is ``platform_reference_height`` tall; an episode's surface height moves the whole body up or
down (the rest sinks under the floor, where nothing touches it). The box's pose is reset through
``EpisodeStart.state.object_pos``/``object_rot``.

Start poses: :meth:`PickPlaceTask.standing` (the neutral standing pose at the origin with a heading) and
:meth:`PickPlaceTask.holding` (the same with the arms of :func:`~.common.holding_pose` and the box
between the hands). The prior's history ``H_t`` starts as the start pose repeated.

Observation groups: ``proprioception``, ``memory`` (the prior's history frames), ``task`` (the box's
:func:`~.common.box_observation` then the task's own targets); the env adds ``history``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch import Tensor

from hetskills_runtime.character import rotations as R
from hetskills_runtime.character.skeleton import NUM_DOFS, smpl_skeleton
from hetskills_runtime.env.task import NoEpisodeMemory
from hetskills_runtime.sim.backend import HumanoidState
from hetskills_runtime.sim.body_kinematics import body_state_torch
from hetskills_runtime.sim.observations import PROPRIO_DIM, proprioception, select_bodies
from hetskills_runtime.sim.scene import Box, Platform
from skill_library.text_to_motion.history import StateHistory

from . import common as C

BOX = "pp_box"


@dataclass
class PickPlaceTaskConfig:
    box_size: tuple[float, float, float] = (0.4, 0.3, 0.3)  # m, full extents (the programs' boxes)
    box_mass: float = 5.0  # kg
    box_friction: float = 1.0
    platform_reference_height: float = 1.2  # m, the mocap platforms' geometry (surfaces up to this)
    hold_height: float = 0.8  # m, the held box's centre in the holding start pose
    hold_reach: float = 0.4  # m, ahead of the pelvis
    grasp_radius: float = 0.1  # m, "both hands close"
    force_scale: float = 10.0  # N, r_force = min(|F|)/force_scale
    fall_height: float = 0.3  # m, pelvis
    floor_height: float = 0.05  # m, the box's lowest corner below this: it fell to the floor
    energy_weight: float = 1e-5  # lambda
    energy_clip: float = 0.1
    history_window: int = 60  # the prior's H_t
    history_frames: int = 6


class TaskScene:
    """The box and the mocap platforms, for :class:`~hetskills_runtime.env.batched.BatchedEnv` (its ``scene()``)."""

    def __init__(self, box: Box, platforms: list[Platform]):
        self.box, self.platforms = box, platforms

    @property
    def free_objects(self) -> list[str]:
        return [self.box.name]

    def mjcf_worldbody(self) -> list[str]:
        return [self.box.mjcf()] + [p.mjcf(mocap=True) for p in self.platforms]


class PickPlaceTask(NoEpisodeMemory):
    """Base of the three tasks; a subclass sets ``platform_names``, ``platform_footprints`` and the task parts."""

    platform_names: tuple[str, ...] = ()
    task_dim: int = C.BOX_OBSERVATION

    def __init__(self, config: PickPlaceTaskConfig):
        self.cfg = config

    def platform_footprint(self, name: str) -> tuple[float, float]:
        raise NotImplementedError

    def scene(self) -> TaskScene:
        cfg = self.cfg
        far = (0.0, 0.0, -20.0)
        box = Box(name=BOX, size=tuple(cfg.box_size), mass=cfg.box_mass, friction=cfg.box_friction, position=(0.0, 0.0, -10.0))
        platforms = [Platform(name=n, size=(*self.platform_footprint(n), cfg.platform_reference_height), position=far)
                     for n in self.platform_names]
        return TaskScene(box, platforms)

    def observation_sizes(self) -> dict[str, int]:
        return {"proprioception": PROPRIO_DIM, "memory": self.cfg.history_frames * PROPRIO_DIM, "task": self.task_dim}

    def bind(self, env) -> None:
        self.env, n, cfg = env, env.num_envs, self.cfg
        self.history = StateHistory(n, PROPRIO_DIM, cfg.history_window, cfg.history_frames)
        self.last_proprio = torch.zeros(n, PROPRIO_DIM)
        self.box_size = torch.tensor(cfg.box_size, dtype=torch.float32)
        self.surface = {p: torch.zeros(n) for p in self.platform_names}  # top heights
        self.centre = {p: torch.zeros(n, 2) for p in self.platform_names}  # top centres, xy
        self.yaw = {p: torch.zeros(n) for p in self.platform_names}
        self.box_index = list(env.model.objects).index(BOX)
        self._skel = smpl_skeleton()
        self._offsets = torch.as_tensor(self._skel.offsets, dtype=torch.float32)

    # -- episodes --------------------------------------------------------------------------
    def headings(self, n: int, options: dict) -> Tensor:
        if "heading" in options:
            return torch.as_tensor(options["heading"]).float().reshape(n)
        return (torch.rand(n, generator=self.env.generator) * 2 - 1) * math.pi

    def uniform(self, n: int, lo: float, hi: float) -> Tensor:
        return lo + torch.rand(n, generator=self.env.generator) * (hi - lo)

    def place(self, name: str, ids: Tensor, xy: Tensor, surface: Tensor, yaw: Tensor) -> None:
        """Moves platform ``name`` of environments ``ids``: its top's centre at ``xy`` (n, 2), ``surface`` (n,) m high."""
        self.centre[name][ids], self.surface[name][ids], self.yaw[name][ids] = xy.float(), surface.float(), yaw.float()
        pos = torch.cat([self.centre[name], (self.surface[name] - self.cfg.platform_reference_height)[:, None]], -1)
        self.env.sim.set_mocap(name, pos, C.yaw_quat(self.yaw[name]))

    def top(self, name: str, rows: Tensor | None = None) -> Tensor:
        """(n, 3) the top centre of platform ``name``."""
        top = torch.cat([self.centre[name], self.surface[name][:, None]], -1)
        return top if rows is None else top[rows]

    def standing(self, n: int, heading: Tensor, hinge: Tensor | None = None) -> HumanoidState:
        h = self.env.model.standing_height
        pos = torch.tensor([[0.0, 0.0, h]]).repeat(n, 1)
        hinge = torch.zeros(n, NUM_DOFS) if hinge is None else hinge.expand(n, NUM_DOFS).clone()
        zeros = torch.zeros(n, 3)
        return HumanoidState(pos, C.yaw_quat(heading), zeros, zeros.clone(), hinge, torch.zeros(n, NUM_DOFS))

    def holding(self, n: int, heading: Tensor) -> HumanoidState:
        """The standing pose at the origin with the arms around the box, the box between the hands."""
        cfg = self.cfg
        pose = C.holding_pose(tuple(float(s) for s in cfg.box_size), self.env.model.standing_height, cfg.hold_height, cfg.hold_reach)
        state = self.standing(n, heading, pose.hinge_pos)
        q = C.yaw_quat(heading)
        state.object_pos = R.quat_rotate(q, pose.box_centre.expand(n, 3))[:, None].clone()
        state.object_rot = C.yaw_quat(heading + pose.box_yaw)[:, None].clone()
        return state

    def with_box(self, state: HumanoidState, pos: Tensor, yaw: Tensor) -> HumanoidState:
        state.object_pos, state.object_rot = pos.float()[:, None].clone(), C.yaw_quat(yaw.float())[:, None]
        return state

    def start_history(self, ids: Tensor, state: HumanoidState) -> None:
        """The prior's history and the last frame: the start pose (at rest) repeated."""
        n = len(ids)
        zero = torch.zeros(n, 3)
        bodies = body_state_torch(self._skel.parents, self._offsets, state.root_pos, state.root_rot, zero, zero, state.hinge_pos,
                                  torch.zeros(n, NUM_DOFS))
        now = proprioception(bodies.pos, bodies.rot, bodies.vel, bodies.angvel)
        self.history.fill_constant(ids, now)
        self.last_proprio[ids] = now

    # -- per step ----------------------------------------------------------------------------
    def box_pose(self, r, rows: Tensor | None = None) -> tuple[Tensor, Tensor]:
        pos, rot = r.object_pos[:, self.box_index], r.object_rot[:, self.box_index]
        return (pos, rot) if rows is None else (pos[rows], rot[rows])

    def grasp(self, body_pos: Tensor, box_pos: Tensor, box_rot: Tensor):
        right, left = C.hands(body_pos)
        return C.grasp_points(box_pos, box_rot, self.box_size, right, left)

    def task_targets(self, r, rows: Tensor | None, root_pos: Tensor, root_rot: Tensor) -> Tensor:
        """The task's own part of ``task`` (after the box's 15 values)."""
        raise NotImplementedError

    def observe(self, readout, rows: Tensor | None = None) -> dict[str, Tensor]:
        r = readout
        pos, rot, vel, angvel = select_bodies(r, rows)
        memory = self.history.sample() if rows is None else self.history.sample()[rows]
        box_pos, box_rot = self.box_pose(r, rows)
        p_r, p_l, _, _ = self.grasp(pos, box_pos, box_rot)
        box = C.box_observation(pos[:, 0], rot[:, 0], box_pos, box_rot, p_r, p_l)
        task = torch.cat([box, self.task_targets(r, rows, pos[:, 0], rot[:, 0])], -1)
        return {"proprioception": proprioception(pos, rot, vel, angvel), "memory": memory, "task": task}

    def common_terms(self, r) -> dict[str, Tensor]:
        """Pushes the history and gives what the rewards share: ``z_min``, ``d_r``, ``d_l``, ``grasp``, ``force``, ``energy``,
        ``fallen``, ``on_floor``."""
        cfg = self.cfg
        self.history.push(self.last_proprio)
        self.last_proprio = proprioception(r.body_pos, r.body_rot, r.body_vel, r.body_angvel)
        box_pos, box_rot = self.box_pose(r)
        _, _, d_r, d_l = self.grasp(r.body_pos, box_pos, box_rot)
        z_min = C.lowest_corner(box_pos, box_rot, self.box_size)
        force = r.hand_force if r.hand_force is not None else torch.zeros(len(box_pos), 2)
        return {"box_pos": box_pos, "box_rot": box_rot, "z_min": z_min, "d_r": d_r, "d_l": d_l, "grasp": C.r_grasp(d_r, d_l),
                "force": C.r_force(force, d_r, d_l, cfg.grasp_radius, cfg.force_scale),
                "energy": C.energy(r.joint_power, cfg.energy_weight, cfg.energy_clip),
                "fallen": r.body_pos[:, 0, 2] < cfg.fall_height, "on_floor": z_min < cfg.floor_height}
