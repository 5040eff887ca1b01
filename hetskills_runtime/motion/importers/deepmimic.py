"""DeepMimic motions (``Frames`` rows) on the skeleton of ``characters/humanoid3d.txt``.

A frame row is ``[duration, root position (3), root quaternion (4, w first), then per joint
of the character in file order: a quaternion (4) for a spherical joint, an angle (1) about
the local z axis for a revolute one; fixed joints take no value]``. Y up, metres.

The character has no toes and no separate head joint, so two virtual joints are added for
retargeting: ``<side>_toe`` in each ankle frame (the ball of the foot) and ``head`` in the
neck frame. Only their directions matter to the retargeter, which re-proportions bones.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from ...character import rotations as R
from ..clip import ClipError
from .bvh import to_zup

_VIRTUAL = {  # name: (parent joint, offset in the parent frame)
    "left_toe": ("left_ankle", (0.12, -0.055, 0.0)),
    "right_toe": ("right_ankle", (0.12, -0.055, 0.0)),
    "head": ("neck", (0.0, 0.1, 0.0)),
}
_VALUES_PER_TYPE = {"spherical": 4, "revolute": 1, "fixed": 0, "none": 0}


@dataclass
class DeepMimicCharacter:
    names: list[str]
    parents: list[int]
    offsets: np.ndarray  # (J, 3)
    types: list[str]

    @property
    def frame_width(self) -> int:
        return 1 + 3 + 4 + sum(_VALUES_PER_TYPE[t] for t in self.types[1:])


def load_character(path: str | Path) -> DeepMimicCharacter:
    path = Path(path)
    try:
        joints = json.loads(path.read_text())["Skeleton"]["Joints"]
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise ClipError(f"{path}: not a DeepMimic character file (expected Skeleton.Joints): {exc}") from exc
    names, parents, offsets, types = [], [], [], []
    for k, j in enumerate(joints):
        if j.get("Type") not in _VALUES_PER_TYPE:
            raise ClipError(f"{path}: joint {k} '{j.get('Name')}' has type {j.get('Type')!r}; expected one of {sorted(_VALUES_PER_TYPE)}")
        names.append(j["Name"])
        parents.append(int(j["Parent"]))
        offsets.append([float(j["AttachX"]), float(j["AttachY"]), float(j["AttachZ"])])
        types.append(j["Type"])
    return DeepMimicCharacter(names, parents, np.asarray(offsets), types)


def read_frames(path: str | Path, character: DeepMimicCharacter) -> tuple[np.ndarray, float]:
    """The (T, width) frame table and the clip's fps."""
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise ClipError(f"{path}: not a DeepMimic motion file (invalid JSON: {exc})") from exc
    frames = data.get("Frames") if isinstance(data, dict) else None
    if not frames:
        raise ClipError(f"{path}: no 'Frames' list (a DeepMimic motion is {{'Loop': ..., 'Frames': [[...], ...]}})")
    width = character.frame_width
    for k, row in enumerate(frames):
        if len(row) != width:
            raise ClipError(f"{path}: frame {k} has {len(row)} values; the character needs {width} (duration, root 7, joints)")
    table = np.asarray(frames, dtype=np.float64)
    if not np.isfinite(table).all():
        raise ClipError(f"{path}: frames contain NaN or infinite values")
    duration = float(np.median(table[:-1, 0])) if len(table) > 1 else float(table[0, 0])
    if not duration > 0:
        raise ClipError(f"{path}: frame durations must be positive, got {duration}")
    return table, 1.0 / duration


def deepmimic_source(path: str | Path, character_path: str | Path, meta: dict | None = None):
    """A DeepMimic motion as a :class:`~..retarget.SourceMotion` (world joints, Z up)."""
    from ..retarget import SourceMotion

    character = load_character(character_path)
    table, fps = read_frames(path, character)
    t = torch.from_numpy(table)
    num = t.shape[0]
    local_rot, col = [R.quat_normalize(t[:, 4:8])], 8
    z_axis = torch.tensor([0.0, 0.0, 1.0], dtype=t.dtype).expand(num, 3)
    for kind in character.types[1:]:
        if kind == "spherical":
            local_rot.append(R.quat_normalize(t[:, col : col + 4]))
        elif kind == "revolute":
            local_rot.append(R.quat_from_axis_and_angle(z_axis, t[:, col]))
        else:
            local_rot.append(torch.tensor([1.0, 0, 0, 0], dtype=t.dtype).expand(num, 4))
        col += _VALUES_PER_TYPE[kind]
    names = list(character.names)
    parents = list(character.parents)
    offsets = [torch.from_numpy(o) for o in character.offsets]
    for name, (parent, offset) in _VIRTUAL.items():
        if parent in names:
            names.append(name)
            parents.append(names.index(parent))
            offsets.append(torch.tensor(offset, dtype=t.dtype))
            local_rot.append(torch.tensor([1.0, 0, 0, 0], dtype=t.dtype).expand(num, 4))
    pos, rot = [t[:, 1:4]], [local_rot[0]]
    for j in range(1, len(names)):
        p = parents[j]
        pos.append(pos[p] + R.quat_rotate(rot[p], offsets[j].expand(num, 3)))
        rot.append(R.quat_mul(rot[p], local_rot[j]))
    positions, rotations = to_zup(torch.stack(pos, 1), torch.stack(rot, 1), "y")
    stem = Path(path).stem
    return SourceMotion(stem, str(path), fps, names, np.asarray(parents), positions, rotations, dict(meta or {}))
