"""Evaluate the tracking skill: success rate and MPJPE over every clip of a library.

Each clip is tracked from its first frame (no reference state initialisation) with
deterministic actions (the policy mean) until the clip ends. A clip *fails* when the mean
body position error (mean over the 24 bodies of ``|sim - ref|``, global) exceeds
``failure_distance`` (0.5 m, the paper's criterion) at any frame, or when the simulation
faults. MPJPE is the mean over frames of that error, in millimetres. ``frames`` counts the
evaluated control steps (the reset frame itself is not scored): ``ceil(duration / dt)``.
Each clip also says where its error comes from: the root-relative MPJPE (the pose, with
the roots put together), the root's horizontal drift and its signed height offset.

Clips are batched over ``num_envs`` environments; an environment that finishes a clip
starts the next pending one, and the policy runs on chunks of ``POLICY_BATCH`` rows, so
a clip's result does not depend on ``num_envs``, to the last bit. ``steps=1`` evaluates
1-step inference: the goal's first future frame is duplicated into every slot
(:func:`~skill_library.tracking.encoder.duplicate_first_frame`).

``action_noise`` > 0 adds zero-mean Gaussian noise of that standard deviation (radians, on
every PD target, drawn from ``seed`` for the whole batch each step, so a noisy result also
depends on ``num_envs``) to the deterministic actions: a robustness probe. A
clip that succeeds deterministically but fails under the training noise (0.055 rad) sits on
the edge of the tracker's basin, and the other way round.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, field

import numpy as np
import torch
from torch import Tensor

from hetskills_runtime.constants import FAILURE_DISTANCE
from hetskills_runtime.env.batched import EnvConfig
from hetskills_runtime.env.observation import Observation
from hetskills_runtime.motion.library import MotionLibrary
from hetskills_runtime.sim.model import SimConfig

from .policy import TrackingPolicy, one_step
from .task import TrackingTaskConfig, make_tracking_env

SEATED_PELVIS_DISTANCE = 0.1  # m: the pelvis on the seat where the reference sits
ERROR_PARTS = ("root_relative_mm", "root_drift_mm", "root_height_mm")


@dataclass
class ClipResult:
    clip_id: str
    frames: int
    success: bool
    mpjpe_mm: float
    max_error_m: float
    faulted: bool = False
    root_relative_mm: float = float("nan")  # mean root-relative body error (the pose alone)
    root_drift_mm: float = float("nan")  # mean horizontal distance of the root from its reference
    root_height_mm: float = float("nan")  # mean signed root height offset (negative: lower than the reference)
    dataset: str = ""  # the library entry's dataset and content tag (what `TrackingEval.groups` groups by)
    content: str = ""
    # Clips with a chair: the reference's seated frames, and the share of them with the pelvis within
    # SEATED_PELVIS_DISTANCE of its reference (sat down on the seat, not beside or above it).
    seated_frames: int = 0
    seated_pelvis_ok: float = float("nan")

    @property
    def sat(self) -> bool:
        """Sat on the seat: the pelvis where the reference's was on >= 90% of the seated frames."""
        return self.seated_frames > 0 and self.seated_pelvis_ok >= 0.9


GROUP_KEYS = ("dataset", "content")


@dataclass
class GroupResult:
    """The clips of one dataset or one kind of motion (content tag)."""

    name: str
    clips: int
    successes: int
    mpjpe_success_mm: float  # frame-weighted over the group's successful clips (nan when none)
    failed: list[str]

    @property
    def success_rate(self) -> float:
        return self.successes / self.clips


def _mean(values: list[float], weights: list[int]) -> float:
    total = sum(weights)
    return sum(v * w for v, w in zip(values, weights)) / total if total else float("nan")


