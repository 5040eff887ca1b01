"""Running observation normalization, stored with the network that uses it."""

from __future__ import annotations

import torch
import torch.distributed as dist
from torch import Tensor, nn


class RunningNorm(nn.Module):
    """``(x - mean) / std`` clipped to ``+-clip``; statistics update only through :meth:`update`
    (summed over all ranks when torch.distributed is initialised, so replicas stay equal)."""

    def __init__(self, dim: int, clip: float = 5.0, eps: float = 1e-4):
        super().__init__()
        self.clip = clip
        self.eps = eps
        self.register_buffer("mean", torch.zeros(dim))
        self.register_buffer("var", torch.ones(dim))
        self.register_buffer("count", torch.tensor(0.0))

    @torch.no_grad()
    def update(self, x: Tensor) -> None:
        x = x.reshape(-1, x.shape[-1]).double()  # float64 sums: E[x^2] - mean^2 keeps its precision
        stats = torch.cat([torch.tensor([float(x.shape[0])], dtype=x.dtype, device=x.device), x.sum(0), (x * x).sum(0)])
        if dist.is_available() and dist.is_initialized():
            dist.all_reduce(stats)
        n, s, sq = stats[0], stats[1 : 1 + x.shape[1]], stats[1 + x.shape[1] :]
        batch_mean = s / n
        batch_var = (sq / n - batch_mean**2).clamp_min(0.0)
        total = self.count.double() + n
        mean, var, count = self.mean.double(), self.var.double(), self.count.double()
        delta = batch_mean - mean
        self.mean.copy_(mean + delta * n / total)
        self.var.copy_((var * count + batch_var * n + delta**2 * count * n / total) / total)
        self.count.copy_(total)

    def forward(self, x: Tensor) -> Tensor:
        return ((x - self.mean) / torch.sqrt(self.var + self.eps)).clamp(-self.clip, self.clip)
