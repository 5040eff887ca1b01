"""The one-row network kernel (:mod:`hetskills_runtime.mlp_kernel`) gives the torch layers' numbers.

The reference is the straightforward torch computation: ``nn.Sequential.forward`` (one torch
module per layer, as the networks ran before the kernel) on ``RunningNorm(torch.cat(pieces))``.
The kernel sums in another order, so it agrees to float32 rounding (1e-5 here, on the shipped
networks' shapes); every path it does not take stays bit-equal.
"""

import pytest
import torch
from torch import nn

from hetskills_runtime import mlp_kernel
from hetskills_runtime.decoder import DecoderConfig, SharedDecoder, mlp
from hetskills_runtime.normalizer import RunningNorm
from hetskills_runtime.skills import available, load_decoder, load_skill
from skill_library.tracking import TrackingEncoder, TrackingEncoderConfig

TOLERANCE = 1e-5


def _reference(layers: nn.Sequential, x: torch.Tensor) -> torch.Tensor:
    return nn.Sequential.forward(layers, x)


def _rows(n: int, width: int, seed: int) -> torch.Tensor:
    """Inputs like normalised observations: standard normal, clipped to +-5."""
    return torch.randn(n, width, generator=torch.Generator().manual_seed(seed)).clamp(-5, 5)


def _trained_norm(width: int, seed: int) -> RunningNorm:
    """A RunningNorm with statistics as after training (not the identity)."""
    norm = RunningNorm(width)
    g = torch.Generator().manual_seed(seed)
    norm.update(3.0 * torch.randn(64, width, generator=g) + torch.randn(width, generator=g))
    return norm


@pytest.mark.parametrize("sizes, last_activation", [([1510, 512, 256, 64], False), ([289, 512, 512], True), ([576, 512, 256, 33], False)])
def test_one_row_through_the_kernel_is_the_torch_layers(sizes, last_activation):
    torch.manual_seed(0)
    layers = mlp(sizes, last_activation=last_activation)
    for seed in range(4):
        x = _rows(1, sizes[0], seed)
        with torch.inference_mode():
            fast = mlp_kernel.heads(layers, (layers,), (x,))
            assert fast is not None, "the kernel should take one row without autograd"
            torch.testing.assert_close(fast, _reference(layers, x), atol=TOLERANCE, rtol=0.0)
            assert torch.equal(layers(x), fast)  # MLP.forward takes the kernel
        with torch.no_grad():
            assert torch.equal(layers(x), fast)


def test_heads_read_their_pieces_through_the_norm_and_write_their_columns():
    torch.manual_seed(1)
    a, b = mlp([30, 16, 5]), mlp([30, 16, 7])
    norm = _trained_norm(30, seed=0)
    pieces = (_rows(1, 12, 0), _rows(1, 8, 1), _rows(1, 10, 2))
    columns = [torch.tensor([9, 0, 4, 2, 11]), torch.tensor([1, 3, 5, 6, 7, 8, 10])]
    with torch.no_grad():
        x = norm(torch.cat(pieces, dim=-1))
        out = mlp_kernel.heads(norm, (a, b), pieces, norm=norm)  # both read every piece; outputs side by side
        torch.testing.assert_close(out, torch.cat([_reference(a, x), _reference(b, x)], -1), atol=TOLERANCE, rtol=0.0)
        # head 0 reads pieces 0 and 2, head 1 pieces 1, 0 and 2 (no norm); scattered into a row of 13, column 12 untouched
        a2, b2 = mlp([22, 16, 5]), mlp([30, 16, 7])
        out = mlp_kernel.heads(a2, (a2, b2), pieces, inputs_of=[(0, 2), (1, 0, 2)], columns=columns, width=13)
        expected = torch.zeros(1, 13)
        expected[:, columns[0]] = _reference(a2, torch.cat([pieces[0], pieces[2]], -1))
        expected[:, columns[1]] = _reference(b2, torch.cat([pieces[1], pieces[0], pieces[2]], -1))
        torch.testing.assert_close(out, expected, atol=TOLERANCE, rtol=0.0)
        assert out[0, 12] == 0.0


def test_not_a_number_goes_through_as_in_torch():
    torch.manual_seed(2)
    layers, norm = mlp([6, 4, 3]), _trained_norm(6, seed=1)
    x = _rows(1, 6, 0)
    x[0, 2] = float("nan")
    with torch.no_grad():
        out = mlp_kernel.heads(norm, (layers,), (x,), norm=norm)
        assert torch.isnan(out).all() and torch.isnan(_reference(layers, norm(x))).all()


