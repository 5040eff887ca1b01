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

``--approach path_follow`` (strike only) walks with the trained path-follow skill of ``--skills`` instead of the
prompt rule (:class:`~skill_library.strike.approach.PathFollowApproach`: a straight path toward the target, ending
``--stop-gap`` short of it, the moving target ``--lead`` ahead), then the strike prompt as above:

    python scripts/gate_rule_eval.py --task strike --approach path_follow --skills DIR [--lead 0.3] [--speed 1.2]
        [--stop-gap 0.6] [--max-bearing-deg 90] [--strike-distance 0.8] [--strike-bearing-deg 30]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import torch

from skill_library import downstream_eval as D
from skill_library.gate_rules import RuleMixture
from skill_library.path_follow.steering import SteeringRule
from skill_library.strike.approach import ApproachConfig, PathFollowApproach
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
    parser.add_argument("--approach", choices=("rule", "path_follow"), default="rule",
                        help="strike: walk by the prompt rule, or with the path-follow skill of --skills")
    parser.add_argument("--lead", type=float, default=0.3, help="--approach path_follow: m, the path's target ahead of the root")
    parser.add_argument("--speed", type=float, default=1.2, help="--approach path_follow: m/s, the preview points' spacing")
    parser.add_argument("--stop-gap", type=float, default=0.6, help="--approach path_follow: m, the path ends short of the target")
    parser.add_argument("--max-bearing-deg", type=float, default=90.0,
                        help="--approach path_follow: a target further off the heading is walked toward along a line this far off it")
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args()
    torch.set_num_threads(1)
    if args.approach == "path_follow" and args.task != "strike":
        parser.error("--approach path_follow is for --task strike")
    policy, manifest = D.load_downstream_policy(args.task, args.skills)
    if args.approach == "path_follow":
        walker, walker_manifest = D.load_downstream_policy("path_follow", args.skills)
        walk_task = walker_manifest["training"]["config"]["task"]
        rule = ApproachConfig(lead=args.lead, speed=args.speed, stop_gap=args.stop_gap, max_bearing_deg=args.max_bearing_deg, strike=args.strike,
                              strike_distance=args.strike_distance, strike_bearing_deg=args.strike_bearing_deg)
        policy = PathFollowApproach(walker, policy, rule, walk_task["future_points"], walk_task["preview_seconds"])
    else:
        rule = make_rule(args)
        policy.mixture = RuleMixture(list(policy.part_names), policy.prior.num_branches, rule)
    prompts = (manifest.get("training") or {}).get("prompts", {}).get("body", [])
    env = D.make_eval_env(args.task, manifest, min(args.num_envs, args.episodes), args.seed)
    torch.manual_seed(args.seed)
    result = D.evaluate_downstream(policy, env, args.task, args.episodes, D.prompt_labels(list(policy.part_names), manifest))
    result.extra.update(seed=args.seed, gate_rule={"task": args.task, "approach": args.approach, **vars(rule)}, prompts=prompts)
    indices = (args.strike,) if args.approach == "path_follow" else rule.prompt_indices()
    names = ("strike",) if args.approach == "path_follow" else ("straight", "left", "right", "strike")
    for name, i in zip(names, indices):
        print(f"{name:>8}: {prompts[i] if i < len(prompts) else i}")
    for name, value in D.summary_rows(result):
        print(f"{name:>26}  {value}")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(result.to_dict(), indent=1))
        print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
