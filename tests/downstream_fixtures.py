"""Stand-ins for the stage-4 tests: a tiny untrained text-to-motion prior and fake text embeddings."""

import torch

from skill_library.text_to_motion.encoder import TextToMotionEncoder, TextToMotionEncoderConfig

TEXT_DIM = 8
TINY_T2M = dict(token_dim=16, heads=2, feedforward=16, layers=1, text_dim=TEXT_DIM, history_frames=3, history_window=6)


def tiny_prior() -> TextToMotionEncoder:
    torch.manual_seed(0)
    return TextToMotionEncoder(TextToMotionEncoderConfig(**TINY_T2M))


def fake_encode(sentences):
    """Deterministic unit vectors per sentence (stands for the frozen text encoder)."""
    out = []
    for s in sentences:
        v = torch.randn(TEXT_DIM, generator=torch.Generator().manual_seed(sum(map(ord, s))))
        out.append(v / v.norm())
    return torch.stack(out)
