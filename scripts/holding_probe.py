"""Can the stage-1 tracker keep a box up? A probe of the grasp that pick-up, carry-to and put-down need.

Starts carry-to's holding pose (the box between the hands, ``PickPlaceTask.holding``) with the path standing still,
and has the shipped tracker follow a static reference: the holding pose refitted with the hands ``--clearance`` m
outside the box faces (negative: inside, so the PD targets squeeze), at the character's start root. Prints, every
``--report`` steps, how many episodes still hold the box (no episode end yet: the box above carry-to's drop height, no
fall), the box's lowest corner and the smaller of the two hands' contact forces; then how the episodes ended.

    python scripts/holding_probe.py [--clearance -0.04] [--episodes 16] [--steps 90] [--skills DIR]
"""

from __future__ import annotations

import argparse
from pathlib import Path
from types import SimpleNamespace

import torch

from hetskills_runtime.character.skeleton import NUM_DOFS, smpl_skeleton
from hetskills_runtime.env.batched import BatchedEnv, EnvConfig
from hetskills_runtime.sim.body_kinematics import body_state_torch
from skill_library.pick_place import common as C
from skill_library.pick_place.task_carry_to import CarryToTask, CarryToTaskConfig
from skill_library.tracking.goal import tracking_goal
from skill_library.tracking.policy import policy_from_skills


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--clearance", type=float, default=-0.04, help="m, the hands' targets outside (+) or inside (-) the faces")
    parser.add_argument("--episodes", type=int, default=16)
    parser.add_argument("--steps", type=int, default=90)
    parser.add_argument("--report", type=int, default=10)
    parser.add_argument("--skills", type=Path, default=None)
    args = parser.parse_args()
    torch.set_num_threads(1)
    n = args.episodes
    policy = policy_from_skills(args.skills)
    frames = policy.encoder.config.future_frames
    task = CarryToTask(CarryToTaskConfig())
    env = BatchedEnv(task, EnvConfig(num_envs=n, sim=policy.sim_config, max_episode_seconds=60.0), seed=0)
    env.reset(options={"speed": torch.zeros(n)})  # the path's target stays at its start: nothing to follow
    cfg = task.cfg
    pose = C.holding_pose(tuple(float(s) for s in cfg.box_size), env.model.standing_height, cfg.hold_height, cfg.hold_reach,
                          clearance=args.clearance)
    skeleton = smpl_skeleton()
    r, zero = env.readout, torch.zeros(n, 3)
    bodies = body_state_torch(skeleton.parents, torch.as_tensor(skeleton.offsets, dtype=torch.float32), r.body_pos[:, 0].clone(),
                              r.body_rot[:, 0].clone(), zero, zero, pose.hinge_pos.expand(n, NUM_DOFS).clone(), torch.zeros(n, NUM_DOFS))
    reference = SimpleNamespace(body_pos=bodies.pos, body_rot=bodies.rot, body_vel=torch.zeros_like(bodies.vel),
                                body_angvel=torch.zeros_like(bodies.angvel))
    holding = torch.ones(n, dtype=torch.bool)
    ended = {"dropped": 0, "fallen": 0, "other": 0}
    for step in range(1, args.steps + 1):
        goal = tracking_goal(env.readout, [reference] * frames)
        with torch.no_grad():
            action, _ = policy({"proprioception": goal["proprioception"], "goal": goal["goal"], "history": env.prev_action})
        _, _, terminated, truncated, info = env.step(action)
        now = holding & (terminated | truncated)
        dropped, fallen = now & info["dropped"], now & info["fallen"] & ~info["dropped"]
        ended["dropped"] += int(dropped.sum())
        ended["fallen"] += int(fallen.sum())
        ended["other"] += int((now & ~dropped & ~fallen).sum())
        holding &= ~now
        if step % args.report == 0:
            box_pos, box_rot = task.box_pose(env.readout)
            corner = C.lowest_corner(box_pos, box_rot, task.box_size)[holding]
            force = env.readout.hand_force.min(-1).values[holding]
            print(f"{step * env.dt:5.2f} s: holding {int(holding.sum())}/{n}"
                  + (f", lowest corner {float(corner.mean()):.2f} m, weaker hand {float(force.mean()):.0f} N" if holding.any() else ""))
    print("ended:", ", ".join(f"{k} {v}" for k, v in ended.items()))


if __name__ == "__main__":
    main()
