"""Tracking reward terms (paper §Training Objective and appendix), one small function each.

Each imitation term is ``exp(-k * e)``, with ``e`` the mean over bodies (or DoFs) of the
squared error: the form of PHC/ProtoMotions, whose coefficients (gp: 100, ...) the paper
reuses. Every term is named once, in :data:`TERM_NAMES`; :class:`TrackingRewardConfig` keys
its weights (``scales``, as MuJoCo Playground's ``reward_config.scales``) and the exponential
terms' coefficients (``coefficients``) by those names. This module is the specification the
fused CPU kernel (:func:`..fused_kernels.tracking_reward`) is tested against, term by term.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from types import MappingProxyType

import torch
from torch import Tensor

from hetskills_runtime.character import rotations as R

TERM_NAMES = ("gp", "gr", "jv", "jav", "rh", "contact", "smooth", "energy")  # the keys of tracking_reward's terms, in order
EXP_TERM_NAMES = TERM_NAMES[:5]  # the terms of the form exp(-k * e), which have a coefficient k

DEFAULT_SCALES = MappingProxyType({
    "gp": 0.5,  # global body positions
    "gr": 0.3,  # global body rotations
    "jv": 0.1,  # body linear velocities
    "jav": 0.1,  # body angular velocities
    "rh": 0.2,  # root height
    "contact": -0.1,  # foot contact mismatch with the (smoothed) reference
    "smooth": -0.02,  # action change between control steps
    "energy": -1e-5,  # actuator power (W), clipped from below at energy_floor
})
DEFAULT_COEFFICIENTS = MappingProxyType({"gp": 100.0, "gr": 5.0, "jv": 0.5, "jav": 0.1, "rh": 100.0})


def _complete(given, defaults, known: tuple[str, ...], what: str) -> dict[str, float]:
    """``defaults`` overridden by ``given``, in ``known`` order; unknown names raise."""
    if not isinstance(given, (dict, MappingProxyType)):
        raise ValueError(f"reward.{what}: expected a mapping of term name to number, got {type(given).__name__}")
    unknown = sorted(str(k) for k in set(given) - set(known))
    if unknown:
        raise ValueError(f"reward.{what}: unknown term name(s) {', '.join(unknown)}; known: {', '.join(known)}")
    return {name: float(given.get(name, defaults[name])) for name in known}


@dataclass(frozen=True)
class TrackingRewardConfig:
    """Weights (``scales``) and exp coefficients (``coefficients``) keyed by term name; a name left
    out takes its default, so a YAML may override one: ``reward: {scales: {gp: 0.6}}``."""

    scales: dict[str, float] = field(default_factory=lambda: dict(DEFAULT_SCALES))
    coefficients: dict[str, float] = field(default_factory=lambda: dict(DEFAULT_COEFFICIENTS))
    energy_floor: float = -0.5  # the energy penalty is clipped from below here
    contact_window: int = 7  # frames over which the reference contact signal is smoothed

    def __post_init__(self) -> None:
        object.__setattr__(self, "scales", _complete(self.scales, DEFAULT_SCALES, TERM_NAMES, "scales"))
        object.__setattr__(self, "coefficients", _complete(self.coefficients, DEFAULT_COEFFICIENTS, EXP_TERM_NAMES, "coefficients"))


_OLD_KEYS = {**{f"w_{name}": ("scales", name) for name in TERM_NAMES}, **{f"k_{name}": ("coefficients", name) for name in EXP_TERM_NAMES}}


def upgrade_reward_config(data: dict) -> dict:
    """A reward config dict of the old flat form (``w_gp``, ..., ``k_gp``, ..., ``w_contact``,
    ``w_smooth``, ``w_energy``, ``energy_floor``, ``contact_window``: saved checkpoints hold it)
    in the new form (``scales``, ``coefficients``, ``energy_floor``, ``contact_window``); a
    new-form dict comes back unchanged (a copy). Other keys pass through, for the config loader to
    judge; a term given both ways raises ``ValueError``."""
    if not isinstance(data, dict):
        raise ValueError(f"reward: expected a mapping, got {type(data).__name__}")
    out = {k: v for k, v in data.items() if k not in _OLD_KEYS}
    for group in ("scales", "coefficients"):
        if group in out:
            out[group] = dict(out[group])
    for key, (group, name) in _OLD_KEYS.items():
        if key not in data:
            continue
        target = out.setdefault(group, {})
        if name in target:
            raise ValueError(f"reward: {key} and {group}.{name} both given; keep one ({group}.{name})")
        target[name] = data[key]
    return out


def _exp(k: float, err: Tensor) -> Tensor:
    return torch.exp(-k * err)


def reward_global_position(k: float, body_pos: Tensor, ref_pos: Tensor) -> Tensor:
    return _exp(k, ((ref_pos - body_pos) ** 2).sum(-1).mean(-1))


def reward_global_rotation(k: float, body_rot: Tensor, ref_rot: Tensor) -> Tensor:
    angle = R.quat_angle(R.quat_mul(ref_rot, R.quat_conjugate(body_rot)))
    return _exp(k, (angle**2).mean(-1))


def reward_velocity(k: float, body_vel: Tensor, ref_vel: Tensor) -> Tensor:
    return _exp(k, ((ref_vel - body_vel) ** 2).sum(-1).mean(-1))


def reward_angular_velocity(k: float, body_angvel: Tensor, ref_angvel: Tensor) -> Tensor:
    return _exp(k, ((ref_angvel - body_angvel) ** 2).sum(-1).mean(-1))


def reward_root_height(k: float, root_height: Tensor, ref_root_height: Tensor) -> Tensor:
    return _exp(k, (ref_root_height - root_height) ** 2)


def penalty_contact_mismatch(sim_contact: Tensor, ref_contact_smoothed: Tensor) -> Tensor:
    """Mean over the feet of |sim contact (0/1) - smoothed reference contact (0..1)|."""
    return (sim_contact.float() - ref_contact_smoothed).abs().mean(-1)


def penalty_action_smoothness(action: Tensor, prev_action: Tensor) -> Tensor:
    return ((action - prev_action) ** 2).sum(-1)


def penalty_energy(joint_power: Tensor) -> Tensor:
    """Mechanical power (W) spent by the actuators, sum over joints of |tau * qdot|."""
    return joint_power


def tracking_reward(cfg: TrackingRewardConfig, sim, ref, sim_feet_contact: Tensor, ref_contact: Tensor, action: Tensor, prev_action: Tensor) -> tuple[Tensor, dict[str, Tensor]]:
    """Total reward (N,) and each weighted term, keyed (in order) by :data:`TERM_NAMES`.
    ``sim``: a SimReadout; ``ref``: a MotionState."""
    w, k = cfg.scales, cfg.coefficients
    terms = {
        "gp": w["gp"] * reward_global_position(k["gp"], sim.body_pos, ref.body_pos),
        "gr": w["gr"] * reward_global_rotation(k["gr"], sim.body_rot, ref.body_rot),
        "jv": w["jv"] * reward_velocity(k["jv"], sim.body_vel, ref.body_vel),
        "jav": w["jav"] * reward_angular_velocity(k["jav"], sim.body_angvel, ref.body_angvel),
        "rh": w["rh"] * reward_root_height(k["rh"], sim.body_pos[:, 0, 2], ref.body_pos[:, 0, 2]),
        "contact": w["contact"] * penalty_contact_mismatch(sim_feet_contact, ref_contact),
        "smooth": w["smooth"] * penalty_action_smoothness(action, prev_action),
        "energy": (w["energy"] * penalty_energy(sim.joint_power)).clamp_min(cfg.energy_floor),
    }
    return sum(terms.values()), terms
