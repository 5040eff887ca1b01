"""Stage 4, the machinery every downstream task shares: language-guided composition trained with PPO in latent space
(paper §F^tsk*, Algorithm 1).

The frozen text-to-motion prior (``skill_library/text_to_motion``) is evaluated for M prompts per part
(:func:`prompt_tensor`); a gate per part mixes the candidates, a residual per part adds a task-conditioned
correction (:class:`~skill_library.language_prior.LanguageGuidedPolicy`); the frozen shared decoder turns the
latent into PD targets. Only the gates, the residuals (Adam ``policy_lr``) and the critic (``critic_lr``) learn.

Exploration is on the latent (:class:`LatentPPO`): ``z ~ N(z_hat, sigma^2)``, the PPO "action" stored
and scored is ``z`` (128 values), the env receives ``D(s, z)``. The latent log std is annealed
linearly from ``log_std_start`` (-2.5) to ``log_std_end`` (-3.0) between iterations
``anneal_start`` (500) and ``anneal_end`` (1000). The regularisers are stage 4's: ``L_lmp``
(:class:`~training.algorithms.regularisers.LatentBound`, 10.0, bound 0.1) and ``L_smooth``
(:class:`~training.algorithms.regularisers.LatentSmooth`, 0.1), on ``z_hat``.

How a new task plugs in
-----------------------
1. Its train config: a dataclass with the fields ``seed``, ``skills`` (the folder of the frozen
   ``shared_decoder`` and ``text_to_motion`` checkpoints; empty = the registry's root), ``env``
   (:class:`~hetskills_runtime.env.batched.EnvConfig`), ``task`` (the task's config; it must have
   ``history_window`` / ``history_frames``, the prior's ``H_t``), ``model`` (:class:`DownstreamModelConfig`
   or a subclass with the task's prompts as defaults), ``exploration`` (:class:`LatentExplorationConfig`),
   ``algorithm`` (:class:`~training.algorithms.ppo.PPOConfig`) and ``runner``
   (:class:`~training.runner.RunnerConfig`); loaded with ``hetskills_runtime.config.load_yaml_config``.
2. Its stage: subclass :class:`DownstreamStage`, set ``skill_name`` (the exported checkpoint's name) and
   ``encoder_class`` (a :class:`~skill_library.language_guided.LanguageGuidedEncoder` subclass naming the
   skill's ``condition``), and implement ``make_env(self, cfg)`` returning the task's
   :class:`~hetskills_runtime.env.batched.BatchedEnv` (seed it with ``self.env_seed``). The env's ``task``
   group is the mixture's task input; its size becomes the exported encoder's ``task_dim``.
   ``model.use_prior: false`` is the no-prior ablation (z = residual only; see :class:`DownstreamModelConfig`).
   ``manifest_extra()`` adds keys to the exported manifest and ``encoder_extra()`` fields to the exported
   encoder's config (strike: its ``style``).
3. ``stage.train(iterations)`` resumes from ``runner.out`` and trains; ``stage.export(root)`` writes
   ``<root>/<skill_name>.{safetensors,json}``. ``prior=`` / ``encode=`` replace the ``text_to_motion``
   checkpoint and the frozen text encoder (tests: tiny untrained networks, fake embeddings).
"""

from __future__ import annotations

import dataclasses
from dataclasses import asdict, dataclass, field
from pathlib import Path

import torch

from skill_library.language_guided import LanguageGuidedEncoder
from skill_library.language_prior import LanguageGuidedPolicy, LanguagePrior, PriorMixture
from skill_library.text_to_motion.encoder import TextToMotionEncoder, TextToMotionEncoderConfig

from ..algorithms.ppo import PPO, gaussian_log_prob
from ..algorithms.regularisers import LatentBound, LatentSmooth
from ..critic import Critic
from ..runner import OnPolicyRunner, rank_world
from .text_to_motion import TextToMotionStage
from .steering import warm_start_gates

__all__ = ["LatentExplorationConfig", "latent_log_std", "DownstreamModelConfig", "LatentPPO", "load_prior_encoder",
           "prompt_tensor", "DownstreamStage"]


