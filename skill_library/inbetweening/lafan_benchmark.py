"""The LAFAN1 in-betweening benchmark (Harvey et al. 2020, "Robust Motion In-betweening") on the library's LAFAN1 takes.

**Data.** The library holds LAFAN1 retargeted to SMPL (24 bodies, Z up, metres, 30 fps), each take cut into
segments of about 9 s that overlap by about 1 s (31 frames: consecutive segments share those frames exactly,
checked when loading). :func:`load_takes` rebuilds every take's continuous frame sequence from its segments
(``round(take_start * fps)`` is a segment's first frame in its take), so windows run over whole takes as in the
benchmark; a take whose segments left a gap would be split there into separate pieces (named ``take#k``,
listed in the result's ``extra['take_pieces']``; none are in the current library). Takes at another rate than
the simulator's control rate are resampled to it (the library's 30 fps is the control rate, 1/30 s). The test set is every take of ``test_subject``
(subject5: fallAndGetUp1, ground1, obstacles1; not the benchmark's full subject-5 set, and SMPL bodies instead
of LAFAN1's 22 joints, so the figures are not comparable to published ones).

**Protocol.** Windows of ``window`` = 65 frames every ``offset`` = 40 frames (every full window of a take). For
each transition length T in (5, 15, 30, 45): frames 0..9 are given (seed), frames 10..10+T-1 are filled, frame
10+T (the target keyframe) is given. Every method is scored on the same windows over the T transition frames:

* **L2Q** :func:`l2q`: the L2 norm of the difference of the 24 global (world) body quaternions (wxyz, flattened),
  the ground truth's sequence made continuous in time and each predicted quaternion put on the ground truth's
  hemisphere (q or -q, whichever is closer), averaged over frames and windows;
* **L2P** :func:`l2p`: the L2 norm of the difference of the 24 global body positions (flattened), each coordinate
  normalised by the mean and std of the training windows (:func:`position_stats`: the other subjects' LAFAN1
  takes, the same windowing, every frame, per body and axis). Before that every window (ground truth and every
  method alike) is centred on its last seed frame's root in the horizontal plane: x and y (Z is up) minus the
  pelvis x, y at frame 9; heights stay absolute, nothing is rotated;
* **NPSS** :func:`npss` on the same global quaternions (96 features) over the transition frames, pooled over
  windows with the ground truth's power as weights (``|FFT|^2`` by default; ``npss_spectrum="real"`` for the
  squared real part, the convention of the published LAFAN1 NPSS figures).

**Methods.** *Zero velocity*: frame 9 held. *Interpolation*: the pelvis position linear and every local joint
rotation slerped from frame 9 to the keyframe, world poses by the skeleton's forward kinematics
(:func:`~hetskills_runtime.character.kinematics.skeleton_fk`, as the library derives them). *Physics skill*
(:func:`physics_transitions`): the in-betweening env on one in-memory clip per window: the seed frames, then
filler (frame 10 extrapolated from frames 8 and 9, so that the start velocities, central differences at frame
9, use no transition frame; the rest the interpolation), then the keyframe as the clip's last frame. The
character starts at frame 9 with the velocities of frames 8 -> 9, the keyframe due T + 1 control steps later
(``keyframe_interval``: that is when frame 10+T comes), the history the seed frames only (clamped at the
window's first frame, which the 30-step history window reaches before), and T steps of the deterministic policy
give the transition. The policy sees only the state, its history and the keyframe (never the filler; the
tracking reward the env computes against it is not read). A window whose simulation faults holds its last
simulated pose from there (counted in ``faulted``). T = 45 is past the skill's trained range of 5-30 steps.
"""

from __future__ import annotations

import time
from collections import defaultdict
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import torch

from hetskills_runtime.character import rotations as R
from hetskills_runtime.character.kinematics import skeleton_fk
from hetskills_runtime.character.skeleton import smpl_skeleton
from hetskills_runtime.env.batched import EnvConfig
from hetskills_runtime.motion.clip import MotionClip
from hetskills_runtime.motion.library import Manifest, MotionLibrary
from hetskills_runtime.sim.model import SimConfig
from skill_library.evaluation import clip_batches, evaluating
from skill_library.tracking.eval import _act

from .task import InbetweeningTaskConfig, make_inbetweening_env

WINDOW, OFFSET, SEED_FRAMES = 65, 40, 10
LENGTHS = (5, 15, 30, 45)
TEST_SUBJECT = "subject5"
_OVERLAP_TOLERANCE = 1e-4  # shared frames of consecutive segments must agree to this (m, quaternion units)


