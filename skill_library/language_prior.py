"""Stage 4's compositional task guidance (paper §F^tsk*, eqs. prior, gating, aggregation).

* :class:`LanguagePrior`: the frozen text-to-motion encoder ``F^t2m`` evaluated for ``M`` fixed
  prompts per part, ``z_p^{t,m} = F^t2m_p(s_t, a_{t-1}, H_t, e_p^m)``. The M branches are one
  batched call (rows repeated M times, each with its own prompt embeddings). It reads the
  groups ``proprioception``, ``history`` (``a_{t-1}``) and ``memory`` (``H_t``: the history frames
  the task keeps in a :class:`~skill_library.text_to_motion.history.StateHistory` of the prior's
  ``history_window`` / ``history_frames``, see :func:`prior_history`), never ``goal``: the prompts
  are buffers of the module. Always frozen: eval mode, no gradient, its normalisers never update.
* :class:`PriorMixture`: per part a gate ``G_p`` (MLP over the normalised ``[s_t, a_{t-1}, o_task]``)
  giving softmax weights over the M branches, and a residual ``R_p`` (MLP, same input, 64 out,
  last layer initialised at zero so training starts on the pure mixture);
  ``z_hat_p = sum_m alpha_p^m z_p^m + R_p``. With ``use_prior=False`` (the no-prior ablation) there are no
  gates and ``z_hat_p = R_p`` alone (same residual sizes); the prior is then never evaluated.
* :class:`LanguageGuidedPolicy`: prior + mixture + frozen shared decoder. ``forward(obs[, prior_candidates])`` returns
  ``(z_hat, z_hat)`` (the mean latent, all parts concatenated, twice: PPO's "action mean" and the
  regularised latents), since stage 4 explores in latent space; :meth:`decode` turns a sampled
  latent into PD targets.
"""

from __future__ import annotations

from collections.abc import Mapping

import torch
from torch import Tensor, nn

from hetskills_runtime.character.skeleton import NUM_DOFS
from hetskills_runtime.decoder import mlp
from hetskills_runtime.normalizer import RunningNorm
from hetskills_runtime.sim.observations import PROPRIO_DIM
from skill_library.text_to_motion.encoder import MEMORY_GROUP, TextToMotionEncoder
from skill_library.text_to_motion.history import StateHistory

__all__ = ["LanguagePrior", "PriorMixture", "LanguageGuidedPolicy", "PATH_FOLLOW_PROMPTS", "prior_history"]

# The paper's instruction set for path follow (appendix table "instructions"): the same three for arm and body.
PATH_FOLLOW_PROMPTS: tuple[str, ...] = (
    "a person walks to his right",
    "the person was walking forward then turn left",
    "a person runs to the right then runs to the left then back to the middle",
)


def prior_history(num_envs: int, encoder: TextToMotionEncoder) -> StateHistory:
    """The ``H_t`` buffer the prior reads (its window and frame count)."""
    cfg = encoder.config
    return StateHistory(num_envs, PROPRIO_DIM, cfg.history_window, cfg.history_frames)


class LanguagePrior(nn.Module):
    """``prompts``: (num_parts, M, text_dim) embeddings, in the encoder's part order. ``forward(obs) -> {part: (N, M, latent)}``."""

    def __init__(self, encoder: TextToMotionEncoder, prompts: Tensor):
        super().__init__()
        cfg = encoder.config
        if prompts.ndim != 3 or prompts.shape[0] != cfg.num_parts or prompts.shape[2] != cfg.text_dim:
            raise ValueError(f"prompts must be (num_parts={cfg.num_parts}, M, text_dim={cfg.text_dim}), got {tuple(prompts.shape)}")
        self.encoder = encoder
        self.part_names = list(encoder.part_names)
        self.register_buffer("prompts", prompts.detach().float().clone())
        self.encoder.eval()
        self.encoder.requires_grad_(False)

    @property
    def num_branches(self) -> int:
        return self.prompts.shape[1]

    @property
    def latent_dim(self) -> int:
        return self.encoder.config.latent_dim

    def train(self, mode: bool = True):  # always frozen
        super().train(False)
        return self

    def observation_sizes(self) -> dict[str, int]:
        sizes = dict(self.encoder.observation_sizes())
        sizes.pop("goal")
        return sizes

    @torch.no_grad()
    def forward(self, obs: Mapping[str, Tensor]) -> dict[str, Tensor]:
        n, m = obs["proprioception"].shape[0], self.num_branches
        rows = {k: obs[k].repeat_interleave(m, 0) for k in ("proprioception", "history", MEMORY_GROUP)}
        # Row i*M + j follows prompt j of every part: goal = [e_part0^j, e_part1^j, ...].
        goal = self.prompts.permute(1, 0, 2).reshape(m, -1)  # (M, parts * text_dim)
        rows["goal"] = goal.repeat(n, 1)
        z = self.encoder(rows)
        return {p: z[p].reshape(n, m, -1) for p in self.part_names}


