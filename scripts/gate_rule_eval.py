"""How far the frozen text-to-motion prior gets in a downstream task when a hand-written rule picks its prompt.

Loads an exported downstream skill (its prompts and its task's settings), replaces its gates and residuals with a
:class:`~skill_library.gate_rules.RuleMixture` (no residual) and runs ``hetskills eval task``'s evaluation on it: a
reference for what the mixture can reach by choosing prompts alone, and the starting point of the gate warm start
(``steering.env_steps`` in the task's config). The rules:

* ``path_follow``: :class:`~skill_library.path_follow.steering.SteeringRule`, the straight / left / right prompt by
  where the path's target is;
* ``strike``: :class:`~skill_library.strike.steering.StrikeApproachRule`, the same steering toward the target,
  then the strike prompt within ``--strike-distance`` of it.

    python scripts/gate_rule_eval.py --task path_follow --skills DIR [--episodes 256] [--seed 1]
        [--straight 0 --left 1 --right 2] [--threshold-deg 20] [--lookahead 1] [--json FILE]
    python scripts/gate_rule_eval.py --task strike --skills DIR [--strike 3] [--strike-distance 0.8]
        [--strike-bearing-deg 30] ...
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import torch

from skill_library import downstream_eval as D
from skill_library.gate_rules import RuleMixture
from skill_library.path_follow.steering import SteeringRule
from skill_library.strike.steering import StrikeApproachRule


def make_rule(args):
    if args.task == "path_follow":
        return SteeringRule(args.straight, args.left, args.right, args.threshold_deg, args.lookahead)
    return StrikeApproachRule(args.straight, args.left, args.right, args.strike, args.threshold_deg, args.strike_distance,
                              args.strike_bearing_deg)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--task", choices=("path_follow", "strike"), default="path_follow")
    parser.add_argument("--skills", type=Path, required=True, help="folder with shared_decoder and the task's export")
    parser.add_argument("--episodes", type=int, default=256)
    parser.add_argument("--num-envs", type=int, default=64)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--straight", type=int, default=0)
    parser.add_argument("--left", type=int, default=1)
    parser.add_argument("--right", type=int, default=2)
    parser.add_argument("--strike", type=int, default=3)
    parser.add_argument("--threshold-deg", type=float, default=20.0)
    parser.add_argument("--lookahead", type=int, default=1, help="path_follow: which target the rule looks at")
    parser.add_argument("--strike-distance", type=float, default=0.8, help="strike: m from the target's axis")
    parser.add_argument("--strike-bearing-deg", type=float, default=30.0)
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args()
    torch.set_num_threads(1)
    rule = make_rule(args)
    policy, manifest = D.load_downstream_policy(args.task, args.skills)
    policy.mixture = RuleMixture(list(policy.part_names), policy.prior.num_branches, rule)
    prompts = (manifest.get("training") or {}).get("prompts", {}).get("body", [])
    env = D.make_eval_env(args.task, manifest, min(args.num_envs, args.episodes), args.seed)
    torch.manual_seed(args.seed)
    result = D.evaluate_downstream(policy, env, args.task, args.episodes, D.prompt_labels(list(policy.part_names), manifest))
    result.extra.update(seed=args.seed, gate_rule={"task": args.task, **vars(rule)}, prompts=prompts)
    names = ("straight", "left", "right", "strike")
    for name, i in zip(names, rule.prompt_indices()):
        print(f"{name:>8}: {prompts[i] if i < len(prompts) else i}")
    for name, value in D.summary_rows(result):
        print(f"{name:>26}  {value}")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(result.to_dict(), indent=1))
        print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
