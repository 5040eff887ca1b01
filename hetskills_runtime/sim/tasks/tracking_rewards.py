"""Tracking reward terms (paper §Training Objective and appendix), one small function each.

Each imitation term is ``exp(-k * e)``, with ``e`` the mean over bodies (or DoFs) of the
squared error: the form of PHC/ProtoMotions, whose coefficients (k_gp = 100, ...) the
paper reuses. Weights and coefficients live in :class:`TrackingRewardConfig`.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor

from ...character import rotations as R


@dataclass(frozen=True)
class TrackingRewardConfig:
    w_gp: float = 0.5  # global body positions
    w_gr: float = 0.3  # global body rotations
    w_jv: float = 0.1  # body linear velocities
    w_jav: float = 0.1  # body angular velocities
    w_rh: float = 0.2  # root height
    k_gp: float = 100.0
    k_gr: float = 5.0
    k_jv: float = 0.5
    k_jav: float = 0.1
    k_rh: float = 100.0
    w_contact: float = -0.1
    w_smooth: float = -0.02
    w_energy: float = -1e-5
    energy_floor: float = -0.5  # the energy penalty is clipped from below here
    contact_window: int = 7  # frames over which the reference contact signal is smoothed


TERM_NAMES = ("gp", "gr", "jv", "jav", "rh", "contact", "smooth", "energy")  # the keys of tracking_reward's terms, in order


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
    """Total reward (N,) and each weighted term. ``sim``: a SimReadout; ``ref``: a MotionState."""
    terms = {
        "gp": cfg.w_gp * reward_global_position(cfg.k_gp, sim.body_pos, ref.body_pos),
        "gr": cfg.w_gr * reward_global_rotation(cfg.k_gr, sim.body_rot, ref.body_rot),
        "jv": cfg.w_jv * reward_velocity(cfg.k_jv, sim.body_vel, ref.body_vel),
        "jav": cfg.w_jav * reward_angular_velocity(cfg.k_jav, sim.body_angvel, ref.body_angvel),
        "rh": cfg.w_rh * reward_root_height(cfg.k_rh, sim.body_pos[:, 0, 2], ref.body_pos[:, 0, 2]),
        "contact": cfg.w_contact * penalty_contact_mismatch(sim_feet_contact, ref_contact),
        "smooth": cfg.w_smooth * penalty_action_smoothness(action, prev_action),
        "energy": (cfg.w_energy * penalty_energy(sim.joint_power)).clamp_min(cfg.energy_floor),
    }
    return sum(terms.values()), terms
