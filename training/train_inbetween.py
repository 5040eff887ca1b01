"""Train stage 3's motion in-betweening skill (DAgger from the frozen tracker); resumes from ``<out>/checkpoint.pt``.

    python -m training.train_inbetween --config training/configs/inbetween_cpu.yaml [--set section.key=value ...]

``--export DIR`` writes ``inbetweening.{safetensors,json}`` (against the decoder of ``skills``).
Ctrl-C (or SIGTERM) once finishes the iteration and writes the checkpoint; a second time stops at once.
"""

from __future__ import annotations

import sys

from .stage_cli import distill_stage_main


def main(argv: list[str] | None = None) -> int:
    def build(path, overrides):
        from .stages.inbetweening import InbetweeningStage, load_inbetween_config

        return InbetweeningStage(load_inbetween_config(path, overrides))

    return distill_stage_main(argv, __doc__, build, "stage 3 in-betweening (DAgger)", "inbetweening")


if __name__ == "__main__":
    sys.exit(main())
