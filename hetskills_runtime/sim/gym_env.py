"""The tracking task as a ``gymnasium.vector.VectorEnv``, for outside RL code.

Observations are the flat ``[proprioception, K goal frames, previous action]`` vector
(float32), actions the 69 PD targets (radians). Two autoreset modes
(https://farama.org/Vector-Autoreset-Mode), named in ``metadata["autoreset_mode"]``:

- ``AutoresetMode.NEXT_STEP`` (the default, gymnasium's own; its stateful wrappers such as
  ``NormalizeObservation`` accept only this one): the step that ends an episode returns
  its last observation with ``terminated``/``truncated`` set; the next ``step`` starts the
  new episode in those environments, ignores their actions and returns its first
  observation with reward 0 and both flags false.
- ``AutoresetMode.SAME_STEP``: finished environments restart within the same ``step``;
  ``info["final_obs"]`` holds the last observation of each environment flagged in
  ``info["_final_obs"]``.

The task always restarts finished environments inside its own ``step`` (clips drawn by
failure rate). In NEXT_STEP mode the adapter keeps the clip and start time it drew, and
on the reset step starts that same episode again with ``TrackingTask.reset`` after the
physics step (the task steps every environment together), so both modes see the same
episodes; failure-rate updates from that discarded step are undone.
"""

from __future__ import annotations

from dataclasses import dataclass

import gymnasium as gym
import numpy as np
import torch
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space
from torch import Tensor

from ..character.skeleton import NUM_DOFS
from ..motion.library import MotionLibrary
from .tasks.tracking import TrackingConfig, TrackingTask

StepResult = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict]


@dataclass
class _Restarts:
    """Environments whose next ``step`` is a NEXT_STEP reset step, with the episode to start."""

    ids: Tensor  # (M,) long
    clips: Tensor  # (M,) long
    times: Tensor  # (M,) float64


class TrackingVectorEnv(gym.vector.VectorEnv):
    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}

    def __init__(
        self, library: MotionLibrary, config: TrackingConfig | None = None,
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
    ):
        mode = AutoresetMode(autoreset_mode)
        if mode == AutoresetMode.DISABLED:
            raise ValueError("TrackingVectorEnv autoresets (the task restarts finished episodes): use NEXT_STEP or SAME_STEP")
        self.autoreset_mode = mode
        self.metadata = {**type(self).metadata, "autoreset_mode": mode}  # per instance: modes may differ
        self.task = TrackingTask(library, config)
        self.num_envs = self.task.num_envs
        self.single_observation_space = gym.spaces.Box(-np.inf, np.inf, (self.task.obs_dim,), np.float32)
        limit = float(self.task.model.mj.actuator_ctrlrange[:, 1].max())
        self.single_action_space = gym.spaces.Box(-limit, limit, (NUM_DOFS,), np.float32)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._restarts: _Restarts | None = None

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Starts new episodes in all environments (drops any pending NEXT_STEP resets)."""
        if seed is not None:
            self.task.generator.manual_seed(seed)
            self.action_space.seed(seed)
        self._restarts = None
        obs = self.task.reset()
        return obs.flat().numpy().astype(np.float32), {"clip": self.task.clip.numpy().copy()}

    def step(self, actions) -> StepResult:
        actions = torch.as_tensor(np.asarray(actions, dtype=np.float32))
        if self.autoreset_mode == AutoresetMode.SAME_STEP:
            return self._step_same(actions)
        return self._step_next(actions)

    # -- SAME_STEP -------------------------------------------------------------------------
    def _step_same(self, actions: Tensor) -> StepResult:
        """One task step as is: finished environments are already restarted in ``obs``."""
        obs, reward, terminated, truncated, info = self.task.step(actions)
        out = _info(info["clip"], info["faulted"])
        done = (terminated | truncated).numpy()
        if done.any():
            final = np.zeros((self.num_envs, self.task.obs_dim), dtype=np.float32)
            final[info["done_ids"].numpy()] = info["final_observation"].flat().numpy()
            out["final_obs"], out["_final_obs"] = final, done
        return _result(obs.flat(), reward, terminated, truncated, out)

    # -- NEXT_STEP -------------------------------------------------------------------------
    def _step_next(self, actions: Tensor) -> StepResult:
        """A task step whose finished environments report their last observation; the ones
        that finished on the previous step start their new episode here instead."""
        restarts, self._restarts = self._restarts, None
        if restarts is None:
            obs, reward, terminated, truncated, info = self.task.step(actions)
            flat = obs.flat()
        else:
            flat, reward, terminated, truncated, info = self._reset_step(actions, restarts)
        done = terminated | truncated
        if done.any():
            ids = done.nonzero().flatten()
            # The task's ``done_ids`` may also hold restarted environments (a discarded step that ended).
            flat[ids] = info["final_observation"].flat()[done[info["done_ids"]]]
            self._restarts = _Restarts(ids, self.task.clip[ids].clone(), self.task.time[ids].clone())
        return _result(flat, reward, terminated, truncated, _info(info["clip"], info["faulted"]))

    def _reset_step(self, actions: Tensor, restarts: _Restarts) -> tuple[Tensor, Tensor, Tensor, Tensor, dict]:
        """Steps the task with the restarting environments holding their start pose (their
        actions ignored), then puts them back at their episode's start: reward 0, no flags."""
        ids = restarts.ids
        actions = actions.clone()
        actions[ids] = self.task.prev_action[ids]
        sampler = self.task.sampler.state_dict()
        _, reward, terminated, truncated, info = self.task.step(actions)
        self._undo_sampler_updates(sampler, info, terminated, ids)
        flat = self.task.reset(ids, restarts.clips, restarts.times).flat()
        reward[ids], terminated[ids], truncated[ids] = 0.0, False, False
        info["clip"][ids], info["faulted"][ids] = self.task.clip[ids], False
        return flat, reward, terminated, truncated, info

    def _undo_sampler_updates(self, before: dict, info: dict, terminated: Tensor, ids: Tensor) -> None:
        """Drops the failure-rate updates of ``ids`` from the last task step: their episodes
        were discarded, so their ends say nothing about the clip."""
        done_ids = info.get("done_ids")
        if done_ids is None or not torch.isin(done_ids, ids).any():
            return
        kept = done_ids[~torch.isin(done_ids, ids)]
        self.task.sampler.load_state_dict(before)
        self.task.sampler.update(info["clip"][kept], terminated[kept])

    def close_extras(self, **kwargs) -> None:
        self.task.close()


def _info(clip: Tensor, faulted: Tensor) -> dict:
    return {"clip": clip.numpy(), "faulted": faulted.numpy(), "_faulted": faulted.numpy()}


def _result(obs: Tensor, reward: Tensor, terminated: Tensor, truncated: Tensor, info: dict) -> StepResult:
    """Gymnasium's step tuple: float32 observations, float64 rewards, bool flags."""
    return obs.numpy().astype(np.float32), reward.numpy().astype(np.float64), terminated.numpy(), truncated.numpy(), info