@dataclass
class TrackingEval:
    split: str
    steps: int
    clips: list[ClipResult]
    success_rate: float
    mpjpe_mm: float  # mean over all frames of all clips
    mpjpe_success_mm: float  # mean over all frames of the successful clips (nan when none)
    wall_time_s: float
    extra: dict = field(default_factory=dict)
    # The successful clips' error in parts (frame-weighted means of the ClipResult fields of that name).
    success_error_parts_mm: dict = field(default_factory=dict)

    @classmethod
    def from_clips(cls, split: str, steps: int, clips: list[ClipResult], wall_time_s: float, extra: dict | None = None) -> "TrackingEval":
        frames = [c.frames for c in clips]
        ok = [c for c in clips if c.success]
        return cls(
            split=split, steps=steps, clips=clips,
            success_rate=len(ok) / len(clips) if clips else float("nan"),
            mpjpe_mm=_mean([c.mpjpe_mm for c in clips], frames),
            mpjpe_success_mm=_mean([c.mpjpe_mm for c in ok], [c.frames for c in ok]),
            wall_time_s=wall_time_s, extra=dict(extra or {}),
            success_error_parts_mm={k: _mean([getattr(c, k) for c in ok], [c.frames for c in ok]) for k in ERROR_PARTS},
        )

    def to_dict(self) -> dict:
        def clean(x):
            if isinstance(x, float) and not math.isfinite(x):
                return None
            if isinstance(x, dict):
                return {k: clean(v) for k, v in x.items()}
            if isinstance(x, list):
                return [clean(v) for v in x]
            return x

        return clean(asdict(self))

    def groups(self, key: str) -> list[GroupResult]:
        """Success per ``key`` ("dataset" or "content"), lowest success rate first."""
        if key not in GROUP_KEYS:
            raise ValueError(f"groups by one of {', '.join(GROUP_KEYS)}, got '{key}'")
        members: dict[str, list[ClipResult]] = {}
        for c in self.clips:
            members.setdefault(getattr(c, key) or "(none)", []).append(c)
        out = []
        for name, clips in members.items():
            ok = [c for c in clips if c.success]
            out.append(GroupResult(name, len(clips), len(ok), _mean([c.mpjpe_mm for c in ok], [c.frames for c in ok]),
                                   [c.clip_id for c in clips if not c.success]))
        return sorted(out, key=lambda g: (g.success_rate, -g.clips, g.name))

    def group_table(self, key: str):
        from rich.table import Table

        table = Table(title=f"tracking, {self.split} split, {self.steps}-step: success per {key}", show_edge=False)
        for col, justify in ((key, "left"), ("clips", "right"), ("success", "right"), ("MPJPE ok mm", "right"), ("failed", "left")):
            table.add_column(col, justify=justify)
        for g in self.groups(key):
            shown = ", ".join(g.failed[:3]) + (f" +{len(g.failed) - 3}" if len(g.failed) > 3 else "")
            mpjpe = f"{g.mpjpe_success_mm:.0f}" if math.isfinite(g.mpjpe_success_mm) else "-"
            table.add_row(g.name, str(g.clips), f"{g.successes} ({100 * g.success_rate:.0f}%)", mpjpe, shown)
        return table

    def worst(self, n: int | None = None) -> list[ClipResult]:
        ranked = sorted(self.clips, key=lambda c: (-c.max_error_m, c.clip_id))
        return ranked if n is None else ranked[:n]

    def table(self, worst: int = 20):
        from rich.table import Table

        shown = self.worst(worst)
        table = Table(title=f"tracking, {self.split} split, {self.steps}-step: worst {len(shown)} of {len(self.clips)} clips",
                      caption="pose: root-relative MPJPE; drift: the root's horizontal distance from its reference", show_edge=False)
        columns = (("clip", "left"), ("frames", "right"), ("result", "left"), ("MPJPE mm", "right"), ("pose mm", "right"),
                   ("drift mm", "right"), ("max err m", "right"))
        for col, justify in columns:
            table.add_column(col, justify=justify)
        for c in shown:
            result = "[green]ok[/]" if c.success else ("[red]fault[/]" if c.faulted else "[red]fail[/]")
            table.add_row(c.clip_id, str(c.frames), result, f"{c.mpjpe_mm:.0f}", f"{c.root_relative_mm:.0f}", f"{c.root_drift_mm:.0f}",
                          f"{c.max_error_m:.3f}")
        return table

    def summary(self) -> str:
        ok = sum(c.success for c in self.clips)
        succ = "n/a" if not math.isfinite(self.mpjpe_success_mm) else f"{self.mpjpe_success_mm:.1f} mm"
        parts = self.success_error_parts_mm
        if math.isfinite(self.mpjpe_success_mm) and parts:
            succ += (f": root-relative {parts['root_relative_mm']:.0f} mm, root drift {parts['root_drift_mm']:.0f} mm, "
                     f"root height {parts['root_height_mm']:+.0f} mm")
        chairs = [c for c in self.clips if c.seated_frames > 0]
        seated = f"; sat on the seat in {sum(c.sat for c in chairs)}/{len(chairs)} chair clips" if chairs else ""
        return (f"{self.split} split, {self.steps}-step inference: success {100 * self.success_rate:.1f}% ({ok}/{len(self.clips)} clips), "
                f"MPJPE {self.mpjpe_mm:.1f} mm (successful clips {succ}){seated}; {self.wall_time_s:.1f} s")


