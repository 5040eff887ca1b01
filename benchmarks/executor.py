"""Executor speed: real-time factor (simulated seconds per wall second) of one episode and of
K episodes side by side, and the time of an encoder swap, on the demo program.

    python benchmarks/executor.py [--program programs/demo_tracking.yaml] [--episodes 1 64] [--unit-seconds 3]

Uses the shipped skills when present, else freshly initialised ones (speed does not depend on
the weights; falls end units early, so every unit gets the same fixed duration here).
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
    parser.add_argument("--out", type=Path, default=Path(__file__).parent / "results" / "executor.json")
    args = parser.parse_args()

    program = load_program(args.program)
    for unit in program.units:  # a fixed duration per unit (falls do not end units here)
        unit.terminate = Duration(seconds=args.unit_seconds)
        unit.on_failure = "skip"
    root = skills_root()
    plan = compile_program(program, skills_root=root)
    rows = []
    print(f"{'episodes':>8} {'sim s':>7} {'wall s':>7} {'real-time factor':>17} {'env-seconds per wall s':>23}")
    for k in args.episodes:
        executor = ProgramExecutor(plan, episodes=k, max_unit_seconds=args.unit_seconds + 1, end_on_fall=False)
        start = time.perf_counter()
        executor.run()
        wall = time.perf_counter() - start
        sim = executor.time
        rows.append({"episodes": k, "simulated_s": sim, "wall_s": wall, "real_time_factor": sim / wall, "env_seconds_per_wall_s": k * sim / wall,
                     "encoder_swap_ms": 1000 * max(executor.swap_seconds)})
        print(f"{k:>8} {sim:>7.1f} {wall:>7.1f} {sim / wall:>17.2f} {k * sim / wall:>23.1f}", flush=True)
    swap = _swap_time(plan, root)
    print(f"encoder swap (load a tracking encoder from its checkpoint and put it in place): {swap * 1000:.1f} ms")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    meta = {"machine": f"{platform.machine()} {os.cpu_count()} cores", "torch_threads": torch.get_num_threads(), "program": str(args.program)}
    args.out.write_text(json.dumps({"meta": meta, "rows": rows, "encoder_swap_from_checkpoint_ms": swap * 1000}, indent=1))
    print(f"wrote {args.out}")


def _swap_time(plan, root: Path | None) -> float:
    """Seconds to load the tracking encoder from its checkpoint and put it into the plan."""
    from hetskills_runtime.skills import load_skill

    start = time.perf_counter()
    plan.encoders["tracking"], _ = load_skill("tracking", root, frozen=True)
    return time.perf_counter() - start


if __name__ == "__main__":
    main()
