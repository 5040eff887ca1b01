"""A smoke of benchmarks/distill_throughput.py's functions on tiny networks and a two-clip library."""

import importlib.util
import math
from pathlib import Path

import numpy as np
import torch
from program_fixtures import export_untrained_tracking

from hetskills_runtime.motion.clip import MotionClip
from hetskills_runtime.motion.library import MotionLibrary
from hetskills_runtime.sim.model import SimModel

ROOT = Path(__file__).resolve().parents[1]


def walking_clip(name: str, seconds: float, speed: float) -> MotionClip:
    """The rest pose gliding forward at ``speed`` m/s."""
    n = int(round(seconds * 30)) + 1
    rot = np.zeros((n, 24, 4), np.float32)
    rot[..., 0] = 1
    root = np.zeros((n, 3), np.float32)
    root[:, 2] = SimModel().standing_height
    root[:, 0] = speed * np.arange(n) / 30
    return MotionClip(30.0, root, rot, name)


def fake_encode(sentences):
    """Seeded unit vectors: no text model needed."""
    v = torch.randn(len(sentences), 384, generator=torch.Generator().manual_seed(0))
    return v / v.norm(dim=-1, keepdim=True)


def load_benchmark():
    spec = importlib.util.spec_from_file_location("distill_throughput", ROOT / "benchmarks" / "distill_throughput.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_benchmark_times_distillation_the_bare_env_and_both_networks(tmp_path):
    bench = load_benchmark()
    lib = MotionLibrary.from_clips([walking_clip("fast", 3.0, 1.0), walking_clip("slow", 2.5, 0.5)])
    lib.entries[0].captions = ["a person walks forward"]
    lib.entries[1].captions = ["a person walks to the left"]
    tiny = {"skills": str(export_untrained_tracking(tmp_path / "skills")), "algorithm.steps_per_env": 4, "algorithm.minibatches": 2,
            "algorithm.epochs": 1, "model.encoder.token_dim": 16, "model.encoder.heads": 2, "model.encoder.feedforward": 16,
            "model.encoder.layers": 1}
    row, stage = bench.bench_distill(lib, None, 3, 3, tiny, encode=fake_encode)
    assert row["measured_iterations"] == 2 and row["samples_per_iteration"] == 12
    assert row["distill_samples_per_s"] > 0 and 0 < row["collect_s"] < row["iteration_s"]
    parts = row["collect_student_s"] + row["collect_teacher_s"] + row["collect_env_step_s"]
    assert parts > 0 and row["collect_sim_step_s"] > 0 and row["collect_env_step_s"] > 0  # timings: no wall-clock bounds in tests
    assert all(math.isfinite(row[f"{k}_share"]) for k in ("student", "teacher", "env_step"))
    assert "step" not in vars(stage.env) and stage.distill.teacher is stage.teacher  # the timers are gone
    assert not stage.distill.student._forward_hooks and not stage.distill.student._forward_pre_hooks
    assert bench.bench_env(stage, 0.0) > 0
    nets = bench.bench_networks(stage, 0.0)
    assert nets["student_ms"] > 0 and nets["teacher_ms"] > 0
    assert bench.network_config(stage)["trainable_parameters"] > 0
    stage.env.close()
