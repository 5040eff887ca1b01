# Stage 4 ablation: pick-up WITHOUT the priors (model.use_prior: false). z_hat_p = R_p alone: no gates, the text-to-motion
# prior is never evaluated (it is still loaded and carried in the export, so the skill's files and history config are
# the same); the same residual MLPs (64-d per part over [s_t, a_{t-1}, o_task]), the frozen shared decoder, the same
# latent PPO (rollouts of 32, 4 mini-epochs, log std -2.5 -> -3.0, L_lmp, L_smooth), the same task and reward as
# pick_up_cpu.yaml. The export records use_prior: false in its encoder config and "ablation": "no_prior" in its manifest.
skills: ""
env: {num_envs: 64, max_episode_seconds: 10.0}
task:
  min_distance: 0.5
  max_distance: 1.5
  min_surface: 0.1
  max_surface: 0.5
  source_footprint: [0.4, 0.6]
  target_height: 0.8
  box_size: [0.4, 0.3, 0.3]
  box_mass: 5.0
  grasp_radius: 0.1
  force_scale: 10.0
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
runner: {iterations: 2000, checkpoint_minutes: 5, update_threads: 2, out: runs/pick_up_no_prior,
         resume_from: training/checkpoints/pick_up_no_prior_cpu.pt}  # iteration 1297, 2.66 M samples (docs/downstream.md)