# -- data ------------------------------------------------------------------------------------
@dataclass
class Take:
    """One take's continuous frames (or a contiguous piece of it, when its segments leave a gap)."""

    name: str
    subject: str
    fps: float
    root_pos: np.ndarray  # (F, 3) pelvis position, m, Z up
    local_rot: np.ndarray  # (F, 24, 4) wxyz; [:, 0] is the pelvis world rotation


@dataclass
class Windows:
    """N windows of W frames: what they are cut from and their poses (numpy, float64)."""

    take: list[str]
    start: np.ndarray  # (N,) first frame in its take
    root_pos: np.ndarray  # (N, W, 3)
    local_rot: np.ndarray  # (N, W, 24, 4)
    body_pos: np.ndarray  # (N, W, 24, 3) global
    body_rot: np.ndarray  # (N, W, 24, 4) global wxyz
    fps: float = 30.0

    def __len__(self) -> int:
        return len(self.take)

    def subset(self, index) -> "Windows":
        idx = np.asarray(index)
        return Windows([self.take[i] for i in idx], self.start[idx], self.root_pos[idx], self.local_rot[idx], self.body_pos[idx],
                       self.body_rot[idx], self.fps)


def load_takes(folder: str | Path, subjects: set[str] | None = None, exclude: set[str] = frozenset(),
               fps: float | None = None) -> list[Take]:
    """The library's LAFAN1 takes (of ``subjects``, all but ``exclude``), each rebuilt from its segments (see the module
    doc), resampled to ``fps`` if given and different; sorted by name."""
    folder = Path(folder)
    groups: dict[str, list] = defaultdict(list)
    for e in Manifest.read(folder).clips:
        subject = e.tags.get("subject", "")
        if e.dataset == "lafan1" and (subjects is None or subject in subjects) and subject not in exclude:
            groups[e.take or e.id].append(e)
    takes: list[Take] = []
    for name in sorted(groups):
        entries = sorted(groups[name], key=lambda e: e.take_start)
        rate = entries[0].fps
        pieces: list[tuple[list[np.ndarray], list[np.ndarray]]] = []
        end = None  # frame after the last one stitched
        for e in entries:
            if abs(e.fps - rate) > 1e-6:
                raise ValueError(f"{name}: segments at {rate} and {e.fps} fps")
            clip = MotionClip.load(folder / e.file)
            first = int(round(e.take_start * rate))
            if end is None or first > end:  # the first segment, or a gap: a new piece
                pieces.append(([clip.root_pos], [clip.local_rot]))
            else:
                shared = min(end - first, clip.num_frames)
                tail_pos, tail_rot = np.concatenate(pieces[-1][0])[-(end - first):], np.concatenate(pieces[-1][1])[-(end - first):]
                worst = max(np.abs(tail_pos[:shared] - clip.root_pos[:shared]).max(initial=0.0),
                            np.abs(tail_rot[:shared] - clip.local_rot[:shared]).max(initial=0.0))
                if worst > _OVERLAP_TOLERANCE:
                    raise ValueError(f"{e.id}: its {shared} frames shared with the previous segment differ by {worst:.3g}")
                pieces[-1][0].append(clip.root_pos[shared:])
                pieces[-1][1].append(clip.local_rot[shared:])
            end = max(end or 0, first + clip.num_frames)
        for k, (pos, rot) in enumerate(pieces):
            piece = MotionClip(rate, np.concatenate(pos), np.concatenate(rot), name)
            if fps is not None:
                piece = piece.resample(fps)
            takes.append(Take(name if len(pieces) == 1 else f"{name}#{k}", entries[0].tags.get("subject", ""), piece.fps,
                              piece.root_pos.astype(np.float64), piece.local_rot.astype(np.float64)))
    return takes


