"""MotionClip validation, files, resampling, derived quantities, and the MotionLibrary."""

import math

import numpy as np
import pytest
import torch

from hetskills_runtime.character import rotations as R
from hetskills_runtime.character.kinematics import hinges_to_local_rot
from hetskills_runtime.character.mjcf import build_model
from hetskills_runtime.character.skeleton import NUM_BODIES, body_index
from hetskills_runtime.motion.clip import ClipError, MotionClip, derive
from hetskills_runtime.motion.library import ClipEntry, Manifest, MotionLibrary

IDENTITY = np.array([1.0, 0.0, 0.0, 0.0])


def close(actual, expected, atol=1e-7, rtol=0.0):
    """numpy's assert_allclose on tensors (torch.testing's first call costs ~1.5 s of imports)."""
    a = actual.detach().cpu().numpy() if isinstance(actual, torch.Tensor) else np.asarray(actual)
    e = expected.detach().cpu().numpy() if isinstance(expected, torch.Tensor) else np.asarray(expected)
    assert a.shape == e.shape, f"shape {a.shape} != {e.shape}"
    np.testing.assert_allclose(a, e, atol=atol, rtol=rtol)


@pytest.fixture(scope="module")
def standing_height():
    """Pelvis height of the standing rest pose, from the generated MJCF."""
    return float(build_model().body_pos[1][2])


def rest_rot(t):
    return np.tile(IDENTITY, (t, NUM_BODIES, 1))


def zquat(angle):
    """(..., 4) rotation about z by ``angle`` (array)."""
    angle = np.asarray(angle, dtype=np.float64)
    return np.stack([np.cos(angle / 2), 0 * angle, 0 * angle, np.sin(angle / 2)], axis=-1)


def random_clip(t=20, fps=30.0, name="rand", seed=0):
    rng = np.random.default_rng(seed)
    hinges = torch.tensor(rng.uniform(-0.6, 0.6, size=(t, 69)))
    root_q = R.quat_normalize(torch.tensor(rng.normal(size=(t, 4)) * 0.1 + [1, 0, 0, 0]))
    local = hinges_to_local_rot(hinges, root_q).numpy()
    root = np.cumsum(rng.normal(scale=0.02, size=(t, 3)), axis=0) + [0, 0, 0.9]
    return MotionClip(fps, root, local, name=name, source=f"/src/{name}.bvh")


def walking_clip(t=31, fps=30.0, speed=1.2, height=0.9, name="walk"):
    root = np.zeros((t, 3))
    root[:, 0] = speed * np.arange(t) / fps
    root[:, 2] = height
    return MotionClip(fps, root, rest_rot(t), name=name)


def yaw_clip(t=31, fps=30.0, rate=1.5, name="yaw"):
    """The pelvis turning about world z at ``rate`` rad/s (exact frames known)."""
    local = rest_rot(t)
    local[:, 0] = zquat(rate * np.arange(t) / fps)
    root = np.zeros((t, 3))
    root[:, 0] = 0.5 * np.arange(t) / fps
    root[:, 2] = 0.9
    return MotionClip(fps, root, local, name=name)


# --- validation ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    "root, rot, fps, problem",
    [
        (np.zeros((10, 2)), rest_rot(10), 30.0, "root_pos"),
        (np.zeros(10), rest_rot(10), 30.0, "root_pos"),
        (np.zeros((10, 3)), np.tile(IDENTITY, (10, 23, 1)), 30.0, "local_rot"),
        (np.zeros((10, 3)), rest_rot(9), 30.0, "local_rot"),
        (np.zeros((10, 3)), np.zeros((10, 24, 3)), 30.0, "local_rot"),
        (np.zeros((1, 3)), rest_rot(1), 30.0, "2 frames"),
        (np.zeros((10, 3)), rest_rot(10), 0.0, "fps"),
        (np.zeros((10, 3)), rest_rot(10), -30.0, "fps"),
        (np.zeros((10, 3)), rest_rot(10), math.inf, "fps"),
        (np.zeros((10, 3)), rest_rot(10), math.nan, "fps"),
    ],
    ids=["root-2cols", "root-1d", "rot-23-bodies", "rot-frames", "rot-3-components", "one-frame",
         "fps-zero", "fps-negative", "fps-inf", "fps-nan"],
)
def test_invalid_clip_raises_clip_error_naming_it(root, rot, fps, problem):
    with pytest.raises(ClipError, match=problem) as info:
        MotionClip(fps, root, rot, name="bad_walk_007")
    assert "bad_walk_007" in str(info.value)
    assert isinstance(info.value, ValueError)


