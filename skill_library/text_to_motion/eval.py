"""Evaluate the text-to-motion skill: success against the ground-truth clip, and semantic retrieval.

Every captioned test clip (2-9 s) is generated from its first caption, started (a) on the clip's
first frame and (b) from the neutral standing pose, with the clip turned and moved to where the
character starts; the deterministic student runs until the clip's end. A rollout succeeds at a
threshold when the mean body position error against that aligned clip never exceeds it (the
paper reports 0.3 m and 0.5 m). The neutral-start rollouts' body positions are kept for the
retrieval evaluation (:mod:`.retrieval`).
"""

from __future__ import annotations

import math
import time
from pathlib import Path
from dataclasses import asdict, dataclass, field

import torch

from hetskills_runtime.env.batched import BatchedEnv, EnvConfig
from hetskills_runtime.motion.library import MotionLibrary
from hetskills_runtime.sim.model import SimConfig

from .task import CaptionEmbeddings, TextToMotionTask, TextToMotionTaskConfig

THRESHOLDS = (0.3, 0.5)
STARTS = ("first", "neutral")


@dataclass
class GeneratedClip:
    clip_id: str
    caption: str
    start: str  # "first" or "neutral"
    frames: int
    max_error_m: float  # the largest mean body error against the aligned clip
    mpjpe_mm: float
    faulted: bool = False

    def success(self, threshold: float) -> bool:
        return not self.faulted and self.max_error_m <= threshold


@dataclass
class T2MEval:
    clips: list[GeneratedClip]
    wall_time_s: float
    extra: dict = field(default_factory=dict)
    motions: dict = field(default_factory=dict, repr=False)  # (clip_id, start) -> (T, 24, 3) simulated body positions

    def success_rate(self, start: str, threshold: float) -> float:
        rows = [c for c in self.clips if c.start == start]
        return sum(c.success(threshold) for c in rows) / len(rows) if rows else float("nan")

    def table(self) -> dict:
        return {f"{start}@{t:g}m": self.success_rate(start, t) for start in STARTS for t in THRESHOLDS}

    def to_dict(self) -> dict:
        def clean(x):
            return None if isinstance(x, float) and not math.isfinite(x) else x

        return {"success": self.table(), "clips": [{k: clean(v) for k, v in asdict(c).items()} for c in self.clips],
                "wall_time_s": self.wall_time_s, "extra": self.extra}


@torch.no_grad()
def evaluate_t2m(policy, library: MotionLibrary, captions: CaptionEmbeddings, *, starts=STARTS, sim: SimConfig | None = None,
                 backend: str = "mujoco", keep_motion: bool = True, progress=None, give_future: bool = False) -> T2MEval:
    """Roll out every clip of ``library`` once per start (see the module doc); ``policy(obs) -> (action, z)``.

    The policy sees no reference future (the ``privileged`` group), as a text-to-motion rollout has none;
    ``give_future`` hands it over, for the "w/ residual" ablation's diagnostic (its branch then tracks)."""
    begin = time.perf_counter()
    was_training = policy.training
    policy.eval()
    n = len(library)
    task_cfg = TextToMotionTaskConfig(termination_distance=1e9, end_at_clip_end=False)
    env = BatchedEnv(TextToMotionTask(library, captions, task_cfg), EnvConfig(num_envs=n, backend=backend, max_episode_seconds=1e9,
                                                                            sim=sim or SimConfig()))
    steps = [max(1, math.ceil(float(d) / env.dt - 1e-6)) for d in library.durations]
    results: list[GeneratedClip] = []
    motions = {}
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        for s, start in enumerate(starts):
            obs = env.reset(None, {"clip": torch.arange(n), "mode": start, "caption": torch.zeros(n, dtype=torch.long)})
            errors = torch.zeros(max(steps), n)
            faulted = torch.zeros(n, dtype=torch.bool)
            positions = []
            for k in range(max(steps)):
                action, _ = policy(obs if give_future else _student_view(obs))
                obs, _, _, _, info = env.step(action)
                errors[k] = info["mean_body_error"]
                faulted |= info["faulted"]
                if keep_motion and start == "neutral":
                    positions.append(env.readout.body_pos.clone())
                if progress is not None:
                    progress(s * max(steps) + k + 1, len(starts) * max(steps))
            for i, entry in enumerate(library.entries):
                err = errors[: steps[i], i]
                results.append(GeneratedClip(entry.id, entry.captions[0], start, steps[i], float(err.max()), float(err.mean() * 1000),
                                             bool(faulted[i])))
                if positions:
                    motions[(entry.id, start)] = torch.stack([p[i] for p in positions[: steps[i]]])
    finally:
        env.close()
        policy.train(was_training)
        torch.set_num_threads(threads)
    return T2MEval(results, time.perf_counter() - begin, {"clips": n, "backend": backend, "future_given": give_future}, motions)


