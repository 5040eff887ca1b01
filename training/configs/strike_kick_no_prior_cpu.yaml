# Stage 4 ablation: strike (kick) WITHOUT the priors (model.use_prior: false). z_hat_p = R_p alone: no gates, the
# text-to-motion prior is never evaluated (still loaded and carried in the export); the same residual MLPs, the frozen
# shared decoder, the same latent PPO, the same task and reward as strike_kick_cpu.yaml. The export records
# use_prior: false in its encoder config and "ablation": "no_prior" in its manifest (style: kick, as the skill's).
skills: ""
style: kick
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
  hidden: [256, 256]
  critic_hidden: [512, 256]
  use_prior: false
exploration: {log_std_start: -2.5, log_std_end: -3.0, anneal_start: 500, anneal_end: 1000, bound: 0.1, lambda_bound: 10.0, lambda_smooth: 0.1}
algorithm: {steps_per_env: 32, epochs: 4, minibatches: 4, policy_lr: 1.0e-4, critic_lr: 1.0e-4, action_log_std: -2.5}
runner: {iterations: 2000, checkpoint_minutes: 5, update_threads: 2, out: runs/strike_kick_no_prior}
