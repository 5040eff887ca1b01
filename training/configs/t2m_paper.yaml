# Stage 2 as the paper sizes it: 256-d tokens, a 512-wide feed-forward, Adam at 2e-5, every stored sample
# in every epoch. On a 2-core CPU the student's forward alone costs more than the physics (see
# benchmarks/distill_throughput.py); train this on a GPU. t2m_cpu.yaml is the CPU-sized run.
env: {num_envs: 128}
task: {rsi_probability: 0.7, rmi_probability: 0.2}
model:
  encoder: {num_parts: 2, latent_dim: 64, token_dim: 256, layers: 2, heads: 4, feedforward: 512}
algorithm: {steps_per_env: 32, epochs: 2, minibatches: 4, lr: 2.0e-5, lambda_mr: 1.0e-3, lambda_ar: 5.0e-3, ar_phi: 0.99}
runner: {iterations: 100000, checkpoint_minutes: 5, update_threads: 2, out: runs/text_to_motion_paper}
