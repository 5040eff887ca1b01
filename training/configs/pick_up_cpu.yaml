# Stage 4, pick-and-place: pick-up (F^tsk*). The frozen text-to-motion priors under the paper's pick-and-place
# prompts (model.prompts_arm / prompts_body left out take them: arm "Lift", "Carry" (repeated to M = 3), body
# "Right", "Left", "Stand"), a softmax gate and a 64-d residual per part over [s_t, a_{t-1}, o_task], the frozen
# shared decoder. PPO in latent space: rollouts of 32, 4 mini-epochs, latent log std -2.5 -> -3.0 between
# iterations 500 and 1000, L_lmp (bound 0.1, 10.0) and L_smooth (0.1).
# Reward (the paper's): 0.4 r_lift + 0.3 r_grasp + 0.2 r_force + 0.1 r_face - clip(1e-5 * power, 0, 0.1); the source
# platform 0.5-1.5 m away, its surface 0.1-0.5 m high, h_target 0.8 m; ends on a fall or the box on the floor.
skills: ""
env: {num_envs: 64, max_episode_seconds: 10.0}
task:
  min_distance: 0.5
  max_distance: 1.5
  min_surface: 0.1
  max_surface: 0.5
  source_footprint: [0.4, 0.6]
  target_height: 0.8
  box_size: [0.4, 0.3, 0.3]
  box_mass: 5.0
  grasp_radius: 0.1
  force_scale: 10.0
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
runner: {iterations: 2000, checkpoint_minutes: 5, update_threads: 2, out: runs/pick_up,
         resume_from: training/checkpoints/pick_up_cpu.pt}  # iteration 1290, over the t2m prior 4432 (docs/downstream.md)
