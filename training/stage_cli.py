"""The command line of a distillation stage (any stage with ``runner``, ``train``, ``export`` and ``library``)."""

from __future__ import annotations

import argparse
import sys

from .train_tracking import parse_overrides


def open_stage(build, config: str | None, overrides: list[str]):
    """``(stage, resumed)``: the stage built from ``config`` and ``--set`` overrides, resumed from its ``runner.out``;
    None (after a one-line error on stderr) when the config or the checkpoint is refused."""
    try:
        stage = build(config, parse_overrides(overrides))
        return stage, stage.runner.resume()
    except (ValueError, RuntimeError, FileNotFoundError) as exc:
        print(f"error: {str(exc).splitlines()[0]}", file=sys.stderr)
        return None


def distill_stage_main(argv: list[str] | None, doc: str, build, title: str, skill: str, what: str = "clips") -> int:
    """``build(config path, overrides) -> stage``; ``title`` for the progress display; ``skill`` the exported name."""
    from .progress import TrainingDisplay

    parser = argparse.ArgumentParser(description=doc, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--config", default=None)
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    parser.add_argument("--iterations", type=int, default=None, help="stop after this many iterations in total")
    parser.add_argument("--export", default=None, help="folder to export the skill checkpoint to")
    parser.add_argument("--resume-point", default=None, help="also write a compact resume file (no optimiser state) to PATH")
    args = parser.parse_args(argv)
    opened = open_stage(build, args.config, args.overrides)
    if opened is None:
        return 2
    stage, resumed = opened
    runner, cfg = stage.runner, stage.cfg
    state = f"resuming at iteration {runner.iteration}" if resumed else "starting"
    data = f"{len(stage.library)} {what}, " if getattr(stage, "library", None) is not None else ""
    print(f"{state}: {data}{cfg.env.num_envs} envs, out {cfg.runner.out}", flush=True)
    with TrainingDisplay(cfg.runner.iterations if args.iterations is None else args.iterations, start=runner.iteration, title=title) as display:
        stopped = stage.train(args.iterations, log=display.update).get("stopped")
    if stopped:
        print(f"stopped at iteration {runner.iteration}; checkpoint {runner.checkpoint_path}", flush=True)
    if args.resume_point:
        runner.save_resume_point(args.resume_point)
        print(f"wrote resume point {args.resume_point}")
    if args.export:
        stage.export(args.export)
        print(f"exported {skill} to {args.export}")
    return 0
