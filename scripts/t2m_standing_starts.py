"""Does the text-to-motion skill start moving from a standing start? Per prompt: the pelvis's horizontal
travel and speed when the skill follows it from the neutral standing pose (where a program's first unit,
path follow and strike start).

Each prompt runs from the neutral pose (``TextToMotionTask``'s ``neutral`` start, no reference shown
to the policy) for ``--seconds``. The policy and the simulation are deterministic and every start is the
same, so each prompt is one rollout: ``--episodes`` above 1 repeats it (a check that it is repeatable), it
does not sample, unless ``--action-noise SIGMA`` adds Gaussian noise of SIGMA rad to every PD target (seeded by
``--seed``, as the tracking evaluation's noise test does): then the K episodes of a prompt are K perturbed
rollouts, and "fell" and "> 1 m" are rates over them. Prints and writes (``--json``) per prompt: travel (m, start to end, horizontal), speed
over the last half (m/s), whether it travelled more than 1 m, the heading change, falls (pelvis
below 0.5 m), and whether it travelled more than 1 m without falling.

    python scripts/t2m_standing_starts.py [--skills DIR] [--seconds 4] [--episodes 1] [--action-noise 0.055 --seed 0] [--json FILE] [PROMPT ...]

Default prompts: the paper's walk and run and its three path-follow prompts; the library's own captions
of the walk-and-turn clips ("... then turns to the left / right"); walking backwards; and two in-place
controls (wave, raise hands), which should stay put. A prompt's heading change is printed too (degrees,
positive = left), so a turn prompt that turns shows it, and the direction of travel relative to the start heading
(degrees, 0 = straight ahead, +90 = to the left; circular mean over the episodes).
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import torch

from hetskills_runtime.character import rotations as R
from hetskills_runtime.env.batched import BatchedEnv, EnvConfig
from hetskills_runtime.motion.library import MotionLibrary
from hetskills_runtime.motion.clip import MotionClip
from hetskills_runtime.sim.model import SimConfig, SimModel
from skill_library.text_to_motion.eval import policy_from_skills
from skill_library.text_to_motion.task import CaptionEmbeddings, TextToMotionTask, TextToMotionTaskConfig
from skill_library.text_to_motion.text_encoder import TextEncoder

DEFAULT_PROMPTS = (
    "a person walks forward",
    "a person runs forward",
    "a person walks to his right",
    "the person was walking forward then turn left",
    "a person runs to the right then runs to the left then back to the middle",
    "a person walks forward then turns to the left",
    "a person walks forward then turns to the right",
    "a person walks backwards",
    "a person waves both hands",
    "a person raises both hands",
)
FALL_HEIGHT = 0.5  # m, pelvis


def standing_clip(seconds: float) -> MotionClip:
    """A reference the task needs but the policy never sees (no reference future): the rest pose, still."""
    import numpy as np

    n = int(round(seconds * 30)) + 2
    rot = np.zeros((n, 24, 4), np.float32)
    rot[..., 0] = 1
    root = np.zeros((n, 3), np.float32)
    root[:, 2] = SimModel().standing_height
    return MotionClip(30.0, root, rot, "standing")


def circular_mean_deg(angles: torch.Tensor) -> float:
    rad = torch.deg2rad(angles)
    return math.degrees(math.atan2(float(rad.sin().mean()), float(rad.cos().mean())))


@torch.no_grad()
def probe(policy, prompts: list[str], seconds: float, episodes: int, encode, action_noise: float = 0.0, seed: int = 0) -> list[dict]:
    library = MotionLibrary.from_clips([standing_clip(seconds) for _ in prompts])
    for entry, prompt in zip(library.entries, prompts):
        entry.captions = [prompt]
    captions = CaptionEmbeddings.of([e.captions for e in library.entries], encode)
    task = TextToMotionTask(library, captions, TextToMotionTaskConfig(termination_distance=1e9, end_at_clip_end=False))
    n = len(prompts) * episodes
    env = BatchedEnv(task, EnvConfig(num_envs=n, max_episode_seconds=1e9, sim=getattr(policy, "sim_config", None) or SimConfig()))
    clips = torch.arange(len(prompts)).repeat_interleave(episodes)
    obs = env.reset(None, {"clip": clips, "mode": "neutral", "caption": torch.zeros(n, dtype=torch.long)})
    steps = max(1, math.ceil(seconds / env.dt))
    start = env.readout.body_pos[:, 0, :2].clone()
    start_heading = R.heading_angle(env.readout.body_rot[:, 0]).clone()
    half = None
    fell = torch.zeros(n, dtype=torch.bool)
    noise = torch.Generator().manual_seed(seed)
    for k in range(steps):
        action, _ = policy({key: v for key, v in obs.items() if key != "privileged"})
        if action_noise > 0:
            action = action + action_noise * torch.randn(action.shape, generator=noise)
        obs, *_ = env.step(action)
        fell |= env.readout.body_pos[:, 0, 2] < FALL_HEIGHT
        if k == steps // 2:
            half = env.readout.body_pos[:, 0, :2].clone()
    end = env.readout.body_pos[:, 0, :2].clone()
    turn = torch.rad2deg(torch.remainder(R.heading_angle(env.readout.body_rot[:, 0]) - start_heading + math.pi, 2 * math.pi) - math.pi)
    env.close()
    travel = (end - start).norm(dim=-1)
    moved = end - start  # the direction of travel, relative to the start heading (0: straight ahead, +90: to the left)
    direction = torch.rad2deg(torch.remainder(torch.atan2(moved[:, 1], moved[:, 0]) - start_heading + math.pi, 2 * math.pi) - math.pi)
    speed = (end - half).norm(dim=-1) / (env.dt * (steps - steps // 2 - 1))
    rows = []
    for i, prompt in enumerate(prompts):
        sl = slice(i * episodes, (i + 1) * episodes)
        rows.append({"prompt": prompt, "travel_m": round(float(travel[sl].mean()), 3), "speed_last_half_mps": round(float(speed[sl].mean()), 3),
                     "moved_over_1m": float((travel[sl] > 1.0).float().mean()),
                     "moved_over_1m_without_falling": float(((travel[sl] > 1.0) & ~fell[sl]).float().mean()),
                     "heading_change_deg": round(float(turn[sl].mean()), 1),
                     "direction_deg": round(float(circular_mean_deg(direction[sl])), 1), "fell": int(fell[sl].sum()), "episodes": episodes})
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("prompts", nargs="*", default=list(DEFAULT_PROMPTS))
    parser.add_argument("--skills", type=Path, default=None, help="skill folder with shared_decoder + text_to_motion (default: the shipped skills)")
    parser.add_argument("--seconds", type=float, default=4.0)
    parser.add_argument("--episodes", type=int, default=1, help="repeats of each rollout (identical: a repeatability check)")
    parser.add_argument("--action-noise", type=float, default=0.0, help="rad of Gaussian noise on every PD target (0: deterministic)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the action noise")
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args()
    torch.set_num_threads(1)
    policy = policy_from_skills(args.skills)
    rows = probe(policy, args.prompts, args.seconds, args.episodes, TextEncoder().encode, args.action_noise, args.seed)
    print(f"{'prompt':<75} {'travel':>7} {'speed':>6} {'turn':>6} {'dir':>5} {'>1 m':>5} {'fell':>4} {'>1 m, up':>8}")
    for r in rows:
        print(f"{r['prompt'][:75]:<75} {r['travel_m']:>6.2f}m {r['speed_last_half_mps']:>5.2f} {r['heading_change_deg']:>5.0f}d "
              f"{r['direction_deg']:>4.0f}d {r['moved_over_1m']:>5.2f} {r['fell']:>4} {r['moved_over_1m_without_falling']:>8.2f}")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps({"skills": str(args.skills or "shipped"), "seconds": args.seconds, "action_noise": args.action_noise,
                                          "seed": args.seed, "rows": rows}, indent=2) + "\n")


if __name__ == "__main__":
    main()
