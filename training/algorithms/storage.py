"""Observations over T steps of N environments, kept per named group (or one flat tensor)."""

from __future__ import annotations

import torch
from torch import Tensor

from hetskills_runtime.env.observation import Observation


class ObservationBuffer:
    """``sizes``: group name -> size (the env's ``observation_sizes``), or one int for a flat observation."""

    def __init__(self, steps: int, num_envs: int, sizes: dict[str, int] | int):
        self.flat = isinstance(sizes, int)
        named = {"obs": sizes} if self.flat else sizes
        self.groups = {k: torch.zeros(steps, num_envs, size) for k, size in named.items()}

    def put(self, t: int, obs) -> None:
        for key, value in ({"obs": obs} if self.flat else obs).items():
            self.groups[key][t] = value

    def stored(self, steps: int | None = None):
        """The first ``steps`` steps (default all), (T, N, ...): a tensor, or an Observation of groups."""
        cut = {k: v[:steps] for k, v in self.groups.items()}
        return cut["obs"] if self.flat else Observation(cut)

    def flattened(self, steps: int | None = None):
        """The first ``steps`` steps as one batch, (T * N, ...), in the form the policy takes."""
        cut = {k: v[:steps].flatten(0, 1) for k, v in self.groups.items()}
        return cut["obs"] if self.flat else Observation(cut)


def select(obs, index: Tensor):
    """Rows of a batch of observations (a tensor or an Observation)."""
    return obs[index] if isinstance(obs, Tensor) else obs.rows(index)
