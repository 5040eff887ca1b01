"""Train one of stage 4's pick-and-place stages (PPO over the language-prior mixture; the t2m priors and decoder frozen).

    python -m training.train_pick_place --task pick_up --config training/configs/pick_up_cpu.yaml [--set section.key=value ...]
    python -m training.train_pick_place --task carry_to --config training/configs/carry_to_cpu.yaml
    python -m training.train_pick_place --task put_down --config training/configs/put_down_cpu.yaml

It needs a trained ``text_to_motion`` checkpoint beside the shared decoder in ``skills``. ``--export DIR`` writes
``<task>.{safetensors,json}``. Ctrl-C (or SIGTERM) once finishes the iteration and writes the checkpoint.
"""

from __future__ import annotations

import sys

from .stage_cli import distill_stage_main

TASK_NAMES = ("pick_up", "carry_to", "put_down")


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    task = None
    for i, arg in enumerate(argv):
        if arg == "--task" and i + 1 < len(argv):
            task = argv[i + 1]
            del argv[i : i + 2]
            break
        if arg.startswith("--task="):
            task = arg.split("=", 1)[1]
            del argv[i]
            break
    if task not in TASK_NAMES:
        print(f"error: --task must be one of {', '.join(TASK_NAMES)} (got {task!r})\n\n{__doc__}", file=sys.stderr)
        return 2

    def build(path, overrides):
        from .stages.pick_place import load_pick_place_config, pick_place_stage

        return pick_place_stage(task, load_pick_place_config(task, path, overrides))

    return distill_stage_main(argv, __doc__, build, f"stage 4 {task.replace('_', '-')} (PPO)", task)


if __name__ == "__main__":
    sys.exit(main())
