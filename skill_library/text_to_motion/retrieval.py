"""Text-motion retrieval evaluator of the text-to-motion skill (our stand-in for TMR).

The paper scores the semantic alignment of generated motion with the HumanML3D retrieval protocol
(Guo et al. 2022) in the embedding space of a pretrained TMR model (Petrovich et al. 2023). TMR's
weights cannot be fetched here, so this module defines a small TMR-style dual encoder that is
trained on this repository's own motion library (``python -m training.stages.retrieval``) and
shipped in ``skill_library/text_to_motion/evaluator/``. Its scores are therefore *not* comparable
with published TMR numbers; compare methods only under the same evaluator (same manifest
``weights_sha256``).

Pieces:

* :func:`motion_features` -- body positions (T, 24, 3), Z up, any fps -> (T', FEATURE_DIM) per-frame
  features at :data:`FEATURE_FPS`, invariant to a translation and a yaw rotation of the whole motion.
  Works on reference clips and simulated rollouts alike (the same 24 bodies, ``BODY_NAMES`` order).
* :class:`RetrievalModel` -- a Transformer motion encoder (masked mean pooling, any length) and an
  MLP over the frozen 384-d all-MiniLM-L6-v2 sentence embeddings, both into a unit-norm shared space.
* :func:`retrieval_metrics` -- R@1/2/3/5 and MedR with the HumanML3D batch protocol (32 candidates).
* :func:`load_evaluator` -- the shipped weights and manifest.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import torch
import torch.nn.functional as F
from torch import nn

from hetskills_runtime.character.skeleton import BODY_NAMES, body_index

from .text_encoder import ALL_MINILM_L6_V2_SHA256, EMBEDDING_DIM, MODEL_NAME

__all__ = [
    "EVALUATOR_DIR",
    "FEATURE_DIM",
    "FEATURE_FPS",
    "FEATURE_LAYOUT",
    "T2M_MAX_DURATION",
    "T2M_MIN_DURATION",
    "EvaluatorMissingError",
    "RetrievalConfig",
    "RetrievalModel",
    "load_evaluator",
    "motion_features",
    "retrieval_metrics",
    "retrieval_metrics_repeated",
    "save_evaluator",
    "t2m_entries",
]

EVALUATOR_DIR = Path(__file__).resolve().parent / "evaluator"
EVALUATOR_STEM = "retrieval"
EVALUATOR_FORMAT = "hetskills-retrieval-evaluator/1"
# The paper's text-to-motion clip set: clips with a caption lasting 2 s to 9 s.
T2M_MIN_DURATION = 2.0
T2M_MAX_DURATION = 9.0

FEATURE_FPS = 20.0
NUM_BODIES = len(BODY_NAMES)  # 24, body 0 is the pelvis (root)
_L_HIP, _R_HIP = body_index("L_Hip"), body_index("R_Hip")
_L_SHOULDER, _R_SHOULDER = body_index("L_Shoulder"), body_index("R_Shoulder")
# Per-frame feature layout: name -> width, in order.
FEATURE_LAYOUT: tuple[tuple[str, int], ...] = (
    ("root_pos", 3),        # root x, y, z in the first-frame heading frame (xy = 0 at t = 0)
    ("root_vel", 3),        # root velocity in the first-frame heading frame (m/s)
    ("heading", 2),         # cos, sin of the heading relative to the first frame's
    ("yaw_rate", 1),        # heading rate (rad/s)
    ("local_pos", 3 * (NUM_BODIES - 1)),  # bodies 1..23: xy relative to the root in the current heading frame, z = height
    ("local_vel", 3 * (NUM_BODIES - 1)),  # time derivative of local_pos (m/s)
)
FEATURE_DIM = sum(w for _, w in FEATURE_LAYOUT)  # 147


class EvaluatorMissingError(FileNotFoundError):
    """No trained evaluator at the folder asked for."""


# --- clip selection ----------------------------------------------------------------------------------
def t2m_entries(manifest, split: str | None = None) -> list:
    """Library entries of the text-to-motion set: captioned, 2 s <= duration <= 9 s (optionally one split)."""
    return [e for e in manifest.clips if e.captions and T2M_MIN_DURATION <= e.duration <= T2M_MAX_DURATION
            and (split is None or e.split == split)]


# --- features ----------------------------------------------------------------------------------------
def resample(x: torch.Tensor, fps: float, target_fps: float = FEATURE_FPS) -> torch.Tensor:
    """Linear resampling along dim 0 from ``fps`` to ``target_fps`` (frames at k / target_fps, k = 0..)."""
    if x.shape[0] < 1:
        raise ValueError("resample: no frames")
    if abs(fps - target_fps) < 1e-9 or x.shape[0] == 1:
        return x
    duration = (x.shape[0] - 1) / fps
    n = int(math.floor(duration * target_fps + 1e-6)) + 1
    pos = torch.arange(n, dtype=torch.float64) * (fps / target_fps)
    f0 = pos.floor().long().clamp(max=x.shape[0] - 1)
    f1 = (f0 + 1).clamp(max=x.shape[0] - 1)
    w = (pos - f0.to(torch.float64)).to(x.dtype).reshape((-1,) + (1,) * (x.dim() - 1))
    return x[f0] + (x[f1] - x[f0]) * w


def _headings(body_pos: torch.Tensor) -> torch.Tensor:
    """(T,) yaw of the body's facing direction, from the hip and shoulder lines (Z up, +x at yaw 0)."""
    left = (body_pos[:, _L_HIP] - body_pos[:, _R_HIP]) + (body_pos[:, _L_SHOULDER] - body_pos[:, _R_SHOULDER])
    # forward = left x up = (left_y, -left_x, 0)
    return torch.atan2(-left[:, 0], left[:, 1])


