"""Evaluate a stage-4 downstream skill (path_follow, strike, pick_up, carry_to, put_down) in its own training task.

The exported checkpoint (``<root>/<skill>.{safetensors,json}``) is run with the frozen shared decoder in the task env
it was trained in (the manifest's ``training.config``: its ``env`` and ``task``; ``num_envs`` is the evaluation's),
with the deterministic policy: the mean latent ``z_hat`` (no exploration noise) decoded into PD targets. Episodes are
batched: environment slot ``i`` runs episodes ``i, i + n, i + 2n, ...`` (auto-reset by the env), so every episode
counts whatever its length. Per episode: success by the task's rule (:data:`RULES`), the summed reward, the length,
and why it ended (``success``, ``fall``, ``lost``: the task's other terminations, off the path or the box dropped,
``foul``: a strike target first touched by a body that may not strike it, ``fault``: a simulation fault,
``timeout``: the env's time limit, ``missed``: the task's own end without success).
The gate weights ``alpha`` (parts x M prompts) of every step of one episode (0 unless ``gate_episode``) are recorded (:func:`draw_gate_heatmap`
draws them as the paper's fig. MoE_weight). With ``video=N`` the first ``N`` episodes are recorded step by step (the
humanoid's qpos, the free objects' and the mocap platforms' poses, the path of a task with one) until each ends, and
:func:`render_episode_video` draws them after the loop as a grid MP4 (:func:`~hetskills_runtime.record.replay.render_tracks`).

Naturalness (:mod:`skill_library.naturalness`): per episode the mean joint power (``sum_i |tau_i qdot_i|``, W) and
the mean jerk (third finite difference of the body positions, m/s^3, mean over bodies), in every episode's result
and as means over the episodes in the JSON (``naturalness``) and the summary. A task with a moving target
(path_follow, carry_to) also gets how it follows (``following``): the root's mean horizontal speed and the mean
cosine between its horizontal velocity and the direction to the target (1: it walks straight at the target; a
character that keeps up in speed but walks across the path shows near 0). The policy may also be a plain
joint-action policy without gates (the scratch baseline, ``training/stages/scratch.py``): ``policy.act(obs)[0]``
gives its PD targets and no gate weights are recorded (nor for a no-prior ablation's skill).

Success rules (each judged from the readout and the task's state before the env's auto-reset):

* ``path_follow``: the episode ends with the target at the path's end, not terminated (no fall, never 1.5 m off):
  the issue's and the paper's "reaches the path's end without terminating". The report also counts the stricter
  "followed closely": a success whose root-target distance averaged over the episode is below
  ``PATH_FOLLOW_MEAN_DISTANCE`` (0.5 m), as a character that trails the target by a metre still succeeds;
* ``strike``: the target tilted past the task's ``knocked_angle`` (78 degrees) before the episode ended;
* ``pick_up``: the box's lowest corner reached the task's ``target_height`` (0.8 m);
* ``carry_to``: at some step the path's target had reached its end, the root was within ``REACH_RADIUS`` (the
  program language's ``reached`` radius) of the path's end beside the platform, and the box was held (its lowest
  corner above ``drop_height``, both hands within ``grasp_radius`` of its faces);
* ``put_down``: the task's own success (the box placed on the platform, still, and released).
"""

from __future__ import annotations

import time
from contextlib import nullcontext
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np
import torch
from torch import Tensor

from hetskills_runtime.config import from_dict
from hetskills_runtime.env.batched import EnvConfig
from skill_library.evaluation import evaluating, json_number
from skill_library.language_prior import LanguageGuidedPolicy
from skill_library.naturalness import NaturalnessMeter, mean_defined
from skill_library.path_follow.task import PathFollowTaskConfig, end_time, make_path_follow_env
from skill_library.pick_place import common as C
from skill_library.pick_place.skill import REACH_RADIUS
from skill_library.pick_place.task_carry_to import CarryToTaskConfig, make_carry_to_env
from skill_library.pick_place.task_pick_up import PickUpTaskConfig, make_pick_up_env
from skill_library.pick_place.task_put_down import PutDownTaskConfig, make_put_down_env
from skill_library.strike.task import StrikeTaskConfig, make_strike_env