@pytest.mark.parametrize("where", ["root", "rot", "inf"])
def test_nan_values_raise_clip_error(where):
    root, rot = np.zeros((10, 3)), rest_rot(10)
    if where == "root":
        root[4, 1] = np.nan
    elif where == "rot":
        rot[3, 7, 2] = np.nan
    else:
        root[0, 0] = np.inf
    with pytest.raises(ClipError, match="NaN") as info:
        MotionClip(30.0, root, rot, name="nan_clip")
    assert "nan_clip" in str(info.value)


def test_clip_properties():
    clip = walking_clip(t=61, fps=60.0)
    assert clip.num_frames == 61
    assert clip.duration == pytest.approx(1.0)
    assert clip.root_pos.dtype == np.float32 and clip.local_rot.dtype == np.float32


# --- files --------------------------------------------------------------------------------


def test_save_load_round_trip(tmp_path):
    clip = random_clip(t=17, fps=24.0, name="bn1_walk_happy_001")
    path = tmp_path / "c.npz"
    clip.save(path)
    assert path.is_file()
    assert list(tmp_path.iterdir()) == [path], "temporary file left behind"
    back = MotionClip.load(path)
    assert back.fps == 24.0
    assert back.name == "bn1_walk_happy_001"
    assert back.source == "/src/bn1_walk_happy_001.bvh"
    np.testing.assert_array_equal(back.root_pos, clip.root_pos)
    np.testing.assert_array_equal(back.local_rot, clip.local_rot)


def test_save_overwrites(tmp_path):
    path = tmp_path / "c.npz"
    random_clip(t=5, name="first").save(path)
    random_clip(t=9, name="second", seed=3).save(path)
    back = MotionClip.load(path)
    assert back.name == "second" and back.num_frames == 9


def test_load_garbage_raises_clip_error_naming_path(tmp_path):
    path = tmp_path / "garbage.npz"
    path.write_bytes(b"this is not a numpy file at all " * 20)
    with pytest.raises(ClipError) as info:
        MotionClip.load(path)
    assert str(path) in str(info.value)


def test_load_empty_file_raises_clip_error_naming_path(tmp_path):
    path = tmp_path / "empty.npz"
    path.write_bytes(b"")
    with pytest.raises(ClipError) as info:
        MotionClip.load(path)
    assert str(path) in str(info.value)


def test_load_missing_file_raises_clip_error_naming_path(tmp_path):
    path = tmp_path / "nope.npz"
    with pytest.raises(ClipError) as info:
        MotionClip.load(path)
    assert str(path) in str(info.value)


def test_load_npz_without_clip_arrays(tmp_path):
    path = tmp_path / "other.npz"
    np.savez(path, foo=np.zeros(3), fps=30.0)
    with pytest.raises(ClipError, match="missing root_pos, local_rot") as info:
        MotionClip.load(path)
    assert str(path) in str(info.value)


def test_load_truncated_npz_raises_clip_error_naming_path(tmp_path):
    good = tmp_path / "good.npz"
    random_clip(t=30).save(good)
    data = good.read_bytes()
    path = tmp_path / "truncated.npz"
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(ClipError) as info:
        MotionClip.load(path)
    assert str(path) in str(info.value)


def test_load_file_with_nan_names_the_path(tmp_path):
    root = np.zeros((5, 3))
    root[2, 1] = np.nan
    path = tmp_path / "nan_values.npz"
    np.savez(path, fps=30.0, root_pos=root, local_rot=rest_rot(5), name="walk1")
    with pytest.raises(ClipError) as info:
        MotionClip.load(path)
    assert str(path) in str(info.value)


