"""Small on-disk fixtures for program tests: a library of standing clips and an untrained tracking skill."""

from pathlib import Path

import numpy as np

from hetskills_runtime.decoder import DecoderConfig, SharedDecoder
from hetskills_runtime.motion.clip import MotionClip
from hetskills_runtime.motion.library import ClipEntry, Manifest
from hetskills_runtime.sim.model import SimModel
from skill_library.tracking.export import export_tracking
from skill_library.tracking import TrackingEncoder, TrackingEncoderConfig


def write_standing_library(folder: Path, names: list[str], frames: int) -> Path:
    """A library folder whose clips ``names`` all stand still (identity pose at standing height) at 30 fps."""
    (folder / "clips").mkdir(parents=True)
    rot = np.zeros((frames, 24, 4), np.float32)
    rot[..., 0] = 1
    pos = np.zeros((frames, 3), np.float32)
    pos[:, 2] = SimModel().standing_height
    entries = []
    for name in names:
        MotionClip(30.0, pos, rot, name).save(folder / "clips" / f"{name}.npz")
        entries.append(ClipEntry(id=name, file=f"clips/{name}.npz", source="t", dataset="t", duration=(frames - 1) / 30.0,
                                 num_frames=frames, fps=30.0))
    Manifest(clips=entries).write(folder)
    return folder


def export_untrained_tracking(folder: Path, seed: int | None = None) -> Path:
    """A tracking skill and shared decoder with small, freshly initialised networks (seeded when ``seed`` is given)."""
    if seed is not None:
        import torch

        torch.manual_seed(seed)
    export_tracking(folder, TrackingEncoder(TrackingEncoderConfig(hidden=[32])),
                    SharedDecoder(DecoderConfig(state_hidden=[32], controller_hidden=[32])), {"data": {}, "training": {}})
    return folder


def export_untrained_t2m(folder: Path, seed: int | None = None) -> Path:
    """``export_untrained_tracking`` plus a tiny, freshly initialised text-to-motion skill over the same decoder."""
    from hetskills_runtime.skills import load_decoder, save_module
    from skill_library.text_to_motion.encoder import TextToMotionEncoder, TextToMotionEncoderConfig

    skills = export_untrained_tracking(folder, seed=seed)
    _, decoder_manifest = load_decoder(skills)
    config = TextToMotionEncoderConfig(token_dim=16, heads=2, feedforward=16, layers=1)
    save_module(skills / "text_to_motion", TextToMotionEncoder(config),
                {"name": "text_to_motion", "kind": "skill", "condition": "text_to_motion", "config": config.to_dict(),
                 "decoder_fingerprint": decoder_manifest["fingerprint"]})
    return skills
