"""The batched simulation interface every backend implements.

N environments share one :class:`~.model.SimModel`. A control step applies PD targets
(69 hinge angles) for ``config.substeps`` physics substeps. Everything crosses the
interface as torch tensors with the environment as the first axis.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, fields

import torch
from torch import Tensor

from ..character.skeleton import NUM_DOFS
from .model import SimModel


class SimInputError(ValueError):
    """Wrong shape or type of a reset state or of the targets."""


@dataclass
class HumanoidState:
    """What a reset needs, per environment (N first)."""

    root_pos: Tensor  # (N, 3)
    root_rot: Tensor  # (N, 4) wxyz
    root_vel: Tensor  # (N, 3) world
    root_angvel: Tensor  # (N, 3) world
    hinge_pos: Tensor  # (N, 69)
    hinge_vel: Tensor  # (N, 69)
    object_pos: Tensor | None = None  # (N, K, 3) free objects, in SimModel.objects order
    object_rot: Tensor | None = None  # (N, K, 4)

    def validate(self, num: int) -> None:
        shapes = {"root_pos": (num, 3), "root_rot": (num, 4), "root_vel": (num, 3), "root_angvel": (num, 3),
                  "hinge_pos": (num, NUM_DOFS), "hinge_vel": (num, NUM_DOFS)}
        for name, shape in shapes.items():
            value = getattr(self, name)
            if not isinstance(value, Tensor) or tuple(value.shape) != shape:
                got = tuple(value.shape) if isinstance(value, Tensor) else type(value).__name__
                raise SimInputError(f"reset state field '{name}': expected a tensor of shape {shape}, got {got}")
            if not torch.isfinite(value).all():
                raise SimInputError(f"reset state field '{name}' contains NaN or infinite values")

    def select(self, index: Tensor) -> "HumanoidState":
        return HumanoidState(**{f.name: (None if getattr(self, f.name) is None else getattr(self, f.name)[index]) for f in fields(self)})

    def assign(self, index: Tensor, other: "HumanoidState") -> None:
        """Overwrite the rows ``index`` of every humanoid field (and the object fields both states carry) by ``other``'s, in place."""
        for f in fields(self):
            mine, theirs = getattr(self, f.name), getattr(other, f.name)
            if mine is not None and theirs is not None:
                mine[index] = theirs


@dataclass
class SimReadout:
    """The batched state after a control step (or a reset)."""

    body_pos: Tensor  # (N, 24, 3)
    body_rot: Tensor  # (N, 24, 4)
    body_vel: Tensor  # (N, 24, 3) world
    body_angvel: Tensor  # (N, 24, 3) world
    hinge_pos: Tensor  # (N, 69)
    hinge_vel: Tensor  # (N, 69)
    contact_force: Tensor  # (N, 24, 3) net contact force on each body, mean over the substeps
    in_contact: Tensor  # (N, 24) bool, any contact during the step
    actuator_force: Tensor  # (N, 69) mean over the substeps
    joint_power: Tensor  # (N,) mean over substeps of sum |force * hinge velocity| (W)
    object_pos: Tensor  # (N, K, 3)
    object_rot: Tensor  # (N, K, 4)
    object_vel: Tensor  # (N, K, 3)
    object_angvel: Tensor  # (N, K, 3)
    time: Tensor  # (N,)
    faulted: Tensor  # (N,) bool: NaN targets, divergence or a MuJoCo warning; the env was reset
    # (N, 2) newtons, right hand then left (model.HAND_BODIES): the magnitude of the net contact force between
    # each hand and the free scene objects (boxes, strike targets), mean over the substeps; zeros in a world
    # without free objects. None only from a backend that does not measure it.
    hand_force: Tensor | None = None
    # (N, K, G) contacts between each free scene object and each part of the humanoid (model.TOUCH_GROUPS: the
    # whole humanoid, the legs, the hands), the most of any substep. None only from a backend that does not measure it.
    object_touch: Tensor | None = None


