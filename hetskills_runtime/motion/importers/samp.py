"""SAMP motion files (``*.pkl``, MoSh++ SMPL-X fits of the SAMP captures).

A SAMP pkl is a pickled dict with ``pose_est_fullposes`` (T, 165, SMPL-X layout, axis-angle),
``pose_est_trans`` (T, 3, metres) and ``mocap_framerate``. SAMP's world is Y up, so the
conversion defaults to ``up="y"``. Older files are Python-2 pickles; they are read with
``encoding="latin1"`` when the default decoding fails.

Unpickling runs code named by the file, so this loader uses a restricted unpickler that
only builds what a pickle of numpy arrays needs (ndarrays, dtypes, scalars, dicts); any
other reference is refused with a :class:`ClipError`.
"""

from __future__ import annotations

from pathlib import Path

from ..clip import ClipError, MotionClip
from . import restricted_pickle
from .smpl_pose import Up, check_framerate, check_pose_arrays, smpl_pose_to_clip

SAMP_KEYS = ("pose_est_fullposes", "pose_est_trans", "mocap_framerate")
_EXPECTED = "a SAMP file has pose_est_fullposes, pose_est_trans and mocap_framerate"


def _read_dict(path: Path) -> dict:
    return restricted_pickle.read_dict(path, npy=False, kind="SAMP pickle", not_dict=f"the dict of a SAMP file ({_EXPECTED})")


def load_samp(path: str | Path, *, up: Up = "y") -> MotionClip:
    """One SAMP pkl as a project clip at its own frame rate (SMPL-X hands, jaw, eyes dropped).

    ``up`` is the source world's up axis (SAMP: Y). The clip is named after the file stem;
    its ``source`` is the path. Errors are :class:`ClipError` naming the file and problem.
    """
    path = Path(path)
    data = _read_dict(path)
    missing = [f"'{k}'" for k in SAMP_KEYS if k not in data]
    if missing:
        raise ClipError(f"{path}: missing {' and '.join(missing)} ({_EXPECTED})")
    fps = check_framerate(str(path), "mocap_framerate", data["mocap_framerate"])
    poses, trans = check_pose_arrays(
        str(path), data["pose_est_fullposes"], data["pose_est_trans"],
        poses_key="pose_est_fullposes", trans_key="pose_est_trans",
    )
    clip = smpl_pose_to_clip(poses, trans, fps, up=up, name=path.stem, source=str(path))
    clip.meta["format"] = "samp"
    return clip