__all__ = ["SKILLS", "RULES", "SuccessRule", "DownstreamEval", "EpisodeResult", "load_downstream_policy", "make_eval_env",
           "evaluate_downstream", "episode_success", "failure_reason", "draw_gate_heatmap", "PATH_FOLLOW_MEAN_DISTANCE",
           "EpisodeRecorder", "render_episode_video"]

PATH_FOLLOW_MEAN_DISTANCE = 0.5  # m, the episode's mean root-target distance for a followed path
REASONS = ("success", "fall", "lost", "foul", "fault", "timeout", "missed")


# -- the success rules: per step, "does the condition hold now" -------------------------------------------------------
def path_follow_met(task, r, step) -> Tensor:
    """The moving target has reached the path's end (the rest of the rule is judged on the episode, see :func:`episode_success`)."""
    return task.env.elapsed >= end_time(task.cumulative, task.speed, task.cfg.acceleration, task.start_speed) - 1e-6


def strike_met(task, r, step) -> Tensor:
    return step.info["knocked_down"].clone()  # tilt > knocked_angle, sticky within the episode


def pick_up_met(task, r, step) -> Tensor:
    box_pos, box_rot = task.box_pose(r)
    return C.lowest_corner(box_pos, box_rot, task.box_size) >= task.cfg.target_height


def carry_to_met(task, r, step) -> Tensor:
    cfg = task.cfg
    box_pos, box_rot = task.box_pose(r)
    _, _, d_r, d_l = task.grasp(r.body_pos, box_pos, box_rot)
    held = (C.lowest_corner(box_pos, box_rot, task.box_size) >= cfg.drop_height) & (d_r <= cfg.grasp_radius) & (d_l <= cfg.grasp_radius)
    at_end = task.env.elapsed >= end_time(task.cumulative, task.speed, cfg.acceleration) - 1e-6
    near = (r.body_pos[:, 0, :2] - task.points[:, -1]).norm(dim=-1) <= REACH_RADIUS
    return at_end & near & held & ~step.terminated


def put_down_met(task, r, step) -> Tensor:
    return step.info["placed"].clone()


@dataclass(frozen=True)
class SuccessRule:
    text: str  # written in the report
    met: Callable  # (task, readout, TaskStep) -> (N,) bool: the condition holds at this step
    at_end: bool = False  # True: judged on the episode's last step (and not terminated); False: at any step
    close_mean_distance: float | None = None  # "followed closely": a success whose mean info["target_distance"] is below this
    start_distance_bins: tuple[float, ...] | None = None  # m, edges: success is also reported per start distance to the target


RULES: dict[str, SuccessRule] = {
    "path_follow": SuccessRule("ends with the target at the path's end, not terminated (never 1.5 m off the target, no fall)",
                               path_follow_met, at_end=True, close_mean_distance=PATH_FOLLOW_MEAN_DISTANCE),
    "strike": SuccessRule("the target tilted past the knocked-down angle (78 deg) before the episode ended", strike_met,
                          start_distance_bins=(0.5, 3.0, 6.0, 10.0)),
    "pick_up": SuccessRule("the box's lowest corner reached the lift target height (0.8 m)", pick_up_met),
    "carry_to": SuccessRule(f"at some step: the path's target at its end, the root within {REACH_RADIUS:g} m of the path's end, "
                            "the box held (lowest corner above the drop height, both hands within the grasp radius)", carry_to_met),
    "put_down": SuccessRule("the box placed on the platform, still, and released (the task's success)", put_down_met),
}

# skill -> (task config class, env factory)
SKILLS: dict[str, tuple[type, Callable]] = {
    "path_follow": (PathFollowTaskConfig, make_path_follow_env),
    "strike": (StrikeTaskConfig, make_strike_env),
    "pick_up": (PickUpTaskConfig, make_pick_up_env),
    "carry_to": (CarryToTaskConfig, make_carry_to_env),
    "put_down": (PutDownTaskConfig, make_put_down_env),
}


def episode_success(rule: SuccessRule, met_any: bool, met_last: bool, terminated: bool, faulted: bool) -> bool:
    if faulted:
        return False
    return bool((met_last and not terminated) if rule.at_end else met_any)


def failure_reason(success: bool, terminated: bool, fallen: bool, faulted: bool, task_truncated: bool, fouled: bool = False) -> str:
    if success:
        return "success"
    if faulted:
        return "fault"
    if terminated:
        return "fall" if fallen else "foul" if fouled else "lost"
    return "missed" if task_truncated else "timeout"


