"""Three-point trajectories (head and both hands) from recorded headset data, resampled to a control rate.

Two file formats, both in the simulation's world frame (Z up, metres, seconds; a quaternion is
``wxyz``, the world orientation of the SMPL Head / L_Hand / R_Hand body, identity = that body in
the rest pose of a character facing +x):

- ``.npz``: ``head``, ``left_hand``, ``right_hand`` arrays (T, 7) = position xyz, quaternion wxyz,
  and either ``fps`` (a scalar: sample k at k / fps s) or ``time`` (T,) seconds, strictly increasing;
- ``.csv``: a header row naming the :data:`CSV_COLUMNS` (22 columns, any order), one sample a row,
  ``time`` in seconds, strictly increasing.

:func:`load_three_point` reads either, normalises the quaternions and resamples to ``fps``
(linear for positions, slerp for rotations) on the grid ``0, 1/fps, ...`` from the first sample
(which is time 0; a last partial step is dropped). Velocities follow the motion library's clips
(:func:`~hetskills_runtime.motion.clip.derive`): world frame, central differences inside and
one-sided at the ends, the angular velocity that of ``q_next q_prev^-1``. Bad input raises
:class:`ThreePointError` (a ``ValueError``) naming the file, the array or row and column, and what
was expected.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torch import Tensor

from ..character import rotations as R
from .clip import _central_difference

POINTS = ("head", "left_hand", "right_hand")
"""The tracked points in file order; the bodies they are: Head, L_Hand, R_Hand."""
_COMPONENTS = ("x", "y", "z", "qw", "qx", "qy", "qz")
CSV_COLUMNS = ("time",) + tuple(f"{p}_{c}" for p in POINTS for c in _COMPONENTS)
_MIN_NORM = 1e-6


class ThreePointError(ValueError):
    """A headset file that cannot be read as a three-point trajectory."""


@dataclass
class ThreePointMotion:
    """A resampled trajectory: T frames at ``fps``, the points in :data:`POINTS` order (float32)."""

    source: str
    fps: float
    pos: Tensor  # (T, 3, 3) world positions, m
    rot: Tensor  # (T, 3, 4) world rotations, wxyz
    vel: Tensor  # (T, 3, 3) m/s
    angvel: Tensor  # (T, 3, 3) rad/s, world frame

    @property
    def duration(self) -> float:
        return (self.pos.shape[0] - 1) / self.fps

    def state(self, times) -> tuple[Tensor, Tensor, Tensor, Tensor]:
        """(pos, rot, vel, angvel), each (B, 3, .), at ``times`` (B,) s, clamped to [0, duration]:
        linear between frames, slerp for the rotations (as :meth:`MotionLibrary.state`)."""
        t = torch.as_tensor(times, dtype=torch.float64).reshape(-1).clamp(0.0, self.duration)
        frame = t * self.fps
        last = self.pos.shape[0] - 1
        f0 = frame.floor().long().clamp(max=last)
        f1 = (f0 + 1).clamp(max=last)
        w = (frame - f0.double()).clamp(0.0, 1.0).float()[:, None, None]
        lerp = lambda x: x[f0] + (x[f1] - x[f0]) * w  # noqa: E731
        return lerp(self.pos), R.quat_slerp(self.rot[f0], self.rot[f1], w), lerp(self.vel), lerp(self.angvel)


def load_three_point(path: str | Path, fps: float) -> ThreePointMotion:
    """The trajectory of a ``.npz`` or ``.csv`` headset file, resampled to ``fps`` (the control rate)."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in (".npz", ".csv"):
        raise ThreePointError(f"{path}: unknown extension {path.suffix or '(none)'!r}; expected a .npz or .csv head/hands file")
    if not path.is_file():
        raise ThreePointError(f"{path}: no such file (a .{suffix[1:]} head/hands file was expected)")
    time, pose = _read_npz(path) if suffix == ".npz" else _read_csv(path)
    return resample(time, pose, fps, str(path))


