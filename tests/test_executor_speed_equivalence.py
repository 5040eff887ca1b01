"""The executor's fast tracking-goal path gives the numbers of the straightforward computation.

:meth:`ClipSchedule.references` serves the K future frames from references it aligned for many
control steps at once (one library query and one alignment per ``WINDOW_STEPS`` steps), with
the clip's turn cached per unit; the goal then goes through the fused kernel. The reference here
is the straightforward computation: one library query and one :func:`align_reference` per future
frame and step, then the torch observation functions.
"""

from types import SimpleNamespace

import numpy as np
import pytest
import torch

from hetskills_runtime.character import rotations as R
from hetskills_runtime.motion.clip import MotionClip
from hetskills_runtime.motion.library import MotionLibrary
from hetskills_runtime.program.transition import Transition
from hetskills_runtime.sim.observations import goal_features, proprioception
from skill_library.tracking.goal import align_reference
from skill_library.tracking.skill import WINDOW_STEPS, ClipSchedule, TrackingSkill

DT = 1.0 / 30.0


def _moving_library() -> MotionLibrary:
    """One 2 s clip at 30 fps: the root walks along x and turns, every joint swings."""
    frames = 61
    time = np.arange(frames, dtype=np.float32) / 30.0
    g = np.random.default_rng(0)
    axes = g.normal(size=(24, 3)).astype(np.float32)
    axes /= np.linalg.norm(axes, axis=-1, keepdims=True)
    angles = 0.4 * np.sin(2.0 * time[:, None] + g.uniform(0, 6, size=24)[None])
    rot = np.concatenate([np.cos(angles / 2)[..., None], np.sin(angles / 2)[..., None] * axes[None]], axis=-1).astype(np.float32)
    pos = np.stack([1.1 * time, 0.2 * np.sin(time), 0.9 + 0.02 * np.cos(3 * time)], axis=-1).astype(np.float32)
    return MotionLibrary.from_clips([MotionClip(30.0, pos, rot, "moving")])


def _straightforward_references(schedule: ClipSchedule, t: float) -> list:
    """The K references as the executor computed them before: one query and one alignment per frame."""
    n, refs = len(schedule.yaw), []
    for k in range(1, schedule.future_frames + 1):
        clip_t = schedule.start + t * schedule.speed
        time = min(clip_t + k * schedule.dt * schedule.speed, schedule.end)
        ref = align_reference(schedule.library.state([schedule.clip] * n, [time] * n), schedule.yaw, schedule.shift)
        refs.append(schedule.transition.apply(ref, t + k * schedule.dt) if schedule.transition is not None else ref)
    return refs


def _character(library: MotionLibrary, n: int, seed: int) -> SimpleNamespace:
    """A character near the clip: its pose at 0.3 s, turned, moved and jittered per episode."""
    g = torch.Generator().manual_seed(seed)
    ref = library.state([0] * n, [0.3] * n)
    yaw = torch.rand(n, generator=g) * 2.0 - 1.0
    q = R.quat_from_axis_and_angle(torch.tensor([0.0, 0.0, 1.0]).expand(n, 3), yaw)[:, None].expand(n, 24, 4)
    rot = R.quat_normalize(R.quat_mul(q, ref.body_rot) + 0.05 * torch.randn(n, 24, 4, generator=g))
    return SimpleNamespace(body_pos=R.quat_rotate(q, ref.body_pos) + 0.1 * torch.randn(n, 24, 3, generator=g), body_rot=rot,
                           body_vel=torch.randn(n, 24, 3, generator=g), body_angvel=torch.randn(n, 24, 3, generator=g))


def _schedule(library: MotionLibrary, n: int, frames: int, speed: float, blend: bool, end: float = 1.9,
              start: float = 0.1) -> ClipSchedule:
    g = torch.Generator().manual_seed(frames)
    yaw, shift = torch.rand(n, generator=g) * 4.0 - 2.0, torch.randn(n, 2, generator=g)
    schedule = ClipSchedule(library, 0, start, end, speed, yaw, shift, frames, DT)
    if blend:
        character = _character(library, n, seed=7)
        first = align_reference(library.state([0] * n, [start] * n), yaw, shift)
        schedule.transition = Transition.from_character(character.body_pos, character.body_rot, character.body_vel, first, 0.3)
    return schedule


