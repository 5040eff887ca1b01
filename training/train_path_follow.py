"""Train stage 4's path-following task (PPO over the language-prior mixture; the t2m priors and decoder frozen).

    python -m training.train_path_follow --config training/configs/path_follow_cpu.yaml [--set section.key=value ...]

It needs a trained ``text_to_motion`` checkpoint beside the shared decoder in ``skills``. ``--export DIR``
writes ``path_follow.{safetensors,json}``. Ctrl-C (or SIGTERM) once finishes the iteration and writes the checkpoint.
"""

from __future__ import annotations

import sys

from .stage_cli import distill_stage_main


def main(argv: list[str] | None = None) -> int:
    def build(path, overrides):
        from .stages.path_follow import PathFollowStage, load_path_follow_config

        return PathFollowStage(load_path_follow_config(path, overrides))

    return distill_stage_main(argv, __doc__, build, "stage 4 path follow (PPO)", "path_follow")


if __name__ == "__main__":
    sys.exit(main())
