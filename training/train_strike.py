"""Train stage 4's strike task (PPO over the language-prior mixture; the t2m priors and decoder frozen).

    python -m training.train_strike --config training/configs/strike_kick_cpu.yaml [--set section.key=value ...]
    python -m training.train_strike --config training/configs/strike_push_cpu.yaml

The config's ``style`` (kick or push) picks the prompt set. It needs a trained ``text_to_motion`` checkpoint
beside the shared decoder in ``skills``. ``--export DIR`` writes ``strike.{safetensors,json}`` (the style in its
manifest; one style per exported checkpoint). Ctrl-C (or SIGTERM) once finishes the iteration and writes the checkpoint.
"""

from __future__ import annotations

import sys

from .stage_cli import distill_stage_main


def main(argv: list[str] | None = None) -> int:
    def build(path, overrides):
        from .stages.strike import StrikeStage, load_strike_config

        return StrikeStage(load_strike_config(path, overrides))

    return distill_stage_main(argv, __doc__, build, "stage 4 strike (PPO)", "strike")


if __name__ == "__main__":
    sys.exit(main())