# -- loading ------------------------------------------------------------------------------------------------------------
def load_downstream_policy(skill: str, root=None) -> tuple[LanguageGuidedPolicy, dict]:
    """The skill's exported encoder over the shared decoder as a deterministic :class:`LanguageGuidedPolicy`, and its manifest."""
    from hetskills_runtime.skills import check_compatible, load_decoder, load_skill

    if skill not in SKILLS:
        raise ValueError(f"unknown downstream skill {skill!r} (one of {', '.join(SKILLS)})")
    decoder, decoder_manifest = load_decoder(root, frozen=True)
    encoder, manifest = load_skill(skill, root, frozen=True)
    check_compatible(decoder_manifest, manifest)
    return LanguageGuidedPolicy(encoder.prior, encoder.mixture, decoder).eval(), manifest


def make_eval_env(skill: str, manifest: dict, num_envs: int, seed: int, max_episode_seconds: float | None = None,
                  moving_starts: float = 0.0):
    """The skill's training task env from its manifest's ``training.config`` (``env``, ``task``), ``num_envs`` wide;
    path follow's episodes start standing, or mid-walk with probability ``moving_starts`` (its training mix is ignored)."""
    task_class, make_env = SKILLS[skill]
    config = (manifest.get("training") or {}).get("config") or {}
    env_cfg = from_dict(EnvConfig, dict(config.get("env") or {}), "training.config.env")
    env_cfg.num_envs = num_envs
    if max_episode_seconds is not None:
        env_cfg.max_episode_seconds = max_episode_seconds
    task_cfg = from_dict(task_class, dict(config.get("task") or {}), "training.config.task")
    if hasattr(task_cfg, "moving_start_probability"):
        task_cfg.moving_start_probability = moving_starts
    elif moving_starts:
        raise ValueError(f"--moving-starts is for path_follow; {skill} episodes start as its task does")
    return make_env(env_cfg, task_cfg, seed=seed)


def prompt_labels(part_names: list[str], manifest: dict) -> dict[str, list[str]]:
    """{part: its M prompts}: the arm part's arm prompts, the other parts' body prompts (as the stage encoded them)."""
    prompts = (manifest.get("training") or {}).get("prompts") or {}
    return {p: list(prompts.get("arm" if p == "arm" else "body") or []) for p in part_names}


# -- the loop -------------------------------------------------------------------------------------------------------------
@dataclass
class EpisodeResult:
    index: int  # episode i ran in environment slot i % num_envs
    success: bool
    reason: str
    reward: float
    length: int  # control steps
    mean_target_distance: float | None
    mean_joint_power: float | None = None  # W, mean over the episode's steps of sum_i |tau_i qdot_i|
    mean_jerk: float | None = None  # m/s^3, mean over the steps and bodies of the body positions' third difference
    mean_root_speed: float | None = None  # m/s, horizontal, a task with a moving target (path_follow, carry_to)
    mean_toward_target: float | None = None  # mean cos(root velocity, direction to the target): 1 walks at it, 0 across
    start_target_distance: float | None = None  # m, info["target_distance"] after the episode's first step


