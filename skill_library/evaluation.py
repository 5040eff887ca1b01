"""Shared by the skills' evaluations: a result over a set of clips, frame-weighted means, JSON-safe numbers."""

from __future__ import annotations

import math
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field

import torch


def weighted_mean(values: list[float], weights: list[int]) -> float:
    """The mean of ``values`` weighted by ``weights``; an entry of weight 0 (its value may be NaN: a clip with no
    frames to measure) counts for nothing; NaN when every weight is 0."""
    pairs = [(v, w) for v, w in zip(values, weights) if w]
    total = sum(w for _, w in pairs)
    return sum(v * w for v, w in pairs) / total if total else float("nan")


def json_number(x):
    """``x``, with a non-finite float as None (JSON has no NaN)."""
    return None if isinstance(x, float) and not math.isfinite(x) else x


@dataclass
class ClipSetEval:
    """Per-clip results (dataclasses with a ``success`` field) and the run's wall time and settings;
    subclasses name their summary figures in :meth:`summary_figures`."""

    clips: list
    wall_time_s: float
    extra: dict = field(default_factory=dict)

    @property
    def success_rate(self) -> float:
        return sum(c.success for c in self.clips) / len(self.clips) if self.clips else float("nan")

    def summary_figures(self) -> dict:
        return {"success_rate": self.success_rate}

    def to_dict(self) -> dict:
        return {**{k: json_number(v) for k, v in self.summary_figures().items()},
                "clips": [{k: json_number(v) for k, v in asdict(c).items()} for c in self.clips],
                "wall_time_s": self.wall_time_s, "extra": self.extra}


def control_steps(durations, dt: float) -> list[int]:
    """Control steps that play each clip to its end: ``ceil(duration / dt)``, at least one."""
    return [max(1, math.ceil(float(d) / dt - 1e-6)) for d in durations]


def clip_batches(count: int, num_envs: int):
    """``(clips, padded)`` per batch of ``num_envs`` clip indices (the last padded with its first clip)."""
    for first in range(0, count, num_envs):
        clips = list(range(first, min(first + num_envs, count)))
        yield clips, clips + [clips[0]] * (num_envs - len(clips))


@contextmanager
def evaluating(policy, env):
    """The policy in eval mode on one torch thread (as the tracking evaluation runs, see its POLICY_BATCH)
    for the block; then the env closed and both restored."""
    was_training, threads = policy.training, torch.get_num_threads()
    policy.eval()
    torch.set_num_threads(1)
    try:
        yield
    finally:
        env.close()
        policy.train(was_training)
        torch.set_num_threads(threads)


def distilled_policy(skill: str, policy_class, root=None):
    """``policy_class(encoder, decoder)`` of the shared decoder and the skill ``skill`` from a skill folder,
    checked to belong together; ``sim_config`` from the decoder's manifest."""
    from hetskills_runtime.skills import check_compatible, load_decoder, load_skill
    from hetskills_runtime.skills.registry import trained_sim_config

    decoder, decoder_manifest = load_decoder(root, frozen=True)
    encoder, manifest = load_skill(skill, root, frozen=True)
    check_compatible(decoder_manifest, manifest)
    policy = policy_class(encoder, decoder).eval()
    policy.sim_config = trained_sim_config(decoder_manifest)
    return policy
