"""Fused CPU kernels (numba) for the per-step work of the tracking environment.

The torch kernels of :mod:`.body_kinematics` and :mod:`.observations` issue about a hundred
small tensor operations per control step; on a CPU their dispatch and temporaries cost more
than the arithmetic. These kernels do the same computation in one compiled loop per
environment and return the same numbers (to float32 rounding; tests compare them). They
run only on CPU tensors, and only when numba is installed: :func:`available` says whether
they do, and every caller falls back to the torch kernels otherwise (GPU tensors included).

``HETSKILLS_FUSED=0`` turns them off (to compare or to debug).
"""

from __future__ import annotations

import math
import os

import numpy as np
import torch
from torch import Tensor

try:
    import numba
except ImportError:  # pragma: no cover - numba is a declared dependency; the torch path still works without it
    numba = None


def available(*tensors: Tensor) -> bool:
    """Whether the fused kernels apply: numba present, not disabled, every tensor on the CPU."""
    if numba is None or os.environ.get("HETSKILLS_FUSED", "1") == "0":
        return False
    return all(t.device.type == "cpu" for t in tensors)


def _jit(fn):
    return numba.njit(cache=True, nogil=True)(fn) if numba is not None else fn


# -- quaternion helpers (w, x, y, z), on scalars -----------------------------------------------


@_jit
def _qmul(aw, ax, ay, az, bw, bx, by, bz):
    return (aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw)


@_jit
def _qrot(w, x, y, z, vx, vy, vz):
    tx, ty, tz = 2.0 * (y * vz - z * vy), 2.0 * (z * vx - x * vz), 2.0 * (x * vy - y * vx)
    return (vx + w * tx + (y * tz - z * ty), vy + w * ty + (z * tx - x * tz), vz + w * tz + (x * ty - y * tx))


@_jit
def _qmat(q, m):
    """Rotation matrix of the (normalised) quaternion q (4,) into m (3, 3)."""
    n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    n = max(n, 1e-8)
    w, x, y, z = q[0] / n, q[1] / n, q[2] / n, q[3] / n
    m[0, 0] = 1 - 2 * (y * y + z * z)
    m[0, 1] = 2 * (x * y - w * z)
    m[0, 2] = 2 * (x * z + w * y)
    m[1, 0] = 2 * (x * y + w * z)
    m[1, 1] = 1 - 2 * (x * x + z * z)
    m[1, 2] = 2 * (y * z - w * x)
    m[2, 0] = 2 * (x * z - w * y)
    m[2, 1] = 2 * (y * z + w * x)
    m[2, 2] = 1 - 2 * (x * x + y * y)


@_jit
def _heading_inverse(root_q, h):
    """h (3, 3): world -> heading frame (the inverse of the root's yaw about +Z)."""
    w, x, y, z = root_q[0], root_q[1], root_q[2], root_q[3]
    fx, fy = 1 - 2 * (y * y + z * z), 2 * (x * y + w * z)
    n = max(math.sqrt(fx * fx + fy * fy), 1e-8)
    c, s = fx / n, fy / n
    h[0, 0], h[0, 1], h[0, 2] = c, s, 0.0
    h[1, 0], h[1, 1], h[1, 2] = -s, c, 0.0
    h[2, 0], h[2, 1], h[2, 2] = 0.0, 0.0, 1.0


@_jit
def _rotate_into(h, v, out, k):
    out[k] = h[0, 0] * v[0] + h[0, 1] * v[1] + h[0, 2] * v[2]
    out[k + 1] = h[1, 0] * v[0] + h[1, 1] * v[1] + h[1, 2] * v[2]
    out[k + 2] = h[2, 0] * v[0] + h[2, 1] * v[1] + h[2, 2] * v[2]


@_jit
def _six_d_into(m, out, k):
    """First two columns of m, column by column (the project's 6D convention)."""
    out[k], out[k + 1], out[k + 2] = m[0, 0], m[1, 0], m[2, 0]
    out[k + 3], out[k + 4], out[k + 5] = m[0, 1], m[1, 1], m[2, 1]


# -- kernels -------------------------------------------------------------------------------------


