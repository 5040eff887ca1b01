"""Rendering library clips (``hetskills data render``), optionally beside their source skeleton."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from ..character.rotations import quat_rotate
from .clip import MotionClip
from .library import Manifest
from .quality import RECORD_DIR

COMPARE_DISTANCE = 1.0  # metres between the humanoid and the source skeleton


def _side_offset(clip: MotionClip) -> np.ndarray:
    """A horizontal offset to the humanoid's left at the first frame."""
    left = quat_rotate(torch.from_numpy(clip.local_rot[0, 0]).double(), torch.tensor([0.0, 1.0, 0.0], dtype=torch.float64)).numpy()
    left[2] = 0.0
    norm = np.linalg.norm(left)
    return COMPARE_DISTANCE * (left / norm if norm > 1e-6 else np.array([0.0, 1.0, 0.0]))


def _drop_static_roots(positions: np.ndarray, parents: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Removes joints that never move but have children (e.g. Bandai Namco's ``joint_Root``
    pinned at the origin), which would draw a bone across the scene."""
    static = positions.std(axis=0).max(axis=-1) < 1e-6
    has_children = np.isin(np.arange(len(parents)), parents)
    keep = ~(static & has_children)
    index = -np.ones(len(parents), dtype=int)
    index[keep] = np.arange(keep.sum())
    new_parents = np.array([index[p] if p >= 0 and keep[p] else -1 for p in parents[keep]])
    return positions[:, keep], new_parents


def render_library_clip(library: Path, clip_id: str, out: Path, *, compare: bool = False, width: int = 640, height: int = 480) -> Path:
    from ..record.video import RenderOptions, SkeletonOverlay, render_clip

    manifest = Manifest.read(library)
    entry = manifest.entry(clip_id)
    clip = MotionClip.load(library / entry.file)
    overlays = offset = None
    if compare:
        record_path = library / RECORD_DIR / f"{entry.id}.npz"
        if not record_path.is_file():
            raise FileNotFoundError(f"{record_path}: clip '{clip_id}' has no source skeleton to compare (it was not retargeted)")
        with np.load(record_path) as rec:
            src_pos, parents, src_fps = rec["source_positions"], rec["source_parents"], float(rec["fps"])
        src_pos, parents = _drop_static_roots(src_pos, parents)
        offset = _side_offset(clip)
        frames = np.clip(np.round(np.arange(clip.num_frames) / clip.fps * src_fps).astype(int), 0, len(src_pos) - 1)
        overlays = [[SkeletonOverlay(src_pos[f] + offset, parents, radius=0.025)] for f in frames]
    options = RenderOptions(width=width, height=height, fps=clip.fps)
    return render_clip(clip, out, options, overlays_per_frame=overlays, side_by_side_offset=offset)
