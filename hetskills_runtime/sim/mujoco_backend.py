"""The ``mujoco`` CPU backend: all environments' substeps in one ``mujoco.rollout`` call.

``rollout`` steps every environment on a persistent C++ thread pool (one ``MjData`` per
thread), so no Python runs per environment or per substep. Body poses and velocities are
computed from the returned ``qpos``/``qvel`` by :func:`~.body_kinematics.body_state`
(exact; sensordata lags one substep behind the returned state). Contact forces and joint
power come from the substeps' sensordata, which is what each substep applied; so do the hands'
contact forces on the free objects (``SimReadout.hand_force``, from the hand-object contact sensors
that :class:`~.model.SimModel` adds for each free object).

Faults: an environment whose targets are not finite holds its current pose for the step;
one whose state diverged (non-finite, exploding velocity, or reset by MuJoCo's own
divergence check, seen as a wrong clock) is put back into its last reset state. Both are
flagged in :attr:`SimReadout.faulted` and the other environments carry on.
"""

from __future__ import annotations

import os
from dataclasses import fields

import mujoco
import numpy as np
import torch
from mujoco import rollout as mj_rollout
from torch import Tensor

from ..character import rotations as R
from ..character.skeleton import smpl_skeleton
from .backend import HumanoidState, SimBackend, SimReadout, hand_contact_force, object_states, object_touch_counts
from . import fused_kernels
from .body_kinematics import body_state
from .model import SimModel

MAX_QVEL = 1e3  # rad/s or m/s; beyond this an environment has diverged


