"""Stage 1: the part-wise tracking skill and the shared decoder, trained with PPO.

The runner loop (rsl_rl style)::

    for iteration:
        for step in range(T): act -> task.step -> store
        GAE -> PPO epochs -> log -> checkpoint

Runs on one process or under ``torchrun --nproc_per_node N`` (gloo on CPU, nccl on GPU):
each rank steps its own environments (seed + rank), gradients are averaged by DDP and
normalizer statistics are summed over ranks, so all replicas stay identical. The
checkpoint (``<out>/checkpoint.pt``, written atomically every few minutes and at the end)
holds everything needed to resume; ``export`` writes the safetensors skill files.
"""

from __future__ import annotations

import copy
import json
import os
import platform
import signal
import threading
import time
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field
from pathlib import Path

import torch
import torch.distributed as dist
from torch import Tensor, nn
from torch.nn.parallel import DistributedDataParallel

from hetskills_runtime.character.skeleton import NUM_DOFS
from hetskills_runtime.constants import TERMINATION_DISTANCE
from hetskills_runtime.decoder import DecoderConfig, SharedDecoder, mlp
from hetskills_runtime.motion.build import portable_path
from hetskills_runtime.motion.library import MotionLibrary
from hetskills_runtime.normalizer import RunningNorm
from hetskills_runtime.sim.model import SimConfig
from hetskills_runtime.sim.observations import GOAL_FRAME_DIM, PROPRIO_DIM
from hetskills_runtime.sim.tasks.tracking import TrackingConfig, TrackingTask
from hetskills_runtime.sim.tasks.tracking_rewards import TrackingRewardConfig
from skill_library.tracking import TrackingEncoder, TrackingEncoderConfig

from .config import from_dict
from .ppo import PPOConfig, RolloutStorage, gaussian_log_prob, ppo_update