NEAR_FRAME = 0.1 + 0.0004 / 30.0  # 0.0004 frames past a stored frame: a query of it alone returns that frame


# Speeds 1 and 2 put the K frames whole stored frames apart (one library query); 0.5 puts them half a frame apart (one
# near a stored frame, the next between two: one query per frame, else the near one would be interpolated too); an end
# between stored frames holds the last frames there.
@pytest.mark.parametrize("n, frames, speed, blend, start, end", [
    (1, 2, 1.0, False, 0.1, 1.9), (3, 2, 0.7, False, 0.1, 1.9), (2, 3, 1.3, True, 0.1, 1.9), (1, 1, 1.0, True, 0.1, 1.9),
    (2, 2, 0.5, False, NEAR_FRAME, 1.9), (1, 3, 2.0, False, NEAR_FRAME, 1.9), (2, 2, 1.0, False, NEAR_FRAME, 1.75 + 0.5 / 30.0),
])
def test_the_batched_references_are_the_per_frame_ones(n, frames, speed, blend, start, end):
    library = _moving_library()
    schedule = _schedule(library, n, frames, speed, blend, end, start)
    for t in (0.0, 0.1, 0.25, 1.6, 1.65, 1.7, 2.5):  # on and between stored frames, during and after the blend, at and past the end
        fast, slow = schedule.references(t), _straightforward_references(schedule, t)
        assert len(fast) == len(slow) == frames
        for a, b in zip(fast, slow):
            for name in ("body_pos", "body_rot", "body_vel", "body_angvel", "local_rot", "hinge_pos", "hinge_vel"):
                torch.testing.assert_close(getattr(a, name), getattr(b, name), atol=1e-6, rtol=0.0)  # bit-equal here
        for k in range(1, frames + 1):
            torch.testing.assert_close(schedule.reference(t, k).body_pos, slow[k - 1].body_pos, atol=1e-6, rtol=0.0)


# Unit time as the executor counts it (dt added every step) over more steps than one preparation covers and past the
# clip's end; speed 0.5 from just past a stored frame alternates frames on and between stored ones in every preparation.
@pytest.mark.parametrize("n, frames, speed, blend, start, end", [
    (1, 2, 1.0, False, 0.1, 1.9), (2, 2, 0.5, False, NEAR_FRAME, 1.9), (3, 1, 1.3, True, 0.1, 1.9),
    (1, 2, 1.0, False, NEAR_FRAME, 1.75 + 0.5 / 30.0),
])
def test_the_references_of_consecutive_steps_are_the_per_frame_ones(n, frames, speed, blend, start, end):
    library = _moving_library()
    schedule = _schedule(library, n, frames, speed, blend, end, start)
    t = 0.0
    for _ in range(2 * WINDOW_STEPS + 5):
        fast, slow = schedule.references(t), _straightforward_references(schedule, t)
        for a, b in zip(fast, slow, strict=True):
            for name in ("body_pos", "body_rot", "body_vel", "body_angvel", "local_rot", "hinge_pos", "hinge_vel"):
                torch.testing.assert_close(getattr(a, name), getattr(b, name), atol=1e-6, rtol=0.0)
        t += DT


@pytest.mark.parametrize("n, blend", [(1, False), (4, True)])
def test_the_tracking_goal_is_the_straightforward_observation(n, blend):
    library = _moving_library()
    schedule = _schedule(library, n, 2, 0.9, blend)
    skill = TrackingSkill()
    for seed, t in enumerate((0.0, 0.2, 0.55, 1.0)):
        state = _character(library, n, seed)
        inputs = skill.goal(state, schedule, t)
        refs = _straightforward_references(schedule, t)
        expected_proprio = proprioception(state.body_pos, state.body_rot, state.body_vel, state.body_angvel)
        torch.testing.assert_close(inputs["proprioception"], expected_proprio, atol=1e-5, rtol=0.0)
        torch.testing.assert_close(inputs["goal"], goal_features(state, refs), atol=1e-5, rtol=0.0)
        torch.testing.assert_close(schedule.aimed_at.body_pos, refs[0].body_pos, atol=1e-6, rtol=0.0)
        assert schedule.aimed_clip_time == pytest.approx(schedule.start + (t + DT) * schedule.speed)
