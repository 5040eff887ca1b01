"""SMPL-family importers: conversion maths, AMASS, SAMP and HumanML3D file handling.

Every input file is written here, in tmp_path, in the layout the loader expects.
"""

import pickle
import struct

import numpy as np
import pytest
import torch

from hetskills_runtime.character import rotations as R
from hetskills_runtime.character.kinematics import skeleton_fk
from hetskills_runtime.character.skeleton import SMPL_INDEX, body_index, skeleton_file, smpl_skeleton
from hetskills_runtime.motion.clip import ClipError
from hetskills_runtime.motion.importers.amass import load_amass
from hetskills_runtime.motion.importers.humanml3d import load_humanml3d, mirror_clip
from hetskills_runtime.motion.importers.samp import load_samp
from hetskills_runtime.motion.importers.smpl_pose import M_YUP_TO_ZUP as M
from hetskills_runtime.motion.importers.smpl_pose import smpl_pose_to_clip, world_map

S = np.diag([1.0, -1.0, 1.0])


# ---------------------------------------------------------------- references


def rodrigues(aa: np.ndarray) -> np.ndarray:
    """Axis-angle (..., 3) -> rotation matrices (..., 3, 3), written out independently."""
    theta = np.linalg.norm(aa, axis=-1, keepdims=True)
    k = aa / np.maximum(theta, 1e-12)
    kx, ky, kz = k[..., 0], k[..., 1], k[..., 2]
    zero = np.zeros_like(kx)
    cross = np.stack([zero, -kz, ky, kz, zero, -kx, -ky, kx, zero], -1).reshape(aa.shape[:-1] + (3, 3))
    s, c = np.sin(theta)[..., None], np.cos(theta)[..., None]
    return np.eye(3) + s * cross + (1 - c) * cross @ cross