@_jit
def _body_state(parents, offsets, root_pos, root_rot, root_vel, root_w_local, hinge_pos, hinge_vel, pos, rot, vel, angvel):
    n, nb = pos.shape[0], pos.shape[1]
    for e in range(n):
        pos[e, 0] = root_pos[e]
        rot[e, 0] = root_rot[e]
        vel[e, 0] = root_vel[e]
        q = root_rot[e]
        w0 = _qrot(q[0], q[1], q[2], q[3], root_w_local[e, 0], root_w_local[e, 1], root_w_local[e, 2])
        for k in range(3):
            angvel[e, 0, k] = w0[k]
        for b in range(1, nb):
            p = parents[b]
            a0, a1, a2 = hinge_pos[e, 3 * (b - 1)], hinge_pos[e, 3 * (b - 1) + 1], hinge_pos[e, 3 * (b - 1) + 2]
            r0, r1, r2 = hinge_vel[e, 3 * (b - 1)], hinge_vel[e, 3 * (b - 1) + 1], hinge_vel[e, 3 * (b - 1) + 2]
            cx, sx = math.cos(0.5 * a0), math.sin(0.5 * a0)
            cy, sy = math.cos(0.5 * a1), math.sin(0.5 * a1)
            cz, sz = math.cos(0.5 * a2), math.sin(0.5 * a2)
            qxy = _qmul(cx, sx, 0.0, 0.0, cy, 0.0, sy, 0.0)
            local = _qmul(qxy[0], qxy[1], qxy[2], qxy[3], cz, 0.0, 0.0, sz)
            # Hinge axes in the parent frame: x, then y turned by qx, then z turned by qx qy.
            ey = _qrot(cx, sx, 0.0, 0.0, 0.0, 1.0, 0.0)
            ez = _qrot(qxy[0], qxy[1], qxy[2], qxy[3], 0.0, 0.0, 1.0)
            lw = (r0 + ey[0] * r1 + ez[0] * r2, ey[1] * r1 + ez[1] * r2, ey[2] * r1 + ez[2] * r2)
            qp = rot[e, p]
            off = _qrot(qp[0], qp[1], qp[2], qp[3], offsets[b, 0], offsets[b, 1], offsets[b, 2])
            for k in range(3):
                pos[e, b, k] = pos[e, p, k] + off[k]
            qb = _qmul(qp[0], qp[1], qp[2], qp[3], local[0], local[1], local[2], local[3])
            for k in range(4):
                rot[e, b, k] = qb[k]
            w = _qrot(qp[0], qp[1], qp[2], qp[3], lw[0], lw[1], lw[2])
            wp = angvel[e, p]
            for k in range(3):
                angvel[e, b, k] = wp[k] + w[k]
            d0, d1, d2 = pos[e, b, 0] - pos[e, p, 0], pos[e, b, 1] - pos[e, p, 1], pos[e, b, 2] - pos[e, p, 2]
            vel[e, b, 0] = vel[e, p, 0] + wp[1] * d2 - wp[2] * d1
            vel[e, b, 1] = vel[e, p, 1] + wp[2] * d0 - wp[0] * d2
            vel[e, b, 2] = vel[e, p, 2] + wp[0] * d1 - wp[1] * d0