# --- resample -----------------------------------------------------------------------------


def test_resample_60_to_30_keeps_shared_frames():
    clip = random_clip(t=61, fps=60.0, name="hi")
    low = clip.resample(30.0)
    assert low.fps == 30.0
    assert low.num_frames == 31
    assert low.duration == pytest.approx(clip.duration)
    assert low.name == "hi" and low.source == clip.source
    np.testing.assert_allclose(low.root_pos, clip.root_pos[::2], atol=1e-6)
    dots = np.abs((low.local_rot.astype(np.float64) * clip.local_rot[::2]).sum(-1))
    np.testing.assert_allclose(dots, 1.0, atol=1e-6)


def test_resample_frame_count_when_duration_does_not_divide():
    clip = random_clip(t=62, fps=60.0)  # 61/60 s
    assert clip.resample(30.0).num_frames == 31  # 0 .. 1.0 s, the last 1/60 s dropped
    assert random_clip(t=10, fps=30.0).resample(30.0 + 1e-9).num_frames == 10


def test_resample_same_fps_is_identity():
    clip = random_clip(t=10, fps=30.0)
    assert clip.resample(30.0) is clip


def test_resample_interpolates_between_frames():
    # 30 fps -> 60 fps: every odd output frame lies halfway between two source frames.
    rate = 2.0
    src = yaw_clip(t=16, fps=30.0, rate=rate)
    up = src.resample(60.0)
    assert up.num_frames == 31
    np.testing.assert_allclose(up.root_pos[::2], src.root_pos, atol=1e-6)
    np.testing.assert_allclose(up.root_pos[1::2], 0.5 * (src.root_pos[:-1] + src.root_pos[1:]), atol=1e-6)
    # Slerp: the pelvis yaw at the half frames is the yaw at that time (constant rate).
    expected = zquat(rate * np.arange(31) / 60.0)
    dots = np.abs((up.local_rot[:, 0].astype(np.float64) * expected).sum(-1))
    np.testing.assert_allclose(dots, 1.0, atol=1e-6)
    norms = np.linalg.norm(up.local_rot, axis=-1)
    np.testing.assert_allclose(norms, 1.0, atol=1e-6)


def test_resample_60_to_40_slerps_at_half_frames():
    rate = 3.0
    src = yaw_clip(t=61, fps=60.0, rate=rate)
    out = src.resample(40.0)
    assert out.num_frames == 41
    expected = zquat(rate * np.arange(41) / 40.0)
    dots = np.abs((out.local_rot[:, 0].astype(np.float64) * expected).sum(-1))
    np.testing.assert_allclose(dots, 1.0, atol=1e-6)
    np.testing.assert_allclose(out.root_pos[:, 0], 0.5 * np.arange(41) / 40.0, atol=1e-6)


# --- derive -------------------------------------------------------------------------------


def test_derive_shapes_and_dtypes():
    frames = derive(random_clip(t=12))
    assert frames.fps == 30.0
    shapes = {
        "body_pos": (12, 24, 3), "body_rot": (12, 24, 4), "body_vel": (12, 24, 3), "body_angvel": (12, 24, 3),
        "local_rot": (12, 24, 4), "hinge_pos": (12, 69), "hinge_vel": (12, 69), "contacts": (12, 2),
    }
    for name, shape in shapes.items():
        arr = getattr(frames, name)
        assert arr.shape == shape, name
        assert arr.dtype == np.float32, name
        assert np.isfinite(arr).all(), name


def test_derive_root_body_is_the_clip_root():
    clip = random_clip(t=12)
    frames = derive(clip)
    np.testing.assert_allclose(frames.body_pos[:, 0], clip.root_pos, atol=1e-6)
    dots = np.abs((frames.body_rot[:, 0] * clip.local_rot[:, 0]).sum(-1))
    np.testing.assert_allclose(dots, 1.0, atol=1e-5)


