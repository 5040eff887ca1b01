"""BVH reading: hierarchy, channel orders, bad input with file:line messages."""

import textwrap

import numpy as np
import pytest
import torch

from hetskills_runtime.character import rotations as R
from hetskills_runtime.motion.importers.bvh import BvhError, bvh_global_transforms, parse_bvh

TWO_JOINTS = """\
HIERARCHY
ROOT Hips
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT Knee
  {
    OFFSET 0 -40 0
    CHANNELS 3 Xrotation Yrotation Zrotation
    End Site
    {
      OFFSET 0 -40 0
    }
  }
}
MOTION
Frames: 2
Frame Time: 0.0333333
0 90 0 0 0 0 0 0 0
10 90 0 90 0 0 90 0 0
"""


def write(tmp_path, text, name="clip.bvh"):
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    return path


def test_parses_hierarchy_channels_and_frames(tmp_path):
    motion = parse_bvh(write(tmp_path, TWO_JOINTS))
    assert motion.names == ["Hips", "Knee"]
    assert list(motion.parents) == [-1, 0]
    assert motion.joints[0].channels[3:] == ["Zrotation", "Xrotation", "Yrotation"]
    np.testing.assert_allclose(motion.joints[1].end_site, [0, -40, 0])
    assert motion.frames.shape == (2, 9)
    assert motion.fps == pytest.approx(30.0, rel=1e-4)


def test_global_transforms_apply_channels_in_listed_order(tmp_path):
    pos, rot = bvh_global_transforms(parse_bvh(write(tmp_path, TWO_JOINTS)), scale=0.01)
    # Frame 0: rest. The knee hangs 0.4 m below the hips at (0, 0.9, 0).
    np.testing.assert_allclose(pos[0, 1].numpy(), [0, 0.5, 0], atol=1e-9)
    # Frame 1: hips turned 90 deg about Z: the knee swings from -Y to +X; the root moved 0.1 m in X.
    np.testing.assert_allclose(pos[1, 0].numpy(), [0.1, 0.9, 0], atol=1e-9)
    np.testing.assert_allclose(pos[1, 1].numpy(), [0.5, 0.9, 0], atol=1e-9)
    # Knee channel Xrotation 90 composes after the parent's rotation.
    expected = R.quat_mul(R.euler_xyz_to_quat(torch.tensor([0.0, 0.0, np.pi / 2], dtype=torch.float64)),
                          R.euler_xyz_to_quat(torch.tensor([np.pi / 2, 0.0, 0.0], dtype=torch.float64)))
    assert abs(float((rot[1, 1] * expected).sum())) == pytest.approx(1.0, abs=1e-9)


def test_truncated_file_names_the_file_and_line(tmp_path):
    text = TWO_JOINTS.rsplit("\n", 2)[0] + "\n"  # drop the last frame
    path = write(tmp_path, text, "short.bvh")
    with pytest.raises(BvhError, match=r"short\.bvh:\d+: header says 2 frames but the file has 1 \(truncated\?\)"):
        parse_bvh(path)


def test_truncated_hierarchy(tmp_path):
    path = write(tmp_path, TWO_JOINTS.split("MOTION")[0][:120], "cut.bvh")
    with pytest.raises(BvhError, match=r"cut\.bvh:\d+: no MOTION section"):
        parse_bvh(path)


def test_channel_count_mismatch_names_the_line(tmp_path):
    text = TWO_JOINTS.replace("10 90 0 90 0 0 90 0 0", "10 90 0 90 0 0 90 0")
    with pytest.raises(BvhError, match=r"clip\.bvh:20: frame 2 has 8 values but the hierarchy declares 9 channels"):
        parse_bvh(write(tmp_path, text))


def test_unknown_channel_and_bad_number(tmp_path):
    with pytest.raises(BvhError, match=r"clip\.bvh:9: joint 'Knee': unknown channel 'Wrotation'"):
        parse_bvh(write(tmp_path, TWO_JOINTS.replace("Xrotation Yrotation Zrotation", "Wrotation Yrotation Zrotation")))
    with pytest.raises(BvhError, match=r"clip\.bvh:8: expected a number for OFFSET y, found 'abc'"):
        parse_bvh(write(tmp_path, TWO_JOINTS.replace("OFFSET 0 -40 0\n    CHANNELS", "OFFSET 0 abc 0\n    CHANNELS")))


def test_not_a_bvh(tmp_path):
    with pytest.raises(BvhError, match=r"x\.bvh:1: expected 'HIERARCHY'"):
        parse_bvh(write(tmp_path, "hello\nMOTION\nFrames: 1\n", "x.bvh"))
