"""The human-scene interaction encoder: the in-betweening encoder (same inputs: ``s_t``, ``a_{t-1}``,
the next keyframe with its time offset, 3 history frames from a 30-step window) under its own condition."""

from __future__ import annotations

from skill_library.inbetweening.encoder import InbetweeningEncoder, InbetweeningEncoderConfig, observation_sizes

SceneInteractionEncoderConfig = InbetweeningEncoderConfig

__all__ = ["SceneInteractionEncoder", "SceneInteractionEncoderConfig", "observation_sizes"]


class SceneInteractionEncoder(InbetweeningEncoder):
    condition = "scene_interaction"