@_jit
def _observations(body_pos, body_rot, body_vel, body_angvel, ref_pos, ref_rot, ref_vel, ref_angvel, proprio, goal):
    """proprio (N, 289) and goal (N, K*576), laid out as :mod:`.observations` documents."""
    n, nb = body_pos.shape[0], body_pos.shape[1]
    frames = ref_pos.shape[0]
    h = np.empty((3, 3))
    rb = np.empty((nb, 3, 3))
    rr = np.empty((3, 3))
    m = np.empty((3, 3))
    t = np.empty((3, 3))
    v = np.empty(3)
    per = nb * 3
    for e in range(n):
        _heading_inverse(body_rot[e, 0], h)
        for b in range(nb):
            _qmat(body_rot[e, b], rb[b])
            # proprioception: heading-frame rotation (6D), angular velocity, velocity; root height
            for i in range(3):
                for j in range(3):
                    m[i, j] = h[i, 0] * rb[b, 0, j] + h[i, 1] * rb[b, 1, j] + h[i, 2] * rb[b, 2, j]
            _six_d_into(m, proprio[e], 6 * b)
            _rotate_into(h, body_angvel[e, b], proprio[e], 6 * nb + 3 * b)
            _rotate_into(h, body_vel[e, b], proprio[e], 9 * nb + 3 * b)
        proprio[e, 12 * nb] = body_pos[e, 0, 2]
        for f in range(frames):
            base = f * nb * 24
            for b in range(nb):
                for k in range(3):
                    v[k] = ref_pos[f, e, b, k] - body_pos[e, 0, k]
                _rotate_into(h, v, goal[e], base + 3 * b)
                for k in range(3):
                    v[k] = ref_pos[f, e, b, k] - body_pos[e, b, k]
                _rotate_into(h, v, goal[e], base + per + 3 * b)
                _qmat(ref_rot[f, e, b], rr)
                for i in range(3):  # m = h rr
                    for j in range(3):
                        m[i, j] = h[i, 0] * rr[0, j] + h[i, 1] * rr[1, j] + h[i, 2] * rr[2, j]
                _six_d_into(m, goal[e], base + 2 * per + 6 * b)
                for i in range(3):  # t = m rb^T
                    for j in range(3):
                        t[i, j] = m[i, 0] * rb[b, j, 0] + m[i, 1] * rb[b, j, 1] + m[i, 2] * rb[b, j, 2]
                for i in range(3):  # m = t h^T: the rotation error seen from the heading frame
                    for j in range(3):
                        m[i, j] = t[i, 0] * h[j, 0] + t[i, 1] * h[j, 1] + t[i, 2] * h[j, 2]
                _six_d_into(m, goal[e], base + 2 * per + 6 * nb + 6 * b)
                for k in range(3):
                    v[k] = ref_vel[f, e, b, k] - body_vel[e, b, k]
                _rotate_into(h, v, goal[e], base + 2 * per + 12 * nb + 3 * b)
                for k in range(3):
                    v[k] = ref_angvel[f, e, b, k] - body_angvel[e, b, k]
                _rotate_into(h, v, goal[e], base + 3 * per + 12 * nb + 3 * b)


# -- torch-facing wrappers -------------------------------------------------------------------------


def _np(t: Tensor) -> np.ndarray:
    return t.detach().contiguous().numpy()


def body_state(parents: np.ndarray, offsets: Tensor, root_pos, root_rot, root_vel, root_angvel_local, hinge_pos, hinge_vel):
    """Same as :func:`.body_kinematics.body_state` (float32 tensors)."""
    n, nb = root_pos.shape[0], len(parents)
    f = torch.float32
    pos, rot = torch.empty(n, nb, 3, dtype=f), torch.empty(n, nb, 4, dtype=f)
    vel, angvel = torch.empty(n, nb, 3, dtype=f), torch.empty(n, nb, 3, dtype=f)
    _body_state(
        np.ascontiguousarray(parents, dtype=np.int64), _np(offsets.to(f)), _np(root_pos.to(f)), _np(root_rot.to(f)),
        _np(root_vel.to(f)), _np(root_angvel_local.to(f)), _np(hinge_pos.to(f)), _np(hinge_vel.to(f)),
        pos.numpy(), rot.numpy(), vel.numpy(), angvel.numpy(),
    )
    return pos, rot, vel, angvel


def observations(body_pos, body_rot, body_vel, body_angvel, references: list) -> tuple[Tensor, Tensor]:
    """(proprioception (N, 289), goal features (N, K*576)) of float32 CPU tensors."""
    n, nb = body_pos.shape[:2]
    f = torch.float32
    refs = [torch.stack([getattr(r, name).to(f) for r in references]) for name in ("body_pos", "body_rot", "body_vel", "body_angvel")]
    proprio = torch.empty(n, 12 * nb + 1, dtype=f)
    goal = torch.empty(n, len(references) * 24 * nb, dtype=f)
    _observations(_np(body_pos.to(f)), _np(body_rot.to(f)), _np(body_vel.to(f)), _np(body_angvel.to(f)),
                  *(_np(r) for r in refs), proprio.numpy(), goal.numpy())
    return proprio, goal
