"""Fused CPU kernels (numba) for the per-step work of the tracking environment.

The torch kernels of :mod:`.body_kinematics`, :mod:`.observations`, the backend's readout and
the tracking reward (``skill_library/tracking/rewards.py``) issue about a hundred small tensor operations per control step;
on a CPU their dispatch and temporaries cost more than the arithmetic. These kernels do the
same computation in one compiled loop per environment and return the same numbers (to
float32 rounding; tests compare them):

- :func:`readout`: rollout's final states and substep sensordata -> body poses and
  velocities, hinges, contact forces and flags, actuator forces, joint power;
- :func:`observations`: proprioception and the K goal frames;
- the tracking reward's eight weighted terms and the body position errors live with the
  skill, in ``skill_library/tracking/fused_reward.py``, built from this module's helpers;
- :func:`body_state`: forward kinematics alone.

They run on one thread: split over numba's threads (``parallel=True``) they measured no
faster at N = 256 and slower at N = 1 and 64, where the OpenMP workers' spin-wait takes
the cores from the simulator's own thread pool. They run only on CPU
tensors, and only when numba is installed: :func:`available` says whether they do, and every
caller falls back to the torch kernels otherwise (GPU tensors included).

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


def jit(fn):
    return numba.njit(cache=True, nogil=True)(fn) if numba is not None else fn


# -- quaternion helpers (w, x, y, z), on scalars -----------------------------------------------


@jit
def qmul(aw, ax, ay, az, bw, bx, by, bz):
    return (aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw)


@jit
def _qrot(w, x, y, z, vx, vy, vz):
    tx, ty, tz = 2.0 * (y * vz - z * vy), 2.0 * (z * vx - x * vz), 2.0 * (x * vy - y * vx)
    return (vx + w * tx + (y * tz - z * ty), vy + w * ty + (z * tx - x * tz), vz + w * tz + (x * ty - y * tx))


@jit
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


@jit
def _heading_inverse(root_q, h):
    """h (3, 3): world -> heading frame (the inverse of the root's yaw about +Z)."""
    w, x, y, z = root_q[0], root_q[1], root_q[2], root_q[3]
    fx, fy = 1 - 2 * (y * y + z * z), 2 * (x * y + w * z)
    n = max(math.sqrt(fx * fx + fy * fy), 1e-8)
    c, s = fx / n, fy / n
    h[0, 0], h[0, 1], h[0, 2] = c, s, 0.0
    h[1, 0], h[1, 1], h[1, 2] = -s, c, 0.0
    h[2, 0], h[2, 1], h[2, 2] = 0.0, 0.0, 1.0


@jit
def _rotate_into(h, v, out, k):
    out[k] = h[0, 0] * v[0] + h[0, 1] * v[1] + h[0, 2] * v[2]
    out[k + 1] = h[1, 0] * v[0] + h[1, 1] * v[1] + h[1, 2] * v[2]
    out[k + 2] = h[2, 0] * v[0] + h[2, 1] * v[1] + h[2, 2] * v[2]


@jit
def _six_d_into(m, out, k):
    """First two columns of m, column by column (the project's 6D convention)."""
    out[k], out[k + 1], out[k + 2] = m[0, 0], m[1, 0], m[2, 0]
    out[k + 3], out[k + 4], out[k + 5] = m[0, 1], m[1, 1], m[2, 1]


# -- kernels -------------------------------------------------------------------------------------


@jit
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
            qxy = qmul(cx, sx, 0.0, 0.0, cy, 0.0, sy, 0.0)
            local = qmul(qxy[0], qxy[1], qxy[2], qxy[3], cz, 0.0, 0.0, sz)
            # Hinge axes in the parent frame: x, then y turned by qx, then z turned by qx qy.
            ey = _qrot(cx, sx, 0.0, 0.0, 0.0, 1.0, 0.0)
            ez = _qrot(qxy[0], qxy[1], qxy[2], qxy[3], 0.0, 0.0, 1.0)
            lw = (r0 + ey[0] * r1 + ez[0] * r2, ey[1] * r1 + ez[1] * r2, ey[2] * r1 + ez[2] * r2)
            qp = rot[e, p]
            off = _qrot(qp[0], qp[1], qp[2], qp[3], offsets[b, 0], offsets[b, 1], offsets[b, 2])
            for k in range(3):
                pos[e, b, k] = pos[e, p, k] + off[k]
            qb = qmul(qp[0], qp[1], qp[2], qp[3], local[0], local[1], local[2], local[3])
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


@jit
def _observations(body_pos, body_rot, body_vel, body_angvel, ref_pos, ref_rot, ref_vel, ref_angvel, proprio, goal):
    """proprio (N, 289) and goal (N, K*576), laid out as :mod:`.observations` documents."""
    nb = body_pos.shape[1]
    frames = ref_pos.shape[0]
    h = np.empty((3, 3))
    rb = np.empty((nb, 3, 3))
    rr = np.empty((3, 3))
    m = np.empty((3, 3))
    t = np.empty((3, 3))
    v = np.empty(3)
    per = nb * 3
    for e in range(body_pos.shape[0]):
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


@jit
def _readout(states, sensor, qpos0, qvel0, root_qpos, root_qvel, hinge_qpos, hinge_qvel, contact_adr, force_adr, jointvel_adr,
             parents, offsets, root_pos, root_rot, root_vel, root_w, hinge_pos, hinge_vel, body_pos, body_rot, body_vel, body_angvel,
             contact_force, in_contact, actuator_force, joint_power, time):
    """SimReadout arrays of ``mujoco.rollout``'s final states (N, state size) and its substeps'
    sensordata (N, substeps, nsensordata), as :class:`..mujoco_backend.MujocoBackend` documents."""
    substeps = sensor.shape[1]
    inv = 1.0 / substeps
    for e in range(states.shape[0]):
        s = states[e]
        for k in range(3):
            root_pos[e, k] = s[qpos0 + root_qpos + k]
            root_vel[e, k] = s[qvel0 + root_qvel + k]
            root_w[e, k] = s[qvel0 + root_qvel + 3 + k]
        for k in range(4):
            root_rot[e, k] = s[qpos0 + root_qpos + 3 + k]
        for j in range(hinge_qpos.shape[0]):
            hinge_pos[e, j] = s[qpos0 + hinge_qpos[j]]
            hinge_vel[e, j] = s[qvel0 + hinge_qvel[j]]
        time[e] = s[0]
        for b in range(contact_adr.shape[0]):
            a = contact_adr[b]
            touching = False
            f0, f1, f2 = 0.0, 0.0, 0.0
            for t in range(substeps):
                touching = touching or sensor[e, t, a] > 0.0
                f0 += sensor[e, t, a + 1]
                f1 += sensor[e, t, a + 2]
                f2 += sensor[e, t, a + 3]
            in_contact[e, b] = touching
            contact_force[e, b, 0], contact_force[e, b, 1], contact_force[e, b, 2] = f0 * inv, f1 * inv, f2 * inv
        power = 0.0
        for j in range(force_adr.shape[0]):
            total = 0.0
            for t in range(substeps):
                f = sensor[e, t, force_adr[j]]
                total += f
                power += abs(f * sensor[e, t, jointvel_adr[j]])
            actuator_force[e, j] = total * inv
        joint_power[e] = power * inv
    _body_state(parents, offsets, root_pos, root_rot, root_vel, root_w, hinge_pos, hinge_vel, body_pos, body_rot, body_vel, body_angvel)


# -- torch-facing wrappers -------------------------------------------------------------------------


def as_numpy(t: Tensor) -> np.ndarray:
    return (t.detach() if t.requires_grad else t).contiguous().numpy()


def body_state(parents: np.ndarray, offsets: Tensor, root_pos, root_rot, root_vel, root_angvel_local, hinge_pos, hinge_vel):
    """Same as :func:`.body_kinematics.body_state` (float32 tensors)."""
    n, nb = root_pos.shape[0], len(parents)
    f = torch.float32
    pos, rot = torch.empty(n, nb, 3, dtype=f), torch.empty(n, nb, 4, dtype=f)
    vel, angvel = torch.empty(n, nb, 3, dtype=f), torch.empty(n, nb, 3, dtype=f)
    _body_state(
        np.ascontiguousarray(parents, dtype=np.int64), as_numpy(offsets.to(f)), as_numpy(root_pos.to(f)), as_numpy(root_rot.to(f)),
        as_numpy(root_vel.to(f)), as_numpy(root_angvel_local.to(f)), as_numpy(hinge_pos.to(f)), as_numpy(hinge_vel.to(f)),
        pos.numpy(), rot.numpy(), vel.numpy(), angvel.numpy(),
    )
    return pos, rot, vel, angvel


REFERENCE_FIELDS = ("body_pos", "body_rot", "body_vel", "body_angvel")


def _stacked(references, name: str, n: int) -> Tensor:
    """(K, N, ...) field ``name`` of the K references: a list of K states, or one state of their K * N rows, k-major."""
    if isinstance(references, (list, tuple)):
        return torch.stack([getattr(r, name) for r in references])
    rows = getattr(references, name)
    return rows.reshape((-1, n) + tuple(rows.shape[1:]))


def observations(body_pos, body_rot, body_vel, body_angvel, references) -> tuple[Tensor, Tensor]:
    """(proprioception (N, 289), goal features (N, K*576)) of float32 CPU tensors; ``references`` as
    :func:`.observations.reference_frames` takes them."""
    n, nb = body_pos.shape[:2]
    f = torch.float32
    refs = [_stacked(references, name, n).to(f) for name in REFERENCE_FIELDS]
    proprio = torch.empty(n, 12 * nb + 1, dtype=f)
    goal = torch.empty(n, refs[0].shape[0] * 24 * nb, dtype=f)
    _observations(as_numpy(body_pos.to(f)), as_numpy(body_rot.to(f)), as_numpy(body_vel.to(f)), as_numpy(body_angvel.to(f)),
                  *(as_numpy(r) for r in refs), proprio.numpy(), goal.numpy())
    return proprio, goal


def readout(states: np.ndarray, sensor: np.ndarray, model, parents: np.ndarray, offsets: Tensor) -> dict[str, Tensor]:
    """The humanoid's SimReadout fields (float32 tensors, ``in_contact`` bool) of rollout's
    final ``states`` (N, state size) and ``sensor`` (N, substeps, nsensordata); ``model`` a SimModel."""
    n, nh, nb = states.shape[0], len(model.hinge_qpos), len(parents)
    f = torch.float32
    out = {
        "root_pos": torch.empty(n, 3, dtype=f), "root_rot": torch.empty(n, 4, dtype=f), "root_vel": torch.empty(n, 3, dtype=f),
        "root_w": torch.empty(n, 3, dtype=f), "hinge_pos": torch.empty(n, nh, dtype=f), "hinge_vel": torch.empty(n, nh, dtype=f),
        "body_pos": torch.empty(n, nb, 3, dtype=f), "body_rot": torch.empty(n, nb, 4, dtype=f), "body_vel": torch.empty(n, nb, 3, dtype=f),
        "body_angvel": torch.empty(n, nb, 3, dtype=f), "contact_force": torch.empty(n, nb, 3, dtype=f),
        "in_contact": torch.empty(n, nb, dtype=torch.bool), "actuator_force": torch.empty(n, len(model.force_adr), dtype=f),
        "joint_power": torch.empty(n, dtype=f), "time": torch.empty(n, dtype=f),
    }
    nq = model.mj.nq
    _readout(
        np.ascontiguousarray(states), np.ascontiguousarray(sensor), 1, 1 + nq, model.root_qpos, model.root_qvel,
        *(np.ascontiguousarray(a, dtype=np.int64) for a in (model.hinge_qpos, model.hinge_qvel, model.contact_adr, model.force_adr,
                                                           model.jointvel_adr, parents)),
        as_numpy(offsets.to(f)), *(t.numpy() for t in out.values()),
    )
    for name in ("root_pos", "root_rot", "root_vel", "root_w"):
        del out[name]
    return out
