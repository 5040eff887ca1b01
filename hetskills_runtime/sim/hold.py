"""Test mode: PD targets set to a clip's hinge angles while a weld holds the pelvis on the
reference root path. With correct actuation and joint conventions the physics humanoid
overlays its reference; ``hetskills sim hold`` renders both to MP4."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from ..motion.library import MotionLibrary
from .mujoco_backend import MujocoBackend
from .model import SimConfig, SimModel
from .backend import reference_to_sim_state


def hold_root_rollout(library: MotionLibrary, clip_id: str, seconds: float | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Simulated qpos (T, 76), reference qpos (T, 76) and per-frame mean body error (T,) in metres."""
    model = SimModel(SimConfig(hold_root=True))
    backend = MujocoBackend(model, 1)
    index = library.index_of(clip_id)
    duration = float(library.durations[index]) if seconds is None else min(seconds, float(library.durations[index]))
    dt = model.config.control_dt
    steps = int(duration / dt)
    ref = library.state([index], [0.0])
    backend.reset(torch.tensor([0]), reference_to_sim_state(ref))
    sim_q, ref_q, err = [], [], []
    for k in range(1, steps + 1):
        ref = library.state([index], [k * dt])
        backend.set_root_anchor(ref.root_pos, ref.root_rot)
        out = backend.step(ref.hinge_pos)
        sim_q.append(backend.states[0, backend.qpos_slice][:76].copy())
        ref_q.append(np.concatenate([ref.root_pos[0].numpy(), ref.root_rot[0].numpy(), ref.hinge_pos[0].numpy()]))
        err.append(float((out.body_pos[0] - ref.body_pos[0]).norm(dim=-1).mean()))
    return np.asarray(sim_q), np.asarray(ref_q), np.asarray(err)


def render_hold(library: MotionLibrary, clip_id: str, out: Path, seconds: float | None = None, width: int = 640, height: int = 480) -> tuple[Path, np.ndarray]:
    from ..record.video import ClipRenderer, RenderOptions, write_mp4

    sim_q, ref_q, err = hold_root_rollout(library, clip_id, seconds)
    options = RenderOptions(width=width, height=height, fps=30.0)
    with ClipRenderer(options) as renderer:
        frames = (renderer.frame(s, ghost_qpos=r, dt=1 / 30) for s, r in zip(sim_q, ref_q))
        path = write_mp4(frames, out, 30.0)
    return path, err
