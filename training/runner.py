"""The on-policy runner (rsl_rl's loop), the same for every stage and algorithm::

    for iteration:
        for step in range(T): action = alg.act(obs) -> env.step -> alg.process_env_step
        alg.compute_returns -> alg.update -> log -> checkpoint

It owns what is not learning: the iteration, sample and wall-clock counters, episode
statistics, the ``metrics.jsonl`` log, checkpoints (``<out>/checkpoint.pt``, written atomically
every few minutes and at the end; a compact resume point to commit), resuming, an optional
Polyak average of the policy, stop requests (SIGINT/SIGTERM) and DDP (each rank steps its own
environments; every rank leaves at the same iteration).
"""

from __future__ import annotations

import copy
import json
import os
import signal
import threading
import time
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import torch
import torch.distributed as dist
from torch import Tensor, nn


@dataclass
class RunnerConfig:
    iterations: int = 1000
    checkpoint_minutes: float = 5.0
    out: str = "runs/tracking"
    # Committed resume point used when <out>/checkpoint.pt does not exist yet (weights, critic,
    # sampler and counters; no optimiser moments, so Adam restarts).
    resume_from: str = ""
    # A fine-tune's starting point, used when neither <out>/checkpoint.pt nor resume_from exists yet
    # (e.g. stage 1's resume point for the broad-library fine-tune): the same kind of file.
    init_from: str = ""
    # Start from init_from's Polyak average (the weights an export with --weights average shipped, e.g. the
    # shared decoder every later skill froze) instead of its last iterate; a resume is never affected.
    init_from_average: bool = False
    device: str = "cpu"
    # Intra-op threads of torch while collecting: the simulator's own pool has the cores then,
    # and two torch threads competing with it made steps ~10x slower than one (measured, 2 cores).
    torch_threads: int = 1  # 0 = torch's default
    # Threads of the update, when the simulator is idle (0: torch_threads). Two made the PPO
    # update 1.85x faster on the 2-core machine, alone on it; give each rank its share under torchrun.
    update_threads: int = 0
    # Polyak average of the policy's weights, stepped after every iteration (0: off); it spans
    # about 1 / (1 - decay) iterations. Exporting ``--weights average`` ships it instead of the last iterate.
    policy_average_decay: float = 0.0


def rank_world() -> tuple[int, int]:
    if dist.is_available() and dist.is_initialized():
        return dist.get_rank(), dist.get_world_size()
    return 0, 1


def init_distributed() -> None:
    """Under torchrun (WORLD_SIZE set): join the process group (nccl on GPU, gloo otherwise)."""
    if int(os.environ.get("WORLD_SIZE", "1")) > 1 and not dist.is_initialized():
        dist.init_process_group("nccl" if torch.cuda.is_available() else "gloo")


@contextmanager
def torch_threads(count: int):
    """Runs the block with ``count`` torch intra-op threads (0: unchanged)."""
    before = torch.get_num_threads()
    if count > 0:
        torch.set_num_threads(count)
    try:
        yield
    finally:
        torch.set_num_threads(before)


