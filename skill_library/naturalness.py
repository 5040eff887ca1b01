"""Naturalness statistics of simulated episodes: mean joint power and mean jerk (the stage-4 baselines' comparison).

* joint power (W): ``P_t = sum_i |tau_i qdot_i|`` over the 69 hinges, the quantity the tasks' energy term
  penalises (``SimReadout.joint_power``: the mean over the physics substeps of a control step; from a readout
  without it, :func:`joint_power` of ``actuator_force`` and ``hinge_vel``); an episode's figure is its mean over
  the control steps.
* jerk (m/s^3): the third finite difference of every body's world position over control steps,
  ``|p_t - 3 p_{t-1} + 3 p_{t-2} - p_{t-3}| / dt^3``, averaged over the 24 bodies; an episode's figure is its mean
  over the steps that have three before them in the episode (None for an episode shorter than 4 steps).

:class:`NaturalnessMeter` accumulates both per environment slot of a batched evaluation from the readouts of each
step (before the env's auto-reset), skipping faulted steps (their readout is the restarted state).
"""

from __future__ import annotations

import torch
from torch import Tensor

__all__ = ["joint_power", "jerk", "episode_naturalness", "NaturalnessMeter", "mean_defined"]


def joint_power(torque: Tensor, velocity: Tensor) -> Tensor:
    """``sum_i |tau_i qdot_i|`` over the last axis (W)."""
    return (torque * velocity).abs().sum(-1)


def jerk(positions: Tensor, dt: float) -> Tensor:
    """Positions (T, ..., B, 3) over time -> (T - 3, ...): the third finite difference's norm / dt^3, mean over the B bodies."""
    if positions.shape[0] < 4:
        return positions.new_zeros((0, *positions.shape[1:-2]))
    p = positions
    third = p[3:] - 3 * p[2:-1] + 3 * p[1:-2] - p[:-3]
    return third.norm(dim=-1).mean(-1) / dt**3


def episode_naturalness(positions: Tensor, power: Tensor, dt: float) -> dict[str, float | None]:
    """One episode's ``mean_joint_power`` (mean of ``power`` (T,)) and ``mean_jerk`` (mean of :func:`jerk` of (T, B, 3))."""
    j = jerk(positions.double(), dt)
    return {"mean_joint_power": float(power.double().mean()) if len(power) else None,
            "mean_jerk": float(j.mean()) if len(j) else None}


def mean_defined(values) -> float | None:
    """The mean of the values that are not None (None when there are none)."""
    vals = [float(v) for v in values if v is not None]
    return sum(vals) / len(vals) if vals else None


class NaturalnessMeter:
    """Per environment slot: the running sums of joint power and jerk of its current episode (float64)."""

    def __init__(self, num_envs: int, dt: float):
        self.n, self.dt = num_envs, float(dt)
        self.window: Tensor | None = None  # (N, 3, B, 3) the last three body positions of each slot's episode
        self.filled = torch.zeros(num_envs, dtype=torch.long)
        self.power_sum = torch.zeros(num_envs, dtype=torch.float64)
        self.power_steps = torch.zeros(num_envs, dtype=torch.long)
        self.jerk_sum = torch.zeros(num_envs, dtype=torch.float64)
        self.jerk_steps = torch.zeros(num_envs, dtype=torch.long)

    def update(self, readout) -> None:
        """One control step of every slot (``readout``: the step's SimReadout, before any reset)."""
        pos = readout.body_pos.detach().double()
        power = getattr(readout, "joint_power", None)
        if power is None:
            power = joint_power(readout.actuator_force, readout.hinge_vel)
        faulted = getattr(readout, "faulted", None)
        ok = torch.ones(self.n, dtype=torch.bool) if faulted is None else ~faulted.bool()
        if self.window is None:
            self.window = pos.new_zeros((self.n, 3, *pos.shape[1:]))
        self.power_sum += torch.where(ok, power.detach().double(), torch.zeros((), dtype=torch.float64))
        self.power_steps += ok.long()
        full = ok & (self.filled >= 3)
        if bool(full.any()):
            j = jerk(torch.cat([self.window, pos[:, None]], 1).transpose(0, 1), self.dt)[0]  # (N,)
            self.jerk_sum += torch.where(full, j, torch.zeros((), dtype=torch.float64))
            self.jerk_steps += full.long()
        shifted = torch.cat([self.window[:, 1:], pos[:, None]], 1)
        self.window = torch.where(ok[:, None, None, None], shifted, self.window)
        self.filled = torch.where(ok, (self.filled + 1).clamp(max=3), self.filled)

    def finish(self, i: int) -> dict[str, float | None]:
        """Slot ``i``'s episode figures (``mean_joint_power`` W, ``mean_jerk`` m/s^3; None where undefined); clears the slot."""
        out = {"mean_joint_power": float(self.power_sum[i] / self.power_steps[i]) if self.power_steps[i] else None,
               "mean_jerk": float(self.jerk_sum[i] / self.jerk_steps[i]) if self.jerk_steps[i] else None}
        self.filled[i], self.power_sum[i], self.power_steps[i], self.jerk_sum[i], self.jerk_steps[i] = 0, 0.0, 0, 0.0, 0
        return out
