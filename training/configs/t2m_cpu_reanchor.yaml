# Stage 2 fine-tune on the 2-core CPU: the standing-starts fine-tune (t2m_cpu_standing_starts.yaml) trained on with
# re-anchoring (task.reanchor_distance): when the student's pelvis drifts 0.25 m from the aligned clip, the rest of
# the clip is re-aligned to where and facing how the student is, so that an episode ends on pose errors and falls,
# not on a walk that runs ahead of or behind its clip (a caption gives no speed), and the teacher labels walking
# on rather than lunging back to where the clip has got to. Everything else as the standing-starts fine-tune:
# starts RSI 0.5, RMI 0.15, neutral 0.25, first frame 0.1; the 597 train clips the teacher tracks; 128 environments;
# the teacher labelling every step; one pass in 16 minibatches of 256; Adam 1e-4; one update thread.
data: {teacher_tracked: docs/results/broad/shipped_train_2step.json}
env: {num_envs: 128}
task: {rsi_probability: 0.5, rmi_probability: 0.15, neutral_probability: 0.25, reanchor_distance: 0.25}
model:
  encoder: {num_parts: 2, latent_dim: 64, token_dim: 128, layers: 2, heads: 4, feedforward: 256}
algorithm: {steps_per_env: 32, epochs: 1, minibatches: 16, update_fraction: 1.0, lr: 1.0e-4, lambda_mr: 1.0e-3, lambda_ar: 5.0e-3, ar_phi: 0.99}
runner: {iterations: 100000, checkpoint_minutes: 5, update_threads: 1, out: runs/t2m_reanchor,
         resume_from: training/checkpoints/t2m_reanchor_cpu.pt,  # iteration 6334 (docs/text_to_motion.md)
         init_from: training/checkpoints/t2m_standing_starts_cpu.pt}  # where it began: the standing-starts fine-tune at 5413
