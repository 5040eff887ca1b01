"""Train stage 1 (tracking skill + shared decoder); resumes from ``<out>/checkpoint.pt``.

    python -m training.train_tracking --config training/configs/tracking_cpu.yaml [--set key=value ...]
    torchrun --nproc_per_node 2 -m training.train_tracking --config ... [--set backend=mujoco_warp]

``--export DIR`` writes the safetensors skill files (shared_decoder, tracking) at the end;
``--weights average`` exports the Polyak average of the policy (``policy_average_decay``).
On a terminal it shows a live panel, else one line per iteration. Ctrl-C (or SIGTERM) once
finishes the iteration and writes the checkpoint; a second time stops at once.
"""

from __future__ import annotations

import argparse
import sys

import yaml


def parse_overrides(items: list[str]) -> dict:
    out = {}
    for item in items:
        if "=" not in item:
            raise SystemExit(f"--set expects key=value, got '{item}'")
        key, value = item.split("=", 1)
        out[key] = yaml.safe_load(value)
    return out


def main(argv: list[str] | None = None) -> int:
    import torch.distributed as dist

    from .progress import TrainingDisplay
    from .tracking_stage import TrackingTrainer, init_distributed, load_train_config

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
        trainer = TrackingTrainer(cfg)  # ValueError: networks the config cannot build
        resumed = trainer.resume()  # RuntimeError: an unreadable checkpoint; ValueError: other networks
        if args.export:
            trainer.exported_policy(args.weights)  # ValueError before training, not after it
    except (ValueError, RuntimeError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if trainer.rank == 0:
        print(f"{'resuming at iteration ' + str(trainer.iteration) if resumed else 'starting'}: {len(trainer.library)} clips, "
              f"{cfg.num_envs} envs x {trainer.world} ranks, out {cfg.out}", flush=True)

    total = args.iterations if args.iterations is not None else cfg.iterations
    if trainer.rank == 0:
        with TrainingDisplay(total, start=trainer.iteration, title="stage 1 PPO") as display:
            stats = trainer.train(args.iterations, log=display.update)
    else:
        stats = trainer.train(args.iterations)
    if stats.get("stopped") and trainer.rank == 0:
        print(f"stopped at iteration {trainer.iteration}; checkpoint {trainer.checkpoint_path}", flush=True)
    if args.params_out:
        import torch

        torch.save({k: v.detach().clone() for k, v in trainer.policy.state_dict().items()}, f"{args.params_out}.{trainer.rank}.pt")
    if args.resume_point and trainer.rank == 0:
        trainer.save_resume_point(args.resume_point)
        print(f"wrote resume point {args.resume_point}")
    if args.export and trainer.rank == 0:
        from skill_library.registry import export_tracking

        policy = trainer.exported_policy(args.weights)
        export_tracking(args.export, policy.encoder, policy.decoder, trainer.manifest_common(args.weights))
        print(f"exported shared_decoder and tracking ({args.weights} weights) to {args.export}")
    if dist.is_initialized():
        dist.destroy_process_group()
    return 0


if __name__ == "__main__":
    sys.exit(main())
