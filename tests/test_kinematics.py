import mujoco
import numpy as np
import pytest
import torch

from hetskills_runtime.character.kinematics import hinges_to_local_rot, local_rot_to_hinges, skeleton_fk
from hetskills_runtime.character.mjcf import build_model
from hetskills_runtime.character.skeleton import BODY_NAMES, NUM_DOFS, smpl_skeleton


@pytest.fixture(scope="module")
def model():
    return build_model()


def test_model_structure(model):
    assert model.nbody == 25 and model.nu == NUM_DOFS == 69
    assert model.nq == 7 + 69
    assert [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, i + 1) for i in range(24)] == list(BODY_NAMES)
    assert 60.0 <= model.body_mass.sum() <= 75.0


def test_fk_matches_mujoco_on_random_poses(model):
    rng = np.random.default_rng(0)
    data = mujoco.MjData(model)
    skel = smpl_skeleton()
    for _ in range(20):
        root_pos = rng.normal(size=3)
        root_quat = rng.normal(size=4)
        root_quat /= np.linalg.norm(root_quat)
        hinges = rng.uniform(-1.2, 1.2, size=69)
        data.qpos[:3], data.qpos[3:7], data.qpos[7:] = root_pos, root_quat, hinges
        mujoco.mj_kinematics(model, data)
        local = hinges_to_local_rot(torch.tensor(hinges), torch.tensor(root_quat))
        pos, rot = skeleton_fk(skel, torch.tensor(root_pos), local)
        np.testing.assert_allclose(pos.numpy(), data.xpos[1:], atol=1e-5)
        dots = np.abs((rot.numpy() * data.xquat[1:]).sum(-1))
        np.testing.assert_allclose(dots, 1.0, atol=1e-6)


def test_hinge_round_trip():
    angles = torch.empty(500, 69, dtype=torch.float64).uniform_(-1.5, 1.5)
    angles[:, 1::3] = angles[:, 1::3].clamp(-1.4, 1.4)  # middle hinge inside (-pi/2, pi/2)
    back = local_rot_to_hinges(hinges_to_local_rot(angles))
    torch.testing.assert_close(back, angles, atol=1e-9, rtol=0)
