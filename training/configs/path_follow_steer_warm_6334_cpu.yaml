# As path_follow_steer_6334_cpu.yaml (same prompts, the paper's schedule and rates), with the gates warm-started on a
# steering rule before PPO (training/stages/steering.py): 300 steps of 64 environments steered by the rule (the
# straight walk when the target 0.5 s ahead is within 20 degrees of the heading, else the left or the right turn;
# no residual; the latent noise of the exploration start), then 30 epochs of cross-entropy of every part's gate on
# the rule's choices. The rule alone, no training (scripts/gate_rule_eval.py): 4/128 paths followed
# and 17 more reached the end too far behind, against 1/256 for 296 iterations of PPO over the 6334 prior.
# Stage 4, path follow over the shipped text-to-motion prior of iteration 6334, with an instruction set chosen by
# where each prompt takes the prior from standing (scripts/t2m_standing_starts.py, 6 perturbed rollouts of 4 s,
# "dir" = direction of travel from the start heading, docs/downstream.md):
#   "someone takes a walk straight ahead"             (a library caption)  3.5 m, 1.28 m/s, dir   9 deg
#   "the person was walking forward then turn left"  (the paper's)        2.5 m, 0.70 m/s, dir  24 deg, turn +29
#   "a person walks forward then turns to the right" (a library caption)  2.4 m, 0.66 m/s, dir -15 deg, turn -43
#   "a person walks to his right"                     (the paper's)        2.5 m, 0.82 m/s, dir -19 deg
# The set of path_follow_6334_cpu.yaml has no prompt that walks straight ahead (its gate stayed near uniform
# and the character walked at the target's speed about 70 degrees off the target's direction). Otherwise as
# path_follow_6334_cpu.yaml (the paper's policy rate 2e-5; a quarter of the episodes start mid-walk).
skills: ""
env: {num_envs: 64, max_episode_seconds: 12.0}
task:
  num_waypoints: 5
  min_length: 5.0
  max_length: 10.0
  min_speed: 0.8
  max_speed: 1.6
  acceleration: 2.0
  future_points: 5
  preview_seconds: 0.5
  termination_distance: 1.5
  fall_height: 0.3
  energy_weight: 1.0e-5
  energy_clip: 0.1
  history_window: 60
  history_frames: 6
  moving_start_probability: 0.25
model:
  prompts_arm:
    - "someone takes a walk straight ahead"
    - "the person was walking forward then turn left"
    - "a person walks forward then turns to the right"
    - "a person walks to his right"
  prompts_body:
    - "someone takes a walk straight ahead"
    - "the person was walking forward then turn left"
    - "a person walks forward then turns to the right"
    - "a person walks to his right"
  hidden: [256, 256]
  critic_hidden: [512, 256]
exploration: {log_std_start: -2.5, log_std_end: -3.0, anneal_start: 500, anneal_end: 1000, bound: 0.1, lambda_bound: 10.0, lambda_smooth: 0.1}
algorithm: {steps_per_env: 32, epochs: 4, minibatches: 4, policy_lr: 2.0e-5, critic_lr: 1.0e-4, action_log_std: -2.5}
runner: {iterations: 6000, checkpoint_minutes: 5, update_threads: 1, out: runs/path_follow_steer_warm_6334,
         resume_from: training/checkpoints/path_follow_steer_warm_6334_cpu.pt}
steering: {env_steps: 300, epochs: 30, learning_rate: 1.0e-3, straight: 0, left: 1, right: 2, threshold_deg: 20.0, lookahead: 1}
