# Stage 3 on a 2-core CPU: the human-scene interaction skill (the next keyframe of a SAMP sit / lie-down
# clip, 5-30 frames ahead, its time offset, the seat's pose: 439 values -> z_a, z_b) trained with PPO over the frozen shared
# decoder, on the train split's clips with furniture (their chairs and couches placed per episode).
# The paper's prior: two part-wise Transformers (256-d tokens: the state, the keyframe, 3 history frames
# from a 30-step window); 6 PPO mini-epochs; reward gp, gr, jv, jav, smooth, energy (rh and contact 0);
# Adam 2e-5 (encoder only) / 1e-4 (critic). Chair episodes draw a seat height in seat_height_range with
# probability random_seat_probability (the chair lifted, the seated reference raised, ramping over 0.5 s).
env: {num_envs: 128}
task:
  rsi_probability: 0.8
  future_frames: 2
  min_offset: 5
  max_offset: 30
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
  init_from: skill_library/checkpoints  # a fresh run starts from the shipped in-betweening encoder (a resume point overrides it)
# policy_lr: the paper's 2e-5 moved this policy too far per update from the in-betweening start (approx KL 0.14,
# 66% of the samples clipped, iterations 1-27); 5e-6 from iteration 28.
algorithm: {steps_per_env: 32, epochs: 6, minibatches: 4, policy_lr: 5.0e-6, critic_lr: 1.0e-4, action_log_std: -2.9}
runner: {iterations: 100000, checkpoint_minutes: 5, update_threads: 1, out: runs/scene_interaction,
         resume_from: training/checkpoints/hsi_cpu.pt}  # the committed resume point, when runs/scene_interaction has none
