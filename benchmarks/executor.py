"""Executor speed: env-seconds per wall second (simulated seconds x episodes / wall seconds) of the
executor for one episode and for K episodes side by side, against the bare environment step of the
same simulation (same model, same number of environments and control steps, constant PD targets:
the physics alone) in the same run; and the time of an encoder swap, on the demo program.

    python benchmarks/executor.py [--program programs/demo_tracking.yaml] [--episodes 1 64] [--unit-seconds 3] [--repeats 3] [--note "..."]

Targets (issue 36): >= 20 env-seconds per wall second (20x real time) for one episode, >= 200 for 64.
Uses the shipped skills when present, else freshly initialised ones (speed does not depend on
the weights; falls end units early, so every unit gets the same fixed duration here). With
``--repeats R`` every timing is the fastest of R runs (all R are kept in the result file), which
keeps a busy machine's interruptions out of the number. The load average at the start and
``--note`` (e.g. another job sharing the CPU) go into the result file.
Writes benchmarks/results/executor.json.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import tempfile
import time
from pathlib import Path

import torch

from hetskills_runtime.decoder import DecoderConfig, SharedDecoder
from hetskills_runtime.program.compile import compile_program
from hetskills_runtime.program.executor import ProgramExecutor
from hetskills_runtime.program.loader import load_program
from hetskills_runtime.program.models import Duration
from hetskills_runtime.sim.backend import make_backend
from hetskills_runtime.skills import available
from skill_library.tracking.export import export_tracking
from skill_library.tracking import TrackingEncoder, TrackingEncoderConfig


def skills_root() -> Path | None:
    if "shared_decoder" in available():
        return None
    root = Path(tempfile.mkdtemp(prefix="hetskills_bench_"))
    export_tracking(root, TrackingEncoder(TrackingEncoderConfig()), SharedDecoder(DecoderConfig()), {"data": {}, "training": {}})
    return root


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--program", type=Path, default=Path("programs/demo_tracking.yaml"))
    parser.add_argument("--episodes", type=int, nargs="+", default=[1, 64])
    parser.add_argument("--unit-seconds", type=float, default=3.0)
    parser.add_argument("--repeats", type=int, default=1, help="time every row this many times and keep the fastest")
    parser.add_argument("--torch-threads", type=int, default=None, help="torch.set_num_threads (default: torch's own)")
    parser.add_argument("--note", default="", help="stored with the results, e.g. what else ran on the machine")
    parser.add_argument("--out", type=Path, default=Path(__file__).parent / "results" / "executor.json")
    args = parser.parse_args()
    load = os.getloadavg()
    if args.torch_threads:
        torch.set_num_threads(args.torch_threads)

    program = load_program(args.program)
    for unit in program.units:  # a fixed duration per unit (falls do not end units here)
        unit.terminate = Duration(seconds=args.unit_seconds)
        unit.on_failure = "skip"
    root = skills_root()
    plan = compile_program(program, skills_root=root)
    rows = []
    targets = {1: 20.0, 64: 200.0}
    print(f"{'episodes':>8} {'sim s':>7} {'exec wall s':>11} {'exec env-s/s':>12} {'bare wall s':>11} {'bare env-s/s':>12} "
          f"{'exec/bare':>9} {'target':>7}")
    for k in args.episodes:
        # warm-up (not timed): numba's cached kernels load and torch's first calls happen here
        ProgramExecutor(plan, episodes=k, max_unit_seconds=0.1, end_on_fall=False).run()
        walls, bares = [], []
        for _ in range(args.repeats):
            executor = ProgramExecutor(plan, episodes=k, max_unit_seconds=args.unit_seconds + 1, end_on_fall=False)
            start = time.perf_counter()
            executor.run()
            walls.append(time.perf_counter() - start)
            sim = executor.time
            bares.append(_bare_step_seconds(executor, round(sim / executor.dt)))
        wall, bare = min(walls), min(bares)
        row = {"episodes": k, "simulated_s": sim, "wall_s": wall, "real_time_factor": sim / wall, "env_seconds_per_wall_s": k * sim / wall,
               "bare_step_wall_s": bare, "bare_env_seconds_per_wall_s": k * sim / bare, "executor_share_of_bare_speed": bare / wall,
               "encoder_swap_ms": 1000 * max(executor.swap_seconds), "wall_s_all": walls, "bare_step_wall_s_all": bares}
        if k in targets:
            row["target_env_seconds_per_wall_s"] = targets[k]
            row["meets_target"] = row["env_seconds_per_wall_s"] >= targets[k]
        rows.append(row)
        target = f"{targets[k]:g}" if k in targets else "-"
        print(f"{k:>8} {sim:>7.1f} {wall:>11.2f} {k * sim / wall:>12.1f} {bare:>11.2f} {k * sim / bare:>12.1f} {bare / wall:>9.2f} "
              f"{target:>7}", flush=True)
    swap = _swap_time(plan, root)
    print(f"encoder swap (load a tracking encoder from its checkpoint and put it in place): {swap * 1000:.1f} ms")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    meta = {"machine": f"{platform.machine()} {os.cpu_count()} cores", "torch_threads": torch.get_num_threads(), "program": str(args.program),
            "unit_seconds": args.unit_seconds, "repeats": args.repeats, "load_average_at_start": [round(v, 2) for v in load],
            "note": args.note}
    args.out.write_text(json.dumps({"meta": meta, "rows": rows, "encoder_swap_from_checkpoint_ms": swap * 1000}, indent=1))
    print(f"wrote {args.out}")


def _bare_step_seconds(executor: ProgramExecutor, steps: int) -> float:
    """Wall seconds of ``steps`` bare control steps of a fresh backend of the executor's model and
    environment count (constant PD targets: the standing pose), no skills, encoder or decoder."""
    sim = make_backend("mujoco", executor.model, executor.episodes, 0)
    targets = torch.zeros(executor.episodes, executor.prev_action.shape[1])
    sim.step(targets)  # warm-up
    start = time.perf_counter()
    for _ in range(steps):
        sim.step(targets)
    return time.perf_counter() - start


def _swap_time(plan, root: Path | None) -> float:
    """Seconds to load the tracking encoder from its checkpoint and put it into the plan."""
    from hetskills_runtime.skills import load_skill

    start = time.perf_counter()
    plan.encoders["tracking"], _ = load_skill("tracking", root, frozen=True)
    return time.perf_counter() - start


if __name__ == "__main__":
    main()
