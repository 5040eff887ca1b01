"""Distill: DAgger from a frozen teacher, supervised in action space (stages 2 and 3).

The student acts (its actions step the environment) and the frozen teacher labels every
visited state with its own action. The loss is the paper's ``E[||a - a_hat||_2]`` (the L2
norm per sample, not squared) between the student's and teacher's actions after the frozen
decoder, plus latent regularisers (by default ``L_mr`` and ``L_ar``, as in stage 2).

Nothing here knows a skill or a task: the student is ``obs -> (action, latents)``, the
teacher ``teacher_obs -> action``; ``teacher_view(obs)`` picks the teacher's inputs from the
env's observation (e.g. its ``privileged`` group, which the student's stored inputs leave out).
It has the runner's algorithm interface (:class:`training.runner.OnPolicyRunner`)::

    algo = Distill(student, teacher, DistillConfig(), num_envs, sizes, action_dim, latent_dim, num_parts=2, teacher_view=view)
    for _ in range(cfg.steps_per_env):
        action = algo.act(obs)
        obs, reward, terminated, truncated, info = env.step(action)
        algo.process_env_step(reward, terminated, truncated, info)
    stats = algo.update()
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass

import torch
from torch import Tensor, nn

from .regularisers import LatentBatch, Regulariser, add_regularisers, latent_regularisers
from .storage import ObservationBuffer, select


@dataclass
class DistillConfig:
    steps_per_env: int = 32
    epochs: int = 5
    minibatches: int = 4
    lr: float = 2e-5  # the paper's Adam rate for policy and prior networks
    max_grad_norm: float | None = 1.0  # as PPO's; None: no clipping
    lambda_mr: float = 1e-3
    lambda_ar: float = 5e-3  # 0 for VR tracking (the paper omits L_ar there)
    ar_phi: float = 0.99
    # Share of the rollout the update trains on. Below 1, each step the teacher labels a random
    # ``update_fraction`` of the environments (the others' states are stored unlabelled: the
    # normalisers still see them), and each epoch trains on the labelled samples. DAgger's labels stay
    # valid whichever states are drawn; on a CPU the teacher's forward and the student's backward are
    # what bound the throughput, and both shrink in proportion.
    update_fraction: float = 1.0

    def __post_init__(self) -> None:
        if not 0.0 < self.update_fraction <= 1.0:
            raise ValueError(f"update_fraction must be in (0, 1], got {self.update_fraction}")


def action_loss(actions: Tensor, teacher_actions: Tensor) -> Tensor:
    """``E||a - a_hat||_2``: the per-sample Euclidean distance, averaged."""
    return (actions - teacher_actions).norm(dim=-1).mean()


class DistillStorage:
    """T steps of N environments: student inputs, teacher labels and the latents' previous step."""

    def __init__(self, steps: int, num_envs: int, obs_sizes: dict[str, int] | int, action_dim: int, latent_dim: int):
        self.steps, self.num_envs = steps, num_envs
        self.observations = ObservationBuffer(steps, num_envs, obs_sizes)
        self.teacher_actions = torch.zeros(steps, num_envs, action_dim)
        self.prev_latents = torch.zeros(steps, num_envs, latent_dim)
        self.has_prev = torch.zeros(steps, num_envs)
        self.labelled = torch.ones(steps, num_envs, dtype=torch.bool)
        self.step = 0

    @property
    def obs(self):
        """The stored student inputs, (T, N, ...): a tensor, or an Observation of groups."""
        return self.observations.stored()

    @property
    def full(self) -> bool:
        return self.step == self.steps

    def add(self, obs: Tensor, teacher_actions: Tensor, prev_latents: Tensor, has_prev: Tensor,
            labelled: Tensor | None = None) -> None:
        """One step; ``labelled`` (N,) bool marks the rows ``teacher_actions`` holds labels for (default all)."""
        if self.full:
            raise RuntimeError("DistillStorage is full: call update() first")
        t = self.step
        self.observations.put(t, obs)
        self.teacher_actions[t], self.prev_latents[t], self.has_prev[t] = teacher_actions, prev_latents, has_prev
        self.labelled[t] = True if labelled is None else labelled
        self.step += 1

    def minibatches(self, count: int, generator: torch.Generator) -> Iterator[dict[str, Tensor]]:
        """``count`` disjoint random minibatches covering the labelled samples."""
        labelled = self.labelled[: self.step].flatten().nonzero().squeeze(1)
        if len(labelled) == 0:
            raise RuntimeError("no labelled sample in the rollout: raise update_fraction or steps_per_env")
        order = labelled[torch.randperm(len(labelled), generator=generator)]
        count = min(count, len(order))
        obs = self.observations.flattened(self.step)
        flat = {
            "teacher_actions": self.teacher_actions[: self.step].flatten(0, 1),
            "prev_latents": self.prev_latents[: self.step].flatten(0, 1), "has_prev": self.has_prev[: self.step].flatten(),
        }
        size = len(order) // count
        for k in range(count):
            idx = order[k * size : (k + 1) * size]
            yield {"obs": select(obs, idx), **{name: value[idx] for name, value in flat.items()}}


