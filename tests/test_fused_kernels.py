"""The fused CPU kernels compute what the torch kernels compute (to float32 rounding), the
switch that turns them off works, and the library's on-frame fast path reads stored frames."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
import torch

from hetskills_runtime.character import rotations as R
from hetskills_runtime.character.kinematics import hinges_to_local_rot
from hetskills_runtime.character.skeleton import body_index, smpl_skeleton
from hetskills_runtime.motion.clip import MotionClip
from hetskills_runtime.motion.library import MotionLibrary
from hetskills_runtime.motion import library as library_module
from hetskills_runtime.sim import fused_kernels
from skill_library.tracking import fused_reward
from hetskills_runtime.sim.body_kinematics import body_state, body_state_torch
from hetskills_runtime.sim.observations import goal_features, proprioception, tracking_features

pytestmark = pytest.mark.skipif(fused_kernels.numba is None, reason="numba not installed")


def _random_state(n: int, g: torch.Generator):
    q = lambda: R.quat_normalize(torch.randn(n, 24, 4, generator=g))  # noqa: E731
    v = lambda: torch.randn(n, 24, 3, generator=g)  # noqa: E731
    return SimpleNamespace(body_pos=v(), body_rot=q(), body_vel=v(), body_angvel=v())


def test_observations_match_the_torch_kernels():
    g = torch.Generator().manual_seed(3)
    state, refs = _random_state(7, g), [_random_state(7, g) for _ in range(2)]
    proprio, goal = fused_kernels.observations(state.body_pos, state.body_rot, state.body_vel, state.body_angvel, refs)
    torch.testing.assert_close(proprio, proprioception(state.body_pos, state.body_rot, state.body_vel, state.body_angvel), atol=1e-5, rtol=0)
    torch.testing.assert_close(goal, goal_features(state, refs), atol=1e-5, rtol=0)
    assert goal.shape == (7, 2 * 576) and proprio.shape == (7, 289)


@pytest.mark.parametrize("fused", ["1", "0"])
def test_references_stacked_as_rows_are_the_list_of_them(monkeypatch, fused):
    g = torch.Generator().manual_seed(6)
    state, refs = _random_state(3, g), [_random_state(3, g) for _ in range(2)]
    stacked = SimpleNamespace(**{name: torch.cat([getattr(r, name) for r in refs]) for name in fused_kernels.REFERENCE_FIELDS})
    monkeypatch.setenv("HETSKILLS_FUSED", fused)
    for a, b in zip(tracking_features(state, stacked), tracking_features(state, refs)):
        assert torch.equal(a, b)


def test_body_state_matches_the_torch_kernel():
    skeleton = smpl_skeleton()
    parents, offsets = skeleton.parents, torch.as_tensor(skeleton.offsets, dtype=torch.float32)
    g = torch.Generator().manual_seed(5)
    n = 9
    args = (torch.randn(n, 3, generator=g), R.quat_normalize(torch.randn(n, 4, generator=g)), torch.randn(n, 3, generator=g),
            torch.randn(n, 3, generator=g), torch.randn(n, 69, generator=g), torch.randn(n, 69, generator=g))
    fused = body_state(parents, offsets, *args)  # dispatches to the fused kernel on the CPU
    reference = body_state_torch(parents, offsets, *args)
    for name in ("pos", "rot", "vel", "angvel"):
        torch.testing.assert_close(getattr(fused, name), getattr(reference, name), atol=2e-5, rtol=1e-5)


def test_switch_off_uses_the_torch_kernels(monkeypatch):
    g = torch.Generator().manual_seed(4)
    state, refs = _random_state(3, g), [_random_state(3, g)]
    assert fused_kernels.available(state.body_pos)
    monkeypatch.setenv("HETSKILLS_FUSED", "0")
    assert not fused_kernels.available(state.body_pos)
    proprio, goal = tracking_features(state, refs)
    assert torch.equal(goal, goal_features(state, refs))
    assert not fused_kernels.available(torch.zeros(1, device="meta"))


def test_on_frame_queries_read_the_stored_frames(monkeypatch):
    rng = np.random.default_rng(0)
    clips = []
    for k, t in enumerate((40, 25)):
        hinges = torch.tensor(rng.uniform(-0.6, 0.6, size=(t, 69)))
        root_q = R.quat_normalize(torch.tensor(rng.normal(size=(t, 4)) * 0.1 + [1, 0, 0, 0]))
        root = np.cumsum(rng.normal(scale=0.02, size=(t, 3)), axis=0) + [0, 0, 0.9]
        clips.append(MotionClip(30.0, root, hinges_to_local_rot(hinges, root_q).numpy(), name=f"c{k}"))
    lib = MotionLibrary.from_clips(clips)
    ids = torch.tensor([0, 1, 0, 1, 0])
    exact = torch.tensor([0.0, 3.0, 17.0, 24.0, 39.0], dtype=torch.float64) / 30.0
    noisy = exact + torch.tensor([0.0, 1e-6, -1e-6, 0.0, 0.0], dtype=torch.float64)  # float noise stays on the frame
    fast = lib.state(ids, noisy)
    monkeypatch.setattr(library_module, "_ON_FRAME", -1.0)  # force interpolation everywhere
    slow = lib.state(ids, exact)
    for name in ("body_pos", "body_vel", "hinge_pos", "hinge_vel", "contacts_smooth"):
        torch.testing.assert_close(getattr(fast, name), getattr(slow, name), atol=1e-4, rtol=0)
    dot = (fast.body_rot * slow.body_rot).sum(-1).abs()
    torch.testing.assert_close(dot, torch.ones_like(dot), atol=1e-5, rtol=0)
    # Between frames, the interpolating path still runs.
    monkeypatch.setattr(library_module, "_ON_FRAME", 1e-3)
    half = lib.state(torch.tensor([0]), torch.tensor([0.5 / 30.0]))
    ends = lib.state(torch.tensor([0, 0]), torch.tensor([0.0, 1.0 / 30.0]))
    torch.testing.assert_close(half.body_pos[0], ends.body_pos.mean(0), atol=1e-6, rtol=0)


def test_readout_matches_the_torch_path():
    from hetskills_runtime.sim.model import SimModel
    from hetskills_runtime.sim.mujoco_backend import MujocoBackend

    sim = MujocoBackend(SimModel(), 4, threads=1)
    g = torch.Generator().manual_seed(6)
    for _ in range(6):  # the humanoid starts standing and slumps under random targets: contacts and motion
        fused = sim.step(0.3 * torch.randn(4, 69, generator=g))
    qpos = torch.from_numpy(sim.states[:, sim.qpos_slice]).float()
    qvel = torch.from_numpy(sim.states[:, sim.qvel_slice]).float()
    reference = sim._humanoid_readout(qpos, qvel, torch.from_numpy(sim._out_sensor).float())
    assert fused.in_contact.any() and fused.joint_power.min() > 0
    assert torch.equal(fused.in_contact, reference["in_contact"])
    for name, value in reference.items():
        torch.testing.assert_close(getattr(fused, name), value, atol=2e-5, rtol=1e-5, msg=name)
    sim.close()


def _reward_batch(n: int = 11, seed: int = 8):
    """A random readout and reference with errors in the exponentials' useful range, contacts, and
    joint power from 0 to 1e5 W (beyond the energy clip in the upper rows)."""
    g = torch.Generator().manual_seed(seed)
    sim, ref = _random_state(n, g), _random_state(n, g)
    ref.body_pos = sim.body_pos + 0.1 * torch.randn(n, 24, 3, generator=g)
    sim.in_contact = torch.rand(n, 24, generator=g) < 0.3
    sim.joint_power = torch.linspace(0.0, 1e5, n)
    ref.contacts_smooth = torch.rand(n, 2, generator=g)
    action, prev = torch.randn(n, 69, generator=g), torch.randn(n, 69, generator=g)
    feet = np.array([[body_index(f"{s}_Ankle"), body_index(f"{s}_Toe")] for s in ("L", "R")])  # (foot, body), as the task's
    sim_feet = torch.stack([sim.in_contact[:, torch.from_numpy(f)].any(-1) for f in feet], -1)
    return sim, ref, feet, sim_feet, action, prev


# Every weight and coefficient changed from its default, and the energy clip moved (still active for some rows).
_CUSTOM_REWARD = dict(
    scales={"gp": 0.6, "gr": 0.25, "jv": 0.15, "jav": 0.05, "rh": 0.3, "contact": -0.2, "smooth": -0.03, "energy": -2e-5},
    coefficients={"gp": 80.0, "gr": 4.0, "jv": 0.7, "jav": 0.2, "rh": 120.0},
    energy_floor=-0.4,
)
_REWARD_CONFIGS = pytest.mark.parametrize("config", [{}, _CUSTOM_REWARD], ids=["default", "custom"])


@_REWARD_CONFIGS
def test_tracking_reward_matches_the_reward_functions(config):
    from skill_library.tracking.rewards import TERM_NAMES, TrackingRewardConfig, tracking_reward

    sim, ref, feet, sim_feet, action, prev = _reward_batch()
    cfg = TrackingRewardConfig(**config)
    terms, worst, mean = fused_reward.tracking_reward(cfg, sim, ref, feet, action, prev)
    total, expected = tracking_reward(cfg, sim, ref, sim_feet, ref.contacts_smooth, action, prev)
    assert terms.shape == (len(TERM_NAMES), 11) and tuple(expected) == TERM_NAMES
    for k, name in enumerate(TERM_NAMES):
        torch.testing.assert_close(terms[k], expected[name], atol=1e-6, rtol=1e-5, msg=name)
    torch.testing.assert_close(terms.sum(0), total, atol=1e-6, rtol=1e-5)
    assert (terms[7] == cfg.energy_floor).any() and (terms[7] > cfg.energy_floor).any()
    error = (sim.body_pos - ref.body_pos).norm(dim=-1)
    torch.testing.assert_close(worst, error.max(-1).values, atol=1e-6, rtol=0)
    torch.testing.assert_close(mean, error.mean(-1), atol=1e-6, rtol=0)


@_REWARD_CONFIGS
def test_tracking_reward_term_by_term(config):
    """With every other scale 0, the fused total is the specification's term, and only the row of
    that term's place in TERM_NAMES is non-zero (the stacked order is TERM_NAMES)."""
    from skill_library.tracking.rewards import TERM_NAMES, TrackingRewardConfig, tracking_reward

    sim, ref, feet, sim_feet, action, prev = _reward_batch()
    full = TrackingRewardConfig(**config)
    _, expected = tracking_reward(full, sim, ref, sim_feet, ref.contacts_smooth, action, prev)
    for k, name in enumerate(TERM_NAMES):
        only = {other: (full.scales[name] if other == name else 0.0) for other in TERM_NAMES}
        cfg = TrackingRewardConfig(**{**config, "scales": only})
        terms, _, _ = fused_reward.tracking_reward(cfg, sim, ref, feet, action, prev)
        torch.testing.assert_close(terms.sum(0), expected[name], atol=1e-6, rtol=1e-5, msg=name)
        assert terms[k].any(), name
        assert not torch.cat([terms[:k], terms[k + 1:]]).any(), name
        total, alone = tracking_reward(cfg, sim, ref, sim_feet, ref.contacts_smooth, action, prev)
        assert torch.equal(total, alone[name]), name  # the specification's other terms vanish too
    assert (expected["energy"] == full.energy_floor).any() and (expected["energy"] > full.energy_floor).any()


def test_numpy_frame_lookup_equals_the_torch_one():
    rng = np.random.default_rng(1)
    clips = []
    for k, t in enumerate((40, 25, 7)):
        hinges = torch.tensor(rng.uniform(-0.6, 0.6, size=(t, 69)))
        root_q = R.quat_normalize(torch.tensor(rng.normal(size=(t, 4)) * 0.1 + [1, 0, 0, 0]))
        clips.append(MotionClip(30.0, np.zeros((t, 3)) + [0, 0, 0.9], hinges_to_local_rot(hinges, root_q).numpy(), name=f"c{k}"))
    lib = MotionLibrary.from_clips(clips)
    ids = torch.tensor(rng.integers(0, 3, size=200))
    times = torch.tensor(rng.uniform(-0.5, 2.0, size=200))  # before the start, between frames, past the end
    times[:50] = torch.round(times[:50] * 30.0) / 30.0
    for a, b in zip(lib._locate(ids, times), lib._locate_numpy(ids, times)):
        assert torch.equal(a, b)