def resample(time: np.ndarray, pose: np.ndarray, fps: float, source: str = "<array>") -> ThreePointMotion:
    """``pose`` (T, 3, 7) sampled at ``time`` (T,) s (checked: strictly increasing, T >= 2, unit
    quaternions) on the grid ``time[0] + k / fps``, with the velocities of the module doc."""
    time = np.asarray(time, np.float64) - float(time[0])
    frames = int(math.floor(time[-1] * fps + 1e-6)) + 1
    if frames < 2:
        raise ThreePointError(f"{source}: spans {time[-1]:g} s; expected at least one control step ({1.0 / fps:g} s)")
    grid = np.arange(frames, dtype=np.float64) / fps
    pos = np.stack([np.stack([np.interp(grid, time, pose[:, p, c]) for c in range(3)], -1) for p in range(3)], 1)
    seg = np.clip(np.searchsorted(time, grid, side="right") - 1, 0, len(time) - 2)
    w = torch.from_numpy(np.clip((grid - time[seg]) / (time[seg + 1] - time[seg]), 0.0, 1.0))[:, None, None]
    q = R.quat_normalize(torch.from_numpy(pose[..., 3:]))
    rot = R.quat_slerp(q[seg], q[seg + 1], w)
    dt = 1.0 / fps
    vel = _central_difference(pos, dt)
    q_prev = torch.cat([rot[:1], rot[:-2], rot[-2:-1]])
    q_next = torch.cat([rot[1:2], rot[2:], rot[-1:]])
    span = torch.full((frames, 1, 1), 2.0 * dt, dtype=torch.float64)
    span[0] = span[-1] = dt
    angvel = R.quat_to_angular_velocity(q_prev, q_next, 1.0) / span
    f = torch.float32
    return ThreePointMotion(source, float(fps), torch.from_numpy(pos).to(f), rot.to(f), torch.from_numpy(vel).to(f), angvel.to(f))


# -- reading and checking ----------------------------------------------------------------------


def _read_npz(path: Path) -> tuple[np.ndarray, np.ndarray]:
    try:
        data = np.load(path, allow_pickle=False)
        arrays = {k: data[k] for k in data.files}
    except Exception as exc:  # a damaged or non-npz file: numpy's reasons vary
        raise ThreePointError(f"{path}: cannot read as .npz ({exc})") from None
    missing = [k for k in POINTS if k not in arrays]
    if missing:
        raise ThreePointError(f"{path}: missing array(s) {', '.join(missing)}; expected head, left_hand, right_hand (T, 7) "
                              f"and fps or time (has: {', '.join(sorted(arrays)) or 'nothing'})")
    poses = []
    for name in POINTS:
        a = arrays[name]
        if a.ndim != 2 or a.shape[1] != 7 or not np.issubdtype(a.dtype, np.number):
            raise ThreePointError(f"{path}: array {name} has shape {a.shape} ({a.dtype}); expected (T, 7) numbers: x, y, z, qw, qx, qy, qz")
        poses.append(a.astype(np.float64))
    lengths = {name: len(a) for name, a in zip(POINTS, poses)}
    if len(set(lengths.values())) != 1:
        given = ", ".join(f"{k}: {v}" for k, v in lengths.items())
        raise ThreePointError(f"{path}: arrays differ in length ({given}); expected one T for all")
    count = len(poses[0])
    if ("fps" in arrays) == ("time" in arrays):
        raise ThreePointError(f"{path}: expected exactly one of fps (a scalar) or time (T,) seconds; "
                              f"got {'both' if 'fps' in arrays else 'neither'}")
    if "fps" in arrays:
        fps = arrays["fps"]
        value = float(fps.reshape(-1)[0]) if fps.size == 1 and np.issubdtype(fps.dtype, np.number) else float("nan")
        if not (math.isfinite(value) and value > 0):
            raise ThreePointError(f"{path}: fps is {fps.tolist()!r}; expected one positive number (samples per second)")
        time = np.arange(count, dtype=np.float64) / value
    else:
        time = arrays["time"]
        if time.shape != (count,) or not np.issubdtype(time.dtype, np.number):
            raise ThreePointError(f"{path}: array time has shape {time.shape} ({time.dtype}); expected ({count},) seconds")
        time = time.astype(np.float64)
    pose = np.stack(poses, 1)
    _check(path, time, pose, lambda i: f"row {i}", lambda p, c: f"array {POINTS[p]}" + ("" if c is None else f" column {c}"))
    return time, pose


