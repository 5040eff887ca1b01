"""Warm-start stage 3's human-scene interaction skill by DAgger from the frozen tracker; resumes from ``<out>/checkpoint.pt``.

    python -m training.train_hsi_distill --config training/configs/hsi_distill_cpu.yaml [--set section.key=value ...]

``--export DIR`` writes ``scene_interaction.{safetensors,json}`` (against the decoder of ``skills``); the PPO stage
(``training.train_hsi``) starts from it with ``model.init_from: DIR`` and ``model.init_skill: scene_interaction``.
Ctrl-C (or SIGTERM) once finishes the iteration and writes the checkpoint; a second time stops at once.
"""

from __future__ import annotations

import sys

from .stage_cli import distill_stage_main


def main(argv: list[str] | None = None) -> int:
    def build(path, overrides):
        from .stages.scene_interaction_distill import SceneInteractionDistillStage, load_hsi_distill_config

        return SceneInteractionDistillStage(load_hsi_distill_config(path, overrides))

    return distill_stage_main(argv, __doc__, build, "stage 3 human-scene interaction (DAgger warm start)", "scene_interaction",
                              "furniture clips")


if __name__ == "__main__":
    sys.exit(main())
