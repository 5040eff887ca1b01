"""The ``mujoco_warp`` backend: all environments as the worlds of one MuJoCo Warp ``Data``.

MuJoCo Warp (``pip install 'hetskills[warp]'``) runs the same :class:`~.model.SimModel`
(same MJCF, same ``implicitfast`` integrator, Newton solver and tolerances) as batched
Warp kernels: on a CUDA GPU when there is one, otherwise on Warp's CPU device (slow:
single-threaded kernels, for development and the parity tests only). Warp computes in
float32, so trajectories drift from the float64 :class:`~.mujoco_backend.MujocoBackend`
over time, faster through contact events: about 0.05 mm over a second of smooth PD
tracking from a standing pose (``tests/test_warp_backend.py``). Contacts exactly at the
knife edge differ, though: in the rest pose at ``standing_height`` the soles lie exactly
on the floor, and float64 MuJoCo keeps 12 of the 16 sole-corner contacts where float32
Warp keeps all 16, so a hard start from that exact pose diverges by centimetres within
a control step (a chaotic difference, not a modelling one).

The state stays on the device between steps: the targets are written into ``Data.ctrl``
(a torch view of the Warp array, no copy), the ``substeps`` physics steps run as one
captured Warp graph (CUDA graph on a GPU; Warp's CPU graph replay otherwise, about 6x
faster than eager launches; models whose kernels Warp's CPU graphs cannot record, e.g.
with scene objects, fall back to eager stepping with a warning), each substep's ``sensordata`` is
copied into a device buffer, and fault handling is done with device-side ``torch.where``
without a host sync. Only :meth:`readout` copies to the host. Body poses and velocities
come from ``qpos``/``qvel`` through :func:`~.body_kinematics.body_state` in float64 on
the host, like the CPU backend; contact force, actuator force and joint power from the
substeps' ``sensordata``, reduced on the device.

Same semantics as the CPU backend: the same ``qpos``/``qvel`` packing; the solver warm
start is cleared at the start of every control step (``mujoco.rollout`` does the same
when given no initial warm start); an environment whose targets are not finite holds its
current pose for the step; one whose state diverged (non-finite or ``|qvel|`` above
``MAX_QVEL``) or that overflowed a Warp buffer (contacts beyond ``nconmax``, constraint
rows beyond ``njmax``, which would silently drop contacts) is put back into its last
reset state. Both are flagged in :attr:`SimReadout.faulted`.

Feature support (mujoco-warp 4.0.0): ``put_model`` accepts the whole model: the
``implicitfast`` integrator, the Newton solver, the sparse Jacobian, the capsule/box/plane
collisions, and all three sensor types (``contact`` with ``data="found force"
reduce="netforce"``, ``actuatorfrc``, ``jointvel``), so every readout field comes from
the same sensors as on the CPU. Gaps against the CPU backend:

- MuJoCo's own divergence auto-reset (``mjDSBL_AUTORESET`` behaviour, seen by the CPU
  backend as a wrong clock) does not exist in Warp; divergence is caught by the
  finiteness / ``MAX_QVEL`` check only.
- Contact and constraint buffers are fixed-size (``nconmax`` contacts and ``njmax``
  constraint rows per world); an overflow is reported as a fault (and warned about)
  rather than handled by growing the buffers as the CPU does.
- ``set_mocap``/``set_root_anchor`` write ``Data.mocap_pos``/``mocap_quat`` once (they
  persist across steps and resets, as the CPU backend's per-substep mocap controls do).

The CUDA path (Warp and torch ordered on Warp's stream, CUDA-graph replay) follows
MuJoCo Warp's own benchmark and is the intended production path; it was written and
checked without a GPU, on Warp's CPU device only.
"""

from __future__ import annotations

import warnings
from contextlib import ExitStack

import numpy as np
import torch
from torch import Tensor

from ..character import rotations as R
from ..character.skeleton import smpl_skeleton
from .backend import HumanoidState, SimBackend, SimReadout, hand_contact_force, object_states, object_touch_counts
from .body_kinematics import body_state
from .model import SimModel

try:
    import mujoco_warp as mjw
    import warp as wp
except ImportError as _exc:  # pragma: no cover - depends on the environment
    mjw = None
    wp = None
    _IMPORT_ERROR: ImportError | None = _exc
else:
    _IMPORT_ERROR = None

MAX_QVEL = 1e3  # rad/s or m/s; beyond this an environment has diverged

