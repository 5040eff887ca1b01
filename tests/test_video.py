"""Offscreen rendering and MP4 writing (hetskills_runtime.record.video)."""

import imageio.v2 as imageio
import numpy as np
import pytest

from hetskills_runtime.record.video import (
    ClipRenderer,
    RenderOptions,
    SkeletonOverlay,
    clip_qpos,
    frame_indices,
    render_clip,
    write_mp4,
)
from hetskills_runtime.character.skeleton import body_index, smpl_skeleton
from hetskills_runtime.motion.clip import MotionClip

SMALL = RenderOptions(width=160, height=120, fps=30.0)
KNEE_ANGLE = 0.8


def _walk_clip(frames: int = 12, fps: float = 30.0, step: float = 0.05) -> MotionClip:
    """Rest pose moving forward along +X while the left knee bends about its y hinge."""
    rot = np.zeros((frames, 24, 4))
    rot[..., 0] = 1.0
    angles = np.linspace(0.0, KNEE_ANGLE, frames)
    knee = body_index("L_Knee")
    rot[:, knee, 0], rot[:, knee, 2] = np.cos(angles / 2), np.sin(angles / 2)
    root = np.stack([np.arange(frames) * step, np.zeros(frames), np.full(frames, 0.95)], axis=1)
    return MotionClip(fps, root, rot, name="walk")


def _read_frames(path) -> list[np.ndarray]:
    with imageio.get_reader(path, format="FFMPEG") as reader:
        return [np.asarray(f) for f in reader]


def _red_pixels(img: np.ndarray) -> int:
    r, g, b = (img[..., i].astype(int) for i in range(3))
    return int(((r > 150) & (g < 80) & (b < 80)).sum())


def _rest_overlay(offset=(0.0, 0.0, 0.0)) -> SkeletonOverlay:
    skel = smpl_skeleton()
    rest = skel.rest_positions()
    return SkeletonOverlay(rest - rest[0] + np.array([0.0, 0.0, 0.95]), skel.parents).shifted(offset)


@pytest.fixture(scope="module")
def renderer():
    with ClipRenderer(SMALL) as rend:
        yield rend


def test_clip_qpos_layout():
    clip = _walk_clip()
    qpos = clip_qpos(clip)
    assert qpos.shape == (12, 76)
    np.testing.assert_allclose(qpos[:, :3], clip.root_pos, atol=1e-6)
    np.testing.assert_allclose(qpos[:, 3:7], np.tile([1.0, 0, 0, 0], (12, 1)), atol=1e-6)
    knee_y = 7 + 3 * (body_index("L_Knee") - 1) + 1
    assert qpos[-1, knee_y] == pytest.approx(KNEE_ANGLE, abs=1e-5)
    others = np.delete(qpos[:, 7:], knee_y - 7, axis=1)
    assert np.abs(others).max() < 1e-5


def test_render_clip_writes_readable_mp4(tmp_path, renderer):
    calls = []
    out = render_clip(_walk_clip(), tmp_path / "walk.mp4", progress=lambda i, n: calls.append((i, n)), renderer=renderer)
    frames = _read_frames(out)
    assert len(frames) == 12
    assert frames[0].shape == (120, 160, 3)
    assert frames[0].std() > 10.0
    assert calls[-1] == (12, 12) and len(calls) == 12
    assert sorted(p.name for p in tmp_path.iterdir()) == ["walk.mp4"]


def _skin_centre_x(img: np.ndarray) -> float:
    """Mean image column of the humanoid's skin-coloured pixels."""
    r, g, b = (img[..., i].astype(int) for i in range(3))
    skin = (r > 140) & (r > g + 25) & (g > b + 15) & (g > 70)
    assert skin.sum() > 200, "humanoid not visible"
    return float(np.nonzero(skin)[1].mean())


@pytest.mark.parametrize("track", [False, True])
def test_tracking_camera_keeps_the_humanoid_centred(tmp_path, track):
    clip = _walk_clip(frames=24, step=0.03)  # 0.7 m forward at 0.9 m/s
    opts = RenderOptions(width=160, height=120, fps=30.0, track=track)
    frames = _read_frames(render_clip(clip, tmp_path / "walk.mp4", opts))
    drift = abs(_skin_centre_x(frames[-1]) - _skin_centre_x(frames[0]))
    if track:
        assert drift < 10.0  # only the smoothing lag
    else:
        assert drift > 15.0  # a fixed camera sees it walk across the image


def test_output_rate_resamples_by_nearest_frame(tmp_path, renderer):
    clip = _walk_clip(frames=13, fps=60.0)  # 0.2 s
    np.testing.assert_array_equal(frame_indices(13, 60.0, 30.0), [0, 2, 4, 6, 8, 10, 12])
    out = render_clip(clip, tmp_path / "half.mp4", renderer=renderer)
    assert len(_read_frames(out)) == 7


def test_overlay_draws_red_skeleton(renderer):
    qpos = clip_qpos(_walk_clip())[0]
    renderer.reset_camera()
    plain = renderer.frame(qpos)
    renderer.reset_camera()
    with_overlay = renderer.frame(qpos, overlays=[_rest_overlay((0.0, 0.7, 0.0))])
    assert _red_pixels(with_overlay) > _red_pixels(plain) + 50


def test_overlays_per_frame_length_is_checked(tmp_path, renderer):
    with pytest.raises(ValueError, match="overlays_per_frame"):
        render_clip(_walk_clip(), tmp_path / "bad.mp4", overlays_per_frame=[[]] * 3, renderer=renderer)


def test_ghost_changes_the_image(renderer):
    qpos = clip_qpos(_walk_clip())[0]
    ghost = qpos.copy()
    ghost[1] -= 0.7
    renderer.reset_camera()
    plain = renderer.frame(qpos)
    renderer.reset_camera()
    ghosted = renderer.frame(qpos, ghost_qpos=ghost)
    changed = np.abs(plain.astype(int) - ghosted.astype(int)).max(axis=-1) > 30
    assert changed.sum() > 200


def test_failed_write_leaves_no_file(tmp_path):
    def broken():
        yield np.zeros((120, 160, 3), np.uint8)
        raise RuntimeError("render failed")

    target = tmp_path / "broken.mp4"
    with pytest.raises(RuntimeError, match="render failed"):
        write_mp4(broken(), target, fps=30)
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(ValueError, match="no frames"):
        write_mp4(iter(()), target, fps=30)
    assert list(tmp_path.iterdir()) == []


def test_options_reject_odd_sizes():
    with pytest.raises(ValueError, match="even"):
        RenderOptions(width=161, height=120)
