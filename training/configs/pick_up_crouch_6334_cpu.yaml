# Stage 4, pick-up over the shipped text-to-motion prior 6334, with prompts its captions cover: the paper's arm
# prompts ("lifts something ...", "carrying something") have no caption near them (docs/downstream.md), so the arm
# set is the library's crouch-and-rise, raise-both-hands and stand-still captions, and the body set a straight walk
# (to reach the platform), the crouch and standing still. The paper's policy rate 2e-5. Otherwise as pick_up_cpu.yaml.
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
  prompts_arm:
    - "a man ducks down into a crouch, then straightens up"
    - "someone raises both hands"
    - "a man stands still"
  prompts_body:
    - "someone takes a walk straight ahead"
    - "a man ducks down into a crouch, then straightens up"
    - "a man stands still"
  hidden: [256, 256]
  critic_hidden: [512, 256]
exploration: {log_std_start: -2.5, log_std_end: -3.0, anneal_start: 500, anneal_end: 1000, bound: 0.1, lambda_bound: 10.0, lambda_smooth: 0.1}
algorithm: {steps_per_env: 32, epochs: 4, minibatches: 4, policy_lr: 2.0e-5, critic_lr: 1.0e-4, action_log_std: -2.5}
runner: {iterations: 4000, checkpoint_minutes: 5, update_threads: 1, out: runs/pick_up_crouch_6334, resume_from: ""}
