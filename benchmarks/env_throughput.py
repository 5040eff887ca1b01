"""Control steps per second of the tracking environment against two baselines, same run.

  ours      BatchedEnv.step (tracking task): mujoco.rollout physics + observations + reward + resets
  physics   bare mujoco.rollout of the same model and substeps on all cores, no observation work
  usual     the usual way: gymnasium's SyncVectorEnv over one gymnasium MujocoEnv per humanoid
            (do_simulation, numpy observations and a five-term numpy reward per environment)
  loop      the usual way without gymnasium and reward: a Python loop of mj_step per substep and
            environment, numpy observations (an upper bound of what the usual way can reach)

Both baselines replay states and controls recorded from ours (the humanoid tracking clips under
PD control, resets included), so all three simulate the same contacts: a humanoid lying on the
floor costs more per step than one standing, and a fallen rest pose would flatter ours.

    python benchmarks/env_throughput.py [--library DIR] [--sizes 1 16 64 256] [--seconds 5]

Prints a table and writes benchmarks/results/env_throughput.json. Targets at N = 256:
ours >= 0.8x physics and >= 3x usual.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import tempfile
import time
from pathlib import Path

import mujoco
import numpy as np
import torch
from gymnasium.envs.mujoco.mujoco_env import MujocoEnv
from gymnasium.spaces import Box
from gymnasium.vector import SyncVectorEnv
from mujoco import rollout

from hetskills_runtime.motion.build import default_library_dir
from hetskills_runtime.motion.library import MotionLibrary
from hetskills_runtime.sim.model import SimModel
from hetskills_runtime.env.batched import EnvConfig
from skill_library.tracking.task import make_tracking_env


WORKLOAD_STEPS = 30  # steps of the tracking task whose states and controls the baselines replay


def _timed(step, min_seconds: float, min_iters: int = 3) -> float:
    """Seconds per call of ``step`` (after one warm-up call)."""
    step()
    iters, start = 0, time.perf_counter()
    while iters < min_iters or time.perf_counter() - start < min_seconds:
        step()
        iters += 1
    return (time.perf_counter() - start) / iters


def make_ours(library: MotionLibrary, n: int):
    """The tracking task's step (PD targets: the next reference frame), and the work it does:
    (states before, controls) of some of its steps, which the baselines replay."""
    task = make_tracking_env(library, EnvConfig(num_envs=n), seed=0)
    task.reset()
    step = lambda: task.step(task.task.reference(1).hinge_pos)  # noqa: E731
    for _ in range(5):
        step()
    work = []
    for _ in range(WORKLOAD_STEPS):
        before = task.sim.states.copy()
        step()
        work.append((before, task.sim.controls.copy()))
    return step, work, task.close


def make_physics(model: SimModel, work: list[tuple[np.ndarray, np.ndarray]]):
    """Bare mujoco.rollout of the same states and controls, all cores, nothing else."""
    m = model.mj
    n = work[0][0].shape[0]
    threads = min(os.cpu_count() or 1, n)
    datas = [mujoco.MjData(m) for _ in range(threads)]
    substeps = model.config.substeps
    out_state = np.empty((n, substeps, model.state_size))
    out_sensor = np.empty((n, substeps, m.nsensordata))
    models = [m] * n
    spec = int(_control_spec(m))
    i = 0

    def step() -> None:
        nonlocal i
        states, ctrl = work[i % len(work)]
        i += 1
        rollout.rollout(models, datas, states, ctrl, control_spec=spec, nstep=substeps, state=out_state, sensordata=out_sensor,
                        persistent_pool=True, skip_checks=True)

    return step


class _Replay:
    """The recorded step the sub-environments replay next (shared by all of them)."""

    def __init__(self, work: list[tuple[np.ndarray, np.ndarray]]):
        self.work, self.index = work, 0

    @property
    def step(self) -> tuple[np.ndarray, np.ndarray]:
        return self.work[self.index % len(self.work)]


def usual_observation(d: mujoco.MjData, bodies: np.ndarray) -> np.ndarray:
    """Per-environment numpy observation: heading-frame body positions, rotations (6D) and velocities, qvel, root height."""
    root = d.xpos[bodies[0]]
    yaw = np.arctan2(d.xmat[bodies[0]].reshape(3, 3)[1, 0], d.xmat[bodies[0]].reshape(3, 3)[0, 0])
    c, s = np.cos(-yaw), np.sin(-yaw)
    heading = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    rel = (d.xpos[bodies] - root) @ heading.T
    rot = np.einsum("ij,bjk->bik", heading, d.xmat[bodies].reshape(-1, 3, 3))[:, :, :2].reshape(len(bodies), -1)
    vel = d.cvel[bodies] @ np.block([[heading, np.zeros((3, 3))], [np.zeros((3, 3)), heading]]).T
    return np.concatenate([rel.ravel(), rot.ravel(), vel.ravel(), d.qvel, [root[2]]])


class UsualTrackingEnv(MujocoEnv):
    """The usual way: a gymnasium ``MujocoEnv`` per humanoid, numpy observations and reward.

    Each ``step`` starts from the recorded state of its environment (so it simulates the same
    contacts as ours), runs gymnasium's ``do_simulation`` (``mj_step`` with ``nstep=frame_skip``
    and ``mj_rnePostConstraint``), then computes a heading-frame observation and a five-term
    tracking-style reward in numpy."""

    metadata = {"render_modes": ["human", "rgb_array", "depth_array", "rgbd_tuple"], "render_fps": 30}

    def __init__(self, xml_path: str, model: SimModel, replay: _Replay, env: int):
        bodies = model.body_ids
        obs_dim = 3 * len(bodies) + 6 * len(bodies) + 6 * len(bodies) + model.mj.nv + 1
        super().__init__(xml_path, model.config.substeps, Box(-np.inf, np.inf, (obs_dim,), np.float64))
        self.bodies, self.replay, self.env, self.spec = bodies, replay, env, model.state_spec
        self.ref_pos = self.ref_quat = None

    def step(self, action):
        states, _ = self.replay.step
        # The reward's reference pose: the bodies as the last step left them (a stand-in for a
        # reference clip's frame; what counts here is the work, not the value).
        self.ref_pos = self.data.xpos[self.bodies].copy()
        self.ref_quat = self.data.xquat[self.bodies].copy()
        mujoco.mj_setState(self.model, self.data, states[self.env], self.spec)
        self.do_simulation(action, self.frame_skip)
        return self._get_obs(), self._reward(), False, False, {}

    def _get_obs(self) -> np.ndarray:
        return usual_observation(self.data, self.bodies)

    def _reward(self) -> float:
        d, b = self.data, self.bodies
        pos = np.exp(-100 * np.mean(np.sum((d.xpos[b] - self.ref_pos) ** 2, -1)))
        dot = np.abs(np.sum(d.xquat[b] * self.ref_quat, -1)).clip(0, 1)
        rot = np.exp(-5 * np.mean(2 * np.arccos(dot)))
        joint_vel = np.exp(-0.5 * np.mean(d.qvel[6:] ** 2))
        body_w = np.exp(-0.1 * np.mean(np.sum(d.cvel[b, :3] ** 2, -1)))
        height = np.exp(-100 * (d.xpos[b[0], 2] - self.ref_pos[0, 2]) ** 2)
        return float(0.5 * pos + 0.3 * rot + 0.1 * joint_vel + 0.1 * body_w + 0.2 * height)

    def reset_model(self) -> np.ndarray:
        self.set_state(self.init_qpos, self.init_qvel)
        return self._get_obs()


def make_usual(model: SimModel, work: list[tuple[np.ndarray, np.ndarray]]):
    """gymnasium's SyncVectorEnv over one UsualTrackingEnv per environment, the recorded controls."""
    n = work[0][0].shape[0]
    replay = _Replay(work)
    with tempfile.TemporaryDirectory() as folder:
        xml = Path(folder) / "humanoid.xml"
        xml.write_text(model.xml)
        envs = SyncVectorEnv([lambda e=e: UsualTrackingEnv(str(xml), model, replay, e) for e in range(n)])
        envs.reset(seed=0)
    nu = model.mj.nu

    def step() -> None:
        _, ctrl = replay.step
        envs.step(ctrl[:, 0, :nu])
        replay.index += 1

    return step, envs.close


