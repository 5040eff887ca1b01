"""The human-scene interaction encoder: the in-betweening encoder (same inputs: ``s_t``, ``a_{t-1}``,
3 history frames from a 30-step window, the next target pose with its time offset) under its own
condition, its goal token widened by the seat's pose: ``goal`` (N, 439) is
:func:`.goal.scene_goal` (the keyframe goal, 433, then the seat against the character, 6)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import torch
from torch import Tensor

from hetskills_runtime.normalizer import RunningNorm
from skill_library.inbetweening.encoder import InbetweeningEncoder, InbetweeningEncoderConfig
from skill_library.inbetweening.encoder import observation_sizes as keyframe_observation_sizes

from .goal import SCENE_GOAL_DIM, SEAT_DIM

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

    WIDENED = ("encoders.arm.text_proj.weight", "encoders.body.text_proj.weight", "goal_norm.mean", "goal_norm.var")

    @torch.no_grad()
    def load_inbetweening_weights(self, state: Mapping[str, Tensor]) -> None:
        """Start from a trained in-betweening encoder's ``state`` (its ``state_dict``, the same architecture but a
        433-wide goal): every tensor copied, the goal token's input weights and normaliser into their first 433
        columns; the 6 seat columns keep a zero weight (the seat starts out ignored) and a unit normaliser."""
        own = self.state_dict()
        if set(state) != set(own):
            raise ValueError(f"not an in-betweening encoder of this architecture: keys differ ({sorted(set(state) ^ set(own))[:4]} ...)")
        for key, value in state.items():
            if key in self.WIDENED:
                target = own[key]
                if target.shape[-1] != SCENE_GOAL_DIM or value.shape[-1] != SCENE_GOAL_DIM - SEAT_DIM:
                    raise ValueError(f"{key}: expected a {SCENE_GOAL_DIM - SEAT_DIM}-wide goal, got shape {tuple(value.shape)}")
                target[..., : value.shape[-1]] = value
                if key.endswith("weight"):
                    target[..., value.shape[-1]:] = 0.0
            elif value.shape != own[key].shape:
                raise ValueError(f"{key}: shape {tuple(value.shape)}, this encoder's is {tuple(own[key].shape)} (config mismatch)")
            else:
                own[key].copy_(value)
