# Stage 1 on a 2-core CPU: small networks, 256 environments, the starter library's train split.
env: {num_envs: 256}   # from iteration 2614 (64 before): 8192 samples an iteration, about half the KL per update
model:
  decoder: {num_parts: 2, latent_dim: 64, state_feature_dim: 512, state_hidden: [512], controller_hidden: [512, 256]}
  encoder: {num_parts: 2, latent_dim: 64, future_frames: 2, hidden: [512, 256]}
  critic_hidden: [512, 256]
# 2 epochs: with 75% of samples clipped after the first, later epochs add little but time.
# policy_lr: 5e-5 up to iteration 3859, then the paper's 2e-5 (at 5e-5 the KL per update was 0.065 and 46% of
# the samples were clipped, with test success flat at 81-82% over iterations 3380-3782).
# From iteration 15926: 1e-5 (train success had sat at 95.8-96.5% over iterations 12224-15926 at 2e-5).
# From iteration 23032: 5e-6 (train success had sat at 439-442 of 455 clips over iterations 19219-23031 at 1e-5).
algorithm: {steps_per_env: 32, epochs: 2, minibatches: 4, policy_lr: 5.0e-6, critic_lr: 3.0e-4, action_log_std: -2.9}
warmstart: {env_steps: 150, epochs: 15}   # x num_envs of PD-to-reference play, cloned before PPO
runner:
  iterations: 100000
  checkpoint_minutes: 5
  update_threads: 2   # the PPO update on both cores (the simulator is idle then): 1.85x faster than one thread
  out: runs/tracking_cpu
  # From iteration 12948: a Polyak average of the policy over ~100 iterations (export it with --weights average).
  policy_average_decay: 0.99
  # From iteration 5008 the library is importer version 3 (flat planted feet; see docs/tracking_results.md).
  resume_from: training/checkpoints/tracking_cpu.pt   # committed resume point (a later session continues from here)
