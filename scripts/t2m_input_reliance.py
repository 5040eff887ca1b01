"""How much the text-to-motion student leans on its text and on its history: the action loss against the
teacher with each input intact, then with it taken away, on the student's own rollout.

    python scripts/t2m_input_reliance.py --run runs/text_to_motion [--config training/configs/t2m_cpu.yaml] [--steps 64]

The student (resumed from the run's checkpoint) acts in the stage's environments for ``--steps``
control steps from fresh episode starts (RSI / RMI / first frame, as in training). At every step the
frozen teacher labels the state, and the student's action is compared with the label (the mean L2
distance, the training loss) for:

- ``intact``: the student as it runs;
- ``shuffled text``: each row's prompt embedding swapped with another row's;
- ``no text``: the prompt embeddings zeroed;
- ``no history``: the six history frames replaced by the current frame (what a unit's first step sees).

A loss that barely moves when an input is taken away says the student ignores that input.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import torch

from training.stages.text_to_motion import TextToMotionStage, load_t2m_config, teacher_view

ROOT = Path(__file__).resolve().parents[1]


def reliance(stage: TextToMotionStage, steps: int, seed: int = 0) -> dict[str, float]:
    policy, env = stage.policy.eval(), stage.env
    generator = torch.Generator().manual_seed(seed)
    sums = dict.fromkeys(("intact", "shuffled text", "no text", "no history"), 0.0)
    obs = env.reset()
    with torch.no_grad():
        for _ in range(steps):
            student = type(obs)({k: v for k, v in obs.items() if k != "privileged"})
            label = stage.teacher(teacher_view(obs))
            label = label[0] if isinstance(label, tuple) else label
            action, _ = policy(student)
            perm = torch.randperm(len(action), generator=generator)
            frames = student["memory"].shape[-1] // student["proprioception"].shape[-1]
            variants = {
                "intact": action,
                "shuffled text": policy(type(student)({**student, "goal": student["goal"][perm]}))[0],
                "no text": policy(type(student)({**student, "goal": torch.zeros_like(student["goal"])}))[0],
                "no history": policy(type(student)({**student, "memory": student["proprioception"].repeat(1, frames)}))[0],
            }
            for name, a in variants.items():
                sums[name] += float((a - label).norm(dim=-1).mean())
            obs, *_ = env.step(action)
    return {name: total / steps for name, total in sums.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--run", type=Path, required=True, help="the training run's folder (its checkpoint.pt)")
    parser.add_argument("--config", type=Path, default=ROOT / "training" / "configs" / "t2m_cpu.yaml")
    parser.add_argument("--steps", type=int, default=64)
    parser.add_argument("--envs", type=int, default=128)
    args = parser.parse_args()
    cfg = load_t2m_config(args.config, {"runner.out": str(args.run), "env.num_envs": args.envs, "runner.resume_from": ""})
    stage = TextToMotionStage(cfg)
    if not stage.runner.resume():
        raise SystemExit(f"{args.run}: no checkpoint.pt to resume")
    result = {"iteration": stage.runner.iteration, "steps": args.steps, "envs": args.envs,
              "action_loss": {k: round(v, 4) for k, v in reliance(stage, args.steps).items()}}
    print(json.dumps(result))


if __name__ == "__main__":
    main()