def _read_csv(path: Path) -> tuple[np.ndarray, np.ndarray]:
    try:
        with path.open(newline="", encoding="utf-8-sig") as fh:  # a BOM (spreadsheet exports) is not part of the header
            rows = [(n, row) for n, row in enumerate(csv.reader(fh), 1) if any(cell.strip() for cell in row)]
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise ThreePointError(f"{path}: cannot read as CSV ({exc})") from None
    if not rows:
        raise ThreePointError(f"{path}: empty; expected a header row {','.join(CSV_COLUMNS[:2])},...,{CSV_COLUMNS[-1]} and samples")
    header_line, header = rows[0]
    header = [h.strip() for h in header]
    missing = [c for c in CSV_COLUMNS if c not in header]
    unknown = [c for c in header if c not in CSV_COLUMNS]
    if missing or unknown or len(header) != len(CSV_COLUMNS):
        detail = "; ".join(s for s in (f"missing {', '.join(missing)}" if missing else "",
                                       f"unknown {', '.join(unknown)}" if unknown else "") if s) or "a column repeated"
        raise ThreePointError(f"{path}: line {header_line}: header has {detail}; expected the {len(CSV_COLUMNS)} columns "
                              f"{','.join(CSV_COLUMNS)}")
    order = [header.index(c) for c in CSV_COLUMNS]
    values = np.empty((len(rows) - 1, len(CSV_COLUMNS)))
    lines = [n for n, _ in rows[1:]]
    for r, (line, row) in enumerate(rows[1:]):
        if len(row) != len(header):
            raise ThreePointError(f"{path}: line {line}: {len(row)} values; expected {len(header)} (one per header column)")
        for j, i in enumerate(order):
            try:
                values[r, j] = float(row[i])
            except ValueError:
                raise ThreePointError(f"{path}: line {line}, column {CSV_COLUMNS[j]}: {row[i]!r} is not a number") from None
    pose = values[:, 1:].reshape(-1, 3, 7)
    name = lambda p, c: f"column {POINTS[p]}_{_COMPONENTS[c]}" if c is not None else f"columns {POINTS[p]}_qw..{POINTS[p]}_qz"  # noqa: E731
    _check(path, values[:, 0], pose, lambda i: f"line {lines[i]}", name)
    return values[:, 0], pose


def _check(path: Path, time: np.ndarray, pose: np.ndarray, where, what) -> None:
    """Finite values, T >= 2, strictly increasing time, no zero-norm quaternion; ``where(i)`` names
    sample i, ``what(point, component)`` the array or column (component None: the quaternion)."""
    if len(time) < 2:
        raise ThreePointError(f"{path}: {len(time)} sample(s); expected at least 2")
    bad_time = np.flatnonzero(~np.isfinite(time))
    if bad_time.size:
        raise ThreePointError(f"{path}: {where(bad_time[0])}, time: {time[bad_time[0]]} is not a finite number of seconds")
    bad = np.argwhere(~np.isfinite(pose))
    if bad.size:
        i, p, c = bad[0]
        raise ThreePointError(f"{path}: {where(i)}, {what(p, c)}: {pose[i, p, c]} is not a finite number")
    step = np.flatnonzero(np.diff(time) <= 0)
    if step.size:
        i = step[0] + 1
        raise ThreePointError(f"{path}: {where(i)}, time: {time[i]:g} s is not after the previous sample's {time[i - 1]:g} s; "
                              "expected strictly increasing time")
    norms = np.linalg.norm(pose[..., 3:], axis=-1)
    small = np.argwhere(norms < _MIN_NORM)
    if small.size:
        i, p = small[0]
        raise ThreePointError(f"{path}: {where(i)}, {what(p, None)}: zero-norm quaternion; expected a rotation wxyz (normalised on load)")
