# Stage 4 baseline: strike by PPO from scratch on joint actions (training/stages/scratch.py). No shared decoder, no
# text-to-motion priors: a Gaussian MLP maps [s_t, a_{t-1}, o_task] to the 69 PD targets (fixed log std -2.9, policy lr
# 5e-5). The env, the task, the reward and the episode limits are strike_kick_cpu.yaml's (kick and push differ only in
# their prompts, so this one baseline serves both styles); the rollout length, epochs, minibatches and the critic are
# the downstream stage's. Evaluate: python -m training.train_scratch --config <this> --evaluate 256
seed: 0
skill: strike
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
  hidden: [512, 256]  # the Gaussian MLP policy over [proprioception, history, task] -> 69 PD targets
  critic_hidden: [512, 256]  # the downstream stage's critic, over every observation group
  init_scale: 0.01
algorithm: {steps_per_env: 32, epochs: 4, minibatches: 4, policy_lr: 5.0e-5, critic_lr: 1.0e-4, action_log_std: -2.9}
runner: {iterations: 2000, checkpoint_minutes: 5, update_threads: 2, out: runs/strike_scratch}
