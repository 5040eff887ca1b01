"""SMPL-family axis-angle poses (SMPL, SMPL-H, SMPL-X) to project :class:`MotionClip`.

Source conventions
------------------
``poses`` (T, W) holds one axis-angle vector per SMPL joint, in SMPL joint order: joint 0 is
the global orientation in the source world W, every other joint is relative to its
parent. In SMPL's rest pose every joint frame is aligned with W (the model is Y up and
faces +Z). The first 22 joints (66 numbers) are the same in every layout:

=====  ======================================================================
width  layout
=====  ======================================================================
66     body only (22 joints)
72     SMPL: 24 joints, joints 22/23 (Left_Palm/Right_Palm) used as they are
156    SMPL-H: 22 body + 2 x 15 hand joints; hands dropped, palms set to identity
165    SMPL-X: 22 body + jaw + 2 eyes + 2 x 15 hand joints; same as SMPL-H
=====  ======================================================================

Conversion
----------
The project is Z up and faces +X; its body frames are ``M`` times SMPL's, with ``M`` the
map ``(x, y, z) -> (z, x, y)``. A point at SMPL body coordinates ``u`` sits at ``G u`` in
W and at ``A G u`` in the project world, where ``A = I`` if W is Z up (AMASS, ``up="z"``)
and ``A = M`` if W is Y up (``up="y"``). Hence, with ``G`` a SMPL global rotation and
``L`` a SMPL local rotation::

    G_ours = A G M^T        (the pelvis)
    L_ours = M L M^T        (every other joint)

SMPL rotates the body about the pelvis joint ``J0`` (its rest position in the model
frame) and then adds ``trans``: the root transform of SMPL's linear blend skinning is
``[G_0 | J0]``, so the pelvis sits at ``trans + J0`` whatever the root orientation, and
at ``A (trans + J0)`` in the project world. ``J0`` comes from the neutral skeleton: the
subject's ``betas`` are ignored, as are the skeleton's other offsets.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
import torch

from ...character.rotations import axis_angle_to_matrix, matrix_to_quat
from ...character.skeleton import SMPL_INDEX, Skeleton, smpl_skeleton
from ..clip import ClipError, MotionClip

# Y-up -> Z-up: (x, y, z) -> (z, x, y), the same map as skeleton.yup_to_zup.
M_YUP_TO_ZUP = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])

POSE_LAYOUTS: dict[int, str] = {
    66: "SMPL body (22 joints)",
    72: "SMPL (24 joints)",
    156: "SMPL-H (52 joints)",
    165: "SMPL-X (55 joints)",
}
NUM_BODY_JOINTS = 22  # joints shared by all layouts
NUM_SMPL_JOINTS = 24

Up = Literal["z", "y"]


def world_map(up: Up) -> np.ndarray:
    """``A``: the source world to the project world (Z up)."""
    if up == "z":
        return np.eye(3)
    if up == "y":
        return M_YUP_TO_ZUP.copy()
    raise ValueError(f"up must be 'z' or 'y', got {up!r}")


def _accepted_widths() -> str:
    return ", ".join(f"{w} ({name})" for w, name in POSE_LAYOUTS.items())


def check_pose_arrays(
    where: str,
    poses: object,
    trans: object,
    *,
    poses_key: str = "poses",
    trans_key: str = "trans",
) -> tuple[np.ndarray, np.ndarray]:
    """``poses`` and ``trans`` as float64 arrays, or a :class:`ClipError` ``"{where}: ..."``.

    Checks: ``poses`` is (T, W) with W a known layout width, ``trans`` is (T, 3), T >= 2,
    every value finite. ``poses_key``/``trans_key`` name the arrays in the messages.
    """
    try:
        poses = np.asarray(poses, dtype=np.float64)
        trans = np.asarray(trans, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ClipError(f"{where}: {poses_key} and {trans_key} must be numeric arrays ({exc})") from None
    if poses.ndim != 2:
        raise ClipError(f"{where}: {poses_key} must be (frames, width), got shape {poses.shape}")
    if poses.shape[1] not in POSE_LAYOUTS:
        raise ClipError(
            f"{where}: {poses_key} has width {poses.shape[1]}, not an SMPL pose layout; "
            f"accepted widths: {_accepted_widths()}"
        )
    if trans.shape != (poses.shape[0], 3):
        raise ClipError(
            f"{where}: {trans_key} has shape {trans.shape} but {poses_key} has shape {poses.shape}; "
            f"expected {trans_key} ({poses.shape[0]}, 3)"
        )
    if poses.shape[0] < 2:
        raise ClipError(f"{where}: needs at least 2 frames, got {poses.shape[0]}")
    for key, arr in ((poses_key, poses), (trans_key, trans)):
        bad = ~np.isfinite(arr).all(axis=1)
        if bad.any():
            first = int(np.argmax(bad))
            raise ClipError(f"{where}: {key} has NaN or infinite values in {int(bad.sum())} frames (first: frame {first})")
    return poses, trans


def check_framerate(where: str, key: str, value: object) -> float:
    """A frame rate stored as a scalar or 1-element array, checked finite and positive."""
    arr = np.asarray(value)
    try:
        fps = float(arr.reshape(-1)[0]) if arr.size == 1 else float("nan")
    except (TypeError, ValueError):
        fps = float("nan")
    if not (np.isfinite(fps) and fps > 0):
        raise ClipError(f"{where}: {key} must be one positive number (frames per second), got {value!r}")
    return fps


def smpl_joint_axis_angles(poses: np.ndarray) -> np.ndarray:
    """(T, W) layout-dependent poses -> (T, 24, 3) SMPL joints, hands dropped (palms identity
    unless the layout is SMPL's own 72)."""
    frames, width = poses.shape
    kept = NUM_SMPL_JOINTS if width == 72 else NUM_BODY_JOINTS
    aa = np.zeros((frames, NUM_SMPL_JOINTS, 3))
    aa[:, :kept] = poses[:, : 3 * kept].reshape(frames, kept, 3)
    return aa


def smpl_pose_to_clip(
    poses_aa: np.ndarray,
    trans: np.ndarray,
    fps: float,
    *,
    up: Up = "z",
    name: str = "",
    source: str = "",
    skeleton: Skeleton | None = None,
) -> MotionClip:
    """A project clip from SMPL-family poses (see the module docstring for the maths).

    ``poses_aa`` (T, 66 | 72 | 156 | 165) axis-angle in SMPL joint order, ``trans`` (T, 3)
    SMPL translation in metres, ``up`` the source world's up axis. ``skeleton`` (default the
    neutral SMPL skeleton) supplies the pelvis rest offset. Errors are :class:`ClipError`
    naming ``source`` (or ``name``).
    """
    where = source or name or "SMPL pose"
    poses, trans = check_pose_arrays(where, poses_aa, trans)
    if not (np.isfinite(fps) and fps > 0):
        raise ClipError(f"{where}: fps must be a positive number, got {fps!r}")
    a = world_map(up)
    m = M_YUP_TO_ZUP
    smpl_rot = axis_angle_to_matrix(torch.from_numpy(smpl_joint_axis_angles(poses))).numpy()
    ours = m @ smpl_rot @ m.T
    ours[:, 0] = a @ smpl_rot[:, 0] @ m.T
    quats = matrix_to_quat(torch.from_numpy(ours)).numpy()
    skel = skeleton or smpl_skeleton()
    pelvis_rest = m.T @ skel.offsets[0]  # J0 in the SMPL model frame (Y up)
    root_pos = (trans + pelvis_rest) @ a.T
    meta = {"smpl_layout": POSE_LAYOUTS[poses.shape[1]], "source_up": up}
    return MotionClip(float(fps), root_pos, quats[:, list(SMPL_INDEX)], name=name, source=source, meta=meta)
