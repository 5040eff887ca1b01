"""Control steps per second of the tracking environment against two baselines, same run.

  ours      TrackingTask.step: mujoco.rollout physics + observations + reward + resets
  physics   bare mujoco.rollout of the same model and substeps on all cores, no observation work
  usual     one MjData per environment, a Python loop of mj_step per substep and environment,
            per-environment numpy observations (how a gymnasium MujocoEnv under SyncVectorEnv runs)

    python benchmarks/env_throughput.py [--library DIR] [--sizes 1 16 64 256] [--seconds 5]

Prints a table and writes benchmarks/results/env_throughput.json. Targets at N = 256:
ours >= 0.8x physics and >= 3x usual.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path

import mujoco
import numpy as np
import torch
from mujoco import rollout

from hetskills_runtime.motion.build import default_library_dir
from hetskills_runtime.motion.library import MotionLibrary
from hetskills_runtime.sim.model import SimModel
from hetskills_runtime.sim.tasks.tracking import TrackingConfig, TrackingTask


def _timed(step, min_seconds: float, min_iters: int = 3) -> float:
    """Seconds per call of ``step`` (after one warm-up call)."""
    step()
    iters, start = 0, time.perf_counter()
    while iters < min_iters or time.perf_counter() - start < min_seconds:
        step()
        iters += 1
    return (time.perf_counter() - start) / iters


def bench_ours(library: MotionLibrary, n: int, seconds: float) -> float:
    task = TrackingTask(library, TrackingConfig(num_envs=n, seed=0))
    task.reset()
    per = _timed(lambda: task.step(task.reference(1).hinge_pos), seconds)
    task.close()
    return n / per


def bench_physics(model: SimModel, n: int, seconds: float) -> float:
    m = model.mj
    threads = min(os.cpu_count() or 1, n)
    datas = [mujoco.MjData(m) for _ in range(threads)]
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    state0 = np.empty(model.state_size)
    mujoco.mj_getState(m, d, state0, model.state_spec)
    states = np.tile(state0, (n, 1))
    substeps = model.config.substeps
    ctrl = np.zeros((n, substeps, m.nu))
    out_state = np.empty((n, substeps, model.state_size))
    out_sensor = np.empty((n, substeps, m.nsensordata))
    models = [m] * n

    def step() -> None:
        rollout.rollout(models, datas, states, ctrl, nstep=substeps, state=out_state, sensordata=out_sensor, persistent_pool=True, skip_checks=True)
        states[:] = out_state[:, -1]

    return n / _timed(step, seconds)


def bench_usual(model: SimModel, n: int, seconds: float) -> float:
    m = model.mj
    datas = [mujoco.MjData(m) for _ in range(n)]
    for d in datas:
        mujoco.mj_forward(m, d)
    bodies = model.body_ids
    substeps = model.config.substeps
    ctrl = np.zeros(m.nu)

    def observe(d: mujoco.MjData) -> np.ndarray:
        root = d.xpos[bodies[0]]
        yaw = np.arctan2(d.xmat[bodies[0]].reshape(3, 3)[1, 0], d.xmat[bodies[0]].reshape(3, 3)[0, 0])
        c, s = np.cos(-yaw), np.sin(-yaw)
        heading = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
        rel = (d.xpos[bodies] - root) @ heading.T
        rot = np.einsum("ij,bjk->bik", heading, d.xmat[bodies].reshape(-1, 3, 3))[:, :, :2].reshape(len(bodies), -1)
        vel = d.cvel[bodies] @ np.block([[heading, np.zeros((3, 3))], [np.zeros((3, 3)), heading]]).T
        return np.concatenate([rel.ravel(), rot.ravel(), vel.ravel(), d.qvel, [root[2]]])

    def step() -> None:
        obs = []
        for d in datas:
            d.ctrl[:] = ctrl
            for _ in range(substeps):
                mujoco.mj_step(m, d)
            obs.append(observe(d))
        np.stack(obs)

    return n / _timed(step, seconds)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--library", type=Path, default=default_library_dir())
    parser.add_argument("--sizes", type=int, nargs="+", default=[1, 16, 64, 256])
    parser.add_argument("--seconds", type=float, default=5.0, help="minimum timing window per measurement")
    parser.add_argument("--torch-threads", type=int, default=1, help="torch intra-op threads (0: torch's default); the simulator has its own pool")
    parser.add_argument("--out", type=Path, default=Path(__file__).parent / "results" / "env_throughput.json")
    args = parser.parse_args()

    if args.torch_threads > 0:
        torch.set_num_threads(args.torch_threads)
    library = MotionLibrary(args.library)
    model = SimModel()
    rows = []
    print(f"{'N':>5} {'ours':>10} {'physics':>10} {'usual':>10} {'ours/physics':>13} {'ours/usual':>11}   (control steps/s)")
    for n in args.sizes:
        ours = bench_ours(library, n, args.seconds)
        physics = bench_physics(model, n, args.seconds)
        usual = bench_usual(model, n, args.seconds)
        rows.append({"num_envs": n, "ours": ours, "physics": physics, "usual": usual, "ours_over_physics": ours / physics, "ours_over_usual": ours / usual})
        print(f"{n:>5} {ours:>10.0f} {physics:>10.0f} {usual:>10.0f} {ours / physics:>13.2f} {ours / usual:>11.2f}", flush=True)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    meta = {
        "machine": f"{platform.machine()} {os.cpu_count()} cores, {platform.processor() or 'cpu'}",
        "torch_threads": torch.get_num_threads(),
        "mujoco": mujoco.__version__,
        "library_clips": len(library),
        "physics_hz": model.config.physics_hz,
        "substeps": model.config.substeps,
        "seconds_per_point": args.seconds,
    }
    args.out.write_text(json.dumps({"meta": meta, "rows": rows}, indent=1))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
