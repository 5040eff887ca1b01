"""The text-to-motion skill's encoder ``F^t2m``: part-wise Transformer encoders (paper eq. t2m_latent).

``z_p = F_p(s_t, a_{t-1}, H_t, e_p)`` for each body part p, deterministic, ``latent_dim`` each.
It reads the observation groups (sizes from :func:`observation_sizes`):

* ``proprioception`` (N, 289): ``s_t``;
* ``history`` (N, 69): the previous action ``a_{t-1}``;
* ``goal`` (N, num_parts * text_dim): one text embedding per part, concatenated in
  :func:`~hetskills_runtime.character.skeleton.part_dof_indices` order (2 parts: ``arm`` then
  ``body``), so the parts may follow different prompts (repeat one embedding for a single prompt);
* ``memory`` (N, history_frames * 289): ``H_t``, the history frames oldest first, as
  :meth:`~skill_library.text_to_motion.history.StateHistory.sample` returns them
  (``s_{t-60}, s_{t-50}, ..., s_{t-10}`` for the defaults; the current frame is the state token).

Each part has its own Transformer encoder (same architecture, separate parameters) over the
tokens ``[state, language, history_1 .. history_F]``: the state token is a linear projection of
the normalised ``(s_t, a_{t-1})``, the language token a projection of that part's embedding
(not normalised: the text encoder's outputs are unit vectors), each history token a projection
of one normalised history frame; learned positional embeddings (one per token position) are
added. The state token's output goes through a LayerNorm and a linear head to ``z_p``.

``residual_future`` (the paper's "w/ residual" ablation, off by default) adds to each part's latent
an MLP of the reference future (the ``privileged`` group: the K tracking goal frames), the
shortcut that MID removes; the paper reports it collapses to 0% success. Training gives it the
future; a text-to-motion rollout has none, and then the branch reads the training mean (a zero
normalised input), which is what :func:`~.eval.evaluate_t2m` does unless told otherwise.

Input normalisation is two :class:`~hetskills_runtime.normalizer.RunningNorm`: ``state_norm``
over ``[s_t, a_{t-1}]`` and ``history_norm`` shared by the history frames; both update only
through :meth:`TextToMotionEncoder.update_normalizers` and persist in the state dict.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict, dataclass

import torch
from torch import Tensor, nn

from hetskills_runtime.character.skeleton import NUM_DOFS, part_dof_indices
from hetskills_runtime.normalizer import RunningNorm
from hetskills_runtime.sim.observations import GOAL_FRAME_DIM, PROPRIO_DIM

__all__ = [
    "MEMORY_GROUP",
    "TextToMotionEncoder",
    "TextToMotionEncoderConfig",
    "observation_sizes",
]

MEMORY_GROUP = "memory"  # the observation group holding H_t


@dataclass
class TextToMotionEncoderConfig:
    num_parts: int = 2
    latent_dim: int = 64
    token_dim: int = 256  # the paper: "Transformer-based prior modules embed all input tokens into 256-d"
    layers: int = 2
    heads: int = 4
    feedforward: int = 512
    text_dim: int = 384  # all-MiniLM-L6-v2 (text_encoder.EMBEDDING_DIM)
    history_frames: int = 6
    history_window: int = 60
    activation: str = "gelu"  # or "relu"
    residual_future: bool = False  # ablation: a residual branch over the reference future (``privileged``)
    future_dim: int = 2 * GOAL_FRAME_DIM  # size of that group (K = 2 tracking goal frames)

    def __post_init__(self) -> None:
        part_dof_indices(self.num_parts)  # raises on an unknown split
        if self.token_dim % self.heads:
            raise ValueError(f"token_dim ({self.token_dim}) must be divisible by heads ({self.heads})")
        if not 1 <= self.history_frames <= self.history_window:
            raise ValueError(f"need 1 <= history_frames <= history_window, got {self.history_frames}, {self.history_window}")
        if self.activation not in ("gelu", "relu"):
            raise ValueError(f"activation must be 'gelu' or 'relu', got {self.activation!r}")

    @property
    def num_tokens(self) -> int:
        return 2 + self.history_frames  # state, language, history frames

    def to_dict(self) -> dict:
        return asdict(self)


def observation_sizes(config: TextToMotionEncoderConfig | None = None) -> dict[str, int]:
    """Size of every observation group the encoder reads."""
    cfg = config or TextToMotionEncoderConfig()
    sizes = {
        "proprioception": PROPRIO_DIM,
        "goal": cfg.num_parts * cfg.text_dim,
        "history": NUM_DOFS,
        MEMORY_GROUP: cfg.history_frames * PROPRIO_DIM,
    }
    if cfg.residual_future:
        sizes["privileged"] = cfg.future_dim  # optional at inference: see the module doc
    return sizes


class _PartTransformer(nn.Module):
    """One part's encoder: tokens -> Transformer -> state token -> LayerNorm -> latent."""

    def __init__(self, cfg: TextToMotionEncoderConfig):
        super().__init__()
        d = cfg.token_dim
        self.state_proj = nn.Linear(PROPRIO_DIM + NUM_DOFS, d)
        self.text_proj = nn.Linear(cfg.text_dim, d)
        self.history_proj = nn.Linear(PROPRIO_DIM, d)
        self.position = nn.Parameter(torch.randn(1, cfg.num_tokens, d) * 0.02)
        layer = nn.TransformerEncoderLayer(
            d, cfg.heads, cfg.feedforward, dropout=0.0, activation=cfg.activation, batch_first=True, norm_first=True
        )
        self.transformer = nn.TransformerEncoder(layer, cfg.layers, enable_nested_tensor=False)
        self.out_norm = nn.LayerNorm(d)
        self.head = nn.Linear(d, cfg.latent_dim)

    def forward(self, state: Tensor, text: Tensor, history: Tensor) -> Tensor:
        """state (N, 358) and history (N, F, 289) normalised; text (N, text_dim)."""
        tokens = torch.cat(
            [self.state_proj(state).unsqueeze(1), self.text_proj(text).unsqueeze(1), self.history_proj(history)], dim=1
        )
        h = tokens + self.position
        *first, last = self.transformer.layers
        for layer in first:
            h = layer(h)
        return self.head(self.out_norm(_state_token_of_last_layer(last, h)))


