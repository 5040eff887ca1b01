"""A motion library: a folder of clips plus ``manifest.json``, loaded into stacked arrays.

Layout::

    LIBRARY/
      manifest.json          {"format_version", "fps", "clips": [ClipEntry, ...], "skipped": [...]}
      clips/<id>.npz         MotionClip files

``MotionLibrary.state(clip_ids, times)`` answers batched queries with linear interpolation
for positions/velocities/hinges and slerp for rotations, clamping times to each clip.
"""

from __future__ import annotations

import difflib
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Literal, get_args

import numpy as np
import torch
from pydantic import BaseModel, ConfigDict, Field

from ..character import rotations as R
from ..character.kinematics import local_rot_to_hinges
from .clip import MotionClip, derive

MANIFEST_NAME = "manifest.json"
Split = Literal["train", "test"]
SPLITS: tuple[str, ...] = get_args(Split)
LIBRARY_FORMAT_VERSION = 1


class ClipEntry(BaseModel):
    model_config = ConfigDict(extra="forbid")

    id: str
    file: str = Field(description="clip file, relative to the library folder")
    source: str = Field(description="source file the clip was imported from")
    dataset: str
    captions: list[str] = Field(default_factory=list)
    caption_spans: list[list[float]] = Field(default_factory=list, description="[start, end] seconds per caption, when known")
    tags: dict[str, str] = Field(default_factory=dict)
    split: Split = "train"
    duration: float
    num_frames: int
    fps: float
    take: str | None = Field(None, description="id of the long take this clip is a segment of (None: a whole source file)")
    take_start: float = Field(0.0, description="where the segment starts in its take (s)")
    scene: list[dict] = Field(
        default_factory=list,
        description="scene objects the clip was captured with (sim.scene object dicts, world frame), e.g. the chair of a sitting clip",
    )


class SkippedFile(BaseModel):
    source: str
    reason: str


class Manifest(BaseModel):
    model_config = ConfigDict(extra="forbid")

    format_version: int = LIBRARY_FORMAT_VERSION
    fps: float = 30.0
    clips: list[ClipEntry] = Field(default_factory=list)
    skipped: list[SkippedFile] = Field(default_factory=list)

    @classmethod
    def read(cls, folder: str | Path) -> "Manifest":
        path = Path(folder) / MANIFEST_NAME
        if not path.is_file():
            raise FileNotFoundError(f"{path}: no motion library here (run `hetskills data build`)")
        try:
            return cls.model_validate_json(path.read_text())
        except ValueError as exc:
            raise ValueError(f"{path}: not a valid library manifest: {exc}") from exc

    def write(self, folder: str | Path) -> None:
        path = Path(folder) / MANIFEST_NAME
        tmp = path.with_suffix(".json.tmp")
        tmp.write_text(json.dumps(self.model_dump(), indent=1))
        tmp.replace(path)

    def similar_ids(self, clip_id: str, n: int = 5) -> list[str]:
        """Up to ``n`` clip ids closest to ``clip_id`` (difflib's similarity ratio, best first), for hints."""
        return difflib.get_close_matches(clip_id, [e.id for e in self.clips], n=n)

    def entry(self, clip_id: str) -> ClipEntry:
        for e in self.clips:
            if e.id == clip_id:
                return e
        close = self.similar_ids(clip_id)
        hint = f"; similar ids: {', '.join(close)}" if close else ""
        raise KeyError(f"unknown clip id '{clip_id}' ({len(self.clips)} clips in the library{hint})")


@dataclass
class MotionState:
    """A batch of reference states (B = number of queries), torch tensors."""

    root_pos: torch.Tensor  # (B, 3)
    root_rot: torch.Tensor  # (B, 4)
    body_pos: torch.Tensor  # (B, 24, 3)
    body_rot: torch.Tensor  # (B, 24, 4)
    body_vel: torch.Tensor  # (B, 24, 3)
    body_angvel: torch.Tensor  # (B, 24, 3)
    local_rot: torch.Tensor  # (B, 24, 4)
    hinge_pos: torch.Tensor  # (B, 69)
    hinge_vel: torch.Tensor  # (B, 69)
    contacts: torch.Tensor  # (B, 2)
    contacts_smooth: torch.Tensor  # (B, 2) contacts averaged over a centred window (reward target)


_LERP_FIELDS = ("body_pos", "body_vel", "body_angvel", "hinge_vel", "contacts", "contacts_smooth")
_SLERP_FIELDS = ("body_rot", "local_rot")
_FIELDS = _LERP_FIELDS + _SLERP_FIELDS + ("hinge_pos",)
# A query within this fraction of a frame of a stored frame reads that frame (1e-3 of 1/30 s: 33 us).
_ON_FRAME = 1e-3


