"""Train stage 1 (tracking skill + shared decoder); resumes from ``<out>/checkpoint.pt``.

    python -m training.train_tracking --config training/configs/tracking_cpu.yaml [--set section.key=value ...]
    torchrun --nproc_per_node 2 -m training.train_tracking --config ... [--set env.backend=mujoco_warp]

``--export DIR`` writes the safetensors skill files (shared_decoder, tracking) at the end;
``--weights average`` exports the Polyak average of the policy (``runner.policy_average_decay``).
On a terminal it shows a live panel, else one line per iteration. Ctrl-C (or SIGTERM) once
finishes the iteration and writes the checkpoint; a second time stops at once.
"""

from __future__ import annotations

import argparse
import re
import sys

import yaml


def parse_overrides(items: list[str]) -> dict:
    out = {}
    for item in items:
        if "=" not in item:
            raise SystemExit(f"--set expects key=value, got '{item}'")
        key, value = item.split("=", 1)
        out[key] = _scalar(yaml.safe_load(value))
    return out


_EXPONENT_NUMBER = re.compile(r"[-+]?(\d+\.?\d*|\.\d+)[eE][-+]?\d+")


def _scalar(value):
    """YAML 1.1 reads ``5e-6`` (an exponent without a dot) as a string: here it is the number."""
    return float(value) if isinstance(value, str) and _EXPONENT_NUMBER.fullmatch(value.strip()) else value


def main(argv: list[str] | None = None) -> int:
    import torch.distributed as dist

    from .progress import TrainingDisplay
    from .runner import init_distributed
    from .stages.tracking import TrackingStage, load_train_config

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--config", default=None)
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    parser.add_argument("--iterations", type=int, default=None, help="stop after this many iterations in total")
    parser.add_argument("--export", default=None, help="folder to export the skill checkpoints to")
    parser.add_argument("--weights", choices=("last", "average"), default="last",
                        help="what --export ships: the last iterate or the Polyak average (policy_average_decay > 0)")
    parser.add_argument("--resume-point", default=None, help="also write a compact resume file (no optimiser state) to PATH")
    parser.add_argument("--params-out", default=None, help="(tests) write this rank's parameters to PATH.<rank>.pt")
    args = parser.parse_args(argv)
    try:
        cfg = load_train_config(args.config, parse_overrides(args.overrides))
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    init_distributed()
    try:
        stage = TrackingStage(cfg)  # ValueError: networks the config cannot build
        runner = stage.runner
        resumed = runner.resume()  # RuntimeError: an unreadable checkpoint; ValueError: other networks
        if args.export:
            runner.exported_policy(args.weights)  # ValueError before training, not after it
    except (ValueError, RuntimeError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if runner.rank == 0:
        print(f"{'resuming at iteration ' + str(runner.iteration) if resumed else 'starting'}: {len(stage.library)} clips, "
              f"{cfg.env.num_envs} envs x {runner.world} ranks, out {cfg.runner.out}", flush=True)

    total = args.iterations if args.iterations is not None else cfg.runner.iterations
    if runner.rank == 0:
        with TrainingDisplay(total, start=runner.iteration, title="stage 1 PPO") as display:
            stats = stage.train(args.iterations, log=display.update)
    else:
        stats = stage.train(args.iterations)
    if stats.get("stopped") and runner.rank == 0:
        print(f"stopped at iteration {runner.iteration}; checkpoint {runner.checkpoint_path}", flush=True)
    if args.params_out:
        import torch

        torch.save({k: v.detach().clone() for k, v in stage.policy.state_dict().items()}, f"{args.params_out}.{runner.rank}.pt")
    if args.resume_point and runner.rank == 0:
        runner.save_resume_point(args.resume_point)
        print(f"wrote resume point {args.resume_point}")
    if args.export and runner.rank == 0:
        from skill_library.tracking.export import export_tracking

        policy = runner.exported_policy(args.weights)
        export_tracking(args.export, policy.encoder, policy.decoder, stage.manifest_common(args.weights))
        print(f"exported shared_decoder and tracking ({args.weights} weights) to {args.export}")
    if dist.is_initialized():
        dist.destroy_process_group()
    return 0


if __name__ == "__main__":
    sys.exit(main())
