"""Retargeting transfers motion across skeletons with other proportions and rest frames."""

from pathlib import Path

import numpy as np
import pytest
import torch

from hetskills_runtime.character import rotations as R
from hetskills_runtime.character.kinematics import skeleton_fk
from hetskills_runtime.character.skeleton import BODY_NAMES, smpl_skeleton
from hetskills_runtime.motion.presets import CMU, detect_preset, preset
from hetskills_runtime.motion.quality import quality_record, summarize
from hetskills_runtime.motion.retarget import JointMap, JointMapError, SourceMotion, retarget

DATA = Path(__file__).resolve().parents[2] / "shared" / "data"


def smpl_walk_like(num_frames=40, fps=30.0):
    """A synthetic SMPL motion: root moving forward, hips and knees swinging, arms down."""
    t = torch.arange(num_frames, dtype=torch.float64) / fps
    hinges = torch.zeros(num_frames, 69, dtype=torch.float64)
    swing = 0.5 * torch.sin(2 * np.pi * t)

    def dof(body, axis):
        return 3 * (BODY_NAMES.index(body) - 1) + "xyz".index(axis)

    hinges[:, dof("L_Hip", "y")] = -swing
    hinges[:, dof("R_Hip", "y")] = swing
    hinges[:, dof("L_Knee", "y")] = 0.6 * (1 + torch.sin(2 * np.pi * t)) / 2
    hinges[:, dof("L_Shoulder", "x")] = -1.2
    hinges[:, dof("R_Shoulder", "x")] = 1.2
    from hetskills_runtime.character.kinematics import hinges_to_local_rot

    local = hinges_to_local_rot(hinges)
    root = torch.stack([0.8 * t, torch.zeros_like(t), torch.full_like(t, 0.93)], -1)
    return root, local


def as_foreign_source(root, local, scale=1.3, seed=0):
    """The SMPL motion seen as another skeleton: bigger, with arbitrary joint-frame conventions."""
    pos, rot = skeleton_fk(smpl_skeleton(), root, local)
    rng = np.random.default_rng(seed)
    frame = torch.from_numpy(rng.normal(size=(24, 4)))
    frame = R.quat_normalize(frame)
    rot = R.quat_mul(rot, frame.expand_as(rot))  # each joint's frame rotated by a constant
    names = [f"src_{n}" for n in BODY_NAMES]
    return SourceMotion("synthetic", "synthetic.bvh", 30.0, names, smpl_skeleton().parents, pos * scale, rot)


def identity_map():
    return JointMap("identity", {n: f"src_{n}" for n in BODY_NAMES})


def test_recovers_the_motion_of_a_rescaled_skeleton_with_other_joint_frames():
    root, local = smpl_walk_like()
    source = as_foreign_source(root, local)
    result = retarget(source, identity_map())
    assert result.scale == pytest.approx(1 / 1.3, rel=1e-3)
    pos, _ = skeleton_fk(smpl_skeleton(), torch.from_numpy(result.clip.root_pos).double(), torch.from_numpy(result.clip.local_rot).double())
    truth, _ = skeleton_fk(smpl_skeleton(), root, local)
    # Up to the floor alignment (a vertical shift), the SMPL motion comes back.
    shift = (pos - truth)[..., 2].mean()
    err = (pos - truth - torch.tensor([0, 0, 1.0], dtype=pos.dtype) * shift).norm(dim=-1)
    assert err.mean() < 0.01 and err.max() < 0.05
    # The knee bend (a local rotation) is transferred, not a copy of source angles.
    knee = BODY_NAMES.index("L_Knee")
    angle = R.quat_angle(torch.from_numpy(result.clip.local_rot[:, knee]).double())
    np.testing.assert_allclose(angle.numpy(), R.quat_angle(local[:, knee]).numpy(), atol=0.1)


def test_missing_source_joints_are_listed_with_how_to_map():
    root, local = smpl_walk_like(5)
    source = as_foreign_source(root, local)
    with pytest.raises(JointMapError) as err:
        retarget(source, preset("cmu"))
    msg = str(err.value)
    assert "synthetic.bvh" in msg and "L_Knee <- LeftKnee" in msg and "--joint-map" in msg and "src_Pelvis" in msg


def test_detects_preset_from_joint_names():
    assert detect_preset(list(CMU.pairs.values()) + ["LThumb"]).name == "cmu"
    assert detect_preset(["Hips", "Spine"]) is None


@pytest.mark.skipif(not (DATA / "bandai-namco-1").is_dir(), reason="shared/data not present")
def test_bandai_walk_meets_the_quality_targets():
    from hetskills_runtime.motion.importers.bvh import bvh_source, parse_bvh

    torch.set_num_threads(1)
    path = DATA / "bandai-namco-1" / "data" / "dataset-1_walk_normal_001.bvh"
    source = bvh_source(parse_bvh(path), unit_scale=0.01)
    result = retarget(source, preset("bandai_namco"))
    record = quality_record(result, source)
    assert float(record["error_proportioned"].astype(np.float64).mean()) < 0.03
    assert float(np.maximum(-record["lowest_sole"], 0).mean()) < 0.02
    # Walking: both feet are planted part of the time and the planted sole sits on the floor.
    assert 0.2 < result.source_contacts.float().mean() < 0.8
    assert float(np.abs(record["planted_height"]).mean()) < 0.03
    # A wholly planted foot is flat; without the flat-foot term its heel sits ~18 mm up.
    assert 0.1 < result.source_flat_contacts.float().mean() and float(np.abs(record["heel_lift"]).mean()) < 0.003


def test_heel_lift_summary_skips_records_built_before_it_was_measured():
    base = {"error_proportioned": np.zeros(3), "error_uniform": np.zeros(3), "slide": np.zeros(2), "lowest_sole": np.zeros(3),
            "planted_height": np.zeros(2)}
    assert np.isnan(summarize("old", [base]).heel_lift_mean_cm)
    q = summarize("mixed", [base, {**base, "heel_lift": np.array([0.01, 0.03])}])
    assert q.clips == 2 and np.isclose(q.heel_lift_mean_cm, 2.0)
