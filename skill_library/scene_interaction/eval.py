"""Evaluate the HSI skill: the issue's sit evaluation (:func:`evaluate_sitting`, ``hetskills eval hsi``:
random chairs, sit down, stand up; in :mod:`.sitting`) and the clip replay (:func:`evaluate_scene_interaction`,
``hetskills eval hsi --replay``): sat on the seat / lay on the couch, keyframe pose error.

Clip replay: every clip of a library that carries furniture is played from its first frame, its chair or couch
in place, with the deterministic policy; its keyframes are the clip's frames every ``interval``
(30) control steps (the HSI task with ``keyframe_interval``, as the in-betweening evaluation). Per
clip: the reference's *interaction frames* (seated on one of its chairs,
:func:`~skill_library.tracking.eval._seated_frames`; lying, for a couch,
:func:`~hetskills_runtime.motion.scene_fit.lying_frames`) and the share of them with the pelvis
within ``SEATED_PELVIS_DISTANCE`` (10 cm) of the reference's (:func:`~skill_library.tracking.eval._seated_result`).
A clip *succeeds* when the simulation does not fault, it reached at least 90% of its interaction
frames so (the tracking evaluation's ``sat``), and every keyframe was within ``failure_distance``
(0.5 m). Reported: success rate, interaction share, mean keyframe error and keyframe pose error (mm).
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
from skill_library.evaluation import clip_batches, control_steps, distilled_policy, evaluating, weighted_mean
from skill_library.inbetweening.eval import KEYFRAME_INTERVAL, InbetweenEval
from skill_library.tracking.eval import _act, _seated_frames, _seated_result
from skill_library.tracking.task import tracking_error_parts

from .sitting import SitEpisode, SittingEval, evaluate_sitting, sitting_success
from .task import SceneInteractionTaskConfig, furniture_clips, make_scene_interaction_env

__all__ = ["InteractionEval", "SitEpisode", "SittingEval", "evaluate_scene_interaction", "evaluate_sitting", "policy_from_skills",
           "sitting_success"]

SAT_SHARE = 0.9  # of the interaction frames with the pelvis within 10 cm (the tracking evaluation's `sat`)


@dataclass
class InteractionClipResult:
    clip_id: str
    frames: int
    kind: str  # "sit" (a chair) or "lie" (a couch)
    success: bool
    interaction_frames: int  # reference frames seated / lying
    pelvis_ok: float  # share of them with the pelvis within 10 cm of the reference's (nan: none)
    keyframes: int
    keyframe_mm: float
    keyframe_pose_mm: float
    faulted: bool = False


@dataclass
class InteractionEval(InbetweenEval):
    @property
    def interaction_share(self) -> float:
        return weighted_mean([c.pelvis_ok for c in self.clips], [c.interaction_frames for c in self.clips])

    def summary_figures(self) -> dict:
        return {"success_rate": self.success_rate, "interaction_share": self.interaction_share, "keyframe_mm": self.keyframe_mm,
                "keyframe_pose_mm": self.keyframe_pose_mm}

    def summary(self) -> str:
        ok = sum(c.success for c in self.clips)
        return (f"scene interaction: success {100 * self.success_rate:.1f}% ({ok}/{len(self.clips)} clips sat / lay with the pelvis "
                f"within 10 cm on >= {100 * SAT_SHARE:.0f}% of the frames), pelvis on the seat {100 * self.interaction_share:.1f}% "
                f"of the interaction frames, keyframe error {self.keyframe_mm:.1f} mm, pose {self.keyframe_pose_mm:.1f} mm; "
                f"{self.wall_time_s:.1f} s")


def interaction_frames(library: MotionLibrary, index: int) -> tuple[str, np.ndarray | None]:
    """("sit", seated frames) for a clip with a chair, ("lie", lying frames) for one with a couch."""
    from hetskills_runtime.motion.scene_fit import lying_frames

    seated = _seated_frames(library, index)
    if seated is not None:
        return "sit", seated
    return "lie", lying_frames(library.clips[index])


@torch.no_grad()
def evaluate_scene_interaction(policy, library: MotionLibrary, *, num_envs: int = 32, backend: str = "mujoco", sim: SimConfig | None = None,
                               failure_distance: float = FAILURE_DISTANCE, interval: int = KEYFRAME_INTERVAL,
                               progress=None) -> InteractionEval:
    """Play every furniture clip of ``library`` (see the module doc); ``policy(obs) -> (action, z)``."""
    begin = time.perf_counter()
    chosen = furniture_clips(library)
    n = max(1, min(num_envs, len(chosen)))
    sim = sim if sim is not None else getattr(policy, "sim_config", None) or SimConfig()
    task = SceneInteractionTaskConfig(rsi_probability=0.0, termination_distance=1e9, end_at_clip_end=False, keyframe_interval=interval,
                                      random_seat_probability=0.0)  # the clips' own seat heights
    env = make_scene_interaction_env(library, EnvConfig(num_envs=n, backend=backend, max_episode_seconds=1e9, sim=sim), task)
    frames = control_steps(library.durations, env.dt)
    results: list[InteractionClipResult] = []
    with evaluating(policy, env):
        for slots, padded in clip_batches(len(chosen), n):
            clips = [chosen[s] for s in padded]
            obs = env.reset(None, {"clip": torch.tensor(clips), "time": torch.zeros(n)})
            steps = max(frames[c] for c in clips)
            pelvis = torch.zeros(steps, n)
            keys: list[list[tuple[float, float]]] = [[] for _ in range(n)]  # (error, pose error) at each keyframe
            faulted = torch.zeros(n, dtype=torch.bool)
            reached = torch.full((n,), steps)  # steps played before a fault
            for k in range(steps):
                action = _act(policy, {g: v for g, v in obs.items() if g != "privileged"}, 2)
                target = env.task.keys[0].body_pos.clone()
                obs, _, _, _, info = env.step(action)
                reached[info["faulted"] & ~faulted] = k
                faulted |= info["faulted"]
                pelvis[k] = (env.readout.body_pos[:, 0] - env.task.refs[0].body_pos[:, 0]).norm(dim=-1)
                _, pose_error = tracking_error_parts(env.readout.body_pos, target)
                for e in info["keyframe_reached"].nonzero().squeeze(1).tolist():
                    if k < frames[clips[e]] and not faulted[e]:
                        keys[e].append((float(info["keyframe_error"][e]), float(pose_error[e])))
            for e, s in enumerate(slots):
                c = chosen[s]
                kind, mask = interaction_frames(library, c)
                steps_c = frames[c]
                # Frames after a fault count as off the seat (``_seated_result`` takes the steps played).
                seated = _seated_result(mask, pelvis[:min(steps_c, int(reached[e])), e].tolist())
                errors = torch.tensor([x[0] for x in keys[e]])
                poses = torch.tensor([x[1] for x in keys[e]])
                share = seated.get("seated_pelvis_ok", float("nan"))
                ok = (not bool(faulted[e]) and seated.get("seated_frames", 0) > 0 and share >= SAT_SHARE
                      and bool((errors <= failure_distance).all()))
                results.append(InteractionClipResult(
                    library.ids[c], steps_c, kind, ok, seated.get("seated_frames", 0), share, len(errors),
                    float(errors.mean() * 1000) if len(errors) else 0.0, float(poses.mean() * 1000) if len(poses) else 0.0,
                    bool(faulted[e])))
            if progress is not None:
                progress(len(results), len(chosen))
    return InteractionEval(results, time.perf_counter() - begin,
                           {"num_envs": n, "backend": backend, "failure_distance": failure_distance, "interval": interval})


def policy_from_skills(root=None):
    """The shared decoder and the HSI skill from a skill folder, checked to belong together."""
    from .policy import SceneInteractionPolicy

    return distilled_policy("scene_interaction", SceneInteractionPolicy, root)
