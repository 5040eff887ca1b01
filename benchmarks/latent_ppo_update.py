"""Stage 4's PPO update: the frozen language prior's candidates reused from the rollout against recomputed per minibatch.

The prior (the text-to-motion encoder, M prompts per part) is frozen, so its candidates for a stored observation never
change during an update. The rollout keeps them (``RolloutStorage.policy_inputs``) and every minibatch of every epoch
takes them back; before, each minibatch ran the prior again (epochs x the rollout's rows through M Transformer passes).
This script collects one rollout of a downstream task's CPU config (the shipped prior and decoder) and times the PPO
update both ways in the same process, taking turns, from the same starting weights and optimiser state:

    python benchmarks/latent_ppo_update.py [--config training/configs/pick_up_cpu.yaml] [--task pick_up] [--repeats 5]

Also times the rollout (``collect``), so the table gives the whole iteration's share. Writes
benchmarks/results/latent_ppo_update.json (machine, load average, every timing).
"""

from __future__ import annotations

import argparse
import copy
import json
import os
import platform
import tempfile
import time
from pathlib import Path

import torch

from training.algorithms.ppo import ppo_update

ROOT = Path(__file__).resolve().parents[1]


def build_stage(task: str, config: Path, out: Path):
    overrides = {"runner.out": str(out), "runner.resume_from": ""}
    if task == "path_follow":
        from training.stages.path_follow import PathFollowStage, load_path_follow_config

        return PathFollowStage(load_path_follow_config(config, {**overrides, "task.moving_start_probability": 0.0}))
    from training.stages.pick_place import load_pick_place_config, pick_place_stage

    return pick_place_stage(task, load_pick_place_config(task, config, overrides))


def collect(stage) -> float:
    """One rollout into the PPO storage (the runner's loop without the update); its wall seconds."""
    env, ppo = stage.env, stage.ppo
    obs = env.reset()
    start = time.perf_counter()
    for _ in range(ppo.cfg.steps_per_env):
        action = ppo.act(obs)
        obs, reward, terminated, truncated, info = env.step(action)
        ppo.process_env_step(reward, terminated, truncated, info)
    ppo.compute_returns(obs)
    return time.perf_counter() - start


def timed_update(stage, reuse: bool, state: dict) -> float:
    """Wall seconds of one ``ppo_update`` from ``state`` (weights and optimisers), reusing the stored candidates or not."""
    ppo = stage.ppo
    ppo.load_state_dict(copy.deepcopy(state))
    storage = ppo.storage
    kept = storage.policy_inputs
    if not reuse:
        storage.policy_inputs = {}
    generator = torch.Generator().manual_seed(0)  # the same minibatches both ways
    start = time.perf_counter()
    ppo_update(ppo.policy, ppo.critic, ppo.policy_opt, ppo.critic_opt, storage, ppo.cfg, generator, ppo.regularisers)
    seconds = time.perf_counter() - start
    storage.policy_inputs = kept
    return seconds


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--task", default="pick_up", choices=["pick_up", "carry_to", "put_down", "path_follow"])
    parser.add_argument("--config", type=Path, default=ROOT / "training" / "configs" / "pick_up_cpu.yaml")
    parser.add_argument("--repeats", type=int, default=5, help="updates timed per variant, taking turns")
    parser.add_argument("--threads", type=int, default=1, help="torch threads (the CPU configs' update_threads beside a job: 1)")
    parser.add_argument("--note", default="", help="stored with the results, e.g. what else ran on the machine")
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "latent_ppo_update.json")
    args = parser.parse_args()
    load = os.getloadavg()
    torch.set_num_threads(args.threads)
    stage = build_stage(args.task, args.config, Path(tempfile.mkdtemp(prefix="hetskills_latent_ppo_")))
    collect_s = collect(stage)
    state = copy.deepcopy(stage.ppo.state_dict())
    timed_update(stage, True, state)  # warm-up
    times: dict[str, list[float]] = {"reused": [], "recomputed": []}
    for _ in range(args.repeats):
        times["reused"].append(timed_update(stage, True, state))
        times["recomputed"].append(timed_update(stage, False, state))
    best = {k: min(v) for k, v in times.items()}
    rows = stage.ppo.cfg.steps_per_env * stage.cfg.env.num_envs
    print(f"{args.task}: rollout of {rows} rows {collect_s:.2f} s; update (fastest of {args.repeats}): "
          f"reused candidates {best['reused']:.2f} s, recomputed {best['recomputed']:.2f} s, "
          f"ratio {best['recomputed'] / best['reused']:.2f}x; iteration {collect_s + best['recomputed']:.2f} -> "
          f"{collect_s + best['reused']:.2f} s")
    meta = {"machine": f"{platform.machine()} {os.cpu_count()} cores", "torch": torch.__version__, "torch_threads": args.threads,
            "task": args.task, "config": str(args.config.relative_to(ROOT) if args.config.is_absolute() else args.config),
            "rows_per_rollout": rows, "epochs": stage.ppo.cfg.epochs, "minibatches": stage.ppo.cfg.minibatches,
            "prompts_per_part": stage.policy.prior.num_branches, "load_average_at_start": [round(v, 2) for v in load], "note": args.note}
    result = {"meta": meta, "collect_s": collect_s, "update_s": times, "update_s_fastest": best,
              "update_speedup": best["recomputed"] / best["reused"],
              "iteration_speedup": (collect_s + best["recomputed"]) / (collect_s + best["reused"])}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=1))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