def test_derive_constant_root_velocity():
    frames = derive(walking_clip(t=31, speed=1.2))
    expected = np.broadcast_to([1.2, 0.0, 0.0], frames.body_vel.shape)
    np.testing.assert_allclose(frames.body_vel, expected, atol=1e-4)
    np.testing.assert_allclose(frames.body_angvel, 0.0, atol=1e-5)
    np.testing.assert_allclose(frames.hinge_vel, 0.0, atol=1e-5)


def test_derive_constant_hinge_rate():
    fps, t, rate = 30.0, 91, 2.0  # 3 s: the hinge angle wraps past pi
    knee = body_index("L_Knee")
    dof = 3 * (knee - 1) + 2  # its z hinge
    root_q = R.quat_normalize(torch.tensor([0.8, 0.3, -0.2, 0.4], dtype=torch.float64))
    local = rest_rot(t)
    local[:, 0] = root_q.numpy()
    local[:, knee] = zquat(rate * np.arange(t) / fps)
    root = np.tile([0.0, 0.0, 1.0], (t, 1))
    frames = derive(MotionClip(fps, root, local, name="knee_spin"))

    np.testing.assert_allclose(frames.hinge_vel[:, dof], rate, atol=1e-4)
    others = np.delete(frames.hinge_vel, dof, axis=1)
    np.testing.assert_allclose(others, 0.0, atol=1e-4)
    # Hinge angle: rate * t wrapped to (-pi, pi].
    wrapped = (rate * np.arange(t) / fps + np.pi) % (2 * np.pi) - np.pi
    diff = (frames.hinge_pos[:, dof] - wrapped + np.pi) % (2 * np.pi) - np.pi
    np.testing.assert_allclose(diff, 0.0, atol=1e-5)
    # World-frame angular velocity: the knee's z axis in the world, times the rate; its
    # descendants turn with it, the rest of the body does not turn.
    world_axis = R.quat_rotate(root_q, torch.tensor([0.0, 0.0, 1.0], dtype=torch.float64)).numpy()
    for name in ("L_Knee", "L_Ankle", "L_Toe"):
        np.testing.assert_allclose(frames.body_angvel[:, body_index(name)], np.tile(rate * world_axis, (t, 1)), atol=1e-4)
    for name in ("Pelvis", "L_Hip", "R_Knee", "Head"):
        np.testing.assert_allclose(frames.body_angvel[:, body_index(name)], 0.0, atol=1e-4)


def test_derive_yaw_rate_and_tangential_velocity():
    rate = 1.5
    frames = derive(yaw_clip(t=31, rate=rate))
    np.testing.assert_allclose(frames.body_angvel[:, 0], np.tile([0, 0, rate], (31, 1)), atol=1e-4)
    # Interior frames: v = v_root + omega x r (central differences of a circle, to O(dt^2)).
    head = body_index("Head")
    r = frames.body_pos[:, head] - frames.body_pos[:, 0]
    v = np.array([0.5, 0, 0]) + np.cross([0, 0, rate], r)
    np.testing.assert_allclose(frames.body_vel[1:-1, head], v[1:-1], atol=2e-3)


def test_derive_contacts_standing_and_lifted(standing_height):
    t = 10
    root = np.tile([0.3, -0.2, standing_height], (t, 1))
    standing = derive(MotionClip(30.0, root, rest_rot(t), name="stand"))
    np.testing.assert_array_equal(standing.contacts, np.ones((t, 2)))

    lifted = derive(MotionClip(30.0, root + [0, 0, 0.3], rest_rot(t), name="lifted"))
    np.testing.assert_array_equal(lifted.contacts, np.zeros((t, 2)))


def test_derive_contacts_need_slow_feet(standing_height):
    # Feet on the floor but sliding at 1.2 m/s (> CONTACT_SPEED): no contact.
    sliding = derive(walking_clip(t=10, speed=1.2, height=standing_height))
    np.testing.assert_array_equal(sliding.contacts, np.zeros((10, 2)))
    creeping = derive(walking_clip(t=10, speed=0.2, height=standing_height))
    np.testing.assert_array_equal(creeping.contacts, np.ones((10, 2)))


