"""The shared decoder: state encoder ``E_s`` and part-wise controllers ``D_p``.

``c = E_s(s)``, ``a[dofs(p)] = D_p(c, z_p)`` for every body part p (paper eq. 3). Stage 1
trains it with the tracking encoder; every later skill reuses it frozen. The number of
parts (1, 2 or 5, :data:`~.character.skeleton.BODY_PART_SPLITS`) is configuration.
Its *fingerprint* is the sha256 of its weights, so a skill can say which decoder it was
trained against.
"""

from __future__ import annotations

import hashlib
from dataclasses import asdict, dataclass, field

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from . import mlp_kernel
from .character.skeleton import NUM_DOFS, part_dof_indices
from .normalizer import RunningNorm
from .sim.observations import PROPRIO_DIM


class MLP(nn.Sequential):
    """The layers of :func:`mlp`. One row without autograd (the executor's one episode) goes through
    one compiled call (:mod:`.mlp_kernel`); anything else runs one function per layer in place of one
    module call per layer (at small batch a module call costs about as much as a small layer's arithmetic),
    the same kernels and numbers as ``nn.Sequential``."""

    def forward(self, x: Tensor) -> Tensor:
        if x.shape[0] == 1 and not torch.is_grad_enabled():
            out = mlp_kernel.heads(self, (self,), (x,))
            if out is not None:
                return out
        for layer in self:
            kind = type(layer)
            if kind is nn.Linear:
                x = F.linear(x, layer.weight, layer.bias)
            elif kind is nn.SiLU and not layer.inplace:
                x = F.silu(x)
            else:
                x = layer(x)
        return x


def mlp(sizes: list[int], activation: type[nn.Module] = nn.SiLU, last_activation: bool = False) -> MLP:
    layers: list[nn.Module] = []
    for i, (a, b) in enumerate(zip(sizes[:-1], sizes[1:])):
        layers.append(nn.Linear(a, b))
        if i < len(sizes) - 2 or last_activation:
            layers.append(activation())
    return MLP(*layers)


@dataclass
class DecoderConfig:
    num_parts: int = 2
    latent_dim: int = 64  # per part
    state_feature_dim: int = 512
    state_hidden: list[int] = field(default_factory=lambda: [512])
    controller_hidden: list[int] = field(default_factory=lambda: [512, 256])

    @classmethod
    def paper(cls, num_parts: int = 2) -> "DecoderConfig":
        return cls(num_parts, 64, 512, [1024, 1024], [1024, 512])

    def to_dict(self) -> dict:
        return asdict(self)


class SharedDecoder(nn.Module):
    def __init__(self, config: DecoderConfig | None = None):
        super().__init__()
        self.config = cfg = config or DecoderConfig()
        self.parts = part_dof_indices(cfg.num_parts)
        self.part_names = list(self.parts)
        self.proprio_norm = RunningNorm(PROPRIO_DIM)
        self.state_encoder = mlp([PROPRIO_DIM, *cfg.state_hidden, cfg.state_feature_dim], last_activation=True)
        self.controllers = nn.ModuleDict(
            {p: mlp([cfg.state_feature_dim + cfg.latent_dim, *cfg.controller_hidden, len(d)]) for p, d in self.parts.items()}
        )
        for p, dofs in self.parts.items():
            self.register_buffer(f"dofs_{p}", torch.tensor(dofs), persistent=False)

    def encode_state(self, proprio: Tensor) -> Tensor:
        return self.state_encoder(self.proprio_norm(proprio))

    def forward(self, proprio: Tensor, latents: dict[str, Tensor]) -> Tensor:
        """PD targets (N, 69) from proprioception (N, 289) and one latent (N, 64) per part."""
        if proprio.shape[0] == 1 and not torch.is_grad_enabled():
            action = self._one_row(proprio, latents)
            if action is not None:
                return action
        c = self.encode_state(proprio)
        action = proprio.new_zeros(proprio.shape[0], NUM_DOFS)
        for p, controller in self.controllers.items():
            action[:, getattr(self, f"dofs_{p}")] = controller(torch.cat([c, latents[p]], dim=-1))
        return action

    def _one_row(self, proprio: Tensor, latents: dict[str, Tensor]) -> Tensor | None:
        """:meth:`forward` of one row in two compiled calls (:mod:`.mlp_kernel`): the state features, then every
        part's controller on them and its latent, straight into its action columns; None where they do not apply."""
        c = mlp_kernel.heads(self, (self.state_encoder,), (proprio,), norm=self.proprio_norm)
        if c is None or any(p not in latents for p in self.part_names):
            return None
        parts = range(len(self.part_names))
        return mlp_kernel.heads(self.controllers, list(self.controllers.values()), (c, *(latents[p] for p in self.part_names)),
                                inputs_of=[(0, 1 + k) for k in parts], columns=[getattr(self, f"dofs_{p}") for p in self.part_names],
                                width=NUM_DOFS)

    def fingerprint(self) -> str:
        return weights_fingerprint(self.state_dict())


def weights_fingerprint(state_dict: dict[str, Tensor]) -> str:
    """sha256 over the tensors' names, shapes and bytes, in name order."""
    digest = hashlib.sha256()
    for name in sorted(state_dict):
        t = state_dict[name].detach().cpu().contiguous()
        digest.update(name.encode())
        digest.update(str(tuple(t.shape)).encode())
        digest.update(t.numpy().tobytes())
    return digest.hexdigest()
