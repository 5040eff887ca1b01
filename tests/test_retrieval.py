"""The text-motion retrieval evaluator: HumanML3D batch metrics, motion features, the model, the shipped weights."""

from __future__ import annotations

import math

import pytest
import torch
import torch.nn.functional as F

from skill_library.text_to_motion.retrieval import (
    EVALUATOR_DIR,
    FEATURE_DIM,
    FEATURE_FPS,
    EvaluatorMissingError,
    RetrievalConfig,
    RetrievalModel,
    load_evaluator,
    motion_features,
    retrieval_metrics,
    retrieval_metrics_repeated,
    save_evaluator,
)


def _one_hot(n: int) -> torch.Tensor:
    return torch.eye(n)


# --- metrics -----------------------------------------------------------------------------------------
def test_identity_similarity_is_perfect():
    e = _one_hot(32)
    m = retrieval_metrics(e, e)
    assert m["R@1"] == m["R@2"] == m["R@3"] == m["R@5"] == 1.0
    assert m["MedR"] == 1.0 and m["MedR_pooled"] == 1.0
    assert (m["num_batches"], m["dropped"], m["num_pairs"]) == (1, 0, 32)


def _circulant_texts(n: int = 32) -> torch.Tensor:
    """Texts t_k with t_k[j] = v[(j - k) mod n], v decreasing: for the one-hot motion e_i the texts rank
    i, i-1, i-2, ... (mod n) at ranks 1, 2, 3, ... (all texts have the same norm)."""
    v = 1.0 - torch.arange(n, dtype=torch.float64) / (2 * n)
    j = torch.arange(n)
    return torch.stack([v[(j - k) % n] for k in range(n)])


@pytest.mark.parametrize("shift", [0, 1, 2, 4, 31])
def test_a_known_shift_gives_the_expected_rank(shift):
    n = 32
    texts = _circulant_texts(n)
    truth = (torch.arange(n) - shift) % n  # motion i's true text is text i - shift: rank shift + 1
    m = retrieval_metrics(torch.eye(n, dtype=torch.float64), texts[truth], seed=7)
    rank = shift + 1
    assert m["MedR"] == rank and m["mean_rank"] == rank
    assert [m[f"R@{k}"] for k in (1, 2, 3, 5)] == [float(rank <= k) for k in (1, 2, 3, 5)]


def test_reversed_assignment_gives_the_expected_ranks():
    n = 32
    truth = torch.arange(n).flip(0)  # motion i's true text is text 31 - i: rank ((2i + 1) mod 32) + 1
    m = retrieval_metrics(torch.eye(n, dtype=torch.float64), _circulant_texts(n)[truth])
    ranks = torch.tensor([(2 * i + 1) % n + 1 for i in range(n)], dtype=torch.float64)  # 2, 4, ..., 32, each twice
    assert sorted(ranks.tolist()) == sorted([2.0 * r for r in range(1, 17)] * 2)
    assert (m["R@1"], m["R@2"], m["R@3"], m["R@5"]) == (0.0, 2 / 32, 2 / 32, 4 / 32)
    assert m["MedR"] == 17.0 and m["mean_rank"] == pytest.approx(float(ranks.mean()))


def test_reversed_texts_rank_last_and_ties_count_against():
    # Texts are the negated motions: the true text is the least similar of the 32 -> rank 32 each.
    e = F.normalize(torch.randn(32, 8, generator=torch.Generator().manual_seed(1)), dim=-1)
    m = retrieval_metrics(e, -e)
    assert m["R@5"] == 0.0 and m["MedR"] == 32.0
    # A constant model (every similarity tied) must not score perfectly: ties rank the match last.
    c = torch.ones(32, 4)
    assert retrieval_metrics(c, c)["R@1"] == 0.0 and retrieval_metrics(c, c)["MedR"] == 32.0


def test_batches_of_32_and_the_last_incomplete_one_dropped():
    e = _one_hot(64)
    m = retrieval_metrics(e, e)
    assert (m["num_batches"], m["dropped"]) == (2, 0)
    m = retrieval_metrics(torch.eye(84), torch.eye(84))
    assert (m["num_batches"], m["dropped"], m["batch_size"]) == (2, 20, 32)
    with pytest.raises(ValueError, match="fewer than one batch"):
        retrieval_metrics(torch.eye(20), torch.eye(20))


