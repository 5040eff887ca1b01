"""PPO math: the clipped surrogate, value loss and GAE on hand-checked numbers, and one full
update against reference math written out here (Gaussian log-probs, advantage normalisation,
L_mr / L_ar, gradient clipping and Adam)."""

import copy
import math

import pytest
import torch
from torch import nn

from training.algorithms.ppo import PPOConfig, RolloutStorage, clipped_surrogate_loss, gaussian_log_prob, ppo_update, value_loss
from training.algorithms.regularisers import LatentBound, LatentSmooth


def test_clipped_surrogate_with_known_ratios():
    old = torch.zeros(4)
    log_prob = torch.tensor([math.log(1.5), math.log(1.5), math.log(0.5), math.log(0.5)])
    advantages = torch.tensor([1.0, -1.0, 1.0, -1.0])
    loss, ratio = clipped_surrogate_loss(log_prob, old, advantages, clip=0.2)
    assert ratio.tolist() == pytest.approx([1.5, 1.5, 0.5, 0.5])
    # min(r A, clip(r) A): 1.2 (clipped), -1.5, 0.5, -0.8 (clipped)
    assert float(loss) == pytest.approx(-(1.2 - 1.5 + 0.5 - 0.8) / 4)


def test_value_loss_and_gaussian_log_prob():
    assert float(value_loss(torch.tensor([1.0, 2.0]), torch.tensor([0.0, 4.0]))) == pytest.approx(2.5)
    log_std = -1.0
    lp = gaussian_log_prob(torch.tensor([[0.5, 0.0]]), torch.zeros(1, 2), log_std)
    sigma = math.exp(log_std)
    expected = sum(-(x**2) / (2 * sigma**2) - math.log(sigma) - 0.5 * math.log(2 * math.pi) for x in (0.5, 0.0))
    assert float(lp) == pytest.approx(expected)


def test_gae_by_hand():
    st = RolloutStorage(2, 2, 1, 1, 1)
    for rewards, values, dones in (([1.0, 1.0], [0.5, 0.5], [0.0, 1.0]), ([2.0, 2.0], [1.0, 1.0], [0.0, 0.0])):
        zeros = torch.zeros(2, 1)
        st.add(zeros, zeros, torch.zeros(2), torch.tensor(values), torch.tensor(rewards), torch.tensor(dones), zeros, torch.ones(2))
    st.compute_returns(torch.tensor([3.0, 3.0]), gamma=0.9, lam=0.8)
    a1 = 2 + 0.9 * 3 - 1  # 3.7, both envs
    a0 = (1 + 0.9 * 1 - 0.5) + 0.9 * 0.8 * a1  # env 0 continues
    a0_done = 1 - 0.5  # env 1's episode ended after step 0: no bootstrap, no carried advantage
    assert st.advantages.tolist() == [pytest.approx([a0, a0_done]), pytest.approx([a1, a1])]
    assert st.returns.tolist() == [pytest.approx([a0 + 0.5, a0_done + 0.5]), pytest.approx([a1 + 1, a1 + 1])]


class TinyPolicy(nn.Module):
    """obs -> latents (2 parts) -> action from obs and latents."""

    num_parts = 2

    def __init__(self, obs_dim: int, action_dim: int, latent: int):
        super().__init__()
        self.enc = nn.Sequential(nn.Linear(obs_dim, 8), nn.Tanh(), nn.Linear(8, self.num_parts * latent))
        self.dec = nn.Linear(obs_dim + self.num_parts * latent, action_dim)

    def forward(self, obs):
        z = self.enc(obs)
        return self.dec(torch.cat([obs, z], -1)), z


def _rollout(seed: int, cfg: PPOConfig):
    torch.manual_seed(seed)
    T, N, O, A, L = cfg.steps_per_env, 4, 5, 3, 2
    policy = TinyPolicy(O, A, L)
    critic = nn.Sequential(nn.Linear(O, 8), nn.Tanh(), nn.Linear(8, 1), nn.Flatten(0))
    g = torch.Generator().manual_seed(seed + 1)
    st = RolloutStorage(T, N, O, A, 2 * L)
    with torch.no_grad():
        for _ in range(T):
            obs = torch.randn(N, O, generator=g)
            mean, _ = policy(obs)
            action = mean + 0.3 * torch.randn(mean.shape, generator=g)
            st.add(obs, action, gaussian_log_prob(action, mean, cfg.action_log_std), critic(obs), torch.randn(N, generator=g),
                   (torch.rand(N, generator=g) < 0.2).float(), torch.randn(N, 2 * L, generator=g), (torch.rand(N, generator=g) < 0.7).float())
    st.compute_returns(torch.randn(N, generator=g), cfg.gamma, cfg.gae_lambda)
    return policy, critic, st


def _clip_(grads, max_norm):
    total = math.sqrt(sum(float((g**2).sum()) for g in grads))
    coef = max_norm / (total + 1e-6)
    return [g * coef for g in grads] if coef < 1 else grads


def _adam_(params, grads, state, lr, betas=(0.9, 0.999), eps=1e-8):
    state["t"] = t = state.get("t", 0) + 1
    with torch.no_grad():
        for i, (p, g) in enumerate(zip(params, grads)):
            m = state[("m", i)] = betas[0] * state.get(("m", i), torch.zeros_like(p)) + (1 - betas[0]) * g
            v = state[("v", i)] = betas[1] * state.get(("v", i), torch.zeros_like(p)) + (1 - betas[1]) * g * g
            p -= lr * (m / (1 - betas[0] ** t)) / ((v / (1 - betas[1] ** t)).sqrt() + eps)