@dataclass
class DownstreamEval:
    skill: str
    rule: str
    episodes: list[EpisodeResult]
    dt: float
    wall_time_s: float
    gates: dict = field(default_factory=dict)  # parts, prompts, weights {part: [[alpha_m] per step]} of one episode ("episode")
    extra: dict = field(default_factory=dict)
    recorded: EpisodeRecorder | None = None  # the first episodes' poses, with evaluate_downstream(..., video=N)
    close_mean_distance: float | None = None  # the rule's "followed closely" bound (path_follow), see closely_followed
    start_distance_bins: tuple[float, ...] | None = None  # the rule's, see by_start_distance

    @property
    def success_rate(self) -> float:
        return sum(e.success for e in self.episodes) / len(self.episodes) if self.episodes else float("nan")

    def closely_followed(self) -> dict | None:
        """Successes whose mean root-target distance is below the rule's ``close_mean_distance``; None without one."""
        if self.close_mean_distance is None:
            return None
        k = sum(e.success and e.mean_target_distance is not None and e.mean_target_distance < self.close_mean_distance
                for e in self.episodes)
        return {"mean_distance_below_m": self.close_mean_distance, "episodes": k,
                "rate": json_number(k / len(self.episodes) if self.episodes else float("nan"))}

    def by_start_distance(self) -> list[dict] | None:
        """Success per bin of the start distance to the target (the rule's ``start_distance_bins``; None without them).
        An episode beyond the last edge counts in the last bin, one before the first in the first."""
        edges = self.start_distance_bins
        if not edges:
            return None
        rows = []
        for k, (lo, hi) in enumerate(zip(edges[:-1], edges[1:])):
            last = k == len(edges) - 2
            inside = [e for e in self.episodes if e.start_target_distance is not None
                      and (k == 0 or e.start_target_distance >= lo) and (last or e.start_target_distance < hi)]
            ok = sum(e.success for e in inside)
            rows.append({"from_m": lo, "to_m": hi, "episodes": len(inside), "successes": ok,
                         "rate": json_number(ok / len(inside) if inside else float("nan")),
                         "reasons": {r: sum(e.reason == r for e in inside) for r in REASONS if any(e.reason == r for e in inside)}})
        return rows

    @property
    def mean_reward(self) -> float:
        return sum(e.reward for e in self.episodes) / len(self.episodes) if self.episodes else float("nan")

    @property
    def mean_length(self) -> float:
        return sum(e.length for e in self.episodes) / len(self.episodes) if self.episodes else float("nan")

    def reasons(self) -> dict[str, int]:
        return {k: sum(e.reason == k for e in self.episodes) for k in REASONS}

    def naturalness(self) -> dict:
        """Means over the episodes of their mean joint power (W) and mean jerk (m/s^3)."""
        return {"mean_joint_power_w": json_number(mean_defined(e.mean_joint_power for e in self.episodes)),
                "mean_jerk_m_s3": json_number(mean_defined(e.mean_jerk for e in self.episodes)),
                "definition": "per episode: mean over steps of sum_i |tau_i qdot_i| (W); mean over steps and bodies of "
                              "|p_t - 3 p_t-1 + 3 p_t-2 - p_t-3| / dt^3 (m/s^3)"}

    def following(self) -> dict:
        """Means over the episodes of the root's horizontal speed (m/s) and of how directly it moves at the target
        (mean cos of the angle between its horizontal velocity and the direction to the target; None without a target)."""
        return {"mean_root_speed_mps": json_number(mean_defined(e.mean_root_speed for e in self.episodes)),
                "mean_toward_target_cos": json_number(mean_defined(e.mean_toward_target for e in self.episodes))}

    def to_dict(self) -> dict:
        return {"skill": self.skill, "rule": self.rule, "episodes": len(self.episodes), "success_rate": json_number(self.success_rate),
                "mean_reward": json_number(self.mean_reward), "mean_length_steps": json_number(self.mean_length),
                "mean_length_s": json_number(self.mean_length * self.dt), "reasons": self.reasons(), "naturalness": self.naturalness(),
                "following": self.following(), "closely_followed": self.closely_followed(),
                "by_start_distance": self.by_start_distance(),
                "wall_time_s": self.wall_time_s,
                "extra": self.extra, "episode_results": [{k: json_number(v) for k, v in vars(e).items()} for e in self.episodes],
                "gates": self.gates}