def _state_token_of_last_layer(layer: nn.TransformerEncoderLayer, h: Tensor) -> Tensor:
    """The last (pre-norm) layer's output at the state token alone: the other tokens serve only as
    keys and values there, so their queries and feed-forward are skipped (the same numbers as
    ``layer(h)[:, 0]`` to float rounding, about a third less work in training)."""
    x = layer.norm1(h)
    attended, _ = layer.self_attn(x[:, :1], x, x, need_weights=False)
    state = h[:, :1] + layer.dropout1(attended)
    state = state + layer._ff_block(layer.norm2(state))
    return state[:, 0]


class TextToMotionEncoder(nn.Module):
    condition = "text_to_motion"

    def __init__(self, config: TextToMotionEncoderConfig | None = None):
        super().__init__()
        self.config = cfg = config or TextToMotionEncoderConfig()
        self.part_names = list(part_dof_indices(cfg.num_parts))
        self.state_norm = RunningNorm(PROPRIO_DIM + NUM_DOFS)
        self.history_norm = RunningNorm(PROPRIO_DIM)
        self.encoders = nn.ModuleDict({p: _PartTransformer(cfg) for p in self.part_names})
        if cfg.residual_future:
            self.future_norm = RunningNorm(cfg.future_dim)
            self.residuals = nn.ModuleDict({p: nn.Sequential(nn.Linear(cfg.future_dim, cfg.token_dim), nn.SiLU(),
                                                             nn.Linear(cfg.token_dim, cfg.latent_dim)) for p in self.part_names})

    def observation_sizes(self) -> dict[str, int]:
        return observation_sizes(self.config)

    def _check(self, obs: Mapping[str, Tensor]) -> None:
        for name, size in self.observation_sizes().items():
            if name == "privileged" and name not in obs:
                continue  # the residual ablation's future, absent in a text-to-motion rollout
            if name not in obs:
                raise KeyError(f"{type(self).__name__} reads the observation group '{name}', which is missing")
            if obs[name].shape[-1] != size:
                raise ValueError(f"observation group '{name}' has size {obs[name].shape[-1]}, expected {size}")

    def _state(self, obs: Mapping[str, Tensor]) -> Tensor:
        return torch.cat([obs["proprioception"], obs["history"]], dim=-1)

    def _frames(self, obs: Mapping[str, Tensor]) -> Tensor:
        memory = obs[MEMORY_GROUP]
        return memory.reshape(memory.shape[0], self.config.history_frames, PROPRIO_DIM)

    @torch.no_grad()
    def update_normalizers(self, obs: Mapping[str, Tensor]) -> None:
        """Update both input normalisers from a batch (the history one from every frame of every row)."""
        self._check(obs)
        self.state_norm.update(self._state(obs))
        self.history_norm.update(self._frames(obs).reshape(-1, PROPRIO_DIM))
        if self.config.residual_future and "privileged" in obs:
            self.future_norm.update(obs["privileged"])

    def forward(self, obs: Mapping[str, Tensor]) -> dict[str, Tensor]:
        self._check(obs)
        state = self.state_norm(self._state(obs))
        frames = self.history_norm(self._frames(obs))
        text = obs["goal"].reshape(state.shape[0], self.config.num_parts, self.config.text_dim)
        z = {p: enc(state, text[:, i], frames) for i, (p, enc) in enumerate(self.encoders.items())}
        if self.config.residual_future:
            if "privileged" in obs:
                future = self.future_norm(obs["privileged"])
            else:  # no reference future: the training mean
                future = state.new_zeros(state.shape[0], self.config.future_dim)
            z = {p: z[p] + self.residuals[p](future) for p in z}
        return z
