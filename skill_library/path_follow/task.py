"""The path-follow training task (paper appendix "Downstream Task Rewards and Settings", Path Follow).

An episode starts from the standing pose at the origin with a random heading or, with probability
``moving_start_probability`` (training only; evaluation starts standing), from a uniform frame of a
walking clip of the library's train split (``moving_start_content``), with that clip's preceding 2 s as
the prior's history: the shipped text-to-motion prior walks on from such a state but does not start
walking from standing (docs/text_to_motion.md), so standing starts alone give PPO no walking to steer.
Either way it draws a random
2-D path: a polyline of ``num_waypoints`` points starting at the root, each segment turned by at
most ``max_turn`` from the previous one (the first from the character's heading), ``min_length`` to
``max_length`` (5-10 m) long in all. A target moves along it: from rest, accelerating at
``acceleration`` (the paper's maximum, 2 m/s^2) up to a cruising speed drawn per episode in
``[min_speed, max_speed]`` (the paper's maximum is 5 m/s; the default range is walking pace).

Observation groups: ``proprioception`` (``s_t``), ``memory`` (``H_t``: the prior's history frames,
a :class:`~skill_library.text_to_motion.history.StateHistory` of ``history_window`` /
``history_frames``), ``task`` (the target now and at ``preview_seconds`` steps ahead, ``(x, y)`` of
each relative to the root in the heading frame: ``2 * future_points`` values); the env adds
``history`` (``a_{t-1}``).

Reward (the paper's): ``r = exp(-||p_target^xy - p_root^xy||^2) - clip(lambda * P_leg, 0, 0.1)`` with
``P_leg = sum |tau_i qdot_i|`` over the 24 leg hinges (hips, knees, ankles, toes) and
``lambda = 1e-5``; terms ``track`` and ``energy``. Termination: the root more than
``termination_distance`` (the paper: 1.5 m) from the current target horizontally, or a fall (the
pelvis below ``fall_height``, 0.3 m). Truncation: the target has reached the path's end and stayed
there ``hold_seconds``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import torch
from torch import Tensor

from hetskills_runtime.character import rotations as R
from hetskills_runtime.character.skeleton import part_dof_indices
from hetskills_runtime.env.task import EpisodeStart, NoEpisodeMemory, TaskStep
from hetskills_runtime.motion.library import Manifest, MotionLibrary
from hetskills_runtime.sim.backend import HumanoidState, reference_to_sim_state
from hetskills_runtime.sim.observations import PROPRIO_DIM, proprioception, select_bodies
from skill_library.text_to_motion.history import StateHistory, preceding_frames
from skill_library.text_to_motion.task import neutral_state, standing_proprioception

__all__ = ["PathFollowTask", "PathFollowTaskConfig", "path_observation", "arc_length", "point_on_path", "path_targets", "end_time", "walking_library",
           "LEG_DOFS"]

_PARTS5 = part_dof_indices(5)
LEG_DOFS = sorted(_PARTS5["left_leg"] + _PARTS5["right_leg"])  # 24 hinges


@dataclass
class PathFollowTaskConfig:
    num_waypoints: int = 5  # polyline points, the first at the root
    min_length: float = 5.0  # m, the whole path
    max_length: float = 10.0
    max_turn: float = math.pi / 3  # rad, between segments (the first: from the heading)
    min_speed: float = 0.8  # m/s, the target's cruising speed
    max_speed: float = 1.6  # the paper's limit is 5.0
    acceleration: float = 2.0  # m/s^2 (the paper's maximum)
    future_points: int = 5  # targets in the task observation: now and every preview_seconds after
    preview_seconds: float = 0.5
    termination_distance: float = 1.5  # m, root to the current target (the paper's)
    fall_height: float = 0.3  # m, pelvis
    hold_seconds: float = 1.0  # after the target reached the end
    energy_weight: float = 1e-5  # lambda
    energy_clip: float = 0.1
    history_window: int = 60  # the prior's H_t
    history_frames: int = 6
    moving_start_probability: float = 0.0  # episodes that start mid-walk (needs the library)
    moving_start_content: list[str] = field(default_factory=lambda: ["walk", "walk-turn-left", "walk-turn-right"])


def arc_length(points: Tensor) -> Tensor:
    """(n, P) cumulative length at each waypoint of polylines (n, P, 2), 0 at the first."""
    seg = (points[:, 1:] - points[:, :-1]).norm(dim=-1)
    return torch.cat([torch.zeros_like(seg[:, :1]), seg.cumsum(1)], 1)


def point_on_path(points: Tensor, cumulative: Tensor, s: Tensor) -> Tensor:
    """(n, ..., 2): the point at arc length ``s`` (n, ...) along each polyline (clamped to its ends)."""
    n, p = cumulative.shape
    flat = s.reshape(n, -1)
    s_c = flat.clamp(min=0.0).minimum(cumulative[:, -1:])
    seg = (torch.searchsorted(cumulative.contiguous(), s_c.contiguous(), right=True) - 1).clamp(0, p - 2)
    s0 = cumulative.gather(1, seg)
    length = (cumulative.gather(1, seg + 1) - s0).clamp_min(1e-9)
    u = ((s_c - s0) / length).clamp(0, 1).unsqueeze(-1)
    a = points.gather(1, seg.unsqueeze(-1).expand(-1, -1, 2))
    b = points.gather(1, (seg + 1).unsqueeze(-1).expand(-1, -1, 2))
    return (a + u * (b - a)).reshape(*s.shape, 2)


def path_observation(root_pos: Tensor, root_rot: Tensor, targets: Tensor) -> Tensor:
    """(n, 2K): targets (n, K, 2) relative to the root, in the root's heading frame."""
    yaw = R.heading_angle(root_rot)
    c, s = torch.cos(yaw)[:, None], torch.sin(yaw)[:, None]
    d = targets - root_pos[:, None, :2]
    local = torch.stack([c * d[..., 0] + s * d[..., 1], -s * d[..., 0] + c * d[..., 1]], -1)
    return local.reshape(len(root_pos), -1)