class SimBackend(ABC):
    """N environments stepped together."""

    name: str = "abstract"

    def __init__(self, model: SimModel, num_envs: int, seed: int = 0):
        if num_envs < 1:
            raise SimInputError(f"num_envs must be >= 1, got {num_envs}")
        self.model = model
        self.num_envs = num_envs
        self.seed = seed

    @abstractmethod
    def reset(self, env_ids: Tensor, state: HumanoidState) -> SimReadout:
        """Put environments ``env_ids`` into ``state`` (one row per id); returns the full readout."""

    @abstractmethod
    def step(self, targets: Tensor) -> SimReadout:
        """Apply PD targets (N, 69) for one control step."""

    @abstractmethod
    def readout(self) -> SimReadout:
        """The current state of all environments without stepping."""

    def set_mocap(self, body: str, pos: Tensor, rot: Tensor) -> None:
        """Pose (N, 3)/(N, 4) of mocap body ``body`` for the next steps."""
        raise NotImplementedError(f"{self.name} backend does not drive mocap bodies")

    def set_root_anchor(self, pos: Tensor, rot: Tensor) -> None:
        """Test mode (``SimConfig(hold_root=True)``): where the weld holds the pelvis, (N, 3)/(N, 4)."""
        from .model import ROOT_ANCHOR

        if not self.model.config.hold_root:
            raise RuntimeError("set_root_anchor needs a model built with SimConfig(hold_root=True)")
        self.set_mocap(ROOT_ANCHOR, pos, rot)

    def check_targets(self, targets: Tensor) -> Tensor:
        if not isinstance(targets, Tensor) or tuple(targets.shape) != (self.num_envs, NUM_DOFS):
            got = tuple(targets.shape) if isinstance(targets, Tensor) else type(targets).__name__
            raise SimInputError(f"targets: expected a tensor of shape ({self.num_envs}, {NUM_DOFS}), got {got}")
        return ~torch.isfinite(targets).all(dim=-1)

    def close(self) -> None:  # noqa: B027 - optional
        pass


def object_states(model: SimModel, qpos: Tensor, qvel: Tensor) -> tuple[Tensor, Tensor, Tensor, Tensor]:
    """Positions, wxyz rotations, linear and world angular velocities (N, K, ...) of the free
    objects from generalized coordinates (a free joint's angular velocity is in its body frame)."""
    from ..character.rotations import quat_rotate

    n = qpos.shape[0]
    if not model.objects:
        empty3 = torch.zeros(n, 0, 3, dtype=qpos.dtype)
        return empty3, torch.zeros(n, 0, 4, dtype=qpos.dtype), empty3, empty3
    pos, rot, vel, ang = [], [], [], []
    for qa, va in model.objects.values():
        q = qpos[:, qa + 3 : qa + 7]
        pos.append(qpos[:, qa : qa + 3])
        rot.append(q)
        vel.append(qvel[:, va : va + 3])
        ang.append(quat_rotate(q, qvel[:, va + 3 : va + 6]))
    return torch.stack(pos, 1), torch.stack(rot, 1), torch.stack(vel, 1), torch.stack(ang, 1)


def hand_contact_force(sensor: Tensor, hand_contact_adr) -> Tensor:
    """(N, 2) ``SimReadout.hand_force`` from the substeps' sensordata (N, substeps, nsensordata): per hand, the
    norm of the sum over the free objects of its hand-object contact sensor's net force, averaged over substeps."""
    adr = torch.as_tensor(hand_contact_adr, dtype=torch.long, device=sensor.device)  # (2, K)
    n = sensor.shape[0]
    if adr.shape[1] == 0:
        return torch.zeros(n, adr.shape[0], dtype=sensor.dtype, device=sensor.device)
    force = sensor[..., adr[..., None] + torch.arange(1, 4, device=sensor.device)]  # (N, S, 2, K, 3)
    return force.sum(-2).norm(dim=-1).mean(1)


def object_touch_counts(sensor: Tensor, object_touch_adr) -> Tensor:
    """(N, K, G) ``SimReadout.object_touch`` from the substeps' sensordata (N, substeps, nsensordata): per free
    object and humanoid part, the most contacts any substep found."""
    adr = torch.as_tensor(object_touch_adr, dtype=torch.long, device=sensor.device)  # (K, G)
    return sensor[..., adr].amax(1)


BACKENDS = ("mujoco", "mujoco_warp")
"""The names :func:`make_backend` knows."""


def check_backend(name: str) -> str:
    """``name`` when it is one of :data:`BACKENDS`, else a ValueError listing them (nothing is built)."""
    if name not in BACKENDS:
        raise ValueError(f"unknown backend {name!r} (known backends: {', '.join(BACKENDS)})")
    return name


def make_backend(name: str, model: SimModel, num_envs: int, seed: int = 0, **kwargs) -> SimBackend:
    check_backend(name)
    if name == "mujoco":
        from .mujoco_backend import MujocoBackend

        return MujocoBackend(model, num_envs, seed, **kwargs)
    from .warp_backend import WarpBackend

    return WarpBackend(model, num_envs, seed, **kwargs)


def reference_to_sim_state(ref, height_offset: float = 0.0) -> HumanoidState:
    """The humanoid state of a batch of reference frames (a ``MotionState``), lifted by ``height_offset`` m."""
    root_pos = ref.root_pos.clone()
    root_pos[:, 2] += height_offset
    return HumanoidState(root_pos, ref.root_rot, ref.body_vel[:, 0], ref.body_angvel[:, 0], ref.hinge_pos, ref.hinge_vel)
