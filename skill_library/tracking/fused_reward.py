"""The tracking reward as one fused CPU kernel (numba): the same terms as :mod:`.rewards`, tested term by term.

See :mod:`hetskills_runtime.sim.fused_kernels` for why fused kernels exist and when they run.
"""

from __future__ import annotations

import math

import numpy as np
import torch
from torch import Tensor

from hetskills_runtime.sim.fused_kernels import as_numpy, jit, qmul

from .rewards import EXP_TERM_NAMES, TERM_NAMES


@jit
def _tracking_reward(scales, coefficients, energy_floor, body_pos, body_rot, body_vel, body_angvel, ref_pos, ref_rot, ref_vel,
                     ref_angvel, in_contact, feet, ref_contact, action, prev_action, joint_power, terms, max_error, mean_error):
    """The weighted terms (8, N) of :func:`..tasks.tracking_rewards.tracking_reward` (same order,
    same formulas) and each environment's largest and mean body position error (m). ``scales`` (8,)
    are the weights in ``TERM_NAMES`` order, ``coefficients`` (5,) the exp terms' k in that order."""
    w_gp, w_gr, w_jv, w_jav, w_rh = scales[0], scales[1], scales[2], scales[3], scales[4]
    w_contact, w_smooth, w_energy = scales[5], scales[6], scales[7]
    k_gp, k_gr, k_jv, k_jav, k_rh = coefficients[0], coefficients[1], coefficients[2], coefficients[3], coefficients[4]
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
            dq = qmul(q[0], q[1], q[2], q[3], p[0], -p[1], -p[2], -p[3])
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



def tracking_reward(cfg, sim, ref, feet: np.ndarray, action: Tensor, prev_action: Tensor) -> tuple[Tensor, Tensor, Tensor]:
    """(weighted terms (8, N) in the order of ``tracking_rewards.TERM_NAMES``, largest body error (N,),
    mean body error (N,)); ``cfg`` a TrackingRewardConfig, ``sim`` a SimReadout, ``ref`` a MotionState,
    ``feet`` (2, bodies per foot) body indices. The weights are read from ``cfg.scales`` and
    ``cfg.coefficients`` by term name."""
    n = sim.body_pos.shape[0]
    f = torch.float32
    scales = np.array([float(cfg.scales[name]) for name in TERM_NAMES])
    coefficients = np.array([float(cfg.coefficients[name]) for name in EXP_TERM_NAMES])
    terms, worst, mean = torch.empty(len(TERM_NAMES), n, dtype=f), torch.empty(n, dtype=f), torch.empty(n, dtype=f)
    _tracking_reward(
        scales, coefficients, float(cfg.energy_floor), *(as_numpy(t.to(f)) for t in (sim.body_pos, sim.body_rot, sim.body_vel, sim.body_angvel, ref.body_pos, ref.body_rot, ref.body_vel, ref.body_angvel)),
        as_numpy(sim.in_contact), np.ascontiguousarray(feet, dtype=np.int64), as_numpy(ref.contacts_smooth.to(f)), as_numpy(action.to(f)),
        as_numpy(prev_action.to(f)), as_numpy(sim.joint_power.to(f)), terms.numpy(), worst.numpy(), mean.numpy(),
    )
    return terms, worst, mean
