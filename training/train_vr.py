"""Train stage 3's VR tracking skill (DAgger from the frozen tracker); resumes from ``<out>/checkpoint.pt``.

    python -m training.train_vr --config training/configs/vr_cpu.yaml [--set section.key=value ...]

``--export DIR`` writes ``vr_tracking.{safetensors,json}`` (against the decoder of ``skills``).
Ctrl-C (or SIGTERM) once finishes the iteration and writes the checkpoint; a second time stops at once.
"""

from __future__ import annotations

import sys

from .stage_cli import distill_stage_main


def main(argv: list[str] | None = None) -> int:
    def build(path, overrides):
        from .stages.vr_tracking import VRTrackingStage, load_vr_config

        return VRTrackingStage(load_vr_config(path, overrides))

    return distill_stage_main(argv, __doc__, build, "stage 3 VR tracking (DAgger)", "vr_tracking")


if __name__ == "__main__":
    sys.exit(main())
