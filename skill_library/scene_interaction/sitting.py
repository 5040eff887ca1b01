"""The issue's sit evaluation of the HSI skill: sit down on chairs at random poses and heights, then stand up.

Each episode puts one chair (the default :class:`~hetskills_runtime.sim.scene.Chair` geometry, a mocap
body of :class:`~hetskills_runtime.sim.clip_scene.ClipFurniture` lifted to its seat height) at a random
pose (position in a 4 m square, yaw uniform) with a seat height uniform in ``heights`` ([0.40, 0.55] m;
so almost every chair is one no clip had), and starts the humanoid standing still ``distance``
(0.6-1.0 m) in front of the seat, facing a random direction, in the skill's ``turn`` pose (the frame
0.5 s before the seated run of the first chair clip that has one, its velocities zeroed). The skill then runs its
schedule as a program unit would (:meth:`SceneInteractionSkill.goal` on a
:class:`~.skill.SeatSchedule` whose targets are :meth:`SceneInteractionSkill._target` placed on each
episode's own chair): ``turn`` (1.5 s), ``sit`` (2.5 s), ``sit`` again for ``hold`` (1 s: the schedule
semantics make target i due at the sum of the durations up to i, so without a hold the character
would be sent toward ``stand`` as soon as it reaches the seat; 0 leaves it out), ``stand`` (2 s).

Success per episode (:func:`sitting_success`, a pure function of the pelvis trace): **sat** -- the
pelvis within ``SEAT_RADIUS`` (10 cm, horizontally) of the seat's *rest point* and above the seat top
for at least ``SIT_SECONDS`` (1 s) without a break. The rest point is where the clips' pelvis joint
rests on that chair: the ``sit`` target's pelvis, placed on the episode's chair. The issue says "the
seat centre"; the pelvis *joint* of a seated SMPL body sits ahead of the buttocks' contact, and on the
library's SAMP fits it is about 10 cm ahead of the fitted 0.6 m seat's geometric centre (``target_distance_m``
reports it), so the geometric centre would fail a policy that sits exactly as the clips do; **stood** -- afterwards, by the schedule's end, the
pelvis back above seat height + ``STAND_MARGIN`` (0.25 m); **fell** -- the pelvis below the
executor's ``FALL_HEIGHT`` (0.3 m; a fall of the humanoid, which has no reference here to measure
the tracking code's 0.5 m mean body error against) or the simulation faulted, at any step.
Success = sat and stood and not fell. Reported: success, sat and stood rates, mean seated seconds
(the longest on-seat run), success per seat-height bin, and the sit target's own pelvis distance from
the geometric seat centre (``target_distance_m``, the rest point's offset; see above).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace
from types import SimpleNamespace

import numpy as np
import torch
from torch import Tensor

from hetskills_runtime.env.batched import BatchedEnv, EnvConfig
from hetskills_runtime.env.task import EpisodeStart, NoEpisodeMemory, TaskStep
from hetskills_runtime.motion.scene_fit import true_runs
from hetskills_runtime.motion.library import MotionLibrary, MotionState
from hetskills_runtime.program.executor import FALL_HEIGHT
from hetskills_runtime.sim.backend import reference_to_sim_state
from hetskills_runtime.sim.clip_scene import REFERENCE_SEAT_HEIGHT, ClipFurniture
from hetskills_runtime.sim.model import SimConfig
from hetskills_runtime.sim.observations import PROPRIO_DIM, proprioception
from skill_library.evaluation import ClipSetEval, clip_batches, evaluating
from skill_library.text_to_motion.history import StateHistory
from skill_library.text_to_motion.task import alignment
from skill_library.tracking.eval import _act
from skill_library.tracking.goal import align_reference, yaw_quat
from skill_library.tracking.task import rows

from .skill import SceneInteractionSkill, SeatSchedule, has_pose_run, pose_frame

SEAT_RADIUS = 0.10  # m, pelvis to the seat's rest point, horizontally
SIT_SECONDS = 1.0  # s on the seat without a break
STAND_MARGIN = 0.25  # m above the seat top: stood up again
DURATIONS = {"turn": 1.5, "sit": 2.5, "stand": 2.0}  # s, the schedule
HOLD_SECONDS = 1.0  # s, the sit pose held (a second sit target) before standing
ARENA = 2.0  # m: chair centres uniform in [-ARENA, ARENA]^2
HEIGHT_BINS = 3


def sitting_success(distance, pelvis_z, seat_top: float, dt: float, faulted=None, *, radius: float = SEAT_RADIUS,
                    hold: float = SIT_SECONDS, stand_margin: float = STAND_MARGIN, fall_height: float = FALL_HEIGHT) -> dict:
    """The sit rule on one episode's trace: ``distance`` (T,) pelvis to the seat's rest point (horizontal, m), ``pelvis_z``
    (T,) m, ``faulted`` (T,) bool or None, one entry per control step of ``dt`` s. Returns ``success``,
    ``sat``, ``stood``, ``fell`` and ``seated_seconds`` (the longest on-seat run), as the module doc says."""
    distance, z = np.asarray(distance, dtype=np.float64), np.asarray(pelvis_z, dtype=np.float64)
    on = (distance <= radius) & (z > seat_top)
    runs = true_runs(on)
    longest = max((b - a for a, b in runs), default=0)
    need = hold / dt - 1e-6
    first = next((b for a, b in runs if b - a >= need), None)  # the end of the first long-enough run
    sat = first is not None
    stood = sat and bool((z[first:] >= seat_top + stand_margin).any())
    fell = bool((z < fall_height).any()) or (faulted is not None and bool(np.asarray(faulted, dtype=bool).any()))
    return {"success": sat and stood and not fell, "sat": sat, "stood": stood, "fell": fell, "seated_seconds": longest * dt}


@dataclass
class SitEpisode:
    chair: int
    seat_height: float  # m, the seat top above the floor
    yaw: float  # rad, the chair's
    start_distance: float  # m, the start root in front of the seat centre
    success: bool
    sat: bool
    stood: bool
    fell: bool
    seated_seconds: float
    faulted: bool = False
    target_distance: float = float("nan")  # m: the rest point (the sit target's pelvis) to the seat's geometric centre


@dataclass
class SittingEval(ClipSetEval):
    """Per-episode :class:`SitEpisode` rows (``clips``, for the shared CLI and recording code)."""

    def _rate(self, name: str) -> float:
        return sum(getattr(c, name) for c in self.clips) / len(self.clips) if self.clips else float("nan")

    @property
    def sat_rate(self) -> float:
        return self._rate("sat")

    @property
    def stood_rate(self) -> float:
        return self._rate("stood")

    @property
    def target_distance_m(self) -> float:
        """Mean horizontal distance of the rest point (the sit targets' pelvis) from the seat's geometric centre."""
        return float(np.mean([c.target_distance for c in self.clips])) if self.clips else float("nan")

    @property
    def mean_seated_s(self) -> float:
        return float(np.mean([c.seated_seconds for c in self.clips])) if self.clips else float("nan")

    def height_bins(self) -> list[dict]:
        """Success per seat-height bin (``HEIGHT_BINS`` equal bins over the evaluated range)."""
        low, high = self.extra.get("heights", (0.40, 0.55))
        edges = np.linspace(low, high, HEIGHT_BINS + 1)
        bins = []
        for i in range(HEIGHT_BINS):
            last = i == HEIGHT_BINS - 1
            inside = [c for c in self.clips if edges[i] <= c.seat_height and (c.seat_height < edges[i + 1] or last)]
            rate = sum(c.success for c in inside) / len(inside) if inside else float("nan")
            bins.append({"low": float(edges[i]), "high": float(edges[i + 1]), "episodes": len(inside), "success_rate": rate})
        return bins

    def summary_figures(self) -> dict:
        return {"success_rate": self.success_rate, "sat_rate": self.sat_rate, "stood_rate": self.stood_rate,
                "mean_seated_s": self.mean_seated_s, "target_distance_m": self.target_distance_m}

    def to_dict(self) -> dict:
        bins = [{k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in b.items()} for b in self.height_bins()]
        return {**super().to_dict(), "height_bins": bins}

    def summary(self) -> str:
        ok = sum(c.success for c in self.clips)
        bins = ", ".join(f"{b['low']:.2f}-{b['high']:.2f} m {100 * b['success_rate']:.0f}%" if b["episodes"] else
                         f"{b['low']:.2f}-{b['high']:.2f} m -" for b in self.height_bins())
        return (f"sitting: success {100 * self.success_rate:.1f}% ({ok}/{len(self.clips)} chairs: sat >= {SIT_SECONDS:g} s with the pelvis "
                f"within {100 * SEAT_RADIUS:.0f} cm, then stood, no fall), sat {100 * self.sat_rate:.1f}%, stood "
                f"{100 * self.stood_rate:.1f}%, seated {self.mean_seated_s:.2f} s on average; by seat height: {bins}; the rest "
                f"point {100 * self.target_distance_m:.0f} cm from the seat's geometric centre; "
                f"{self.wall_time_s:.1f} s")


class SittingTask(NoEpisodeMemory):
    """One chair per env (a ClipFurniture mocap body) and a standing start; ``start``'s options: ``chair``
    (n, 4: x, y, seat height, yaw) and ``start`` (n, 3: root x, y, heading). No reward, no end."""

    def __init__(self, stand: MotionState):
        self.stand = stand  # (1 row) the standing pose, velocities zeroed
        self.furniture = ClipFurniture([[{"kind": "chair", "name": "chair", "position": [0.0, 0.0, 0.0], "yaw": 0.0,
                                          "seat_height": REFERENCE_SEAT_HEIGHT}]])

    def scene(self):
        return self.furniture

    def observation_sizes(self) -> dict[str, int]:
        return {"proprioception": PROPRIO_DIM}

    def bind(self, env: BatchedEnv) -> None:
        self.env = env
        self.chair = torch.zeros(env.num_envs, 4)
        self.begin = torch.zeros(env.num_envs, 3)

    def start(self, ids: Tensor, options: dict[str, Tensor] | None) -> EpisodeStart:
        n = len(ids)
        if options is not None:  # else (a restart after a fault) the env's chair and start again
            self.chair[ids], self.begin[ids] = options["chair"].float(), options["start"].float()
        start = self.begin[ids]
        pose = rows(self.stand, torch.zeros(n, dtype=torch.long))
        root = torch.cat([start[:, :2], pose.root_pos[:, 2:]], -1)
        yaw, shift = alignment(root, yaw_quat(start[:, 2]), pose)
        pose = align_reference(pose, yaw, shift)
        c = self.chair
        self.furniture.place(self.env.sim, torch.zeros(self.env.num_envs, dtype=torch.long), c[:, 3], c[:, :2], c[:, 2] - REFERENCE_SEAT_HEIGHT)
        return EpisodeStart(reference_to_sim_state(pose, 0.01), pose.hinge_pos, torch.zeros(n, dtype=torch.float64))

    def observe(self, readout, index: Tensor | None = None) -> dict[str, Tensor]:
        r = readout if index is None else rows(readout, index)
        return {"proprioception": proprioception(r.body_pos, r.body_rot, r.body_vel, r.body_angvel)}

    def evaluate(self, r, actions: Tensor, prev_action: Tensor) -> TaskStep:
        n = actions.shape[0]
        return TaskStep(torch.zeros(n), {}, torch.zeros(n, dtype=torch.bool), torch.zeros(n, dtype=torch.bool))


def _chair_clip(library: MotionLibrary) -> int:
    """The clip the skill's named poses come from: the first with a chair it sits on."""
    index = next((i for i, e in enumerate(library.entries) if any(o.get("kind") == "chair" for o in e.scene)
                  and has_pose_run(library, i, "chair")), None)
    if index is None:
        raise ValueError("the sit evaluation needs a library clip with a chair (ClipEntry.scene) it sits on, for its poses")
    return index


def _standing_pose(library: MotionLibrary, index: int) -> MotionState:
    t = pose_frame(library, index, "turn") / float(library.fps[index])
    pose = library.state([index], [t])
    return replace(pose, body_vel=torch.zeros_like(pose.body_vel), body_angvel=torch.zeros_like(pose.body_angvel),
                   hinge_vel=torch.zeros_like(pose.hinge_vel))


def _concat(states: list[MotionState]) -> MotionState:
    return MotionState(**{f: torch.cat([getattr(s, f) for s in states]) for f in MotionState.__dataclass_fields__})


@torch.no_grad()
def evaluate_sitting(policy, library: MotionLibrary, *, chairs: int = 64, seed: int = 0, num_envs: int = 32,
                     heights: tuple[float, float] = (0.40, 0.55), distance: tuple[float, float] = (0.6, 1.0),
                     durations: dict[str, float] | None = None, hold: float = HOLD_SECONDS, backend: str = "mujoco",
                     sim: SimConfig | None = None, progress=None) -> SittingEval:
    """Sit down on ``chairs`` random chairs and stand up again (see the module doc); ``policy(obs) -> (action, z)``."""
    begin = time.perf_counter()
    durations = {**DURATIONS, **(durations or {})}
    plan = [("turn", durations["turn"]), ("sit", durations["sit"])] + ([("sit", hold)] if hold > 0 else []) + [("stand", durations["stand"])]
    skill, index = SceneInteractionSkill(), _chair_clip(library)
    context = SimpleNamespace(library=library, library_dir=None)
    g = torch.Generator().manual_seed(seed)
    u = torch.rand(chairs, 6, generator=g, dtype=torch.float64)
    seat = torch.stack([ARENA * (2 * u[:, 0] - 1), ARENA * (2 * u[:, 1] - 1), heights[0] + (heights[1] - heights[0]) * u[:, 2],
                        math.pi * (2 * u[:, 3] - 1)], -1)
    ahead = distance[0] + (distance[1] - distance[0]) * u[:, 4]
    start = torch.stack([seat[:, 0] + ahead * torch.cos(seat[:, 3]), seat[:, 1] + ahead * torch.sin(seat[:, 3]),
                         math.pi * (2 * u[:, 5] - 1)], -1)
    n = max(1, min(num_envs, chairs))
    sim = sim if sim is not None else getattr(policy, "sim_config", None) or SimConfig()
    env = BatchedEnv(SittingTask(_standing_pose(library, index)), EnvConfig(num_envs=n, backend=backend, max_episode_seconds=1e9, sim=sim))
    cfg, dt = policy.encoder.config, env.dt
    times = np.cumsum([d for _, d in plan]).tolist()
    steps = max(1, round(times[-1] / dt))
    results: list[SitEpisode] = []
    with evaluating(policy, env):
        for slots, padded in clip_batches(chairs, n):
            chosen = torch.tensor(padded)
            env.reset(None, {"chair": seat[chosen], "start": start[chosen]})
            objects = [{"kind": "chair", "name": "seat", "position": [float(s[0]), float(s[1]), 0.0], "yaw": float(s[3]),
                        "seat_height": float(s[2])} for s in seat[chosen]]
            targets = [SimpleNamespace(pose=pose, offset=None, heading=None) for pose, _ in plan]
            keys = [_concat([skill._target(t, context, obj, 1) for obj in objects]) for t in targets]
            r = env.readout
            now = proprioception(r.body_pos, r.body_rot, r.body_vel, r.body_angvel)
            history = StateHistory(n, PROPRIO_DIM, cfg.history_window, cfg.history_frames)
            history.fill_constant(torch.arange(n), now)
            schedule = SeatSchedule(keys, times, history, now, dt, seat=seat[chosen].float())
            sit = next(i for i, (pose, _) in enumerate(plan) if pose == "sit")
            aim = (keys[sit].root_pos[:, :2] - schedule.seat[:, :2]).norm(dim=-1)
            pelvis, gap, faulted = torch.zeros(steps, n), torch.zeros(steps, n), torch.zeros(steps, n, dtype=torch.bool)
            for k in range(steps):
                inputs = skill.goal(env.readout, schedule, k * dt)
                action = _act(policy, {**inputs, "history": env.prev_action.clone()}, 2)
                _, _, _, _, info = env.step(action)
                root = env.readout.body_pos[:, 0]
                pelvis[k], gap[k] = root[:, 2], (root[:, :2] - keys[sit].root_pos[:, :2]).norm(dim=-1)
                faulted[k] = info["faulted"]
            for e, s in enumerate(slots):
                rule = sitting_success(gap[:, e].numpy(), pelvis[:, e].numpy(), float(seat[s, 2]), dt, faulted[:, e].numpy())
                results.append(SitEpisode(s, float(seat[s, 2]), float(seat[s, 3]), float(ahead[s]), rule["success"], rule["sat"],
                                          rule["stood"], rule["fell"], rule["seated_seconds"], bool(faulted[:, e].any()),
                                          float(aim[e])))
            if progress is not None:
                progress(len(results), chairs)
    return SittingEval(results, time.perf_counter() - begin,
                       {"chairs": chairs, "seed": seed, "num_envs": n, "heights": list(heights), "distance": list(distance),
                        "schedule": [[p, d] for p, d in plan], "backend": backend})