# -- acting ----------------------------------------------------------------------------
# Rows per policy call. The BLAS picks its float32 matmul kernel by the batch's shape (on the
# 2-core CPU machine 1-3 rows round differently from 4 or more, by ~5e-7), and closed-loop
# tracking amplifies such a difference in one action until a clip's result changes (issue 31).
# Calls of always this many rows (the last chunk padded) give each environment's row the same
# arithmetic whatever the number of environments and wherever its row sits in the batch.
# The rollouts run on one torch thread (as the trainer collects): with two, the padded calls
# compete with the simulator's pool and evaluation ran several times slower on 2 cores
# (the results are the same with either).
POLICY_BATCH = 16


def _act(policy: TrackingPolicy, obs: Observation, steps: int) -> Tensor:
    if steps == 1:
        obs = one_step(obs, policy.encoder.config.future_frames)
    n = obs["proprioception"].shape[0]
    padded = {k: torch.cat([v, v.new_zeros(-n % POLICY_BATCH, v.shape[1])]) for k, v in obs.items()}
    chunks = [dict(zip(padded, parts)) for parts in zip(*(v.split(POLICY_BATCH) for v in padded.values()))]
    return torch.cat([policy(chunk)[0] for chunk in chunks])[:n]


def _check_steps(policy: TrackingPolicy, steps: int) -> None:
    if steps not in (1, 2):
        raise ValueError(f"steps must be 1 or 2, got {steps}")
    if steps == 2 and policy.encoder.config.future_frames < 2:
        raise ValueError(f"2-step inference needs a policy with 2 future frames (this one has {policy.encoder.config.future_frames})")


def _sim_config(policy: TrackingPolicy, sim: SimConfig | None) -> SimConfig:
    return sim if sim is not None else getattr(policy, "sim_config", None) or SimConfig()


