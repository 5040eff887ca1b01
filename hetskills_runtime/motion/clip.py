"""A motion clip on the SMPL skeleton and the quantities derived from it.

A clip stores only what defines it: ``fps``, the pelvis (root) translation and the local
rotations of the 24 bodies in project body order (see :mod:`..character.skeleton`).
Everything else (global positions and rotations, velocities, hinge angles, contacts) is
derived by :func:`derive`, once, when a library loads.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from ..character import rotations as R
from ..character.kinematics import local_rot_to_hinges, skeleton_fk
from ..character.skeleton import NUM_BODIES, Skeleton, smpl_skeleton
from .foot import foot_sole_heights

CLIP_FORMAT_VERSION = 1


class ClipError(ValueError):
    """A clip or clip file is malformed; the message names the file and the problem."""


@dataclass
class MotionClip:
    fps: float
    root_pos: np.ndarray  # (T, 3) pelvis world position, metres, Z up
    local_rot: np.ndarray  # (T, 24, 4) wxyz; [:, 0] is the pelvis world rotation
    name: str = ""
    source: str = ""
    meta: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.root_pos = np.asarray(self.root_pos, dtype=np.float32)
        self.local_rot = np.asarray(self.local_rot, dtype=np.float32)
        t = self.root_pos.shape[0] if self.root_pos.ndim == 2 else -1
        if self.root_pos.ndim != 2 or self.root_pos.shape[1] != 3:
            raise ClipError(f"clip '{self.name}': root_pos must be (T, 3), got {self.root_pos.shape}")
        if self.local_rot.shape != (t, NUM_BODIES, 4):
            raise ClipError(f"clip '{self.name}': local_rot must be ({t}, {NUM_BODIES}, 4), got {self.local_rot.shape}")
        if t < 2:
            raise ClipError(f"clip '{self.name}': needs at least 2 frames, got {t}")
        if not (np.isfinite(self.fps) and self.fps > 0):
            raise ClipError(f"clip '{self.name}': fps must be positive, got {self.fps}")
        if not (np.isfinite(self.root_pos).all() and np.isfinite(self.local_rot).all()):
            raise ClipError(f"clip '{self.name}': contains NaN or infinite values")

    @property
    def num_frames(self) -> int:
        return self.root_pos.shape[0]

    @property
    def duration(self) -> float:
        """Seconds from the first to the last frame."""
        return (self.num_frames - 1) / self.fps

    def resample(self, fps: float = 30.0) -> "MotionClip":
        """Same motion at ``fps`` (linear for positions, slerp for rotations)."""
        if abs(fps - self.fps) < 1e-6:
            return self
        n = int(np.floor(self.duration * fps + 1e-6)) + 1
        times = np.arange(n) / fps
        src = times * self.fps
        i0 = np.clip(np.floor(src).astype(int), 0, self.num_frames - 1)
        i1 = np.clip(i0 + 1, 0, self.num_frames - 1)
        w = (src - i0).astype(np.float32)
        root = self.root_pos[i0] * (1 - w[:, None]) + self.root_pos[i1] * w[:, None]
        q0, q1 = torch.from_numpy(self.local_rot[i0]), torch.from_numpy(self.local_rot[i1])
        rot = R.quat_slerp(q0, q1, torch.from_numpy(w)[:, None, None]).numpy()
        return MotionClip(fps, root, rot, self.name, self.source, dict(self.meta))

    def frames(self, start: int, end: int) -> "MotionClip":
        """Frames [start, end) as a clip of their own."""
        return MotionClip(self.fps, self.root_pos[start:end], self.local_rot[start:end], self.name, self.source, dict(self.meta))

    def save(self, path: str | Path) -> None:
        path = Path(path)
        tmp = path.with_name(path.name + ".tmp.npz")
        np.savez_compressed(
            tmp,
            format_version=np.int32(CLIP_FORMAT_VERSION),
            fps=np.float64(self.fps),
            root_pos=self.root_pos,
            local_rot=self.local_rot,
            name=np.str_(self.name),
            source=np.str_(self.source),
        )
        tmp.replace(path)

    @classmethod
    def load(cls, path: str | Path) -> "MotionClip":
        path = Path(path)
        try:
            with np.load(path) as data:
                missing = [k for k in ("fps", "root_pos", "local_rot") if k not in data]
                if missing:
                    raise ClipError(f"{path}: not a hetskills clip, missing {', '.join(missing)}")
                return cls(
                    float(data["fps"]),
                    data["root_pos"],
                    data["local_rot"],
                    str(data["name"]) if "name" in data else path.stem,
                    str(data["source"]) if "source" in data else "",
                )
        except ClipError as exc:
            raise exc if str(exc).startswith(str(path)) else ClipError(f"{path}: {exc}") from exc
        except Exception as exc:  # zipfile, pickle and OS errors of a damaged file
            raise ClipError(f"{path}: cannot read clip ({type(exc).__name__}: {exc})") from exc


def segment_bounds(num_frames: int, fps: float, max_seconds: float, overlap_seconds: float) -> list[tuple[int, int]]:
    """Frame ranges [start, end) cutting a take into equal segments of at most ``max_seconds``
    that overlap by about ``overlap_seconds``; a take no longer than ``max_seconds`` stays whole."""
    if not max_seconds > overlap_seconds >= 0:
        raise ValueError(f"segments need max_seconds > overlap_seconds >= 0, got {max_seconds} and {overlap_seconds}")
    duration = (num_frames - 1) / fps
    if duration <= max_seconds:
        return [(0, num_frames)]
    count = math.ceil((duration - overlap_seconds) / (max_seconds - overlap_seconds))
    length = (duration + (count - 1) * overlap_seconds) / count  # <= max_seconds
    stride = length - overlap_seconds
    out = []
    for k in range(count):
        start = int(round(k * stride * fps))
        end = num_frames if k == count - 1 else min(num_frames, start + int(round(length * fps)) + 1)
        out.append((start, end))
    return out


@dataclass
class MotionFrames:
    """Per-frame arrays of a clip (T frames), all float32 numpy, project body order."""

    fps: float
    body_pos: np.ndarray  # (T, 24, 3)
    body_rot: np.ndarray  # (T, 24, 4) global wxyz
    body_vel: np.ndarray  # (T, 24, 3)
    body_angvel: np.ndarray  # (T, 24, 3) world frame
    local_rot: np.ndarray  # (T, 24, 4)
    hinge_pos: np.ndarray  # (T, 69)
    hinge_vel: np.ndarray  # (T, 69)
    contacts: np.ndarray  # (T, 2) left, right foot on the ground (0/1)


def _central_difference(x: np.ndarray, dt: float) -> np.ndarray:
    """Central differences inside, one-sided at the ends (same length as ``x``)."""
    out = np.empty_like(x)
    out[1:-1] = (x[2:] - x[:-2]) / (2 * dt)
    out[0] = (x[1] - x[0]) / dt
    out[-1] = (x[-1] - x[-2]) / dt
    return out


def _wrap(a: np.ndarray) -> np.ndarray:
    return (a + np.pi) % (2 * np.pi) - np.pi


CONTACT_HEIGHT = 0.05  # m, sole height under which a foot may be in contact
CONTACT_SPEED = 0.6  # m/s, horizontal foot speed under which it may be in contact


def derive(clip: MotionClip, skeleton: Skeleton | None = None) -> MotionFrames:
    skel = skeleton or smpl_skeleton()
    dt = 1.0 / clip.fps
    root = torch.from_numpy(clip.root_pos).double()
    local = R.quat_normalize(torch.from_numpy(clip.local_rot).double())
    pos, rot = skeleton_fk(skel, root, local)
    pos_np = pos.numpy()
    vel = _central_difference(pos_np, dt)
    q_prev = torch.cat([rot[:1], rot[:-2], rot[-2:-1]], dim=0)
    q_next = torch.cat([rot[1:2], rot[2:], rot[-1:]], dim=0)
    span = np.full(clip.num_frames, 2.0 * dt)
    span[0] = span[-1] = dt
    angvel = R.quat_to_angular_velocity(q_prev, q_next, 1.0).numpy() / span[:, None, None]
    hinges = local_rot_to_hinges(local).numpy()
    hinge_vel = np.empty_like(hinges)
    hinge_vel[1:-1] = _wrap(hinges[2:] - hinges[:-2]) / (2 * dt)
    hinge_vel[0] = _wrap(hinges[1] - hinges[0]) / dt
    hinge_vel[-1] = _wrap(hinges[-1] - hinges[-2]) / dt
    contacts = foot_contacts(pos, rot, vel)
    f = np.float32
    return MotionFrames(
        clip.fps, pos_np.astype(f), rot.numpy().astype(f), vel.astype(f), angvel.astype(f),
        local.numpy().astype(f), hinges.astype(f), hinge_vel.astype(f), contacts.astype(f),
    )


def foot_contacts(body_pos: torch.Tensor, body_rot: torch.Tensor, body_vel: np.ndarray) -> np.ndarray:
    """(T, 2) contact flags: a foot is down when its sole is near the floor and it moves slowly."""
    soles = foot_sole_heights(body_pos, body_rot).numpy()  # (T, 2)
    from ..character.skeleton import body_index

    speeds = []
    for side in ("L", "R"):
        v = body_vel[:, [body_index(f"{side}_Ankle"), body_index(f"{side}_Toe")], :2]
        speeds.append(np.linalg.norm(v, axis=-1).min(axis=-1))
    speed = np.stack(speeds, axis=-1)
    return ((soles < CONTACT_HEIGHT) & (speed < CONTACT_SPEED)).astype(np.float32)