class EpisodeRecorder:
    """Per-step poses of episodes ``0 .. count - 1`` (bounded: only those, each only until it ends) for the video.

    Each frame: the humanoid's MuJoCo qpos (pelvis position and wxyz rotation, 69 hinges), every free object's
    position and rotation, every mocap body's pose (the pick-and-place platforms: ``env.sim.set_mocap`` is watched,
    as the backends cannot be read back) and, once per episode, the task's path (``task.points``, path_follow and
    carry_to). The first frame is the episode's start, then one per control step."""

    def __init__(self, env, count: int):
        mj = env.model.mj
        self.env, self.count, self.scene = env, count, env.model.scene
        self.objects = list(env.model.objects)
        bodies = [b for b in range(mj.nbody) if mj.body_mocapid[b] >= 0]
        self.mocap_names = [mj.body(b).name for b in bodies]
        start = np.concatenate([mj.body_pos[bodies], mj.body_quat[bodies]], -1) if bodies else np.zeros((0, 7))
        self.mocap = np.repeat(start[None], env.num_envs, 0)  # (N, B, 7) the mocap poses now
        self.frames: dict[int, list[tuple]] = {}  # episode -> [(qpos, object poses, mocap poses)]
        self.paths: dict[int, np.ndarray] = {}
        self._set_mocap = env.sim.set_mocap

    def __enter__(self) -> "EpisodeRecorder":
        def set_mocap(body, pos, rot):
            self._set_mocap(body, pos, rot)
            if body in self.mocap_names:
                k = self.mocap_names.index(body)
                self.mocap[:, k, :3], self.mocap[:, k, 3:] = pos.detach().double().cpu().numpy(), rot.detach().double().cpu().numpy()

        self.env.sim.set_mocap = set_mocap
        return self

    def __exit__(self, *exc) -> None:
        self.env.sim.set_mocap = self._set_mocap

    def capture(self, readout, slots: list[int], episodes: list[int]) -> None:
        """Record one frame of environment ``slots[k]`` (running episode ``episodes[k]``) from ``readout``."""
        points = getattr(self.env.task, "points", None)
        for i, e in zip(slots, episodes):
            qpos = torch.cat([readout.body_pos[i, 0], readout.body_rot[i, 0], readout.hinge_pos[i]]).double().cpu().numpy()
            objects = torch.cat([readout.object_pos[i], readout.object_rot[i]], -1).double().cpu().numpy()
            self.frames.setdefault(e, []).append((qpos, objects, self.mocap[i].copy()))
            if e not in self.paths and torch.is_tensor(points):
                self.paths[e] = points[i].double().cpu().numpy().copy()

    def tracks(self, dt: float) -> list:
        """One :class:`~hetskills_runtime.record.replay.QposTrack` per recorded episode, in episode order."""
        from hetskills_runtime.record.replay import QposTrack

        out = []
        for e in sorted(self.frames):
            qpos, objects, mocap = (np.stack(a) for a in zip(*self.frames[e]))
            out.append(QposTrack(e, np.arange(len(qpos)) * dt, qpos, {n: objects[:, k] for k, n in enumerate(self.objects)},
                                 {n: mocap[:, k] for k, n in enumerate(self.mocap_names)}))
        return out


def toward_target(velocity: Tensor, root_xy: Tensor, target_xy: Tensor) -> Tensor:
    """(n,) cos of the angle between the horizontal velocity (n, 2) and the direction from the root to the target
    (0 where either is zero)."""
    to_target = target_xy - root_xy
    return (velocity * to_target).sum(-1) / (velocity.norm(dim=-1) * to_target.norm(dim=-1)).clamp_min(1e-9)


