# hsi_distill_cpu.yaml with 30% of the episodes started seated up to 1.5 s before the clip stands up (the sit
# evaluation's students sat on 19-27% of the chairs and stood up from 1%), resumed from its iteration 55 (shipped).
# Stage 3 on a 2-core CPU: the human-scene interaction skill warm-started by DAgger from the tracker before PPO
# (hsi_cpu.yaml), on the SAMP sit / lie-down train clips with their chairs and couches, chairs lifted to a random
# seat height in [0.40, 0.55] m in 80% of their episodes (the seated reference raised with them). The student is
# hsi_cpu.yaml's policy (two part-wise Transformers, the 439-value goal: the keyframe 5-30 frames ahead, its time
# offset, the seat), started from the shipped in-betweening encoder; the loss ||a - a_hat||_2 + L_mr + L_ar; Adam 2e-5.
# teacher: a tracker over the same frozen decoder; the sitting fine-tune's export (tracking_sit_cpu.yaml) when it
# sits better than the shipped one (empty: the shipped tracker).
teacher: ""
env: {num_envs: 128}
task:
  rsi_probability: 0.8
  future_frames: 2
  min_offset: 5
  max_offset: 75  # 2.5 s: `hetskills eval hsi` and programs put the sit pose 2.5 s after the turn (in-betweening: 30)
  history_window: 30
  history_frames: 3
  termination_distance: 0.5
  seat_height_range: [0.40, 0.55]
  random_seat_probability: 0.8
  seat_ramp_seconds: 0.5
  stand_up_start_probability: 0.3
  stand_up_start_seconds: 1.5
model:
  encoder: {num_parts: 2, latent_dim: 64, token_dim: 256, layers: 2, heads: 4, feedforward: 512, history_frames: 3, history_window: 30}
  init_from: skill_library/checkpoints
algorithm: {steps_per_env: 32, epochs: 2, minibatches: 4, lr: 2.0e-5, lambda_mr: 1.0e-3, lambda_ar: 5.0e-3}
runner: {iterations: 100000, checkpoint_minutes: 5, update_threads: 1, out: runs/scene_interaction_distill_standup}