class PriorMixture(nn.Module):
    """Gates and residuals of every part over ``[proprioception, history, task]`` (normalised)."""

    def __init__(self, part_names: list[str], num_branches: int, task_dim: int, latent_dim: int = 64,
                 hidden: list[int] | tuple[int, ...] = (256, 256), residual_init_scale: float = 0.0, use_prior: bool = True):
        super().__init__()
        self.part_names, self.num_branches, self.latent_dim = list(part_names), num_branches, latent_dim
        self.use_prior = bool(use_prior)
        self.input_dim = PROPRIO_DIM + NUM_DOFS + task_dim
        self.norm = RunningNorm(self.input_dim)
        # The no-prior ablation has no gates at all (nothing of the mixture is left to learn but the residuals).
        self.gates = nn.ModuleDict({p: mlp([self.input_dim, *hidden, num_branches]) for p in self.part_names} if use_prior else {})
        self.residuals = nn.ModuleDict({p: mlp([self.input_dim, *hidden, latent_dim]) for p in self.part_names})
        with torch.no_grad():
            for net in self.residuals.values():
                last = [mod for mod in net.modules() if isinstance(mod, nn.Linear)][-1]
                last.weight.mul_(residual_init_scale)
                last.bias.zero_()

    def _input(self, obs: Mapping[str, Tensor]) -> Tensor:
        return torch.cat([obs["proprioception"], obs["history"], obs["task"]], dim=-1)

    @torch.no_grad()
    def update_normalizers(self, obs: Mapping[str, Tensor]) -> None:
        self.norm.update(self._input(obs))

    def weights(self, obs: Mapping[str, Tensor]) -> dict[str, Tensor]:
        """{part: alpha (N, M)}; empty without the prior."""
        x = self.norm(self._input(obs))
        return {p: torch.softmax(self.gates[p](x), dim=-1) for p in self.gates}

    def forward(self, obs: Mapping[str, Tensor], candidates: Mapping[str, Tensor] | None) -> tuple[dict[str, Tensor], dict[str, Tensor]]:
        """``candidates``: {part: (N, M, latent)} -> ({part: z_hat (N, latent)}, {part: alpha (N, M)}). Without the prior
        (``use_prior=False``) ``candidates`` are ignored (None is fine), ``z_hat = R_p`` and alpha is empty."""
        x = self.norm(self._input(obs))
        z, alpha = {}, {}
        if not self.use_prior:
            return {p: self.residuals[p](x) for p in self.part_names}, alpha
        for p in self.part_names:
            alpha[p] = torch.softmax(self.gates[p](x), dim=-1)
            z[p] = (alpha[p].unsqueeze(-1) * candidates[p]).sum(1) + self.residuals[p](x)
        return z, alpha


class LanguageGuidedPolicy(nn.Module):
    """Frozen prior and decoder, trainable mixture. ``forward(obs) -> (z_hat, z_hat)``; ``decode(obs, z) -> PD targets``."""

    def __init__(self, prior: LanguagePrior, mixture: PriorMixture, decoder):
        super().__init__()
        if list(decoder.part_names) != prior.part_names or decoder.config.latent_dim != prior.latent_dim:
            raise ValueError(f"the prior's parts {prior.part_names} x {prior.latent_dim} do not match the decoder's "
                             f"{list(decoder.part_names)} x {decoder.config.latent_dim}")
        self.prior, self.mixture, self.decoder = prior, mixture, decoder
        self.decoder.eval()
        self.decoder.requires_grad_(False)
        self.part_names = prior.part_names
        self.num_parts = len(self.part_names)
        self.latent_dim = prior.latent_dim

    def train(self, mode: bool = True):  # only the mixture changes mode; prior and decoder stay in eval
        self.training = mode
        self.mixture.train(mode)
        return self

    @property
    def candidates_dim(self) -> int:
        """Width of :meth:`prior_candidates` (parts * M * latent); 0 without the prior."""
        return self.num_parts * self.prior.num_branches * self.latent_dim if self.mixture.use_prior else 0

    def prior_candidates(self, obs: Mapping[str, Tensor]) -> Tensor | None:
        """The frozen prior's candidates, flat ``(N, parts * M * latent)`` (parts in order); None without the prior.
        Frozen, so a rollout computes them once and PPO's update takes them back (:meth:`forward`)."""
        if not self.mixture.use_prior:
            return None
        z = self.prior(obs)
        return torch.cat([z[p].flatten(1) for p in self.part_names], dim=-1)

    def latents(self, obs: Mapping[str, Tensor], prior_candidates: Tensor | None = None) -> tuple[Tensor, dict[str, Tensor]]:
        """``prior_candidates``: what :meth:`prior_candidates` gave for these rows (None: evaluate the prior here)."""
        candidates = None
        if self.mixture.use_prior:
            flat = self.prior_candidates(obs) if prior_candidates is None else prior_candidates
            parts = flat.reshape(flat.shape[0], self.num_parts, self.prior.num_branches, self.latent_dim)
            candidates = {p: parts[:, i] for i, p in enumerate(self.part_names)}
        z, alpha = self.mixture(obs, candidates)
        return torch.cat([z[p] for p in self.part_names], dim=-1), alpha

    def forward(self, obs: Mapping[str, Tensor], prior_candidates: Tensor | None = None) -> tuple[Tensor, Tensor]:
        z, _ = self.latents(obs, prior_candidates)
        return z, z

    @torch.no_grad()
    def decode(self, obs: Mapping[str, Tensor], z: Tensor) -> Tensor:
        parts = z.reshape(z.shape[0], self.num_parts, self.latent_dim)
        return self.decoder(obs["proprioception"], {p: parts[:, i] for i, p in enumerate(self.part_names)})

    def act(self, obs: Mapping[str, Tensor]) -> tuple[Tensor, Tensor]:
        """Deterministic: ``(PD targets, z_hat)`` (evaluation, the executor)."""
        with torch.no_grad():
            z, _ = self.latents(obs)
            return self.decode(obs, z), z

    def update_normalizers(self, obs: Mapping[str, Tensor]) -> None:
        self.mixture.update_normalizers(obs)