@torch.no_grad()
def evaluate_tracking(
    policy: TrackingPolicy,
    library: MotionLibrary,
    *,
    steps: int = 2,
    num_envs: int = 32,
    backend: str = "mujoco",
    sim: SimConfig | None = None,
    failure_distance: float = FAILURE_DISTANCE,
    split: str | None = None,
    action_noise: float = 0.0,
    seed: int = 0,
    progress=None,
) -> TrackingEval:
    """Track every clip of ``library`` from its first frame to its end (see the module doc).

    ``sim`` defaults to ``policy.sim_config`` (set by the loaders) or :class:`SimConfig`;
    ``progress(done, total)`` is called after each chunk of clips.
    """
    _check_steps(policy, steps)
    if not (action_noise >= 0 and math.isfinite(action_noise)):
        raise ValueError(f"action_noise must be a finite standard deviation >= 0, got {action_noise}")
    noise_generator = torch.Generator().manual_seed(seed)
    start = time.perf_counter()
    was_training = policy.training
    policy.eval()
    n_clips = len(library)
    n = min(num_envs, n_clips)
    env = make_tracking_env(
        library, EnvConfig(num_envs=n, backend=backend, max_episode_seconds=1e9, sim=_sim_config(policy, sim)),
        TrackingTaskConfig(future_frames=policy.encoder.config.future_frames, rsi_probability=0.0, termination_distance=1e9, error_parts=True),
    )
    done_clips: dict[int, ClipResult] = {}
    pending = list(range(n_clips))  # a queue: an env that finishes its clip starts the next one
    slot = [-1] * n  # clip index each env is tracking, -1 when idle
    errors: list[list[float]] = [[] for _ in range(n)]
    parts: list[list[tuple[float, float, float]]] = [[] for _ in range(n)]  # (root-relative, drift, height) in m
    root_offsets: list[list[float]] = [[] for _ in range(n)]
    seated = [_seated_frames(library, c) for c in range(n_clips)]  # per clip: (T,) reference frames on a chair, or None

    def begin(envs: list[int]) -> Tensor:
        clips = [pending.pop(0) for _ in envs]
        for e, c in zip(envs, clips):
            slot[e], errors[e], parts[e], root_offsets[e] = c, [], [], []
        return env.reset(torch.tensor(envs), {"clip": torch.tensor(clips), "time": torch.zeros(len(envs))})

    def finish(e: int, faulted: bool) -> None:
        err = np.asarray(errors[e], dtype=np.float64)
        bad = faulted or not np.isfinite(err).all()
        max_err = float(err.max()) if len(err) else 0.0
        relative, drift, height = (np.asarray(parts[e], dtype=np.float64).reshape(-1, 3).mean(0) * 1000) if len(err) else (0.0,) * 3
        done_clips[slot[e]] = ClipResult(
            clip_id=library.ids[slot[e]], frames=len(err), success=not bad and max_err <= failure_distance,
            mpjpe_mm=float(err.mean() * 1000) if len(err) else 0.0, max_error_m=max_err, faulted=faulted,
            root_relative_mm=float(relative), root_drift_mm=float(drift), root_height_mm=float(height),
            dataset=library.entries[slot[e]].dataset, content=library.entries[slot[e]].tags.get("content", ""),
            **_seated_result(seated[slot[e]], root_offsets[e]),
        )
        slot[e] = -1
        if progress is not None:
            progress(len(done_clips), n_clips)

    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # see POLICY_BATCH
    try:
        obs = begin(list(range(n)))
        while any(c >= 0 for c in slot):
            action = _act(policy, obs, steps)
            if action_noise > 0:
                action = action + action_noise * torch.randn(action.shape, generator=noise_generator)
            obs, _, _, _, info = env.step(action)
            err, fault = info["mean_body_error"].tolist(), info["faulted"].tolist()
            offset = info["root_offset"]
            frame_parts = torch.stack([info["root_relative_error"], offset[:, :2].norm(dim=-1), offset[:, 2]], -1).tolist()
            root_distance = offset.norm(dim=-1).tolist()
            done = set(info["done_ids"].tolist()) if "done_ids" in info else set()
            restart = []
            for e in range(n):
                if slot[e] < 0:
                    continue  # idle (the queue is empty): stepped along, ignored
                if fault[e]:  # the backend reset a faulted env: its clip ends as a failure
                    finish(e, True)
                else:
                    errors[e].append(err[e])
                    parts[e].append(frame_parts[e])
                    root_offsets[e].append(root_distance[e])
                    if e in done:  # truncated at the clip end (the task already reset it elsewhere)
                        finish(e, False)
                if slot[e] < 0 and len(restart) < len(pending):  # several may finish in one step
                    restart.append(e)
            if restart:
                obs = begin(restart)
    finally:
        env.close()
        policy.train(was_training)
        torch.set_num_threads(threads)
    results = [done_clips[i] for i in range(n_clips)]
    split = split if split is not None else _library_split(library)
    extra = {"num_envs": n, "backend": backend}
    if action_noise > 0:
        extra.update(action_noise=action_noise, seed=seed)
    return TrackingEval.from_clips(split, steps, results, time.perf_counter() - start, extra)


