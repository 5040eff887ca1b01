# Stage 3 on a 2-core CPU: the motion in-betweening skill (the next keyframe, 5-30 frames ahead, and its
# time offset -> z_a, z_b) distilled (DAgger) from the shipped tracker, over the frozen shared decoder,
# on the library's train split. The paper's prior: two part-wise Transformers (256-d tokens: the state,
# the keyframe, 3 history frames from a 30-step window); loss ||a - a_hat||_2 + L_mr + L_ar; Adam 2e-5.
data: {teacher_tracked: docs/results/broad/shipped_train_2step.json}  # the train clips the teacher tracks (training/stages/teacher_data.py)
env: {num_envs: 128}
task: {rsi_probability: 0.8, future_frames: 2, min_offset: 5, max_offset: 30, history_window: 30, history_frames: 3}
model:
  encoder: {num_parts: 2, latent_dim: 64, token_dim: 256, layers: 2, heads: 4, feedforward: 512, history_frames: 3, history_window: 30}
algorithm: {steps_per_env: 32, epochs: 2, minibatches: 4, lr: 2.0e-5, lambda_mr: 1.0e-3, lambda_ar: 5.0e-3}
runner: {iterations: 100000, checkpoint_minutes: 5, update_threads: 1, out: runs/inbetweening,
         resume_from: training/checkpoints/inbetween_cpu.pt}  # the committed resume point, when runs/inbetweening has none; one update thread beside another job
