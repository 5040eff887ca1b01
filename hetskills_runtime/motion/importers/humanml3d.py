"""HumanML3D captions over AMASS motions.

Layout read (``root`` is the HumanML3D folder, ``amass_root`` the AMASS folder)::

    root/index.csv           source_path,start_frame,end_frame,new_name
                             ./pose_data/KIT/3/kick_high_left02_poses.npy,0,120,000000.npy
    root/texts/000000.txt    caption#tokens#start#end   (one caption a line)
    amass_root/KIT/3/kick_high_left02_poses.npz

HumanML3D's own processing, which this follows: an AMASS motion at ``fps`` is sampled
every ``ds = int(fps / 20)`` frames (the "20 fps" pose data), a few datasets lose their
first frames (``_TRIM_20FPS``), then ``[start_frame, end_frame)`` of what is left is the cut.
The cut is taken here from the AMASS frames themselves, at AMASS's frame rate: 20 fps
index ``k`` is AMASS frame ``(k + trim) * ds``. Caption times are seconds of the 20 fps cut;
``0 0`` (NaN counts as 0) means the whole cut. They are converted to seconds of the
returned clip (factor ``20 * ds / fps``, 1 for frame rates that are multiples of 20) and
clamped to it; a caption left with no time inside the clip is dropped.

Rows named ``M...`` are HumanML3D's mirrored copies (its ``index.csv`` normally lists only
originals; the mirrored captions live in ``texts/M<name>.txt``). They are skipped unless
``include_mirrored``, which adds a mirrored copy of every original (see :func:`mirror_clip`).
HumanAct12 rows, missing or unreadable AMASS files and missing captions do not stop the
import: they are listed in ``skipped`` with the reason.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path, PurePosixPath

import numpy as np

from ...character.skeleton import BODY_NAMES, body_index
from ..clip import ClipError, MotionClip
from .amass import load_amass

HUMANML3D_FPS = 20
INDEX_COLUMNS = ("source_path", "start_frame", "end_frame", "new_name")
# 20 fps frames HumanML3D drops from the start of these datasets before cutting.
_TRIM_20FPS = {"Eyes_Japan_Dataset": 60, "MPI_HDM05": 60, "TotalCapture": 20, "MPI_Limits": 20, "Transitions_mocap": 10}


@dataclass(frozen=True)
class Caption:
    """One description; ``start``/``end`` are seconds of the clip it belongs to."""

    text: str
    tokens: tuple[str, ...]
    start: float
    end: float


@dataclass(frozen=True)
class HumanML3DItem:
    clip: MotionClip
    captions: list[Caption]


@dataclass(frozen=True)
class SkippedRow:
    name: str
    source_path: str
    reason: str


@dataclass
class HumanML3DImport:
    items: list[HumanML3DItem] = field(default_factory=list)
    skipped: list[SkippedRow] = field(default_factory=list)


@dataclass(frozen=True)
class IndexRow:
    line: int
    source_path: str
    start_frame: int
    end_frame: int
    name: str  # new_name without ".npy"

    @property
    def mirrored(self) -> bool:
        return self.name.startswith("M")


# ---------------------------------------------------------------- reading the folder


def _parse_row(index: Path, line: int, row: list[str]) -> IndexRow:
    if len(row) != len(INDEX_COLUMNS):
        columns = ",".join(INDEX_COLUMNS)
        raise ClipError(f"{index}: line {line}: expected {len(INDEX_COLUMNS)} fields ({columns}), got {len(row)}")
    source, start_s, end_s, new_name = (v.strip() for v in row)
    frames = []
    for column, value in (("start_frame", start_s), ("end_frame", end_s)):
        try:
            frames.append(int(value))
        except ValueError:
            raise ClipError(f"{index}: line {line}: {column} {value!r} is not an integer") from None
    if not (0 <= frames[0] < frames[1]):
        raise ClipError(f"{index}: line {line}: needs 0 <= start_frame < end_frame, got {frames[0]}, {frames[1]}")
    if not source or not new_name:
        raise ClipError(f"{index}: line {line}: empty source_path or new_name")
    return IndexRow(line, source, frames[0], frames[1], new_name.removesuffix(".npy"))


def read_index(root: Path) -> list[IndexRow]:
    """Rows of ``root/index.csv``; a malformed file raises :class:`ClipError` with the line."""
    index = Path(root) / "index.csv"
    if not index.is_file():
        raise ClipError(f"{index}: not found (a HumanML3D folder has index.csv and texts/)")
    with index.open(newline="", encoding="utf-8-sig") as f:
        lines = list(csv.reader(f))
    if not lines or tuple(h.strip() for h in lines[0]) != INDEX_COLUMNS:
        header = ",".join(lines[0]) if lines else "nothing"
        raise ClipError(f"{index}: line 1: header must be {','.join(INDEX_COLUMNS)}, got {header!r}")
    return [_parse_row(index, n, row) for n, row in enumerate(lines[1:], start=2) if any(v.strip() for v in row)]


def read_captions(path: Path) -> list[tuple[str, tuple[str, ...], float, float]]:
    """``(text, tokens, start, end)`` per line of a texts file, times in seconds of the
    20 fps cut (``0, 0`` = whole cut). Raises :class:`ClipError` naming file and line."""
    out = []
    for n, line in enumerate(Path(path).read_text(encoding="utf-8").splitlines(), start=1):
        if not line.strip():
            continue
        parts = line.rsplit("#", 3)
        try:
            start, end = (0.0 if math.isnan(float(v)) else float(v) for v in parts[2:4])
        except ValueError:  # too few fields, or a time that is not a number
            raise ClipError(f"{path}: line {n}: expected caption#tokens#start#end, got {line!r}") from None
        out.append((parts[0].strip(), tuple(parts[1].split()), start, end))
    return out


def amass_file(source_path: str, amass_root: Path) -> Path:
    """``./pose_data/KIT/3/x_poses.npy`` -> ``amass_root/KIT/3/x_poses.npz``."""
    parts = PurePosixPath(source_path.replace("\\", "/")).parts
    parts = parts[1:] if parts and parts[0] == "." else parts
    parts = parts[1:] if parts and parts[0] == "pose_data" else parts
    return Path(amass_root).joinpath(*parts).with_suffix(".npz")


# ---------------------------------------------------------------- cutting and mirroring


def cut_amass(clip: MotionClip, row: IndexRow, name: str | None = None) -> tuple[MotionClip, float]:
    """The AMASS frames of ``row``'s cut (named ``name``, default the row's), and the clip
    seconds per HumanML3D second."""
    ds = int(clip.fps / HUMANML3D_FPS)
    if ds < 1:
        raise ClipError(f"{clip.source}: frame rate {clip.fps} is below HumanML3D's {HUMANML3D_FPS} fps")
    trim = sum(n for key, n in _TRIM_20FPS.items() if key in row.source_path)
    available = -(-clip.num_frames // ds) - trim  # 20 fps frames after the trim
    end = min(row.end_frame, available)
    if end - row.start_frame < 2:
        raise ClipError(
            f"{clip.source}: cut [{row.start_frame}, {row.end_frame}) at 20 fps is past the end "
            f"({clip.num_frames} frames at {clip.fps:g} fps give {available} frames)"
        )
    first, last = (row.start_frame + trim) * ds, (end - 1 + trim) * ds
    name = row.name if name is None else name
    meta = {**clip.meta, "humanml3d": name, "amass_frames": (first, last + 1), "mirrored": False}
    source = f"{clip.source}[{first}:{last + 1}]"
    frames = slice(first, last + 1)  # copies, so a cut does not keep the whole file alive
    cut = MotionClip(clip.fps, clip.root_pos[frames].copy(), clip.local_rot[frames].copy(), name, source, meta)
    return cut, HUMANML3D_FPS * ds / clip.fps


def _swap_side(name: str) -> str:
    if name.startswith("L_"):
        return "R_" + name[2:]
    if name.startswith("R_"):
        return "L_" + name[2:]
    return name


MIRROR_BODY: tuple[int, ...] = tuple(body_index(_swap_side(n)) for n in BODY_NAMES)


def mirror_clip(clip: MotionClip, name: str | None = None) -> MotionClip:
    """Left/right mirror image across the project's XZ plane (``S = diag(1, -1, 1)``).

    Positions map to ``S p``, rotations to ``S R S`` (quaternion ``(w, -x, y, -z)``), and
    each L_ body takes the mirrored rotation of its R_ twin and vice versa. Body positions
    from FK are the mirror image up to the neutral skeleton's small left/right asymmetry.
    """
    root = clip.root_pos * np.array([1.0, -1.0, 1.0], dtype=np.float32)
    rot = clip.local_rot[:, list(MIRROR_BODY)] * np.array([1.0, -1.0, 1.0, -1.0], dtype=np.float32)
    meta = {**clip.meta, "mirrored": not clip.meta.get("mirrored", False)}
    return MotionClip(clip.fps, root, rot, clip.name if name is None else name, clip.source, meta)


def _place(raw: list[tuple[str, tuple[str, ...], float, float]], scale: float, duration: float) -> list[Caption]:
    out = []
    for text, tokens, start, end in raw:
        if start == 0.0 and end == 0.0:
            out.append(Caption(text, tokens, 0.0, duration))
            continue
        a, b = min(max(start * scale, 0.0), duration), min(max(end * scale, 0.0), duration)
        if b > a:
            out.append(Caption(text, tokens, a, b))
    return out


# ---------------------------------------------------------------- the import


def _jobs(rows: list[IndexRow], include_mirrored: bool) -> list[tuple[IndexRow, str, bool]]:
    """``(row, output name, mirror?)`` in index order; mirrored copies after the originals."""
    jobs = [(r, r.name, False) for r in rows if not r.mirrored]
    if include_mirrored:
        names = {"M" + r.name: r for r in rows if not r.mirrored}
        names.update({r.name: r for r in rows if r.mirrored and r.name not in names})
        jobs += [(r, name, True) for name, r in names.items()]
    return jobs


def _import_row(
    row: IndexRow, name: str, mirror: bool, root: Path, amass_root: Path, load: Callable[[Path], MotionClip]
) -> HumanML3DItem | str:
    """The item for one job, or the reason it cannot be made."""
    if "humanact12" in row.source_path.lower():
        return "HumanAct12 motion, not part of AMASS"
    path = amass_file(row.source_path, amass_root)
    texts = root / "texts" / f"{name}.txt"
    if not path.is_file():
        return f"AMASS file not found: {path}"
    if not texts.is_file():
        return f"captions not found: {texts}"
    try:
        clip, scale = cut_amass(load(path), row, name)
        raw = read_captions(texts)
    except ClipError as exc:
        return str(exc)
    if mirror:
        clip = mirror_clip(clip)
    return HumanML3DItem(clip, _place(raw, scale, clip.duration))


def load_humanml3d(root: str | Path, amass_root: str | Path, *, include_mirrored: bool = False) -> HumanML3DImport:
    """Every usable HumanML3D row as a (clip, captions) item; unusable rows in ``skipped``.

    Clips keep the AMASS frame rate; each is named after its HumanML3D name (``000000``,
    ``M000000`` for mirrored copies) and its ``source`` is the AMASS file and frame range.
    A malformed ``index.csv`` raises :class:`ClipError`; everything else is per row.
    """
    root, amass_root = Path(root), Path(amass_root)
    load = lru_cache(maxsize=8)(load_amass)  # rows of one file usually come together
    result = HumanML3DImport()
    for row, name, mirror in _jobs(read_index(root), include_mirrored):
        item = _import_row(row, name, mirror, root, amass_root, load)
        if isinstance(item, str):
            result.skipped.append(SkippedRow(name, row.source_path, item))
        else:
            result.items.append(item)
    return result