def test_only_the_32_texts_of_a_batch_compete():
    # 64 pairs, where every motion's nearest text overall is its own, but a different "distractor" text
    # of the other half also scores high: shuffling decides the batches, metrics are deterministic per seed.
    g = torch.Generator().manual_seed(0)
    motions = F.normalize(torch.randn(64, 16, generator=g), dim=-1)
    texts = F.normalize(motions + 0.8 * torch.randn(64, 16, generator=g), dim=-1)
    a, b = retrieval_metrics(motions, texts, seed=3), retrieval_metrics(motions, texts, seed=3)
    assert a == b
    # the same as doing the protocol by hand
    perm = torch.randperm(64, generator=torch.Generator().manual_seed(3))
    ranks = []
    for half in (perm[:32], perm[32:]):
        sim = F.normalize(motions[half].double(), dim=-1) @ F.normalize(texts[half].double(), dim=-1).T
        ranks.append((sim >= sim.diagonal()[:, None]).sum(1))
    r = torch.cat(ranks).double()
    assert a["R@1"] == pytest.approx(float((r <= 1).double().mean()))
    assert a["R@3"] == pytest.approx(float((r <= 3).double().mean()))
    medians = [float(torch.quantile(x.double(), 0.5)) for x in ranks]
    assert a["MedR"] == pytest.approx(sum(medians) / 2)
    with_ranks = retrieval_metrics(motions, texts, seed=3, return_ranks=True)
    assert with_ranks["pairs"] == perm.tolist() and with_ranks["ranks"] == r.long().tolist()
    rep = retrieval_metrics_repeated(motions, texts, repeats=4)
    assert rep["repeats"] == 4 and 0.0 <= rep["R@1"]["mean"] <= 1.0


# --- features ----------------------------------------------------------------------------------------
def _synthetic_motion(frames: int = 91, seed: int = 0) -> torch.Tensor:
    """A plausible (T, 24, 3) body-position track: a walking root that turns, bodies around it."""
    g = torch.Generator().manual_seed(seed)
    t = torch.arange(frames, dtype=torch.float64) / 30.0
    yaw = 0.4 * t + 0.3
    root = torch.stack((torch.cumsum(torch.cos(yaw), 0) / 30.0, torch.cumsum(torch.sin(yaw), 0) / 30.0,
                        0.9 + 0.02 * torch.sin(6 * t)), -1)
    offsets = torch.randn(24, 3, generator=g, dtype=torch.float64) * 0.3
    offsets[0] = 0.0
    offsets[1] = torch.tensor([0.0, 0.1, -0.1], dtype=torch.float64)   # L_Hip: left (+y) of a +x-facing body
    offsets[5] = torch.tensor([0.0, -0.1, -0.1], dtype=torch.float64)  # R_Hip
    offsets[15] = torch.tensor([0.0, 0.2, 0.4], dtype=torch.float64)   # L_Shoulder
    offsets[20] = torch.tensor([0.0, -0.2, 0.4], dtype=torch.float64)  # R_Shoulder
    wiggle = 0.05 * torch.sin(5 * t)[:, None, None] * torch.randn(1, 24, 3, generator=g, dtype=torch.float64)
    local = offsets[None] + wiggle
    c, s = torch.cos(yaw)[:, None], torch.sin(yaw)[:, None]
    world = torch.stack((c * local[..., 0] - s * local[..., 1], s * local[..., 0] + c * local[..., 1], local[..., 2]), -1)
    return (world + root[:, None]).float()


def test_features_shape_and_rate():
    motion = _synthetic_motion(91)  # 3 s at 30 fps
    f = motion_features(motion, 30.0)
    assert f.shape == (int(3 * FEATURE_FPS) + 1, FEATURE_DIM) and f.dtype == torch.float32
    assert torch.isfinite(f).all()
    assert f[0, :2].abs().max() < 1e-6  # the root starts at the origin of the canonical frame
    assert f[0, 6:8].tolist() == pytest.approx([1.0, 0.0], abs=1e-6)  # relative heading 0 at t = 0
    assert motion_features(motion[:1], 30.0).shape == (1, FEATURE_DIM)  # a single frame works


