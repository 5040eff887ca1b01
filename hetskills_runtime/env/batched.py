"""The one batched environment: N humanoids in one backend, stepped together.

``step(actions)`` runs the physics, advances the clocks, asks the task for reward and
termination, ends episodes (the task's termination, a simulation fault, its own end or the
env's time limit) and restarts the finished environments within the same call;
``info["final_observation"]`` holds the last observation of the environments in
``info["done_ids"]``. Observations are :class:`~.observation.Observation` groups: the task's,
plus ``history`` (the previous action), which the env keeps.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import torch
from torch import Tensor

from ..character.skeleton import NUM_DOFS
from ..sim.backend import SimReadout, make_backend
from ..sim.model import SimConfig, SimModel
from .observation import Observation
from .task import Task


@dataclass
class EnvConfig:
    num_envs: int = 16
    backend: str = "mujoco"
    max_episode_seconds: float = 10.0
    sim: SimConfig = field(default_factory=SimConfig)


class BatchedEnv:
    def __init__(self, task: Task, config: EnvConfig | None = None, scene=None, seed: int = 0):
        self.cfg = cfg = config or EnvConfig()
        self.task = task
        self.model = SimModel(cfg.sim, _combine(scene, task.scene()))
        self.num_envs = n = cfg.num_envs
        self.sim = make_backend(cfg.backend, self.model, n, seed)
        self.dt = cfg.sim.control_dt
        self.generator = torch.Generator().manual_seed(seed)
        self.time = torch.zeros(n, dtype=torch.float64)  # the task clock; float64: exact frame times over long episodes
        self.elapsed = torch.zeros(n)  # seconds since each episode began
        self.prev_action = torch.zeros(n, NUM_DOFS)
        self.episode: dict[str, Tensor] = {}  # EpisodeStart.episode of every environment
        self.readout: SimReadout | None = None
        task.bind(self)

    # -- episodes --------------------------------------------------------------------------
    def reset(self, env_ids: Tensor | None = None, options: dict[str, Tensor] | None = None) -> Observation:
        """Starts new episodes in ``env_ids`` (default all), drawn by the task unless ``options`` say which."""
        ids = torch.arange(self.num_envs) if env_ids is None else torch.as_tensor(env_ids, dtype=torch.long)
        if len(ids):
            self._start(ids, options)
        return self.observe()

    def _start(self, ids: Tensor, options: dict[str, Tensor] | None) -> None:
        start = self.task.start(ids, options)
        self.time[ids], self.elapsed[ids] = start.time, 0.0
        for key, value in start.episode.items():
            if key not in self.episode:
                self.episode[key] = torch.zeros((self.num_envs, *value.shape[1:]), dtype=value.dtype)
            self.episode[key][ids] = value
        self.readout = self.sim.reset(ids, start.state)
        self.prev_action[ids] = start.prev_action

    def observe(self, rows: Tensor | None = None) -> Observation:
        groups = self.task.observe(self.readout, rows)
        history = self.prev_action if rows is None else self.prev_action[rows]
        return Observation({**groups, "history": history.clone()})

    @property
    def observation_sizes(self) -> dict[str, int]:
        """Size of each group of :meth:`observe`, in its order."""
        sizes = {**self.task.observation_sizes(), "history": NUM_DOFS}
        return Observation({k: torch.zeros(0, v) for k, v in sizes.items()}).sizes()

    # -- stepping ----------------------------------------------------------------------------
    def step(self, actions: Tensor) -> tuple[Observation, Tensor, Tensor, Tensor, dict]:
        """``(obs, reward, terminated, truncated, info)``; finished environments are already restarted in ``obs``."""
        self.readout = r = self.sim.step(actions)
        self.time += self.dt
        self.elapsed += self.dt
        result = self.task.evaluate(r, actions, self.prev_action)
        self.prev_action = actions.detach().clone()
        terminated = result.terminated | r.faulted
        truncated = ~terminated & (result.truncated | (self.elapsed >= self.cfg.max_episode_seconds - 1e-6))
        reward = torch.where(r.faulted, torch.zeros_like(result.reward), result.reward)
        done = terminated | truncated
        info = {"reward_terms": result.terms, "faulted": r.faulted.clone(), **result.info,
                **{k: v.clone() for k, v in self.episode.items()}}
        if done.any():
            ids = done.nonzero().flatten()
            info["final_observation"] = self.observe(ids)
            info["done_ids"] = ids
            self.task.end({k: v[ids] for k, v in self.episode.items()}, terminated[ids])
            self._start(ids, None)
        return self.observe(), reward, terminated, truncated, info

    def close(self) -> None:
        self.sim.close()


def _combine(scene, furniture):
    """The world's scene: the given one, plus the task's furniture when it has any."""
    if furniture is None:
        return scene
    from ..sim.clip_scene import CombinedScene

    return CombinedScene(scene, furniture)
