# Ablation "w/ residual" of stage 2: a residual branch over the reference future beside the text encoder (the
# shortcut MID removes; the paper reports it collapses to 0% success). Everything else as t2m_cpu.yaml.
data: {teacher_tracked: docs/results/broad/shipped_train_2step.json}  # the 597 of 1122 train clips the teacher tracks
env: {num_envs: 128}
task: {rsi_probability: 0.7, rmi_probability: 0.2}
model:
  encoder: {num_parts: 2, latent_dim: 64, token_dim: 128, layers: 2, heads: 4, feedforward: 256, residual_future: true}
algorithm: {steps_per_env: 32, epochs: 1, minibatches: 16, update_fraction: 1.0, lr: 1.0e-4, lambda_mr: 1.0e-3, lambda_ar: 5.0e-3, ar_phi: 0.99}
runner: {iterations: 100000, checkpoint_minutes: 5, update_threads: 1, out: runs/text_to_motion_residual}
