"""Fitting the furniture a clip was captured with from the motion alone.

The SAMP-derived sitting clips carry no chair. Where the character sits, the seat must be:

- **seated frames**: the pelvis within ``seated_margin`` of its lowest height in the clip and
  moving slower than ``seated_speed``; runs of them shorter than ``min_seated_seconds`` are
  dropped, and runs whose pelvis rests more than ``same_seat_distance`` apart are different seats;
- **seat height**: the median, over a run, of the lowest point of the humanoid's pelvis geom and
  of the hip ends of its thigh capsules (exact geometry of the simulated humanoid; the knee ends
  hang lower than the seat when the seat is below knee height), less ``seat_clearance``;
- **yaw**: the pelvis heading while seated (the sitter faces the chair's ``forward``);
- **position**: the backrest's inner face ``back_clearance`` behind the rearmost point of the
  pelvis and trunk geoms, so the seat lies under the thighs and a leaning sitter meets the back;
- **depth**: the default :class:`~..sim.scene.Chair` seat, 0.6 x 0.45 m, for every seat. The SAMP
  sitters lean back, their pelvis joint resting 0.2-0.5 m ahead of the backrest (median 0.33 m): on a
  0.45 m seat it sat within 5 cm of the front edge for 40% of the seated runs, past it for 15%, and
  the tracker slid off. Of the depths tried (``docs/motion_foundation.md``) 0.6 m kept the most
  sitters on the seat; a seat fitted to end short of each sitter's knees (0.45-0.75 m) kept fewer.

The result is a list of :class:`~..sim.scene.Chair` dicts in the clip's world frame, stored in
the clip's manifest entry (``scene``) and loaded into the training and evaluation worlds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import mujoco
import numpy as np
import torch

from ..character import rotations as R
from ..character.kinematics import local_rot_to_hinges
from ..character.mjcf import humanoid_mjcf
from ..character.skeleton import BODY_NAMES
from ..sim.scene import CHAIR_BACK_THICKNESS, Chair
from .clip import MotionClip, derive

# Bump when fitting changes what it returns: the build refits (re-imports) the sitting clips.
SCENE_FIT_VERSION = 3  # 3: 0.6 m deep seats

# The fitted chairs are the simulator's default chair (sim/scene.py Chair).
SEAT_DEPTH, SEAT_WIDTH = Chair.model_fields["seat_size"].default
BACK_THICKNESS = CHAIR_BACK_THICKNESS
# The fixed couch footprint (a platform; sim/clip_scene.py): long and wide enough for a lying SMPL body.
COUCH_LENGTH = 2.0
COUCH_WIDTH = 0.8


@dataclass(frozen=True)
class ChairFitConfig:
    seated_margin: float = 0.06  # m above the clip's lowest pelvis height
    seated_speed: float = 0.25  # m/s, pelvis horizontal speed
    min_seated_seconds: float = 1.0
    same_seat_distance: float = 0.3  # m between the pelvis rest points of two runs
    seat_clearance: float = 0.01  # m: the seat a little below the thighs, never above them
    back_clearance: float = 0.03  # m between the trunk and the backrest
    min_drop: float = 0.25  # m: the lowest pelvis height must be this far below the clip's highest


@lru_cache(maxsize=1)
def _model() -> tuple[mujoco.MjModel, np.ndarray, list[tuple[int, bool]], list[int]]:
    m = mujoco.MjModel.from_xml_string(humanoid_mjcf())
    hinges = np.array([m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, f"{b}_{a}")] for b in BODY_NAMES[1:] for a in "xyz"])
    body = {name: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, name) for name in BODY_NAMES}
    # (geom, is a thigh): pelvis geoms count whole, thigh capsules only at their hip end (_seat_contact_height).
    seat_geoms = [(g, m.geom_bodyid[g] != body["Pelvis"]) for g in range(m.ngeom)
                  if m.geom_bodyid[g] in {body["Pelvis"], body["L_Hip"], body["R_Hip"]}]
    trunk_geoms = [g for g in range(m.ngeom) if m.geom_bodyid[g] in {body[b] for b in ("Pelvis", "Torso", "Spine", "Chest")}]
    return m, hinges, seat_geoms, trunk_geoms


def _extent(d: mujoco.MjData, m: mujoco.MjModel, geom: int, direction: np.ndarray) -> float:
    """How far geom ``geom`` reaches along unit ``direction`` (max of x . direction over the geom)."""
    centre = d.geom_xpos[geom]
    size = m.geom_size[geom]
    axes = d.geom_xmat[geom].reshape(3, 3)
    kind = m.geom_type[geom]
    if kind == mujoco.mjtGeom.mjGEOM_CAPSULE:
        return float(centre @ direction + abs(axes[:, 2] @ direction) * size[1] + size[0])
    if kind == mujoco.mjtGeom.mjGEOM_SPHERE:
        return float(centre @ direction + size[0])
    if kind == mujoco.mjtGeom.mjGEOM_BOX:
        return float(centre @ direction + np.abs(axes.T @ direction) @ size[:3])
    return float(centre @ direction)


def _seat_contact_height(d: mujoco.MjData, m: mujoco.MjModel, geom: int, thigh: bool) -> float:
    """Lowest point of a pelvis geom, or of the hip-end sphere of a thigh capsule."""
    if not thigh or m.geom_type[geom] != mujoco.mjtGeom.mjGEOM_CAPSULE:
        return -_extent(d, m, geom, np.array([0.0, 0.0, -1.0]))
    axis = d.geom_xmat[geom].reshape(3, 3)[:, 2]
    ends = [d.geom_xpos[geom] + sign * m.geom_size[geom][1] * axis for sign in (-1.0, 1.0)]
    joint = d.xpos[m.geom_bodyid[geom]]
    near = min(ends, key=lambda p: float(np.linalg.norm(p - joint)))
    return float(near[2] - m.geom_size[geom][0])


def true_runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """[start, end) of each run of True."""
    edges = np.diff(np.concatenate([[0], np.asarray(mask, dtype=np.int8), [0]]))
    return list(zip(np.flatnonzero(edges == 1).tolist(), np.flatnonzero(edges == -1).tolist()))


def _heading(root_rot: np.ndarray) -> np.ndarray:
    """Yaw (rad) of the pelvis' forward (+x) axis, per frame."""
    forward = R.quat_rotate(torch.from_numpy(root_rot).double(), torch.tensor([1.0, 0.0, 0.0], dtype=torch.float64).expand(len(root_rot), 3))
    return torch.atan2(forward[:, 1], forward[:, 0]).numpy()