def _rotate_xy(v: torch.Tensor, yaw: torch.Tensor) -> torch.Tensor:
    """Rotate the xy part of ``v`` (..., 3) by ``-yaw`` (broadcast over the leading dims), z kept."""
    c, s = torch.cos(yaw), torch.sin(yaw)
    x, y = v[..., 0], v[..., 1]
    return torch.stack((c * x + s * y, -s * x + c * y, v[..., 2]), -1)


def _time_derivative(x: torch.Tensor, fps: float) -> torch.Tensor:
    if x.shape[0] < 2:
        return torch.zeros_like(x)
    return torch.gradient(x, spacing=1.0 / fps, dim=0)[0]


def motion_features(body_pos: torch.Tensor, fps: float, target_fps: float = FEATURE_FPS) -> torch.Tensor:
    """Per-frame retrieval features of one motion: ``(T, 24, 3)`` world positions (Z up) -> ``(T', 147)``.

    The motion is first resampled linearly to ``target_fps`` (20 fps). The *canonical frame* is the
    root's first-frame heading frame: the root's xy at t = 0 is the origin and the first frame's
    heading (facing direction from the hip and shoulder lines) is +x; heights are kept. Each frame
    (see :data:`FEATURE_LAYOUT`) holds the root position and velocity in the canonical frame, the
    heading relative to the first one (cos, sin) and its rate, and the 23 other bodies relative to
    the root in the frame's own heading frame (xy offsets, absolute height) with their velocities.
    Velocities are central differences (one-sided at the ends). All of it is invariant to a
    translation and a yaw rotation of the whole motion. Float64 inside, float32 out.
    """
    if body_pos.dim() != 3 or body_pos.shape[1:] != (NUM_BODIES, 3):
        raise ValueError(f"motion_features: body_pos must be (T, {NUM_BODIES}, 3), got {tuple(body_pos.shape)}")
    x = resample(body_pos.detach().to("cpu", torch.float64), float(fps), target_fps)
    yaw = _headings(x)
    yaw = yaw[0] + torch.cumsum(torch.cat((yaw.new_zeros(1), torch.remainder(yaw.diff() + math.pi, 2 * math.pi) - math.pi)), 0)
    origin = torch.cat((x[0, 0, :2], x.new_zeros(1)))
    root = _rotate_xy(x[:, 0] - origin, yaw[0])
    rel_yaw = yaw - yaw[0]
    rel = x[:, 1:] - torch.cat((x[:, :1, :2], x.new_zeros(x.shape[0], 1, 1)), -1)  # xy offsets, z = height
    local = _rotate_xy(rel, yaw[:, None])
    feats = torch.cat((
        root,
        _time_derivative(root, target_fps),
        torch.stack((torch.cos(rel_yaw), torch.sin(rel_yaw)), -1),
        _time_derivative(yaw, target_fps)[:, None],
        local.reshape(len(x), -1),
        _time_derivative(local, target_fps).reshape(len(x), -1),
    ), -1)
    return feats.to(torch.float32)


# --- model -------------------------------------------------------------------------------------------
@dataclass
class RetrievalConfig:
    feature_dim: int = FEATURE_DIM
    feature_fps: float = FEATURE_FPS
    frame_patch: int = 2  # consecutive frames per Transformer token (2: 10 tokens/s)
    d_model: int = 128
    num_layers: int = 3
    num_heads: int = 4
    ff_dim: int = 256
    dropout: float = 0.1
    text_dim: int = EMBEDDING_DIM
    text_hidden: int = 256
    embed_dim: int = 256
    temperature: float = 0.07  # initial (or fixed) softmax temperature of the contrastive loss
    learn_temperature: bool = True