def target_distance(t: Tensor, speed: Tensor, acceleration: float, start_speed: Tensor | float = 0.0) -> Tensor:
    """Arc length covered at time ``t``: from ``start_speed`` (<= ``speed``; 0: rest) accelerate at ``acceleration`` to ``speed``, then cruise."""
    v0 = torch.as_tensor(start_speed, dtype=speed.dtype)
    ramp = (speed - v0) / acceleration
    return torch.where(t < ramp, v0 * t + 0.5 * acceleration * t**2, v0 * ramp + 0.5 * acceleration * ramp**2 + speed * (t - ramp))


def path_targets(points: Tensor, cumulative: Tensor, speed: Tensor, t: Tensor, acceleration: float, future_points: int,
                 preview_seconds: float, start_speed: Tensor | float = 0.0) -> Tensor:
    """(n, K, 2): the moving target at ``t`` (n,) and every ``preview_seconds`` after, K = ``future_points``."""
    ahead = t.float()[:, None] + preview_seconds * torch.arange(future_points, dtype=torch.float32)
    v0 = torch.as_tensor(start_speed, dtype=torch.float32)
    v0 = v0[:, None] if v0.ndim else v0
    return point_on_path(points, cumulative, target_distance(ahead, speed[:, None], acceleration, v0))


def end_time(cumulative: Tensor, speed: Tensor, acceleration: float, start_speed: Tensor | float = 0.0) -> Tensor:
    """(n,) seconds until the target reaches each path's end."""
    a, v, length = acceleration, speed, cumulative[:, -1]
    v0 = torch.as_tensor(start_speed, dtype=speed.dtype)
    ramp = (v - v0) / a
    ramp_length = v0 * ramp + 0.5 * a * ramp**2
    return torch.where(length < ramp_length, ((v0**2 + 2 * a * length).sqrt() - v0) / a, ramp + (length - ramp_length) / v)


