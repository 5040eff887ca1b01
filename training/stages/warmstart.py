"""Stage 1's optional warm start: behaviour cloning of the PD-to-next-reference-frame action."""

from __future__ import annotations

import torch


def warm_start(stage, log=None) -> int:
    """Regresses the policy onto the next reference frame's hinge angles on states that action visits
    (with a little noise); returns the samples used. Logs ``bc_mse`` per epoch."""
    cfg, env, policy, critic = stage.cfg, stage.env, stage.policy, stage.critic
    generator = stage.generator
    observations, targets = [], []
    obs = env.reset()
    with torch.no_grad():
        for _ in range(cfg.warmstart.env_steps):
            policy.update_normalizers(obs)
            critic.update_normalizer(obs)
            target = env.task.reference(1).hinge_pos
            observations.append(obs)
            targets.append(target)
            noise = 0.05 * torch.randn(target.shape, generator=generator)
            obs = env.step(target + noise)[0]
    data = type(obs)({k: torch.cat([o[k] for o in observations]) for k in obs})
    labels = torch.cat(targets)
    opt = torch.optim.Adam(policy.parameters(), lr=1e-3)
    batch, total = 512, len(labels)
    loss = torch.tensor(0.0)
    model = stage.ppo.policy_ddp
    for epoch in range(cfg.warmstart.epochs):
        order = torch.randperm(total, generator=generator)
        for k in range(0, total, batch):
            idx = order[k : k + batch]
            mean, z = model(data.rows(idx))
            latent = (z.reshape(len(idx), policy.num_parts, -1) ** 2).sum(-1).sum(-1).mean()
            loss = ((mean - labels[idx]) ** 2).mean() + cfg.algorithm.lambda_mr * latent
            opt.zero_grad()
            loss.backward()
            opt.step()
        if log and stage.runner.rank == 0:
            log({"warmstart_epoch": epoch + 1, "bc_mse": float(loss.detach())})
    return total * stage.runner.world
