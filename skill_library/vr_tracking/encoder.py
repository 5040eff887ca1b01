"""The VR tracking skill's encoder (``F^moc`` for VR, paper appendix "VR tracking").

``(z_a, z_b) = F(s_t, g~_t, a_{t-1})``, deterministic: one four-layer MLP (``input -> 1024 -> 1024
-> 1024 -> num_parts * latent_dim``, SiLU between layers, the tracking encoder's ``mlp``) whose
output is split into the parts' latents in
:func:`~hetskills_runtime.character.skeleton.part_dof_indices` order (2 parts: ``arm`` then
``body``, 64 each: the paper's 128-dimensional latent split into ``z_a, z_b``).

It reads the observation groups (sizes from :func:`observation_sizes`):

* ``proprioception`` (N, 289): ``s_t``;
* ``goal`` (N, 72): the sparse target, the next reference frame's head and hands
  (:func:`~skill_library.vr_tracking.goal.sparse_goal`);
* ``history`` (N, 69): the previous action ``a_{t-1}``.

The input ``[s_t, g~_t, a_{t-1}]`` is normalised by one :class:`~hetskills_runtime.normalizer.RunningNorm`
(``input_norm``, as the tracking encoder), updated only through :meth:`VRTrackingEncoder.update_normalizers`.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict, dataclass, field

import torch
from torch import Tensor, nn

from hetskills_runtime.character.skeleton import NUM_DOFS, part_dof_indices
from hetskills_runtime.decoder import mlp
from hetskills_runtime.normalizer import RunningNorm
from hetskills_runtime.sim.observations import PROPRIO_DIM

from .goal import SPARSE_GOAL_DIM

GROUPS = ("proprioception", "goal", "history")


@dataclass
class VRTrackingEncoderConfig:
    num_parts: int = 2
    latent_dim: int = 64  # per part
    hidden: list[int] = field(default_factory=lambda: [1024, 1024, 1024])  # the paper: a four-layer MLP, 1024 hidden units

    def __post_init__(self) -> None:
        part_dof_indices(self.num_parts)  # raises on an unknown split

    @property
    def future_frames(self) -> int:
        """Reference frames the goal holds: one, the next control step's (what the clip schedule prepares)."""
        return 1

    @property
    def input_dim(self) -> int:
        return PROPRIO_DIM + SPARSE_GOAL_DIM + NUM_DOFS  # 430

    def to_dict(self) -> dict:
        return asdict(self)


def observation_sizes(config: VRTrackingEncoderConfig | None = None) -> dict[str, int]:
    """Size of every observation group the encoder reads."""
    return {"proprioception": PROPRIO_DIM, "goal": SPARSE_GOAL_DIM, "history": NUM_DOFS}


class VRTrackingEncoder(nn.Module):
    condition = "vr_tracking"

    def __init__(self, config: VRTrackingEncoderConfig | None = None):
        super().__init__()
        self.config = cfg = config or VRTrackingEncoderConfig()
        self.part_names = list(part_dof_indices(cfg.num_parts))
        self.input_norm = RunningNorm(cfg.input_dim)
        self.prior = mlp([cfg.input_dim, *cfg.hidden, cfg.num_parts * cfg.latent_dim])

    def observation_sizes(self) -> dict[str, int]:
        return observation_sizes(self.config)

    def inputs(self, obs: Mapping[str, Tensor]) -> Tensor:
        """(N, 430) ``[s_t, g~_t, a_{t-1}]``, the groups checked by name and size."""
        for name, size in self.observation_sizes().items():
            if name not in obs:
                raise KeyError(f"{type(self).__name__} reads the observation group '{name}', which is missing")
            if obs[name].shape[-1] != size:
                raise ValueError(f"observation group '{name}' has size {obs[name].shape[-1]}, expected {size}")
        return torch.cat([obs[name] for name in GROUPS], dim=-1)

    @torch.no_grad()
    def update_normalizers(self, obs: Mapping[str, Tensor]) -> None:
        self.input_norm.update(self.inputs(obs))

    def forward(self, obs: Mapping[str, Tensor]) -> dict[str, Tensor]:
        z = self.prior(self.input_norm(self.inputs(obs)))
        return dict(zip(self.part_names, z.split(self.config.latent_dim, dim=-1)))
