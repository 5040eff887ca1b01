"""Observation kernels of the paper's §Model Representation (pure, batched torch functions).

``delta_r(x)``: x expressed in the current root's *heading* frame (yaw only, so pitch and
roll stay observable); ``delta_g(x)``: target minus current, in the same frame. Rotations
are 6D (first two matrix columns). All 24 bodies are observed.

Proprioception ``s_t = (delta_r(theta), theta_dot, delta_r(v), h_root)``, 289 values:
  body rotations in the heading frame (24 x 6), body angular velocities (24 x 3),
  body linear velocities (24 x 3), both in the heading frame, root height (1).
Goal feature of one future frame ``f = (delta_r(p^), delta_g(p), delta_r(theta^),
delta_g(theta), delta_g(v), delta_g(theta_dot))``, 576 values:
  target positions relative to the root (24 x 3), position errors (24 x 3), target
  rotations (24 x 6), rotation errors ``theta^ theta^-1`` (24 x 6), linear and angular
  velocity errors (24 x 3 each); all in the current heading frame.
"""

from __future__ import annotations

from types import SimpleNamespace

import torch
from torch import Tensor

from ..character import rotations as R
from ..character.skeleton import NUM_BODIES
from . import fused_kernels

PROPRIO_DIM = NUM_BODIES * (6 + 3 + 3) + 1  # 289
GOAL_FRAME_DIM = NUM_BODIES * (3 + 3 + 6 + 6 + 3 + 3)  # 576


def heading_inverse(root_rot: Tensor) -> Tensor:
    """(N, 4) inverse of the root's yaw rotation."""
    return R.quat_conjugate(R.heading_quat(root_rot))


def _to_heading(h_inv: Tensor, v: Tensor) -> Tensor:
    """Rotate vectors (N, J, 3) by h_inv (N, 4)."""
    return R.quat_rotate(h_inv.unsqueeze(-2).expand(v.shape[:-1] + (4,)), v)


def _rot_to_heading(h_inv: Tensor, q: Tensor) -> Tensor:
    return R.quat_mul(h_inv.unsqueeze(-2).expand(q.shape), q)


def proprioception(body_pos: Tensor, body_rot: Tensor, body_vel: Tensor, body_angvel: Tensor) -> Tensor:
    """(N, 289) ``s_t``; inputs (N, 24, 3|4) in the world frame."""
    h_inv = heading_inverse(body_rot[:, 0])
    rot6 = R.quat_to_6d(_rot_to_heading(h_inv, body_rot))
    angvel = _to_heading(h_inv, body_angvel)
    vel = _to_heading(h_inv, body_vel)
    height = body_pos[:, 0, 2:3]
    n = body_pos.shape[0]
    return torch.cat([rot6.reshape(n, -1), angvel.reshape(n, -1), vel.reshape(n, -1), height], dim=-1)


def select_bodies(readout, rows: Tensor | None = None) -> tuple[Tensor, Tensor, Tensor, Tensor]:
    """The humanoid's (body_pos, body_rot, body_vel, body_angvel) of a readout, of ``rows`` (default all)."""
    bodies = readout.body_pos, readout.body_rot, readout.body_vel, readout.body_angvel
    return bodies if rows is None else tuple(b[rows] for b in bodies)


def goal_frame(
    body_pos: Tensor, body_rot: Tensor, body_vel: Tensor, body_angvel: Tensor,
    ref_pos: Tensor, ref_rot: Tensor, ref_vel: Tensor, ref_angvel: Tensor,
) -> Tensor:
    """(N, 576) feature of one reference frame against the current state."""
    h_inv = heading_inverse(body_rot[:, 0])
    root = body_pos[:, :1]
    rel_target = _to_heading(h_inv, ref_pos - root)
    pos_err = _to_heading(h_inv, ref_pos - body_pos)
    target_rot = R.quat_to_6d(_rot_to_heading(h_inv, ref_rot))
    # Rotation error theta^ theta^-1 seen from the heading frame: h^-1 (q^ q^-1) h.
    diff = R.quat_mul(ref_rot, R.quat_conjugate(body_rot))
    h = R.quat_conjugate(h_inv).unsqueeze(-2).expand(diff.shape)
    rot_err = R.quat_to_6d(R.quat_mul(_rot_to_heading(h_inv, diff), h))
    vel_err = _to_heading(h_inv, ref_vel - body_vel)
    angvel_err = _to_heading(h_inv, ref_angvel - body_angvel)
    n = body_pos.shape[0]
    parts = (rel_target, pos_err, target_rot, rot_err, vel_err, angvel_err)
    return torch.cat([p.reshape(n, -1) for p in parts], dim=-1)


def reference_frames(references, n: int) -> list:
    """The K reference states of ``references``: a list of them (``MotionState``-like objects with
    body_pos/body_rot/body_vel/body_angvel), or one such state holding them as blocks of ``n`` rows,
    frame k at rows k * n .. k * n + n - 1 (then views of its rows)."""
    if isinstance(references, (list, tuple)):
        return list(references)
    names = fused_kernels.REFERENCE_FIELDS
    return [SimpleNamespace(**{name: getattr(references, name)[b : b + n] for name in names}) for b in range(0, references.body_pos.shape[0], n)]


def goal_features(state, references) -> Tensor:
    """(N, K * 576): :func:`goal_frame` of each of the K reference states (:func:`reference_frames`) against ``state``."""
    return torch.cat(
        [
            goal_frame(state.body_pos, state.body_rot, state.body_vel, state.body_angvel, r.body_pos, r.body_rot, r.body_vel, r.body_angvel)
            for r in reference_frames(references, state.body_pos.shape[0])
        ],
        dim=-1,
    )


def tracking_features(state, references) -> tuple[Tensor, Tensor]:
    """(proprioception (N, 289), goal features (N, K * 576)) of ``state`` (body_pos/rot/vel/angvel)
    against the K references (:func:`reference_frames`): one fused CPU kernel where it applies
    (:mod:`.fused_kernels`), else :func:`proprioception` and :func:`goal_features`."""
    positions = [r.body_pos for r in references] if isinstance(references, (list, tuple)) else [references.body_pos]
    if fused_kernels.available(state.body_pos, *positions):
        return fused_kernels.observations(state.body_pos, state.body_rot, state.body_vel, state.body_angvel, references)
    return proprioception(state.body_pos, state.body_rot, state.body_vel, state.body_angvel), goal_features(state, references)
