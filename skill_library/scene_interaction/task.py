"""The human-scene interaction training task: keyframes on the sit / lie-down clips, furniture in place, PPO reward.

The in-betweening task (:class:`~skill_library.inbetweening.task.InbetweeningTask`, whose code runs
unchanged: a clip drawn by failure rate, RSI with probability 0.8, the next keyframe the reference
frame 5-30 control steps ahead, drawn again once reached, a 30-step history, termination when any
body strays 0.5 m from the reference as in tracking, truncation at the clip's end), run only on
clips that carry furniture (``ClipEntry.scene``: the SAMP chairs and couches, which
:class:`~hetskills_runtime.sim.clip_scene.ClipFurniture` moves to each episode's clip at reset).

The reward is the tracking reward (:func:`~skill_library.tracking.task.tracking_reward_and_errors`,
terms by name) with the paper's HSI terms: gp, gr, jv, jav, smooth, energy; the root-height (``rh``)
and contact-mismatch (``contact``) scales are 0 (the paper: "removes the root-height and contact
mismatch terms"). The ``privileged`` group (the tracker's K-frame goal) is for the critic only.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from hetskills_runtime.env.batched import BatchedEnv, EnvConfig
from hetskills_runtime.motion.library import Manifest, MotionLibrary
from skill_library.inbetweening.task import InbetweeningTask, InbetweeningTaskConfig
from skill_library.tracking.rewards import DEFAULT_SCALES, TrackingRewardConfig

REMOVED_TERMS = ("rh", "contact")  # tracking terms the HSI reward leaves out
HSI_SCALES = {**DEFAULT_SCALES, **{name: 0.0 for name in REMOVED_TERMS}}


def hsi_reward() -> TrackingRewardConfig:
    return TrackingRewardConfig(scales=dict(HSI_SCALES))


@dataclass
class SceneInteractionTaskConfig(InbetweeningTaskConfig):
    reward: TrackingRewardConfig = field(default_factory=hsi_reward)


def furniture_clips(library: MotionLibrary) -> list[int]:
    """Indices of the clips of ``library`` that carry scene objects (a chair or couch)."""
    return [i for i, e in enumerate(library.entries) if e.scene]


def interaction_library(folder: str | Path, split: str | None = None, contact_window: int = 7,
                        exclude_content: tuple[str, ...] | list[str] = ()) -> MotionLibrary:
    """The clips of the library at ``folder`` (of ``split``) that carry furniture: the SAMP sit / lie-down clips."""
    entries = [e for e in Manifest.read(Path(folder)).clips if e.scene and (split is None or e.split == split)
               and e.tags.get("content") not in set(exclude_content)]
    if not entries:
        raise ValueError(f"{folder}: no clip of split {split} carries furniture (ClipEntry.scene); HSI trains on sit / lie-down clips")
    return MotionLibrary(folder, clip_ids=[e.id for e in entries], contact_window=contact_window)


class SceneInteractionTask(InbetweeningTask):
    """``SceneInteractionTask(library, config)``: in-betweening keyframes on furniture clips, the HSI reward."""

    cfg: SceneInteractionTaskConfig

    def __init__(self, library: MotionLibrary, config: SceneInteractionTaskConfig | None = None):
        if not furniture_clips(library):
            raise ValueError("the human-scene interaction task needs clips with furniture (ClipEntry.scene: a chair or couch)")
        super().__init__(library, config or SceneInteractionTaskConfig())


def make_scene_interaction_env(library: MotionLibrary, env: EnvConfig | None = None, task: SceneInteractionTaskConfig | None = None,
                               seed: int = 0) -> BatchedEnv:
    """The batched env running the HSI task on ``library`` (its furniture in the world)."""
    return BatchedEnv(SceneInteractionTask(library, task), env, seed=seed)