def make_loop(model: SimModel, work: list[tuple[np.ndarray, np.ndarray]]):
    """A bare Python loop: one MjData per environment, mj_step per substep, numpy observations, no reward."""
    m = model.mj
    n = work[0][0].shape[0]
    datas = [mujoco.MjData(m) for _ in range(n)]
    bodies = model.body_ids
    substeps = model.config.substeps
    spec = model.state_spec
    i = 0

    def step() -> None:
        nonlocal i
        states, ctrl = work[i % len(work)]
        i += 1
        obs = []
        for e, d in enumerate(datas):
            mujoco.mj_setState(m, d, states[e], spec)
            d.ctrl[:] = ctrl[e, 0, : m.nu]
            for _ in range(substeps):
                mujoco.mj_step(m, d)
            obs.append(usual_observation(d, bodies))
        np.stack(obs)

    return step


def _control_spec(m: mujoco.MjModel):
    spec = mujoco.mjtState.mjSTATE_CTRL
    if m.nmocap:
        spec |= mujoco.mjtState.mjSTATE_MOCAP_POS | mujoco.mjtState.mjSTATE_MOCAP_QUAT
    return spec


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--library", type=Path, default=default_library_dir())
    parser.add_argument("--sizes", type=int, nargs="+", default=[1, 16, 64, 256])
    parser.add_argument("--seconds", type=float, default=6.0, help="timing per variant and size, split over the rounds")
    parser.add_argument("--rounds", type=int, default=3, help="interleaved rounds (medians are reported)")
    parser.add_argument("--torch-threads", type=int, default=1, help="torch intra-op threads (0: torch's default); the simulator has its own pool")
    parser.add_argument("--out", type=Path, default=Path(__file__).parent / "results" / "env_throughput.json")
    args = parser.parse_args()

    if args.torch_threads > 0:
        torch.set_num_threads(args.torch_threads)
    library = MotionLibrary(args.library)
    model = SimModel()
    rows = []
    print(f"{'N':>5} {'ours':>8} {'physics':>8} {'usual':>8} {'loop':>8} {'ours/physics':>13} {'ours/usual':>11} {'physics/usual':>14}"
          f"   (control steps/s; medians of {args.rounds} interleaved rounds)")
    for n in args.sizes:
        ours, work, close_ours = make_ours(library, n)
        usual, close_usual = make_usual(model, work)
        steppers = {"ours": ours, "physics": make_physics(model, work), "usual": usual, "loop": make_loop(model, work)}
        # Interleaved rounds: the machine's speed drifts (a shared VM), and each ratio compares
        # measurements taken seconds apart.
        rates: dict[str, list[float]] = {k: [] for k in steppers}
        for _ in range(args.rounds):
            for name, step in steppers.items():
                rates[name].append(n / _timed(step, args.seconds / args.rounds))
        close_ours()
        close_usual()
        ratio = {f"{a}_over_{b}": statistics.median(x / y for x, y in zip(rates[a], rates[b]))
                 for a, b in (("ours", "physics"), ("ours", "usual"), ("physics", "usual"))}
        row = {"num_envs": n, **{k: statistics.median(v) for k, v in rates.items()}, **ratio, "rounds": {k: v for k, v in rates.items()}}
        rows.append(row)
        # physics/usual is the most any environment on these cores can reach over the usual way.
        print(f"{n:>5} {row['ours']:>8.0f} {row['physics']:>8.0f} {row['usual']:>8.0f} {row['loop']:>8.0f} {ratio['ours_over_physics']:>13.2f} "
              f"{ratio['ours_over_usual']:>11.2f} {ratio['physics_over_usual']:>14.2f}", flush=True)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    meta = {
        "machine": f"{platform.machine()} {os.cpu_count()} cores, {platform.processor() or 'cpu'}",
        "torch_threads": torch.get_num_threads(),
        "mujoco": mujoco.__version__,
        "library_clips": len(library),
        "physics_hz": model.config.physics_hz,
        "substeps": model.config.substeps,
        "seconds_per_point": args.seconds,
        "rounds": args.rounds,
    }
    args.out.write_text(json.dumps({"meta": meta, "rows": rows}, indent=1))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
