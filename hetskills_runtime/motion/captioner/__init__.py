"""Captions read off a clip's motion: what a clip or a segment shows, in a few short sentences.

The starter datasets come with labels (``captions.py`` turns them into text); LAFAN1 takes and
the SAMP clips do not, and a take's theme ("fallAndGetUp", "multipleActions") does not say what
one of its 10 s segments shows. This module describes a clip from its kinematics only:

1. **Signals** (:func:`motion_signals`): per-frame pelvis path and height, the facing direction
   (the shoulder line), trunk tilt, thigh pitch, sole, knee and hand heights.
2. **Frame labels**: a posture per frame (stand, bend, crouch, kneel, sit, sit on the ground, on
   all fours, lie), a gait (still, step, walk, run) and a direction of travel relative to the
   facing (forward, backward, left, right and the diagonals).
3. **Actions** (:func:`analyse`): the labels smoothed into runs of at least
   ``min_action_seconds``, plus events: turns, jumps and flips, posture changes (gets up, falls,
   sits down, stands up ...), hands raised above the head, pushing.
4. **Captions** (:func:`caption_clip`): the most salient actions in time order, as 2-4 sentences
   ("a person walks forward, turns around, then walks back"), worded deterministically per clip
   id (as :func:`..captions.make_captions` does).

Every threshold is in :class:`CaptionerConfig` with the reason for its value. Directions are
relative to the body (the humanoid faces +x in its own frame); the world frame of a capture
means nothing here. ``scripts/check_captioner.py`` measures agreement with the Bandai Namco and
DeepMimic labels.
"""

from __future__ import annotations

from .signals import (
    CAPTIONER_VERSION,
    CaptionerConfig,
    DEFAULT_CONFIG,
    GROUNDED,
    LOWERED,
    MotionSignals,
    SEATED,
    UPRIGHT,
    direction_name,
    facing_angle,
    frame_gaits,
    frame_postures,
    motion_signals,
    travel,
)
from .actions import (
    Action,
    Analysis,
    Run,
    analyse,
    arms_out_actions,
    change_actions,
    jump_actions,
    merge_short_runs,
    move_actions,
    posture_runs,
    push_actions,
    raise_actions,
    runs_of,
    turn_actions,
)
from .words import (
    caption_analysis,
    caption_clip,
    clauses,
    phrases,
)

__all__ = [
    "CAPTIONER_VERSION",
    "CaptionerConfig",
    "DEFAULT_CONFIG",
    "GROUNDED",
    "LOWERED",
    "MotionSignals",
    "SEATED",
    "UPRIGHT",
    "direction_name",
    "facing_angle",
    "frame_gaits",
    "frame_postures",
    "motion_signals",
    "travel",
    "Action",
    "Analysis",
    "Run",
    "analyse",
    "arms_out_actions",
    "change_actions",
    "jump_actions",
    "merge_short_runs",
    "move_actions",
    "posture_runs",
    "push_actions",
    "raise_actions",
    "runs_of",
    "turn_actions",
    "caption_analysis",
    "caption_clip",
    "clauses",
    "phrases",
]
