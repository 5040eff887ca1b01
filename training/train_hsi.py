"""Train stage 3's human-scene interaction skill (PPO over the frozen shared decoder); resumes from ``<out>/checkpoint.pt``.

    python -m training.train_hsi --config training/configs/hsi_cpu.yaml [--set section.key=value ...]

``--export DIR`` writes ``scene_interaction.{safetensors,json}`` (against the decoder of ``skills``).
Ctrl-C (or SIGTERM) once finishes the iteration and writes the checkpoint; a second time stops at once.
"""

from __future__ import annotations

import sys

from .stage_cli import distill_stage_main


def main(argv: list[str] | None = None) -> int:
    def build(path, overrides):
        from .stages.scene_interaction import SceneInteractionStage, load_hsi_config

        return SceneInteractionStage(load_hsi_config(path, overrides))

    return distill_stage_main(argv, __doc__, build, "stage 3 human-scene interaction (PPO)", "scene_interaction", "furniture clips")


if __name__ == "__main__":
    sys.exit(main())