@torch.no_grad()
def evaluate_downstream(policy, env, skill: str, episodes: int, labels: dict[str, list[str]] | None = None,
                        options: dict | None = None, progress=None, video: int = 0, gate_episode: int = 0) -> DownstreamEval:
    """Run ``episodes`` episodes of ``env`` (the skill's task env) with the deterministic ``policy`` (see the module doc):
    a :class:`LanguageGuidedPolicy` (its gate weights recorded) or any module whose ``act(obs)[0]`` are PD targets.

    ``options`` (the task's reset options, e.g. strike's ``target_pos``) set every episode's start; by default the task draws them.
    ``labels``: {part: its prompts} for the gate rows. Results are in episode order. ``video``: record episodes
    ``0 .. video - 1`` (:class:`EpisodeRecorder`, in ``DownstreamEval.recorded``) for :func:`render_episode_video`.
    ``gate_episode``: the episode whose gate weights are recorded (``gates["episode"]``)."""
    if episodes < 1:
        raise ValueError("episodes must be at least 1")
    if not 0 <= gate_episode < episodes:
        raise ValueError(f"gate_episode must be an episode run here (0 .. {episodes - 1}), got {gate_episode}")
    begin, rule, task, n = time.perf_counter(), RULES[skill], env.task, env.num_envs
    quota = torch.tensor([len(range(i, episodes, n)) for i in range(n)])
    done_count = torch.zeros(n, dtype=torch.long)
    step_info: dict[str, Tensor] = {}
    original = task.evaluate
    recorder = EpisodeRecorder(env, min(video, episodes)) if video > 0 else None
    meter = NaturalnessMeter(n, env.dt)
    follows_target = callable(getattr(task, "targets", None))  # path_follow, carry_to: (n, K, 2) targets, the first now
    speed_sum, toward_sum = torch.zeros(n, dtype=torch.float64), torch.zeros(n, dtype=torch.float64)

    def recorded() -> tuple[list[int], list[int]]:  # (slots, episodes) of the running episodes that are recorded
        running = torch.arange(n) + n * done_count
        slots = (running < recorder.count).nonzero().flatten().tolist()
        return slots, [int(running[i]) for i in slots]

    def evaluate(r, actions, prev_action):  # sees the readout and the task's state before the env restarts an episode
        if follows_target:  # before the task's own evaluate, which may move its state on
            velocity = r.body_vel[:, 0, :2].double()
            step_info["speed"] = velocity.norm(dim=-1)
            step_info["toward"] = toward_target(velocity, r.body_pos[:, 0, :2].double(), task.targets()[:, 0].double())
        step = original(r, actions, prev_action)
        step_info["met"] = rule.met(task, r, step).bool()
        step_info["task_truncated"] = step.truncated.clone()
        meter.update(r)
        if recorder is not None:
            recorder.capture(r, *recorded())
        return step

    task.evaluate = evaluate
    reward, length = torch.zeros(n, dtype=torch.float64), torch.zeros(n, dtype=torch.long)
    met_any, distance_sum = torch.zeros(n, dtype=torch.bool), torch.zeros(n, dtype=torch.float64)
    start_distance = torch.full((n,), float("nan"), dtype=torch.float64)
    gated = hasattr(policy, "latents") and getattr(getattr(policy, "mixture", None), "use_prior", True)
    parts = list(policy.part_names) if gated else []
    weights: dict[str, list[list[float]]] = {p: [] for p in parts}
    gate_slot, gate_round = gate_episode % n, gate_episode // n  # episode i runs in slot i % n, as its (i // n)-th there
    results: list[EpisodeResult] = []
    try:
        with evaluating(policy, env), recorder or nullcontext():
            obs = env.reset(None, options)
            while bool((done_count < quota).any()):
                if recorder is not None:  # the start of each recorded episode (after any reset with the options)
                    starting = [(i, e) for i, e in zip(*recorded()) if e not in recorder.frames]
                    if starting:
                        recorder.capture(env.readout, *map(list, zip(*starting)))
                if hasattr(policy, "latents"):
                    z, alpha = policy.latents(obs)
                    action = policy.decode(obs, z)
                else:
                    action, alpha = policy.act(obs)[0], {}
                if done_count[gate_slot] == gate_round:
                    for p in parts:
                        weights[p].append([round(float(a), 5) for a in alpha[p][gate_slot]])
                obs, r, terminated, truncated, info = env.step(action)
                reward += r.double()
                length += 1
                met_any |= step_info["met"]
                if "target_distance" in info:
                    distance_sum += info["target_distance"].double()
                    start_distance = torch.where(length == 1, info["target_distance"].double(), start_distance)
                if follows_target:
                    speed_sum += step_info["speed"]
                    toward_sum += step_info["toward"]
                for i in (terminated | truncated).nonzero().flatten().tolist():
                    natural = meter.finish(i)
                    if done_count[i] < quota[i]:
                        steps = int(length[i])
                        mean_d = float(distance_sum[i] / steps) if "target_distance" in info else None
                        term, fault = bool(terminated[i]), bool(info["faulted"][i])
                        ok = episode_success(rule, bool(met_any[i]), bool(step_info["met"][i]), term, fault)
                        fallen = bool(info["fallen"][i]) if "fallen" in info else False
                        fouled = bool(info["fouled"][i]) if "fouled" in info else False
                        reason = failure_reason(ok, term, fallen, fault, bool(step_info["task_truncated"][i]), fouled)
                        results.append(EpisodeResult(i + n * int(done_count[i]), ok, reason, float(reward[i]), steps, mean_d,
                                                     natural["mean_joint_power"], natural["mean_jerk"],
                                                     float(speed_sum[i] / steps) if follows_target else None,
                                                     float(toward_sum[i] / steps) if follows_target else None,
                                                     None if start_distance[i].isnan() else float(start_distance[i])))
                        done_count[i] += 1
                        if progress is not None:
                            progress(len(results), episodes)
                    reward[i], length[i], met_any[i], distance_sum[i], speed_sum[i], toward_sum[i] = 0.0, 0, False, 0.0, 0.0, 0.0
                    start_distance[i] = float("nan")
                if options is not None and "done_ids" in info:  # the restarted episodes start as the options say, too
                    ids = info["done_ids"]
                    env.reset(ids, {k: v[ids] if torch.is_tensor(v) and v.ndim and len(v) == n else v for k, v in options.items()})
                    obs = env.observe()
    finally:
        task.evaluate = original
    labels = labels or {}
    gates = {"parts": parts, "prompts": {p: labels.get(p) or [f"prompt {m}" for m in range(policy.prior.num_branches)] for p in parts},
             "dt": env.dt, "episode": gate_episode, "weights": weights}
    results.sort(key=lambda e: e.index)
    return DownstreamEval(skill, rule.text, results, env.dt, round(time.perf_counter() - begin, 2), gates,
                          {"num_envs": n, "max_episode_seconds": env.cfg.max_episode_seconds}, recorder, rule.close_mean_distance,
                          rule.start_distance_bins)


