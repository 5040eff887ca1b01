# Latent PPO (the paper's schedule and rates) from the shipped strike mixture: the gates and residuals distilled from
# the path-follow approach (strike_push_approach_6334_cpu.yaml, 27.7% / 26.6% of random targets on seeds 1 / 2) are
# this run's starting point (runner.init_from, with the critic fitted to that student's returns), so no warm start
# runs here; everything else as that config.
#   python -m training.train_strike --config training/configs/strike_push_approach_ppo_6334_cpu.yaml --export DIR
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
    - "a person walks to his right"
    - "a person pushes forward with both hands"
  prompts_body:
    - "someone takes a walk straight ahead"
    - "the person was walking forward then turn left"
    - "a person walks forward then turns to the right"
    - "a person walks to his right"
    - "a person pushes forward with both hands"
  hidden: [256, 256]
  critic_hidden: [512, 256]
exploration: {log_std_start: -2.5, log_std_end: -3.0, anneal_start: 500, anneal_end: 1000, bound: 0.1, lambda_bound: 10.0, lambda_smooth: 0.1}
algorithm: {steps_per_env: 32, epochs: 4, minibatches: 4, policy_lr: 2.0e-5, critic_lr: 1.0e-4, action_log_std: -2.5}
runner: {iterations: 2000, checkpoint_minutes: 5, update_threads: 1, out: runs/strike_push_approach_ppo_6334,
         init_from: training/checkpoints/strike_push_approach_6334_cpu.pt}
steering: {teacher: path_follow, env_steps: 1200, epochs: 20, refit_epochs: 5, learning_rate: 1.0e-3, dagger_rounds: 8, strike: 4,
           strike_distance: 0.8, strike_bearing_deg: 30.0, lead: 0.3, speed: 1.2, stop_gap: 0.6, max_bearing_deg: 90.0,
           critic_rounds: 3, critic_epochs: 10}
