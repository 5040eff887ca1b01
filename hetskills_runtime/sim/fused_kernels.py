"""Fused CPU kernels (numba) for the per-step work of the tracking environment.

The torch kernels of :mod:`.body_kinematics`, :mod:`.observations`, the backend's readout and
:mod:`.tasks.tracking_rewards` issue about a hundred small tensor operations per control step;
on a CPU their dispatch and temporaries cost more than the arithmetic. These kernels do the
same computation in one compiled loop per environment and return the same numbers (to
float32 rounding; tests compare them):

- :func:`readout`: rollout's final states and substep sensordata -> body poses and
  velocities, hinges, contact forces and flags, actuator forces, joint power;
- :func:`observations`: proprioception and the K goal frames;
- :func:`tracking_reward`: the eight weighted reward terms and the body position errors
  (early termination);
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


@_jit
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


@_jit
def _tracking_reward(coef, body_pos, body_rot, body_vel, body_angvel, ref_pos, ref_rot, ref_vel, ref_angvel, in_contact, feet,
                     ref_contact, action, prev_action, joint_power, terms, max_error, mean_error):
    """The weighted terms (8, N) of :func:`..tasks.tracking_rewards.tracking_reward` (same order,
    same formulas) and each environment's largest and mean body position error (m)."""
    w_gp, w_gr, w_jv, w_jav, w_rh = coef[0], coef[1], coef[2], coef[3], coef[4]
    k_gp, k_gr, k_jv, k_jav, k_rh = coef[5], coef[6], coef[7], coef[8], coef[9]
    w_contact, w_smooth, w_energy, energy_floor = coef[10], coef[11], coef[12], coef[13]
    n, nb = body_pos.shape[0], body_pos.shape[1]
    for e in range(n):
        gp, gr, jv, jav, worst, mean = 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
        for b in range(nb):
            sq = 0.0
            for k in range(3):
                d = ref_pos[e, b, k] - body_pos[e, b, k]
                sq += d * d
                d = ref_vel[e, b, k] - body_vel[e, b, k]
                jv += d * d
                d = ref_angvel[e, b, k] - body_angvel[e, b, k]
                jav += d * d
            gp += sq
            dist = math.sqrt(sq)
            worst = max(worst, dist)
            mean += dist
            q, p = ref_rot[e, b], body_rot[e, b]
            dq = _qmul(q[0], q[1], q[2], q[3], p[0], -p[1], -p[2], -p[3])
            angle = 2.0 * math.atan2(math.sqrt(dq[1] * dq[1] + dq[2] * dq[2] + dq[3] * dq[3]), abs(dq[0]))
            gr += angle * angle
        dh = ref_pos[e, 0, 2] - body_pos[e, 0, 2]
        mismatch = 0.0
        for f in range(feet.shape[0]):
            touching = 0.0
            for j in range(feet.shape[1]):
                if in_contact[e, feet[f, j]]:
                    touching = 1.0
            mismatch += abs(touching - ref_contact[e, f])
        smooth = 0.0
        for j in range(action.shape[1]):
            d = action[e, j] - prev_action[e, j]
            smooth += d * d
        terms[0, e] = w_gp * math.exp(-k_gp * gp / nb)
        terms[1, e] = w_gr * math.exp(-k_gr * gr / nb)
        terms[2, e] = w_jv * math.exp(-k_jv * jv / nb)
        terms[3, e] = w_jav * math.exp(-k_jav * jav / nb)
        terms[4, e] = w_rh * math.exp(-k_rh * dh * dh)
        terms[5, e] = w_contact * mismatch / feet.shape[0]
        terms[6, e] = w_smooth * smooth
        terms[7, e] = max(w_energy * joint_power[e], energy_floor)
        max_error[e], mean_error[e] = worst, mean / nb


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
        _np(offsets.to(f)), *(t.numpy() for t in out.values()),
    )
    for name in ("root_pos", "root_rot", "root_vel", "root_w"):
        del out[name]
    return out


def tracking_reward(cfg, sim, ref, feet: np.ndarray, action: Tensor, prev_action: Tensor) -> tuple[Tensor, Tensor, Tensor]:
    """(weighted terms (8, N) in the order of ``tracking_rewards.TERM_NAMES``, largest body error (N,),
    mean body error (N,)); ``cfg`` a TrackingRewardConfig, ``sim`` a SimReadout, ``ref`` a MotionState,
    ``feet`` (2, bodies per foot) body indices."""
    n = sim.body_pos.shape[0]
    f = torch.float32
    coef = np.array([cfg.w_gp, cfg.w_gr, cfg.w_jv, cfg.w_jav, cfg.w_rh, cfg.k_gp, cfg.k_gr, cfg.k_jv, cfg.k_jav, cfg.k_rh,
                     cfg.w_contact, cfg.w_smooth, cfg.w_energy, cfg.energy_floor])
    terms, worst, mean = torch.empty(8, n, dtype=f), torch.empty(n, dtype=f), torch.empty(n, dtype=f)
    _tracking_reward(
        coef, *(_np(t.to(f)) for t in (sim.body_pos, sim.body_rot, sim.body_vel, sim.body_angvel, ref.body_pos, ref.body_rot, ref.body_vel, ref.body_angvel)),
        _np(sim.in_contact), np.ascontiguousarray(feet, dtype=np.int64), _np(ref.contacts_smooth.to(f)), _np(action.to(f)),
        _np(prev_action.to(f)), _np(sim.joint_power.to(f)), terms.numpy(), worst.numpy(), mean.numpy(),
    )
    return terms, worst, mean