def freeze(module: nn.Module) -> nn.Module:
    """No gradients and eval mode (dropout off)."""
    module.requires_grad_(False)
    return module.eval()


class Distill:
    """DAgger with a frozen teacher.

    ``frozen`` names the student's modules that must not learn (the tracker's shared decoder):
    they are frozen here, and the optimiser holds only the student's parameters that still
    require a gradient. A teacher that is an ``nn.Module`` is frozen too; it may share those
    modules with the student.
    """

    def __init__(
        self,
        student: nn.Module,
        teacher: Callable[[Tensor], Tensor | tuple[Tensor, Tensor]],
        cfg: DistillConfig,
        num_envs: int,
        obs_sizes: dict[str, int] | int,
        action_dim: int,
        latent_dim: int,
        num_parts: int = 1,
        frozen: Sequence[nn.Module] = (),
        regularisers: Sequence[Regulariser] | None = None,
        generator: torch.Generator | None = None,
        teacher_view: Callable | None = None,
        after_update: Callable | None = None,
        student_sees_privileged: bool = False,
    ):
        self.student, self.teacher, self.cfg, self.num_parts = student, teacher, cfg, num_parts
        self.teacher_view, self.after_update = teacher_view, after_update
        self.student_sees_privileged = student_sees_privileged  # an ablation's shortcut (e.g. t2m "w/ residual")
        for module in frozen:
            freeze(module)
        if isinstance(teacher, nn.Module):
            freeze(teacher)
        params = [p for p in student.parameters() if p.requires_grad]
        if not params:
            raise ValueError("the student has no trainable parameters")
        self.params = params
        self.optimizer = torch.optim.Adam(params, lr=cfg.lr)
        self.regularisers = list(regularisers) if regularisers is not None else latent_regularisers(cfg.lambda_mr, cfg.lambda_ar, cfg.ar_phi)
        self.generator = generator if generator is not None else torch.Generator().manual_seed(0)
        self.storage = DistillStorage(cfg.steps_per_env, num_envs, obs_sizes, action_dim, latent_dim)
        self.prev_z = torch.zeros(num_envs, latent_dim)
        self.has_prev = torch.zeros(num_envs)
        self._z: Tensor | None = None

    @property
    def policy(self) -> nn.Module:
        return self.student

    @torch.no_grad()
    def act(self, obs, teacher_obs=None) -> Tensor:
        """The student's action for the environment; the teacher's label (on ``teacher_obs``, else
        ``teacher_view(obs)``, else ``obs``: the teacher may see privileged inputs such as the
        reference future) is stored, with the student's inputs (``obs`` less its ``privileged`` group)."""
        if teacher_obs is None:
            teacher_obs = self.teacher_view(obs) if self.teacher_view is not None else obs
        if isinstance(obs, dict) and "privileged" in obs and not self.student_sees_privileged:
            obs = type(obs)({k: v for k, v in obs.items() if k != "privileged"})
        action, z = self.student(obs)
        labelled = None
        if self.cfg.update_fraction < 1.0:
            labelled = torch.rand(len(action), generator=self.generator) < self.cfg.update_fraction
            rows = labelled.nonzero().squeeze(1)
            label = torch.zeros_like(action)
            if len(rows):
                label[rows] = self._label(select(teacher_obs, rows))
        else:
            label = self._label(teacher_obs)
        prev_z = torch.where(self.has_prev[:, None] > 0, self.prev_z, z)
        self.storage.add(obs, label, prev_z, self.has_prev, labelled)
        self._z = z
        return action

    def _label(self, teacher_obs) -> Tensor:
        label = self.teacher(teacher_obs)
        return label[0] if isinstance(label, tuple) else label  # a policy's (action, latents), e.g. the tracker's

    def process_env_step(self, reward: Tensor | None, terminated: Tensor, truncated: Tensor, info: dict | None = None) -> None:
        """After the environment stepped with ``act``'s action: a done episode has no previous latent
        (the reward is not used)."""
        dones = terminated | truncated
        if self._z is None:
            raise RuntimeError("process_env_step() before act()")
        self.prev_z, self._z = self._z, None
        self.has_prev = (~dones.bool()).float()

    def update(self) -> dict[str, float]:
        """``epochs`` passes of ``minibatches`` Adam steps over the labelled samples of the stored rollout,
        which is then cleared."""
        if self.storage.step == 0:
            raise RuntimeError("update() with an empty rollout")
        sums: dict[str, float] = {}
        batches = 0
        for _ in range(self.cfg.epochs):
            for mb in self.storage.minibatches(self.cfg.minibatches, self.generator):
                logged = self.loss(mb)
                self.optimizer.zero_grad()
                logged["loss"].backward()
                if self.cfg.max_grad_norm is not None:
                    nn.utils.clip_grad_norm_(self.params, self.cfg.max_grad_norm)
                self.optimizer.step()
                for name, value in logged.items():
                    sums[name] = sums.get(name, 0.0) + float(value.detach())
                batches += 1
        if self.after_update is not None:
            with torch.no_grad():
                self.after_update(self.storage.observations.flattened(self.storage.step))
        self.storage.step = 0
        return {k: v / batches for k, v in sums.items()}

    # -- the runner's interface ------------------------------------------------------------
    def compute_returns(self, last_obs) -> None:
        """Nothing to bootstrap: the labels are the teacher's actions."""

    def reset_episode_memory(self) -> None:
        self.prev_z.zero_()
        self.has_prev.zero_()

    def state_dict(self, optimizers: bool = True) -> dict:
        trainable = {k: v for k, v in self.student.state_dict().items()}
        state = {"student": trainable}
        if optimizers:
            state["optimizer"] = self.optimizer.state_dict()
        return state

    def load_state_dict(self, state: dict) -> None:
        self.student.load_state_dict(state["student"])
        if "optimizer" in state:
            self.optimizer.load_state_dict(state["optimizer"])
            for group in self.optimizer.param_groups:
                group["lr"] = self.cfg.lr

    def loss(self, mb: dict[str, Tensor]) -> dict[str, Tensor]:
        """``loss`` (the total, with gradient), ``action_loss`` and each regulariser's unweighted term."""
        action, z = self.student(mb["obs"])
        a_loss = action_loss(action, mb["teacher_actions"])
        latents = LatentBatch.from_flat(z, mb["prev_latents"], mb["has_prev"], self.num_parts)
        total, terms = add_regularisers(a_loss, self.regularisers, latents)
        return {"loss": total, "action_loss": a_loss, **terms}
