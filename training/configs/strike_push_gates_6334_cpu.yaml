# The shipped strike (push) skill: the gates fitted to the approach-and-strike rule and the critic to its returns
# (the warm start of strike_push_steer_critic_6334_cpu.yaml on a 4x longer rule rollout: 1200 steps x 64 envs), with
# no PPO after it (runner.iterations 0). PPO from such a warm start, at the paper's rates and 2,048 samples an
# iteration, knocked over fewer targets after 280-350 iterations than at its start, with or without the critic's warm
# start (docs/downstream.md); the fitted gates are what ships until a longer run beats them.
#   python -m training.train_strike --config training/configs/strike_push_gates_6334_cpu.yaml --export DIR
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
runner: {iterations: 0, checkpoint_minutes: 5, update_threads: 1, out: runs/strike_push_gates_6334}
steering: {env_steps: 1200, epochs: 30, learning_rate: 1.0e-3, straight: 0, left: 1, right: 2, strike: 3, threshold_deg: 20.0,
           strike_distance: 0.8, strike_bearing_deg: 30.0, critic_rounds: 3, critic_epochs: 10}