# Data fields that carry state from one step to the next besides qpos/qvel/time (restored
# from make_data's defaults on a reset); everything else is recomputed by each forward pass.
# Mocap poses are inputs (set_mocap) and survive resets, as on the CPU backend.
_PERSISTENT = ("act", "history", "plastic", "qacc_warmstart", "qfrc_applied", "xfrc_applied", "userdata", "tree_asleep")


def default_device() -> str:
    """``"cuda"`` if Warp sees a GPU, else ``"cpu"``."""
    _require_warp()
    wp.init()
    return "cuda" if wp.get_cuda_device_count() > 0 else "cpu"


def _require_warp() -> None:
    if mjw is None:
        raise ImportError(
            "the 'mujoco_warp' simulation backend needs MuJoCo Warp, which is not installed: "
            "pip install 'hetskills[warp]'"
        ) from _IMPORT_ERROR


class WarpBackend(SimBackend):
    name = "mujoco_warp"

    def __init__(
        self, model: SimModel, num_envs: int, seed: int = 0, device: str | None = None, *,
        nconmax: int = 96, njmax: int = 384, use_graph: bool = True,
    ):
        """``nconmax``/``njmax``: contacts and constraint rows allocated per world (a
        standing humanoid needs about 16 and 64, one lying on the floor a few times that).
        ``use_graph``: replay the control step as a captured Warp graph."""
        _require_warp()
        super().__init__(model, num_envs, seed)
        wp.init()
        self.device = wp.get_device(device or default_device())
        self.torch_device = torch.device(f"cuda:{self.device.ordinal}") if self.device.is_cuda else torch.device("cpu")
        m = model.mj
        self.substeps = model.config.substeps
        self.use_graph = use_graph
        self._graph = None
        self._overflow_warned = False
        with self._scope():
            self.wm = mjw.put_model(m)
            self.wd = mjw.make_data(m, nworld=num_envs, nconmax=nconmax, njmax=njmax)
            self._sensor_wp = wp.zeros((self.substeps, num_envs, max(m.nsensordata, 1)), dtype=wp.float32)
        d = self.wd
        t = wp.to_torch
        # Zero-copy torch views of the device arrays.
        self.qpos: Tensor = t(d.qpos)
        self.qvel: Tensor = t(d.qvel)
        self.ctrl: Tensor = t(d.ctrl)
        self.time: Tensor = t(d.time)
        self.overflow: Tensor = t(d.overflow)
        self.warmstart: Tensor = t(d.qacc_warmstart)
        self.sensor: Tensor = t(self._sensor_wp)  # (S, N, nsensordata)
        self.mocap_pos: Tensor | None = t(d.mocap_pos) if m.nmocap else None  # (N, nmocap, 3)
        self.mocap_quat: Tensor | None = t(d.mocap_quat) if m.nmocap else None  # (N, nmocap, 4)
        self._last: SimReadout | None = None
        self._persistent = {}
        for name in _PERSISTENT:
            arr = getattr(d, name, None)
            if arr is not None and arr.size > 0 and arr.shape[0] == num_envs:
                view = t(arr)
                self._persistent[name] = (view, view[:1].clone())
        dev = self.torch_device
        self._qpos0 = torch.as_tensor(m.qpos0, dtype=torch.float64)
        self.reset_qpos = self.qpos.clone()
        self.reset_qvel = torch.zeros_like(self.qvel)
        self.reset_qpos[:] = self._qpos0.to(dev, torch.float32)
        self.qpos.copy_(self.reset_qpos)
        self.qvel.zero_()
        self.time.zero_()
        self._faulted = torch.zeros(num_envs, dtype=torch.bool, device=dev)
        self._overflowed = torch.zeros(num_envs, dtype=torch.bool, device=dev)
        self._hinge_qpos = torch.as_tensor(model.hinge_qpos, dtype=torch.long, device=dev)
        self._actuator_ids = torch.as_tensor(model.actuator_ids, dtype=torch.long, device=dev)
        self._contact_idx = torch.as_tensor(model.contact_adr[:, None] + np.arange(4), dtype=torch.long, device=dev)
        self._force_adr = torch.as_tensor(model.force_adr, dtype=torch.long, device=dev)
        self._jointvel_adr = torch.as_tensor(model.jointvel_adr, dtype=torch.long, device=dev)
        self._offsets = torch.as_tensor(smpl_skeleton().offsets, dtype=torch.float64)
        self._parents = smpl_skeleton().parents

    # -- device context ------------------------------------------------------------------
    def _scope(self) -> ExitStack:
        """Warp's device, and on CUDA torch running on Warp's stream (so torch and Warp
        work is ordered without extra syncs, and the graph is captured on that stream)."""
        stack = ExitStack()
        stack.enter_context(wp.ScopedDevice(self.device))
        if self.device.is_cuda:
            torch_stream = wp.stream_to_torch(self.device)
            torch_stream.wait_stream(torch.cuda.current_stream(self.torch_device))
            stack.enter_context(torch.cuda.stream(torch_stream))
        return stack

    # -- state packing -----------------------------------------------------------------
    def _pack(self, state: HumanoidState) -> tuple[Tensor, Tensor]:
        mdl = self.model
        num = state.root_pos.shape[0]
        qpos = self._qpos0.expand(num, -1).clone()
        qvel = torch.zeros(num, mdl.mj.nv, dtype=torch.float64)
        root_rot = R.quat_normalize(state.root_rot.detach().cpu().double())
        rp, rv = mdl.root_qpos, mdl.root_qvel
        qpos[:, rp : rp + 3] = state.root_pos.detach().cpu().double()
        qpos[:, rp + 3 : rp + 7] = root_rot
        qpos[:, mdl.hinge_qpos] = state.hinge_pos.detach().cpu().double()
        qvel[:, rv : rv + 3] = state.root_vel.detach().cpu().double()
        qvel[:, rv + 3 : rv + 6] = R.quat_rotate_inverse(root_rot, state.root_angvel.detach().cpu().double())
        qvel[:, mdl.hinge_qvel] = state.hinge_vel.detach().cpu().double()
        for k, (qa, _) in enumerate(mdl.objects.values()):
            if state.object_pos is not None:
                qpos[:, qa : qa + 3] = state.object_pos[:, k].detach().cpu().double()
            if state.object_rot is not None:
                qpos[:, qa + 3 : qa + 7] = R.quat_normalize(state.object_rot[:, k].detach().cpu().double())
        return qpos, qvel

    def reset(self, env_ids: Tensor, state: HumanoidState) -> SimReadout:
        rows_cpu = torch.as_tensor(env_ids, dtype=torch.long).reshape(-1).cpu()
        state.validate(len(rows_cpu))
        qpos, qvel = self._pack(state)
        with self._scope():
            rows = rows_cpu.to(self.torch_device)
            qpos = qpos.to(self.torch_device, torch.float32)
            qvel = qvel.to(self.torch_device, torch.float32)
            self.reset_qpos[rows] = qpos
            self.reset_qvel[rows] = qvel
            self.qpos[rows] = qpos
            self.qvel[rows] = qvel
            self.time[rows] = 0.0
            for view, default in self._persistent.values():
                view[rows] = default
            self.sensor[:, rows] = 0.0
            self._faulted[rows] = False
        self._last = self._compute_readout()
        return self._last

    def set_mocap(self, body: str, pos: Tensor, rot: Tensor) -> None:
        """Pose (N, 3)/(N, 4) of mocap body ``body`` for the next steps."""
        k = self.model.mocap_index(body)
        with self._scope():
            self.mocap_pos[:, k] = pos.detach().to(self.torch_device, torch.float32)
            self.mocap_quat[:, k] = R.quat_normalize(rot.detach().double()).to(self.torch_device, torch.float32)

    # -- stepping ----------------------------------------------------------------------
    def _substeps(self) -> None:
        for s in range(self.substeps):
            mjw.step(self.wm, self.wd)
            wp.copy(self._sensor_wp[s], self.wd.sensordata)

    def step(self, targets: Tensor) -> SimReadout:
        bad = self.check_targets(targets)
        with self._scope():
            dev = self.torch_device
            bad = bad.to(dev)
            tgt = targets.detach().to(dev, torch.float32)
            tgt = torch.where(bad[:, None], self.qpos[:, self._hinge_qpos], tgt)
            self.ctrl[:, self._actuator_ids] = tgt
            self.warmstart.zero_()
            self._run()
            qvel = self.qvel
            overflowed = self.overflow != 0
            diverged = (
                ~torch.isfinite(self.qpos).all(1) | ~torch.isfinite(qvel).all(1)
                | (qvel.abs().amax(1) > MAX_QVEL) | overflowed
            )
            self.overflow.zero_()
            self._restore(diverged)
            self._faulted = diverged | bad
            self._overflowed = overflowed
        self._last = self._compute_readout()
        return self._last

    def _run(self) -> None:
        if not self.use_graph:
            self._substeps()
            return
        if self._graph is None:
            # The first step runs eagerly (compiling/loading every kernel it launches),
            # then the step is captured once and replayed from then on.
            self._substeps()
            try:
                # Capture records without running (on either device): nothing runs twice.
                with wp.ScopedCapture(device=self.device, force_module_load=None if self.device.is_cuda else False) as cap:
                    self._substeps()
            except Exception as exc:  # noqa: BLE001 - e.g. Warp's CPU graphs refuse strided copies
                self.use_graph = False
                warnings.warn(f"mujoco_warp: graph capture failed on {self.device} ({exc}); stepping eagerly (slower)",
                              RuntimeWarning, stacklevel=3)
                return
            self._graph = cap.graph
            return
        wp.capture_launch(self._graph)
        if not self.device.is_cuda:
            wp.synchronize_device(self.device)

    def _restore(self, rows: Tensor) -> None:
        """Put the worlds flagged in ``rows`` (N,) back into their last reset state, branch-free."""
        r = rows[:, None]
        self.qpos.copy_(torch.where(r, self.reset_qpos, self.qpos))
        self.qvel.copy_(torch.where(r, self.reset_qvel, self.qvel))
        self.time.copy_(torch.where(rows, torch.zeros_like(self.time), self.time))
        for view, default in self._persistent.values():
            mask = rows.reshape((-1,) + (1,) * (view.dim() - 1))
            view.copy_(torch.where(mask, default, view))
        self.sensor.copy_(torch.where(rows[None, :, None], torch.zeros_like(self.sensor), self.sensor))

    # -- reading -----------------------------------------------------------------------
    def readout(self) -> SimReadout:
        """The readout of the last step or reset (computed once; the state does not change in between)."""
        if self._last is None:
            self._last = self._compute_readout()
        return self._last

    def _compute_readout(self) -> SimReadout:
        """Copies the state to the host: the one device-to-host transfer per step."""
        mdl = self.model
        with self._scope():
            sensor = self.sensor  # (S, N, nsensordata)
            contact = sensor[..., self._contact_idx]  # (S, N, 24, 4)
            force = sensor[..., self._force_adr]
            jvel = sensor[..., self._jointvel_adr]
            reduced = {
                "contact_force": contact[..., 1:].mean(0), "in_contact": (contact[..., 0] > 0).any(0),
                "actuator_force": force.mean(0), "joint_power": (force * jvel).abs().sum(-1).mean(0),
                "hand_force": hand_contact_force(sensor.transpose(0, 1), mdl.hand_contact_adr),
                "object_touch": object_touch_counts(sensor.transpose(0, 1), mdl.object_touch_adr),
            }
            host = {k: v.cpu() for k, v in reduced.items()}
            qpos = self.qpos.double().cpu()
            qvel = self.qvel.double().cpu()
            time = self.time.cpu()
            faulted = self._faulted.cpu()
            overflowed = self._overflowed.cpu()
        if overflowed.any() and not self._overflow_warned:
            self._overflow_warned = True
            warnings.warn(
                f"mujoco_warp buffer overflow in {int(overflowed.sum())} environment(s) (reset as faulted); "
                f"raise nconmax (now {self.wd.naconmax // self.num_envs}) or njmax (now {self.wd.njmax})",
                RuntimeWarning, stacklevel=2,
            )
        rp, rv = mdl.root_qpos, mdl.root_qvel
        bodies = body_state(
            self._parents, self._offsets, qpos[:, rp : rp + 3], qpos[:, rp + 3 : rp + 7], qvel[:, rv : rv + 3],
            qvel[:, rv + 3 : rv + 6], qpos[:, mdl.hinge_qpos], qvel[:, mdl.hinge_qvel],
        )
        obj_pos, obj_rot, obj_vel, obj_w = object_states(self.model, qpos, qvel)
        f = torch.float32
        return SimReadout(
            body_pos=bodies.pos.to(f), body_rot=bodies.rot.to(f), body_vel=bodies.vel.to(f), body_angvel=bodies.angvel.to(f),
            hinge_pos=qpos[:, mdl.hinge_qpos].to(f), hinge_vel=qvel[:, mdl.hinge_qvel].to(f),
            contact_force=host["contact_force"].to(f), in_contact=host["in_contact"],
            actuator_force=host["actuator_force"].to(f), joint_power=host["joint_power"].to(f),
            object_pos=obj_pos.to(f), object_rot=obj_rot.to(f), object_vel=obj_vel.to(f), object_angvel=obj_w.to(f),
            time=time.to(f), faulted=faulted, hand_force=host["hand_force"].to(f),
            object_touch=host["object_touch"].to(f),
        )

    def close(self) -> None:
        self._graph = None
        self._last = None
        self.wd = None
        self.wm = None