# -- the video -------------------------------------------------------------------------------------------------------------
PATH_RGBA = (0.2, 0.85, 0.35, 0.8)  # the path's waypoint spheres and segments, as the programs' PathMarker


def render_episode_video(result: DownstreamEval, path: str | Path, progress=None) -> dict:
    """The recorded episodes (``evaluate_downstream(..., video=N)``) as a grid MP4 at ``path``, one tile each.

    Each tile is labelled ``ep <index>``; on its last frame the label adds ``success`` or the failure reason, and
    a failed episode's tile turns red with a red border. The task's scene objects are drawn where the episode had
    them (the strike target, the box, the mocap platforms); a task with a path (path_follow, carry_to) draws its
    waypoints as green spheres joined by capsules. Returns {"episodes", "frames", "fps"}."""
    from hetskills_runtime.record.replay import render_tracks
    from hetskills_runtime.record.video import SkeletonOverlay

    rec = result.recorded
    if rec is None or not rec.frames:
        raise ValueError("no episodes were recorded (evaluate_downstream(..., video=N))")
    tracks = rec.tracks(result.dt)
    by_index = {e.index: e for e in result.episodes}
    failures, notes = {}, {}
    for track in tracks:
        episode = by_index[track.env]
        (notes if episode.success else failures)[track.env] = (float(track.time[-1]), episode.reason)
    overlays = {e: SkeletonOverlay(np.concatenate([p, np.full((len(p), 1), 0.03)], 1), np.arange(len(p)) - 1, PATH_RGBA, 0.05)
                for e, p in rec.paths.items() if e in by_index}
    render_tracks(tracks, path, rec.scene, failures, notes, overlays, fps=1.0 / result.dt, progress=progress)
    return {"episodes": len(tracks), "frames": max(t.num_frames for t in tracks), "fps": 1.0 / result.dt}


# -- the gate heatmap (PIL) -----------------------------------------------------------------------------------------------
_VIRIDIS = ((68, 1, 84), (59, 82, 139), (33, 145, 140), (94, 201, 98), (253, 231, 37))
CELL_H, TOP, BOTTOM, PAD, BAR_W = 22, 30, 44, 10, 70


def colour(value: float) -> tuple[int, int, int]:
    """viridis-like colour of ``value`` in [0, 1]."""
    x = min(max(float(value), 0.0), 1.0) * (len(_VIRIDIS) - 1)
    i = min(int(x), len(_VIRIDIS) - 2)
    u = x - i
    return tuple(int(round(a + u * (b - a))) for a, b in zip(_VIRIDIS[i], _VIRIDIS[i + 1]))


def _font(size: int = 12):
    from PIL import ImageFont

    try:
        return ImageFont.load_default(size=size)
    except TypeError:  # Pillow < 10.1
        return ImageFont.load_default()


