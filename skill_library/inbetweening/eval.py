"""Evaluate the in-betweening skill: success at the keyframes, keyframe pose error.

Every clip of a library is played from its first frame with the deterministic policy; its
keyframes are the clip's frames every ``interval`` (30) control steps (1 s), the last one clamped
to the clip's end, each shown to the policy from the previous keyframe's time on (the task with
``keyframe_interval``). A clip *succeeds* when at every keyframe's time the mean body position
error against that keyframe is at most ``failure_distance`` (0.5 m) and the simulation does not
fault. Reported per clip and over the library (keyframe-weighted): the mean body error at the
keyframes (mm) and the keyframe *pose* error (mm; the mean body error with both roots put
together, :func:`~skill_library.tracking.task.tracking_error_parts`). ``frames`` =
``ceil(duration / dt)`` control steps.

Clips run in chunks of ``num_envs`` environments (the last one padded with its first clip),
the policy on rows of the tracking evaluation's fixed batch size, on one torch thread.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import torch

from hetskills_runtime.constants import FAILURE_DISTANCE
from hetskills_runtime.env.batched import EnvConfig
from hetskills_runtime.motion.library import MotionLibrary
from hetskills_runtime.sim.model import SimConfig
from skill_library.evaluation import ClipSetEval, clip_batches, control_steps, distilled_policy, evaluating, weighted_mean
from skill_library.tracking.eval import _act, _qpos
from skill_library.tracking.task import tracking_error_parts

from . import lafan_benchmark
from .task import InbetweeningTaskConfig, make_inbetweening_env

KEYFRAME_INTERVAL = 30  # control steps between evaluation keyframes
run_lafan_benchmark = lafan_benchmark.run_benchmark  # the LAFAN1 benchmark, for `hetskills eval lafan` (see that module)


@dataclass
class InbetweenClipResult:
    clip_id: str
    frames: int
    keyframes: int
    success: bool  # every keyframe within failure_distance at its time, no fault
    keyframe_mm: float  # mean over keyframes of the mean body position error at its time
    keyframe_pose_mm: float  # the same, root-relative (the pose alone)
    max_keyframe_error_m: float
    faulted: bool = False


@dataclass
class InbetweenEval(ClipSetEval):
    @property
    def keyframe_mm(self) -> float:
        return weighted_mean([c.keyframe_mm for c in self.clips], [c.keyframes for c in self.clips])

    @property
    def keyframe_pose_mm(self) -> float:
        return weighted_mean([c.keyframe_pose_mm for c in self.clips], [c.keyframes for c in self.clips])

    def summary_figures(self) -> dict:
        return {"success_rate": self.success_rate, "keyframe_mm": self.keyframe_mm, "keyframe_pose_mm": self.keyframe_pose_mm}

    def summary(self) -> str:
        ok = sum(c.success for c in self.clips)
        return (f"in-betweening: success {100 * self.success_rate:.1f}% ({ok}/{len(self.clips)} clips, every keyframe within "
                f"{self.extra.get('failure_distance', FAILURE_DISTANCE):g} m), keyframe error {self.keyframe_mm:.1f} mm, "
                f"keyframe pose error {self.keyframe_pose_mm:.1f} mm; {self.wall_time_s:.1f} s")


@torch.no_grad()
def evaluate_inbetweening(policy, library: MotionLibrary, *, num_envs: int = 32, backend: str = "mujoco", sim: SimConfig | None = None,
                          failure_distance: float = FAILURE_DISTANCE, interval: int = KEYFRAME_INTERVAL, progress=None) -> InbetweenEval:
    """Play every clip of ``library`` to its keyframes (see the module doc); ``policy(obs) -> (action, z)``;
    ``sim`` defaults to ``policy.sim_config`` (set by :func:`policy_from_skills`), else :class:`SimConfig`."""
    begin = time.perf_counter()
    count = len(library)
    n = max(1, min(num_envs, count))
    sim = sim if sim is not None else getattr(policy, "sim_config", None) or SimConfig()
    task = InbetweeningTaskConfig(rsi_probability=0.0, termination_distance=1e9, end_at_clip_end=False, keyframe_interval=interval)
    env = make_inbetweening_env(library, EnvConfig(num_envs=n, backend=backend, max_episode_seconds=1e9, sim=sim), task)
    frames = control_steps(library.durations, env.dt)
    results: list[InbetweenClipResult] = []
    with evaluating(policy, env):
        for clips, padded in clip_batches(count, n):
            obs = env.reset(None, {"clip": torch.tensor(padded), "time": torch.zeros(n)})
            steps = max(frames[c] for c in clips)
            events: list[list[tuple[float, float, float]]] = [[] for _ in range(n)]  # (keyframe time, error, pose error)
            faulted = torch.zeros(n, dtype=torch.bool)
            for k in range(steps):
                action = _act(policy, {g: v for g, v in obs.items() if g != "privileged"}, 2)
                keys = env.task.keys[0].body_pos.clone()
                obs, _, _, _, info = env.step(action)
                faulted |= info["faulted"]
                _, pose_error = tracking_error_parts(env.readout.body_pos, keys)
                for e in info["keyframe_reached"].nonzero().squeeze(1).tolist():
                    key_time = float(info["keyframe_time"][e])
                    seen = events[e] and abs(events[e][-1][0] - key_time) < 1e-9  # a keyframe held at the clip's end
                    if k < frames[padded[e]] and not faulted[e] and not seen:
                        events[e].append((key_time, float(info["keyframe_error"][e]), float(pose_error[e])))
            for e, c in enumerate(clips):
                errors = torch.tensor([x[1] for x in events[e]])
                poses = torch.tensor([x[2] for x in events[e]])
                bad = bool(faulted[e]) or not bool(torch.isfinite(errors).all()) or not len(errors)
                worst = float(errors.max()) if len(errors) else 0.0
                results.append(InbetweenClipResult(
                    library.ids[c], frames[c], len(errors), not bad and worst <= failure_distance,
                    float(errors.mean() * 1000) if len(errors) else 0.0, float(poses.mean() * 1000) if len(poses) else 0.0,
                    worst, bool(faulted[e])))
            if progress is not None:
                progress(len(results), count)
    return InbetweenEval(results, time.perf_counter() - begin,
                         {"num_envs": n, "backend": backend, "failure_distance": failure_distance, "interval": interval})


def policy_from_skills(root=None):
    """The shared decoder and the in-betweening skill from a skill folder, checked to belong together."""
    from .policy import InbetweeningPolicy

    return distilled_policy("inbetweening", InbetweeningPolicy, root)


@torch.no_grad()
def play_clip(policy, library: MotionLibrary, clip_id: str, *, interval: int = KEYFRAME_INTERVAL, seconds: float | None = None,
              backend: str = "mujoco", sim: SimConfig | None = None) -> dict[str, np.ndarray]:
    """One clip to its keyframes (every ``interval`` control steps from its first frame, as the evaluation), for
    watching: per control step the simulated qpos (T, 76), the qpos of the keyframe that step heads for (T, 76),
    the seconds left to it (T,), and at each keyframe's time its error (``keyframe_error``, (T,), NaN between
    keyframes). Stops early at a fault."""
    index = library.index_of(clip_id)
    sim = sim if sim is not None else getattr(policy, "sim_config", None) or SimConfig()
    task = InbetweeningTaskConfig(rsi_probability=0.0, termination_distance=1e9, end_at_clip_end=False, keyframe_interval=interval)
    env = make_inbetweening_env(library, EnvConfig(num_envs=1, backend=backend, max_episode_seconds=1e9, sim=sim), task)
    duration = float(library.durations[index]) if seconds is None else min(seconds, float(library.durations[index]))
    out: dict[str, list] = {"sim_qpos": [], "key_qpos": [], "seconds_left": [], "keyframe_error": []}
    with evaluating(policy, env):
        obs = env.reset(torch.tensor([0]), {"clip": torch.tensor([index]), "time": torch.zeros(1)})
        for _ in range(control_steps([duration], env.dt)[0]):
            key, left = env.task.keys[0], float(env.task.offset()[0])
            key_qpos = _qpos(key.root_pos[0], key.root_rot[0], key.hinge_pos[0])
            obs, _, _, _, info = env.step(_act(policy, {g: v for g, v in obs.items() if g != "privileged"}, 2))
            if bool(info["faulted"][0]):
                break
            r = env.readout
            out["sim_qpos"].append(_qpos(r.body_pos[0, 0], r.body_rot[0, 0], r.hinge_pos[0]))
            out["key_qpos"].append(key_qpos)
            out["seconds_left"].append(max(0.0, left - env.dt))
            out["keyframe_error"].append(float(info["keyframe_error"][0]) if bool(info["keyframe_reached"][0]) else float("nan"))
    shapes = {"sim_qpos": (-1, 76), "key_qpos": (-1, 76), "seconds_left": (-1,), "keyframe_error": (-1,)}
    return {k: np.asarray(v, dtype=np.float64).reshape(shapes[k]) for k, v in out.items()}
