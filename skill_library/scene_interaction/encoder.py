"""The human-scene interaction encoder: the in-betweening encoder (same inputs: ``s_t``, ``a_{t-1}``,
3 history frames from a 30-step window, the next target pose with its time offset) under its own
condition, its goal token widened by the seat's pose: ``goal`` (N, 439) is
:func:`.goal.scene_goal` (the keyframe goal, 433, then the seat against the character, 6)."""

from __future__ import annotations

from dataclasses import dataclass

from hetskills_runtime.normalizer import RunningNorm
from skill_library.inbetweening.encoder import InbetweeningEncoder, InbetweeningEncoderConfig
from skill_library.inbetweening.encoder import observation_sizes as keyframe_observation_sizes

from .goal import SCENE_GOAL_DIM

__all__ = ["SceneInteractionEncoder", "SceneInteractionEncoderConfig", "observation_sizes"]


@dataclass
class SceneInteractionEncoderConfig(InbetweeningEncoderConfig):
    @property
    def text_dim(self) -> int:
        """Input size of the goal token: the keyframe goal and the seat (439)."""
        return SCENE_GOAL_DIM


def observation_sizes(config: SceneInteractionEncoderConfig | None = None) -> dict[str, int]:
    """Size of every observation group the encoder reads."""
    return {**keyframe_observation_sizes(config or SceneInteractionEncoderConfig()), "goal": SCENE_GOAL_DIM}


class SceneInteractionEncoder(InbetweeningEncoder):
    condition = "scene_interaction"

    def __init__(self, config: SceneInteractionEncoderConfig | None = None):
        super().__init__(config or SceneInteractionEncoderConfig())
        self.goal_norm = RunningNorm(SCENE_GOAL_DIM)

    def observation_sizes(self) -> dict[str, int]:
        return observation_sizes(self.config)
