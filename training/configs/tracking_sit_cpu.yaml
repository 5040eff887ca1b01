# The shipped tracker's encoder fine-tuned over the frozen shared decoder (fingerprint 213d3f80..., kept), on the
# whole train split with half of the draws on the SAMP sit clips and their 0.6 m deep chairs (scene fit 3).
# Why: every stage-3 skill learns sitting from this tracker (their teacher) or within its decoder's latent space, and
# the shipped one sits on the seat in 22 of the 118 train sit clips; a new decoder would void every shipped skill.
# It starts from the broad fine-tune's committed resume point (iteration 26783, the policy average the decoder was
# exported from) and keeps counting iterations from there.
freeze_decoder: true
data: {exclude_content: []}
task: {dataset_share: 0.2, focus_content: [sit], focus_share: 0.5}
env: {num_envs: 256}
model:
  decoder: {num_parts: 2, latent_dim: 64, state_feature_dim: 512, state_hidden: [512], controller_hidden: [512, 256]}
  encoder: {num_parts: 2, latent_dim: 64, future_frames: 2, hidden: [512, 256]}
  critic_hidden: [512, 256]
algorithm: {steps_per_env: 32, epochs: 2, minibatches: 4, policy_lr: 2.0e-5, critic_lr: 3.0e-4, action_log_std: -2.9}
runner:
  iterations: 100000
  checkpoint_minutes: 5
  update_threads: 2
  out: runs/tracking_sit_cpu
  policy_average_decay: 0.99
  resume_from: training/checkpoints/tracking_sit_cpu.pt   # committed resume point of this run, once it exists
  init_from: training/checkpoints/tracking_broad_cpu.pt   # until then: the broad fine-tune's (iteration 26783),
  init_from_average: true   # its policy average, from which the shipped decoder was exported
