"""Stage 4, path follow: language-guided composition trained with PPO in latent space (paper §F^tsk*, Algorithm 1).

The frozen text-to-motion prior (``skill_library/text_to_motion``) is evaluated for the paper's three
path-follow prompts per part (:data:`~skill_library.language_prior.PATH_FOLLOW_PROMPTS`); a gate per
part mixes the candidates, a residual per part adds a task-conditioned correction
(:class:`~skill_library.language_prior.LanguageGuidedPolicy`); the frozen shared decoder turns the
latent into PD targets. Only the gates, the residuals (Adam ``policy_lr``) and the critic
(``critic_lr``) learn.

Exploration is on the latent (:class:`LatentPPO`): ``z ~ N(z_hat, sigma^2)``, the PPO "action" stored
and scored is ``z`` (128 values), the env receives ``D(s, z)``. The latent log std is annealed
linearly from ``log_std_start`` (-2.5) to ``log_std_end`` (-3.0) between iterations
``anneal_start`` (500) and ``anneal_end`` (1000). The regularisers are stage 4's: ``L_lmp``
(:class:`~training.algorithms.regularisers.LatentBound`, 10.0, bound 0.1) and ``L_smooth``
(:class:`~training.algorithms.regularisers.LatentSmooth`, 0.1), on ``z_hat``. Rollouts of 32, 4 epochs.
"""

from __future__ import annotations

import dataclasses
from dataclasses import asdict, dataclass, field
from pathlib import Path

import torch

from hetskills_runtime.config import load_yaml_config
from hetskills_runtime.env.batched import EnvConfig
from skill_library.language_prior import PATH_FOLLOW_PROMPTS, LanguageGuidedPolicy, LanguagePrior, PriorMixture
from skill_library.path_follow.task import PathFollowTaskConfig, make_path_follow_env
from skill_library.text_to_motion.encoder import TextToMotionEncoder, TextToMotionEncoderConfig

from ..algorithms.ppo import PPO, PPOConfig, gaussian_log_prob
from ..algorithms.regularisers import LatentBound, LatentSmooth
from ..critic import Critic
from ..runner import OnPolicyRunner, RunnerConfig, rank_world
from .text_to_motion import TextToMotionStage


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
class PathFollowModelConfig:
    prompts_arm: list[str] = field(default_factory=lambda: list(PATH_FOLLOW_PROMPTS))
    prompts_body: list[str] = field(default_factory=lambda: list(PATH_FOLLOW_PROMPTS))
    hidden: list[int] = field(default_factory=lambda: [256, 256])  # gate and residual MLPs
    critic_hidden: list[int] = field(default_factory=lambda: [512, 256])


@dataclass
class PathFollowTrainConfig:
    seed: int = 0
    skills: str = ""  # folder with the frozen shared_decoder and text_to_motion checkpoints; empty = the registry's root
    env: EnvConfig = field(default_factory=lambda: EnvConfig(num_envs=64, max_episode_seconds=12.0))
    task: PathFollowTaskConfig = field(default_factory=PathFollowTaskConfig)
    model: PathFollowModelConfig = field(default_factory=PathFollowModelConfig)
    exploration: LatentExplorationConfig = field(default_factory=LatentExplorationConfig)
    algorithm: PPOConfig = field(default_factory=lambda: PPOConfig(steps_per_env=32, epochs=4, policy_lr=1e-4, critic_lr=1e-4,
                                                                   action_log_std=-2.5))
    runner: RunnerConfig = field(default_factory=lambda: RunnerConfig(out="runs/path_follow"))


def load_path_follow_config(path: str | Path | None, overrides: dict | None = None) -> PathFollowTrainConfig:
    return load_yaml_config(PathFollowTrainConfig, path, overrides)


class LatentPPO(PPO):
    """PPO whose Gaussian is on the policy's mean latent ``z_hat`` (``policy(obs) -> (z_hat, z_hat)``); the env
    gets ``policy.decode(obs, z)``. The log std follows :func:`latent_log_std` of the iterations done."""

    def __init__(self, *args, exploration: LatentExplorationConfig, **kwargs):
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
        z_hat, _ = self.policy(obs)
        z = z_hat + self.std * torch.randn(z_hat.shape, generator=self.generator)
        log_prob = gaussian_log_prob(z, z_hat, self.cfg.action_log_std)
        value = self.critic(obs)
        prev_z = torch.where(self.has_prev[:, None] > 0, self.prev_z, z_hat)
        self._pending = (obs, z, log_prob, value, z_hat, prev_z)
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
    a, b = encode(list(arm)).float(), encode(list(body)).float()
    return torch.stack([a if p == "arm" else b for p in part_names])


