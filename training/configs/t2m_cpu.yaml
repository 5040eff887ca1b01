# Stage 2 on a 2-core CPU: the text-to-motion skill distilled (DAgger) from the shipped tracker, over
# the frozen shared decoder, on the captioned library clips of 2-9 s (train split).
# Sized for the CPU (t2m_paper.yaml has the paper's sizes): 128-d tokens and a 256-wide feed-forward
# (a quarter of the paper's multiply-adds), the teacher labelling every step and one pass over the labels in
# 16 minibatches of 256, and Adam at 1e-4. Until iteration 1999 the run labelled a random quarter in 4
# minibatches (4 Adam steps per 4096 samples); its action loss still fell with every step at 1.3 steps/s, so
# the CPU went to more Adam steps per collected sample (fresh labels, each used once). One update thread: two beside
# another job on the same two cores made the update 5-10x slower (benchmarks/distill_throughput.py).
# From iteration 2082 on, only the train clips the teacher tracks (data.teacher_tracked): before, 47% of the
# episodes were on clips the teacher cannot track, whose labels lead off the clip.
data: {teacher_tracked: docs/results/broad/shipped_train_2step.json}  # the 597 of 1122 train clips the teacher tracks
env: {num_envs: 128}
task: {rsi_probability: 0.7, rmi_probability: 0.2}
model:
  encoder: {num_parts: 2, latent_dim: 64, token_dim: 128, layers: 2, heads: 4, feedforward: 256}
algorithm: {steps_per_env: 32, epochs: 1, minibatches: 16, update_fraction: 1.0, lr: 1.0e-4, lambda_mr: 1.0e-3, lambda_ar: 5.0e-3, ar_phi: 0.99}
runner: {iterations: 100000, checkpoint_minutes: 5, update_threads: 1, out: runs/text_to_motion,
         resume_from: training/checkpoints/t2m_cpu.pt}  # the committed resume point, when runs/text_to_motion has none
