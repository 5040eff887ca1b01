"""Running a compiled program: one simulation, one frozen shared decoder, encoders swapped per unit.

K episodes run side by side (environment e is episode e; episode 0 starts exactly as
written, episode e > 0 with hinge angles perturbed by seed + e). One loop runs every skill
(:class:`~hetskills_runtime.skills.Skill`, looked up by the unit's ``skill``): at a unit's start
``skill.begin`` resolves its condition; every control step ``skill.goal`` gives the encoder's
named inputs -> the unit's encoder -> latents -> shared decoder -> PD targets -> simulation ->
``skill.status`` -> recorder -> terminate predicates. The simulation is configured as the
shared decoder's manifest says it was trained. An environment whose unit ended keeps
following the last frame of its condition until every environment is done with the unit.
A unit fails on a fall (the pelvis below 0.3 m), on losing its condition (the skill's
``status``; tracking: mean body error against the reference above 0.5 m, the paper's failure
criterion, reported apart since the character may still stand), a simulation fault, or a timeout predicate; ``on_failure`` then
aborts that episode, skips to the next unit or retries the unit from its initialization.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import torch
from torch import Tensor

from .. import skills
from ..character import rotations as R
from ..character.skeleton import NUM_DOFS
from ..env.observation import Observation
from ..motion.library import MotionLibrary
from ..sim.backend import HumanoidState, make_backend
from ..sim.model import SimConfig, SimModel
from ..skills import UnitContext
from ..skills.registry import trained_sim_config
from .compile import ExecutionPlan
from .models import Retry
from .predicates import StepContext, TerminateEvaluator

FALL_HEIGHT = 0.3  # m, pelvis height


@dataclass
class UnitOutcome:
    index: int
    name: str
    skill: str
    episode: int
    ended_by: str
    success: bool
    seconds: float
    attempts: int = 1


def _yaw_quat(yaw: Tensor) -> Tensor:
    axis = torch.tensor([0.0, 0.0, 1.0]).expand(yaw.shape + (3,))
    return R.quat_from_axis_and_angle(axis, yaw)


class ProgramExecutor:
    def __init__(self, plan: ExecutionPlan, *, episodes: int = 1, seed: int = 0, backend: str = "mujoco",
                 recorder=None, max_unit_seconds: float = 60.0, progress=None, end_on_fall: bool = True):
        self.plan = plan
        self.program = plan.program
        self.episodes = episodes
        self.seed = seed
        self.recorder = recorder
        self.progress = progress
        self.max_unit_seconds = max_unit_seconds
        self.end_on_fall = end_on_fall
        # The simulation the shared decoder was trained in (its manifest), else the defaults.
        self.sim_config = trained_sim_config(plan.decoder_manifest) or SimConfig()
        self.model = SimModel(self.sim_config, scene=self.program.scene if self.program.scene.objects else None)
        self.sim = make_backend(backend, self.model, episodes, seed)
        self.dt = self.model.config.control_dt
        self.library = MotionLibrary(plan.library_dir, clip_ids=plan.clip_ids) if plan.clip_ids else None
        self.object_names = list(self.model.objects)
        self.time = 0.0
        self.prev_action = torch.zeros(episodes, NUM_DOFS)
        self.swap_seconds: list[float] = []

    # -- initialization -----------------------------------------------------------------
    def _spawn_state(self, spawn) -> HumanoidState:
        n = self.episodes
        pose = "stand" if spawn is None else spawn.pose
        if isinstance(pose, str):
            rot = torch.zeros(n, 4)
            rot[:, 0] = 1
            state = HumanoidState(torch.tensor([[0.0, 0.0, self.model.standing_height]]).repeat(n, 1), rot, torch.zeros(n, 3),
                                  torch.zeros(n, 3), torch.zeros(n, NUM_DOFS), torch.zeros(n, NUM_DOFS))
        else:
            ref = self.library.state([pose.clip] * n, [pose.time] * n)
            state = HumanoidState(ref.root_pos.clone(), ref.root_rot.clone(), ref.body_vel[:, 0].clone(),
                                  ref.body_angvel[:, 0].clone(), ref.hinge_pos.clone(), ref.hinge_vel.clone())
        if spawn is not None and (spawn.position is not None or spawn.heading is not None):
            current = R.heading_angle(state.root_rot)
            yaw = torch.full((n,), float(spawn.heading)) - current if spawn.heading is not None else torch.zeros(n)
            q = _yaw_quat(yaw)
            state.root_rot = R.quat_mul(q, state.root_rot)
            state.root_vel = R.quat_rotate(q, state.root_vel)
            state.root_angvel = R.quat_rotate(q, state.root_angvel)
            if spawn.position is not None:
                state.root_pos[:, :2] = torch.tensor(spawn.position, dtype=torch.float32)
        g = torch.Generator().manual_seed(self.seed)
        noise = 0.02 * torch.randn(n, NUM_DOFS, generator=g)
        noise[0] = 0.0  # episode 0 starts exactly as written
        state.hinge_pos = state.hinge_pos + noise
        if self.object_names:
            initial_pos, initial_rot = self.program.scene.initial_object_pose(n)
            state.object_pos, state.object_rot = initial_pos, initial_rot
        return state

    def _initialize(self, unit, env_ids: Tensor) -> None:
        init = unit.initialization
        if not init.starts_from_previous or self.time == 0.0:
            state = self._spawn_state(init.spawn).select(env_ids)
            if self.time > 0.0 and self.object_names:  # a respawn later in the program leaves the objects where they are
                current = self.sim.readout()
                state.object_pos, state.object_rot = current.object_pos[env_ids], current.object_rot[env_ids]
            self.sim.reset(env_ids, state)
            self.prev_action[env_ids] = state.hinge_pos
        if init.resolved_memory == "random":
            self.prev_action[env_ids] += 0.1 * torch.randn(len(env_ids), NUM_DOFS)

    # -- running ------------------------------------------------------------------------
    def run(self) -> list[UnitOutcome]:
        outcomes: list[UnitOutcome] = []
        alive = torch.ones(self.episodes, dtype=torch.bool)
        for index, unit in enumerate(self.program.units):
            name = unit.name or f"{index}:{unit.skill}"
            attempts_left = unit.on_failure.retry if isinstance(unit.on_failure, Retry) else 0
            todo = alive.nonzero().flatten()
            results: dict[int, UnitOutcome] = {}
            attempt = 1
            while len(todo):
                ended_by, success, seconds = self._run_unit(index, unit, todo)
                for k, env in enumerate(todo.tolist()):
                    results[env] = UnitOutcome(index, name, unit.skill, env, ended_by[k], bool(success[k]), float(seconds[k]), attempt)
                failed = todo[~success]
                if attempts_left > 0 and len(failed):
                    attempts_left -= 1
                    attempt += 1
                    todo = failed
                    continue
                break
            for env in range(self.episodes):
                if env in results:
                    outcomes.append(results[env])
                    if not results[env].success and unit.on_failure == "abort":
                        alive[env] = False
                else:
                    outcomes.append(UnitOutcome(index, name, unit.skill, env, "not run (aborted earlier)", False, 0.0, 0))
        return outcomes

    def _run_unit(self, index: int, unit, env_ids: Tensor) -> tuple[list[str], Tensor, Tensor]:
        """One unit in episodes ``env_ids``: the one control loop of every skill."""
        skill = skills.get(unit.skill)
        start = time.perf_counter()
        encoder = self.plan.encoders[unit.skill]
        self.swap_seconds.append(time.perf_counter() - start)
        program_time = self.time
        self._initialize(unit, env_ids)
        n = len(env_ids)
        readout = self.sim.readout()
        context = UnitContext(_Rows(readout, env_ids), self.library, self.program.scene,
                              unit.initialization.starts_from_previous, program_time, self.dt, encoder, self.plan.library_dir)
        condition = skill.begin(unit, context)
        evaluator = TerminateEvaluator(unit.terminate, self.program.scene, n)
        start_objects = {k: readout.object_pos[env_ids, j].clone() for j, k in enumerate(self.object_names)}
        start_rotations = {k: readout.object_rot[env_ids, j].clone() for j, k in enumerate(self.object_names)}
        ended = torch.zeros(n, dtype=torch.bool)
        success = torch.zeros(n, dtype=torch.bool)
        ended_by = [""] * n
        seconds = torch.zeros(n)
        elapsed = 0.0
        if self.recorder is not None:
            self.recorder.unit_event(index, unit.name or unit.skill, unit.skill, "start", time_s=self.time)
        steps = int(math.ceil(self.max_unit_seconds / self.dt))
        for _ in range(steps):
            inputs = Observation({**skill.goal(_Rows(readout, env_ids), condition, elapsed), "history": self.prev_action[env_ids]})
            with torch.no_grad():
                latents = encoder(inputs)
                action = self.plan.decoder(inputs["proprioception"], latents)
            targets = self.prev_action.clone()
            targets[env_ids] = action
            readout = self.sim.step(targets)
            self.prev_action[env_ids] = action
            elapsed += self.dt
            self.time += self.dt
            status = skill.status(_Rows(readout, env_ids), condition, elapsed)
            low = readout.body_pos[env_ids, 0, 2] < FALL_HEIGHT
            fell = status.lost | low | readout.faulted[env_ids]
            ctx = StepContext(
                readout.body_pos[env_ids], {k: readout.object_pos[env_ids, j] for j, k in enumerate(self.object_names)},
                {k: readout.object_rot[env_ids, j] for j, k in enumerate(self.object_names)}, torch.full((n,), elapsed),
                status.schedule_complete, start_objects, start_rotations,
            )
            done, failed_pred, reasons = evaluator.update(ctx)
            if self.recorder is not None:
                self.recorder.readout(self.time, readout)
                self.recorder.latents(self.time, {p: float(z[0].norm()) for p, z in latents.items()})
            for k in range(n):
                if ended[k]:
                    continue
                if fell[k] and self.end_on_fall:
                    reason = _failure(bool(readout.faulted[env_ids[k]]), bool(low[k]), status.lost_reason)
                    ended[k], success[k], ended_by[k] = True, False, reason
                elif done[k]:
                    ended[k], success[k], ended_by[k] = True, not bool(failed_pred[k]), reasons[k]
                if ended[k]:
                    seconds[k] = elapsed
            if self.progress is not None:
                self.progress(index, status.progress)
            if ended.all():
                break
        for k in range(n):
            if not ended[k]:
                ended_by[k], success[k], seconds[k] = "stopped (max unit time)", True, elapsed
        if self.recorder is not None:
            for k in range(n):
                self.recorder.unit_event(index, unit.name or unit.skill, unit.skill, "end", reason=ended_by[k],
                                         success=bool(success[k]), time_s=self.time, env=int(env_ids[k]))
        return ended_by, success, seconds


def _failure(faulted: bool, low: bool, lost_reason: str) -> str:
    if faulted:
        return "fault"
    return "fall" if low else lost_reason


class _Rows:
    """Row selection of a SimReadout: the humanoid's bodies and, when the scene has free objects
    (boxes, strike targets), their live poses, which the object skills read."""

    def __init__(self, readout, rows: Tensor):
        self.body_pos = readout.body_pos[rows]
        self.body_rot = readout.body_rot[rows]
        self.body_vel = readout.body_vel[rows]
        self.body_angvel = readout.body_angvel[rows]
        for name in ("object_pos", "object_rot", "object_vel", "object_angvel"):
            value = getattr(readout, name, None)
            setattr(self, name, None if value is None else value[rows])
