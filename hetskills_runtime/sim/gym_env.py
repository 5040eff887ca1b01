"""The tracking task as a ``gymnasium.vector.VectorEnv``, for outside RL code.

Observations are the flat ``[proprioception, K goal frames, previous action]`` vector
(float32), actions the 69 PD targets (radians). Finished environments reset within the
same ``step`` (``AutoresetMode.SAME_STEP``): ``info["final_obs"]`` holds the last
observation of each environment flagged in ``info["_final_obs"]``.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import torch
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space

from ..character.skeleton import NUM_DOFS
from ..motion.library import MotionLibrary
from .tasks.tracking import TrackingConfig, TrackingTask


class TrackingVectorEnv(gym.vector.VectorEnv):
    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP, "render_modes": []}

    def __init__(self, library: MotionLibrary, config: TrackingConfig | None = None):
        self.task = TrackingTask(library, config)
        self.num_envs = self.task.num_envs
        self.single_observation_space = gym.spaces.Box(-np.inf, np.inf, (self.task.obs_dim,), np.float32)
        limit = float(self.task.model.mj.actuator_ctrlrange[:, 1].max())
        self.single_action_space = gym.spaces.Box(-limit, limit, (NUM_DOFS,), np.float32)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        if seed is not None:
            self.task.generator.manual_seed(seed)
            self.action_space.seed(seed)
        obs = self.task.reset()
        return obs.flat().numpy().astype(np.float32), {"clip": self.task.clip.numpy().copy()}

    def step(self, actions):
        actions = torch.as_tensor(np.asarray(actions, dtype=np.float32))
        obs, reward, terminated, truncated, info = self.task.step(actions)
        out = {"clip": info["clip"].numpy(), "faulted": info["faulted"].numpy(), "_faulted": info["faulted"].numpy()}
        done = (terminated | truncated).numpy()
        if done.any():
            final = np.zeros((self.num_envs, self.task.obs_dim), dtype=np.float32)
            final[info["done_ids"].numpy()] = info["final_observation"].flat().numpy()
            out["final_obs"], out["_final_obs"] = final, done
        return (
            obs.flat().numpy().astype(np.float32), reward.numpy().astype(np.float64),
            terminated.numpy(), truncated.numpy(), out,
        )

    def close_extras(self, **kwargs) -> None:
        self.task.close()