class TrackingPolicy(nn.Module):
    """Encoder + shared decoder: flat observation -> (mean PD targets, concatenated latents)."""

    def __init__(self, encoder: TrackingEncoder, decoder: SharedDecoder):
        super().__init__()
        self.encoder, self.decoder = encoder, decoder
        self.num_parts = len(decoder.part_names)
        self.goal_dim = encoder.config.future_frames * GOAL_FRAME_DIM

    def split(self, obs: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        return obs[:, :PROPRIO_DIM], obs[:, PROPRIO_DIM : PROPRIO_DIM + self.goal_dim], obs[:, PROPRIO_DIM + self.goal_dim :]

    def forward(self, obs: Tensor) -> tuple[Tensor, Tensor]:
        proprio, goal, prev = self.split(obs)
        latents = self.encoder(proprio, goal, prev)
        action = self.decoder(proprio, latents)
        return action, torch.cat([latents[p] for p in self.decoder.part_names], dim=-1)

    def update_normalizers(self, obs: Tensor) -> None:
        self.decoder.proprio_norm.update(obs[:, :PROPRIO_DIM])
        self.encoder.input_norm.update(obs)


class Critic(nn.Module):
    def __init__(self, obs_dim: int, hidden: list[int]):
        super().__init__()
        self.norm = RunningNorm(obs_dim)
        self.net = mlp([obs_dim, *hidden, 1])

    def forward(self, obs: Tensor) -> Tensor:
        return self.net(self.norm(obs)).squeeze(-1)


@dataclass
class TrackingTrainConfig:
    library: str = ""  # library folder; empty = the default library
    split: str = "train"
    # Clips whose tags.content is listed are left out (e.g. lie_down: the furniture they lie on is not fitted).
    exclude_content: list[str] = field(default_factory=list)
    num_envs: int = 64
    iterations: int = 1000
    checkpoint_minutes: float = 5.0
    out: str = "runs/tracking"
    # Committed resume point used when <out>/checkpoint.pt does not exist yet (weights, critic,
    # sampler and counters; no optimiser moments, so Adam restarts).
    resume_from: str = ""
    # A fine-tune's starting point, used when neither <out>/checkpoint.pt nor resume_from exists yet
    # (e.g. stage 1's resume point for the broad-library fine-tune): the same kind of file.
    init_from: str = ""
    seed: int = 0
    backend: str = "mujoco"
    device: str = "cpu"
    # Intra-op threads of torch while collecting: the simulator's own pool has the cores then,
    # and two torch threads competing with it made steps ~10x slower than one (measured, 2 cores).
    torch_threads: int = 1  # 0 = torch's default
    # Threads of the PPO update, when the simulator is idle (0: torch_threads). Two made the
    # update 1.85x faster on the 2-core machine, alone on it; give each rank its share under torchrun.
    update_threads: int = 0
    critic_hidden: list[int] = field(default_factory=lambda: [512, 256])
    decoder: DecoderConfig = field(default_factory=DecoderConfig)
    encoder: TrackingEncoderConfig = field(default_factory=TrackingEncoderConfig)
    ppo: PPOConfig = field(default_factory=lambda: PPOConfig(policy_lr=5e-5, critic_lr=3e-4))
    sim: SimConfig = field(default_factory=SimConfig)
    reward: TrackingRewardConfig = field(default_factory=TrackingRewardConfig)
    rsi_probability: float = 0.8
    termination_distance: float = TERMINATION_DISTANCE
    max_episode_seconds: float = 10.0
    # Warm start (before PPO, on a fresh run): regress the policy onto the kinematic
    # "expert" action = the next reference frame's hinge angles, on states visited by it.
    warmstart_env_steps: int = 0
    warmstart_epochs: int = 20
    # Polyak average of the policy's weights, stepped after every iteration (0: off); it spans
    # about 1 / (1 - decay) iterations. `--export DIR --weights average` ships it instead of the
    # last iterate, whose deterministic train success moved by a few clips between stops.
    policy_average_decay: float = 0.0


@contextmanager
def _torch_threads(count: int):
    """Runs the block with ``count`` torch intra-op threads (0: unchanged)."""
    before = torch.get_num_threads()
    if count > 0:
        torch.set_num_threads(count)
    try:
        yield
    finally:
        torch.set_num_threads(before)


def _rank_world() -> tuple[int, int]:
    if dist.is_available() and dist.is_initialized():
        return dist.get_rank(), dist.get_world_size()
    return 0, 1


def init_distributed() -> None:
    """Under torchrun (WORLD_SIZE set): join the process group (nccl on GPU, gloo otherwise)."""
    if int(os.environ.get("WORLD_SIZE", "1")) > 1 and not dist.is_initialized():
        dist.init_process_group("nccl" if torch.cuda.is_available() else "gloo")


class TrackingTrainer:
    def __init__(self, cfg: TrackingTrainConfig, library: MotionLibrary | None = None):
        self.cfg = cfg
        self.rank, self.world = _rank_world()
        self.stop_requested = False  # set by request_stop (a signal while training)
        if cfg.torch_threads > 0:
            torch.set_num_threads(cfg.torch_threads)
        torch.manual_seed(cfg.seed)  # identical initial weights on every rank
        for key in ("num_parts", "latent_dim"):
            if getattr(cfg.encoder, key) != getattr(cfg.decoder, key):
                raise ValueError(f"encoder.{key} ({getattr(cfg.encoder, key)}) != decoder.{key} ({getattr(cfg.decoder, key)}); set both")
        if library is None:
            from hetskills_runtime.motion.build import default_library_dir

            library = MotionLibrary(
                cfg.library or default_library_dir(), split=cfg.split, contact_window=cfg.reward.contact_window, exclude_content=cfg.exclude_content
            )
        self.library = library
        task_cfg = TrackingConfig(
            num_envs=cfg.num_envs, backend=cfg.backend, future_frames=cfg.encoder.future_frames, rsi_probability=cfg.rsi_probability,
            termination_distance=cfg.termination_distance, max_episode_seconds=cfg.max_episode_seconds, sim=cfg.sim,
            reward=cfg.reward, seed=cfg.seed + 1000 * self.rank,
        )
        self.task = TrackingTask(library, task_cfg)
        self.policy = TrackingPolicy(TrackingEncoder(cfg.encoder), SharedDecoder(cfg.decoder))
        self.critic = Critic(self.task.obs_dim, cfg.critic_hidden)
        if not 0.0 <= cfg.policy_average_decay < 1.0:
            raise ValueError(f"policy_average_decay must be in [0, 1), got {cfg.policy_average_decay}")
        self.policy_average = copy.deepcopy(self.policy).requires_grad_(False) if cfg.policy_average_decay > 0 else None
        self.policy_ddp = DistributedDataParallel(self.policy) if self.world > 1 else self.policy
        self.critic_ddp = DistributedDataParallel(self.critic) if self.world > 1 else self.critic
        if self.world > 1:
            self.policy_ddp.num_parts = self.policy.num_parts
        self.policy_opt = torch.optim.Adam(self.policy.parameters(), lr=cfg.ppo.policy_lr)
        self.critic_opt = torch.optim.Adam(self.critic.parameters(), lr=cfg.ppo.critic_lr)
        latent_total = cfg.decoder.num_parts * cfg.decoder.latent_dim
        self.storage = RolloutStorage(cfg.ppo.steps_per_env, cfg.num_envs, self.task.obs_dim, NUM_DOFS, latent_total)
        self.generator = torch.Generator().manual_seed(cfg.seed + 17 * self.rank)
        self.iteration = 0
        self.average_iterations = 0  # iterations folded into policy_average
        self.samples = 0
        self.wall_time = 0.0
        self.out = Path(cfg.out)
        self.episode_stats = {"episodes": 0, "failures": 0, "reward": 0.0, "length": 0.0}

    # -- checkpoints -------------------------------------------------------------------
    @property
    def checkpoint_path(self) -> Path:
        return self.out / "checkpoint.pt"

    def save(self) -> None:
        if self.rank != 0:
            return
        state = {**self._resume_state(), "policy_opt": self.policy_opt.state_dict(), "critic_opt": self.critic_opt.state_dict()}
        _save_atomically(state, self.checkpoint_path)

    def save_resume_point(self, path: str | Path) -> None:
        """A compact resume file to commit: everything but the optimiser moments."""
        _save_atomically(self._resume_state(), Path(path))

    def _resume_state(self) -> dict:
        """What both checkpoint kinds hold: weights, counters, sampler, generator (not the optimisers)."""
        state = {
            "config": asdict(self.cfg), "iteration": self.iteration, "samples": self.samples, "wall_time": self.wall_time,
            "policy": self.policy.state_dict(), "critic": self.critic.state_dict(),
            "sampler": self.task.sampler.state_dict(), "generator": self.generator.get_state(),
        }
        if self.policy_average is not None:
            state.update(policy_average=self.policy_average.state_dict(), policy_average_iterations=self.average_iterations)
        return state

    def resume(self) -> bool:
        """Loads ``<out>/checkpoint.pt``, else ``resume_from``, else ``init_from``, the first that exists
        (every rank reads the same file)."""
        candidates = [self.checkpoint_path] + [Path(p) for p in (self.cfg.resume_from, self.cfg.init_from) if p]
        path = next((p for p in candidates if p.is_file()), None)
        if path is None:
            return False
        try:
            state = torch.load(path, map_location="cpu", weights_only=False)
        except Exception as exc:  # truncated or foreign file
            raise RuntimeError(f"{path}: cannot resume from this checkpoint ({exc})") from exc
        self._check_same_networks(path, state.get("config", {}))
        self.policy.load_state_dict(state["policy"])
        self.critic.load_state_dict(state["critic"])
        if self.policy_average is not None:  # a checkpoint without one starts the average at its weights
            self.policy_average.load_state_dict(state.get("policy_average", state["policy"]))
            self.average_iterations = state.get("policy_average_iterations", 0)
        if "policy_opt" in state:
            self.policy_opt.load_state_dict(state["policy_opt"])
            self.critic_opt.load_state_dict(state["critic_opt"])
            self._apply_config_learning_rates()
        if len(state["sampler"]["failure_rate"]) == len(self.library):
            self.task.sampler.load_state_dict(state["sampler"])
        self.generator.set_state(state["generator"])
        self.iteration, self.samples, self.wall_time = state["iteration"], state["samples"], state["wall_time"]
        self._trim_metrics()
        return True

    _NETWORK_KEYS = ("decoder", "encoder", "critic_hidden")

    def _check_same_networks(self, path: Path, saved: dict) -> None:
        """The checkpoint's networks must have this config's shapes (a part ablation is a fresh run)."""
        mine = asdict(self.cfg)
        diffs = []
        for key in self._NETWORK_KEYS:
            a, b = saved.get(key), mine[key]
            if isinstance(a, dict) and isinstance(b, dict):
                diffs += [f"{key}.{k}: checkpoint {a.get(k)!r}, config {b[k]!r}" for k in b if a.get(k) != b[k]]
            elif a != b:
                diffs.append(f"{key}: checkpoint {a!r}, config {b!r}")
        if diffs:
            raise ValueError(
                f"{path}: its networks differ from the config's ({'; '.join(diffs)}); to train these networks from scratch, "
                f"use a new out folder and --set resume_from= --set init_from="
            )

    def _apply_config_learning_rates(self) -> None:
        """The config's rates win over the checkpoint's, except a policy rate the adaptive schedule owns."""
        if self.cfg.ppo.desired_kl is None:
            for group in self.policy_opt.param_groups:
                group["lr"] = self.cfg.ppo.policy_lr
        for group in self.critic_opt.param_groups:
            group["lr"] = self.cfg.ppo.critic_lr

    def _trim_metrics(self) -> None:
        """Drops log lines of iterations after the checkpoint (they are about to be redone)."""
        path = self.out / "metrics.jsonl"
        if self.rank != 0 or not path.is_file():
            return
        kept = [line for line in path.read_text().splitlines() if line.strip() and json.loads(line).get("iteration", 0) <= self.iteration]
        tmp = path.with_suffix(".jsonl.tmp")
        tmp.write_text("".join(line + "\n" for line in kept))
        os.replace(tmp, path)

    # -- the loop ----------------------------------------------------------------------
    @torch.no_grad()
    def collect(self) -> None:
        cfg, task, storage = self.cfg.ppo, self.task, self.storage
        obs = self.obs
        std = float(torch.exp(torch.tensor(cfg.action_log_std)))
        for _ in range(cfg.steps_per_env):
            mean, z = self.policy(obs)
            action = mean + std * torch.randn(mean.shape, generator=self.generator)
            log_prob = gaussian_log_prob(action, mean, cfg.action_log_std)
            value = self.critic(obs)
            prev_z = torch.where(self.has_prev[:, None] > 0, self.prev_z, z)
            next_obs, task_reward, terminated, truncated, info = task.step(action)
            reward = task_reward.clone()
            if truncated.any():  # bootstrap from the value of the state the episode was cut at
                ids = info["done_ids"]
                final = info["final_observation"].flat()
                trunc_rows = truncated[ids]
                reward[ids[trunc_rows]] += cfg.gamma * self.critic(final[trunc_rows])
            done = terminated | truncated
            storage.add(obs, action, log_prob, value, reward, done.float(), prev_z, self.has_prev)
            self.prev_z = z
            self.has_prev = (~done).float()
            obs = next_obs.flat()
            self._track_episodes(task_reward, terminated, truncated)  # the episode's own rewards, not the bootstrap
        self.obs = obs
        storage.compute_returns(self.critic(obs), cfg.gamma, cfg.gae_lambda)
        self.samples += cfg.steps_per_env * self.cfg.num_envs * self.world

    def _track_episodes(self, reward: Tensor, terminated: Tensor, truncated: Tensor) -> None:
        self.ep_reward += reward
        self.ep_length += 1
        done = terminated | truncated
        if done.any():
            s = self.episode_stats
            s["episodes"] += int(done.sum())
            s["failures"] += int(terminated.sum())
            s["reward"] += float(self.ep_reward[done].sum())
            s["length"] += float(self.ep_length[done].sum())
            self.ep_reward[done] = 0
            self.ep_length[done] = 0

    def warm_start(self, log=None) -> float:
        """Behaviour cloning of the PD-to-next-reference-frame action; returns the final MSE (rad^2)."""
        cfg = self.cfg
        obs_list, target_list = [], []
        obs = self.task.reset().flat()
        with torch.no_grad():
            for _ in range(cfg.warmstart_env_steps):
                self.policy.update_normalizers(obs)
                self.critic.norm.update(obs)
                target = self.task.reference(1).hinge_pos
                obs_list.append(obs)
                target_list.append(target)
                noise = 0.05 * torch.randn(target.shape, generator=self.generator)
                obs = self.task.step(target + noise)[0].flat()
        data, targets = torch.cat(obs_list), torch.cat(target_list)
        opt = torch.optim.Adam(self.policy.parameters(), lr=1e-3)
        batch = 512
        loss = torch.tensor(0.0)
        for epoch in range(cfg.warmstart_epochs):
            order = torch.randperm(len(data), generator=self.generator)
            for k in range(0, len(data), batch):
                idx = order[k : k + batch]
                mean, z = self.policy_ddp(data[idx])
                latent = (z.reshape(len(idx), self.policy.num_parts, -1) ** 2).sum(-1).sum(-1).mean()
                loss = ((mean - targets[idx]) ** 2).mean() + self.cfg.ppo.lambda_mr * latent
                opt.zero_grad()
                loss.backward()
                opt.step()
            if log and self.rank == 0:
                log({"warmstart_epoch": epoch + 1, "bc_mse": float(loss.detach())})
        self.samples += len(data) * self.world
        return float(loss.detach())

    def request_stop(self) -> None:
        """Ends :meth:`train` after the iteration in progress, with a checkpoint (what the first
        SIGINT or SIGTERM does while training)."""
        self.stop_requested = True

    def _stop_agreed(self) -> bool:
        """Whether any rank was asked to stop: every rank leaves the loop at the same iteration."""
        stop = self.stop_requested
        if dist.is_available() and dist.is_initialized():
            flag = torch.tensor([float(stop)], device="cuda" if dist.get_backend() == "nccl" else "cpu")
            dist.all_reduce(flag, op=dist.ReduceOp.MAX)
            stop = bool(flag.item())
        return stop

    def train(self, iterations: int | None = None, log=None) -> dict:
        """Runs PPO iterations up to ``iterations`` in all (default: the config's); returns the
        last iteration's statistics, with ``stopped: True`` when a stop request ended it early."""
        self.stop_requested = False
        with _stop_on_signals(self):
            return self._train(iterations, log)

    def _train(self, iterations: int | None, log) -> dict:
        total = iterations if iterations is not None else self.cfg.iterations
        if self.iteration == 0 and self.cfg.warmstart_env_steps > 0:
            self.warm_start(log)
        self.obs = self.task.reset().flat()
        n = self.cfg.num_envs
        self.prev_z = torch.zeros(n, self.cfg.decoder.num_parts * self.cfg.decoder.latent_dim)
        self.has_prev = torch.zeros(n)
        self.ep_reward, self.ep_length = torch.zeros(n), torch.zeros(n)
        last_save = time.time()
        stats: dict = {}
        while self.iteration < total:
            start = time.time()
            self.collect()
            collect_s = time.time() - start
            with _torch_threads(self.cfg.update_threads):
                update = ppo_update(self.policy_ddp, self.critic_ddp, self.policy_opt, self.critic_opt, self.storage, self.cfg.ppo, self.generator)
            # Normalizer statistics move only between iterations: with a 0.055 rad action std,
            # a shift during collection would make the stored log-probabilities stale.
            with torch.no_grad():
                batch = self.storage.obs.flatten(0, 1)
                self.policy.update_normalizers(batch)
                self.critic.norm.update(batch)
                if self.policy_average is not None:
                    update_average(self.policy_average, self.policy, self.cfg.policy_average_decay)
                    self.average_iterations += 1
            self.iteration += 1
            self.wall_time += time.time() - start
            stats = {"iteration": self.iteration, "samples": self.samples, "wall_time_s": round(self.wall_time, 1),
                     "samples_per_s": round(self.cfg.ppo.steps_per_env * n * self.world / (time.time() - start), 1),
                     "collect_s": round(collect_s, 2), "mean_reward": float(self.storage.rewards.mean()), **update}
            s = self.episode_stats
            if s["episodes"]:
                stats.update(episode_reward=s["reward"] / s["episodes"], episode_length=s["length"] / s["episodes"], failure_rate=s["failures"] / s["episodes"])
                self.episode_stats = {"episodes": 0, "failures": 0, "reward": 0.0, "length": 0.0}
            if self.rank == 0:
                self._log(stats)
                if log:
                    log(stats)
            if self._stop_agreed():
                stats["stopped"] = True
                break
            if time.time() - last_save > 60 * self.cfg.checkpoint_minutes:
                self.save()
                last_save = time.time()
        self.save()
        return stats

    def _log(self, stats: dict) -> None:
        self.out.mkdir(parents=True, exist_ok=True)
        with open(self.out / "metrics.jsonl", "a") as f:
            f.write(json.dumps(stats) + "\n")

    def exported_policy(self, weights: str = "last") -> TrackingPolicy:
        """The policy to export: ``last`` (the current iterate) or ``average`` (the Polyak average)."""
        if weights == "last":
            return self.policy
        if weights != "average":
            raise ValueError(f"weights must be 'last' or 'average', got '{weights}'")
        if self.policy_average is None:
            raise ValueError("weights 'average' needs policy_average_decay > 0 in the training config")
        return self.policy_average

    def manifest_common(self, weights: str = "last") -> dict:
        if weights == "average":
            weights = f"average (decay {self.cfg.policy_average_decay}, over {self.average_iterations} iterations)"
        return {
            "data": {"library": portable_path(self.library.folder), "clips": len(self.library), "split": self.cfg.split,
                     "datasets": _count_by_dataset(self.library), "exclude_content": list(self.cfg.exclude_content)},
            "training": {"iterations": self.iteration, "weights": weights, "samples": self.samples, "wall_time_s": round(self.wall_time, 1),
                         "machine": f"{platform.machine()} x{os.cpu_count()} ({platform.node()})", "ranks": self.world,
                         "device": self.cfg.device, "seed": self.cfg.seed, "config": asdict(self.cfg)},
        }


def _count_by_dataset(library: MotionLibrary) -> dict[str, int]:
    counts: dict[str, int] = {}
    for e in library.entries:
        counts[e.dataset] = counts.get(e.dataset, 0) + 1
    return counts


def _save_atomically(state: dict, path: Path) -> None:
    """Write then rename: a killed run leaves the previous file, never half of one."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    torch.save(state, tmp)
    os.replace(tmp, path)


@torch.no_grad()
def update_average(average: nn.Module, current: nn.Module, decay: float) -> None:
    """One Polyak step: ``average <- decay * average + (1 - decay) * current`` on parameters;
    buffers (the normalizers' running statistics) are copied, so both see inputs alike."""
    for mine, theirs in zip(average.parameters(), current.parameters()):
        mine.lerp_(theirs, 1.0 - decay)
    for mine, theirs in zip(average.buffers(), current.buffers()):
        mine.copy_(theirs)


@contextmanager
def _stop_on_signals(trainer: TrackingTrainer):
    """SIGINT/SIGTERM once: finish the iteration, checkpoint, return. Twice: stop at once (the
    checkpoint on disk is then the last periodic one)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum, frame):
        if trainer.stop_requested:
            raise KeyboardInterrupt
        trainer.request_stop()
        print(f"{signal.Signals(signum).name}: stopping after this iteration (again to stop now)", flush=True)

    previous = {sig: signal.signal(sig, handler) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for sig, old in previous.items():
            signal.signal(sig, old)


def load_train_config(path: str | Path | None, overrides: dict | None = None) -> TrackingTrainConfig:
    import yaml

    data: dict = {}
    if path is not None:
        try:
            data = yaml.safe_load(Path(path).read_text()) or {}
        except (OSError, yaml.YAMLError) as exc:
            raise ValueError(f"{path}: cannot read training config ({exc})") from exc
    for key, value in (overrides or {}).items():
        node = data
        *parents, leaf = key.split(".")
        for p in parents:
            node = node.setdefault(p, {})
        node[leaf] = value
    return from_dict(TrackingTrainConfig, data, where=str(path or "config"))
