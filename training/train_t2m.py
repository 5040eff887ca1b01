"""Train stage 2 (the text-to-motion skill, DAgger from the frozen tracker); resumes from ``<out>/checkpoint.pt``.

    python -m training.train_t2m --config training/configs/t2m_cpu.yaml [--set section.key=value ...]

``--export DIR`` writes ``text_to_motion.{safetensors,json}`` (against the decoder of ``skills``).
Ctrl-C (or SIGTERM) once finishes the iteration and writes the checkpoint; a second time stops at once.
"""

from __future__ import annotations

import sys

from .stage_cli import distill_stage_main


def main(argv: list[str] | None = None) -> int:
    def build(path, overrides):
        from .stages.text_to_motion import TextToMotionStage, load_t2m_config

        return TextToMotionStage(load_t2m_config(path, overrides))

    return distill_stage_main(argv, __doc__, build, "stage 2 DAgger", "text_to_motion", what="captioned clips")


if __name__ == "__main__":
    sys.exit(main())
