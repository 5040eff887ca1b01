"""Evaluate the VR tracking skill: success on the tracked points, full-body MPJPE (paper Table "VR").

Every clip of a library is followed from its first frame to its end with the deterministic
policy (the sparse goal of the next reference frame). A clip *fails* when the mean position error
of the head and both hands (the tracked points) against the reference exceeds
``failure_distance`` (0.5 m, the paper's VR criterion) at any frame, or the simulation faults.
Reported per clip and over the library (frame-weighted): the tracked points' mean error, MPJPE
over all 24 bodies (mm; the lower body is underdetermined, so it is a reconstruction error, not
the success measure), and the tracking skill's full-body criterion (mean body error <= 0.5 m at
every frame) for comparison. ``frames`` = ``ceil(duration / dt)`` control steps.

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

from .goal import TRACKED
from .task import VRTrackingTaskConfig, make_vr_env


@dataclass
class VRClipResult:
    clip_id: str
    frames: int
    success: bool  # tracked points within failure_distance at every frame, no fault
    tracked_mm: float  # mean over frames of the head and hands' mean position error
    mpjpe_mm: float  # mean over frames of the mean body position error (24 bodies)
    max_tracked_error_m: float
    max_body_error_m: float
    body_success: bool  # the full-body criterion (tracking's): mean body error <= failure_distance at every frame
    faulted: bool = False


@dataclass
class VREval(ClipSetEval):
    @property
    def body_success_rate(self) -> float:
        return sum(c.body_success for c in self.clips) / len(self.clips) if self.clips else float("nan")

    @property
    def tracked_mm(self) -> float:
        return weighted_mean([c.tracked_mm for c in self.clips], [c.frames for c in self.clips])

    @property
    def mpjpe_mm(self) -> float:
        return weighted_mean([c.mpjpe_mm for c in self.clips], [c.frames for c in self.clips])

    def summary_figures(self) -> dict:
        return {"success_rate": self.success_rate, "body_success_rate": self.body_success_rate,
                "tracked_mm": self.tracked_mm, "mpjpe_mm": self.mpjpe_mm}

    def summary(self) -> str:
        ok = sum(c.success for c in self.clips)
        return (f"VR tracking: success {100 * self.success_rate:.1f}% ({ok}/{len(self.clips)} clips, head and hands within "
                f"{self.extra.get('failure_distance', FAILURE_DISTANCE):g} m), tracked points {self.tracked_mm:.1f} mm, "
                f"MPJPE {self.mpjpe_mm:.1f} mm (full-body success {100 * self.body_success_rate:.1f}%); {self.wall_time_s:.1f} s")


@torch.no_grad()
def evaluate_vr(policy, library: MotionLibrary, *, num_envs: int = 32, backend: str = "mujoco", sim: SimConfig | None = None,
                failure_distance: float = FAILURE_DISTANCE, progress=None) -> VREval:
    """Follow every clip of ``library`` from its first frame (see the module doc); ``policy(obs) -> (action, z)``;
    ``sim`` defaults to ``policy.sim_config`` (set by :func:`policy_from_skills`), else :class:`SimConfig`."""
    begin = time.perf_counter()
    count = len(library)
    n = max(1, min(num_envs, count))
    sim = sim if sim is not None else getattr(policy, "sim_config", None) or SimConfig()
    task = VRTrackingTaskConfig(rsi_probability=0.0, termination_distance=1e9, end_at_clip_end=False)
    env = make_vr_env(library, EnvConfig(num_envs=n, backend=backend, max_episode_seconds=1e9, sim=sim), task)
    frames = control_steps(library.durations, env.dt)
    results: list[VRClipResult] = []
    with evaluating(policy, env):
        for clips, padded in clip_batches(count, n):
            obs = env.reset(None, {"clip": torch.tensor(padded), "time": torch.zeros(n)})
            steps = max(frames[c] for c in clips)
            tracked, body = torch.zeros(steps, n), torch.zeros(steps, n)
            faulted = torch.zeros(n, dtype=torch.bool)
            alive = torch.ones(steps, n, dtype=torch.bool)  # frames before a fault (a faulted env restarts elsewhere)
            for k in range(steps):
                action = _act(policy, {g: v for g, v in obs.items() if g != "privileged"}, 2)
                obs, _, _, _, info = env.step(action)
                faulted |= info["faulted"]
                alive[k] = ~faulted
                tracked[k], body[k] = info["tracked_error"], info["mean_body_error"]
            for e, c in enumerate(clips):
                keep = alive[: frames[c], e]
                t, b = tracked[: frames[c], e][keep], body[: frames[c], e][keep]
                max_t, max_b = (float(t.max()), float(b.max())) if len(t) else (0.0, 0.0)
                bad = bool(faulted[e]) or not bool(torch.isfinite(t).all() and torch.isfinite(b).all())
                results.append(VRClipResult(
                    library.ids[c], int(keep.sum()), not bad and max_t <= failure_distance,
                    float(t.mean() * 1000) if len(t) else 0.0, float(b.mean() * 1000) if len(b) else 0.0,
                    max_t, max_b, not bad and max_b <= failure_distance, bool(faulted[e])))
            if progress is not None:
                progress(len(results), count)
    return VREval(results, time.perf_counter() - begin, {"num_envs": n, "backend": backend, "failure_distance": failure_distance})


def policy_from_skills(root=None):
    """The shared decoder and the VR tracking skill from a skill folder, checked to belong together."""
    from .policy import VRTrackingPolicy

    return distilled_policy("vr_tracking", VRTrackingPolicy, root)


@torch.no_grad()
def follow_clip(policy, library: MotionLibrary, clip_id: str, *, seconds: float | None = None, backend: str = "mujoco",
                sim: SimConfig | None = None) -> dict[str, np.ndarray]:
    """One clip's head and hands from its first frame, for watching: per control step the simulated qpos (T, 76),
    the reference's (T, 76), the three tracked targets' positions (T, 3, 3; Head, L_Hand, R_Hand), and the
    tracked points' mean error and the mean body error (T,) in metres. Stops early at a fault."""
    index = library.index_of(clip_id)
    sim = sim if sim is not None else getattr(policy, "sim_config", None) or SimConfig()
    task = VRTrackingTaskConfig(rsi_probability=0.0, termination_distance=1e9, end_at_clip_end=False)
    env = make_vr_env(library, EnvConfig(num_envs=1, backend=backend, max_episode_seconds=1e9, sim=sim), task)
    duration = float(library.durations[index]) if seconds is None else min(seconds, float(library.durations[index]))
    out: dict[str, list] = {"sim_qpos": [], "ref_qpos": [], "targets": [], "tracked_error": [], "body_error": []}
    with evaluating(policy, env):
        obs = env.reset(torch.tensor([0]), {"clip": torch.tensor([index]), "time": torch.zeros(1)})
        for _ in range(control_steps([duration], env.dt)[0]):
            obs, _, _, _, info = env.step(_act(policy, {g: v for g, v in obs.items() if g != "privileged"}, 2))
            if bool(info["faulted"][0]):
                break
            r, ref = env.readout, env.task.reference()
            out["sim_qpos"].append(_qpos(r.body_pos[0, 0], r.body_rot[0, 0], r.hinge_pos[0]))
            out["ref_qpos"].append(_qpos(ref.root_pos[0], ref.root_rot[0], ref.hinge_pos[0]))
            out["targets"].append(ref.body_pos[0, TRACKED].double().numpy())
            out["tracked_error"].append(float(info["tracked_error"][0]))
            out["body_error"].append(float(info["mean_body_error"][0]))
    shapes = {"sim_qpos": (-1, 76), "ref_qpos": (-1, 76), "targets": (-1, 3, 3), "tracked_error": (-1,), "body_error": (-1,)}
    return {k: np.asarray(v, dtype=np.float64).reshape(shapes[k]) for k, v in out.items()}
