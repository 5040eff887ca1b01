"""The value function: an MLP over the normalized concatenation of the observation groups."""

from __future__ import annotations

from collections.abc import Mapping

from torch import Tensor, nn

from hetskills_runtime.decoder import mlp
from hetskills_runtime.normalizer import RunningNorm


def flat(obs) -> Tensor:
    return obs.flat() if hasattr(obs, "flat") else obs


class Critic(nn.Module):
    def __init__(self, obs_dim: int, hidden: list[int]):
        super().__init__()
        self.norm = RunningNorm(obs_dim)
        self.net = mlp([obs_dim, *hidden, 1])

    def forward(self, obs: Mapping[str, Tensor] | Tensor) -> Tensor:
        return self.net(self.norm(flat(obs))).squeeze(-1)

    def update_normalizer(self, obs: Mapping[str, Tensor] | Tensor) -> None:
        self.norm.update(flat(obs))