def _pelvis_speed(clip: MotionClip) -> np.ndarray:
    """(T,) horizontal pelvis speed (m/s), 0 at the first frame."""
    speed = np.zeros(clip.num_frames)
    speed[1:] = np.linalg.norm(np.diff(clip.root_pos[:, :2], axis=0), axis=1) * clip.fps
    return speed


def seated_runs(clip: MotionClip, cfg: ChairFitConfig | None = None) -> list[tuple[int, int]]:
    """Frame ranges [start, end) in which the clip sits (see the module docstring)."""
    cfg = cfg or ChairFitConfig()
    z = clip.root_pos[:, 2]
    if z.max() - z.min() < cfg.min_drop:
        return []
    speed = _pelvis_speed(clip)
    mask = (z < z.min() + cfg.seated_margin) & (speed < cfg.seated_speed)
    return [(a, b) for a, b in true_runs(mask) if (b - a) / clip.fps >= cfg.min_seated_seconds]


@dataclass(frozen=True)
class CouchFitConfig:
    lying_pelvis: float = 0.55  # m: the pelvis below this ...
    lying_head: float = 0.65  # ... and the head below this: lying, not sitting (the seated head is above 0.9 m)
    lying_speed: float = 0.25  # m/s, pelvis horizontal speed
    min_lying_seconds: float = 1.0
    surface_clearance: float = 0.01  # m: the surface a little below the back, never above it


def lying_frames(clip: MotionClip, cfg: CouchFitConfig | None = None, body_pos: np.ndarray | None = None) -> np.ndarray:
    """(T,) frames in which the clip lies (pelvis and head low, pelvis slow), in runs of at least
    ``min_lying_seconds``; ``body_pos`` is ``derive(clip).body_pos`` when the caller has it."""
    cfg = cfg or CouchFitConfig()
    pos = derive(clip).body_pos if body_pos is None else body_pos
    head = BODY_NAMES.index("Head")
    speed = _pelvis_speed(clip)
    mask = (pos[:, 0, 2] < cfg.lying_pelvis) & (pos[:, head, 2] < cfg.lying_head) & (speed < cfg.lying_speed)
    keep = np.zeros_like(mask)
    for a, b in true_runs(mask):
        if (b - a) / clip.fps >= cfg.min_lying_seconds:
            keep[a:b] = True
    return keep