@pytest.mark.parametrize("yaw", [0.7, -2.5, math.pi])
def test_features_invariant_to_translation_and_yaw(yaw):
    motion = _synthetic_motion().double()
    c, s = math.cos(yaw), math.sin(yaw)
    rot = torch.tensor([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]], dtype=torch.float64)
    moved = motion @ rot.T + torch.tensor([3.5, -12.0, 0.0], dtype=torch.float64)
    # Exact up to rounding: float64 positions (the features are computed in float64 inside).
    a, b = motion_features(motion, 30.0), motion_features(moved, 30.0)
    assert (a - b).abs().max() < 1e-5
    # float32 positions 12 m away carry ~1e-6 m of rounding, which velocities (x 20 fps) amplify.
    a32, b32 = motion_features(motion.float(), 30.0), motion_features(moved.float(), 30.0)
    assert (a32 - b32).abs().max() < 1e-3


def test_features_see_the_turn_direction():
    motion = _synthetic_motion()
    f = motion_features(motion, 30.0)
    assert f[-1, 1] > 0.1 and f[:, 8].mean() == pytest.approx(0.4, abs=0.05)  # turning left: +y, yaw rate 0.4 rad/s
    mirrored = motion.clone()
    mirrored[..., 1] *= -1
    mirrored = mirrored[:, [0, 5, 6, 7, 8, 1, 2, 3, 4, *range(9, 14), *range(19, 24), *range(14, 19)]]  # swap sides
    g = motion_features(mirrored, 30.0)
    assert g[-1, 1] < -0.1 and g[:, 8].mean() == pytest.approx(-0.4, abs=0.05)


# --- model -------------------------------------------------------------------------------------------
def _tiny() -> RetrievalModel:
    torch.manual_seed(0)
    return RetrievalModel(RetrievalConfig(d_model=32, num_layers=1, num_heads=2, ff_dim=64, text_hidden=32, embed_dim=16)).eval()


def test_model_encodes_variable_length_motions():
    model = _tiny()
    feats = [motion_features(_synthetic_motion(n, seed=n), 30.0) for n in (61, 181, 270)]
    with torch.no_grad():
        emb = model.encode_motion(feats)
        alone = model.encode_motion(feats[:1])
        text = model.encode_text(torch.randn(3, 384))
    assert emb.shape == (3, 16) and text.shape == (3, 16)
    assert torch.allclose(emb.norm(dim=-1), torch.ones(3), atol=1e-5)
    assert torch.allclose(text.norm(dim=-1), torch.ones(3), atol=1e-5)
    assert torch.allclose(emb[0], alone[0], atol=1e-5)  # padding does not change a short motion's embedding
    odd = model.encode_motion([feats[0][:7]])  # an odd number of frames (patch of 2)
    assert odd.shape == (1, 16) and torch.isfinite(odd).all()
    loss = model.train().contrastive_loss(model.encode_motion(feats), model.encode_text(torch.randn(3, 384)))
    loss.backward()
    assert torch.isfinite(loss) and model.motion_in.weight.grad is not None


def test_save_and_load_round_trip(tmp_path):
    model = _tiny()
    save_evaluator(tmp_path, model, {"name": "test"})
    loaded = load_evaluator(tmp_path)
    feats = [motion_features(_synthetic_motion(), 30.0)]
    with torch.no_grad():
        assert torch.allclose(loaded.encode_motion(feats), model.encode_motion(feats), atol=1e-6)
    assert loaded.manifest["config"]["embed_dim"] == 16
    (tmp_path / "retrieval.safetensors").write_bytes(b"junk")
    with pytest.raises(ValueError, match="sha256"):
        load_evaluator(tmp_path)
    with pytest.raises(EvaluatorMissingError):
        load_evaluator(tmp_path / "nowhere")


@pytest.mark.skipif(not (EVALUATOR_DIR / "retrieval.safetensors").is_file(), reason="no shipped evaluator")
def test_shipped_evaluator_loads_and_embeds():
    model = load_evaluator()
    assert model.manifest["text_encoder"]["weights_sha256"].startswith("53aa5117")
    assert "ground_truth_test" in model.manifest["metrics"]
    with torch.no_grad():
        m = model.encode_body_pos([_synthetic_motion(91), _synthetic_motion(200, seed=2)], 30.0)
        t = model.encode_text(F.normalize(torch.randn(2, 384), dim=-1))
    assert m.shape == t.shape == (2, model.config.embed_dim)
    assert torch.isfinite(m).all() and torch.allclose(m.norm(dim=-1), torch.ones(2), atol=1e-5)