def test_derive_contacts_one_foot_raised(standing_height):
    # Bend the left hip forward 90 degrees about y: the left foot leaves the floor.
    t = 6
    local = rest_rot(t)
    local[:, body_index("L_Hip")] = [math.cos(-math.pi / 4), 0, math.sin(-math.pi / 4), 0]
    frames = derive(MotionClip(30.0, np.tile([0, 0, standing_height], (t, 1)), local, name="one_leg"))
    np.testing.assert_array_equal(frames.contacts[:, 0], 0.0)
    np.testing.assert_array_equal(frames.contacts[:, 1], 1.0)


# --- library ------------------------------------------------------------------------------


def write_library(folder, clips, splits=None):
    (folder / "clips").mkdir(parents=True)
    entries = []
    for i, clip in enumerate(clips):
        rel = f"clips/{clip.name}.npz"
        clip.save(folder / rel)
        entries.append(
            ClipEntry(
                id=clip.name, file=rel, source=clip.source or "mem", dataset="test",
                captions=[f"a person does {clip.name}"], split=(splits or ["train"] * len(clips))[i],
                duration=clip.duration, num_frames=clip.num_frames, fps=clip.fps,
            )
        )
    Manifest(clips=entries).write(folder)
    return folder


@pytest.fixture
def lib_clips():
    return [
        random_clip(t=20, fps=30.0, name="alpha", seed=1),
        yaw_clip(t=31, fps=30.0, rate=1.5, name="yaw"),
        random_clip(t=25, fps=60.0, name="gamma", seed=2),
    ]


@pytest.fixture
def library(tmp_path, lib_clips):
    folder = write_library(tmp_path / "lib", lib_clips, splits=["train", "train", "test"])
    return MotionLibrary(folder)


def assert_state_is_frame(state, b, frames, k, atol=1e-5):
    for name in ("body_pos", "body_vel", "body_angvel", "hinge_vel", "contacts", "hinge_pos"):
        np.testing.assert_allclose(getattr(state, name)[b].numpy(), getattr(frames, name)[k], atol=atol, err_msg=name)
    for name in ("body_rot", "local_rot"):
        dots = np.abs((getattr(state, name)[b].numpy() * getattr(frames, name)[k]).sum(-1))
        np.testing.assert_allclose(dots, 1.0, atol=atol, err_msg=name)
    np.testing.assert_allclose(state.root_pos[b].numpy(), frames.body_pos[k, 0], atol=atol)
    np.testing.assert_allclose(abs(float((state.root_rot[b].numpy() * frames.body_rot[k, 0]).sum())), 1.0, atol=atol)


def test_library_loads_manifest(library):
    assert len(library) == 3
    assert library.ids == ["alpha", "yaw", "gamma"]
    assert library.num_frames.tolist() == [20, 31, 25]
    np.testing.assert_allclose(library.durations.numpy(), [19 / 30, 1.0, 24 / 60], atol=1e-6)
    assert library.index_of("gamma") == 2


def test_manifest_round_trip(tmp_path, lib_clips):
    folder = write_library(tmp_path / "lib", lib_clips)
    m = Manifest.read(folder)
    assert [e.id for e in m.clips] == ["alpha", "yaw", "gamma"]
    assert m.entry("yaw").num_frames == 31
    assert m.clips[2].fps == 60.0


def test_state_at_exact_frame_times(library, lib_clips):
    frames = [derive(c) for c in lib_clips]
    for c, clip in enumerate(lib_clips):
        ks = np.arange(clip.num_frames)
        state = library.state([c] * len(ks), ks / clip.fps)
        assert state.body_pos.shape == (len(ks), 24, 3)
        assert state.hinge_pos.shape == (len(ks), 69)
        for b, k in enumerate(ks):
            assert_state_is_frame(state, b, frames[c], k)


