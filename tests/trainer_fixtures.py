"""Shared by the trainer tests: a tiny network config and a one-clip standing library."""

import numpy as np

from hetskills_runtime.motion.clip import MotionClip
from hetskills_runtime.motion.library import MotionLibrary
from hetskills_runtime.sim.model import SimModel

TINY = {"env.num_envs": 2, "algorithm.steps_per_env": 4, "algorithm.minibatches": 2, "algorithm.epochs": 1,
        "model.decoder.state_hidden": [16], "model.decoder.controller_hidden": [16], "model.decoder.state_feature_dim": 16,
        "model.encoder.hidden": [16], "model.critic_hidden": [16]}


def still_library(frames: int = 31) -> MotionLibrary:
    """One clip of the humanoid standing still at its standing height (30 fps)."""
    rot = np.zeros((frames, 24, 4), np.float32)
    rot[..., 0] = 1
    pos = np.zeros((frames, 3), np.float32)
    pos[:, 2] = SimModel().standing_height
    return MotionLibrary.from_clips([MotionClip(30.0, pos, rot, "still")])
