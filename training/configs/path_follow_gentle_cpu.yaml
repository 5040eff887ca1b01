# Path follow at a CPU budget, a gentler variant of path_follow_cpu.yaml: segments turn by at most 30 degrees
# (the paper's random paths here: 60), and 128 environments (4,096 samples per PPO iteration, twice the
# batch) to halve the gradient noise. Everything else (priors, prompts, reward, exploration schedule,
# mid-walk starts) as path_follow_cpu.yaml.
skills: ""
env: {num_envs: 128, max_episode_seconds: 12.0}
task:
  num_waypoints: 5
  min_length: 5.0
  max_length: 10.0
  max_turn: 0.5236  # rad, 30 degrees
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
  moving_start_probability: 0.5
model:
  prompts_arm:
    - "a person walks to his right"
    - "the person was walking forward then turn left"
    - "a person runs to the right then runs to the left then back to the middle"
  prompts_body:
    - "a person walks to his right"
    - "the person was walking forward then turn left"
    - "a person runs to the right then runs to the left then back to the middle"
  hidden: [256, 256]
  critic_hidden: [512, 256]
exploration: {log_std_start: -2.5, log_std_end: -3.0, anneal_start: 500, anneal_end: 1000, bound: 0.1, lambda_bound: 10.0, lambda_smooth: 0.1}
algorithm: {steps_per_env: 32, epochs: 4, minibatches: 4, policy_lr: 1.0e-4, critic_lr: 1.0e-4, action_log_std: -2.5}
runner: {iterations: 2000, checkpoint_minutes: 5, update_threads: 1, out: runs/path_follow_gentle}