def test_state_between_frames(library, lib_clips):
    frames = derive(lib_clips[1])  # yaw clip, 30 fps, pelvis yaw rate 1.5 rad/s
    k = 7
    state = library.state([1], [(k + 0.5) / 30.0])
    np.testing.assert_allclose(
        state.body_pos[0].numpy(), 0.5 * (frames.body_pos[k] + frames.body_pos[k + 1]), atol=1e-5
    )
    # Slerp midpoint: pelvis yaw at the half-frame time, halfway in angle from either frame.
    expected = zquat(1.5 * (k + 0.5) / 30.0)
    assert abs(float((state.body_rot[0, 0].double().numpy() * expected).sum())) == pytest.approx(1.0, abs=1e-6)
    rot = state.body_rot[0].double()
    a = torch.from_numpy(frames.body_rot[k]).double()
    b = torch.from_numpy(frames.body_rot[k + 1]).double()
    half = R.quat_angle(R.quat_mul(b, R.quat_conjugate(a))) / 2
    close(R.quat_angle(R.quat_mul(rot, R.quat_conjugate(a))), half, atol=1e-4)
    close(R.quat_angle(R.quat_mul(b, R.quat_conjugate(rot))), half, atol=1e-4)


def test_state_quarter_frame_is_linear(library, lib_clips):
    frames = derive(lib_clips[0])
    k = 3
    state = library.state([0], [(k + 0.25) / 30.0])
    expected = 0.75 * frames.body_pos[k] + 0.25 * frames.body_pos[k + 1]
    np.testing.assert_allclose(state.body_pos[0].numpy(), expected, atol=1e-5)
    expected_vel = 0.75 * frames.body_vel[k] + 0.25 * frames.body_vel[k + 1]
    np.testing.assert_allclose(state.body_vel[0].numpy(), expected_vel, atol=1e-4)


def test_state_clamps_times(library, lib_clips):
    frames = [derive(c) for c in lib_clips]
    state = library.state([0, 0, 2, 1], [100.0, -5.0, 24 / 60 + 0.01, -0.001])
    assert_state_is_frame(state, 0, frames[0], 19)
    assert_state_is_frame(state, 1, frames[0], 0)
    assert_state_is_frame(state, 2, frames[2], 24)
    assert_state_is_frame(state, 3, frames[1], 0)


def test_state_batched_mixed_clips(library, lib_clips):
    frames = [derive(c) for c in lib_clips]
    ids = [2, 0, 1, 2, 0]
    ks = [5, 5, 5, 24, 0]
    times = [k / lib_clips[c].fps for c, k in zip(ids, ks)]
    state = library.state(torch.tensor(ids), torch.tensor(times))
    assert state.body_pos.shape == (5, 24, 3)
    for b, (c, k) in enumerate(zip(ids, ks)):
        assert_state_is_frame(state, b, frames[c], k)
    # gamma is 60 fps: 5/60 s is its frame 5, not frame 10 or 2.
    assert not np.allclose(state.body_pos[0].numpy(), frames[2].body_pos[10], atol=1e-3)


def test_state_single_time_broadcasts(library, lib_clips):
    state = library.state([0, 1, 2], 0.1)
    assert state.body_pos.shape == (3, 24, 3)
    for b in range(3):
        single = library.state([b], [0.1])
        close(state.body_pos[b], single.body_pos[0])


def test_state_with_string_ids(library):
    by_name = library.state(["gamma", "alpha", "yaw"], [0.2, 0.1, 0.5])
    by_index = library.state([2, 0, 1], [0.2, 0.1, 0.5])
    for name in ("body_pos", "body_rot", "hinge_pos", "contacts"):
        close(getattr(by_name, name), getattr(by_index, name))


def test_state_unknown_id_raises_key_error(library):
    with pytest.raises(KeyError, match="walk_nonexistent_42"):
        library.state(["alpha", "walk_nonexistent_42"], [0.0, 0.0])
    with pytest.raises(KeyError, match="nope"):
        library.index_of("nope")


def test_state_bad_arguments(library):
    with pytest.raises(ValueError, match="3 clip ids but 2 times"):
        library.state([0, 1, 2], [0.0, 0.1])
    with pytest.raises(IndexError, match="out of range"):
        library.state([3], [0.0])
    with pytest.raises(IndexError):
        library.state([-1], [0.0])


