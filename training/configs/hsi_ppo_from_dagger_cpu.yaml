# Stage 3's PPO (hsi_cpu.yaml's reward and settings) started from the DAgger warm start that is shipped
# (skill_library/checkpoints/scene_interaction: hsi_distill_cpu.yaml, iteration 55; it sits on ~26% of the sit
# evaluation's chairs and stands up from ~1%); the keyframes up to 75 frames ahead, as it was distilled with.
# The tracking reward follows the whole clip, stand-ups included, which DAgger from the tracker did not teach.
env: {num_envs: 128}
task:
  rsi_probability: 0.8
  future_frames: 2
  min_offset: 5
  max_offset: 75
  history_window: 30
  history_frames: 3
  termination_distance: 0.5
  seat_height_range: [0.40, 0.55]
  random_seat_probability: 0.8
  seat_ramp_seconds: 0.5
  reward: {scales: {gp: 0.5, gr: 0.3, jv: 0.1, jav: 0.1, rh: 0.0, contact: 0.0, smooth: -0.02, energy: -1.0e-5}}
model:
  encoder: {num_parts: 2, latent_dim: 64, token_dim: 256, layers: 2, heads: 4, feedforward: 512, history_frames: 3, history_window: 30}
  critic_hidden: [512, 256]
  init_from: skill_library/checkpoints
  init_skill: scene_interaction
algorithm: {steps_per_env: 32, epochs: 6, minibatches: 4, policy_lr: 5.0e-6, critic_lr: 1.0e-4, action_log_std: -2.9}
runner: {iterations: 100000, checkpoint_minutes: 4, update_threads: 2, out: runs/scene_interaction_ppo_dagger}
