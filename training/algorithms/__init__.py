"""Learning algorithms, each unaware of skills and tasks: PPO with latent regulariser hooks, and Distill (DAgger)."""