def _fk(root_pos: np.ndarray, local_rot: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World body positions and rotations of (..., 3) roots and (..., 24, 4) local rotations (float64 numpy)."""
    pos, rot = skeleton_fk(smpl_skeleton(), torch.from_numpy(np.ascontiguousarray(root_pos, np.float64)),
                           R.quat_normalize(torch.from_numpy(np.ascontiguousarray(local_rot, np.float64))))
    return pos.numpy(), rot.numpy()


def extract_windows(takes: list[Take], window: int = WINDOW, offset: int = OFFSET) -> Windows:
    """Every full window of ``window`` frames starting every ``offset`` frames (0, offset, ..) of every take."""
    parts = []
    for take in takes:
        starts = np.arange(0, take.root_pos.shape[0] - window + 1, offset)
        if not len(starts):
            continue
        pos, rot = _fk(take.root_pos, take.local_rot)
        frames = starts[:, None] + np.arange(window)
        parts.append(([take.name] * len(starts), starts, take.root_pos[frames], take.local_rot[frames], pos[frames], rot[frames], take.fps))
    if not parts:
        return Windows([], np.zeros(0, np.int64), *(np.zeros((0, window) + s) for s in ((3,), (24, 4), (24, 3), (24, 4))))
    return Windows(sum((p[0] for p in parts), []), *(np.concatenate([p[i] for p in parts]) for i in range(1, 6)), fps=parts[0][6])


def centre_positions(body_pos: np.ndarray, anchor_root: np.ndarray) -> np.ndarray:
    """(N, T, 24, 3) positions with x, y (horizontal, Z up) minus the (N, 3) ``anchor_root``'s x, y."""
    out = np.array(body_pos, dtype=np.float64, copy=True)
    out[..., :2] -= anchor_root[:, None, None, :2]
    return out


def position_stats(windows: Windows, seed_frames: int = SEED_FRAMES, eps: float = 1e-8) -> tuple[np.ndarray, np.ndarray]:
    """(24, 3) mean and std of the windows' centred global body positions over windows and frames (L2P's normaliser)."""
    centred = centre_positions(windows.body_pos, windows.root_pos[:, seed_frames - 1])
    flat = centred.reshape(-1, *centred.shape[2:])
    return flat.mean(0), np.maximum(flat.std(0), eps)


# -- metrics ---------------------------------------------------------------------------------
def hemisphere_align(pred: np.ndarray, gt: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(pred, gt)`` quaternions (N, T, ..., 4): the ground truth made continuous along T (each frame on the
    previous one's hemisphere) and every predicted quaternion flipped to the ground truth's (q vs -q)."""
    gt = np.asarray(gt, np.float64)
    pred = np.asarray(pred, np.float64)
    step = np.sign(np.sum(gt[:, 1:] * gt[:, :-1], -1, keepdims=True))
    signs = np.cumprod(np.concatenate([np.ones(gt[:, :1].shape[:-1] + (1,)), np.where(step == 0, 1.0, step)], 1), 1)
    gt = gt * signs
    flip = np.where(np.sum(pred * gt, -1, keepdims=True) < 0, -1.0, 1.0)
    return pred * flip, gt


def l2q(pred_rot: np.ndarray, gt_rot: np.ndarray) -> float:
    """L2Q: the mean over windows and frames of ``||q_pred - q_gt||`` over all (J, 4) values of a frame, after
    :func:`hemisphere_align`. ``pred_rot``, ``gt_rot``: (N, T, J, 4) global quaternions."""
    pred, gt = hemisphere_align(pred_rot, gt_rot)
    return float(np.linalg.norm((pred - gt).reshape(*pred.shape[:2], -1), axis=-1).mean())


def l2p(pred_pos: np.ndarray, gt_pos: np.ndarray, mean: np.ndarray, std: np.ndarray) -> float:
    """L2P: the mean over windows and frames of ``||(p_pred - mean) / std - (p_gt - mean) / std||`` over all (J, 3)
    values of a frame. ``pred_pos``, ``gt_pos``: (N, T, J, 3) positions (already centred); ``mean``, ``std``: (J, 3)."""
    diff = (np.asarray(pred_pos, np.float64) - np.asarray(gt_pos, np.float64)) / np.asarray(std, np.float64)
    return float(np.linalg.norm(diff.reshape(*diff.shape[:2], -1), axis=-1).mean())


def npss(pred: np.ndarray, gt: np.ndarray, spectrum: str = "power") -> float:
    """Normalised power spectrum similarity of (N, T, F) feature sequences (0: the same spectra).

    Per window and feature: the power spectrum over time (``|FFT|^2``, all T bins of ``numpy.fft.fft``; with
    ``spectrum="real"`` the squared real part of the FFT instead, the convention behind the published LAFAN1
    NPSS figures, about 3x smaller at 15-45 frames) of the
    ground truth and of the prediction, each normalised to sum 1; their distance is the earth mover's distance
    between them, ``sum_k |cumsum(gt)_k - cumsum(pred)_k|``. The result is the average of these distances over
    all windows and features weighted by the ground truth feature's total power (features without power weigh
    nothing; a prediction without power against one with power is as far as its cumulative spectrum is)."""
    if spectrum not in ("power", "real"):
        raise ValueError(f"spectrum must be 'power' or 'real', got '{spectrum}'")
    part = np.real if spectrum == "real" else np.abs
    gt_power = part(np.fft.fft(np.asarray(gt, np.float64), axis=1)) ** 2
    pred_power = part(np.fft.fft(np.asarray(pred, np.float64), axis=1)) ** 2
    gt_total, pred_total = gt_power.sum(1, keepdims=True), pred_power.sum(1, keepdims=True)
    gt_norm = np.divide(gt_power, gt_total, out=np.zeros_like(gt_power), where=gt_total > 0)
    pred_norm = np.divide(pred_power, pred_total, out=np.zeros_like(pred_power), where=pred_total > 0)
    emd = np.abs(np.cumsum(gt_norm, 1) - np.cumsum(pred_norm, 1)).sum(1)  # (N, F)
    weights = gt_total[:, 0]
    return float((emd * weights).sum() / weights.sum()) if weights.sum() > 0 else 0.0


def quaternion_npss(pred_rot: np.ndarray, gt_rot: np.ndarray, spectrum: str = "power") -> float:
    """:func:`npss` of (N, T, J, 4) global quaternions after :func:`hemisphere_align`, J * 4 features."""
    pred, gt = hemisphere_align(pred_rot, gt_rot)
    return npss(pred.reshape(*pred.shape[:2], -1), gt.reshape(*gt.shape[:2], -1), spectrum)


# -- baselines -------------------------------------------------------------------------------
def transition_frames(length: int, seed_frames: int = SEED_FRAMES) -> slice:
    return slice(seed_frames, seed_frames + length)


def zero_velocity(windows: Windows, length: int, seed_frames: int = SEED_FRAMES) -> tuple[np.ndarray, np.ndarray]:
    """(N, T, 24, 3) positions and (N, T, 24, 4) rotations: the last seed frame held."""
    last = seed_frames - 1
    return (np.repeat(windows.body_pos[:, last:last + 1], length, 1), np.repeat(windows.body_rot[:, last:last + 1], length, 1))


def interpolated_clip(root_a: np.ndarray, local_a: np.ndarray, root_b: np.ndarray, local_b: np.ndarray, length: int):
    """The ``length`` frames strictly between pose a ((N, 3), (N, 24, 4)) and pose b: the root linear, the local
    rotations slerped, at k / (length + 1) for k = 1..length. Returns (N, T, 3) roots, (N, T, 24, 4) local rotations."""
    w = np.arange(1, length + 1, dtype=np.float64) / (length + 1)
    root = root_a[:, None] + (root_b - root_a)[:, None] * w[None, :, None]
    a = torch.from_numpy(np.repeat(local_a[:, None], length, 1))
    b = torch.from_numpy(np.repeat(local_b[:, None], length, 1))
    local = R.quat_slerp(a, b, torch.from_numpy(w)[None, :, None, None].expand(a.shape[:-1] + (1,))).numpy()
    return root, local


def interpolation(windows: Windows, length: int, seed_frames: int = SEED_FRAMES) -> tuple[np.ndarray, np.ndarray]:
    """(N, T, 24, 3) positions and (N, T, 24, 4) rotations by forward kinematics of :func:`interpolated_clip`
    from the last seed frame to the keyframe."""
    last, key = seed_frames - 1, seed_frames + length
    root, local = interpolated_clip(windows.root_pos[:, last], windows.local_rot[:, last], windows.root_pos[:, key],
                                    windows.local_rot[:, key], length)
    return _fk(root, local)


# -- the physics skill -----------------------------------------------------------------------
def _rollout_clip(windows: Windows, i: int, length: int, seed_frames: int) -> MotionClip:
    """Window ``i``'s seed frames, filler that gives frame 9 backward-difference velocities, and its keyframe last."""
    last, key = seed_frames - 1, seed_frames + length
    root, local = windows.root_pos[i], windows.local_rot[i]
    t_root, t_local = interpolated_clip(root[None, last], local[None, last], root[None, key], local[None, key], length)
    t_root, t_local = t_root[0], t_local[0]
    if seed_frames >= 2:  # frame 10 = frame 9 + (frame 9 - frame 8): central differences at 9 are backward ones
        t_root[0] = 2 * root[last] - root[last - 1]
        q8, q9 = torch.from_numpy(local[last - 1]), torch.from_numpy(local[last])
        t_local[0] = R.quat_normalize(R.quat_mul(q9, R.quat_mul(R.quat_conjugate(q8), q9))).numpy()
    return MotionClip(windows.fps, np.concatenate([root[:seed_frames], t_root, root[key:key + 1]]),
                      np.concatenate([local[:seed_frames], t_local, local[key:key + 1]]), f"{windows.take[i]}@{windows.start[i]}")


@torch.no_grad()
def physics_transitions(policy, windows: Windows, length: int, *, seed_frames: int = SEED_FRAMES, num_envs: int = 32,
                        backend: str = "mujoco", sim: SimConfig | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The in-betweening skill's transitions (see the module doc): (N, T, 24, 3) positions, (N, T, 24, 4) rotations
    (global, simulated, after each control step) and (N,) whether the window's simulation faulted."""
    count = len(windows)
    lib = MotionLibrary.from_clips([_rollout_clip(windows, i, length, seed_frames) for i in range(count)])
    sim = sim if sim is not None else getattr(policy, "sim_config", None) or SimConfig()
    if abs(sim.control_dt * windows.fps - 1.0) > 1e-6:
        raise ValueError(f"windows at {windows.fps} fps but the control step is {sim.control_dt} s")
    n = max(1, min(num_envs, count))
    task = InbetweeningTaskConfig(rsi_probability=0.0, termination_distance=1e9, end_at_clip_end=False, keyframe_interval=length + 1)
    env = make_inbetweening_env(lib, EnvConfig(num_envs=n, backend=backend, max_episode_seconds=1e9, sim=sim), task)
    pos = np.zeros((count, length, 24, 3))
    rot = np.zeros((count, length, 24, 4))
    faulted = np.zeros(count, dtype=bool)
    with evaluating(policy, env):
        for clips, padded in clip_batches(count, n):
            start = torch.full((n,), (seed_frames - 1) / windows.fps, dtype=torch.float64)
            obs = env.reset(None, {"clip": torch.tensor(padded), "time": start})
            held = torch.zeros(n, dtype=torch.bool)
            last_pos, last_rot = env.readout.body_pos.clone(), env.readout.body_rot.clone()
            batch_pos, batch_rot = [], []
            for _ in range(length):
                action = _act(policy, {g: v for g, v in obs.items() if g != "privileged"}, 2)
                obs, _, _, _, info = env.step(action)
                held |= info["faulted"]
                keep = held[:, None, None]
                last_pos = torch.where(keep, last_pos, env.readout.body_pos)
                last_rot = torch.where(keep, last_rot, env.readout.body_rot)
                batch_pos.append(last_pos.clone())
                batch_rot.append(last_rot.clone())
            k = len(clips)
            pos[clips] = torch.stack(batch_pos, 1)[:k].double().numpy()
            rot[clips] = torch.stack(batch_rot, 1)[:k].double().numpy()
            faulted[clips] = held[:k].numpy()
    return pos, rot, faulted


# -- the benchmark ---------------------------------------------------------------------------
@dataclass
class MethodScores:
    method: str
    l2q: dict[int, float] = field(default_factory=dict)  # per transition length
    l2p: dict[int, float] = field(default_factory=dict)
    npss: dict[int, float] = field(default_factory=dict)
    faulted: dict[int, int] = field(default_factory=dict)  # windows whose simulation faulted (the physics skill)


@dataclass
class LafanBenchmarkResult:
    lengths: tuple[int, ...]
    windows: int
    takes: list[str]
    train_windows: int
    rows: list[MethodScores]
    wall_time_s: float
    extra: dict = field(default_factory=dict)

    def row(self, method: str) -> MethodScores:
        return next(r for r in self.rows if r.method == method)

    def to_dict(self) -> dict:
        return {**asdict(self), "lengths": list(self.lengths)}

    def table(self) -> str:
        """Rows: methods; columns: L2Q, L2P and NPSS at every transition length."""
        metrics = (("L2Q", "l2q"), ("L2P", "l2p"), ("NPSS", "npss"))
        head = ["method".ljust(14)] + [f"{m}@{t}".rjust(9) for m, _ in metrics for t in self.lengths]
        lines = [" ".join(head)]
        for r in self.rows:
            cells = [r.method.ljust(14)] + [f"{getattr(r, key)[t]:9.4f}" for _, key in metrics for t in self.lengths]
            lines.append(" ".join(cells))
        faults = [r for r in self.rows if any(r.faulted.values())]
        note = "".join(f"\n{r.method}: faulted windows " + ", ".join(f"{r.faulted[t]}@{t}" for t in self.lengths) for r in faults)
        return (f"LAFAN1 in-betweening, {self.windows} windows of {self.extra.get('window', WINDOW)} frames "
                f"({len(self.takes)} takes), L2P normalised by {self.train_windows} training windows\n" + "\n".join(lines) + note)


def score(pred_pos: np.ndarray, pred_rot: np.ndarray, windows: Windows, length: int, mean: np.ndarray, std: np.ndarray,
          seed_frames: int = SEED_FRAMES, spectrum: str = "power") -> tuple[float, float, float]:
    """(L2Q, L2P, NPSS) of a method's transitions against the windows' ground truth (positions centred here)."""
    frames = transition_frames(length, seed_frames)
    anchor = windows.root_pos[:, seed_frames - 1]
    gt_pos, gt_rot = centre_positions(windows.body_pos[:, frames], anchor), windows.body_rot[:, frames]
    return (l2q(pred_rot, gt_rot), l2p(centre_positions(pred_pos, anchor), gt_pos, mean, std), quaternion_npss(pred_rot, gt_rot, spectrum))


def run_benchmark(library_folder: str | Path, policy=None, lengths: tuple[int, ...] = LENGTHS, *, window: int = WINDOW,
                  offset: int = OFFSET, seed_frames: int = SEED_FRAMES, test_subject: str = TEST_SUBJECT, num_envs: int = 32,
                  backend: str = "mujoco", sim: SimConfig | None = None, max_windows: int | None = None, npss_spectrum: str = "power",
                  progress=None) -> LafanBenchmarkResult:
    """The benchmark on the library's LAFAN1 takes of ``test_subject`` (L2P statistics from the other subjects'):
    the zero-velocity and interpolation baselines, and ``policy`` (the in-betweening skill, e.g.
    :func:`.eval.policy_from_skills`) when given. ``max_windows`` keeps the first that many test windows (quick
    checks); ``progress(method, length)`` is called before each method and length."""
    begin = time.perf_counter()
    if any(t < 1 or seed_frames + t >= window for t in lengths) or seed_frames < 1:
        raise ValueError(f"every transition length needs 1 <= T < window - seed_frames = {window - seed_frames}, got {lengths}")
    sim = sim if sim is not None else getattr(policy, "sim_config", None) or SimConfig()
    fps = 1.0 / sim.control_dt
    test = extract_windows(load_takes(library_folder, {test_subject}, fps=fps), window, offset)
    if not len(test):
        raise ValueError(f"{library_folder}: no LAFAN1 windows of {window} frames for {test_subject}")
    if max_windows is not None:
        test = test.subset(np.arange(min(max_windows, len(test))))
    train_takes = load_takes(library_folder, exclude={test_subject}, fps=fps)
    train = extract_windows(train_takes, window, offset)
    if not len(train):
        raise ValueError(f"{library_folder}: no LAFAN1 training windows (subjects other than {test_subject}) for the L2P statistics")
    mean, std = position_stats(train, seed_frames)
    train_windows = len(train)
    del train
    methods = [("zero-velocity", zero_velocity), ("interpolation", interpolation)]
    rows = [MethodScores(name) for name, _ in methods]
    if policy is not None:
        rows.append(MethodScores("physics-skill"))
    for t in lengths:
        for row, (name, method) in zip(rows, methods):
            if progress is not None:
                progress(name, t)
            row.l2q[t], row.l2p[t], row.npss[t] = score(*method(test, t, seed_frames), test, t, mean, std, seed_frames, npss_spectrum)
        if policy is not None:
            if progress is not None:
                progress("physics-skill", t)
            pos, rot, faulted = physics_transitions(policy, test, t, seed_frames=seed_frames, num_envs=num_envs, backend=backend, sim=sim)
            row = rows[-1]
            row.l2q[t], row.l2p[t], row.npss[t] = score(pos, rot, test, t, mean, std, seed_frames, npss_spectrum)
            row.faulted[t] = int(faulted.sum())
    takes = sorted(set(test.take))
    pieces = [tk.name for tk in train_takes if "#" in tk.name] + [tk for tk in takes if "#" in tk]
    return LafanBenchmarkResult(tuple(lengths), len(test), takes, train_windows, rows, time.perf_counter() - begin,
                                {"window": window, "offset": offset, "seed_frames": seed_frames, "test_subject": test_subject,
                                 "fps": fps, "npss_spectrum": npss_spectrum, "take_pieces": pieces, "trained_keyframe_steps": [5, 30],
                                 "keyframe_steps": {t: t + 1 for t in lengths}})
