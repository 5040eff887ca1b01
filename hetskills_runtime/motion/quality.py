"""Retargeting quality: per-clip measurements (stored beside each clip) and a per-dataset report.

Definitions (what ``hetskills data check`` prints):
- joint error: distance between each mapped SMPL body and its source joint, per frame.
  *proportioned*: against the source re-proportioned to SMPL bone lengths (what the IK
  targets; see :func:`~.retarget.proportioned_targets`); *uniform*: against the source
  scaled by a single factor, which also counts the skeletons' differing proportions.
- foot sliding: horizontal travel of a foot's sole centre between consecutive frames in
  which the source foot is planted (cm/frame).
- penetration: depth of the lowest sole point below the floor, mean over frames and max.
- floating: height of a planted foot's lowest sole point above the floor (mean).
- heel lift: height of the heel box's lowest point above the toe box's, on frames where the
  whole source foot (ankle and toe joints) is planted (mean; 0 is a flat foot).
- lying: the share of a take's frames in which the body lies along the floor: pelvis -> head
  and pelvis -> mid-knees both within ``LYING_TILT_DEG`` of horizontal (a crawl's thighs
  point down; a bow lifts the trunk part of the time). A take is flagged above
  ``LYING_FLAG_FRACTION``: an upright source imported with the wrong up axis lies for all of
  it, while the built library's floor work (LAFAN1 ground, falls, SAMP lie-down, DeepMimic
  crawl, roll, get-up) lies for at most 47% of a take.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from ..character.kinematics import skeleton_fk
from ..character.skeleton import body_index, smpl_skeleton
from .clip import MotionClip
from .foot import heel_and_toe_heights, sole_points_matrix
from .retarget import RetargetResult, SourceMotion

RECORD_DIR = "retarget"
LYING_TILT_DEG = 20.0
LYING_FLAG_FRACTION = 0.8


def _near_horizontal(start: np.ndarray, end: np.ndarray) -> np.ndarray:
    d = end - start
    return np.abs(d[:, 2]) < np.sin(np.radians(LYING_TILT_DEG)) * np.linalg.norm(d, axis=-1)


def lying_fraction(body_pos: np.ndarray) -> float:
    """Share of frames of ``body_pos`` (T, 24, 3; Z up) in which the body lies along the floor."""
    pelvis, head = body_pos[:, body_index("Pelvis")], body_pos[:, body_index("Head")]
    knees = 0.5 * (body_pos[:, body_index("L_Knee")] + body_pos[:, body_index("R_Knee")])
    return float((_near_horizontal(pelvis, head) & _near_horizontal(pelvis, knees)).mean())


def clips_lying_fraction(paths: list[Path]) -> float:
    """:func:`lying_fraction` over all frames of the clip files of one take (raises ClipError)."""
    frames = []
    for path in paths:
        clip = MotionClip.load(path)
        pos, _ = skeleton_fk(smpl_skeleton(), torch.from_numpy(clip.root_pos).double(), torch.from_numpy(clip.local_rot).double())
        frames.append(pos.numpy())
    return lying_fraction(np.concatenate(frames))


def quality_record(result: RetargetResult, source: SourceMotion) -> dict[str, np.ndarray]:
    """Arrays saved as ``retarget/<id>.npz``: measurements plus what ``--compare`` draws."""
    bodies = result.mapped_bodies
    smpl = result.smpl_positions[:, bodies]
    err_prop = (smpl - result.source_targets).norm(dim=-1)
    src_idx = [source.joint_names.index(n) for n in result.source_joint_names]
    uniform = source.positions[:, src_idx].to(smpl.dtype) * result.scale
    uniform[..., 2] += result.lift
    err_uni = (smpl - uniform).norm(dim=-1)
    soles = sole_points_matrix(result.smpl_positions, result.smpl_rotations)  # (T, 4, 4, 3)
    z = soles[..., 2]
    centre = torch.stack([soles[:, 0:2].flatten(1, 2).mean(1), soles[:, 2:4].flatten(1, 2).mean(1)], 1)  # (T, 2, 3)
    planted = result.source_contacts
    heel, toe = heel_and_toe_heights(z)  # (T, 2) each
    lowest = torch.minimum(heel, toe)
    step = (centre[1:, :, :2] - centre[:-1, :, :2]).norm(dim=-1)
    both = planted[1:] & planted[:-1]
    all_pos = source.positions.to(smpl.dtype) * result.scale
    all_pos[..., 2] += result.lift
    f16 = np.float16
    return {
        "error_proportioned": err_prop.numpy().astype(f16),
        "error_uniform": err_uni.numpy().astype(f16),
        "slide": step[both].numpy().astype(np.float32),
        "lowest_sole": lowest.min(-1).values.numpy().astype(np.float32),
        "planted_height": lowest[planted].numpy().astype(np.float32),
        "heel_lift": (heel - toe)[result.source_flat_contacts].numpy().astype(np.float32),
        "source_positions": all_pos.numpy().astype(np.float32),
        "source_parents": np.asarray(source.parents, dtype=np.int32),
        "mapped_bodies": np.asarray(bodies, dtype=np.int32),
        "fps": np.float64(source.fps),
        "scale": np.float64(result.scale),
        "lying_fraction": np.float64(lying_fraction(result.smpl_positions.numpy())),
    }


def save_record(path: Path, record: dict[str, np.ndarray]) -> None:
    tmp = path.with_name(path.name + ".tmp.npz")
    np.savez_compressed(tmp, **record)
    tmp.replace(path)


@dataclass
class DatasetQuality:
    dataset: str
    clips: int
    mean_error_cm: float
    p95_error_cm: float
    mean_error_uniform_cm: float
    slide_cm_per_frame: float
    penetration_mean_cm: float
    penetration_max_cm: float
    floating_mean_cm: float
    heel_lift_mean_cm: float  # nan when no record has it (built before heel lift was measured)


TARGET_MEAN_ERROR_CM = {
    "bandai-namco-1": 3.0, "bandai-namco-2-subset": 3.0, "deepmimic": 4.0, "cmu-sample": 4.0, "lafan1": 3.0, "samp-unihsi": 4.0,
}
TARGET_PENETRATION_CM = 2.0


def summarize(dataset: str, records: list[dict[str, np.ndarray]]) -> DatasetQuality:
    def cat(key: str) -> np.ndarray:
        return np.concatenate([np.asarray(r[key], dtype=np.float64).ravel() for r in records if key in r] or [np.zeros(0)])

    err, uni = cat("error_proportioned") * 100, cat("error_uniform") * 100
    slide = cat("slide") * 100
    lowest = cat("lowest_sole") * 100
    planted = cat("planted_height") * 100
    pen = np.maximum(-lowest, 0.0)
    heel = cat("heel_lift") * 100
    return DatasetQuality(
        dataset, len(records), float(err.mean()), float(np.percentile(err, 95)), float(uni.mean()),
        float(slide.mean()) if slide.size else 0.0, float(pen.mean()), float(pen.max()),
        float(np.maximum(planted, 0).mean()) if planted.size else 0.0,
        float(heel.mean()) if heel.size else float("nan"),
    )
