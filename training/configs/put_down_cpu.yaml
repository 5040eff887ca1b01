# Stage 4, pick-and-place: put-down (F^tsk*). Prompts, mixture and PPO as pick_up_cpu.yaml.
# Reward (the paper's): 0.3 r_prog + 0.2 r_place + 0.2 r_succ + 0.1 r_grasp + 0.1 r_force + 0.1 r_lift'
# - clip(2e-5 * power, 0, 0.2); r_place within 0.5 m of the placement point; after success (placed, still, both
# hands released) every term is frozen at its maximum and the episode ends 1 s later. Starts holding the box; the
# target platform 0.8-1.5 m ahead (within 45 degrees), its surface 0.4-0.9 m high; ends on a fall or the box on the floor.
skills: ""
env: {num_envs: 64, max_episode_seconds: 8.0}
task:
  min_distance: 0.8
  max_distance: 1.5
  min_surface: 0.4
  max_surface: 0.9
  target_footprint: [0.6, 0.8]
  place_radius: 0.5
  still_speed: 0.1
  success_hold_seconds: 1.0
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
runner: {iterations: 2000, checkpoint_minutes: 5, update_threads: 2, out: runs/put_down}