def draw_gate_heatmap(gates: dict, path: str | Path, title: str = "", max_width: int = 1600) -> tuple[int, int]:
    """The gate weights (rows: each part's prompts, labelled; columns: control steps) as a PNG; returns its (width, height).

    Each step is ``cell_w = clamp(max_width // T, 1, 6)`` pixels wide; the height is ``TOP + rows * CELL_H + BOTTOM``."""
    from PIL import Image, ImageDraw

    parts, weights = gates["parts"], gates["weights"]
    steps = len(weights[parts[0]]) if parts else 0
    if steps == 0:
        raise ValueError("no gate weights recorded")
    rows = [(p, m, label) for p in parts for m, label in enumerate(gates["prompts"][p])]
    font = _font(12)
    labels = [f"{p}: {label if len(label) <= 48 else label[:47] + '...'}" for p, _, label in rows]
    left = PAD + int(max(font.getlength(s) for s in labels)) + PAD
    cell_w = max(1, min(6, max_width // steps))
    width, height = left + steps * cell_w + PAD + BAR_W, TOP + len(rows) * CELL_H + BOTTOM
    img = Image.new("RGB", (width, height), "white")
    draw = ImageDraw.Draw(img)
    draw.text((PAD, 8), title or "gate weights alpha per part and prompt (episode 0)", fill="black", font=font)
    for k, ((p, m, _), text) in enumerate(zip(rows, labels)):
        y = TOP + k * CELL_H
        draw.text((PAD, y + 4), text, fill="black", font=font)
        for t, alpha in enumerate(weights[p]):
            draw.rectangle([left + t * cell_w, y, left + (t + 1) * cell_w - 1, y + CELL_H - 1], fill=colour(alpha[m]))
        if k and p != rows[k - 1][0]:  # a line between parts
            draw.line([left, y, left + steps * cell_w - 1, y], fill="white", width=2)
    # the time axis, in seconds
    bottom, dt = TOP + len(rows) * CELL_H, float(gates.get("dt", 1.0))
    total = steps * dt
    tick = next(s for s in (0.1, 0.2, 0.5, 1, 2, 5, 10, 20, 50, 100, 1e9) if total / s <= 10)
    for j in range(int(total / tick + 1e-9) + 1):
        x = left + int(round(j * tick / dt * cell_w))
        draw.line([x, bottom, x, bottom + 4], fill="black")
        draw.text((x - 6, bottom + 6), f"{j * tick:g}", fill="black", font=font)
    draw.text((left, bottom + 24), "time (s)", fill="black", font=font)
    # the colour bar, 0 at the bottom, 1 at the top
    bx, bar_h = left + steps * cell_w + PAD, len(rows) * CELL_H
    for yy in range(bar_h):
        draw.line([bx, TOP + yy, bx + 14, TOP + yy], fill=colour(1.0 - yy / max(1, bar_h - 1)))
    for v in (0.0, 0.5, 1.0):
        draw.text((bx + 20, TOP + int((1 - v) * (bar_h - 12))), f"{v:g}", fill="black", font=font)
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    img.save(path)
    return width, height


def following_rows(result: DownstreamEval) -> list[tuple[str, str]]:
    f = result.following()
    if f["mean_root_speed_mps"] is None:
        return []
    return [("mean root speed", f"{f['mean_root_speed_mps']:.2f} m/s"),
            ("moving toward the target", f"mean cos {f['mean_toward_target_cos']:.2f} (1: straight at it, 0: across)")]


def summary_rows(result: DownstreamEval) -> list[tuple[str, str]]:
    """(figure, value) rows of the report table."""
    reasons = result.reasons()
    n = len(result.episodes)
    ok = reasons["success"]
    nat = result.naturalness()
    power, jerk = nat["mean_joint_power_w"], nat["mean_jerk_m_s3"]
    close = result.closely_followed()
    closely = [] if close is None else [(f"followed closely (mean distance < {close['mean_distance_below_m']:g} m)",
                                         f"{100 * close['rate']:.1f}% ({close['episodes']}/{n})")]
    by_distance = [(f"  start distance {b['from_m']:g}-{b['to_m']:g} m", f"{100 * b['rate']:.1f}% ({b['successes']}/{b['episodes']})"
                    + (f"; {', '.join(f'{k} {v}' for k, v in b['reasons'].items() if k != 'success')}" if b["episodes"] > b["successes"] else ""))
                   for b in result.by_start_distance() or [] if b["episodes"]]
    return [("episodes", str(n)), ("success rate", f"{100 * result.success_rate:.1f}% ({ok}/{n})"), *by_distance, *closely,
            ("mean episode reward", f"{result.mean_reward:.3f}"),
            ("mean episode length", f"{result.mean_length:.1f} steps ({result.mean_length * result.dt:.2f} s)"),
            ("failures", ", ".join(f"{k} {reasons[k]}" for k in REASONS[1:])),
            ("mean joint power", "n/a" if power is None else f"{power:.1f} W"),
            ("mean jerk", "n/a" if jerk is None else f"{jerk:.1f} m/s^3"), *following_rows(result),
            ("wall time", f"{result.wall_time_s:.1f} s"),
            ("success rule", result.rule)]