class MujocoBackend(SimBackend):
    name = "mujoco"

    def __init__(self, model: SimModel, num_envs: int, seed: int = 0, threads: int | None = None):
        super().__init__(model, num_envs, seed)
        m = model.mj
        self.threads = max(1, min(threads or os.cpu_count() or 1, num_envs))
        self.datas = [mujoco.MjData(m) for _ in range(self.threads)]
        template = mujoco.MjData(m)
        mujoco.mj_forward(m, template)
        self.template = np.empty(model.state_size)
        mujoco.mj_getState(m, template, self.template, model.state_spec)
        self.qpos_slice = slice(1, 1 + m.nq)
        self.qvel_slice = slice(1 + m.nq, 1 + m.nq + m.nv)
        self.states = np.tile(self.template, (num_envs, 1))
        self.reset_states = self.states.copy()
        self.substeps = model.config.substeps
        self.dt = float(m.opt.timestep)
        self._out_state = np.empty((num_envs, self.substeps, model.state_size))
        self._out_sensor = np.empty((num_envs, self.substeps, m.nsensordata))
        self._out_sensor[:] = 0.0
        self._faulted = np.zeros(num_envs, dtype=bool)
        self._offsets = torch.as_tensor(smpl_skeleton().offsets, dtype=torch.float32)
        self._parents = smpl_skeleton().parents
        # Controls per substep: ctrl, then mocap positions and quaternions (rollout's control_spec).
        self.control_spec = mujoco.mjtState.mjSTATE_CTRL
        if m.nmocap:
            self.control_spec |= mujoco.mjtState.mjSTATE_MOCAP_POS | mujoco.mjtState.mjSTATE_MOCAP_QUAT
        self._ctrl = np.zeros((num_envs, self.substeps, mujoco.mj_stateSize(m, self.control_spec)))
        self._last: SimReadout | None = None
        mocap_bodies = np.flatnonzero(m.body_mocapid >= 0)
        order = np.argsort(m.body_mocapid[mocap_bodies])
        self._ctrl[:, :, m.nu : m.nu + 3 * m.nmocap] = m.body_pos[mocap_bodies[order]].ravel()
        self._ctrl[:, :, m.nu + 3 * m.nmocap :] = m.body_quat[mocap_bodies[order]].ravel()
        ids = model.actuator_ids
        contiguous = bool((np.diff(ids) == 1).all())
        self._target_columns = slice(int(ids[0]), int(ids[-1]) + 1) if contiguous else ids  # a slice copies without fancy indexing
        self._models = [m] * num_envs  # skip_checks=True wants the per-environment list

    # -- state packing -----------------------------------------------------------------
    def _pack(self, rows: np.ndarray, state: HumanoidState) -> np.ndarray:
        mdl = self.model
        out = np.tile(self.template, (len(rows), 1))
        qpos = out[:, self.qpos_slice]
        qvel = out[:, self.qvel_slice]
        root_rot = R.quat_normalize(state.root_rot.double())
        qpos[:, mdl.root_qpos : mdl.root_qpos + 3] = state.root_pos.double().numpy()
        qpos[:, mdl.root_qpos + 3 : mdl.root_qpos + 7] = root_rot.numpy()
        qpos[:, mdl.hinge_qpos] = state.hinge_pos.double().numpy()
        qvel[:, mdl.root_qvel : mdl.root_qvel + 3] = state.root_vel.double().numpy()
        qvel[:, mdl.root_qvel + 3 : mdl.root_qvel + 6] = R.quat_rotate_inverse(root_rot, state.root_angvel.double()).numpy()
        qvel[:, mdl.hinge_qvel] = state.hinge_vel.double().numpy()
        for k, (qa, _) in enumerate(mdl.objects.values()):
            if state.object_pos is not None:
                qpos[:, qa : qa + 3] = state.object_pos[:, k].double().numpy()
            if state.object_rot is not None:
                qpos[:, qa + 3 : qa + 7] = R.quat_normalize(state.object_rot[:, k].double()).numpy()
        return out

    def reset(self, env_ids: Tensor, state: HumanoidState) -> SimReadout:
        rows = torch.as_tensor(env_ids, dtype=torch.long).reshape(-1).numpy()
        state.validate(len(rows))
        packed = self._pack(rows, state)
        self.states[rows] = packed
        self.reset_states[rows] = packed
        self._out_sensor[rows] = 0.0
        self._faulted[rows] = False
        if self._last is None or len(rows) == self.num_envs:
            self._last = self._compute_readout(None)
        else:  # only the reset rows changed
            fresh = self._compute_readout(rows)
            index = torch.from_numpy(rows)
            for f in fields(SimReadout):
                getattr(self._last, f.name)[index] = getattr(fresh, f.name)
        return self._last

    def set_mocap(self, body: str, pos: Tensor, rot: Tensor) -> None:
        """Pose (N, 3)/(N, 4) of mocap body ``body`` for the next steps."""
        m = self.model.mj
        k = self.model.mocap_index(body)
        self._ctrl[:, :, m.nu + 3 * k : m.nu + 3 * k + 3] = pos.double().numpy()[:, None]
        q0 = m.nu + 3 * m.nmocap + 4 * k
        self._ctrl[:, :, q0 : q0 + 4] = R.quat_normalize(rot.double()).numpy()[:, None]

    @property
    def controls(self) -> np.ndarray:
        """(N, substeps, control size) of the latest step: ctrl, then mocap positions and quaternions
        (``control_spec``), as given to ``mujoco.rollout``. Read-only view."""
        view = self._ctrl.view()
        view.flags.writeable = False
        return view

    # -- stepping ----------------------------------------------------------------------
    def step(self, targets: Tensor) -> SimReadout:
        bad_targets = self.check_targets(targets).numpy()
        tgt = targets.detach().double().numpy().copy()
        if bad_targets.any():
            tgt[bad_targets] = self.states[bad_targets][:, self.qpos_slice][:, self.model.hinge_qpos]
        self._ctrl[:, :, self._target_columns] = tgt[:, None, :]  # actuator i is ctrl column i
        start_time = self.states[:, 0].copy()
        mj_rollout.rollout(
            self._models, self.datas, self.states, self._ctrl, control_spec=int(self.control_spec), nstep=self.substeps, skip_checks=True,
            state=self._out_state, sensordata=self._out_sensor, persistent_pool=True,
        )
        new = self._out_state[:, -1]
        qvel = new[:, self.qvel_slice]
        diverged = (
            ~np.isfinite(new).all(axis=1)
            | (np.abs(qvel).max(axis=1) > MAX_QVEL)
            | (np.abs(new[:, 0] - (start_time + self.substeps * self.dt)) > 0.5 * self.dt)
        )
        self.states[:] = new
        if diverged.any():
            self.states[diverged] = self.reset_states[diverged]
            self._out_sensor[diverged] = 0.0
        self._faulted = diverged | bad_targets
        self._last = self._compute_readout(None)
        return self._last

    # -- reading -----------------------------------------------------------------------
    def readout(self) -> SimReadout:
        if self._last is None:
            self._last = self._compute_readout(None)
        return self._last

    def _compute_readout(self, rows: np.ndarray | None) -> SimReadout:
        """Readout of all environments, or of ``rows`` only."""
        states = self.states if rows is None else self.states[rows]
        sensor = self._out_sensor if rows is None else self._out_sensor[rows]
        faulted = torch.from_numpy(self._faulted.copy() if rows is None else self._faulted[rows])
        qpos = torch.from_numpy(states[:, self.qpos_slice])
        qvel = torch.from_numpy(states[:, self.qvel_slice])
        objects = [t.float() for t in object_states(self.model, qpos, qvel)]
        if fused_kernels.available():
            humanoid = fused_kernels.readout(states, sensor, self.model, self._parents, self._offsets)
        else:
            humanoid = self._humanoid_readout(qpos.float(), qvel.float(), torch.from_numpy(sensor).float())
            humanoid["time"] = torch.from_numpy(states[:, 0].copy()).float()
        hands = hand_contact_force(torch.from_numpy(sensor), self.model.hand_contact_adr).float()
        touch = object_touch_counts(torch.from_numpy(sensor), self.model.object_touch_adr).float()
        return SimReadout(**humanoid, object_pos=objects[0], object_rot=objects[1], object_vel=objects[2], object_angvel=objects[3],
                          faulted=faulted, hand_force=hands, object_touch=touch)

    def _humanoid_readout(self, qpos: Tensor, qvel: Tensor, sensor: Tensor) -> dict[str, Tensor]:
        """The torch path of :func:`.fused_kernels.readout` (float32 kinematics: 1e-5 m resolution
        within 100 m of the origin)."""
        mdl = self.model
        rp, rv = mdl.root_qpos, mdl.root_qvel
        bodies = body_state(
            self._parents, self._offsets, qpos[:, rp : rp + 3], qpos[:, rp + 3 : rp + 7], qvel[:, rv : rv + 3],
            qvel[:, rv + 3 : rv + 6], qpos[:, mdl.hinge_qpos], qvel[:, mdl.hinge_qvel],
        )
        contact = sensor[..., mdl.contact_adr[:, None] + np.arange(4)]  # (N, S, 24, 4)
        force = sensor[..., mdl.force_adr]
        jvel = sensor[..., mdl.jointvel_adr]
        return dict(
            body_pos=bodies.pos, body_rot=bodies.rot, body_vel=bodies.vel, body_angvel=bodies.angvel,
            hinge_pos=qpos[:, mdl.hinge_qpos], hinge_vel=qvel[:, mdl.hinge_qvel],
            contact_force=contact[..., 1:].mean(1), in_contact=(contact[..., 0] > 0).any(1),
            actuator_force=force.mean(1), joint_power=(force * jvel).abs().sum(-1).mean(1),
        )
