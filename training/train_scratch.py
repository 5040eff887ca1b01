"""Train (or evaluate) stage 4's baseline: PPO from scratch on joint actions, on a downstream task's env and reward.

    python -m training.train_scratch --config training/configs/pick_up_scratch_cpu.yaml [--set section.key=value ...]
    python -m training.train_scratch --config training/configs/strike_scratch_cpu.yaml
    python -m training.train_scratch --config training/configs/pick_up_scratch_cpu.yaml --evaluate 256 [--json out/pick_up_scratch.json]

No shared decoder, no priors (``training/stages/scratch.py``). Resumes from ``<runner.out>/checkpoint.pt``; writes
``metrics.jsonl`` there (``samples``, ``episode_reward``: ``scripts/plot_curves.py`` draws it beside the skill's run).
``--export DIR`` writes ``<task>_scratch.{safetensors,json}`` (kind ``baseline``: not a skill, ``hetskills eval task``
does not load it). ``--evaluate N`` trains nothing: it runs N deterministic episodes of the checkpoint in
``runner.out`` and reports the success rate by the task's rule (``skill_library/downstream_eval.py``), the reward, the
failures and the naturalness statistics (mean joint power, mean jerk); ``--json`` writes the report.
Ctrl-C (or SIGTERM) once finishes the iteration and writes the checkpoint.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from .stage_cli import distill_stage_main


def _build(path, overrides):
    from .stages.scratch import ScratchStage, load_scratch_config

    return ScratchStage(load_scratch_config(path, overrides))


def evaluate_main(argv: list[str]) -> int:
    from skill_library.downstream_eval import summary_rows

    from .stage_cli import open_stage

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--config", default=None)
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    parser.add_argument("--evaluate", type=int, required=True, metavar="N", help="episodes to run (no training)")
    parser.add_argument("--num-envs", type=int, default=32, help="episodes run in parallel")
    parser.add_argument("--seed", type=int, default=0, help="the evaluation env's seed")
    parser.add_argument("--max-seconds", type=float, default=None, help="episode time limit (default: the config's)")
    parser.add_argument("--json", default=None, help="write the report (every episode, the naturalness statistics) here")
    args = parser.parse_args(argv)
    if args.evaluate < 1:
        print("error: --evaluate needs at least 1 episode", file=sys.stderr)
        return 2
    opened = open_stage(_build, args.config, args.overrides)
    if opened is None:
        return 2
    stage, resumed = opened
    if not resumed:
        print(f"warning: no checkpoint in {stage.cfg.runner.out}: evaluating the untrained policy", file=sys.stderr)
    result = stage.evaluate(args.evaluate, args.num_envs, args.seed, args.max_seconds)
    print(f"{stage.cfg.skill} scratch baseline (iteration {stage.runner.iteration}, {stage.runner.samples} samples)")
    for name, value in summary_rows(result):
        print(f"  {name:<22} {value}")
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(result.to_dict(), indent=1))
        print(f"wrote {args.json}")
    return 0


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if any(a == "--evaluate" or a.startswith("--evaluate=") for a in argv):
        return evaluate_main(argv)
    return distill_stage_main(argv, __doc__, _build, "stage 4 baseline: PPO from scratch (joint actions)",
                              "the scratch baseline (<task>_scratch)")


if __name__ == "__main__":
    sys.exit(main())