class PathFollowStage:
    """The path-follow env, the language-guided policy over the frozen prior and decoder, the critic, latent PPO, the runner.

    ``prior`` (a TextToMotionEncoder) and ``encode`` (``list[str] -> (n, text_dim)``) replace the
    ``text_to_motion`` checkpoint and the frozen text encoder (tests: untrained tiny networks, fake embeddings).
    """

    def __init__(self, cfg: PathFollowTrainConfig, prior: TextToMotionEncoder | None = None, encode=None):
        from hetskills_runtime.skills import load_decoder

        self.cfg, (rank, world) = cfg, rank_world()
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
        self.env = make_path_follow_env(cfg.env, cfg.task, seed=cfg.seed + 1000 * rank)
        sizes = self.env.observation_sizes
        mixture = PriorMixture(language.part_names, language.num_branches, sizes["task"], language.latent_dim, cfg.model.hidden)
        self.policy = LanguageGuidedPolicy(language, mixture, decoder)
        self.critic = Critic(sum(sizes.values()), cfg.model.critic_hidden)
        self.generator = torch.Generator().manual_seed(cfg.seed + 17 * rank)
        ex = cfg.exploration
        regularisers = [LatentBound(ex.lambda_bound, ex.bound), LatentSmooth(ex.lambda_smooth)]
        latent_dim = self.policy.num_parts * self.policy.latent_dim
        self.ppo = LatentPPO(self.policy, self.critic, cfg.algorithm, cfg.env.num_envs, sizes, latent_dim, latent_dim, self.generator,
                             world=world, regularisers=regularisers, after_update=self._update_normalizers, exploration=ex)
        # Only the gates and residuals learn: the policy optimiser holds the mixture's parameters alone.
        self.ppo.policy_opt = torch.optim.Adam(self.policy.mixture.parameters(), lr=cfg.algorithm.policy_lr)
        self.runner = OnPolicyRunner(self.env, self.ppo, cfg.runner, {**asdict(cfg), "decoder_fingerprint": self.decoder_fingerprint},
                                     self.generator, check_resume=self._check_decoder)

    _check_decoder = TextToMotionStage._check_decoder  # a checkpoint of another shared decoder is refused

    def _update_normalizers(self, batch) -> None:
        self.policy.update_normalizers(batch)  # the mixture's; the prior's and the decoder's stay frozen
        self.critic.update_normalizer(batch)

    def train(self, iterations: int | None = None, log=None) -> dict:
        self.runner.resume()
        return self.runner.learn(iterations, log)

    def encoder(self):
        """The skill's encoder (:class:`~skill_library.path_follow.encoder.PathFollowEncoder`) holding this policy's
        prior (t2m weights and prompt embeddings) and mixture."""
        from skill_library.path_follow.encoder import PathFollowEncoder, PathFollowEncoderConfig

        prior = self.policy.prior
        cfg = PathFollowEncoderConfig(prior.encoder.config, prior.num_branches, 2 * self.cfg.task.future_points,
                                      list(self.cfg.model.hidden))
        encoder = PathFollowEncoder(cfg)
        encoder.prior.load_state_dict(prior.state_dict())
        encoder.mixture.load_state_dict(self.policy.mixture.state_dict())
        return encoder.eval()

    def export(self, root: str | Path) -> None:
        """``<root>/path_follow.{safetensors,json}`` (the last iterate), recording the shared decoder's fingerprint."""
        from hetskills_runtime.skills import save_module

        runner = self.runner
        training = {"iterations": runner.iteration, "samples": runner.samples, "wall_time_s": round(runner.wall_time, 1),
                    "algorithm": "latent_ppo", "prompts": {"arm": self.cfg.model.prompts_arm, "body": self.cfg.model.prompts_body},
                    "config": asdict(self.cfg)}
        encoder = self.encoder()
        save_module(Path(root) / "path_follow", encoder, {
            "name": "path_follow", "kind": "skill", "condition": encoder.condition, "config": encoder.config.to_dict(),
            "decoder_fingerprint": self.decoder_fingerprint, "training": training})
