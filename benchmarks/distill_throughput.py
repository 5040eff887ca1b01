"""Stage 2 (text-to-motion DAgger) distillation throughput (samples/s) against the bare environment, same run.

  distill   TextToMotionStage iterations (the runner's loop): rollout (simulation + student and
            teacher inference, the labels stored) and the Distill update, on the default library's
            captioned train clips of 2-9 s with the CPU config's networks; samples/s over iterations
            2..K (the first is excluded: warm-up)
  collect   the rollout part alone (samples/s of collect time)
  env       BatchedEnv.step on the same environments (text-to-motion task) with the reference's next
            frame hinge angles (``env.task.refs[1].hinge_pos``) as PD targets, no networks

The collect time is split, inside the timed iterations, into the student's forward, the teacher's
forward, ``env.step`` (itself split into the physics ``sim.step``, the task's ``evaluate``,
``observe`` and episode ``start``) and the rest (storage, episode statistics); ``*_share`` are
fractions of the collect time. Separately, the student and teacher are timed on one batch of the
env's observations (``student_ms`` / ``teacher_ms`` per call at that N, no grad, the collect
threads).

    python benchmarks/distill_throughput.py [--sizes 32 64 128] [--iterations 3] [--threads T] [--update-threads U] [--library DIR]

Prints a table and writes benchmarks/results/distill_throughput.json (with machine info and the
load average, since a shared machine skews the numbers). Torch threads follow the config
(``torch_threads`` while collecting, ``update_threads`` in the update); ``--threads`` and
``--update-threads`` override them (0 = torch's own choice). Nothing is written to the repository
but the result file: the runner's output goes to a temporary folder, with no periodic checkpoint.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import tempfile
import time
from collections import defaultdict
from pathlib import Path

import mujoco
import torch

from hetskills_runtime.motion.library import MotionLibrary
from training.stages.text_to_motion import TextToMotionStage, captioned_clip_ids, load_t2m_config, teacher_view

ROOT = Path(__file__).resolve().parents[1]
CPU_CONFIG = ROOT / "training" / "configs" / "t2m_cpu.yaml"
PARTS = ("student", "teacher", "env_step", "sim_step", "task_evaluate", "task_observe", "task_start")


class CollectTimers:
    """Wall time of the student's and teacher's no-grad forwards and of env.step and its parts, by patching
    the instances (forward hooks; instance attributes over the bound methods) until :meth:`close`."""

    def __init__(self, stage: TextToMotionStage):
        self.total: dict[str, float] = defaultdict(float)
        self.calls: dict[str, int] = defaultdict(int)
        self._undo = []
        self._hook(stage.distill.student, "student")
        if isinstance(stage.distill.teacher, torch.nn.Module):
            self._hook(stage.distill.teacher, "teacher")
        else:
            self._wrap(stage.distill, "teacher", "teacher")
        env = stage.env
        self._wrap(env, "step", "env_step")
        self._wrap(env.sim, "step", "sim_step")
        self._wrap(env.task, "evaluate", "task_evaluate")
        self._wrap(env.task, "observe", "task_observe")
        self._wrap(env.task, "start", "task_start")

    def _hook(self, module: torch.nn.Module, name: str) -> None:
        started: list[float] = []

        def pre(mod, args):
            if not torch.is_grad_enabled():  # the rollout's forwards, not the update's
                started.append(time.perf_counter())

        def post(mod, args, out):
            if started:
                self.total[name] += time.perf_counter() - started.pop()
                self.calls[name] += 1

        handles = [module.register_forward_pre_hook(pre), module.register_forward_hook(post)]
        self._undo.append(lambda: [h.remove() for h in handles])

    def _wrap(self, owner, attr: str, name: str) -> None:
        inner = getattr(owner, attr)
        own = attr in vars(owner)  # an instance attribute (restored), else a bound method (unshadowed)

        def timed(*args, **kwargs):
            t = time.perf_counter()
            try:
                return inner(*args, **kwargs)
            finally:
                self.total[name] += time.perf_counter() - t
                self.calls[name] += 1

        setattr(owner, attr, timed)
        self._undo.append(lambda: setattr(owner, attr, inner) if own else vars(owner).pop(attr, None))

    def snapshot(self) -> dict[str, tuple[float, int]]:
        return {k: (self.total[k], self.calls[k]) for k in PARTS}

    def close(self) -> None:
        for undo in reversed(self._undo):
            undo()
        self._undo.clear()


def load_captioned_library(cfg, split: str | None = None, folder: Path | None = None) -> MotionLibrary:
    """The stage's own library: the captioned clips of the split within the config's durations."""
    from hetskills_runtime.motion.build import default_library_dir

    folder = Path(folder or cfg.data.library or default_library_dir())
    ids = captioned_clip_ids(folder, split or cfg.data.split, cfg.data.min_seconds, cfg.data.max_seconds, cfg.data.teacher_tracked)
    return MotionLibrary(folder, clip_ids=ids, contact_window=cfg.task.reward.contact_window)


def bench_distill(library: MotionLibrary, config: Path | None, n: int, iterations: int, overrides: dict | None = None,
                  encode=None) -> tuple[dict, TextToMotionStage]:
    """Runs ``iterations`` runner iterations at ``num_envs = n``; times iterations 2..K."""
    with tempfile.TemporaryDirectory(prefix="distill_throughput_") as out:
        cfg = load_t2m_config(config, {**(overrides or {}), "env.num_envs": n, "runner.out": out, "runner.checkpoint_minutes": 1e9})
        stage = TextToMotionStage(cfg, library=library, encode=encode)
        timers = CollectTimers(stage)
        marks: list[tuple[float, int, float, dict]] = []  # (time, samples so far, collect seconds of the iteration, timers)

        def log(stats: dict) -> None:
            if "iteration" in stats:
                marks.append((time.perf_counter(), stats["samples"], stats["collect_s"], timers.snapshot()))

        try:
            stage.runner.learn(iterations, log=log)
        finally:
            timers.close()
    (t0, s0, _, p0), (t1, s1, _, p1) = marks[0], marks[-1]
    measured = marks[1:]
    per_iter = (t1 - t0) / len(measured)
    collect = sum(m[2] for m in measured) / len(measured)
    samples_per_iter = cfg.algorithm.steps_per_env * n
    parts = {k: (p1[k][0] - p0[k][0]) / len(measured) for k in PARTS}  # seconds per iteration
    calls = {k: (p1[k][1] - p0[k][1]) / len(measured) for k in PARTS}
    timed_collect = collect if collect > 0 else float("nan")
    row = {
        "distill_samples_per_s": (s1 - s0) / (t1 - t0),
        "collect_samples_per_s": samples_per_iter / collect,
        "iteration_s": per_iter,
        "collect_s": collect,
        "update_s": per_iter - collect,
        "samples_per_iteration": samples_per_iter,
        "measured_iterations": len(measured),
        **{f"collect_{k}_s": parts[k] for k in PARTS},
        "collect_other_s": collect - parts["student"] - parts["teacher"] - parts["env_step"],
        **{f"{k}_share": parts[k] / timed_collect for k in ("student", "teacher", "env_step", "sim_step", "task_evaluate",
                                                             "task_observe", "task_start")},
        "task_start_calls_per_iteration": calls["task_start"],
    }
    return row, stage


def _time_calls(fn, seconds: float, min_calls: int = 5) -> float:
    """Milliseconds per call of ``fn()`` (after one warm-up call)."""
    fn()
    calls, start = 0, time.perf_counter()
    while calls < min_calls or time.perf_counter() - start < seconds:
        fn()
        calls += 1
    return 1000 * (time.perf_counter() - start) / calls


def bench_networks(stage: TextToMotionStage, seconds: float) -> dict:
    """The student's and teacher's forward on one batch of the env's current observations, no grad,
    as in the rollout (the teacher sees the privileged reference future, the student does not)."""
    obs = stage.env.observe()
    student_obs = type(obs)({k: v for k, v in obs.items() if k != "privileged"})
    teacher_obs = teacher_view(obs)
    with torch.no_grad():
        student = _time_calls(lambda: stage.distill.student(student_obs), seconds)
        teacher = _time_calls(lambda: stage.distill.teacher(teacher_obs), seconds)
    return {"student_ms": student, "teacher_ms": teacher}


def bench_env(stage: TextToMotionStage, seconds: float) -> float:
    """Env-only steps/s on the stage's own environments, the reference's next frame as PD targets."""
    env = stage.env
    env.reset()
    env.step(env.task.refs[1].hinge_pos)  # warm-up
    iters, start = 0, time.perf_counter()
    while iters < 3 or time.perf_counter() - start < seconds:
        env.step(env.task.refs[1].hinge_pos)
        iters += 1
    return env.num_envs * iters / (time.perf_counter() - start)


def network_config(stage: TextToMotionStage) -> dict:
    teacher = stage.teacher
    return {"student_encoder": stage.policy.encoder.config.to_dict(), "decoder": stage.policy.decoder.config.to_dict(),
            "teacher_encoder": teacher.encoder.config.to_dict() if hasattr(teacher.encoder, "config") else None,
            "trainable_parameters": sum(p.numel() for p in stage.distill.params),
            "teacher_parameters": sum(p.numel() for p in teacher.parameters())}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--library", type=Path, default=None, help="library folder (default: the config's, else the default library)")
    parser.add_argument("--split", default=None, help="clip split (default: the config's, train)")
    parser.add_argument("--config", type=Path, default=CPU_CONFIG, help="stage-2 config (networks, Distill settings)")
    parser.add_argument("--sizes", type=int, nargs="+", default=[32, 64, 128])
    parser.add_argument("--iterations", type=int, default=3, help="runner iterations per size (the first is not timed)")
    parser.add_argument("--env-seconds", type=float, default=3.0, help="timing window of the env-only measurement")
    parser.add_argument("--net-seconds", type=float, default=1.0, help="timing window of each network's forward")
    parser.add_argument("--threads", type=int, default=None, help="torch threads while collecting (default: the config's torch_threads)")
    parser.add_argument("--update-threads", type=int, default=None, help="torch threads of the update (default: the config's update_threads)")
    parser.add_argument("--note", action="append", default=[], help="a note for the result file (repeatable)")
    parser.add_argument("--out", type=Path, default=Path(__file__).parent / "results" / "distill_throughput.json")
    args = parser.parse_args()
    if args.iterations < 2:
        parser.error("--iterations must be at least 2 (the first one is not timed)")

    overrides = {k: v for k, v in (("runner.torch_threads", args.threads), ("runner.update_threads", args.update_threads)) if v is not None}
    if args.split:
        overrides["data.split"] = args.split
    start = time.perf_counter()
    load_avg_start = os.getloadavg()
    cfg = load_t2m_config(args.config, overrides)
    library = load_captioned_library(cfg, folder=args.library)
    rows, networks = [], None
    print(f"{len(library)} captioned {cfg.data.split} clips ({cfg.data.min_seconds:g}-{cfg.data.max_seconds:g} s) from {library.folder}; "
          f"config {args.config.name}; samples (control steps) per second; ms per call at N", flush=True)
    header = (f"{'N':>4} {'distill':>8} {'collect':>8} {'env':>8} {'dist/env':>9} {'iter s':>7} {'coll s':>7} {'upd s':>7}"
              f" {'stud%':>6} {'teach%':>7} {'env%':>5} {'stud ms':>8} {'teach ms':>9} {'env ms':>7}")
    for n in args.sizes:
        built = time.perf_counter()
        row, stage = bench_distill(library, args.config, n, args.iterations, overrides)
        env = bench_env(stage, args.env_seconds)
        nets = bench_networks(stage, args.net_seconds)
        networks = networks or network_config(stage)
        stage.env.close()
        row = {"num_envs": n, **row, "env_steps_per_s": env, "distill_over_env": row["distill_samples_per_s"] / env,
               **nets, "env_step_ms": 1000 * n / env, "seconds": time.perf_counter() - built}
        rows.append(row)
        if len(rows) == 1:
            print(header, flush=True)
        print(
            f"{n:>4} {row['distill_samples_per_s']:>8.0f} {row['collect_samples_per_s']:>8.0f} {env:>8.0f} {row['distill_over_env']:>9.2f} "
            f"{row['iteration_s']:>7.2f} {row['collect_s']:>7.2f} {row['update_s']:>7.2f} {100 * row['student_share']:>6.0f} "
            f"{100 * row['teacher_share']:>7.0f} {100 * row['env_step_share']:>5.0f} {row['student_ms']:>8.1f} {row['teacher_ms']:>9.1f} "
            f"{row['env_step_ms']:>7.1f}",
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
        "networks": networks,
        "distill": {"steps_per_env": cfg.algorithm.steps_per_env, "epochs": cfg.algorithm.epochs, "minibatches": cfg.algorithm.minibatches},
        "task": {"rsi_probability": cfg.task.rsi_probability, "rmi_probability": cfg.task.rmi_probability},
        "library": str(library.folder),
        "split": cfg.data.split,
        "library_clips": len(library),
        "iterations": args.iterations,
        "env_seconds": args.env_seconds,
        "net_seconds": args.net_seconds,
        "target_distill_over_env": 0.7,
        "load_average_start": load_avg_start,
        "load_average_end": os.getloadavg(),
        "total_seconds": time.perf_counter() - start,
        "notes": args.note,
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps({"meta": meta, "rows": rows}, indent=1))
    print(f"wrote {args.out} ({meta['total_seconds']:.0f} s)")


if __name__ == "__main__":
    main()