@dataclass
class LatentExplorationConfig:
    log_std_start: float = -2.5
    log_std_end: float = -3.0
    anneal_start: int = 500  # iterations
    anneal_end: int = 1000
    bound: float = 0.1
    lambda_bound: float = 10.0
    lambda_smooth: float = 0.1


def latent_log_std(cfg: LatentExplorationConfig, iteration: int) -> float:
    if iteration <= cfg.anneal_start:
        return cfg.log_std_start
    if iteration >= cfg.anneal_end:
        return cfg.log_std_end
    u = (iteration - cfg.anneal_start) / (cfg.anneal_end - cfg.anneal_start)
    return cfg.log_std_start + u * (cfg.log_std_end - cfg.log_std_start)


@dataclass
class DownstreamModelConfig:
    prompts_arm: list[str] = field(default_factory=list)  # M prompts for the arm part
    prompts_body: list[str] = field(default_factory=list)  # M prompts for the other parts
    hidden: list[int] = field(default_factory=lambda: [256, 256])  # gate and residual MLPs
    critic_hidden: list[int] = field(default_factory=lambda: [512, 256])
    # False: the no-prior ablation (z = R_p alone: no gates, the prior never evaluated; same residual sizes and PPO).
    # The exported encoder's config and the manifest record it.
    use_prior: bool = True


class LatentPPO(PPO):
    """PPO whose Gaussian is on the policy's mean latent ``z_hat`` (``policy(obs) -> (z_hat, z_hat)``); the env
    gets ``policy.decode(obs, z)``. The log std follows :func:`latent_log_std` of the iterations done."""

    def __init__(self, *args, exploration: LatentExplorationConfig, **kwargs):
        width = (args[0] if args else kwargs["policy"]).candidates_dim
        if width:  # the frozen prior's candidates: computed once per rollout step, reused by every minibatch
            kwargs["policy_inputs"] = {"prior_candidates": width}
        super().__init__(*args, **kwargs)
        self.cfg = dataclasses.replace(self.cfg)  # its log std moves; the caller's config stays as given
        self.exploration = exploration
        self.iterations_done = 0
        self._set_log_std()

    def _set_log_std(self) -> None:
        self.cfg.action_log_std = latent_log_std(self.exploration, self.iterations_done)
        self.std = float(torch.exp(torch.tensor(self.cfg.action_log_std)))

    @torch.no_grad()
    def act(self, obs):
        candidates = self.policy.prior_candidates(obs)
        z_hat, _ = self.policy(obs, candidates)
        z = z_hat + self.std * torch.randn(z_hat.shape, generator=self.generator)
        log_prob = gaussian_log_prob(z, z_hat, self.cfg.action_log_std)
        value = self.critic(obs)
        prev_z = torch.where(self.has_prev[:, None] > 0, self.prev_z, z_hat)
        inputs = {} if candidates is None else {"prior_candidates": candidates}
        self._pending = (obs, z, log_prob, value, z_hat, prev_z, inputs)
        return self.policy.decode(obs, z)

    def update(self) -> dict[str, float]:
        stats = super().update()  # scored with the std the rollout was collected with
        stats["latent_log_std"] = self.cfg.action_log_std
        self.iterations_done += 1
        self._set_log_std()
        return stats

    def state_dict(self, optimizers: bool = True) -> dict:
        # Only the trainable part: the prior and the decoder are frozen and come from their checkpoints.
        state = {"policy": self.policy.mixture.state_dict(), "critic": self.critic.state_dict(),
                 "latent_iterations": self.iterations_done}
        if optimizers:
            state.update(policy_opt=self.policy_opt.state_dict(), critic_opt=self.critic_opt.state_dict())
        return state

    def load_state_dict(self, state: dict) -> None:
        self.policy.mixture.load_state_dict(state["policy"])
        self.critic.load_state_dict(state["critic"])
        if "policy_opt" in state:
            self.policy_opt.load_state_dict(state["policy_opt"])
            self.critic_opt.load_state_dict(state["critic_opt"])
            for group in self.policy_opt.param_groups:
                group["lr"] = self.cfg.policy_lr
            for group in self.critic_opt.param_groups:
                group["lr"] = self.cfg.critic_lr
        self.iterations_done = int(state.get("latent_iterations", 0))
        self._set_log_std()


