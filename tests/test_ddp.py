"""Stage-1 training under torchrun: 2 CPU ranks (gloo) for 2 iterations end with identical weights."""

import os
import socket
import subprocess
import sys
from pathlib import Path

import numpy as np
import torch

from hetskills_runtime.motion.clip import MotionClip
from hetskills_runtime.motion.library import ClipEntry, Manifest
from hetskills_runtime.sim.model import SimModel

ROOT = Path(__file__).resolve().parents[1]


def write_library(folder: Path) -> None:
    (folder / "clips").mkdir(parents=True)
    height = SimModel().standing_height
    entries = []
    for k, speed in enumerate((0.0, 0.5)):
        n = 31
        rot = np.zeros((n, 24, 4), np.float32)
        rot[..., 0] = 1
        root = np.zeros((n, 3), np.float32)
        root[:, 2] = height
        root[:, 0] = speed * np.arange(n) / 30.0
        MotionClip(30.0, root, rot, f"c{k}").save(folder / "clips" / f"c{k}.npz")
        entries.append(ClipEntry(id=f"c{k}", file=f"clips/c{k}.npz", source="test", dataset="test", duration=1.0, num_frames=n, fps=30.0))
    Manifest(clips=entries).write(folder)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_two_ranks_stay_identical(tmp_path):
    write_library(tmp_path / "lib")
    sets = [
        f"data.library={tmp_path / 'lib'}", f"runner.out={tmp_path / 'run'}", "env.num_envs=3", "algorithm.steps_per_env=4",
        "algorithm.minibatches=2", "algorithm.epochs=1", "model.decoder.state_hidden=[32]", "model.decoder.controller_hidden=[32]",
        "model.decoder.state_feature_dim=32", "model.encoder.hidden=[32]", "model.critic_hidden=[32]",
    ]
    cmd = [sys.executable, "-m", "torch.distributed.run", "--nproc_per_node", "2", "--master_addr", "127.0.0.1", "--master_port", str(free_port()),
           "-m", "training.train_tracking", "--iterations", "2", "--params-out", str(tmp_path / "params")]
    for s in sets:
        cmd += ["--set", s]
    env = dict(os.environ, OMP_NUM_THREADS="1", MUJOCO_GL="egl")
    result = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    a = torch.load(tmp_path / "params.0.pt")
    b = torch.load(tmp_path / "params.1.pt")
    assert a.keys() == b.keys() and len(a) > 10
    for name in a:
        assert torch.equal(a[name], b[name]), name
    # Both ranks trained: the checkpoint counts both ranks' samples and 2 iterations x 2 minibatches of Adam steps.
    ckpt = torch.load(tmp_path / "run" / "checkpoint.pt", weights_only=False)
    assert ckpt["iteration"] == 2 and ckpt["samples"] == 2 * 4 * 3 * 2
    steps = {int(s["step"]) for s in ckpt["policy_opt"]["state"].values()}
    assert steps == {4}