def _reference_update(policy, critic, st: RolloutStorage, cfg: PPOConfig, generator: torch.Generator):
    """The stage-1 update, written out."""
    pp, cp = list(policy.parameters()), list(critic.parameters())
    p_state, c_state, logs = {}, {}, []
    total = st.steps * st.num_envs
    obs, actions, old_lp = st.obs.reshape(total, -1), st.actions.reshape(total, -1), st.log_probs.reshape(total)
    returns, prev, has_prev = st.returns.reshape(total), st.prev_latents.reshape(total, 2, -1), st.has_prev.reshape(total)
    adv = st.advantages.reshape(total)
    adv = (adv - adv.mean()) / (adv.std() + 1e-8)
    var = math.exp(2 * cfg.action_log_std)
    for _ in range(cfg.epochs):
        order = torch.randperm(total, generator=generator)
        size = total // cfg.minibatches
        for k in range(cfg.minibatches):
            i = order[k * size : (k + 1) * size]
            mean, z = policy(obs[i])
            lp = (-((actions[i] - mean) ** 2) / (2 * var) - cfg.action_log_std - 0.5 * math.log(2 * math.pi)).sum(-1)
            ratio = torch.exp(lp - old_lp[i])
            pg = -torch.minimum(ratio * adv[i], ratio.clamp(1 - cfg.clip, 1 + cfg.clip) * adv[i]).mean()
            z = z.reshape(len(i), 2, -1)
            l_mr = (z**2).sum((1, 2)).mean()
            ar = torch.sqrt(((z - cfg.ar_phi * prev[i]) ** 2).sum(-1)).sum(-1)
            l_ar = (ar * has_prev[i]).sum() / max(float(has_prev[i].sum()), 1.0)
            grads = torch.autograd.grad(pg + cfg.lambda_mr * l_mr + cfg.lambda_ar * l_ar, pp)
            _adam_(pp, _clip_(grads, cfg.max_grad_norm), p_state, cfg.policy_lr)
            vl = ((critic(obs[i]) - returns[i]) ** 2).mean()
            _adam_(cp, _clip_(torch.autograd.grad(vl, cp), cfg.max_grad_norm), c_state, cfg.critic_lr)
            logs.append({"policy_loss": pg.item(), "value_loss": vl.item(), "latent_magnitude": l_mr.item(), "latent_ar": l_ar.item()})
    return {k: sum(log[k] for log in logs) / len(logs) for k in logs[0]}


# Large rates and regulariser weights, so that every term moves the parameters visibly.
CFG = PPOConfig(steps_per_env=8, epochs=2, minibatches=4, policy_lr=1e-2, critic_lr=1e-2, action_log_std=-1.0,
                lambda_mr=0.1, lambda_ar=0.2, ar_phi=0.9, max_grad_norm=0.5)


@pytest.mark.parametrize("seed", [0, 1])
def test_update_matches_reference_math(seed):
    policy, critic, st = _rollout(seed, CFG)
    ref_policy, ref_critic, ref_st = copy.deepcopy(policy), copy.deepcopy(critic), copy.deepcopy(st)
    start = [p.detach().clone() for p in policy.parameters()]
    po, co = torch.optim.Adam(policy.parameters(), lr=CFG.policy_lr), torch.optim.Adam(critic.parameters(), lr=CFG.critic_lr)
    stats = ppo_update(policy, critic, po, co, st, CFG, torch.Generator().manual_seed(7))
    expected = _reference_update(ref_policy, ref_critic, ref_st, CFG, torch.Generator().manual_seed(7))

    assert list(stats) == ["policy_loss", "value_loss", "latent_magnitude", "latent_ar", "clip_fraction", "approx_kl", "policy_lr"]
    for key, value in expected.items():
        assert stats[key] == pytest.approx(value, abs=1e-6), key
    assert any((p - s).abs().max() > 1e-3 for p, s in zip(policy.parameters(), start))
    for net, ref in ((policy, ref_policy), (critic, ref_critic)):
        for (name, p), q in zip(net.named_parameters(), ref.parameters()):
            torch.testing.assert_close(p, q, rtol=0, atol=1e-6, msg=name)


def test_regularisers_replace_stage_one_terms_and_are_logged_by_name():
    policy, critic, st = _rollout(0, CFG)
    po, co = torch.optim.Adam(policy.parameters(), lr=CFG.policy_lr), torch.optim.Adam(critic.parameters(), lr=CFG.critic_lr)
    stats = ppo_update(policy, critic, po, co, st, CFG, torch.Generator().manual_seed(7), regularisers=[LatentBound(), LatentSmooth()])
    assert "latent_magnitude" not in stats and "latent_ar" not in stats
    assert stats["latent_bound"] > 0 and stats["latent_smooth"] > 0

    # An empty list is plain PPO: a different update than stage 1's.
    runs = []
    for regs in ([], None):
        policy, critic, st = _rollout(0, CFG)
        po, co = torch.optim.Adam(policy.parameters(), lr=CFG.policy_lr), torch.optim.Adam(critic.parameters(), lr=CFG.critic_lr)
        ppo_update(policy, critic, po, co, st, CFG, torch.Generator().manual_seed(7), regularisers=regs)
        runs.append(torch.cat([p.detach().flatten() for p in policy.parameters()]))
    assert not torch.allclose(runs[0], runs[1])
