# Stage 2 on a 2-core CPU: the text-to-motion skill distilled (DAgger) from the shipped tracker, over
# the frozen shared decoder, on the captioned library clips of 2-9 s (train split).
# Sized for the CPU (t2m_paper.yaml has the paper's sizes): 128-d tokens and a 256-wide feed-forward
# (a quarter of the paper's multiply-adds), the teacher labelling a random quarter of each rollout and one pass
# over those labels per iteration, and Adam at
# 1e-4 so that the few thousand steps a CPU day gives move the student. One update thread: two beside
# another job on the same two cores made the update 5-10x slower (benchmarks/distill_throughput.py).
env: {num_envs: 128}
task: {rsi_probability: 0.7, rmi_probability: 0.2}
model:
  encoder: {num_parts: 2, latent_dim: 64, token_dim: 128, layers: 2, heads: 4, feedforward: 256}
algorithm: {steps_per_env: 32, epochs: 1, minibatches: 4, update_fraction: 0.25, lr: 1.0e-4, lambda_mr: 1.0e-3, lambda_ar: 5.0e-3, ar_phi: 0.99}
runner: {iterations: 100000, checkpoint_minutes: 5, update_threads: 1, out: runs/text_to_motion,
         resume_from: training/checkpoints/t2m_cpu.pt}  # the committed resume point, when runs/text_to_motion has none
