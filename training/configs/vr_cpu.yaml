# Stage 3 on a 2-core CPU: the VR tracking skill (head and hands of the next frame -> z_a, z_b) distilled
# (DAgger) from the shipped tracker, over the frozen shared decoder, on the library's train split.
# The paper's prior: a four-layer MLP, 1024 hidden units; loss ||a - a_hat||_2 + L_mr (no L_ar); Adam 2e-5.
data: {teacher_tracked: docs/results/broad/shipped_train_2step.json}  # the train clips the teacher tracks (training/stages/teacher_data.py)
env: {num_envs: 128}
task: {rsi_probability: 0.8, future_frames: 2}   # future_frames: the tracker's K (the teacher's goal)
model:
  encoder: {num_parts: 2, latent_dim: 64, hidden: [1024, 1024, 1024]}
algorithm: {steps_per_env: 32, epochs: 2, minibatches: 4, lr: 2.0e-5, lambda_mr: 1.0e-3, lambda_ar: 0.0}
runner: {iterations: 100000, checkpoint_minutes: 5, update_threads: 1, out: runs/vr_tracking,
         resume_from: training/checkpoints/vr_cpu.pt}  # the committed resume point, when runs/vr_tracking has none; one update thread: two beside another job on the 2 cores were 5-10x slower (docs/text_to_motion.md)
