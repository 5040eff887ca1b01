"""Rotation conversions as batched torch functions.

Conventions used throughout the project:
- quaternions are ``(w, x, y, z)``, as in MuJoCo, and act on column vectors;
- ``quat_mul(a, b)`` is the rotation ``a`` after ``b`` (``R(a) @ R(b)``);
- the 6D representation is the first two *columns* of the rotation matrix
  (Zhou et al. 2019), flattened as ``(r00, r10, r20, r01, r11, r21)``;
- Euler "xyz" angles are intrinsic: ``R = Rx(a) @ Ry(b) @ Rz(c)``, which is what a
  body with three hinges about its local x, y and z axes (in that order) produces.

Every function accepts any leading batch shape.
"""

from __future__ import annotations

import torch
from torch import Tensor

_EPS = 1e-8


def quat_normalize(q: Tensor) -> Tensor:
    return q / q.norm(dim=-1, keepdim=True).clamp_min(_EPS)


def quat_conjugate(q: Tensor) -> Tensor:
    return torch.cat([q[..., :1], -q[..., 1:]], dim=-1)


def quat_mul(a: Tensor, b: Tensor) -> Tensor:
    # Scalar-vector form (w = aw bw - av.bv, v = aw bv + bw av + av x bv): few, larger ops.
    aw, av = a[..., :1], a[..., 1:]
    bw, bv = b[..., :1], b[..., 1:]
    w = aw * bw - (av * bv).sum(-1, keepdim=True)
    v = aw * bv + bw * av + torch.linalg.cross(av, bv)
    return torch.cat([w, v], dim=-1)


def quat_rotate(q: Tensor, v: Tensor) -> Tensor:
    """Rotates vectors ``v`` (..., 3) by unit quaternions ``q`` (..., 4)."""
    w = q[..., :1]
    u = q[..., 1:]
    t = 2.0 * torch.cross(u, v, dim=-1)
    return v + w * t + torch.cross(u, t, dim=-1)


def quat_rotate_inverse(q: Tensor, v: Tensor) -> Tensor:
    return quat_rotate(quat_conjugate(q), v)


def quat_positive_w(q: Tensor) -> Tensor:
    """The same rotation with a non-negative real part (a canonical sign)."""
    return torch.where(q[..., :1] < 0, -q, q)


def quat_to_matrix(q: Tensor) -> Tensor:
    q = quat_normalize(q)
    w, x, y, z = q.unbind(-1)
    m = torch.stack(
        [
            1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
            2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
            2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y),
        ],
        dim=-1,
    )
    return m.reshape(q.shape[:-1] + (3, 3))


def matrix_to_quat(m: Tensor) -> Tensor:
    """Rotation matrices (..., 3, 3) to unit quaternions with w >= 0 (Shepperd's method)."""
    m00, m11, m22 = m[..., 0, 0], m[..., 1, 1], m[..., 2, 2]
    # Four candidate solutions; pick the numerically best one per element.
    candidates = torch.stack(
        [
            torch.stack([1 + m00 + m11 + m22, m[..., 2, 1] - m[..., 1, 2], m[..., 0, 2] - m[..., 2, 0], m[..., 1, 0] - m[..., 0, 1]], -1),
            torch.stack([m[..., 2, 1] - m[..., 1, 2], 1 + m00 - m11 - m22, m[..., 0, 1] + m[..., 1, 0], m[..., 0, 2] + m[..., 2, 0]], -1),
            torch.stack([m[..., 0, 2] - m[..., 2, 0], m[..., 0, 1] + m[..., 1, 0], 1 - m00 + m11 - m22, m[..., 1, 2] + m[..., 2, 1]], -1),
            torch.stack([m[..., 1, 0] - m[..., 0, 1], m[..., 0, 2] + m[..., 2, 0], m[..., 1, 2] + m[..., 2, 1], 1 - m00 - m11 + m22], -1),
        ],
        dim=-2,
    )
    diag = torch.stack([1 + m00 + m11 + m22, 1 + m00 - m11 - m22, 1 - m00 + m11 - m22, 1 - m00 - m11 + m22], -1)
    best = diag.argmax(dim=-1, keepdim=True)
    q = torch.gather(candidates, -2, best.unsqueeze(-1).expand(best.shape[:-1] + (1, 4))).squeeze(-2)
    return quat_positive_w(quat_normalize(q))


def axis_angle_to_quat(aa: Tensor) -> Tensor:
    angle = aa.norm(dim=-1, keepdim=True)
    half = 0.5 * angle
    # sin(x/2)/x, with its limit 1/2 near zero.
    scale = torch.where(angle > 1e-6, torch.sin(half) / angle.clamp_min(1e-12), 0.5 - angle * angle / 48.0)
    return torch.cat([torch.cos(half), aa * scale], dim=-1)


def quat_to_axis_angle(q: Tensor) -> Tensor:
    q = quat_positive_w(quat_normalize(q))
    sin_half = q[..., 1:].norm(dim=-1, keepdim=True)
    angle = 2.0 * torch.atan2(sin_half, q[..., :1])
    scale = torch.where(sin_half > 1e-6, angle / sin_half.clamp_min(1e-12), 2.0 + sin_half * sin_half / 3.0)
    return q[..., 1:] * scale


def axis_angle_to_matrix(aa: Tensor) -> Tensor:
    return quat_to_matrix(axis_angle_to_quat(aa))


