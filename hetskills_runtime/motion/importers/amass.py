"""AMASS motion files (``*_poses.npz`` SMPL-H, ``*_stageii.npz`` SMPL-X).

An AMASS motion npz holds ``poses`` (T, 156 or 165, axis-angle, SMPL joint order),
``trans`` (T, 3, metres) and the frame rate as ``mocap_framerate`` (SMPL-H releases) or
``mocap_frame_rate`` (SMPL-X releases). AMASS's world is Z up (the Y-up SMPL model is
stood up by the root orientation), so the conversion uses ``up="z"``. ``betas`` are ignored:
clips use the neutral SMPL skeleton.
"""

from __future__ import annotations

import zipfile
import zlib
from pathlib import Path

import numpy as np

from ..clip import ClipError, MotionClip
from .smpl_pose import check_framerate, check_pose_arrays, smpl_pose_to_clip

AMASS_FPS_KEYS = ("mocap_framerate", "mocap_frame_rate")
_EXPECTED = "an AMASS file has poses, trans and mocap_framerate or mocap_frame_rate"
_SHAPE_ONLY_KEYS = {"betas", "gender", "num_betas", "surface_model_type", "dmpls"}


def _open_npz(path: Path) -> np.lib.npyio.NpzFile:
    try:
        data = np.load(path, allow_pickle=False)
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
        raise ClipError(f"{path}: cannot read as an AMASS npz ({exc})") from None
    if not isinstance(data, np.lib.npyio.NpzFile):
        raise ClipError(f"{path}: is a single .npy array, not an AMASS npz ({_EXPECTED})")
    return data


def _missing_keys(path: Path, keys: set[str]) -> list[str]:
    """Names of the required AMASS entries absent from ``keys`` (empty if complete)."""
    if "betas" in keys and keys <= _SHAPE_ONLY_KEYS:
        raise ClipError(
            f"{path}: is an AMASS shape file (body shape 'betas' only, no motion); "
            "load the motion files beside it (*_poses.npz or *_stageii.npz)"
        )
    missing = [f"'{k}'" for k in ("poses", "trans") if k not in keys]
    if not any(k in keys for k in AMASS_FPS_KEYS):
        missing.append("'mocap_framerate' or 'mocap_frame_rate'")
    return missing


def _get(path: Path, data: np.lib.npyio.NpzFile, key: str) -> np.ndarray:
    try:
        return data[key]
    except (ValueError, EOFError, OSError, zipfile.BadZipFile, zlib.error) as exc:  # an object array with allow_pickle=False, a damaged member
        raise ClipError(f"{path}: cannot read '{key}' ({exc})") from None


def load_amass(path: str | Path) -> MotionClip:
    """One AMASS motion file as a project clip at its own frame rate.

    The clip is named after the file stem; its ``source`` is the path. Errors are
    :class:`ClipError` with one line naming the file and the problem (missing keys, shape
    mismatch, non-finite values, an unknown pose layout, a shape-only file).
    """
    path = Path(path)
    with _open_npz(path) as data:
        missing = _missing_keys(path, set(data.files))
        if missing:
            raise ClipError(f"{path}: missing {' and '.join(missing)} ({_EXPECTED})")
        fps_key = next(k for k in AMASS_FPS_KEYS if k in data.files)
        fps = check_framerate(str(path), fps_key, _get(path, data, fps_key))
        poses, trans = check_pose_arrays(str(path), _get(path, data, "poses"), _get(path, data, "trans"))
    clip = smpl_pose_to_clip(poses, trans, fps, up="z", name=path.stem, source=str(path))
    clip.meta["format"] = "amass"
    return clip