def _seated_frames(library: MotionLibrary, index: int) -> np.ndarray | None:
    """Frames of clip ``index`` in which its reference sits on one of its chairs (None: no chair)."""
    chairs = [o for o in library.entries[index].scene if o.get("kind") == "chair"]
    if not chairs:
        return None
    from hetskills_runtime.motion.scene_fit import seated_on

    clip = library.clips[index]
    return np.any([seated_on(clip, float(c.get("seat_height", 0.45))) for c in chairs], axis=0)


def _seated_result(seated: np.ndarray | None, root_distance: list[float]) -> dict:
    """ClipResult's seated fields. Step k of an episode tracks reference frame k + 1 (control rate =
    clip rate); frames after a fault count as off the seat."""
    if seated is None:
        return {}
    seated = seated.copy()
    seated[0] = False  # the start frame is the reference itself
    frames = int(seated.sum())
    if frames == 0:
        return {"seated_frames": 0}
    distance = np.full(len(seated), np.inf)
    tracked = np.asarray(root_distance[: len(seated) - 1], dtype=np.float64)
    distance[1 : len(tracked) + 1] = tracked
    return {"seated_frames": frames, "seated_pelvis_ok": float((distance[seated] <= SEATED_PELVIS_DISTANCE).mean())}


def _library_split(library: MotionLibrary) -> str:
    splits = sorted({e.split for e in library.entries})
    return splits[0] if len(splits) == 1 else "+".join(splits)


@torch.no_grad()
def track_clip(
    policy: TrackingPolicy,
    library: MotionLibrary,
    clip_id: str,
    *,
    seconds: float | None = None,
    steps: int = 2,
    backend: str = "mujoco",
    sim: SimConfig | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One clip from its first frame: simulated qpos (T, 76), reference qpos (T, 76) and the
    mean body error (T,) in metres per control step (qpos: root pos, root quat wxyz, hinges)."""
    _check_steps(policy, steps)
    index = library.index_of(clip_id)
    was_training = policy.training
    policy.eval()
    env = make_tracking_env(
        library, EnvConfig(num_envs=1, backend=backend, max_episode_seconds=1e9, sim=_sim_config(policy, sim)),
        TrackingTaskConfig(future_frames=policy.encoder.config.future_frames, rsi_probability=0.0, termination_distance=1e9,
                           end_at_clip_end=False),
    )
    duration = float(library.durations[index]) if seconds is None else min(seconds, float(library.durations[index]))
    count = max(1, math.ceil(duration / env.dt - 1e-6))
    sim_q, ref_q, err = [], [], []
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # see POLICY_BATCH
    try:
        obs = env.reset(torch.tensor([0]), {"clip": torch.tensor([index]), "time": torch.zeros(1)})
        for _ in range(count):
            obs, _, _, _, info = env.step(_act(policy, obs, steps))
            if bool(info["faulted"][0]):
                break
            r, ref = env.readout, env.task.reference()
            err.append(float((r.body_pos[0] - ref.body_pos[0]).norm(dim=-1).mean()))
            sim_q.append(_qpos(r.body_pos[0, 0], r.body_rot[0, 0], r.hinge_pos[0]))
            ref_q.append(_qpos(ref.root_pos[0], ref.root_rot[0], ref.hinge_pos[0]))
    finally:
        env.close()
        policy.train(was_training)
        torch.set_num_threads(threads)
    return np.asarray(sim_q).reshape(-1, 76), np.asarray(ref_q).reshape(-1, 76), np.asarray(err)


def _qpos(root_pos: Tensor, root_rot: Tensor, hinges: Tensor) -> np.ndarray:
    return np.concatenate([root_pos.double().numpy(), root_rot.double().numpy(), hinges.double().numpy()])


