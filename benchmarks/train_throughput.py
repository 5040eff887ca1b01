"""Stage 1 training throughput (samples/s) against the bare environment, same run.

  train     TrackingStage iterations (the runner's loop): rollout (simulation + policy/critic inference) and the
            PPO update, on the default library's train split with the CPU config's networks and
            PPO settings (no behaviour-cloning warm start); samples/s over iterations 2..K (the
            first is excluded: warm-up)
  collect   the rollout part alone (samples/s of collect time)
  env       BatchedEnv.step (tracking task) with the reference hinge angles as PD targets, no networks

    python benchmarks/train_throughput.py [--sizes 16 64] [--iterations 3] [--threads T] [--update-threads U] [--library DIR]

Prints a table and writes benchmarks/results/train_throughput.json (with machine info and
the load average, since a shared machine skews the numbers). Torch threads follow the config
(``torch_threads`` while collecting, ``update_threads`` in the PPO update); ``--threads`` and
``--update-threads`` override them (0 = torch's own choice). Run it alone on the machine: with
other processes on the cores, 2 threads made the PPO update 5-10x slower (threads waiting on
each other).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import tempfile
import time
from pathlib import Path

import mujoco
import torch

from hetskills_runtime.motion.build import default_library_dir
from hetskills_runtime.motion.library import MotionLibrary
from training.stages.tracking import TrackingStage, load_train_config

ROOT = Path(__file__).resolve().parents[1]
CPU_CONFIG = ROOT / "training" / "configs" / "tracking_cpu.yaml"


def bench_train(library: MotionLibrary, config: Path, n: int, iterations: int, threads: dict) -> tuple[dict, TrackingStage]:
    with tempfile.TemporaryDirectory(prefix="train_throughput_") as out:
        # no behaviour-cloning warm start: it runs once before PPO and is not part of an iteration
        overrides = {"env.num_envs": n, "runner.out": out, "runner.checkpoint_minutes": 1e9, "warmstart.env_steps": 0, **threads}
        cfg = load_train_config(config, overrides)
        trainer = TrackingStage(cfg, library)
        marks: list[tuple[float, int, float]] = []  # (time, samples so far, collect seconds of the iteration)

        def log(stats: dict) -> None:
            if "iteration" in stats:
                marks.append((time.perf_counter(), stats["samples"], stats["collect_s"]))

        trainer.train(iterations, log=log)
    (t0, s0, _), (t1, s1, _) = marks[0], marks[-1]
    measured = marks[1:]
    per_iter = (t1 - t0) / len(measured)
    collect = sum(m[2] for m in measured) / len(measured)
    samples_per_iter = cfg.algorithm.steps_per_env * n
    row = {
        "train_samples_per_s": (s1 - s0) / (t1 - t0),
        "collect_samples_per_s": samples_per_iter / collect,
        "iteration_s": per_iter,
        "collect_s": collect,
        "update_s": per_iter - collect,
        "samples_per_iteration": samples_per_iter,
        "measured_iterations": len(measured),
    }
    return row, trainer


def bench_env(trainer: TrackingStage, seconds: float) -> float:
    """Env-only steps/s on the trainer's own task (same environments and config)."""
    env = trainer.env
    env.reset()
    env.step(env.task.reference(1).hinge_pos)  # warm-up
    iters, start = 0, time.perf_counter()
    while iters < 3 or time.perf_counter() - start < seconds:
        env.step(env.task.reference(1).hinge_pos)
        iters += 1
    return env.num_envs * iters / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--library", type=Path, default=None, help="library folder (default: the default library)")
    parser.add_argument("--split", default="train")
    parser.add_argument("--config", type=Path, default=CPU_CONFIG, help="training config (networks, PPO settings)")
    parser.add_argument("--sizes", type=int, nargs="+", default=[16, 64])
    parser.add_argument("--iterations", type=int, default=3, help="training iterations per size (the first is not timed)")
    parser.add_argument("--env-seconds", type=float, default=3.0, help="timing window of the env-only measurement")
    parser.add_argument("--threads", type=int, default=None, help="torch threads while collecting (default: the config's torch_threads)")
    parser.add_argument("--update-threads", type=int, default=None, help="torch threads of the PPO update (default: the config's update_threads)")
    parser.add_argument("--out", type=Path, default=Path(__file__).parent / "results" / "train_throughput.json")
    args = parser.parse_args()
    if args.iterations < 2:
        parser.error("--iterations must be at least 2 (the first one is not timed)")

    threads = {k: v for k, v in (("runner.torch_threads", args.threads), ("runner.update_threads", args.update_threads)) if v is not None}
    start = time.perf_counter()
    cfg = load_train_config(args.config, threads)
    library_dir = args.library or (Path(cfg.data.library) if cfg.data.library else default_library_dir())
    library = MotionLibrary(library_dir, split=args.split, contact_window=cfg.task.reward.contact_window)
    load_avg_start = os.getloadavg()
    rows = []
    header = f"{'N':>4} {'train':>9} {'collect':>9} {'env':>9} {'train/env':>10} {'iter s':>7} {'collect s':>10} {'update s':>9}"
    print(f"{len(library)} {args.split} clips from {library_dir}; config {args.config.name}; samples (control steps) per second")
    print(header, flush=True)
    for n in args.sizes:
        row, trainer = bench_train(library, args.config, n, args.iterations, threads)
        env = bench_env(trainer, args.env_seconds)
        trainer.env.close()
        row = {"num_envs": n, **row, "env_steps_per_s": env, "train_over_env": row["train_samples_per_s"] / env}
        rows.append(row)
        print(
            f"{n:>4} {row['train_samples_per_s']:>9.0f} {row['collect_samples_per_s']:>9.0f} {env:>9.0f} {row['train_over_env']:>10.2f} "
            f"{row['iteration_s']:>7.2f} {row['collect_s']:>10.2f} {row['update_s']:>9.2f}",
            flush=True,
        )
    meta = {
        "machine": f"{platform.machine()} {os.cpu_count()} cores, {platform.processor() or 'cpu'} ({platform.node()})",
        "python": platform.python_version(),
        "torch": torch.__version__,
        "torch_threads": cfg.runner.torch_threads,
        "update_threads": cfg.runner.update_threads or cfg.runner.torch_threads,
        "mujoco": mujoco.__version__,
        "device": "cpu",
        "config": str(args.config.relative_to(ROOT) if args.config.is_relative_to(ROOT) else args.config),
        "networks": {"decoder": cfg.model.decoder.to_dict(), "encoder": cfg.model.encoder.to_dict(), "critic_hidden": cfg.model.critic_hidden},
        "ppo": {"steps_per_env": cfg.algorithm.steps_per_env, "epochs": cfg.algorithm.epochs, "minibatches": cfg.algorithm.minibatches},
        "library": str(library_dir),
        "split": args.split,
        "library_clips": len(library),
        "iterations": args.iterations,
        "env_seconds": args.env_seconds,
        "load_average_start": load_avg_start,
        "load_average_end": os.getloadavg(),
        "total_seconds": time.perf_counter() - start,
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps({"meta": meta, "rows": rows}, indent=1))
    print(f"wrote {args.out} ({meta['total_seconds']:.0f} s)")


if __name__ == "__main__":
    main()