class PathFollowTask(NoEpisodeMemory):
    """``library``: the clips of moving starts (required when ``moving_start_probability > 0``)."""

    def __init__(self, config: PathFollowTaskConfig | None = None, library: MotionLibrary | None = None):
        self.cfg = config or PathFollowTaskConfig()
        if self.cfg.moving_start_probability > 0 and library is None:
            raise ValueError("task.moving_start_probability > 0 needs a motion library of walking clips (make_path_follow_env loads one)")
        self.library = library

    def observation_sizes(self) -> dict[str, int]:
        return {"proprioception": PROPRIO_DIM, "memory": self.cfg.history_frames * PROPRIO_DIM, "task": 2 * self.cfg.future_points}

    def scene(self):
        return None

    def bind(self, env) -> None:
        self.env, n, p = env, env.num_envs, self.cfg.num_waypoints
        self.history = StateHistory(n, PROPRIO_DIM, self.cfg.history_window, self.cfg.history_frames)
        self.points = torch.zeros(n, p, 2)
        self.cumulative = torch.zeros(n, p)
        self.speed = torch.ones(n)
        self.start_speed = torch.zeros(n)  # the target's, at the episode's start: the walker's speed on moving starts
        self.last_proprio = torch.zeros(n, PROPRIO_DIM)

    # -- episodes --------------------------------------------------------------------------
    def draw_paths(self, root_xy: Tensor, heading: Tensor) -> Tensor:
        """(n, P, 2) random polylines starting at ``root_xy`` (n, 2), the first segment near ``heading`` (n,)."""
        cfg, g, n = self.cfg, self.env.generator, len(root_xy)
        segments = cfg.num_waypoints - 1
        turns = (torch.rand(n, segments, generator=g) * 2 - 1) * cfg.max_turn
        angles = heading[:, None] + turns.cumsum(1)
        total = cfg.min_length + torch.rand(n, generator=g) * (cfg.max_length - cfg.min_length)
        share = 0.5 + torch.rand(n, segments, generator=g)
        lengths = total[:, None] * share / share.sum(1, keepdim=True)
        steps = torch.stack([torch.cos(angles), torch.sin(angles)], -1) * lengths[..., None]
        return torch.cat([root_xy[:, None], root_xy[:, None] + steps.cumsum(1)], 1)

    def moving_starts(self, n: int) -> tuple[HumanoidState, Tensor, Tensor]:
        """``n`` mid-walk starts: the states, their proprioception (n, 289) and their 2 s of history (n, window, 289)."""
        lib, g, dt, window = self.library, self.env.generator, self.env.dt, self.cfg.history_window
        clips = torch.randint(len(lib), (n,), generator=g)
        earliest = window * dt
        span = (lib.durations[clips].double() - earliest - dt).clamp_min(0.0)
        times = earliest + torch.rand(n, generator=g, dtype=torch.float64) * span
        past = lib.state(*preceding_frames(clips, times, window, dt))
        frames = proprioception(past.body_pos, past.body_rot, past.body_vel, past.body_angvel).reshape(n, window, PROPRIO_DIM)
        ref = lib.state(clips, times)
        now = proprioception(ref.body_pos, ref.body_rot, ref.body_vel, ref.body_angvel)
        return reference_to_sim_state(ref, 0.01), now, frames

    def start(self, ids: Tensor, options: dict | None) -> EpisodeStart:
        env, cfg, options, n = self.env, self.cfg, options or {}, len(ids)
        g = env.generator
        heading = torch.as_tensor(options["heading"]).float() if "heading" in options else (torch.rand(n, generator=g) * 2 - 1) * math.pi
        base = neutral_state(n, env.model.standing_height)
        axis = torch.tensor([0.0, 0.0, 1.0]).expand(n, 3)
        state = HumanoidState(base.root_pos, R.quat_from_axis_and_angle(axis, heading), base.root_vel, base.root_angvel,
                              base.hinge_pos, base.hinge_vel)
        now = standing_proprioception(n, env.model.standing_height)  # heading-frame features: the same for every heading
        frames = now[:, None].expand(-1, cfg.history_window, -1).clone()
        moving = torch.zeros(n, dtype=torch.bool)
        if cfg.moving_start_probability > 0 and not ("heading" in options or "points" in options):  # else a start the caller fixed
            moving = torch.rand(n, generator=g) < cfg.moving_start_probability
        if moving.any():
            walk, walk_now, walk_frames = self.moving_starts(int(moving.sum()))
            state.assign(moving, walk)
            heading[moving] = R.heading_angle(walk.root_rot)
            now[moving], frames[moving] = walk_now, walk_frames
        points = torch.as_tensor(options["points"]).float() if "points" in options else self.draw_paths(state.root_pos[:, :2], heading)
        self.points[ids] = points
        self.cumulative[ids] = arc_length(points)
        speed = options.get("speed")
        self.speed[ids] = (torch.as_tensor(speed).float() if speed is not None
                           else cfg.min_speed + torch.rand(n, generator=g) * (cfg.max_speed - cfg.min_speed))
        self.start_speed[ids] = torch.where(moving, state.root_vel[:, :2].norm(dim=-1).float(), 0.0).minimum(self.speed[ids])
        self.history.fill(ids, frames)
        self.last_proprio[ids] = now
        return EpisodeStart(state, state.hinge_pos.clone(), torch.zeros(n, dtype=torch.float64), {"moving": moving})

    # -- targets -----------------------------------------------------------------------------
    def targets(self, rows: Tensor | None = None, times: Tensor | None = None) -> Tensor:
        """(n, K, 2) the target now and ``preview_seconds`` apart after, of ``rows`` (default all)."""
        cfg = self.cfg
        t = (self.env.elapsed if times is None else times).float()
        pts, cum, speed, v0 = self.points, self.cumulative, self.speed, self.start_speed
        if rows is not None:
            t, pts, cum, speed, v0 = t[rows], pts[rows], cum[rows], speed[rows], v0[rows]
        return path_targets(pts, cum, speed, t, cfg.acceleration, cfg.future_points, cfg.preview_seconds, v0)

    def observe(self, readout, rows: Tensor | None = None) -> dict[str, Tensor]:
        r = readout
        pos, rot, vel, angvel = select_bodies(r, rows)
        memory = self.history.sample() if rows is None else self.history.sample()[rows]
        task = path_observation(pos[:, 0], rot[:, 0], self.targets(rows))
        return {"proprioception": proprioception(pos, rot, vel, angvel), "memory": memory, "task": task}

    def evaluate(self, r, actions: Tensor, prev_action: Tensor) -> TaskStep:
        cfg, env = self.cfg, self.env
        self.history.push(self.last_proprio)
        self.last_proprio = proprioception(r.body_pos, r.body_rot, r.body_vel, r.body_angvel)
        target = self.targets()[:, 0]
        distance = (target - r.body_pos[:, 0, :2]).norm(dim=-1)
        track = torch.exp(-(distance**2))
        power = (r.actuator_force[:, LEG_DOFS] * r.hinge_vel[:, LEG_DOFS]).abs().sum(-1)
        energy = -(cfg.energy_weight * power).clamp(0.0, cfg.energy_clip)
        fallen = r.body_pos[:, 0, 2] < cfg.fall_height
        terminated = (distance > cfg.termination_distance) | fallen
        truncated = env.elapsed >= end_time(self.cumulative, self.speed, cfg.acceleration, self.start_speed) + cfg.hold_seconds
        return TaskStep(track + energy, {"track": track, "energy": energy}, terminated, truncated,
                        {"target_distance": distance, "fallen": fallen})




def walking_library(content: list[str], folder=None) -> MotionLibrary:
    """The train clips of the library (default: the built one) whose content is one of ``content``."""
    from hetskills_runtime.motion.build import default_library_dir

    folder = folder or default_library_dir()
    wanted = set(content)
    ids = [e.id for e in Manifest.read(folder).clips if e.split == "train" and e.tags.get("content") in wanted]
    if not ids:
        raise ValueError(f"task.moving_start_content: no train clips of {sorted(wanted)} in {folder}")
    return MotionLibrary(folder, clip_ids=ids)


def make_path_follow_env(env_config=None, task: PathFollowTaskConfig | None = None, seed: int = 0, library: MotionLibrary | None = None):
    """The path-follow env; with moving starts and no ``library``, the built library's walking clips."""
    from hetskills_runtime.env.batched import BatchedEnv

    task = task or PathFollowTaskConfig()
    if task.moving_start_probability > 0 and library is None:
        library = walking_library(task.moving_start_content)
    return BatchedEnv(PathFollowTask(task, library), env_config, seed=seed)
