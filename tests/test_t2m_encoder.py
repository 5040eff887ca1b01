"""The text-to-motion encoder F^t2m (part-wise Transformers) and its history buffer H_t."""

import pytest
import torch
from safetensors.torch import load as st_load
from safetensors.torch import save as st_save

from hetskills_runtime.character.skeleton import NUM_DOFS, part_dof_indices
from hetskills_runtime.sim.observations import PROPRIO_DIM
from skill_library.text_to_motion.encoder import (
    TextToMotionEncoder,
    TextToMotionEncoderConfig,
    observation_sizes,
)
from skill_library.text_to_motion.history import StateHistory

TEXT = 384
SMALL = dict(token_dim=32, heads=4, feedforward=64, layers=1)  # fast configs for the many-part cases


@pytest.fixture(autouse=True)
def _one_thread():
    """Tiny batches: one intra-op thread is fastest and avoids contending with other CPU work."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


def _obs(n, cfg, seed=0):
    g = torch.Generator().manual_seed(seed)
    text = torch.nn.functional.normalize(torch.randn(n, cfg.num_parts, cfg.text_dim, generator=g), dim=-1)
    return {
        "proprioception": torch.randn(n, PROPRIO_DIM, generator=g),
        "history": torch.randn(n, NUM_DOFS, generator=g),
        "goal": text.reshape(n, -1),
        "memory": torch.randn(n, cfg.history_frames * PROPRIO_DIM, generator=g),
    }


def _encoder(seed=0, **kw):
    torch.manual_seed(seed)
    return TextToMotionEncoder(TextToMotionEncoderConfig(**kw)).eval()


def _with(obs, group, value):
    return {**obs, group: value}


# --------------------------------------------------------------------------- encoder


def test_defaults_and_group_sizes():
    cfg = TextToMotionEncoderConfig()
    assert cfg.to_dict() == dict(
        num_parts=2, latent_dim=64, token_dim=256, layers=2, heads=4, feedforward=512, text_dim=384,
        history_frames=6, history_window=60, activation="gelu", residual_future=False, future_dim=2 * 576,
    )
    assert TextToMotionEncoder.condition == "text_to_motion"
    assert observation_sizes(cfg) == {"proprioception": 289, "goal": 768, "history": 69, "memory": 6 * 289}
    assert observation_sizes(TextToMotionEncoderConfig(num_parts=5))["goal"] == 5 * 384
    with pytest.raises(ValueError):
        TextToMotionEncoderConfig(num_parts=3)
    with pytest.raises(ValueError):
        TextToMotionEncoderConfig(token_dim=30, heads=4)


@pytest.mark.parametrize("num_parts", [1, 2, 5])
@pytest.mark.parametrize("n", [1, 5])
def test_shapes(num_parts, n):
    kw = {} if num_parts == 2 else SMALL
    enc = _encoder(num_parts=num_parts, **kw)
    z = enc(_obs(n, enc.config))
    assert list(z) == list(part_dof_indices(num_parts))
    assert all(v.shape == (n, 64) and v.dtype == torch.float32 and torch.isfinite(v).all() for v in z.values())


def test_missing_or_wrong_group_is_refused():
    enc = _encoder(**SMALL)
    obs = _obs(2, enc.config)
    with pytest.raises(KeyError, match="memory"):
        enc({k: v for k, v in obs.items() if k != "memory"})
    with pytest.raises(ValueError, match="goal"):
        enc(_with(obs, "goal", obs["goal"][:, :TEXT]))


@torch.no_grad()
def test_each_part_reads_only_its_own_embedding():
    enc = _encoder()
    obs = _obs(4, enc.config)
    z = enc(obs)
    goal = obs["goal"].clone()
    goal[:, TEXT:] = torch.nn.functional.normalize(torch.randn(4, TEXT), dim=-1)  # new body prompt
    zb = enc(_with(obs, "goal", goal))
    assert torch.equal(zb["arm"], z["arm"])
    assert (zb["body"] - z["body"]).abs().amax() > 1e-3
    goal = obs["goal"].clone()
    goal[:, :TEXT] = torch.nn.functional.normalize(torch.randn(4, TEXT), dim=-1)  # new arm prompt
    za = enc(_with(obs, "goal", goal))
    assert torch.equal(za["body"], z["body"])
    assert (za["arm"] - z["arm"]).abs().amax() > 1e-3


@torch.no_grad()
def test_every_input_and_history_frame_matters():
    enc = _encoder()
    obs = _obs(3, enc.config)
    z = enc(obs)

    def changed(new):
        return all((new[p] - z[p]).abs().amax() > 1e-4 for p in z)

    for k in range(6):
        mem = obs["memory"].clone().reshape(3, 6, PROPRIO_DIM)
        mem[:, k] += torch.randn(3, PROPRIO_DIM)
        assert changed(enc(_with(obs, "memory", mem.reshape(3, -1)))), f"history frame {k}"
    assert changed(enc(_with(obs, "proprioception", obs["proprioception"] + torch.randn(3, PROPRIO_DIM))))
    assert changed(enc(_with(obs, "history", obs["history"] + torch.randn(3, NUM_DOFS))))


@torch.no_grad()
def test_deterministic_and_batch_invariant():
    enc = _encoder()
    obs = _obs(7, enc.config)
    enc.update_normalizers(obs)
    z = enc(obs)
    z2 = enc(obs)
    assert all(torch.equal(z[p], z2[p]) for p in z)
    zt = enc.train()(obs)  # the eval fast path and the training path compute the same function
    enc.eval()
    for p in z:
        torch.testing.assert_close(zt[p], z[p], atol=1e-5, rtol=1e-5)
    for i in range(7):
        zi = enc({k: v[i : i + 1] for k, v in obs.items()})
        for p in z:
            torch.testing.assert_close(zi[p], z[p][i : i + 1], atol=1e-5, rtol=1e-5)


def test_update_normalizers():
    enc = _encoder(**SMALL)
    obs = _obs(10, enc.config)
    enc.update_normalizers(obs)
    assert enc.state_norm.count.item() == 10 and enc.history_norm.count.item() == 60
    state = torch.cat([obs["proprioception"], obs["history"]], dim=-1)
    torch.testing.assert_close(enc.state_norm.mean, state.mean(0), atol=1e-5, rtol=0)
    frames = obs["memory"].reshape(60, PROPRIO_DIM)
    torch.testing.assert_close(enc.history_norm.mean, frames.mean(0), atol=1e-5, rtol=0)
    torch.testing.assert_close(enc.history_norm.var, frames.var(0, unbiased=False), atol=1e-4, rtol=1e-4)


def test_trainable_end_to_end():
    enc = _encoder(**SMALL)
    enc.train()
    obs = _obs(16, enc.config)
    enc.update_normalizers(obs)
    target = {p: torch.randn(16, 64) for p in enc.part_names}
    opt = torch.optim.Adam(enc.parameters(), lr=1e-3)

    def loss():
        z = enc(obs)
        return sum(torch.nn.functional.mse_loss(z[p], target[p]) for p in z)

    first = loss().item()
    for _ in range(25):
        opt.zero_grad()
        l = loss()
        l.backward()
        opt.step()
    assert all(p.grad is not None for p in enc.parameters())
    assert loss().item() < 0.7 * first


def test_state_dict_round_trips_through_safetensors():
    enc = _encoder(seed=1)
    obs = _obs(5, enc.config)
    enc.update_normalizers(obs)
    state = {k: v.detach().cpu().clone().contiguous() for k, v in enc.state_dict().items()}
    for key in ("state_norm.mean", "state_norm.var", "state_norm.count", "history_norm.mean", "history_norm.count",
                "encoders.arm.position", "encoders.body.head.weight"):
        assert key in state
    loaded = st_load(st_save(state))
    assert set(loaded) == set(state)
    other = _encoder(seed=2)
    other.load_state_dict(loaded, strict=True)
    assert other.history_norm.count.item() == 30
    with torch.no_grad():
        z, z2 = enc(obs), other(obs)
    assert all(torch.equal(z[p], z2[p]) for p in z)


# --------------------------------------------------------------------------- history buffer


def test_history_offsets_and_sample_values():
    h = StateHistory(3, dim=4)
    assert h.offsets == (60, 50, 40, 30, 20, 10)
    for i in range(80):
        h.push(torch.full((3, 4), float(i)))
    # frames 0..79 pushed -> the current step is t = 80 (its frame is the state token, not yet
    # pushed); H_t = s_{t-60}, s_{t-50}, ..., s_{t-10}
    s = h.sample()
    assert s.shape == (3, 6 * 4)
    expected = torch.tensor([20.0, 30.0, 40.0, 50.0, 60.0, 70.0]).repeat_interleave(4)
    assert torch.equal(s, expected.expand(3, -1))
    assert torch.equal(h.window_frames()[0, :, 0], torch.arange(20.0, 80.0))
    assert StateHistory(1, 2, window=30, frames=3).offsets == (30, 20, 10)


def test_history_fill_then_push_is_a_per_env_ring():
    h = StateHistory(3, dim=2, window=6, frames=3)  # offsets (6, 4, 2)
    for i in range(10):  # fill the window and move the write position off zero (to 4)
        h.push(torch.full((3, 2), -1.0))
    seg = torch.arange(12.0).reshape(2, 6, 1).expand(2, 6, 2) + torch.tensor([0.0, 100.0])  # oldest first
    h.fill(torch.tensor([0, 2]), seg)
    assert torch.equal(h.window_frames()[[0, 2]], seg)
    assert torch.equal(h.window_frames()[1], torch.full((6, 2), -1.0))
    assert torch.equal(h.sample()[0], torch.tensor([0.0, 100.0, 2.0, 102.0, 4.0, 104.0]))
    for i in range(3):
        h.push(torch.tensor([[50.0 + i, 0.0], [60.0 + i, 0.0], [70.0 + i, 0.0]]))
    w = h.window_frames()[..., 0]
    assert torch.equal(w[0], torch.tensor([3.0, 4.0, 5.0, 50.0, 51.0, 52.0]))
    assert torch.equal(w[1], torch.tensor([-1.0, -1.0, -1.0, 60.0, 61.0, 62.0]))
    assert torch.equal(w[2], torch.tensor([9.0, 10.0, 11.0, 70.0, 71.0, 72.0]))
    assert torch.equal(h.sample()[2, ::2], torch.tensor([9.0, 11.0, 71.0]))  # 6, 4, 2 steps back


def test_history_fill_constant_and_masks():
    h = StateHistory(4, dim=3, window=6, frames=3)
    for i in range(7):
        h.push(torch.full((4, 3), float(i)))
    x = torch.tensor([[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]])
    h.fill_constant(torch.tensor([False, True, False, True]), x)
    s = h.sample().reshape(4, 3, 3)
    assert torch.equal(s[1], x[0].expand(3, 3)) and torch.equal(s[3], x[1].expand(3, 3))
    assert torch.equal(s[0, :, 0], torch.tensor([1.0, 3.0, 5.0]))  # untouched: frames 1..6 held
    h.fill_constant([], torch.zeros(0, 3))  # no-op
    with pytest.raises(ValueError):
        h.push(torch.zeros(3, 3))
    with pytest.raises(ValueError):
        h.fill([0], torch.zeros(1, 5, 3))


def test_history_feeds_the_encoder():
    enc = _encoder(**SMALL)
    h = StateHistory(5)
    h.fill_constant(torch.arange(5), torch.randn(5, PROPRIO_DIM))
    for _ in range(13):
        h.push(torch.randn(5, PROPRIO_DIM))
    obs = _with(_obs(5, enc.config), "memory", h.sample())
    assert obs["memory"].shape == (5, observation_sizes(enc.config)["memory"])
    assert enc(obs)["arm"].shape == (5, 64)


def test_reads_an_observation_mapping():
    from hetskills_runtime.env.observation import Observation

    enc = _encoder(**SMALL)
    obs = _obs(2, enc.config)
    z = enc(Observation(obs))
    assert Observation(obs).sizes() == {k: observation_sizes(enc.config)[k] for k in Observation(obs)}
    assert all(torch.equal(z[p], enc(obs)[p]) for p in z)


def test_the_shortcut_last_layer_gives_the_full_transformers_state_token():
    from skill_library.text_to_motion.encoder import _PartTransformer

    torch.manual_seed(0)
    part = _PartTransformer(TextToMotionEncoderConfig(token_dim=32, heads=4, feedforward=64, layers=2)).eval()
    state, text, history = torch.randn(5, 289 + 69), torch.randn(5, 384), torch.randn(5, 6, 289)
    tokens = torch.cat([part.state_proj(state)[:, None], part.text_proj(text)[:, None], part.history_proj(history)], 1) + part.position
    full = part.head(part.out_norm(part.transformer(tokens)[:, 0]))
    torch.testing.assert_close(part(state, text, history), full, atol=1e-5, rtol=1e-5)


def test_the_residual_ablation_reads_the_training_mean_future_when_a_rollout_has_none():
    enc = _encoder(**SMALL, residual_future=True)
    cfg = enc.config
    obs = _obs(4, cfg)
    future = torch.randn(64, cfg.future_dim) * 3 + 1
    enc.update_normalizers({**_obs(64, cfg, seed=1), "privileged": future})
    with torch.no_grad():
        without = enc(obs)  # a text-to-motion rollout: no reference future
        at_mean = enc(_with(obs, "privileged", enc.future_norm.mean.expand(4, -1)))
        moved = enc(_with(obs, "privileged", future[:4]))
    for p in enc.part_names:
        torch.testing.assert_close(without[p], at_mean[p])
    assert not torch.allclose(without["arm"], moved["arm"])


def test_preceding_frames_queries_the_window_before_each_start_oldest_first_clamped_at_zero():
    from skill_library.text_to_motion.history import preceding_frames

    clips, times = preceding_frames(torch.tensor([3, 5]), torch.tensor([1.0, 0.05]), window=3, dt=0.1)
    assert clips.tolist() == [3, 3, 3, 5, 5, 5]
    torch.testing.assert_close(times, torch.tensor([0.7, 0.8, 0.9, 0.0, 0.0, 0.0], dtype=torch.float64))
