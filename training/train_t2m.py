"""Train stage 2 (the text-to-motion skill, DAgger from the frozen tracker); resumes from ``<out>/checkpoint.pt``.

    python -m training.train_t2m --config training/configs/t2m_cpu.yaml [--set section.key=value ...]

``--export DIR`` writes ``text_to_motion.{safetensors,json}`` (against the decoder of ``skills``).
Ctrl-C (or SIGTERM) once finishes the iteration and writes the checkpoint; a second time stops at once.
"""

from __future__ import annotations

import argparse
import sys

from .train_tracking import parse_overrides


def main(argv: list[str] | None = None) -> int:
    from .progress import TrainingDisplay
    from .stages.text_to_motion import TextToMotionStage, load_t2m_config

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--config", default=None)
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    parser.add_argument("--iterations", type=int, default=None, help="stop after this many iterations in total")
    parser.add_argument("--export", default=None, help="folder to export the skill checkpoint to")
    parser.add_argument("--resume-point", default=None, help="also write a compact resume file (no optimiser state) to PATH")
    args = parser.parse_args(argv)
    try:
        cfg = load_t2m_config(args.config, parse_overrides(args.overrides))
        stage = TextToMotionStage(cfg)
        resumed = stage.runner.resume()
    except (ValueError, RuntimeError, FileNotFoundError) as exc:
        print(f"error: {str(exc).splitlines()[0]}", file=sys.stderr)
        return 2
    runner = stage.runner
    print(f"{'resuming at iteration ' + str(runner.iteration) if resumed else 'starting'}: {len(stage.library)} captioned clips, "
          f"{cfg.env.num_envs} envs, out {cfg.runner.out}", flush=True)
    total = args.iterations if args.iterations is not None else cfg.runner.iterations
    with TrainingDisplay(total, start=runner.iteration, title="stage 2 DAgger") as display:
        stats = stage.train(args.iterations, log=display.update)
    if stats.get("stopped"):
        print(f"stopped at iteration {runner.iteration}; checkpoint {runner.checkpoint_path}", flush=True)
    if args.resume_point:
        runner.save_resume_point(args.resume_point)
        print(f"wrote resume point {args.resume_point}")
    if args.export:
        stage.export(args.export)
        print(f"exported text_to_motion to {args.export}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