def matrix_to_6d(m: Tensor) -> Tensor:
    return m[..., :, :2].transpose(-1, -2).reshape(m.shape[:-2] + (6,))


def rot6d_to_matrix(d6: Tensor) -> Tensor:
    """Gram-Schmidt on the two stored columns; any 6-vector gives a valid rotation."""
    a1, a2 = d6[..., :3], d6[..., 3:]
    b1 = a1 / a1.norm(dim=-1, keepdim=True).clamp_min(_EPS)
    a2 = a2 - (b1 * a2).sum(-1, keepdim=True) * b1
    b2 = a2 / a2.norm(dim=-1, keepdim=True).clamp_min(_EPS)
    b3 = torch.cross(b1, b2, dim=-1)
    return torch.stack([b1, b2, b3], dim=-1)


def quat_to_6d(q: Tensor) -> Tensor:
    return matrix_to_6d(quat_to_matrix(q))


def rot6d_to_quat(d6: Tensor) -> Tensor:
    return matrix_to_quat(rot6d_to_matrix(d6))


def quat_from_axis_and_angle(axis: Tensor, angle: Tensor) -> Tensor:
    """``axis`` (..., 3) unit, ``angle`` (...)."""
    half = 0.5 * angle.unsqueeze(-1)
    return torch.cat([torch.cos(half), axis * torch.sin(half)], dim=-1)


def _axis_quat(angle: Tensor, axis: int) -> Tensor:
    half = 0.5 * angle
    zeros = torch.zeros_like(half)
    parts = [zeros, zeros, zeros]
    parts[axis] = torch.sin(half)
    return torch.stack([torch.cos(half), *parts], dim=-1)


def euler_xyz_to_quat(angles: Tensor) -> Tensor:
    """Intrinsic x-y-z angles (..., 3): ``q = qx(a) * qy(b) * qz(c)``."""
    qx = _axis_quat(angles[..., 0], 0)
    qy = _axis_quat(angles[..., 1], 1)
    qz = _axis_quat(angles[..., 2], 2)
    return quat_mul(quat_mul(qx, qy), qz)


def matrix_to_euler_xyz(m: Tensor) -> Tensor:
    """Inverse of :func:`euler_xyz_to_quat` for ``b`` in [-pi/2, pi/2].

    With ``R = Rx(a) Ry(b) Rz(c)``: ``R[0,2] = sin b``, ``R[1,2] = -sin a cos b``,
    ``R[2,2] = cos a cos b``, ``R[0,1] = -cos b sin c``, ``R[0,0] = cos b cos c``.
    """
    sin_b = m[..., 0, 2].clamp(-1.0, 1.0)
    a = torch.atan2(-m[..., 1, 2], m[..., 2, 2])
    b = torch.asin(sin_b)
    c = torch.atan2(-m[..., 0, 1], m[..., 0, 0])
    return torch.stack([a, b, c], dim=-1)


def quat_to_euler_xyz(q: Tensor) -> Tensor:
    return matrix_to_euler_xyz(quat_to_matrix(q))


def quat_slerp(a: Tensor, b: Tensor, t: Tensor) -> Tensor:
    """Spherical interpolation; ``t`` broadcasts against ``a[..., :1]``."""
    cos = (a * b).sum(-1, keepdim=True)
    b = torch.where(cos < 0, -b, b)
    cos = cos.abs().clamp(max=1.0)
    theta = torch.acos(cos)
    sin = torch.sin(theta)
    near = sin < 1e-6
    safe_sin = torch.where(near, torch.ones_like(sin), sin)
    wa = torch.where(near, 1.0 - t, torch.sin((1.0 - t) * theta) / safe_sin)
    wb = torch.where(near, t, torch.sin(t * theta) / safe_sin)
    return quat_normalize(wa * a + wb * b)


def quat_angle(q: Tensor) -> Tensor:
    """Rotation angle in [0, pi] of each quaternion."""
    return 2.0 * torch.atan2(q[..., 1:].norm(dim=-1), q[..., 0].abs())


def heading_angle(q: Tensor) -> Tensor:
    """Yaw about world Z of the body's forward (+x) axis."""
    forward = quat_rotate(q, torch.tensor([1.0, 0.0, 0.0], dtype=q.dtype, device=q.device).expand(q.shape[:-1] + (3,)))
    return torch.atan2(forward[..., 1], forward[..., 0])


def heading_quat(q: Tensor) -> Tensor:
    """The yaw-only part of ``q``: rotation about world Z by :func:`heading_angle`."""
    yaw = heading_angle(q)
    axis = torch.tensor([0.0, 0.0, 1.0], dtype=q.dtype, device=q.device).expand(q.shape[:-1] + (3,))
    return quat_from_axis_and_angle(axis, yaw)


def quat_to_angular_velocity(q0: Tensor, q1: Tensor, dt: float) -> Tensor:
    """World-frame angular velocity taking ``q0`` to ``q1`` in ``dt`` seconds."""
    dq = quat_positive_w(quat_mul(q1, quat_conjugate(q0)))
    return quat_to_axis_angle(dq) / dt


def quat_mean(q: Tensor, dim: int = 0) -> Tensor:
    """Chordal L2 mean of unit quaternions along ``dim`` (eigenvector of sum q q^T)."""
    q = torch.movedim(q, dim, -2)
    m = q.transpose(-1, -2) @ q
    _, vecs = torch.linalg.eigh(m)
    return quat_positive_w(vecs[..., :, -1])
