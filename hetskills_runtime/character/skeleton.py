"""The SMPL neutral skeleton in the project's body order, Z up.

Body order
----------
The project orders the 24 bodies depth-first, the order MuJoCo gives them in the MJCF
(body id = index + 1, world is 0). ``SMPL_INDEX[i]`` is the SMPL joint index of body i:

====  ===========  ====  ====  ===========  ====  ====  ===========  ====
body  name         smpl  body  name         smpl  body  name         smpl
====  ===========  ====  ====  ===========  ====  ====  ===========  ====
0     Pelvis       0     8     R_Toe        11    16    L_Elbow      18
1     L_Hip        1     9     Torso        3     17    L_Wrist      20
2     L_Knee       4     10    Spine        6     18    L_Hand       22
3     L_Ankle      7     11    Chest        9     19    R_Thorax     14
4     L_Toe        10    12    Neck         12    20    R_Shoulder   17
5     R_Hip        2     13    Head         15    21    R_Elbow      19
6     R_Knee       5     14    L_Thorax     13    22    R_Wrist      21
7     R_Ankle      8     15    L_Shoulder   16    23    R_Hand       23
====  ===========  ====  ====  ===========  ====  ====  ===========  ====

Frames: SMPL's file is Y up and faces +Z; the project is Z up and faces +X, with
``(x, y, z)_yup -> (z, x, y)_zup``. In the rest pose every body frame is aligned with
the world frame, so a local rotation of identity everywhere is SMPL's T-pose.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

BODY_NAMES: tuple[str, ...] = (
    "Pelvis",
    "L_Hip", "L_Knee", "L_Ankle", "L_Toe",
    "R_Hip", "R_Knee", "R_Ankle", "R_Toe",
    "Torso", "Spine", "Chest", "Neck", "Head",
    "L_Thorax", "L_Shoulder", "L_Elbow", "L_Wrist", "L_Hand",
    "R_Thorax", "R_Shoulder", "R_Elbow", "R_Wrist", "R_Hand",
)
SMPL_INDEX: tuple[int, ...] = (0, 1, 4, 7, 10, 2, 5, 8, 11, 3, 6, 9, 12, 15, 13, 16, 18, 20, 22, 14, 17, 19, 21, 23)
SMPL_JOINT_NAMES: tuple[str, ...] = (
    "Pelvis", "Left_Hip", "Right_Hip", "Spine1", "Left_Knee", "Right_Knee", "Spine2",
    "Left_Ankle", "Right_Ankle", "Spine3", "Left_Foot", "Right_Foot", "Neck",
    "Left_Collar", "Right_Collar", "Head", "Left_Shoulder", "Right_Shoulder",
    "Left_Elbow", "Right_Elbow", "Left_Wrist", "Right_Wrist", "Left_Palm", "Right_Palm",
)
NUM_BODIES = 24
NUM_JOINTS = 23  # non-root bodies, each with 3 hinges
NUM_DOFS = 3 * NUM_JOINTS  # 69 actuated hinges
HINGE_AXES = ("x", "y", "z")

# PD gains (kp, kd) per body, DESIGN.md's values.
_GAINS = {
    "Hip": (800.0, 80.0), "Knee": (800.0, 80.0), "Ankle": (800.0, 80.0), "Toe": (500.0, 50.0),
    "Torso": (1000.0, 100.0), "Spine": (1000.0, 100.0), "Chest": (1000.0, 100.0),
    "Neck": (500.0, 50.0), "Head": (500.0, 50.0), "Thorax": (500.0, 50.0),
    "Shoulder": (500.0, 50.0), "Elbow": (500.0, 50.0), "Wrist": (300.0, 30.0), "Hand": (300.0, 30.0),
}

FOOT_BODIES = ("L_Ankle", "L_Toe", "R_Ankle", "R_Toe")

_ARM = ("L_Thorax", "L_Shoulder", "L_Elbow", "L_Wrist", "L_Hand", "R_Thorax", "R_Shoulder", "R_Elbow", "R_Wrist", "R_Hand")
BODY_PART_SPLITS: dict[int, dict[str, tuple[str, ...]]] = {
    1: {"whole": BODY_NAMES[1:]},
    2: {
        "arm": _ARM,
        "body": tuple(n for n in BODY_NAMES[1:] if n not in _ARM),
    },
    5: {
        "left_arm": _ARM[:5],
        "right_arm": _ARM[5:],
        "left_leg": ("L_Hip", "L_Knee", "L_Ankle", "L_Toe"),
        "right_leg": ("R_Hip", "R_Knee", "R_Ankle", "R_Toe"),
        "trunk": ("Torso", "Spine", "Chest", "Neck", "Head"),
    },
}


def body_index(name: str) -> int:
    try:
        return BODY_NAMES.index(name)
    except ValueError:
        raise KeyError(f"unknown body '{name}'; bodies are: {', '.join(BODY_NAMES)}") from None


def pd_gains(name: str) -> tuple[float, float]:
    """(kp, kd) of the three hinges of body ``name``."""
    for key, gains in _GAINS.items():
        if name.endswith(key):
            return gains
    raise KeyError(f"no PD gains for body '{name}'")


def part_dof_indices(num_parts: int) -> dict[str, list[int]]:
    """Hinge (actuator) indices of each part, in the 69-vector order (body i>0 owns 3(i-1)..3(i-1)+2)."""
    if num_parts not in BODY_PART_SPLITS:
        raise ValueError(f"num_parts must be one of {sorted(BODY_PART_SPLITS)}, got {num_parts}")
    out = {}
    for part, names in BODY_PART_SPLITS[num_parts].items():
        dofs = []
        for n in names:
            b = body_index(n)
            dofs.extend(range(3 * (b - 1), 3 * b))
        out[part] = sorted(dofs)
    return out


def yup_to_zup(v: np.ndarray) -> np.ndarray:
    """(x, y, z) Y-up -> (z, x, y) Z-up, on the last axis."""
    return np.stack([v[..., 2], v[..., 0], v[..., 1]], axis=-1)


@dataclass(frozen=True)
class Skeleton:
    """Tree in project body order: ``parents[i] < i``; ``offsets[i]`` is body i's rest
    position in its parent's frame (metres, Z up; ``offsets[0]`` is the pelvis rest position
    relative to the SMPL origin)."""

    names: tuple[str, ...]
    parents: np.ndarray  # (24,) int
    offsets: np.ndarray  # (24, 3) float

    @property
    def num_bodies(self) -> int:
        return len(self.names)

    def rest_positions(self) -> np.ndarray:
        pos = np.zeros_like(self.offsets)
        for i, p in enumerate(self.parents):
            pos[i] = self.offsets[i] if p < 0 else pos[p] + self.offsets[i]
        return pos

    def children(self, i: int) -> list[int]:
        return [j for j, p in enumerate(self.parents) if p == i]


def default_data_root() -> Path | None:
    """``$HETSKILLS_DATA``, else the first ``shared/data`` found beside or above the cwd/package."""
    env = os.environ.get("HETSKILLS_DATA")
    if env:
        return Path(env)
    starts = [Path.cwd(), Path(__file__).resolve().parent]
    for start in starts:
        for base in [start, *start.parents]:
            for cand in (base / "shared" / "data", base / ".." / "shared" / "data"):
                if (cand / "smpl-skeleton").is_dir():
                    return cand.resolve()
    return None


def skeleton_file() -> Path:
    root = default_data_root()
    path = None if root is None else root / "smpl-skeleton" / "skel_smpl_neutral.npz"
    if path is None or not path.is_file():
        raise FileNotFoundError(
            "SMPL skeleton not found: expected shared/data/smpl-skeleton/skel_smpl_neutral.npz beside the "
            "project, or set HETSKILLS_DATA to the data folder"
        )
    return path


def load_skeleton_npz(path: str | Path) -> Skeleton:
    data = np.load(path)
    for key in ("names", "parents", "offsets"):
        if key not in data:
            raise ValueError(f"{path}: missing array '{key}' (expected names, parents, offsets)")
    names = [str(n) for n in data["names"]]
    if names != list(SMPL_JOINT_NAMES):
        raise ValueError(f"{path}: joint names {names} are not SMPL's 24 joints in SMPL order")
    smpl_parents = data["parents"].astype(int)
    offsets_yup = data["offsets"].astype(np.float64)
    order = list(SMPL_INDEX)
    inverse = {smpl: i for i, smpl in enumerate(order)}
    parents = np.array([-1 if smpl_parents[s] < 0 else inverse[smpl_parents[s]] for s in order])
    offsets = yup_to_zup(offsets_yup[order])
    if any(p >= i for i, p in enumerate(parents)):
        raise ValueError(f"{path}: body order is not depth-first after reordering")
    return Skeleton(BODY_NAMES, parents, offsets)


@lru_cache(maxsize=1)
def smpl_skeleton() -> Skeleton:
    return load_skeleton_npz(skeleton_file())