def test_other_inputs_take_the_torch_layers_bit_for_bit():
    torch.manual_seed(3)
    layers = mlp([40, 32, 8])
    relu = nn.Sequential(nn.Linear(40, 8), nn.ReLU())
    one, many = _rows(1, 40, 0), _rows(5, 40, 1)
    assert mlp_kernel.heads(layers, (layers,), (one,)) is None  # autograd on
    assert torch.equal(layers(one), _reference(layers, one))
    with torch.no_grad():
        assert mlp_kernel.heads(layers, (layers,), (many,)) is None  # more than one row
        assert torch.equal(layers(many), _reference(layers, many))
        assert mlp_kernel.heads(layers, (layers,), (one.double(),)) is None
        assert mlp_kernel.heads(relu, (relu,), (one,)) is None  # not Linear/SiLU
        assert mlp_kernel.heads(layers, (layers,), (_rows(1, 39, 2),)) is None  # wrong width: no unchecked reads
        assert mlp_kernel.heads(layers, (layers,), (one,), columns=[torch.arange(8) + 1], width=8) is None  # column out of the row


def test_the_kernel_follows_parameter_updates():
    torch.manual_seed(4)
    layers = mlp([16, 8, 4])
    x = _rows(1, 16, 0)
    with torch.no_grad():
        before = layers(x)
        layers[0].weight.mul_(0.5)  # in place, as an optimiser step or load_state_dict does
        torch.testing.assert_close(layers(x), _reference(layers, x), atol=TOLERANCE, rtol=0.0)
        layers[2].bias = nn.Parameter(layers[2].bias + 1.0)  # a new parameter
        torch.testing.assert_close(layers(x), _reference(layers, x), atol=TOLERANCE, rtol=0.0)
        assert not torch.allclose(layers(x), before)


def test_the_switch_turns_the_kernel_off(monkeypatch):
    layers = mlp([8, 4])
    monkeypatch.setenv("HETSKILLS_FUSED", "0")
    with torch.no_grad():
        assert mlp_kernel.heads(layers, (layers,), (_rows(1, 8, 0),)) is None


def _torch_path(module: nn.Module, *args):
    """``module(*args)`` with autograd on: the torch layers everywhere."""
    with torch.enable_grad():
        out = module(*args)
    return {k: v.detach() for k, v in out.items()} if isinstance(out, dict) else out.detach()


def _assert_one_episode_is_the_torch_one(encoder: TrackingEncoder, decoder: SharedDecoder) -> None:
    """The encoder's latents and the decoder's action of one row in inference mode (the kernel) against the torch layers."""
    for seed in range(3):
        obs = {"proprioception": _rows(1, 289, seed), "goal": _rows(1, encoder.config.input_dim - 289 - 69, seed + 10),
               "history": _rows(1, 69, seed + 20)}
        expected_latents = _torch_path(encoder, obs)
        expected_action = _torch_path(decoder, obs["proprioception"], expected_latents)
        with torch.inference_mode():
            latents = encoder(obs)
            action = decoder(obs["proprioception"], expected_latents)
        assert list(latents) == list(expected_latents)
        for part, z in latents.items():
            torch.testing.assert_close(z, expected_latents[part], atol=TOLERANCE, rtol=0.0)
        torch.testing.assert_close(action, expected_action, atol=TOLERANCE, rtol=0.0)


@pytest.mark.parametrize("num_parts", [2, 5])
def test_the_tracking_encoder_and_decoder_of_one_episode_are_the_torch_ones(num_parts):
    torch.manual_seed(5)
    encoder, decoder = TrackingEncoder(TrackingEncoderConfig(num_parts=num_parts)), SharedDecoder(DecoderConfig(num_parts=num_parts))
    encoder.input_norm.load_state_dict(_trained_norm(encoder.config.input_dim, seed=2).state_dict())
    decoder.proprio_norm.load_state_dict(_trained_norm(289, seed=3).state_dict())
    _assert_one_episode_is_the_torch_one(encoder, decoder)


def test_the_shipped_tracking_encoder_and_decoder_of_one_episode_are_the_torch_ones():
    shipped = available()
    if "tracking" not in shipped or "shared_decoder" not in shipped:
        pytest.skip("no shipped tracking skill")
    _assert_one_episode_is_the_torch_one(load_skill("tracking", frozen=True)[0], load_decoder()[0])
