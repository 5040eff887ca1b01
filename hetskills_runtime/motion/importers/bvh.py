"""BVH reader for any skeleton: hierarchy, per-joint channel orders, 3- and 6-channel joints.

Semantics: a joint's local translation is its position channels when it has them, else its
OFFSET; its local rotation is the product of its rotation channels in the order listed
(``Zrotation Xrotation Yrotation`` -> ``Rz @ Rx @ Ry``), angles in degrees. Positions stay
in the file's units and axes; :func:`bvh_global_transforms` scales them.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from ...character import rotations as R


class BvhError(ValueError):
    """Malformed BVH; the message starts with ``file:line:``."""


_ROTATION_AXES = {"Xrotation": 0, "Yrotation": 1, "Zrotation": 2}
_POSITION_AXES = {"Xposition": 0, "Yposition": 1, "Zposition": 2}


@dataclass
class BvhJoint:
    name: str
    parent: int
    offset: np.ndarray
    channels: list[str]
    end_site: np.ndarray | None = None  # offset of the End Site child, if any


@dataclass
class BvhMotion:
    path: str
    joints: list[BvhJoint]
    frame_time: float
    frames: np.ndarray  # (T, total channels)
    channel_start: list[int] = field(default_factory=list)

    @property
    def names(self) -> list[str]:
        return [j.name for j in self.joints]

    @property
    def parents(self) -> np.ndarray:
        return np.array([j.parent for j in self.joints])

    @property
    def fps(self) -> float:
        return 1.0 / self.frame_time

    @property
    def num_frames(self) -> int:
        return self.frames.shape[0]


class _Tokens:
    def __init__(self, path: str, text: str):
        self.path = path
        self.items: list[tuple[str, int]] = []
        self.motion_line = None
        for lineno, line in enumerate(text.splitlines(), start=1):
            for tok in line.split():
                self.items.append((tok, lineno))
        self.pos = 0

    def error(self, message: str, line: int | None = None) -> BvhError:
        if line is None:
            line = self.items[min(self.pos, len(self.items) - 1)][1] if self.items else 1
        return BvhError(f"{self.path}:{line}: {message}")

    def next(self, what: str) -> tuple[str, int]:
        if self.pos >= len(self.items):
            raise self.error(f"file ends early, expected {what}")
        tok = self.items[self.pos]
        self.pos += 1
        return tok

    def expect(self, word: str) -> int:
        tok, line = self.next(f"'{word}'")
        if tok != word:
            raise self.error(f"expected '{word}', found '{tok}'", line)
        return line

    def number(self, what: str) -> float:
        tok, line = self.next(what)
        try:
            return float(tok)
        except ValueError:
            raise self.error(f"expected a number for {what}, found '{tok}'", line) from None

    def peek(self) -> str | None:
        return self.items[self.pos][0] if self.pos < len(self.items) else None


def _parse_joint(tok: _Tokens, joints: list[BvhJoint], parent: int) -> None:
    name, _ = tok.next("a joint name")
    tok.expect("{")
    tok.expect("OFFSET")
    offset = np.array([tok.number("OFFSET x"), tok.number("OFFSET y"), tok.number("OFFSET z")])
    tok.expect("CHANNELS")
    count_tok, line = tok.next("a channel count")
    if not count_tok.isdigit():
        raise tok.error(f"expected a channel count, found '{count_tok}'", line)
    channels = []
    for _ in range(int(count_tok)):
        ch, cl = tok.next("a channel name")
        if ch not in _ROTATION_AXES and ch not in _POSITION_AXES:
            raise tok.error(f"joint '{name}': unknown channel '{ch}' (expected X/Y/Z position or rotation)", cl)
        channels.append(ch)
    index = len(joints)
    joints.append(BvhJoint(name, parent, offset, channels))
    while True:
        word, wl = tok.next(f"JOINT, End Site or '}}' in joint '{name}'")
        if word == "}":
            return
        if word == "JOINT":
            _parse_joint(tok, joints, index)
        elif word == "End":
            tok.expect("Site")
            tok.expect("{")
            tok.expect("OFFSET")
            joints[index].end_site = np.array([tok.number("End Site x"), tok.number("End Site y"), tok.number("End Site z")])
            tok.expect("}")
        else:
            raise tok.error(f"expected JOINT, End Site or '}}' in joint '{name}', found '{word}'", wl)


def parse_bvh(path: str | Path) -> BvhMotion:
    path = Path(path)
    try:
        text = path.read_text(errors="replace")
    except OSError as exc:
        raise BvhError(f"{path}:1: cannot read file ({exc.strerror})") from exc
    head, sep, motion = text.partition("MOTION")
    if not sep:
        raise BvhError(f"{path}:{text.count(chr(10)) + 1}: no MOTION section (the file is truncated or not a BVH)")
    tok = _Tokens(str(path), head)
    if tok.peek() != "HIERARCHY":
        raise tok.error("expected 'HIERARCHY' at the start of the file", 1)
    tok.next("HIERARCHY")
    tok.expect("ROOT")
    joints: list[BvhJoint] = []
    _parse_joint(tok, joints, -1)
    if tok.peek() is not None:
        raise tok.error(f"unexpected '{tok.peek()}' after the ROOT joint (only one ROOT is supported)")

    motion_line = head.count("\n") + 1
    lines = motion.split("\n")
    frames_count, frame_time, data_start = _motion_header(str(path), lines, motion_line)
    starts, total = [], 0
    for j in joints:
        starts.append(total)
        total += len(j.channels)
    rows = []
    for k, line in enumerate(lines[data_start:], start=motion_line + data_start):
        if not line.strip():
            continue
        values = line.split()
        if len(values) != total:
            last = not any(rest.strip() for rest in lines[k - motion_line + 1 :])
            hint = " (the file ends mid-frame: truncated?)" if last and len(values) < total else ""
            raise BvhError(
                f"{path}:{k}: frame {len(rows) + 1} has {len(values)} values but the hierarchy declares {total} channels{hint}"
            )
        try:
            rows.append([float(v) for v in values])
        except ValueError:
            raise BvhError(f"{path}:{k}: frame {len(rows) + 1} has a value that is not a number") from None
    if len(rows) != frames_count:
        last = motion_line + len(lines) - 1
        raise BvhError(f"{path}:{last}: header says {frames_count} frames but the file has {len(rows)} (truncated?)")
    frames = np.asarray(rows, dtype=np.float64).reshape(len(rows), total)
    if not np.isfinite(frames).all():
        raise BvhError(f"{path}:{motion_line}: motion data contains NaN or infinite values")
    return BvhMotion(str(path), joints, frame_time, frames, starts)


def _motion_header(path: str, lines: list[str], motion_line: int) -> tuple[int, float, int]:
    frames_count = frame_time = None
    k = 1  # lines[0] is the remainder of the MOTION line
    while k < len(lines) and (frames_count is None or frame_time is None):
        line = lines[k].strip()
        lineno = motion_line + k
        if not line:
            k += 1
            continue
        if line.startswith("Frames:"):
            try:
                frames_count = int(line.split(":", 1)[1])
            except ValueError:
                raise BvhError(f"{path}:{lineno}: bad 'Frames:' line '{line}'") from None
        elif line.startswith("Frame Time:"):
            try:
                frame_time = float(line.split(":", 1)[1])
            except ValueError:
                raise BvhError(f"{path}:{lineno}: bad 'Frame Time:' line '{line}'") from None
            if not frame_time > 0:
                raise BvhError(f"{path}:{lineno}: Frame Time must be positive, got {frame_time}")
        else:
            raise BvhError(f"{path}:{lineno}: expected 'Frames:' and 'Frame Time:' after MOTION, found '{line[:40]}'")
        k += 1
    if frames_count is None or frame_time is None:
        raise BvhError(f"{path}:{motion_line + k - 1}: MOTION section lacks 'Frames:' or 'Frame Time:' (truncated?)")
    return frames_count, frame_time, k


def _channel_rotations(values: torch.Tensor, channels: list[str]) -> torch.Tensor:
    """(T, n) degrees of the rotation channels in order -> (T, 4) quaternion."""
    q = torch.zeros(values.shape[0], 4, dtype=values.dtype)
    q[:, 0] = 1.0
    col = 0
    for ch in channels:
        if ch in _ROTATION_AXES:
            axis = torch.zeros(3, dtype=values.dtype)
            axis[_ROTATION_AXES[ch]] = 1.0
            angle = torch.deg2rad(values[:, col])
            q = R.quat_mul(q, R.quat_from_axis_and_angle(axis.expand(values.shape[0], 3), angle))
        col += 1
    return q


def bvh_local_transforms(motion: BvhMotion, scale: float = 1.0) -> tuple[torch.Tensor, torch.Tensor]:
    """Per-joint local translation (T, J, 3) (scaled) and rotation (T, J, 4), float64."""
    frames = torch.from_numpy(motion.frames)
    trans, rots = [], []
    for j, joint in enumerate(motion.joints):
        start = motion.channel_start[j]
        values = frames[:, start : start + len(joint.channels)]
        t = torch.from_numpy(joint.offset).expand(motion.num_frames, 3).clone()
        pos_cols = [(i, _POSITION_AXES[c]) for i, c in enumerate(joint.channels) if c in _POSITION_AXES]
        if pos_cols:
            for col, axis in pos_cols:
                t[:, axis] = values[:, col]
        trans.append(t * scale)
        rots.append(_channel_rotations(values, joint.channels))
    return torch.stack(trans, 1), torch.stack(rots, 1)


def bvh_global_transforms(motion: BvhMotion, scale: float = 1.0) -> tuple[torch.Tensor, torch.Tensor]:
    """World joint positions (T, J, 3) and rotations (T, J, 4) in the file's axes, times ``scale``."""
    trans, rots = bvh_local_transforms(motion, scale)
    pos, rot = [], []
    for j, joint in enumerate(motion.joints):
        if joint.parent < 0:
            pos.append(trans[:, j])
            rot.append(rots[:, j])
        else:
            p = joint.parent
            pos.append(pos[p] + R.quat_rotate(rot[p], trans[:, j]))
            rot.append(R.quat_mul(rot[p], rots[:, j]))
    return torch.stack(pos, 1), torch.stack(rot, 1)


