"""Latent regularisers: loss terms an algorithm (PPO, Distill) adds to its policy loss.

Each regulariser is unweighted in ``__call__``; the algorithm adds ``weight * term`` and logs
the unweighted term under ``name``. Stage 1 (and stage 2's distillation) use ``L_mr`` and
``L_ar``; stage 4 uses ``L_lmp`` and ``L_smooth``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

from torch import Tensor


@dataclass
class LatentBatch:
    """One minibatch's latents, split per body part."""

    z: Tensor  # (N, parts, latent): this step's latents, with gradient
    prev: Tensor  # (N, parts, latent): the latents of step t-1, no gradient
    has_prev: Tensor  # (N,): 0 on an episode's first step (``prev`` is then meaningless)

    @classmethod
    def from_flat(cls, z: Tensor, prev: Tensor, has_prev: Tensor, num_parts: int) -> LatentBatch:
        """``z`` and ``prev`` as (N, parts*latent), the parts concatenated."""
        zp = z.reshape(z.shape[0], num_parts, -1)
        return cls(zp, prev.reshape(zp.shape), has_prev)


class Regulariser(Protocol):
    name: str
    weight: float

    def __call__(self, latents: LatentBatch) -> Tensor: ...


def _mean_over_prev(per_sample: Tensor, has_prev: Tensor) -> Tensor:
    return (per_sample * has_prev).sum() / has_prev.sum().clamp_min(1.0)


@dataclass(frozen=True)
class LatentMagnitude:
    """``L_mr = sum_p E||z_p^t||_2^2``."""

    weight: float = 1e-3
    name: str = "latent_magnitude"

    def __call__(self, latents: LatentBatch) -> Tensor:
        return (latents.z**2).sum(-1).sum(-1).mean()


@dataclass(frozen=True)
class LatentAR:
    """``L_ar = sum_p E||z_p^t - phi z_p^{t-1}||_2`` (an AR(1) prior), over steps that have a t-1."""

    weight: float = 5e-3
    phi: float = 0.99
    name: str = "latent_ar"

    def __call__(self, latents: LatentBatch) -> Tensor:
        ar = (latents.z - self.phi * latents.prev).norm(dim=-1).sum(-1)
        return _mean_over_prev(ar, latents.has_prev)


@dataclass(frozen=True)
class LatentBound:
    """Stage 4's ``L_lmp = E[max(|z| - z_bound, 0)^2]``: zero inside [-z_bound, z_bound].

    The paper's ``|z|`` is element-wise and the expectation is over samples and latent
    coordinates alike, so this is a mean over all elements (not a per-sample sum).
    """

    weight: float = 10.0
    bound: float = 0.1
    name: str = "latent_bound"

    def __call__(self, latents: LatentBatch) -> Tensor:
        return ((latents.z.abs() - self.bound).clamp_min(0.0) ** 2).mean()


@dataclass(frozen=True)
class LatentSmooth:
    """Stage 4's ``L_smooth = E||z^t - z^{t-1}||_2^2``, z all parts concatenated, over steps that have a t-1."""

    weight: float = 0.1
    name: str = "latent_smooth"

    def __call__(self, latents: LatentBatch) -> Tensor:
        diff = ((latents.z - latents.prev) ** 2).sum(-1).sum(-1)
        return _mean_over_prev(diff, latents.has_prev)


def latent_regularisers(lambda_mr: float, lambda_ar: float, phi: float) -> list[Regulariser]:
    """Stage 1's (and stage 2's) pair. Both stay even at weight 0, so their values are always logged."""
    return [LatentMagnitude(lambda_mr), LatentAR(lambda_ar, phi)]


def add_regularisers(loss: Tensor, regularisers: Sequence[Regulariser], latents: LatentBatch) -> tuple[Tensor, dict[str, Tensor]]:
    """``loss + sum_r weight_r * r(latents)``, and each unweighted term by name."""
    terms: dict[str, Tensor] = {}
    for reg in regularisers:
        if reg.name in terms:
            raise ValueError(f"two regularisers are named {reg.name!r}")
        terms[reg.name] = term = reg(latents)
        loss = loss + reg.weight * term
    return loss, terms