def _student_view(obs):
    return type(obs)({k: v for k, v in obs.items() if k != "privileged"})


def success_table(result: T2MEval, title: str):
    from rich.table import Table

    table = Table(title=title, show_edge=False)
    table.add_column("start")
    for t in THRESHOLDS:
        table.add_column(f"success @ {t:g} m", justify="right")
    for start in STARTS:
        table.add_row(start, *(f"{100 * result.success_rate(start, t):.1f}%" for t in THRESHOLDS))
    return table


def first_captions(library: MotionLibrary) -> list[str]:
    return [e.captions[0] for e in library.entries]


def policy_from_skills(root=None):
    """The shared decoder and the text-to-motion skill from a skill folder, checked to belong together."""
    from skill_library.evaluation import distilled_policy

    from .policy import TextToMotionPolicy

    return distilled_policy("text_to_motion", TextToMotionPolicy, root)


def default_text_cache(library_folder) -> Path:
    """Where a library's caption embeddings are cached: beside its manifest (derived data, rebuilt on demand)."""
    return Path(library_folder) / "text_embeddings.safetensors"


def captioned_test_set(folder, split: str = "test", min_seconds: float = 2.0, max_seconds: float = 9.0, cache=None):
    """(library of the captioned ``split`` clips of 2-9 s, their caption embeddings)."""
    from hetskills_runtime.motion.library import Manifest

    from .skill import text_encoder

    ids = [e.id for e in Manifest.read(folder).clips if e.split == split and e.captions and min_seconds <= e.duration <= max_seconds]
    if not ids:
        raise ValueError(f"{folder}: no {split} clips with captions between {min_seconds:g} and {max_seconds:g} s")
    library = MotionLibrary(folder, clip_ids=ids)
    encoder = text_encoder()
    cache = cache or default_text_cache(folder)
    captions = CaptionEmbeddings.of([e.captions for e in library.entries], lambda s: encoder.encode_cached(s, cache=cache))
    return library, captions


@torch.no_grad()
def retrieval_rows(result: T2MEval, library: MotionLibrary, captions: CaptionEmbeddings, evaluator=None) -> dict[str, dict]:
    """R@1/2/3/5 and MedR (HumanML3D protocol, batches of 32) of the ground-truth clips and of the motion
    generated from the neutral start, each against the clips' first captions, by the shipped evaluator."""
    from .retrieval import load_evaluator, retrieval_metrics

    model = evaluator or load_evaluator()
    text = model.encode_text(captions.vectors[captions.first])
    truth = [library.state([i] * library.clips[i].num_frames, torch.arange(library.clips[i].num_frames) / library.clips[i].fps).body_pos
             for i in range(len(library))]
    rows = {"ground truth": retrieval_metrics(model.encode_body_pos(truth, [float(f) for f in library.fps]), text)}
    generated = [result.motions.get((e.id, "neutral")) for e in library.entries]
    if all(m is not None for m in generated):
        from hetskills_runtime.sim.model import SimConfig

        rows["generated, neutral start"] = retrieval_metrics(model.encode_body_pos(generated, 1.0 / SimConfig().control_dt), text)
    return rows