def smpl_fk(aa24: np.ndarray, trans: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """SMPL joint positions and global rotations in the source world, as SMPL's linear blend
    skinning chains them (root transform [G0 | J0], children [R_i | J_i - J_parent], + trans)."""
    raw = np.load(skeleton_file())
    parents, offsets = raw["parents"].astype(int), raw["offsets"].astype(np.float64)
    rest = np.zeros_like(offsets)
    for i, p in enumerate(parents):
        rest[i] = offsets[i] if p < 0 else rest[p] + offsets[i]
    rel = rest.copy()
    rel[1:] -= rest[parents[1:]]
    local = np.zeros(aa24.shape[:2] + (4, 4))
    local[..., :3, :3] = rodrigues(aa24)
    local[..., :3, 3] = rel
    local[..., 3, 3] = 1.0
    chain = [local[:, 0]]
    for i in range(1, 24):
        chain.append(chain[parents[i]] @ local[:, i])
    world = np.stack(chain, axis=1)
    return world[..., :3, 3] + trans[:, None], world[..., :3, :3]


def project_fk(clip):
    root, local = torch.from_numpy(clip.root_pos).double(), torch.from_numpy(clip.local_rot).double()
    pos, rot = skeleton_fk(smpl_skeleton(), root, local)
    return pos.numpy(), R.quat_to_matrix(rot).numpy()


def random_motion(width: int, frames: int = 6, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    return rng.uniform(-1.0, 1.0, size=(frames, width)), rng.normal(scale=0.8, size=(frames, 3))


def aa_of(joints: list[tuple[int, tuple[float, float, float]]], width: int = 72, frames: int = 2) -> np.ndarray:
    """Poses of ``frames`` identical frames with the given (SMPL joint, axis-angle) set."""
    poses = np.zeros((frames, width))
    for joint, aa in joints:
        poses[:, 3 * joint : 3 * joint + 3] = aa
    return poses


def pose_clip(joints, up: str, width: int = 72, trans=(0.0, 0.0, 0.0)):
    return smpl_pose_to_clip(aa_of(joints, width), np.tile(trans, (2, 1)), 30.0, up=up)


def heading(clip) -> float:
    return float(R.heading_angle(torch.from_numpy(clip.local_rot[0, 0]).double()))


RX90 = (np.pi / 2, 0.0, 0.0)  # stands the Y-up SMPL model up in a Z-up world


# ---------------------------------------------------------------- conversion maths


@pytest.mark.parametrize("up", ["z", "y"])
@pytest.mark.parametrize("width", [66, 72, 156, 165])
def test_fk_matches_smpl_reference(up, width):
    poses, trans = random_motion(width)
    clip = smpl_pose_to_clip(poses, trans, 30.0, up=up)
    aa24 = np.zeros((len(poses), 24, 3))
    kept = 24 if width == 72 else 22
    aa24[:, :kept] = poses[:, : 3 * kept].reshape(len(poses), kept, 3)
    ref_pos, ref_rot = smpl_fk(aa24, trans)
    a = world_map(up)
    pos, rot = project_fk(clip)
    np.testing.assert_allclose(pos, (ref_pos @ a.T)[:, list(SMPL_INDEX)], atol=1e-5)
    np.testing.assert_allclose(rot, (a @ ref_rot @ M.T)[:, list(SMPL_INDEX)], atol=1e-5)


def test_identity_pose_is_rest_pose_upright_along_z():
    clip = pose_clip([], up="y")
    np.testing.assert_allclose(clip.local_rot[..., 0], 1.0, atol=1e-7)
    pos, _ = project_fk(clip)
    np.testing.assert_allclose(pos[0], smpl_skeleton().rest_positions(), atol=1e-6)
    head, pelvis = pos[0, body_index("Head")], pos[0, body_index("Pelvis")]
    assert 0.5 < head[2] - pelvis[2] < 0.7
    assert np.linalg.norm(head[:2] - pelvis[:2]) < 0.05
    assert pos[0, body_index("L_Wrist"), 1] > 0.5 > -0.5 > pos[0, body_index("R_Wrist"), 1]  # left is +y


def test_amass_standing_pose_is_upright():
    clip = pose_clip([(0, RX90)], up="z", width=156)
    pos, _ = project_fk(clip)
    assert 0.5 < pos[0, body_index("Head"), 2] - pos[0, body_index("Pelvis"), 2] < 0.7
    # The pelvis sits at trans + J0 whatever the root orientation (SMPL rotates about J0).
    np.testing.assert_allclose(clip.root_pos[0], M.T @ smpl_skeleton().offsets[0], atol=1e-6)


def test_yaw_about_world_up_turns_forward():
    # Y-up source: identity faces +x; +90 degrees about Y (the source up) faces +y.
    assert heading(pose_clip([], up="y")) == pytest.approx(0.0, abs=1e-6)
    assert heading(pose_clip([(0, (0.0, np.pi / 2, 0.0))], up="y")) == pytest.approx(np.pi / 2, abs=1e-6)
    # Z-up source: standing faces -y; a further +90 degrees about world Z faces +x.
    qx = R.axis_angle_to_quat(torch.tensor(RX90, dtype=torch.float64))
    qz = R.axis_angle_to_quat(torch.tensor([0.0, 0.0, np.pi / 2], dtype=torch.float64))
    yawed = tuple(R.quat_to_axis_angle(R.quat_mul(qz, qx)).tolist())
    assert heading(pose_clip([(0, RX90)], up="z")) == pytest.approx(-np.pi / 2, abs=1e-6)
    assert heading(pose_clip([(0, yawed)], up="z")) == pytest.approx(0.0, abs=1e-6)


@pytest.mark.parametrize("width", [72, 156, 165])
def test_hands_dropped_for_smplh_and_smplx(width):
    poses, trans = random_motion(width, seed=3)
    clip = smpl_pose_to_clip(poses, trans, 30.0)
    palms = clip.local_rot[:, [body_index("L_Hand"), body_index("R_Hand")]]
    if width == 72:  # SMPL's own palms are kept
        assert (np.abs(palms[..., 0]) < 0.999).all()
        return
    np.testing.assert_allclose(palms, np.tile([1.0, 0, 0, 0], (len(poses), 2, 1)), atol=1e-7)
    body_only = smpl_pose_to_clip(poses[:, :66], trans, 30.0)
    np.testing.assert_allclose(clip.local_rot, body_only.local_rot, atol=1e-7)


def test_unknown_layout_rejected():
    with pytest.raises(ClipError) as err:
        smpl_pose_to_clip(np.zeros((3, 100)), np.zeros((3, 3)), 30.0, name="odd")
    msg = str(err.value)
    assert "odd" in msg and "width 100" in msg and all(w in msg for w in ("66", "72", "156", "165"))


# ---------------------------------------------------------------- AMASS


@pytest.mark.parametrize("fps_key,width", [("mocap_framerate", 156), ("mocap_frame_rate", 165)])
def test_load_amass(tmp_path, fps_key, width):
    poses, trans = random_motion(width, frames=5)
    path = tmp_path / "walk_poses.npz"
    extra = {"betas": np.zeros(16), "gender": np.array("female"), fps_key: np.array(120.0)}
    np.savez(path, poses=poses, trans=trans, **extra)
    clip = load_amass(path)
    ref = smpl_pose_to_clip(poses, trans, 120.0, up="z")
    assert clip.fps == 120.0 and clip.num_frames == 5 and clip.name == "walk_poses" and clip.source == str(path)
    np.testing.assert_array_equal(clip.local_rot, ref.local_rot)
    np.testing.assert_array_equal(clip.root_pos, ref.root_pos)


@pytest.mark.parametrize("drop", ["poses", "trans", "mocap_framerate"])
def test_amass_missing_field_message(tmp_path, drop):
    arrays = {"poses": np.zeros((4, 156)), "trans": np.zeros((4, 3)), "mocap_framerate": np.array(60.0)}
    del arrays[drop]
    path = tmp_path / "x.npz"
    np.savez(path, **arrays)
    with pytest.raises(ClipError) as err:
        load_amass(path)
    msg = str(err.value)
    assert str(path) in msg and f"'{drop}'" in msg and "mocap_frame_rate" in msg
    if drop == "trans":
        expected = "missing 'trans' (an AMASS file has poses, trans and mocap_framerate or mocap_frame_rate)"
        assert msg == f"{path}: {expected}"


@pytest.mark.parametrize(
    "change,words",
    [
        ({"poses": None, "trans": None, "mocap_framerate": None, "betas": np.zeros(16)}, ["shape file", "betas"]),
        ({"trans": np.zeros((5, 3))}, ["trans", "(5, 3)", "(4, 156)"]),
        ({"poses": np.full((4, 156), np.nan)}, ["poses", "NaN"]),
        ({"mocap_framerate": -1.0}, ["mocap_framerate", "positive"]),
        ({"poses": np.zeros((4, 99))}, ["width 99", "165"]),
    ],
)
def test_amass_bad_file_messages(tmp_path, change, words):
    arrays = {"poses": np.zeros((4, 156)), "trans": np.zeros((4, 3)), "mocap_framerate": 60.0, "gender": np.array("male")}
    arrays = {k: v for k, v in {**arrays, **change}.items() if v is not None}
    path = tmp_path / "shape.npz"
    np.savez(path, **arrays)
    with pytest.raises(ClipError) as err:
        load_amass(path)
    assert str(path) in str(err.value) and all(w in str(err.value) for w in words)
    assert "\n" not in str(err.value)


# ---------------------------------------------------------------- SAMP


def py2_pickle(entries: dict) -> bytes:
    """A dict of float64 arrays and floats pickled the way Python 2 numpy did (str = raw bytes)."""
    def string(b: bytes) -> bytes:
        return b"T" + struct.pack("<I", len(b)) + b

    out = b"\x80\x02}("
    for key, value in entries.items():
        out += string(key.encode())
        if isinstance(value, float):
            out += b"G" + struct.pack(">d", value)
            continue
        arr = np.ascontiguousarray(value, dtype="<f8")
        shape = b"(" + b"".join(b"J" + struct.pack("<i", n) for n in arr.shape) + b"t"
        dtype = b"cnumpy\ndtype\n" + string(b"f8") + b"K\x00K\x01\x87R(K\x03" + string(b"<")
        dtype += b"NNNJ\xff\xff\xff\xffJ\xff\xff\xff\xffK\x00tb"  # dtype state (3, '<', None, None, None, -1, -1, 0)
        out += b"cnumpy.core.multiarray\n_reconstruct\ncnumpy\nndarray\nK\x00\x85" + string(b"b") + b"\x87R"
        out += b"(K\x01" + shape + dtype + b"\x89" + string(arr.tobytes()) + b"tb"
    return out + b"u."


@pytest.mark.parametrize("style", ["py3", "py2"])
def test_load_samp(tmp_path, style):
    poses, trans = random_motion(165, frames=4)
    entries = {"pose_est_fullposes": poses, "pose_est_trans": trans, "mocap_framerate": 120.0, "betas": np.zeros(10)}
    path = tmp_path / "chair_mo.pkl"
    path.write_bytes(pickle.dumps(entries, protocol=2) if style == "py3" else py2_pickle(entries))
    if style == "py2":
        with pytest.raises(UnicodeDecodeError):
            pickle.loads(path.read_bytes())  # really needs the latin1 fallback
    clip = load_samp(path)
    ref = smpl_pose_to_clip(poses, trans, 120.0, up="y")
    assert clip.fps == 120.0 and clip.name == "chair_mo"
    np.testing.assert_array_equal(clip.local_rot, ref.local_rot)
    np.testing.assert_allclose(clip.root_pos, ref.root_pos)
    z_up = load_samp(path, up="z")
    np.testing.assert_allclose(z_up.root_pos, smpl_pose_to_clip(poses, trans, 120.0, up="z").root_pos)


def test_samp_missing_field_and_unsafe_pickle(tmp_path):
    path = tmp_path / "bad.pkl"
    path.write_bytes(pickle.dumps({"pose_est_fullposes": np.zeros((4, 165)), "mocap_framerate": 30.0}))
    with pytest.raises(ClipError, match=r"bad\.pkl: missing 'pose_est_trans' \(a SAMP file has"):
        load_samp(path)
    evil = tmp_path / "evil.pkl"
    evil.write_bytes(b"cos\nsystem\n(S'echo hi'\ntR.")
    with pytest.raises(ClipError, match=r"evil\.pkl: .*os\.system"):
        load_samp(evil)
    listing = tmp_path / "list.pkl"
    listing.write_bytes(pickle.dumps([1, 2]))
    with pytest.raises(ClipError, match=r"list\.pkl: holds a list"):
        load_samp(listing)


# ---------------------------------------------------------------- mirroring


def reaching_left_clip():
    """Y-up source, so the project clip faces +x turned 30 degrees left; left arm out
    (T-pose), right arm down, pelvis shifted to +y."""
    return pose_clip([(0, (0.0, np.pi / 6, 0.0)), (17, (0.0, 0.0, 1.4))], up="y", trans=(0.5, 0.0, 0.0))


def test_mirror_swaps_left_and_right():
    clip = reaching_left_clip()
    mirrored = mirror_clip(clip, "M")
    pos, rot = project_fk(clip)
    mpos, mrot = project_fk(mirrored)
    lh, rh = body_index("L_Hand"), body_index("R_Hand")
    assert pos[0, lh, 1] > 0.8 and mpos[0, rh, 1] < -0.8  # the reaching hand, now the right one at -y
    np.testing.assert_allclose(mirrored.root_pos, clip.root_pos @ S, atol=1e-7)
    np.testing.assert_allclose(mpos[:, rh], pos[:, lh] @ S, atol=0.02)  # skeleton asymmetry only (about 1 cm)
    np.testing.assert_allclose(mpos[:, lh], pos[:, rh] @ S, atol=0.02)
    np.testing.assert_allclose(mrot[:, rh], S @ rot[:, lh] @ S, atol=1e-6)
    assert heading(mirrored) == pytest.approx(-heading(clip), abs=1e-6)
    np.testing.assert_allclose(mirror_clip(mirrored).local_rot, clip.local_rot, atol=0)


# ---------------------------------------------------------------- HumanML3D


def write_amass(path, frames: int, fps: float, seed: int = 0) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    poses, trans = random_motion(156, frames=frames, seed=seed)
    np.savez(path, poses=poses, trans=trans, mocap_framerate=np.array(fps))


@pytest.fixture
def humanml3d(tmp_path):
    amass, root = tmp_path / "amass", tmp_path / "HumanML3D"
    write_amass(amass / "KIT" / "3" / "kick_poses.npz", 200, 60.0)
    write_amass(amass / "BMLmovi" / "walk_poses.npz", 60, 50.0, seed=1)
    write_amass(amass / "Eyes_Japan_Dataset" / "a" / "jump_poses.npz", 240, 60.0, seed=2)
    (root / "texts").mkdir(parents=True)
    (root / "index.csv").write_text(
        "source_path,start_frame,end_frame,new_name\n"
        "./pose_data/KIT/3/kick_poses.npy,10,40,000000.npy\n"
        "./pose_data/KIT/3/gone_poses.npy,0,40,000001.npy\n"
        "./pose_data/KIT/3/kick_poses.npy,50,100,000002.npy\n"
        "./pose_data/BMLmovi/walk_poses.npy,0,20,000003.npy\n"
        "./pose_data/Eyes_Japan_Dataset/a/jump_poses.npy,0,10,000004.npy\n"
        "./pose_data/humanact12/humanact12/P01.npy,0,10,000005.npy\n"
        "./pose_data/KIT/3/kick_poses.npy,10,40,M000000.npy\n"
    )
    kicks = "a man kicks.#a/DET man/NOUN kick/VERB#0.0#0.0\n"
    lines = {
        "000000": kicks + "then he turns left#then/ADV turn/VERB#0.5#1.0\nwhole#whole/ADJ#nan#nan\n",
        "M000000": kicks + "then he turns right#then/ADV turn/VERB#0.5#1.0\n",
        "000001": "x#x#0.0#0.0\n",
        "000002": "end#end/NOUN#0.0#0.0\n",
        "000003": "walks#walk/VERB#0.5#1.0\n",
        "M000003": "walks#walk/VERB#0.5#1.0\n",
        "000004": "jumps#jump/VERB#0.0#0.0\n",
    }
    for name, text in lines.items():
        (root / "texts" / f"{name}.txt").write_text(text)
    return root, amass


def test_humanml3d_cuts_and_captions(humanml3d):
    root, amass = humanml3d
    result = load_humanml3d(root, amass)
    items = {item.clip.name: item for item in result.items}
    assert list(items) == ["000000", "000002", "000003", "000004"]
    assert {s.name: s.reason.split(":")[0] for s in result.skipped} == {
        "000001": "AMASS file not found", "000005": "HumanAct12 motion, not part of AMASS"}
    kick = items["000000"]
    full = load_amass(amass / "KIT" / "3" / "kick_poses.npz")
    assert kick.clip.num_frames == 88 and kick.clip.meta["amass_frames"] == (30, 118)  # 20 fps [10, 40) at 60 fps
    np.testing.assert_array_equal(kick.clip.root_pos, full.root_pos[30:118])
    assert kick.clip.duration == pytest.approx(29 / 20)
    whole = pytest.approx(29 / 20)
    assert [(c.text, c.start, c.end) for c in kick.captions] == [
        ("a man kicks.", 0.0, whole), ("then he turns left", 0.5, 1.0), ("whole", 0.0, whole)]
    assert kick.captions[1].tokens == ("then/ADV", "turn/VERB")
    assert items["000002"].clip.num_frames == 49  # end 100 clamped to the 67 20-fps frames there are
    walk = items["000003"]  # 50 fps: HumanML3D takes every 2nd frame, so its "20 fps" runs at 25
    assert walk.clip.num_frames == 39 and walk.clip.fps == 50.0
    assert (walk.captions[0].start, walk.captions[0].end) == (pytest.approx(0.4), pytest.approx(0.76))
    assert items["000004"].clip.meta["amass_frames"] == (180, 208)  # Eyes Japan: 3 s trimmed first


def test_humanml3d_mirrored(humanml3d):
    root, amass = humanml3d
    result = load_humanml3d(root, amass, include_mirrored=True)
    names = [item.clip.name for item in result.items]
    assert names == ["000000", "000002", "000003", "000004", "M000000", "M000003"]  # M000000 once
    assert {s.name: s.reason.split(":")[0] for s in result.skipped if s.name.startswith("M")} == {
        "M000001": "AMASS file not found", "M000002": "captions not found", "M000004": "captions not found",
        "M000005": "HumanAct12 motion, not part of AMASS"}
    items = dict(zip(names, result.items))
    mirrored, original = items["M000000"], items["000000"]
    np.testing.assert_array_equal(mirrored.clip.local_rot, mirror_clip(original.clip).local_rot)
    assert mirrored.clip.meta["mirrored"] and mirrored.captions[1].text == "then he turns right"


@pytest.mark.parametrize(
    "rows,line,words",
    [
        (None, 1, ["header"]),
        ("./pose_data/a.npy,0,10,0.npy\n./pose_data/b.npy,zero,10,1.npy\n", 3, ["start_frame", "'zero'"]),
        ("./pose_data/a.npy,0,10\n", 2, ["expected 4 fields"]),
        ("./pose_data/a.npy,10,5,0.npy\n", 2, ["start_frame < end_frame"]),
    ],
)
def test_humanml3d_malformed_index(tmp_path, rows, line, words):
    header = "source_path,start_frame,end_frame,new_name\n"
    (tmp_path / "index.csv").write_text("source,start,end,name\n" if rows is None else header + rows)
    with pytest.raises(ClipError) as err:
        load_humanml3d(tmp_path, tmp_path)
    assert f"index.csv: line {line}:" in str(err.value) and all(w in str(err.value) for w in words)


def test_a_rebuild_that_reuses_humanml3d_cuts_keeps_their_captions(humanml3d, tmp_path):
    from hetskills_runtime.motion.build import BuildConfig, build_library
    from hetskills_runtime.motion.sources import user_sources

    root, amass = humanml3d
    library = tmp_path / "lib"

    def build():
        return build_library(BuildConfig(None, library, workers=1, extra=user_sources(amass, None, root)))

    first = build()
    again = build()
    assert again.reused and not again.built
    captions = {e.id: e.captions for e in first.entries}
    assert captions["hml_000000"][:2] == ["a man kicks.", "then he turns left"]
    assert {e.id: e.captions for e in again.entries} == captions
