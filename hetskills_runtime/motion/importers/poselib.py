"""poselib ``SkeletonMotion`` files: the ``.npy`` format of ASE, AMP, CALM, UniHSI and ProtoMotions.

Such a file is ``numpy.save`` of a dict::

    rotation            {"arr": (T, J, 4) quaternions x, y, z, w}   local when is_local, else global
    root_translation    {"arr": (T, 3)}                              metres
    skeleton_tree       {"node_names": [J], "parent_indices": {"arr": (J,)}, "local_translation": {"arr": (J, 3)}}
    is_local            bool
    fps                 number
    global_velocity, global_angular_velocity (ignored: derived again from the poses)

It is read with a restricted unpickler (:mod:`.restricted_pickle`): plain dicts, lists and
numpy arrays only. The world is Z up by default (``up="y"`` for a Y-up source). The result is
a :class:`~..retarget.SourceMotion` for the retargeter; for the 15-body AMP humanoid (no toes,
no head end) virtual ``<side>_toe`` and ``head_top`` joints are added in the foot and head
frames, as the DeepMimic importer does, so the ``amp_humanoid`` preset can orient feet and head.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from ...character import rotations as R
from ..clip import ClipError
from . import restricted_pickle
from .bvh import to_zup

# Virtual joints of the AMP humanoid: name -> (parent joint, offset in the parent's frame, Z up).
# The ball of the foot sits at the front of the foot box, on its sole; the head top above the neck.
AMP_VIRTUAL_JOINTS = {
    "left_toe": ("left_foot", (0.12, 0.0, -0.045)),
    "right_toe": ("right_foot", (0.12, 0.0, -0.045)),
    "head_top": ("head", (0.0, 0.0, 0.1)),
}
_EXPECTED = "a poselib SkeletonMotion dict has rotation, root_translation, skeleton_tree, is_local and fps"


def _array(data: dict, key: str, path: Path) -> np.ndarray:
    value = data.get(key)
    if isinstance(value, dict) and "arr" in value:
        value = value["arr"]
    if not isinstance(value, np.ndarray):
        raise ClipError(f"{path}: '{key}' is {type(value).__name__}, expected a numpy array or {{'arr': array}} ({_EXPECTED})")
    return value


def read_skeleton_motion(path: str | Path) -> dict:
    """The file's dict, validated: rotation (T, J, 4) xyzw, root_translation (T, 3), names, parents, offsets, fps."""
    path = Path(path)
    data = restricted_pickle.read_dict(path, npy=True, kind="poselib SkeletonMotion file", not_dict=f"a dict ({_EXPECTED})")
    missing = [k for k in ("rotation", "root_translation", "skeleton_tree", "fps") if k not in data]
    if missing:
        raise ClipError(f"{path}: missing {', '.join(repr(k) for k in missing)} ({_EXPECTED})")
    tree = data["skeleton_tree"]
    if not isinstance(tree, dict) or "node_names" not in tree:
        raise ClipError(f"{path}: 'skeleton_tree' must be a dict with node_names, parent_indices, local_translation")
    names = [str(n) for n in tree["node_names"]]
    parents = _array(tree, "parent_indices", path).astype(np.int64)
    offsets = _array(tree, "local_translation", path).astype(np.float64)
    rotation = _array(data, "rotation", path).astype(np.float64)
    root = _array(data, "root_translation", path).astype(np.float64)
    joints = len(names)
    if parents.shape != (joints,) or offsets.shape != (joints, 3):
        raise ClipError(f"{path}: skeleton_tree has {joints} names but parent_indices {parents.shape} and local_translation {offsets.shape}")
    if parents[0] != -1 or any(not (0 <= p < j) for j, p in enumerate(parents[1:], start=1)):
        raise ClipError(f"{path}: parent_indices must start with -1 and name an earlier joint for every other joint")
    if rotation.ndim != 3 or rotation.shape[1:] != (joints, 4):
        raise ClipError(f"{path}: 'rotation' must be (T, {joints}, 4) quaternions, got {rotation.shape}")
    if root.shape != (rotation.shape[0], 3):
        raise ClipError(f"{path}: 'root_translation' must be ({rotation.shape[0]}, 3), got {root.shape}")
    if rotation.shape[0] < 2:
        raise ClipError(f"{path}: needs at least 2 frames, got {rotation.shape[0]}")
    if not (np.isfinite(rotation).all() and np.isfinite(root).all()):
        raise ClipError(f"{path}: 'rotation' or 'root_translation' contains NaN or infinite values")
    try:
        fps = float(np.asarray(data["fps"]).item())
    except (TypeError, ValueError):
        raise ClipError(f"{path}: 'fps' must be a number, got {data['fps']!r}") from None
    if not (np.isfinite(fps) and fps > 0):
        raise ClipError(f"{path}: 'fps' must be positive, got {fps}")
    return {"names": names, "parents": parents, "offsets": offsets, "rotation": rotation, "root": root,
            "fps": fps, "is_local": bool(data.get("is_local", True))}


def poselib_source(path: str | Path, *, up: str = "z", meta: dict | None = None):
    """A SkeletonMotion file as a :class:`~..retarget.SourceMotion` (world joints, Z up, metres)."""
    from ..retarget import SourceMotion

    path = Path(path)
    m = read_skeleton_motion(path)
    rot_in = R.quat_normalize(torch.from_numpy(m["rotation"][..., [3, 0, 1, 2]]))  # xyzw -> wxyz
    names, parents = list(m["names"]), [int(p) for p in m["parents"]]
    offsets = [torch.from_numpy(o) for o in m["offsets"]]
    num = rot_in.shape[0]
    pos = [torch.from_numpy(m["root"])]
    rot = [rot_in[:, 0]]
    for j in range(1, len(names)):
        p = parents[j]
        pos.append(pos[p] + R.quat_rotate(rot[p], offsets[j].expand(num, 3)))
        rot.append(R.quat_mul(rot[p], rot_in[:, j]) if m["is_local"] else rot_in[:, j])
    for name, (parent, offset) in AMP_VIRTUAL_JOINTS.items():
        if parent in names and name not in names:
            k = names.index(parent)
            names.append(name)
            parents.append(k)
            pos.append(pos[k] + R.quat_rotate(rot[k], torch.tensor(offset, dtype=torch.float64).expand(num, 3)))
            rot.append(rot[k])
    positions, rotations = to_zup(torch.stack(pos, 1), torch.stack(rot, 1), up)
    return SourceMotion(path.stem, str(path), m["fps"], names, np.asarray(parents), positions, rotations, dict(meta or {}))
