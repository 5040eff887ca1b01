"""A batched env (:class:`~.batched.BatchedEnv`, any task) as a ``gymnasium.vector.VectorEnv``, for outside RL code.

Observations are the flat concatenation of the observation groups (for tracking:
``[proprioception, K goal frames, previous action]``, float32; ``group_sizes`` says where each
group sits), actions the 69 PD targets (radians). Two autoreset modes
(https://farama.org/Vector-Autoreset-Mode), named in ``metadata["autoreset_mode"]``:

- ``AutoresetMode.NEXT_STEP`` (the default, gymnasium's own; its stateful wrappers such as
  ``NormalizeObservation`` accept only this one): the step that ends an episode returns
  its last observation with ``terminated``/``truncated`` set; the next ``step`` starts the
  new episode in those environments, ignores their actions and returns its first
  observation with reward 0 and both flags false.
- ``AutoresetMode.SAME_STEP``: finished environments restart within the same ``step``;
  ``info["final_obs"]`` holds the last observation of each environment flagged in
  ``info["_final_obs"]``.

The env always restarts finished environments inside its own ``step`` (e.g. clips drawn by
failure rate). In NEXT_STEP mode the adapter keeps the episode the env drew (its
``episode`` values and start time), and on the reset step starts that same episode again
after the physics step (the env steps every environment together), so both modes see the
same episodes; the task's updates from that discarded step (e.g. failure rates) are undone.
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
from .batched import BatchedEnv

StepResult = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict]


@dataclass
class _Restarts:
    """Environments whose next ``step`` is a NEXT_STEP reset step, with the episode to start."""

    ids: Tensor  # (M,) long
    options: dict[str, Tensor]  # the episode values and start time of each, as BatchedEnv.reset takes them


class SkillVectorEnv(gym.vector.VectorEnv):
    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}

    def __init__(self, env: BatchedEnv, autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP):
        mode = AutoresetMode(autoreset_mode)
        if mode == AutoresetMode.DISABLED:
            raise ValueError("SkillVectorEnv autoresets (the env restarts finished episodes): use NEXT_STEP or SAME_STEP")
        self.autoreset_mode = mode
        self.metadata = {**type(self).metadata, "autoreset_mode": mode}  # per instance: modes may differ
        self.env = env
        self.num_envs = env.num_envs
        self.group_sizes = env.observation_sizes
        self.obs_dim = sum(self.group_sizes.values())
        self.single_observation_space = gym.spaces.Box(-np.inf, np.inf, (self.obs_dim,), np.float32)
        limit = float(env.model.mj.actuator_ctrlrange[:, 1].max())
        self.single_action_space = gym.spaces.Box(-limit, limit, (NUM_DOFS,), np.float32)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._restarts: _Restarts | None = None

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Starts new episodes in all environments (drops any pending NEXT_STEP resets)."""
        if seed is not None:
            self.env.generator.manual_seed(seed)
            self.action_space.seed(seed)
        self._restarts = None
        obs = self.env.reset()
        return obs.flat().numpy().astype(np.float32), {k: v.numpy().copy() for k, v in self.env.episode.items()}

    def step(self, actions) -> StepResult:
        actions = torch.as_tensor(np.asarray(actions, dtype=np.float32))
        if self.autoreset_mode == AutoresetMode.SAME_STEP:
            return self._step_same(actions)
        return self._step_next(actions)

    # -- SAME_STEP -------------------------------------------------------------------------
    def _step_same(self, actions: Tensor) -> StepResult:
        """One env step as is: finished environments are already restarted in ``obs``."""
        obs, reward, terminated, truncated, info = self.env.step(actions)
        out = self._info(info)
        done = (terminated | truncated).numpy()
        if done.any():
            final = np.zeros((self.num_envs, self.obs_dim), dtype=np.float32)
            final[info["done_ids"].numpy()] = info["final_observation"].flat().numpy()
            out["final_obs"], out["_final_obs"] = final, done
        return _result(obs.flat(), reward, terminated, truncated, out)

    # -- NEXT_STEP -------------------------------------------------------------------------
    def _step_next(self, actions: Tensor) -> StepResult:
        """An env step whose finished environments report their last observation; the ones
        that finished on the previous step start their new episode here instead."""
        restarts, self._restarts = self._restarts, None
        if restarts is None:
            obs, reward, terminated, truncated, info = self.env.step(actions)
            flat = obs.flat()
        else:
            flat, reward, terminated, truncated, info = self._reset_step(actions, restarts)
        done = terminated | truncated
        if done.any():
            ids = done.nonzero().flatten()
            # The env's ``done_ids`` may also hold restarted environments (a discarded step that ended).
            flat[ids] = info["final_observation"].flat()[done[info["done_ids"]]]
            options = {k: v[ids].clone() for k, v in self.env.episode.items()}
            self._restarts = _Restarts(ids, {**options, "time": self.env.time[ids].clone()})
        return _result(flat, reward, terminated, truncated, self._info(info))

    def _reset_step(self, actions: Tensor, restarts: _Restarts) -> tuple[Tensor, Tensor, Tensor, Tensor, dict]:
        """Steps the env with the restarting environments holding their start pose (their
        actions ignored), then puts them back at their episode's start: reward 0, no flags."""
        ids = restarts.ids
        actions = actions.clone()
        actions[ids] = self.env.prev_action[ids]
        before = self.env.task.state_dict()
        _, reward, terminated, truncated, info = self.env.step(actions)
        self._undo_task_updates(before, info, terminated, ids)
        flat = self.env.reset(ids, restarts.options).flat()
        reward[ids], terminated[ids], truncated[ids] = 0.0, False, False
        for key in self.env.episode:
            info[key][ids] = self.env.episode[key][ids]
        info["faulted"][ids] = False
        return flat, reward, terminated, truncated, info

    def _undo_task_updates(self, before: dict, info: dict, terminated: Tensor, ids: Tensor) -> None:
        """Drops the task's episode-end updates of ``ids`` from the last step: their episodes
        were discarded, so their ends say nothing (e.g. about the clip's failure rate)."""
        done_ids = info.get("done_ids")
        if done_ids is None or not torch.isin(done_ids, ids).any():
            return
        kept = done_ids[~torch.isin(done_ids, ids)]
        self.env.task.load_state_dict(before)
        self.env.task.end({k: info[k][kept] for k in self.env.episode}, terminated[kept])

    def _info(self, info: dict) -> dict:
        out = {k: info[k].numpy() for k in self.env.episode}
        return {**out, "faulted": info["faulted"].numpy(), "_faulted": info["faulted"].numpy()}

    def close_extras(self, **kwargs) -> None:
        self.env.close()


def _result(obs: Tensor, reward: Tensor, terminated: Tensor, truncated: Tensor, info: dict) -> StepResult:
    """Gymnasium's step tuple: float32 observations, float64 rewards, bool flags."""
    return obs.numpy().astype(np.float32), reward.numpy().astype(np.float64), terminated.numpy(), truncated.numpy(), info
