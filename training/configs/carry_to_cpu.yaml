# Stage 4, pick-and-place: carry-to (F^tsk*). Prompts, mixture and PPO as pick_up_cpu.yaml.
# Reward (the paper's): 0.4 r_path + 0.1 r_face + 0.2 r_grasp + 0.15 r_force + 0.15 r_lift' - clip(2e-5 * power, 0, 0.2),
# r_path = exp(-2 d^2) to a target moving along a random 2-6 m path that ends 0.85 m before the target platform.
# Starts holding the box (the standing pose with the arms fitted around it); ends on a fall, the box below 0.3 m, or
# 1.5 m off the target.
skills: ""
env: {num_envs: 64, max_episode_seconds: 15.0}
task:
  num_waypoints: 3
  min_length: 2.0
  max_length: 6.0
  min_speed: 0.5
  max_speed: 1.0
  acceleration: 1.0
  future_points: 5
  preview_seconds: 0.5
  standoff: 0.85
  target_footprint: [0.7, 1.4]
  min_surface: 0.4
  max_surface: 0.9
  drop_height: 0.3
  termination_distance: 1.5
  box_size: [0.4, 0.3, 0.3]
  box_mass: 5.0
  energy_weight: 2.0e-5
  energy_clip: 0.2
  history_window: 60
  history_frames: 6
model:
  hidden: [256, 256]
  critic_hidden: [512, 256]
exploration: {log_std_start: -2.5, log_std_end: -3.0, anneal_start: 500, anneal_end: 1000, bound: 0.1, lambda_bound: 10.0, lambda_smooth: 0.1}
algorithm: {steps_per_env: 32, epochs: 4, minibatches: 4, policy_lr: 1.0e-4, critic_lr: 1.0e-4, action_log_std: -2.5}
runner: {iterations: 2000, checkpoint_minutes: 5, update_threads: 2, out: runs/carry_to}
