# Stage 2 fine-tune on the 2-core CPU: the text-to-motion student of t2m_cpu.yaml (iteration 3135) trained
# on with a quarter of its episodes started from the neutral standing pose (task.neutral_probability), the
# target clip from its first frame brought to the standing character; their distance check starts after
# task.neutral_grace_seconds (1 s; the rest pose's arms are out, and without it 101 of 113 such episodes ended at
# their first step). The shipped student stands for every
# locomotion prompt from that pose (docs/text_to_motion.md), and path follow and a program's first unit
# start there. Everything else as t2m_cpu.yaml: the 597 train clips the teacher tracks, 128 environments,
# the teacher labelling every step, one pass in 16 minibatches of 256, Adam 1e-4, one update thread.
data: {teacher_tracked: docs/results/broad/shipped_train_2step.json}
env: {num_envs: 128}
task: {rsi_probability: 0.5, rmi_probability: 0.15, neutral_probability: 0.25}  # first frame: the other 0.1
model:
  encoder: {num_parts: 2, latent_dim: 64, token_dim: 128, layers: 2, heads: 4, feedforward: 256}
algorithm: {steps_per_env: 32, epochs: 1, minibatches: 16, update_fraction: 1.0, lr: 1.0e-4, lambda_mr: 1.0e-3, lambda_ar: 5.0e-3, ar_phi: 0.99}
runner: {iterations: 100000, checkpoint_minutes: 5, update_threads: 1, out: runs/t2m_standing_starts,
         resume_from: training/checkpoints/t2m_standing_starts_cpu.pt}  # iteration 5413 (shipped: 4432); it began at t2m_cpu.pt (3135)
