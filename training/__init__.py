"""Training: PPO, distillation, the four stages of the paper and their evaluations."""
