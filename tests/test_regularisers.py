"""The latent regularisers' values on given tensors, and how they are added to a loss."""

import pytest
import torch

from training.algorithms.ppo import PPOConfig
from training.algorithms.regularisers import LatentAR, LatentBatch, LatentBound, LatentMagnitude, LatentSmooth, add_regularisers, latent_regularisers

# Two samples, two parts, two latent dimensions.
Z = torch.tensor([[[3.0, 4.0], [0.0, 1.0]], [[1.0, 0.0], [0.05, -0.3]]])
PREV = torch.tensor([[[0.0, 0.0], [0.0, 0.0]], [[1.0, 0.0], [0.0, 0.0]]])


def batch(has_prev=(1.0, 1.0)) -> LatentBatch:
    return LatentBatch(Z, PREV, torch.tensor(has_prev))


def test_latent_magnitude_sums_parts_and_dimensions():
    # sample 0: 9 + 16 + 1 = 26; sample 1: 1 + 0.0025 + 0.09
    assert float(LatentMagnitude()(batch())) == pytest.approx((26 + 1.0925) / 2)


def test_latent_ar_is_a_norm_per_part_over_steps_with_a_previous_latent():
    ar = LatentAR(phi=0.5)
    # sample 0 (prev 0): ||(3,4)|| + ||(0,1)|| = 6; sample 1: ||(1,0) - 0.5(1,0)|| + ||(0.05,-0.3)||
    s1 = 0.5 + (0.05**2 + 0.3**2) ** 0.5
    assert float(ar(batch())) == pytest.approx((6 + s1) / 2)
    assert float(ar(batch((0.0, 1.0)))) == pytest.approx(s1)
    assert float(ar(batch((0.0, 0.0)))) == 0.0


def test_latent_bound_penalises_only_beyond_the_margin():
    # |z| - 0.1 beyond 0: 2.9, 3.9, 0.9, 0.9, 0.2 (0.05 and the zeros are inside)
    expected = (2.9**2 + 3.9**2 + 0.9**2 + 0.9**2 + 0.2**2) / 8
    assert float(LatentBound()(batch())) == pytest.approx(expected)
    inside = LatentBatch(torch.full((3, 2, 4), 0.1), torch.zeros(3, 2, 4), torch.ones(3))
    assert float(LatentBound()(inside)) == 0.0


def test_latent_smooth_is_a_squared_distance_over_all_parts():
    # sample 0: 26; sample 1: 0 + 0.0025 + 0.09
    assert float(LatentSmooth()(batch())) == pytest.approx((26 + 0.0925) / 2)
    assert float(LatentSmooth()(batch((1.0, 0.0)))) == pytest.approx(26)


def test_from_flat_splits_concatenated_parts():
    lat = LatentBatch.from_flat(Z.reshape(2, 4), PREV.reshape(2, 4), torch.ones(2), num_parts=2)
    assert torch.equal(lat.z, Z) and torch.equal(lat.prev, PREV)


def test_defaults_follow_the_paper_and_ppo_config():
    assert (LatentBound().weight, LatentBound().bound, LatentSmooth().weight) == (10.0, 0.1, 0.1)
    cfg = PPOConfig()
    mr, ar = latent_regularisers(cfg.lambda_mr, cfg.lambda_ar, cfg.ar_phi)
    assert (mr.weight, ar.weight, ar.phi) == (1e-3, 5e-3, 0.99)


def test_add_regularisers_weights_terms_and_logs_them_unweighted():
    z = Z.clone().requires_grad_(True)
    lat = LatentBatch(z, PREV, torch.ones(2))
    loss, terms = add_regularisers(torch.tensor(1.0), [LatentMagnitude(2.0), LatentSmooth(0.5)], lat)
    assert list(terms) == ["latent_magnitude", "latent_smooth"]
    assert loss.item() == pytest.approx(1 + 2 * terms["latent_magnitude"].item() + 0.5 * terms["latent_smooth"].item())
    loss.backward()
    assert z.grad is not None and z.grad.abs().sum() > 0
    with pytest.raises(ValueError, match="latent_smooth"):
        add_regularisers(torch.tensor(0.0), [LatentSmooth(), LatentSmooth(1.0)], lat)
