# The motor foundation on a 2-core CPU: stage 1's tracker and shared decoder fine-tuned on the whole
# library (starter + LAFAN1 segments + SAMP-derived sit and reach clips with their chairs), train split.
# Same networks, environments and PPO settings as tracking_cpu.yaml; it starts from the shipped stage-1
# resume point (iteration 24961) and keeps counting iterations from there.
# Every train clip, lying down included (on the couch fitted to it; until iteration 25228 they were left
# out: exclude_content: [lie_down], before the couch fit existed).
data: {exclude_content: []}
# From iteration 26273: 30% of the draws spread evenly over the six datasets (the rest by failure rate). Before it
# LAFAN1 took ~56% of the draws and the starter clips ~14%, and the starter test MPJPE rose 40.7 -> 47.8 mm.
task: {dataset_share: 0.3}
env: {num_envs: 256}
model:
  decoder: {num_parts: 2, latent_dim: 64, state_feature_dim: 512, state_hidden: [512], controller_hidden: [512, 256]}
  encoder: {num_parts: 2, latent_dim: 64, future_frames: 2, hidden: [512, 256]}
  critic_hidden: [512, 256]
# 1e-5: twice stage 1's last rate, for motion the networks have not seen (ground work, falls, sitting).
algorithm: {steps_per_env: 32, epochs: 2, minibatches: 4, policy_lr: 1.0e-5, critic_lr: 3.0e-4, action_log_std: -2.9}
runner:
  iterations: 100000
  checkpoint_minutes: 5
  update_threads: 2
  out: runs/tracking_broad_cpu
  policy_average_decay: 0.99
  resume_from: training/checkpoints/tracking_broad_cpu.pt   # committed resume point of this run, once it exists
  init_from: training/checkpoints/tracking_cpu.pt   # until then: stage 1's shipped resume point (iteration 24961)