def test_library_split_filter(tmp_path, lib_clips):
    folder = write_library(tmp_path / "lib", lib_clips, splits=["train", "test", "train"])
    train = MotionLibrary(folder, split="train")
    test = MotionLibrary(folder, split="test")
    assert train.ids == ["alpha", "gamma"]
    assert test.ids == ["yaw"]
    assert len(MotionLibrary(folder)) == 3
    frames = derive(lib_clips[2])
    state = train.state(["gamma"], [3 / 60])
    assert_state_is_frame(state, 0, frames, 3)


def test_library_clip_ids_selection(tmp_path, lib_clips):
    folder = write_library(tmp_path / "lib", lib_clips)
    lib = MotionLibrary(folder, clip_ids=["gamma", "alpha"])
    assert lib.ids == ["gamma", "alpha"]
    with pytest.raises(KeyError, match="missing_clip"):
        MotionLibrary(folder, clip_ids=["alpha", "missing_clip"])


def test_library_empty_selection_raises(tmp_path, lib_clips):
    folder = write_library(tmp_path / "lib", lib_clips, splits=["train"] * 3)
    with pytest.raises(ValueError, match="no clips selected"):
        MotionLibrary(folder, split="test")


def test_state_id_outside_loaded_split_raises_key_error(tmp_path, lib_clips):
    folder = write_library(tmp_path / "lib", lib_clips, splits=["train", "test", "train"])
    train = MotionLibrary(folder, split="train")
    with pytest.raises(KeyError, match="yaw"):
        train.state(["yaw"], [0.0])


def test_from_clips(lib_clips):
    lib = MotionLibrary.from_clips(lib_clips)
    assert lib.folder is None
    assert lib.ids == ["alpha", "yaw", "gamma"]
    assert len(lib) == 3
    frames = derive(lib_clips[1])
    state = lib.state(["yaw", "alpha"], [10 / 30, 100.0])
    assert_state_is_frame(state, 0, frames, 10)
    assert_state_is_frame(state, 1, derive(lib_clips[0]), 19)
    unnamed = MotionLibrary.from_clips([MotionClip(30.0, np.zeros((3, 3)), rest_rot(3))])
    assert unnamed.ids == ["clip0"]


def test_missing_manifest(tmp_path):
    (tmp_path / "empty").mkdir()
    with pytest.raises(FileNotFoundError, match="hetskills data build"):
        MotionLibrary(tmp_path / "empty")


def test_invalid_manifest(tmp_path):
    folder = tmp_path / "bad"
    folder.mkdir()
    (folder / "manifest.json").write_text('{"clips": [{"id": 3}]}')
    with pytest.raises(ValueError, match="not a valid library manifest"):
        MotionLibrary(folder)


def test_library_missing_clip_file_raises_clip_error(tmp_path, lib_clips):
    folder = write_library(tmp_path / "lib", lib_clips)
    (folder / "clips" / "yaw.npz").unlink()
    with pytest.raises(ClipError, match="yaw.npz"):
        MotionLibrary(folder)


def test_unknown_clip_id_hints_the_most_similar_ids():
    ids = ["bn1_bow_001", "bn1_dance_001", "bn1_kick_001", "bn1_punch_001", "bn1_run_001", "bn1_walk_normal_001",
           "bn2_walk_normal_001", "cmu_walk_normal_002"]
    m = Manifest(clips=[ClipEntry(id=i, file=f"clips/{i}.npz", source="s", dataset="d", duration=1.0, num_frames=31, fps=30.0)
                        for i in ids])
    with pytest.raises(KeyError) as exc:  # not the first ids sharing the prefix "bn1" (bow, dance, kick, ...)
        m.entry("bn1_walk_normal_01")
    assert exc.value.args[0] == ("unknown clip id 'bn1_walk_normal_01' (8 clips in the library; "
                                 "similar ids: bn1_walk_normal_001, bn2_walk_normal_001, cmu_walk_normal_002)")
    with pytest.raises(KeyError) as exc:
        m.entry("jump")
    assert exc.value.args[0] == "unknown clip id 'jump' (8 clips in the library)"