def _sinusoid(n: int, d: int) -> torch.Tensor:
    pos = torch.arange(n, dtype=torch.float32)[:, None]
    freq = torch.exp(torch.arange(0, d, 2, dtype=torch.float32) * (-math.log(10000.0) / d))
    pe = torch.zeros(n, d)
    pe[:, 0::2] = torch.sin(pos * freq)
    pe[:, 1::2] = torch.cos(pos * freq[: d // 2])
    return pe


class RetrievalModel(nn.Module):
    """TMR-style dual encoder: motion features and frozen sentence embeddings -> unit-norm ``embed_dim``.

    Motion: per-frame standardisation (``feature_mean``/``feature_std`` buffers, from the training
    set; padding frames set to 0), ``frame_patch`` consecutive frames concatenated into one token
    by a linear input layer, sinusoidal time encoding, a pre-norm Transformer encoder with a
    padding mask, masked mean pooling over the frames, LayerNorm + linear head. Text: a 2-layer MLP
    over the 384-d all-MiniLM-L6-v2 embedding. ``logit_scale`` is log(1 / temperature).
    """

    def __init__(self, config: RetrievalConfig | None = None):
        super().__init__()
        self.config = cfg = config or RetrievalConfig()
        self.register_buffer("feature_mean", torch.zeros(cfg.feature_dim))
        self.register_buffer("feature_std", torch.ones(cfg.feature_dim))
        self.motion_in = nn.Linear(cfg.feature_dim * cfg.frame_patch, cfg.d_model)
        layer = nn.TransformerEncoderLayer(cfg.d_model, cfg.num_heads, cfg.ff_dim, cfg.dropout, activation="gelu",
                                           batch_first=True, norm_first=True)
        self.motion_encoder = nn.TransformerEncoder(layer, cfg.num_layers, enable_nested_tensor=False)
        self.motion_out = nn.Sequential(nn.LayerNorm(cfg.d_model), nn.Linear(cfg.d_model, cfg.embed_dim))
        self.text_proj = nn.Sequential(nn.Linear(cfg.text_dim, cfg.text_hidden), nn.GELU(), nn.Dropout(cfg.dropout),
                                       nn.Linear(cfg.text_hidden, cfg.embed_dim))
        scale = torch.tensor(math.log(1.0 / cfg.temperature))
        if cfg.learn_temperature:
            self.logit_scale = nn.Parameter(scale)
        else:
            self.register_buffer("logit_scale", scale)

    def set_feature_stats(self, frames: torch.Tensor) -> None:
        """Standardisation from a (N, feature_dim) stack of training frames."""
        self.feature_mean.copy_(frames.mean(0))
        self.feature_std.copy_(frames.std(0).clamp_min(1e-3))

    def encode_motion(self, features: Sequence[torch.Tensor]) -> torch.Tensor:
        """(N, embed_dim) unit rows from N feature tensors (T_i, feature_dim) of any lengths."""
        if not len(features):
            return torch.zeros((0, self.config.embed_dim))
        lengths = torch.tensor([f.shape[0] for f in features])
        if (lengths < 1).any():
            raise ValueError("encode_motion: a motion has no frames")
        dev, p = self.feature_mean.device, self.config.frame_patch
        x = nn.utils.rnn.pad_sequence([f.to(dev, torch.float32) for f in features], batch_first=True)
        x = F.pad(x, (0, 0, 0, (-x.shape[1]) % p))
        frames = torch.arange(x.shape[1], device=dev)[None] < lengths.to(dev)[:, None]  # (N, T)
        x = ((x - self.feature_mean) / self.feature_std) * frames.unsqueeze(-1)  # padding frames read 0
        n, t = x.shape[0], x.shape[1] // p
        valid = frames.reshape(n, t, p).any(-1)  # a token is valid if any of its frames is
        h = self.motion_in(x.reshape(n, t, p * x.shape[-1]))
        h = h + _sinusoid(t, self.config.d_model).to(dev)
        h = self.motion_encoder(h, src_key_padding_mask=~valid)
        w = valid.to(h.dtype).unsqueeze(-1)
        pooled = (h * w).sum(1) / w.sum(1)
        return F.normalize(self.motion_out(pooled), dim=-1)

    def encode_text(self, embeddings: torch.Tensor) -> torch.Tensor:
        """(N, embed_dim) unit rows from (N, 384) frozen sentence embeddings."""
        return F.normalize(self.text_proj(embeddings.to(self.feature_mean.device, torch.float32)), dim=-1)

    def encode_body_pos(self, motions: Sequence[torch.Tensor], fps: float | Sequence[float]) -> torch.Tensor:
        """Convenience: (T_i, 24, 3) world positions (one fps or one per motion) -> (N, embed_dim)."""
        rates = [fps] * len(motions) if isinstance(fps, (int, float)) else list(fps)
        return self.encode_motion([motion_features(m, r, self.config.feature_fps) for m, r in zip(motions, rates)])

    def contrastive_loss(self, motion_emb: torch.Tensor, text_emb: torch.Tensor,
                         same: torch.Tensor | None = None) -> torch.Tensor:
        """Symmetric InfoNCE over a batch of matched pairs (row i <-> column i).

        ``same`` (B, B) bool marks off-diagonal pairs that are not negatives (near-identical
        captions, TMR's filtering); they are removed from both softmaxes.
        """
        logits = motion_emb @ text_emb.T * self.logit_scale.clamp(max=math.log(100.0)).exp()
        if same is not None:
            eye = torch.eye(len(logits), dtype=torch.bool, device=logits.device)
            logits = logits.masked_fill(same & ~eye, float("-inf"))
        target = torch.arange(len(logits), device=logits.device)
        return 0.5 * (F.cross_entropy(logits, target) + F.cross_entropy(logits.T, target))


# --- metrics -----------------------------------------------------------------------------------------
METRIC_KEYS = ("R@1", "R@2", "R@3", "R@5", "MedR")


def retrieval_metrics(motion_emb: torch.Tensor, text_emb: torch.Tensor, batch_size: int = 32, seed: int = 0,
                      return_ranks: bool = False) -> dict[str, Any]:
    """Motion-to-text retrieval with the HumanML3D protocol (Guo et al. 2022).

    Row i of ``motion_emb`` matches row i of ``text_emb``. The pairs are shuffled (``torch``
    generator seeded with ``seed``), cut into batches of ``batch_size`` (the last incomplete
    batch is dropped), and each motion ranks the ``batch_size`` texts of its batch by cosine
    similarity. The rank of the true text is 1 + the number of *other* texts scoring at least as
    high (ties count against the match, so a constant model scores rank ``batch_size``, not 1).
    R@k is the fraction of motions whose true text ranks <= k; ``MedR`` is the median rank of each
    batch (the mean of the two middle ranks), averaged over the batches; ``MedR_pooled`` is the
    median over all used pairs. Deterministic given ``seed``. With ``return_ranks``, ``pairs`` and
    ``ranks`` list the index of each pair used (in batch order) and its rank.
    """
    if motion_emb.shape[0] != text_emb.shape[0]:
        raise ValueError(f"retrieval_metrics: {motion_emb.shape[0]} motions but {text_emb.shape[0]} texts")
    n = motion_emb.shape[0]
    if n < batch_size:
        raise ValueError(f"retrieval_metrics: {n} pairs, fewer than one batch of {batch_size}")
    m = F.normalize(motion_emb.detach().to("cpu", torch.float64), dim=-1)
    t = F.normalize(text_emb.detach().to("cpu", torch.float64), dim=-1)
    perm = torch.randperm(n, generator=torch.Generator().manual_seed(int(seed)))
    num_batches = n // batch_size
    ranks, medians = [], []
    for b in range(num_batches):
        idx = perm[b * batch_size:(b + 1) * batch_size]
        sim = m[idx] @ t[idx].T
        true = sim.diagonal()
        rank = (sim >= true[:, None]).sum(1)  # includes the true text itself
        ranks.append(rank)
        medians.append(float(torch.quantile(rank.double(), 0.5)))
    r = torch.cat(ranks).double()
    out: dict[str, Any] = {f"R@{k}": float((r <= k).double().mean()) for k in (1, 2, 3, 5)}
    out.update(MedR=sum(medians) / num_batches, MedR_pooled=float(torch.quantile(r, 0.5)), mean_rank=float(r.mean()),
               num_pairs=n, num_batches=num_batches, batch_size=batch_size, dropped=n - num_batches * batch_size,
               seed=int(seed))
    if return_ranks:
        out.update(pairs=perm[:num_batches * batch_size].tolist(), ranks=[int(x) for x in r.tolist()])
    return out


def retrieval_metrics_repeated(motion_emb: torch.Tensor, text_emb: torch.Tensor, repeats: int = 20, batch_size: int = 32,
                               seed: int = 0) -> dict[str, Any]:
    """:func:`retrieval_metrics` over seeds ``seed .. seed + repeats - 1``: mean, std and 95% CI half-width
    (1.96 std / sqrt(repeats)) of each of R@1/2/3/5 and MedR, as Guo et al. repeat their evaluation."""
    runs = [retrieval_metrics(motion_emb, text_emb, batch_size, seed + i) for i in range(repeats)]
    out: dict[str, Any] = {}
    for k in METRIC_KEYS + ("MedR_pooled",):
        v = torch.tensor([r[k] for r in runs], dtype=torch.float64)
        std = float(v.std()) if repeats > 1 else 0.0
        out[k] = {"mean": float(v.mean()), "std": std, "ci95": 1.96 * std / math.sqrt(repeats)}
    out.update(repeats=repeats, seeds=[seed, seed + repeats - 1], batch_size=batch_size, num_pairs=runs[0]["num_pairs"],
               pairs_used_per_repeat=runs[0]["num_batches"] * batch_size)
    return out


# --- save / load -------------------------------------------------------------------------------------
def _atomic_write(target: Path, data: bytes) -> None:
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=target.parent, prefix=f".{target.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, 0o644)
        os.replace(tmp, target)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def save_evaluator(folder: str | os.PathLike, model: RetrievalModel, manifest: dict[str, Any]) -> Path:
    """Write ``retrieval.safetensors`` then ``retrieval.json`` (each atomically); returns the weights path."""
    from safetensors.torch import save

    folder = Path(folder)
    weights = save({k: v.detach().to("cpu").contiguous() for k, v in model.state_dict().items()},
                   metadata={"format": EVALUATOR_FORMAT})
    full = {"format": EVALUATOR_FORMAT, **manifest, "config": dataclasses.asdict(model.config),
            "text_encoder": {"model": MODEL_NAME, "weights_sha256": ALL_MINILM_L6_V2_SHA256, "dim": EMBEDDING_DIM},
            "feature": {"fps": model.config.feature_fps, "layout": [list(x) for x in FEATURE_LAYOUT], "bodies": list(BODY_NAMES)},
            "weights_sha256": hashlib.sha256(weights).hexdigest()}
    path = folder / f"{EVALUATOR_STEM}.safetensors"
    _atomic_write(path, weights)
    _atomic_write(folder / f"{EVALUATOR_STEM}.json", (json.dumps(full, indent=1) + "\n").encode())
    return path


def load_evaluator(folder: str | os.PathLike | None = None, text_encoder=None) -> RetrievalModel:
    """The shipped evaluator (eval mode, ``requires_grad`` off), its manifest as ``model.manifest``.

    Checks the weights' SHA-256 against the manifest and the text-encoder fingerprint it was trained
    with against the frozen all-MiniLM-L6-v2 (and against ``text_encoder.model_fingerprint`` if given).
    """
    from safetensors.torch import load

    folder = Path(folder) if folder is not None else EVALUATOR_DIR
    weights_path, manifest_path = folder / f"{EVALUATOR_STEM}.safetensors", folder / f"{EVALUATOR_STEM}.json"
    if not weights_path.is_file() or not manifest_path.is_file():
        raise EvaluatorMissingError(f"no retrieval evaluator in {folder} (expected {weights_path.name} and {manifest_path.name}); "
                                    f"train one with `python -m training.stages.retrieval --out {folder}`")
    manifest = json.loads(manifest_path.read_text())
    if manifest.get("format") != EVALUATOR_FORMAT:
        raise ValueError(f"{manifest_path}: not a retrieval-evaluator manifest ({EVALUATOR_FORMAT})")
    data = weights_path.read_bytes()
    if hashlib.sha256(data).hexdigest() != manifest.get("weights_sha256"):
        raise ValueError(f"{weights_path}: sha256 differs from the manifest's weights_sha256 (damaged or mismatched files)")
    trained_with = manifest.get("text_encoder", {}).get("weights_sha256")
    expected = text_encoder.model_fingerprint if text_encoder is not None else ALL_MINILM_L6_V2_SHA256
    if trained_with != expected:
        raise ValueError(f"the evaluator in {folder} was trained on text embeddings of weights sha256 {str(trained_with)[:16]}..., "
                         f"not the text encoder in use ({expected[:16]}...)")
    known = {f.name for f in dataclasses.fields(RetrievalConfig)}
    model = RetrievalModel(RetrievalConfig(**{k: v for k, v in manifest["config"].items() if k in known}))
    model.load_state_dict(load(data))
    model.eval().requires_grad_(False)
    model.manifest = manifest
    return model