def fit_couch(clip: MotionClip, cfg: CouchFitConfig | None = None, name: str = "couch") -> list[dict]:
    """The couch the clip lies on, as a :class:`~..sim.scene.Platform` dict (world frame), or [].

    Its top is the median lowest point of the trunk and head geoms while lying, less the
    clearance; its long axis runs along the lying body (pelvis to head); its fixed
    footprint (COUCH_LENGTH x COUCH_WIDTH) is centred on the lying bodies' extent.
    """
    cfg = cfg or CouchFitConfig()
    all_pos = derive(clip).body_pos
    frames = np.flatnonzero(lying_frames(clip, cfg, all_pos))
    if len(frames) == 0:
        return []
    pos = all_pos[frames]
    head = BODY_NAMES.index("Head")
    axis = np.median(pos[:, head, :2] - pos[:, 0, :2], axis=0)
    axis = axis / max(float(np.linalg.norm(axis)), 1e-9)
    across = np.array([-axis[1], axis[0]])
    flat = pos[..., :2].reshape(-1, 2)
    along_span = (flat @ axis).min(), (flat @ axis).max()
    across_span = (flat @ across).min(), (flat @ across).max()
    centre = axis * sum(along_span) / 2 + across * sum(across_span) / 2
    m, hinge_adr, _, trunk_geoms = _model()
    body = {n: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, n) for n in ("Neck", "Head")}
    geoms = trunk_geoms + [g for g in range(m.ngeom) if m.geom_bodyid[g] in body.values()]
    d = mujoco.MjData(m)
    hinges = local_rot_to_hinges(torch.from_numpy(clip.local_rot).double()).numpy()
    lowest = []
    for f in frames[:: max(1, len(frames) // 60)]:
        d.qpos[:3] = clip.root_pos[f]
        d.qpos[3:7] = clip.local_rot[f, 0]
        d.qpos[hinge_adr] = hinges[f]
        mujoco.mj_kinematics(m, d)
        lowest.append(min(-_extent(d, m, g, np.array([0.0, 0.0, -1.0])) for g in geoms))
    height = float(np.median(lowest)) - cfg.surface_clearance
    return [{
        "kind": "platform", "name": name, "size": [COUCH_LENGTH, COUCH_WIDTH, round(height, 4)],
        "position": [round(float(centre[0]), 4), round(float(centre[1]), 4), 0.0],
        "yaw": round(float(math.atan2(axis[1], axis[0])), 4),
    }]


def fit_scene(clip: MotionClip, kind: str) -> list[dict]:
    """What a clip rests on: ``kind`` "chair" (:func:`fit_chairs`) or "couch" (:func:`fit_couch`)."""
    if kind == "chair":
        return fit_chairs(clip, name="chair")
    if kind == "couch":
        return fit_couch(clip, name="couch")
    raise ValueError(f"scene fit kind must be 'chair' or 'couch', got {kind!r}")


def seated_on(clip: MotionClip, seat_height: float, cfg: ChairFitConfig | None = None, above_seat: float = 0.22) -> np.ndarray:
    """(T,) frames in which the clip sits on a seat of ``seat_height``: the pelvis less than
    ``above_seat`` above it (seated: about 0.16 m; standing: 0.5 m) and slow. Works on a segment
    that starts or ends seated, where :func:`seated_runs` has no standing height to compare."""
    cfg = cfg or ChairFitConfig()
    speed = _pelvis_speed(clip)
    return (clip.root_pos[:, 2] < seat_height + above_seat) & (speed < cfg.seated_speed)


def fit_chairs(clip: MotionClip, cfg: ChairFitConfig | None = None, name: str = "chair") -> list[dict]:
    """The chairs the clip sits on, as :class:`~..sim.scene.Chair` field dicts (world frame)."""
    cfg = cfg or ChairFitConfig()
    runs = seated_runs(clip, cfg)
    if not runs:
        return []
    m, hinge_adr, seat_geoms, trunk_geoms = _model()
    d = mujoco.MjData(m)
    hinges = local_rot_to_hinges(torch.from_numpy(clip.local_rot).double()).numpy()
    heading = _heading(clip.local_rot[:, 0])
    seats: list[dict] = []  # merged per seat: frames, rest points
    for a, b in runs:
        rest = np.median(clip.root_pos[a:b, :2], axis=0)
        seat = next((s for s in seats if np.linalg.norm(s["rest"] - rest) < cfg.same_seat_distance), None)
        if seat is None:
            seats.append({"rest": rest, "frames": list(range(a, b))})
        else:
            seat["frames"] += list(range(a, b))
    chairs = []
    for k, seat in enumerate(seats):
        frames = np.asarray(seat["frames"])
        yaw = float(np.angle(np.exp(1j * heading[frames]).mean()))
        forward = np.array([math.cos(yaw), math.sin(yaw), 0.0])
        lowest, rear = [], []
        for f in frames[:: max(1, len(frames) // 60)]:  # about 60 frames per seat suffice for medians
            d.qpos[:3] = clip.root_pos[f]
            d.qpos[3:7] = clip.local_rot[f, 0]
            d.qpos[hinge_adr] = hinges[f]
            mujoco.mj_kinematics(m, d)
            lowest.append(min(_seat_contact_height(d, m, g, thigh) for g, thigh in seat_geoms))
            pelvis = clip.root_pos[f]
            rear.append(max(_extent(d, m, g, -forward) + pelvis @ forward for g in trunk_geoms))
        seat_height = float(np.median(lowest)) - cfg.seat_clearance
        back_face = float(np.percentile(rear, 95)) + cfg.back_clearance  # distance behind the pelvis
        pelvis_xy = np.median(clip.root_pos[frames, :2], axis=0)
        centre = pelvis_xy + forward[:2] * (SEAT_DEPTH / 2 - BACK_THICKNESS - back_face)
        chairs.append({
            "kind": "chair", "name": f"{name}{k}" if len(seats) > 1 else name,
            "position": [round(float(centre[0]), 4), round(float(centre[1]), 4), 0.0],
            "yaw": round(yaw, 4), "seat_height": round(seat_height, 4), "seat_size": [SEAT_DEPTH, SEAT_WIDTH],
        })
    return chairs
