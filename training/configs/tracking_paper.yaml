# Stage 1 at the paper's sizes and learning rates (appendix: Adam 2e-5 policy / 1e-4 critic,
# 512-d state feature, 64-d latents per part); meant for GPUs with --set env.backend=mujoco_warp.
env: {num_envs: 4096}
model:
  decoder: {num_parts: 2, latent_dim: 64, state_feature_dim: 512, state_hidden: [1024, 1024], controller_hidden: [1024, 512]}
  encoder: {num_parts: 2, latent_dim: 64, future_frames: 2, hidden: [1024, 1024, 512]}
  critic_hidden: [1024, 1024, 512]
algorithm: {steps_per_env: 32, epochs: 5, minibatches: 4, policy_lr: 2.0e-5, critic_lr: 1.0e-4, action_log_std: -2.9}
runner: {iterations: 100000, checkpoint_minutes: 10, out: runs/tracking_paper}
