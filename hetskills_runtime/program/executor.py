"""Running a compiled program: one simulation, one frozen shared decoder, encoders swapped per unit.

K episodes run side by side (environment e is episode e; without jitter episode 0 starts exactly as
written, episode e > 0 with hinge angles perturbed by seed + e). One loop runs every skill
(:class:`~hetskills_runtime.skills.Skill`, looked up by the unit's ``skill``): at a unit's start
``skill.begin`` resolves its condition; every control step ``skill.goal`` gives the encoder's
named inputs -> the unit's encoder -> latents -> shared decoder -> PD targets -> simulation ->
``skill.status`` -> recorder -> terminate predicates. The simulation is configured as the
shared decoder's manifest says it was trained. An environment whose unit ended waits, paused
(its state put back after every step), until every environment is done with the unit; so do the
environments outside a retry's attempt.
A unit fails on a fall (the pelvis below 0.3 m), on losing its condition (the skill's
``status``; tracking: mean body error against the reference above 0.5 m, the paper's failure
criterion, reported apart since the character may still stand), a simulation fault, or a timeout predicate; ``on_failure`` then
aborts that episode (its later units are "not run"), skips to the next unit, or retries the unit
(``{retry: n}``: up to n more attempts of the episodes that failed, each from the unit's
initialization: a spawn unit respawns, a ``from_previous`` unit is put back to the state it
started in, humanoid and free objects, each retry with fresh joint noise of ``RETRY_JOINT_NOISE``
rad on the start's hinge angles, since a deterministic skill from the same state repeats the same
failure; once the retries are spent the episode goes on with the next unit, as with skip). :attr:`UnitOutcome.attempt_log` keeps every attempt and
:attr:`UnitOutcome.policy` what the failure policy did.

Judging: a skill that overrides :meth:`~hetskills_runtime.skills.Skill.judge` (text-to-motion: how well
the motion matches the prompt) gets, after each attempt, the body positions of every control step of
that attempt ((T, n, 24, 3), kept for it alone: other skills' units keep none); its per-episode dict
lands in :attr:`UnitOutcome.judged` (and in that attempt's :attr:`UnitOutcome.attempt_log` entry).

What happens at a switch from unit i to unit i+1, in the same control step: unit i's per-episode
ends are recorded (``/units``); unit i+1's encoder is put in place of unit i's (already loaded at
compile time, so a dictionary look-up; the shared decoder stays); its initialization is applied --
``from_previous`` (the default) changes nothing in the physics, the character and the objects
carry on from where unit i left them, while a ``spawn`` resets the humanoid (objects stay); the
decoder's history (the previous action) is kept with ``memory: keep`` (the default after
``from_previous``), set to the current joint angles with ``reset`` (the default after a spawn), or
perturbed with ``random``; then ``skill.begin`` resolves unit i+1's condition against the live
state (a tracking clip moved onto the character, an object's pose from the simulation), and unit
i+1's first step runs from the very state unit i's last step produced. Skills build their own
condition history afresh in ``begin``.

Layout jitter (``jitter`` metres, ``jitter_yaw`` degrees; 0 = none): per episode, seeded from
``seed``, every spawn of the episode is shifted by one horizontal offset drawn uniformly in
[-jitter, jitter]^2 and turned by one yaw in [-jitter_yaw, jitter_yaw], and every free scene object
(box, strike target) by its own offset and yaw. The simulation holds one model for all episodes,
so static objects (platforms, chairs, path markers) cannot move per episode and stay as written;
free objects are moved through their initial states, and skills and predicates read their pose
from the live readout (``UnitContext.state.object_pos``), so a unit that names a free object
targets its jittered pose. :attr:`ProgramExecutor.layout` says what each episode got.
"""

from __future__ import annotations

import math
import time
from contextlib import contextmanager
from dataclasses import dataclass, field, replace

import torch
from torch import Tensor

from .. import skills
from ..character import rotations as R
from ..character.skeleton import NUM_DOFS
from ..env.observation import Observation
from ..motion.library import MotionLibrary
from ..sim.backend import HumanoidState, make_backend
from ..sim.model import SimConfig, SimModel
from ..skills import Skill, UnitContext
from ..skills.registry import trained_sim_config
from .compile import ExecutionPlan
from .models import Retry
from .predicates import StepContext, TerminateEvaluator

