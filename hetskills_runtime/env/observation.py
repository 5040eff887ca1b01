"""Named observation groups: what an env step hands to encoders, critics and storage.

Groups (each ``(N, size)``): ``proprioception`` (the paper's ``s_t``, also what the shared
decoder reads), ``goal`` (a skill's condition features, e.g. K tracking goal frames, or text
embeddings), ``history`` (the previous action ``a_{t-1}``, which the env and the executor keep),
``memory`` (past states a skill keeps, e.g. the text-to-motion skill's history frames), ``task``
(a downstream task's own observation) and ``privileged`` (what only a teacher or a critic may
see, e.g. the reference future a distillation teacher tracks). An encoder picks the groups it reads by name; a critic or
an outside RL library reads the concatenation :meth:`Observation.flat` in :data:`GROUPS` order.
"""

from __future__ import annotations

import torch
from torch import Tensor

GROUPS = ("proprioception", "goal", "history", "memory", "task", "privileged")


class Observation(dict):
    """``group name -> (N, size)`` tensor, kept in :data:`GROUPS` order."""

    def __init__(self, groups: dict[str, Tensor] | None = None, **more: Tensor):
        items = {**(groups or {}), **more}
        unknown = sorted(set(items) - set(GROUPS))
        if unknown:
            raise KeyError(f"unknown observation group(s) {', '.join(unknown)}; groups are {', '.join(GROUPS)}")
        super().__init__((k, items[k]) for k in GROUPS if k in items)

    def flat(self) -> Tensor:
        return torch.cat(list(self.values()), dim=-1)

    def rows(self, index) -> "Observation":
        return Observation({k: v[index] for k, v in self.items()})

    def sizes(self) -> dict[str, int]:
        return {k: v.shape[-1] for k, v in self.items()}

    def __getattr__(self, name: str) -> Tensor:  # obs.goal, obs.proprioception
        try:
            return self[name]
        except KeyError:
            raise AttributeError(name) from None


def split_flat(flat: Tensor, sizes: dict[str, int]) -> Observation:
    """The groups of a :meth:`Observation.flat` vector (outside RL code hands flat arrays back)."""
    return Observation(dict(zip(sizes, flat.split(list(sizes.values()), dim=-1))))


def stack(observations: list[Observation]) -> Observation:
    return Observation({k: torch.stack([o[k] for o in observations]) for k in observations[0]})