# (x, y, z) Y-up -> (z, x, y) Z-up, as a rotation matrix acting on column vectors.
_YUP_TO_ZUP = torch.tensor([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]], dtype=torch.float64)


def to_zup(positions: torch.Tensor, rotations: torch.Tensor, up: str) -> tuple[torch.Tensor, torch.Tensor]:
    """World positions/rotations in a Y-up or Z-up frame -> the project's Z-up frame."""
    if up == "z":
        return positions, rotations
    if up != "y":
        raise ValueError(f"up axis must be 'y' or 'z', got '{up}'")
    m = _YUP_TO_ZUP.to(positions.dtype)
    pos = positions @ m.T
    rot = R.matrix_to_quat(m @ R.quat_to_matrix(rotations) @ m.T)
    return pos, rot


def bvh_source(motion: BvhMotion, *, unit_scale: float = 0.01, up: str = "y", name: str | None = None, meta: dict | None = None):
    """A parsed BVH as a :class:`~..retarget.SourceMotion` (metres, Z up)."""
    from ..retarget import SourceMotion

    pos, rot = bvh_global_transforms(motion, unit_scale)
    pos, rot = to_zup(pos, rot, up)
    return SourceMotion(
        name or Path(motion.path).stem, motion.path, motion.fps, motion.names, motion.parents, pos, rot, dict(meta or {})
    )
