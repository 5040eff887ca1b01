"""The mujoco CPU backend: exact body kinematics, determinism, bad input and faults."""

import mujoco
import numpy as np
import pytest
import torch

from hetskills_runtime.sim.backend import HumanoidState, SimInputError, make_backend
from hetskills_runtime.sim.model import SimConfig, SimModel


@pytest.fixture(scope="module")
def model():
    return SimModel()


def standing(model, n, seed=0, noise=0.1):
    g = torch.Generator().manual_seed(seed)
    rot = torch.zeros(n, 4)
    rot[:, 0] = 1
    root = torch.tensor([[0.0, 0.0, model.standing_height]]).repeat(n, 1)
    root[:, 0] = torch.arange(n, dtype=torch.float32)
    return HumanoidState(root, rot, torch.zeros(n, 3), torch.zeros(n, 3), noise * torch.randn(n, 69, generator=g), torch.randn(n, 69, generator=g))


def test_readout_matches_mujoco_kinematics(model):
    sim = make_backend("mujoco", model, 3)
    sim.reset(torch.arange(3), standing(model, 3))
    targets = 0.3 * torch.randn(3, 69, generator=torch.Generator().manual_seed(1))
    out = sim.step(targets)
    out = sim.step(targets)
    data = mujoco.MjData(model.mj)
    vel6 = np.zeros(6)
    for env in range(3):
        mujoco.mj_setState(model.mj, data, sim.states[env], model.state_spec)
        mujoco.mj_forward(model.mj, data)
        np.testing.assert_allclose(out.body_pos[env].numpy(), data.xpos[model.body_ids], atol=1e-5)
        for k, body in enumerate(model.body_ids):
            mujoco.mj_objectVelocity(model.mj, data, mujoco.mjtObj.mjOBJ_XBODY, body, vel6, 0)
            np.testing.assert_allclose(out.body_vel[env, k].numpy(), vel6[3:], atol=1e-4)
            np.testing.assert_allclose(out.body_angvel[env, k].numpy(), vel6[:3], atol=1e-4)
    assert out.time[0] == pytest.approx(2 * model.config.control_dt, abs=1e-6)
    assert out.in_contact[:, [3, 4, 7, 8]].any() and out.joint_power.min() > 0


def test_standing_pd_holds_the_pose(model):
    sim = make_backend("mujoco", model, 2)
    sim.reset(torch.arange(2), standing(model, 2, noise=0.0))
    for _ in range(60):
        out = sim.step(torch.zeros(2, 69))
    assert (out.body_pos[:, 0, 2] - model.standing_height).abs().max() < 0.02
    assert not out.faulted.any()


def test_same_inputs_same_result(model):
    runs = []
    for _ in range(2):
        sim = make_backend("mujoco", model, 4, seed=3)
        sim.reset(torch.arange(4), standing(model, 4))
        for k in range(10):
            out = sim.step(0.2 * torch.sin(torch.arange(69.0) + k).repeat(4, 1))
        runs.append(out.body_pos)
    assert torch.equal(runs[0], runs[1])


def test_wrong_shapes_are_rejected_with_the_field(model):
    sim = make_backend("mujoco", model, 2)
    with pytest.raises(SimInputError, match=r"targets: expected a tensor of shape \(2, 69\), got \(2, 68\)"):
        sim.step(torch.zeros(2, 68))
    bad = standing(model, 2)
    bad.hinge_pos = torch.zeros(2, 23, 3)
    with pytest.raises(SimInputError, match=r"'hinge_pos': expected a tensor of shape \(2, 69\)"):
        sim.reset(torch.arange(2), bad)
    with pytest.raises(ValueError, match="unknown backend 'bullet'"):
        make_backend("bullet", model, 1)


def test_nan_targets_and_divergence_reset_one_env_only(model):
    sim = make_backend("mujoco", model, 3)
    sim.reset(torch.arange(3), standing(model, 3, noise=0.0))
    targets = torch.zeros(3, 69)
    targets[1, 10] = float("nan")
    out = sim.step(targets)
    assert out.faulted.tolist() == [False, True, False]
    assert torch.isfinite(out.body_pos).all()
    # Blow up env 2's velocities: it is flagged and put back to its reset state.
    sim.states[2, sim.qvel_slice] = 1e9
    out = sim.step(torch.zeros(3, 69))
    assert out.faulted.tolist() == [False, False, True]
    assert out.body_pos[2, 0, 0].item() == pytest.approx(2.0, abs=1e-4)  # its reset root x
    assert out.time[0] > out.time[2]
    out = sim.step(torch.zeros(3, 69))
    assert not out.faulted.any()


def test_hold_root_weld_follows_the_anchor():
    model = SimModel(SimConfig(hold_root=True))
    sim = make_backend("mujoco", model, 1)
    sim.reset(torch.arange(1), standing(model, 1, noise=0.0))
    rot = torch.tensor([[1.0, 0, 0, 0]])
    for k in range(30):
        sim.set_root_anchor(torch.tensor([[0.02 * k, 0.0, model.standing_height + 0.2]]), rot)
        out = sim.step(torch.zeros(1, 69))
    assert out.body_pos[0, 0, 2] == pytest.approx(model.standing_height + 0.2, abs=0.03)
    assert out.body_pos[0, 0, 0] == pytest.approx(0.58, abs=0.05)


def test_hold_root_mode_follows_a_clip_through_its_pd_targets():
    """Root held on the reference path, PD targets = reference hinges: the bodies follow."""
    from hetskills_runtime.character.kinematics import hinges_to_local_rot
    from hetskills_runtime.motion.clip import MotionClip
    from hetskills_runtime.motion.library import MotionLibrary
    from hetskills_runtime.sim.hold import hold_root_rollout

    fps, n = 30.0, 46
    t = np.arange(n) / fps
    hinges = np.zeros((n, 69))
    hinges[:, 3 * (15 - 1) + 0] = -0.8 * np.sin(np.pi * t)  # body 15 L_Shoulder, hinge x: the left arm swings
    hinges[:, 3 * (2 - 1) + 1] = 0.6 * np.sin(np.pi * t)  # body 2 L_Knee, hinge y
    local = hinges_to_local_rot(torch.from_numpy(hinges)).numpy()
    root = np.zeros((n, 3))
    root[:, 2] = SimModel().standing_height + 0.05
    library = MotionLibrary.from_clips([MotionClip(fps, root, local, "swing")])
    sim_q, ref_q, err = hold_root_rollout(library, "swing")
    assert sim_q.shape == ref_q.shape == (n - 1, 76)
    assert err.max() < 0.08
    # The simulated shoulder hinge lags but tracks its target.
    assert np.corrcoef(sim_q[:, 7 + 42], ref_q[:, 7 + 42])[0, 1] > 0.95


def test_assign_overwrites_the_chosen_rows_of_every_field():
    model = SimModel()
    state, other = standing(model, 4, seed=1), standing(model, 2, seed=2)
    rows = torch.tensor([False, True, False, True])
    before = state.select(~rows)
    state.assign(rows, other)
    for name in ("root_pos", "root_rot", "root_vel", "root_angvel", "hinge_pos", "hinge_vel"):
        torch.testing.assert_close(getattr(state, name)[rows], getattr(other, name))
        torch.testing.assert_close(getattr(state, name)[~rows], getattr(before, name))
    assert state.object_pos is None
