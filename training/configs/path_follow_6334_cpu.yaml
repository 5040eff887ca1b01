# Stage 4, path follow over the shipped text-to-motion prior of iteration 6334 (the re-anchoring fine-tune, which walks
# from standing for these prompts more often than any before it) with the paper's policy rate (2e-5); otherwise as
# path_follow_library_prompts_cpu.yaml, whose notes follow.
#
# Stage 4, path follow (F^tsk*), with the instruction set the library's captions cover (docs/downstream.md): the
# paper's first two path-follow prompts ("walks to his right": the library's sidestep-right captions; "walking
# forward then turn left": its walk-turn-left captions) and, for its third ("runs to the right then runs to the left
# then back to the middle", which no caption describes), the library's walk-turn-right caption. A text-to-motion
# prior that walks from standing (t2m_cpu_standing_starts.yaml) is meant to go with it, so a quarter of the
# episodes start mid-walk (path_follow_cpu.yaml: half). The frozen priors, a softmax gate and a 64-d residual
# per part over [s_t, a_{t-1}, o_task],
# the frozen shared decoder. PPO in latent space: rollouts of 32, 4 mini-epochs, latent log std
# -2.5 -> -3.0 between iterations 500 and 1000, L_lmp (bound 0.1, 10.0) and L_smooth (0.1).
# Reward (the paper's): exp(-||p_target - p_root||^2) - clip(1e-5 * leg power, 0, 0.1); ends 1.5 m off the target.
skills: ""
env: {num_envs: 64, max_episode_seconds: 12.0}
task:
  num_waypoints: 5
  min_length: 5.0
  max_length: 10.0
  min_speed: 0.8
  max_speed: 1.6
  acceleration: 2.0
  future_points: 5
  preview_seconds: 0.5
  termination_distance: 1.5
  fall_height: 0.3
  energy_weight: 1.0e-5
  energy_clip: 0.1
  history_window: 60
  history_frames: 6
  moving_start_probability: 0.25
model:
  prompts_arm:
    - "a person walks to his right"
    - "the person was walking forward then turn left"
    - "a person walks forward then turns to the right"
  prompts_body:
    - "a person walks to his right"
    - "the person was walking forward then turn left"
    - "a person walks forward then turns to the right"
  hidden: [256, 256]
  critic_hidden: [512, 256]
exploration: {log_std_start: -2.5, log_std_end: -3.0, anneal_start: 500, anneal_end: 1000, bound: 0.1, lambda_bound: 10.0, lambda_smooth: 0.1}
algorithm: {steps_per_env: 32, epochs: 4, minibatches: 4, policy_lr: 2.0e-5, critic_lr: 1.0e-4, action_log_std: -2.5}
runner: {iterations: 2000, checkpoint_minutes: 5, update_threads: 1, out: runs/path_follow_6334,
         resume_from: training/checkpoints/path_follow_6334_cpu.pt}  # 296 iterations over the 6334 prior (docs/downstream.md)