def _on_frame(w: torch.Tensor) -> torch.Tensor:
    """Whether interpolation weights ``w`` (of the second frame) lie within :data:`_ON_FRAME` of a stored frame."""
    return (w < _ON_FRAME) | (w > 1.0 - _ON_FRAME)


def _moving_average(x: np.ndarray, window: int) -> np.ndarray:
    """Centred moving average along time (edges use the frames that exist)."""
    if window <= 1:
        return x.astype(np.float32)
    kernel = np.ones(window)
    pad = window // 2
    num = np.stack([np.convolve(np.pad(c, pad, mode="constant"), kernel, mode="valid")[: len(c)] for c in x.T], -1)
    den = np.convolve(np.pad(np.ones(len(x)), pad, mode="constant"), kernel, mode="valid")[: len(x)]
    return (num / den[:, None]).astype(np.float32)


class MotionLibrary:
    """Clips of a library folder stacked frame-wise into one tensor per quantity."""

    def __init__(
        self, folder: str | Path, split: str | None = None, clip_ids: list[str] | None = None, device: str = "cpu", contact_window: int = 7,
        exclude_content: tuple[str, ...] | list[str] = (),
    ):
        self.folder = Path(folder)
        self.manifest = Manifest.read(self.folder)
        entries = self.manifest.clips
        if clip_ids is not None:
            entries = [self.manifest.entry(c) for c in clip_ids]
        else:
            if split is not None:
                entries = [e for e in entries if e.split == split]
            entries = [e for e in entries if e.tags.get("content") not in set(exclude_content)]
        if not entries:
            splits = sorted({e.split for e in self.manifest.clips})
            raise ValueError(
                f"{self.folder}: no clips selected (split={split}, clip_ids={clip_ids}, exclude_content={list(exclude_content)}); "
                f"the library has {len(self.manifest.clips)} clips in split(s): {', '.join(splits) or 'none'}"
            )
        self.entries = entries
        self.clips = [MotionClip.load(self.folder / e.file) for e in entries]
        self.contact_window = contact_window
        self._stack([derive(c) for c in self.clips], device)

    @classmethod
    def from_clips(cls, clips: list[MotionClip], device: str = "cpu", contact_window: int = 7) -> "MotionLibrary":
        """An in-memory library (no folder), e.g. for one imported file."""
        lib = cls.__new__(cls)
        lib.folder = None
        lib.entries = [
            ClipEntry(id=c.name or f"clip{i}", file="", source=c.source, dataset="memory", duration=c.duration, num_frames=c.num_frames, fps=c.fps)
            for i, c in enumerate(clips)
        ]
        lib.manifest = Manifest(clips=lib.entries)
        lib.clips = clips
        lib.contact_window = contact_window
        lib._stack([derive(c) for c in clips], device)
        return lib

    def _stack(self, frames, device: str) -> None:
        self.num_frames = torch.tensor([f.body_pos.shape[0] for f in frames], device=device)
        self.start = torch.cumsum(self.num_frames, 0) - self.num_frames
        self.fps = torch.tensor([f.fps for f in frames], dtype=torch.float32, device=device)
        self.durations = (self.num_frames - 1).float() / self.fps
        columns = {n: np.concatenate([getattr(f, n) for f in frames]) for n in _FIELDS if n != "contacts_smooth"}
        columns["contacts_smooth"] = np.concatenate([_moving_average(f.contacts, self.contact_window) for f in frames])
        # One row per stored frame, every field side by side: a query is one gather of whole rows.
        self._layout: dict[str, tuple[int, int, tuple[int, ...]]] = {}
        col = 0
        for n in _FIELDS:
            shape = columns[n].shape[1:]
            width = int(np.prod(shape))
            self._layout[n] = (col, col + width, shape)
            col += width
        table = np.concatenate([columns[n].reshape(len(columns[n]), -1).astype(np.float32) for n in _FIELDS], axis=1)
        self._table = torch.from_numpy(np.ascontiguousarray(table)).to(device)
        self._clip_arrays = None  # numpy copies of the per-clip arrays, made on the first CPU query
        self.ids = [e.id for e in self.entries]
        self._index = {cid: i for i, cid in enumerate(self.ids)}

    def _fields(self, rows: torch.Tensor) -> dict[str, torch.Tensor]:
        """Views of gathered table rows (B, D), one per field, in its own shape."""
        b = rows.shape[0]
        return {n: rows[:, lo:hi].view((b,) + shape) for n, (lo, hi, shape) in self._layout.items()}

    def __len__(self) -> int:
        return len(self.entries)

    def index_of(self, clip_id: str) -> int:
        if clip_id not in self._index:
            self.manifest.entry(clip_id)  # raises the helpful KeyError for ids not in the library
            raise KeyError(f"clip '{clip_id}' is in the library but was not loaded here ({len(self)} clips loaded)")
        return self._index[clip_id]

    def _locate(self, idx: torch.Tensor, t: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Table rows of the frames before and after each query, and the weight of the second."""
        t = torch.minimum(t.clamp_min(0.0), self.durations[idx].double())
        frame = t * self.fps[idx].double()  # float64: k / fps * fps lands on k
        f0 = torch.minimum(frame.floor().long(), self.num_frames[idx] - 1)
        f1 = torch.minimum(f0 + 1, self.num_frames[idx] - 1)
        w = (frame - f0.double()).clamp(0.0, 1.0).float()
        return self.start[idx] + f0, self.start[idx] + f1, w

    def _locate_numpy(self, idx: torch.Tensor, t: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """:meth:`_locate` of CPU tensors in numpy (the same numbers, a fifth of the dispatch cost)."""
        if self._clip_arrays is None:
            self._clip_arrays = (self.durations.double().numpy(), self.fps.double().numpy(), (self.num_frames - 1).numpy(), self.start.numpy())
        durations, fps, last, start = self._clip_arrays
        i = idx.numpy()
        frame = np.minimum(np.maximum(t.numpy(), 0.0), durations[i]) * fps[i]
        f0 = np.minimum(np.floor(frame).astype(np.int64), last[i])
        f1 = np.minimum(f0 + 1, last[i])
        w = np.clip(frame - f0, 0.0, 1.0).astype(np.float32)
        return torch.from_numpy(start[i] + f0), torch.from_numpy(start[i] + f1), torch.from_numpy(w)

    def _located(self, clip_ids, times) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """:meth:`_locate` of queries given as :meth:`state` takes them."""
        if isinstance(clip_ids, (list, tuple)) and clip_ids and isinstance(clip_ids[0], str):
            clip_ids = [self.index_of(c) for c in clip_ids]
        idx = torch.as_tensor(clip_ids, dtype=torch.long, device=self.start.device).reshape(-1)
        t = torch.as_tensor(times, dtype=torch.float64, device=self.start.device).reshape(-1)
        if t.numel() == 1 and idx.numel() > 1:
            t = t.expand(idx.numel())
        if t.shape != idx.shape:
            raise ValueError(f"state(): {idx.numel()} clip ids but {t.numel()} times")
        if (idx < 0).any() or (idx >= len(self)).any():
            raise IndexError(f"state(): clip index out of range 0..{len(self) - 1}")
        return self._locate_numpy(idx, t) if idx.device.type == "cpu" else self._locate(idx, t)

    def on_stored_frame(self, clip_ids, times) -> torch.Tensor:
        """Per query (as :meth:`state` takes them): whether its time lies on a stored frame. A call of
        :meth:`state` whose queries all do reads those frames; any other call interpolates every query."""
        return _on_frame(self._located(clip_ids, times)[2])

    def state(self, clip_ids, times) -> MotionState:
        """Reference state of clip ``clip_ids[b]`` (indices into this library, or ids) at
        ``times[b]`` seconds (clamped to the clip)."""
        g0, g1, w = self._located(clip_ids, times)
        if bool(_on_frame(w).all()):  # every query on a stored frame (training's case): one gather
            out = self._fields(self._table[torch.where(w > 0.5, g1, g0)])
            return MotionState(root_pos=out["body_pos"][:, 0], root_rot=out["body_rot"][:, 0], **out)
        first, second = self._fields(self._table[g0]), self._fields(self._table[g1])
        out = {}
        for n in _LERP_FIELDS:
            a, b = first[n], second[n]
            out[n] = a + (b - a) * w.reshape((-1,) + (1,) * (a.dim() - 1))
        for n in _SLERP_FIELDS:
            out[n] = R.quat_slerp(first[n], second[n], w.reshape(-1, 1, 1))
        # Hinge angles from the interpolated local rotations, so they agree with body_rot.
        out["hinge_pos"] = local_rot_to_hinges(out["local_rot"])
        return MotionState(root_pos=out["body_pos"][:, 0], root_rot=out["body_rot"][:, 0], **out)
