"""How far the frozen text-to-motion prior follows paths when a steering rule picks its prompt (no training).

Loads an exported ``path_follow`` skill (its prompts and its task's settings), replaces its gates and residuals with
:class:`~skill_library.path_follow.steering.SteeringRuleMixture` (the straight / left / right prompt by where the
target is, no residual) and runs ``hetskills eval task path_follow``'s evaluation on it: a reference for what the
mixture can reach by choosing prompts alone, and the starting point of the gate warm start
(``steering.env_steps`` in a path-follow config).

    python scripts/path_follow_steering_rule.py --skills DIR [--episodes 256] [--seed 1] [--straight 0 --left 1 --right 2]
        [--threshold-deg 20] [--lookahead 1] [--json FILE]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import torch

from skill_library import downstream_eval as D
from skill_library.path_follow.steering import SteeringRule, SteeringRuleMixture


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--skills", type=Path, required=True, help="folder with shared_decoder and a path_follow export")
    parser.add_argument("--episodes", type=int, default=256)
    parser.add_argument("--num-envs", type=int, default=64)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--straight", type=int, default=0)
    parser.add_argument("--left", type=int, default=1)
    parser.add_argument("--right", type=int, default=2)
    parser.add_argument("--threshold-deg", type=float, default=20.0)
    parser.add_argument("--lookahead", type=int, default=1)
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args()
    torch.set_num_threads(1)
    rule = SteeringRule(args.straight, args.left, args.right, args.threshold_deg, args.lookahead)
    policy, manifest = D.load_downstream_policy("path_follow", args.skills)
    policy.mixture = SteeringRuleMixture(list(policy.part_names), policy.prior.num_branches, rule)
    prompts = (manifest.get("training") or {}).get("prompts", {}).get("body", [])
    env = D.make_eval_env("path_follow", manifest, min(args.num_envs, args.episodes), args.seed)
    torch.manual_seed(args.seed)
    result = D.evaluate_downstream(policy, env, "path_follow", args.episodes, D.prompt_labels(list(policy.part_names), manifest))
    result.extra.update(seed=args.seed, steering_rule=vars(rule), prompts=prompts)
    for i, name in ((rule.straight, "straight"), (rule.left, "left"), (rule.right, "right")):
        print(f"{name:>8}: {prompts[i] if i < len(prompts) else i}")
    for name, value in D.summary_rows(result):
        print(f"{name:>26}  {value}")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(result.to_dict(), indent=1))
        print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