def load_prior_encoder(root: str | Path | None) -> tuple[TextToMotionEncoder, dict]:
    """The trained text-to-motion encoder from ``<root>/text_to_motion`` (frozen)."""
    from hetskills_runtime.skills.checkpoints import load_module
    from hetskills_runtime.skills.registry import _root

    encoder, manifest = load_module(_root(root) / "text_to_motion",
                                    lambda m: TextToMotionEncoder(TextToMotionEncoderConfig(**m["config"])))
    encoder.eval().requires_grad_(False)
    return encoder, manifest


def prompt_tensor(encode, arm: list[str], body: list[str], part_names: list[str]) -> torch.Tensor:
    """(parts, M, text_dim): the arm prompts for the arm part, the body prompts for the others."""
    if len(arm) != len(body):
        raise ValueError(f"the arm and body prompt sets must have the same size M, got {len(arm)} and {len(body)}")
    if not arm:
        raise ValueError("a downstream task needs at least one prompt per part (model.prompts_arm / prompts_body)")
    a, b = encode(list(arm)).float(), encode(list(body)).float()
    return torch.stack([a if p == "arm" else b for p in part_names])


class DownstreamStage:
    """A downstream task's env, the language-guided policy over the frozen prior and decoder, the critic, latent PPO, the runner.

    Subclasses set ``skill_name`` and ``encoder_class`` and implement :meth:`make_env` (see the module docstring).
    ``prior`` (a TextToMotionEncoder) and ``encode`` (``list[str] -> (n, text_dim)``) replace the
    ``text_to_motion`` checkpoint and the frozen text encoder (tests: untrained tiny networks, fake embeddings).

    Attributes after construction: ``cfg``, ``env``, ``policy`` (:class:`LanguageGuidedPolicy`), ``critic``,
    ``ppo`` (:class:`LatentPPO`), ``runner``, ``generator``, ``decoder_fingerprint``, ``rank``, ``env_seed``.
    """

    skill_name: str = ""
    encoder_class: type[LanguageGuidedEncoder] = LanguageGuidedEncoder

    def make_env(self, cfg):
        """The task's BatchedEnv for the train config ``cfg`` (seeded with ``self.env_seed``)."""
        raise NotImplementedError(f"{type(self).__name__} must implement make_env(cfg)")

    def manifest_extra(self) -> dict:
        """Extra keys of the exported manifest (beside name, kind, condition, config, decoder_fingerprint, training)."""
        return {}

    def encoder_extra(self) -> dict:
        """Extra fields of the exported encoder's config (``encoder_class.config_class``), e.g. strike's ``style``."""
        return {}

    def __init__(self, cfg, prior: TextToMotionEncoder | None = None, encode=None):
        from hetskills_runtime.skills import load_decoder

        if not self.skill_name:
            raise TypeError(f"{type(self).__name__} must set skill_name")
        self.cfg, (rank, world) = cfg, rank_world()
        self.rank, self.env_seed = rank, cfg.seed + 1000 * rank
        if cfg.runner.torch_threads > 0:
            torch.set_num_threads(cfg.runner.torch_threads)
        torch.manual_seed(cfg.seed)
        decoder, decoder_manifest = load_decoder(cfg.skills or None, frozen=True)
        self.decoder_fingerprint = decoder_manifest["fingerprint"]
        if prior is None:
            prior, manifest = load_prior_encoder(cfg.skills or None)
            if manifest.get("decoder_fingerprint") not in (None, self.decoder_fingerprint):
                raise ValueError("the text_to_motion checkpoint was trained with another shared decoder")
        pc = prior.config
        if (cfg.task.history_window, cfg.task.history_frames) != (pc.history_window, pc.history_frames):
            raise ValueError("task.history_window/history_frames must match the prior's (the history it reads)")
        if encode is None:
            from skill_library.text_to_motion.skill import text_encoder

            def encode(sentences):
                return text_encoder().encode(sentences)

        prompts = prompt_tensor(encode, cfg.model.prompts_arm, cfg.model.prompts_body, list(prior.part_names))
        language = LanguagePrior(prior, prompts)
        self.env = self.make_env(cfg)
        sizes = self.env.observation_sizes
        self.task_dim = sizes["task"]
        mixture = PriorMixture(language.part_names, language.num_branches, self.task_dim, language.latent_dim, cfg.model.hidden,
                               use_prior=cfg.model.use_prior)
        self.policy = LanguageGuidedPolicy(language, mixture, decoder)
        self.critic = Critic(sum(sizes.values()), cfg.model.critic_hidden)
        self.generator = torch.Generator().manual_seed(cfg.seed + 17 * rank)
        ex = cfg.exploration
        regularisers = [LatentBound(ex.lambda_bound, ex.bound), LatentSmooth(ex.lambda_smooth)]
        latent_dim = self.policy.num_parts * self.policy.latent_dim
        self.ppo = LatentPPO(self.policy, self.critic, cfg.algorithm, cfg.env.num_envs, sizes, latent_dim, latent_dim, self.generator,
                             world=world, regularisers=regularisers, after_update=self._update_normalizers, exploration=ex)
        # Only the gates and residuals learn: the policy optimiser holds the mixture's parameters alone (no gates without the prior).
        self.ppo.policy_opt = torch.optim.Adam(self.policy.mixture.parameters(), lr=cfg.algorithm.policy_lr)
        self.runner = OnPolicyRunner(self.env, self.ppo, cfg.runner, {**asdict(cfg), "decoder_fingerprint": self.decoder_fingerprint},
                                     self.generator, check_resume=self._check_decoder)

    _check_decoder = TextToMotionStage._check_decoder  # a checkpoint of another shared decoder is refused

    def _update_normalizers(self, batch) -> None:
        self.policy.update_normalizers(batch)  # the mixture's; the prior's and the decoder's stay frozen
        self.critic.update_normalizer(batch)

    def train(self, iterations: int | None = None, log=None) -> dict:
        """Resumes the run, or on a fresh one warm-starts the gates first if the config's ``steering.env_steps`` > 0."""
        resumed = self.runner.resume()
        warm = getattr(self.cfg, "steering", None)
        if not resumed and warm is not None and warm.env_steps > 0:
            self.runner.samples += warm_start_gates(self, warm, log)
        return self.runner.learn(iterations, log)

    def encoder(self) -> LanguageGuidedEncoder:
        """The skill's encoder (``encoder_class``) holding this policy's prior (t2m weights and prompt embeddings) and mixture."""
        prior, cls = self.policy.prior, self.encoder_class
        cfg = cls.config_class(prior=prior.encoder.config, num_branches=prior.num_branches, task_dim=self.task_dim,
                               hidden=list(self.cfg.model.hidden), use_prior=self.cfg.model.use_prior, **self.encoder_extra())
        encoder = cls(cfg)
        encoder.prior.load_state_dict(prior.state_dict())
        encoder.mixture.load_state_dict(self.policy.mixture.state_dict())
        return encoder.eval()

    def export(self, root: str | Path) -> None:
        """``<root>/<skill_name>.{safetensors,json}`` (the last iterate), recording the shared decoder's fingerprint."""
        from hetskills_runtime.skills import save_module

        runner = self.runner
        training = {"iterations": runner.iteration, "samples": runner.samples, "wall_time_s": round(runner.wall_time, 1),
                    "algorithm": "latent_ppo", "use_prior": self.cfg.model.use_prior,
                    "prompts": {"arm": self.cfg.model.prompts_arm, "body": self.cfg.model.prompts_body},
                    "config": asdict(self.cfg)}
        encoder = self.encoder()
        save_module(Path(root) / self.skill_name, encoder, {
            "name": self.skill_name, "kind": "skill", "condition": encoder.condition, "config": encoder.config.to_dict(),
            "decoder_fingerprint": self.decoder_fingerprint, "training": training,
            **({} if self.cfg.model.use_prior else {"ablation": "no_prior"}), **self.manifest_extra()})
