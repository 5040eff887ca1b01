# Stage 4, strike (push) (F^tsk*): the frozen text-to-motion priors under the paper's strike (push) prompts
# (arm and body alike; model.prompts_arm / prompts_body left out take the style's:
#   "a person pushes something forward with both hands", "a person walks up to an object and shoves it", "a man runs forward fast"),
# a softmax gate and a 64-d residual per part over [s_t, a_{t-1}, o_task], the frozen shared decoder.
# PPO in latent space: rollouts of 32, 4 mini-epochs, latent log std -2.5 -> -3.0 between iterations 500 and
# 1000, L_lmp (bound 0.1, 10.0) and L_smooth (0.1).
# Reward (the paper's): 0.6 r_rot + 0.2 r_vel + 0.1 r_prog + 0.1 r_toward - clip(1e-5 * power, 0, 0.1), 1 once the
# target tilts past 78 degrees; the target 0.5-10 m away; ends on a fall, 2 s after the knock-down or at 10 s.
# The export (strike.{safetensors,json}) records style: push; the skill runs only units of that style.
skills: ""
style: push
env: {num_envs: 64, max_episode_seconds: 10.0}
task:
  min_distance: 0.5
  max_distance: 10.0
  target_height: 1.6
  target_radius: 0.15
  target_mass: 10.0
  approach_speed: 2.5
  knocked_angle: 78.0
  down_seconds: 2.0
  fall_height: 0.3
  energy_weight: 1.0e-5
  energy_clip: 0.1
  history_window: 60
  history_frames: 6
model:
  hidden: [256, 256]
  critic_hidden: [512, 256]
exploration: {log_std_start: -2.5, log_std_end: -3.0, anneal_start: 500, anneal_end: 1000, bound: 0.1, lambda_bound: 10.0, lambda_smooth: 0.1}
algorithm: {steps_per_env: 32, epochs: 4, minibatches: 4, policy_lr: 1.0e-4, critic_lr: 1.0e-4, action_log_std: -2.5}
runner: {iterations: 2000, checkpoint_minutes: 5, update_threads: 2, out: runs/strike_push}
