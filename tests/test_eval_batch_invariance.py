"""Issue 31: a clip's evaluation result must not depend on how many environments are batched.

Batched float32 matmuls round differently for different batch sizes (the BLAS picks its kernel
by shape), and closed-loop tracking amplifies a 1e-7 difference in one action into different
results; ``evaluate_tracking`` runs the policy in fixed-size chunks so every row sees the
same arithmetic whatever ``num_envs`` is.
"""

import numpy as np
import pytest
import torch

from hetskills_runtime.character.skeleton import NUM_DOFS
from hetskills_runtime.decoder import SharedDecoder
from hetskills_runtime.motion.clip import MotionClip
from hetskills_runtime.motion.library import MotionLibrary
from hetskills_runtime.sim.model import SimModel
from skill_library.tracking import TrackingEncoder
from hetskills_runtime.env.observation import split_flat
from hetskills_runtime.sim.observations import GOAL_FRAME_DIM, PROPRIO_DIM
from skill_library.tracking.eval import POLICY_BATCH, _act, evaluate_tracking
from skill_library.tracking.policy import TrackingPolicy

FPS = 30.0


def _clip(name: str, seconds: float, speed: float, swing: float, joint: int) -> MotionClip:
    """The rest pose, walking the root forward at ``speed`` while joint ``joint`` swings."""
    n = int(round(seconds * FPS)) + 1
    t = np.arange(n) / FPS
    rot = np.zeros((n, 24, 4), np.float32)
    rot[..., 0] = 1
    half = 0.5 * swing * np.sin(2 * np.pi * t)
    rot[:, joint, 0], rot[:, joint, 1] = np.cos(half), np.sin(half)
    root = np.zeros((n, 3), np.float32)
    root[:, 2] = SimModel().standing_height
    root[:, 0] = speed * t
    return MotionClip(FPS, root, rot, name)


@pytest.fixture(scope="module")
def library():
    specs = [("a", 0.5, 0.0, 0.8, 16), ("b", 0.7, 0.5, 0.5, 1), ("c", 0.3, 0.0, 1.2, 17), ("d", 0.5, 1.0, 0.3, 4),
             ("e", 0.4, 0.3, 0.9, 18)]
    return MotionLibrary.from_clips([_clip(*s) for s in specs])


@pytest.fixture(scope="module")
def policy():
    # Default-sized networks (the shipped skill's shapes): tiny ones can round identically at every batch size.
    torch.manual_seed(3)
    return TrackingPolicy(TrackingEncoder(), SharedDecoder()).eval()


@pytest.mark.parametrize("steps", [1, 2])
def test_policy_rows_do_not_depend_on_the_batch(policy, steps):
    flat = torch.randn(2 * POLICY_BATCH + 3, policy.encoder.config.input_dim, generator=torch.Generator().manual_seed(0))
    obs = split_flat(flat, {"proprioception": PROPRIO_DIM, "goal": 2 * GOAL_FRAME_DIM, "history": NUM_DOFS})
    with torch.no_grad():
        full = _act(policy, obs, steps)
        assert full.shape == (len(flat), NUM_DOFS)
        for rows in (slice(0, 1), slice(5, 8), slice(POLICY_BATCH - 2, POLICY_BATCH + 5)):
            assert torch.equal(_act(policy, obs.rows(rows), steps), full[rows])
        flipped = obs.rows(torch.arange(len(flat) - 1, -1, -1))
        assert torch.equal(_act(policy, flipped, steps), full.flip(0))  # a row's place in the batch does not matter either


def test_per_clip_results_are_identical_for_1_3_and_8_envs(policy, library):
    runs = {n: evaluate_tracking(policy, library, num_envs=n) for n in (1, 3, 8)}
    assert runs[8].extra["num_envs"] == len(library)  # capped at the clip count; with 3, envs idle at the queue's end
    expected = [(c.clip_id, c.frames, c.success, c.faulted, c.max_error_m, c.mpjpe_mm, c.root_relative_mm, c.root_drift_mm,
                 c.root_height_mm) for c in runs[1].clips]
    for n in (3, 8):
        got = [(c.clip_id, c.frames, c.success, c.faulted, c.max_error_m, c.mpjpe_mm, c.root_relative_mm, c.root_drift_mm,
                c.root_height_mm) for c in runs[n].clips]
        assert got == expected, f"num_envs={n} differs from num_envs=1"


def test_more_environments_finishing_at_once_than_clips_left(policy):
    """Three environments end their (equally long) clips on the same step with one clip left to start."""
    library = MotionLibrary.from_clips([_clip(name, 0.3, 0.0, 0.5, 5) for name in "pqrs"])
    result = evaluate_tracking(policy, library, num_envs=3)
    assert [c.clip_id for c in result.clips] == list("pqrs") and all(c.frames == 9 for c in result.clips)