FALL_HEIGHT = 0.3  # m, pelvis height
RETRY_JOINT_NOISE = 0.02  # rad, on the start's hinge angles at each retry (the spawn's own joint noise)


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
    started_s: float = 0.0  # program time at the start of the last attempt
    ended_s: float = 0.0  # program time at which the last attempt ended for this episode
    policy: str = ""  # what on_failure did: "", "aborted", "skipped", "retried", "retried, then went on"
    attempt_log: list[dict] = field(default_factory=list)  # every attempt: attempt, ended_by, success, seconds, started_s[, judged]
    judged: dict | None = None  # the skill's verdict on the last attempt (Skill.judge), None where it gives none


def _yaw_quat(yaw: Tensor) -> Tensor:
    axis = torch.tensor([0.0, 0.0, 1.0]).expand(yaw.shape + (3,))
    return R.quat_from_axis_and_angle(axis, yaw)


class UnitStartError(ValueError):
    """A unit's condition could not be resolved when it began (named by its index and name)."""


class ProgramExecutor:
    def __init__(self, plan: ExecutionPlan, *, episodes: int = 1, seed: int = 0, backend: str = "mujoco",
                 recorder=None, max_unit_seconds: float = 60.0, progress=None, end_on_fall: bool = True,
                 jitter: float = 0.0, jitter_yaw: float = 5.0):
        self.plan = plan
        self.program = plan.program
        self.start_error: str | None = None  # set when a unit could not begin and the program stopped there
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
        self.positions_kept = 0  # control steps whose body positions were kept for a skill's judge (0: none judged)
        if jitter < 0 or jitter_yaw < 0:
            raise ValueError(f"jitter must be >= 0 m and jitter_yaw >= 0 degrees, got {jitter:g} and {jitter_yaw:g}")
        self.jitter = float(jitter)
        self.jitter_yaw = float(jitter_yaw) if jitter > 0 else 0.0
        self._memory_generator = torch.Generator().manual_seed(seed * 7919 + 11)
        self._retry_generator = torch.Generator().manual_seed(seed * 6007 + 5)
        self._draw_layout()

    # -- layout jitter ------------------------------------------------------------------
    def _draw_layout(self) -> None:
        """Per-episode offsets of the spawn and of every free object (zeros without jitter)."""
        n, k = self.episodes, len(self.object_names)
        g = torch.Generator().manual_seed(self.seed * 104729 + 3)  # apart from the hinge noise's stream
        yaw = math.radians(self.jitter_yaw)
        uniform = lambda *shape, scale: (2 * torch.rand(*shape, generator=g) - 1) * scale  # noqa: E731
        self.spawn_offset, self.spawn_yaw = uniform(n, 2, scale=self.jitter), uniform(n, scale=yaw)
        self.object_offset, self.object_yaw = uniform(n, k, 2, scale=self.jitter), uniform(n, k, scale=yaw)
        self.layout = [
            {"episode": e, "spawn": {"offset": [round(float(v), 6) for v in self.spawn_offset[e]],
                                     "yaw_deg": round(math.degrees(float(self.spawn_yaw[e])), 4)},
             "objects": {name: {"offset": [round(float(v), 6) for v in self.object_offset[e, j]],
                                "yaw_deg": round(math.degrees(float(self.object_yaw[e, j])), 4)}
                         for j, name in enumerate(self.object_names)}}
            for e in range(n)
        ]

    # -- initialization -----------------------------------------------------------------
    def _spawn_placement(self, spawn) -> tuple[tuple[float, float] | None, float | None]:
        """The spawn's root (x, y) and heading, each None where the pose keeps its own. With ``near``: ``distance``
        beyond the edge of the object's footprint, in the direction ``bearing`` from it (default: toward the
        origin, +x for an object at the origin), facing the object unless ``heading`` is given."""
        heading = None if spawn.heading is None else float(spawn.heading)
        if spawn.near is None:
            return (None if spawn.position is None else tuple(spawn.position)), heading
        obj = self.program.scene.object(spawn.near)
        ax, ay = obj.anchor_xy()
        bearing = float(spawn.bearing) if spawn.bearing is not None else (math.atan2(-ay, -ax) if math.hypot(ax, ay) > 1e-6 else 0.0)
        reach = obj.footprint_reach(bearing) + float(spawn.distance)
        position = (ax + reach * math.cos(bearing), ay + reach * math.sin(bearing))
        return position, (bearing + math.pi if heading is None else heading)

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
        position, heading = (None, None) if spawn is None else self._spawn_placement(spawn)
        if position is not None or heading is not None:
            current = R.heading_angle(state.root_rot)
            yaw = torch.full((n,), heading) - current if heading is not None else torch.zeros(n)
            q = _yaw_quat(yaw)
            state.root_rot = R.quat_mul(q, state.root_rot)
            state.root_vel = R.quat_rotate(q, state.root_vel)
            state.root_angvel = R.quat_rotate(q, state.root_angvel)
            if position is not None:
                state.root_pos[:, :2] = torch.tensor(position, dtype=torch.float32)
        if self.jitter > 0:  # the episode's spawn offset: a turn about the root, then a shift
            q = _yaw_quat(self.spawn_yaw)
            state.root_rot = R.quat_mul(q, state.root_rot)
            state.root_vel = R.quat_rotate(q, state.root_vel)
            state.root_angvel = R.quat_rotate(q, state.root_angvel)
            state.root_pos[:, :2] = state.root_pos[:, :2] + self.spawn_offset
        g = torch.Generator().manual_seed(self.seed)
        noise = 0.02 * torch.randn(n, NUM_DOFS, generator=g)
        noise[0] = 0.0  # episode 0 starts exactly as written
        state.hinge_pos = state.hinge_pos + noise
        if self.object_names:
            initial_pos, initial_rot = self.program.scene.initial_object_pose(n)
            if self.jitter > 0:  # each free object's own offset and turn about its origin
                initial_pos[..., :2] = initial_pos[..., :2] + self.object_offset
                initial_rot = R.quat_mul(_yaw_quat(self.object_yaw), initial_rot)
            state.object_pos, state.object_rot = initial_pos, initial_rot
        return state

    def _initialize(self, unit, env_ids: Tensor, start: "tuple[HumanoidState, Tensor] | None" = None) -> None:
        """Apply ``unit``'s initialization to ``env_ids``; ``start`` (a retry): the state and previous
        action the unit's first attempt started from."""
        init = unit.initialization
        if not init.starts_from_previous or self.time == 0.0:
            state = self._spawn_state(init.spawn).select(env_ids)
            if self.time > 0.0 and self.object_names:  # a respawn later in the program leaves the objects where they are
                current = self.sim.readout() if start is None else None
                state.object_pos = current.object_pos[env_ids] if start is None else start[0].object_pos
                state.object_rot = current.object_rot[env_ids] if start is None else start[0].object_rot
            if start is not None:
                state.hinge_pos = state.hinge_pos + self._retry_noise(len(env_ids))
            self.sim.reset(env_ids, state)
            self.prev_action[env_ids] = state.hinge_pos
        elif start is not None:  # a retry of a from_previous unit: back to where its first attempt started
            self.sim.reset(env_ids, replace(start[0], hinge_pos=start[0].hinge_pos + self._retry_noise(len(env_ids))))
            self.prev_action[env_ids] = start[1]
        elif init.resolved_memory == "reset":  # from the previous state, with a fresh history: the current angles
            self.prev_action[env_ids] = self.sim.readout().hinge_pos[env_ids]
        if init.resolved_memory == "random":
            self.prev_action[env_ids] += 0.1 * torch.randn(len(env_ids), NUM_DOFS, generator=self._memory_generator)

    def _retry_noise(self, count: int) -> Tensor:
        return RETRY_JOINT_NOISE * torch.randn(count, NUM_DOFS, generator=self._retry_generator)

    def _snapshot(self, env_ids: Tensor) -> tuple[HumanoidState, Tensor]:
        """The state of ``env_ids`` now (humanoid and free objects) and their previous action, for a retry."""
        r = self.sim.readout()
        state = HumanoidState(r.body_pos[env_ids, 0].clone(), r.body_rot[env_ids, 0].clone(), r.body_vel[env_ids, 0].clone(),
                              r.body_angvel[env_ids, 0].clone(), r.hinge_pos[env_ids].clone(), r.hinge_vel[env_ids].clone())
        if self.object_names:
            state.object_pos, state.object_rot = r.object_pos[env_ids].clone(), r.object_rot[env_ids].clone()
        return state, self.prev_action[env_ids].clone()

    # -- running ------------------------------------------------------------------------
    def run(self) -> list[UnitOutcome]:
        # inference_mode around the whole program, not only the networks: the many small tensor ops of goals,
        # statuses, predicates and resets then skip autograd's bookkeeping (most of a 10-15% saving per step at batch 1;
        # the same kernels, so the same numbers). The whole program, so that no tensor made in it (the
        # simulation's readout) is later written in place outside inference mode.
        with _one_torch_thread(self.episodes == 1), torch.inference_mode():
            return self._run_program()

    def _run_program(self) -> list[UnitOutcome]:
        outcomes: list[UnitOutcome] = []
        alive = torch.ones(self.episodes, dtype=torch.bool)
        for index, unit in enumerate(self.program.units):
            name = unit.name or f"{index}:{unit.skill}"
            retries = unit.on_failure.retry if isinstance(unit.on_failure, Retry) else 0
            todo = alive.nonzero().flatten()
            results: dict[int, UnitOutcome] = {}
            logs: dict[int, list[dict]] = {int(e): [] for e in todo}
            row = {int(e): k for k, e in enumerate(todo)}  # env -> row of the first attempt's start state
            attempt = 1
            while len(todo):
                again = None
                if attempt > 1:
                    rows = torch.tensor([row[int(e)] for e in todo])
                    again = (self._start_state[0].select(rows), self._start_state[1][rows])
                started = self.time
                try:
                    ended_by, success, seconds, judged = self._run_unit(index, unit, todo, again, keep_start=attempt == 1 and retries > 0)
                except UnitStartError as exc:  # a condition this run cannot resolve: the units done so far stay reported
                    self.start_error = str(exc)
                    return outcomes + self._not_started(index, f"could not start: {exc}")
                for k, env in enumerate(todo.tolist()):
                    verdict = judged[k] if judged is not None else None
                    logs[env].append({"attempt": attempt, "ended_by": ended_by[k], "success": bool(success[k]),
                                      "seconds": round(float(seconds[k]), 6), "started_s": round(started, 6),
                                      **({"judged": verdict} if verdict is not None else {})})
                    results[env] = UnitOutcome(index, name, unit.skill, env, ended_by[k], bool(success[k]), float(seconds[k]), attempt,
                                               started, started + float(seconds[k]), "", logs[env], verdict)
                failed = todo[~success]
                if attempt <= retries and len(failed):
                    attempt += 1
                    todo = failed
                    continue
                break
            for env in range(self.episodes):
                if env in results:
                    out = results[env]
                    if out.success:
                        out.policy = "retried" if out.attempts > 1 else ""
                    elif unit.on_failure == "abort":
                        out.policy = "aborted"
                        alive[env] = False
                    elif unit.on_failure == "skip":
                        out.policy = "skipped"
                    else:
                        out.policy = "retried, then went on"
                    outcomes.append(out)
                else:
                    outcomes.append(UnitOutcome(index, name, unit.skill, env, "not run (aborted earlier)", False, 0.0, 0,
                                                self.time, self.time, "not run"))
        return outcomes

    def _not_started(self, first: int, reason: str) -> list[UnitOutcome]:
        """Outcomes of units ``first``.. for every episode when the program stops before them."""
        return [UnitOutcome(i, unit.name or f"{i}:{unit.skill}", unit.skill, env, reason if i == first else "not run (stopped earlier)",
                            False, 0.0, 0, self.time, self.time, "not run")
                for i, unit in enumerate(self.program.units) if i >= first for env in range(self.episodes)]

    def _run_unit(self, index: int, unit, env_ids: Tensor, restart=None,
                  keep_start: bool = False) -> tuple[list[str], Tensor, Tensor, list | None]:
        """One unit in episodes ``env_ids``: the one control loop of every skill (``restart``: ``start`` of :meth:`_initialize`;
        ``keep_start``: keep the state after the initialization for retries). Returns each episode's end reason, success,
        seconds, and the skill's judge's verdicts (None: the skill has no judge, or it gave none)."""
        skill = skills.get(unit.skill)
        judging = getattr(type(skill), "judge", Skill.judge) is not Skill.judge
        kept: list[Tensor] = []  # with a judge: the body positions after every step of this attempt
        start = time.perf_counter()
        encoder = self.plan.encoders[unit.skill]
        self.swap_seconds.append(time.perf_counter() - start)
        program_time = self.time
        self._initialize(unit, env_ids, restart)
        if keep_start:
            self._start_state = self._snapshot(env_ids)
        n = len(env_ids)
        # Every environment, in order (the usual case): whole tensors in place of row-gathered copies (the same values).
        every = n == self.episodes and bool((env_ids == torch.arange(n)).all())
        pick = None if every else env_ids
        readout = self.sim.readout()
        context = UnitContext(_Rows(readout, pick), self.library, self.program.scene,
                              unit.initialization.starts_from_previous, program_time, self.dt, encoder, self.plan.library_dir,
                              self.program.source_path.parent if self.program.source_path is not None else None)
        try:
            condition = skill.begin(unit, context)
        except ValueError as exc:
            raise UnitStartError(f"units[{index}] ({unit.name or unit.skill}): {exc}") from exc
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
        # Episodes outside this attempt, and those whose unit has ended, wait paused: their state is put back after
        # every step, so that no episode's outcome depends on how long the others take (a character left holding
        # its last targets through the others' retries falls).
        hold = self._snapshot(torch.arange(self.episodes))[0]
        paused = torch.ones(self.episodes, dtype=torch.bool)
        paused[env_ids] = False
        rows = _Rows(readout, pick)  # the rows of the latest readout: the next goal's state and this step's status
        lengths = torch.zeros(n, dtype=torch.long)  # control steps each episode's unit ran
        ran = 0
        for step in range(steps):
            ran = step + 1
            history = self.prev_action if every else self.prev_action[env_ids]  # every: the tensor itself, read before its update
            inputs = Observation({**skill.goal(rows, condition, elapsed), "history": history})
            latents = encoder(inputs)  # in inference mode: run() holds it
            action = self.plan.decoder(inputs["proprioception"], latents)
            if every:
                targets = action
            else:
                targets = self.prev_action.clone()
                targets[env_ids] = action
            waiting = paused.nonzero().flatten() if bool(paused.any()) else None
            if waiting is not None:  # the paused keep their previous targets (their history for the next unit)
                targets = torch.where(paused[:, None], self.prev_action, targets)
            readout = self.sim.step(targets)
            if waiting is not None:
                readout = self.sim.reset(waiting, hold.select(waiting))
            self.prev_action.copy_(targets)
            elapsed += self.dt
            self.time += self.dt
            rows = _Rows(readout, pick)
            if judging:
                kept.append(rows.body_pos.clone())
            status = skill.status(rows, condition, elapsed)
            low = rows.body_pos[:, 0, 2] < FALL_HEIGHT
            faulted = readout.faulted if every else readout.faulted[env_ids]
            fell = status.lost | low | faulted
            ctx = StepContext(
                rows.body_pos, {k: rows.object_pos[:, j] for j, k in enumerate(self.object_names)},
                {k: rows.object_rot[:, j] for j, k in enumerate(self.object_names)}, torch.full((n,), elapsed),
                status.schedule_complete, start_objects, start_rotations,
            )
            done, failed_pred, reasons = evaluator.update(ctx)
            if self.recorder is not None:
                self.recorder.readout(self.time, readout)
                self.recorder.latents(self.time, {p: float(z[0].norm()) for p, z in latents.items()})
            newly = ((fell | done) if self.end_on_fall else done) & ~ended
            any_newly = bool(newly.any())  # at most steps none: skip the per-environment bookkeeping
            for k in newly.nonzero().flatten().tolist() if any_newly else ():  # the environments whose unit ends at this step
                if fell[k] and self.end_on_fall:
                    ended_by[k], success[k] = _failure(bool(faulted[k]), bool(low[k]), status.lost_reason), False
                else:
                    ended_by[k], success[k] = reasons[k], not bool(failed_pred[k])
                ended[k], seconds[k], lengths[k] = True, elapsed, ran
            if any_newly:
                stopped = env_ids[newly]
                hold.assign(stopped, self._snapshot(stopped)[0])
                paused[stopped] = True
            if self.progress is not None:
                self.progress(index, status.progress)
            if any_newly and bool(ended.all()):  # ended changes only when some unit ends
                break
        for k in range(n):
            if not ended[k]:
                ended_by[k], success[k], seconds[k], lengths[k] = "stopped (max unit time)", True, elapsed, ran
        judged = None
        if judging and kept:
            self.positions_kept += len(kept)
            judged = skill.judge(unit, torch.stack(kept), self.dt, lengths)
            if judged is not None and len(judged) != n:
                raise ValueError(f"{unit.skill}.judge gave {len(judged)} verdicts for {n} episodes")
        if self.recorder is not None:
            for k in range(n):
                self.recorder.unit_event(index, unit.name or unit.skill, unit.skill, "end", reason=ended_by[k],
                                         success=bool(success[k]), time_s=self.time, env=int(env_ids[k]))
        return ended_by, success, seconds, judged


@contextmanager
def _one_torch_thread(enabled: bool):
    """Torch on one thread while the block runs (batch-1 inference: its small matrix products are slower
    split over threads, several times slower when another process keeps a core busy)."""
    if not enabled:
        yield
        return
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(before)


def _failure(faulted: bool, low: bool, lost_reason: str) -> str:
    if faulted:
        return "fault"
    return "fall" if low else lost_reason


class _Rows:
    """Row selection of a SimReadout: the humanoid's bodies and, when the scene has free objects
    (boxes, strike targets), their live poses and touches, which the object skills read. ``rows`` None: every
    row, the readout's own tensors (no copies)."""

    def __init__(self, readout, rows: Tensor | None):
        for name in ("body_pos", "body_rot", "body_vel", "body_angvel", "object_pos", "object_rot", "object_vel", "object_angvel",
                     "object_touch"):
            value = getattr(readout, name, None)
            setattr(self, name, value if value is None or rows is None else value[rows])