class OnPolicyRunner:
    """``env``: a BatchedEnv; ``algorithm``: act / process_env_step / compute_returns / update / state_dict.

    ``config`` (a plain dict, the stage's whole config tree) goes into every checkpoint;
    ``check_resume(path, saved_config)`` may refuse a checkpoint whose networks differ.
    """

    def __init__(self, env, algorithm, cfg: RunnerConfig, config: dict, generator: torch.Generator, check_resume=None):
        self.env, self.alg, self.cfg, self.config, self.generator = env, algorithm, cfg, config, generator
        self.check_resume = check_resume
        self.rank, self.world = rank_world()
        self.stop_requested = False
        if not 0.0 <= cfg.policy_average_decay < 1.0:
            raise ValueError(f"policy_average_decay must be in [0, 1), got {cfg.policy_average_decay}")
        policy = algorithm.policy
        self.policy_average = copy.deepcopy(policy).requires_grad_(False) if cfg.policy_average_decay > 0 else None
        self.average_iterations = 0
        self.iteration = 0
        self.samples = 0
        self.wall_time = 0.0
        self.out = Path(cfg.out)
        self._episodes = {"episodes": 0, "failures": 0, "reward": 0.0, "length": 0.0}

    # -- checkpoints -------------------------------------------------------------------------
    @property
    def checkpoint_path(self) -> Path:
        return self.out / "checkpoint.pt"

    def save(self) -> None:
        if self.rank == 0:
            save_atomically(self._state(optimizers=True), self.checkpoint_path)

    def save_resume_point(self, path: str | Path) -> None:
        """A compact resume file to commit: everything but the optimiser moments."""
        save_atomically(self._state(optimizers=False), Path(path))

    def _state(self, optimizers: bool) -> dict:
        state = {"config": self.config, "iteration": self.iteration, "samples": self.samples, "wall_time": self.wall_time,
                 **self.alg.state_dict(optimizers), **self.env.task.state_dict(), "generator": self.generator.get_state()}
        if self.policy_average is not None:
            state.update(policy_average=self.policy_average.state_dict(), policy_average_iterations=self.average_iterations)
        return state

    def resume(self) -> bool:
        """Loads ``<out>/checkpoint.pt``, else ``resume_from``, else ``init_from``, the first that exists."""
        candidates = [self.checkpoint_path] + [Path(p) for p in (self.cfg.resume_from, self.cfg.init_from) if p]
        path = next((p for p in candidates if p.is_file()), None)
        if path is None:
            return False
        try:
            state = torch.load(path, map_location="cpu", weights_only=False)
        except Exception as exc:  # truncated or foreign file
            raise RuntimeError(f"{path}: cannot resume from this checkpoint ({exc})") from exc
        if self.check_resume is not None:
            self.check_resume(path, state.get("config", {}))
        starting_fresh = path not in candidates[:-1]  # not <out>/checkpoint.pt or resume_from: the last candidate, init_from
        if self.cfg.init_from_average and self.cfg.init_from and starting_fresh:
            if "policy_average" not in state:
                raise ValueError(f"{path}: runner.init_from_average is set but this checkpoint holds no policy average")
            state = {**state, "policy": state["policy_average"]}
        self.alg.load_state_dict(state)
        if self.policy_average is not None:  # a checkpoint without one starts the average at its weights
            self.policy_average.load_state_dict(state.get("policy_average", self.alg.policy.state_dict()))
            self.average_iterations = state.get("policy_average_iterations", 0)
        task_state = {k: state[k] for k in self.env.task.state_dict() if k in state}
        if task_state and _same_shapes(task_state, self.env.task.state_dict()):  # a changed library restarts the sampler
            self.env.task.load_state_dict(task_state)
        self.generator.set_state(state["generator"])
        self.iteration, self.samples, self.wall_time = state["iteration"], state["samples"], state["wall_time"]
        self._trim_metrics()
        return True

    def _trim_metrics(self) -> None:
        """Drops log lines of iterations after the checkpoint (they are about to be redone)."""
        path = self.out / "metrics.jsonl"
        if self.rank != 0 or not path.is_file():
            return
        kept = [line for line in path.read_text().splitlines() if line.strip() and json.loads(line).get("iteration", 0) <= self.iteration]
        tmp = path.with_suffix(".jsonl.tmp")
        tmp.write_text("".join(line + "\n" for line in kept))
        os.replace(tmp, path)

    # -- the loop ----------------------------------------------------------------------------
    def request_stop(self) -> None:
        """Ends :meth:`learn` after the iteration in progress, with a checkpoint."""
        self.stop_requested = True

    def _stop_agreed(self) -> bool:
        stop = self.stop_requested
        if dist.is_available() and dist.is_initialized():
            flag = torch.tensor([float(stop)], device="cuda" if dist.get_backend() == "nccl" else "cpu")
            dist.all_reduce(flag, op=dist.ReduceOp.MAX)
            stop = bool(flag.item())
        return stop

    def learn(self, iterations: int | None = None, log=None) -> dict:
        """Runs iterations up to ``iterations`` in all (default: the config's); returns the last
        iteration's statistics, with ``stopped: True`` when a stop request ended it early."""
        self.stop_requested = False
        with _stop_on_signals(self):
            return self._learn(self.cfg.iterations if iterations is None else iterations, log)

    def _learn(self, total: int, log) -> dict:
        env, alg = self.env, self.alg
        obs = env.reset()
        alg.reset_episode_memory()
        n = env.num_envs
        self._ep_reward, self._ep_length = torch.zeros(n), torch.zeros(n)
        last_save = time.time()
        stats: dict = {}
        steps = alg.cfg.steps_per_env
        while self.iteration < total:
            start = time.time()
            with torch.no_grad():
                for _ in range(steps):
                    action = alg.act(obs)
                    obs, reward, terminated, truncated, info = env.step(action)
                    alg.process_env_step(reward, terminated, truncated, info)
                    self._track_episodes(reward, terminated, truncated)
                alg.compute_returns(obs)
            self.samples += steps * n * self.world
            collect_s = time.time() - start
            with torch_threads(self.cfg.update_threads):
                update = alg.update()
            if self.policy_average is not None:
                update_average(self.policy_average, alg.policy, self.cfg.policy_average_decay)
                self.average_iterations += 1
            self.iteration += 1
            self.wall_time += time.time() - start
            stats = {"iteration": self.iteration, "samples": self.samples, "wall_time_s": round(self.wall_time, 1),
                     "samples_per_s": round(steps * n * self.world / (time.time() - start), 1), "collect_s": round(collect_s, 2), **update}
            stats.update(self._episode_stats())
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

    def _track_episodes(self, reward: Tensor, terminated: Tensor, truncated: Tensor) -> None:
        """The episodes' own rewards (not the algorithm's bootstrap)."""
        self._ep_reward += reward
        self._ep_length += 1
        done = terminated | truncated
        if done.any():
            s = self._episodes
            s["episodes"] += int(done.sum())
            s["failures"] += int(terminated.sum())
            s["reward"] += float(self._ep_reward[done].sum())
            s["length"] += float(self._ep_length[done].sum())
            self._ep_reward[done] = 0
            self._ep_length[done] = 0

    def _episode_stats(self) -> dict:
        s = self._episodes
        if not s["episodes"]:
            return {}
        self._episodes = {"episodes": 0, "failures": 0, "reward": 0.0, "length": 0.0}
        return {"episode_reward": s["reward"] / s["episodes"], "episode_length": s["length"] / s["episodes"],
                "failure_rate": s["failures"] / s["episodes"]}

    def _log(self, stats: dict) -> None:
        self.out.mkdir(parents=True, exist_ok=True)
        with open(self.out / "metrics.jsonl", "a") as f:
            f.write(json.dumps(stats) + "\n")

    def exported_policy(self, weights: str = "last") -> nn.Module:
        """``last`` (the current iterate) or ``average`` (the Polyak average)."""
        if weights == "last":
            return self.alg.policy
        if weights != "average":
            raise ValueError(f"weights must be 'last' or 'average', got '{weights}'")
        if self.policy_average is None:
            raise ValueError("weights 'average' needs runner.policy_average_decay > 0 in the training config")
        return self.policy_average


def _same_shapes(saved: dict, mine: dict) -> bool:
    """Whether a saved task state fits this task (e.g. one failure rate per clip of the same library)."""
    def shapes(d):
        return {k: (tuple(v.shape) if isinstance(v, Tensor) else shapes(v) if isinstance(v, dict) else None) for k, v in d.items()}

    return shapes(saved) == shapes(mine)


def save_atomically(state: dict, path: Path) -> None:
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
def _stop_on_signals(runner: OnPolicyRunner):
    """SIGINT/SIGTERM once: finish the iteration, checkpoint, return. Twice: stop at once (the
    checkpoint on disk is then the last periodic one)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum, frame):
        if runner.stop_requested:
            raise KeyboardInterrupt
        runner.request_stop()
        print(f"{signal.Signals(signum).name}: stopping after this iteration (again to stop now)", flush=True)

    previous = {sig: signal.signal(sig, handler) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for sig, old in previous.items():
            signal.signal(sig, old)
