# As strike_push_steer_6334_cpu.yaml, and the critic warm-started on the same rule-steered rollout
# (steering.critic_rounds 3 x critic_epochs 10: fitted to the GAE(lambda) returns of the rule's rewards under its own
# values), so PPO's first advantages come from a critic that knows what a knock-down is worth. Without it, PPO
# moved off the fitted gates toward not pushing at all (17.2% of 256 knocked over at the warm start, 9.8% after
# 277 iterations, 5.9% after 350; docs/downstream.md).
# Stage 4, strike (push) over the shipped text-to-motion prior of iteration 6334, the gates warm-started on an
# approach-and-strike rule (skill_library/strike/steering.py, training/stages/steering.py): the straight walk, or the
# left or right turn when the target lies more than 20 degrees to that side, and the push within strike_distance of
# the target when facing it to within 30 degrees. After the warm start, the paper's latent PPO on the paper's strike
# reward alone. Only the hands may strike (task.striking_parts from the style): a first touch of the target by any
# other body is a foul that ends the episode (skill_library/strike/task.py).
# Instruction set: path follow's three walks (where each takes the prior from standing, docs/downstream.md) and the
# library caption of a LAFAN1 push segment (lafan_obstacles1_subject1_s014: "a person pushes forward with both
# hands"), and the paper's "a person walks up to an object and shoves it". The paper's kick set has no clip to stand
# on (no kick of 2-9 s in the text-to-motion clips); the push set has LAFAN1's pushes.
skills: ""
style: push
env: {num_envs: 64, max_episode_seconds: 10.0}
task:
  min_distance: 0.5
  max_distance: 10.0
  target_height: 1.6
  target_radius: 0.15
  target_mass: 10.0
  approach_speed: 2.5
  knocked_angle: 78.0
  down_seconds: 2.0
  fall_height: 0.3
  energy_weight: 1.0e-5
  energy_clip: 0.1
  history_window: 60
  history_frames: 6
model:
  prompts_arm:
    - "someone takes a walk straight ahead"
    - "the person was walking forward then turn left"
    - "a person walks forward then turns to the right"
    - "a person pushes forward with both hands"
    - "a person walks up to an object and shoves it"
  prompts_body:
    - "someone takes a walk straight ahead"
    - "the person was walking forward then turn left"
    - "a person walks forward then turns to the right"
    - "a person pushes forward with both hands"
    - "a person walks up to an object and shoves it"
  hidden: [256, 256]
  critic_hidden: [512, 256]
exploration: {log_std_start: -2.5, log_std_end: -3.0, anneal_start: 500, anneal_end: 1000, bound: 0.1, lambda_bound: 10.0, lambda_smooth: 0.1}
algorithm: {steps_per_env: 32, epochs: 4, minibatches: 4, policy_lr: 2.0e-5, critic_lr: 1.0e-4, action_log_std: -2.5}
runner: {iterations: 4000, checkpoint_minutes: 5, update_threads: 1, out: runs/strike_push_steer_critic_6334}
steering: {env_steps: 300, epochs: 30, learning_rate: 1.0e-3, straight: 0, left: 1, right: 2, strike: 3, threshold_deg: 20.0,
           strike_distance: 0.8, strike_bearing_deg: 30.0, critic_rounds: 3, critic_epochs: 10}
