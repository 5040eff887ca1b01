"""Scene objects: MJCF generation, physics sanity, validation, and the backend's object state."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pydantic
import pytest
import torch
import yaml

from hetskills_runtime.sim.model import SimModel
from hetskills_runtime.sim.scene import Box, Chair, PathMarker, Platform, Scene, StrikeTarget


def _body(model: SimModel, name: str) -> int:
    bid = mujoco.mj_name2id(model.mj, mujoco.mjtObj.mjOBJ_BODY, name)
    assert bid >= 0, name
    return bid


def _geom(model: SimModel, name: str) -> int:
    gid = mujoco.mj_name2id(model.mj, mujoco.mjtObj.mjOBJ_GEOM, name)
    assert gid >= 0, name
    return gid


def _simulate(model: SimModel, seconds: float, push=None) -> mujoco.MjData:
    """Plain mj_step from qpos0 with zero controls; ``push(data, t)`` may set xfrc_applied."""
    data = mujoco.MjData(model.mj)
    mujoco.mj_forward(model.mj, data)
    for _ in range(int(round(seconds / model.mj.opt.timestep))):
        if push is not None:
            push(data, data.time)
        mujoco.mj_step(model.mj, data)
    return data


@pytest.fixture(scope="module")
def mixed_scene() -> Scene:
    return Scene(objects=[
        Platform(name="desk", position=(2.5, 0, 0)),
        Box(name="box1", position=(1.0, 0.0, 0.15)),
        Chair(name="chair1", position=(-1.5, 0, 0), yaw=math.pi),
        StrikeTarget(name="target", position=(0, 2.5, 0)),
        PathMarker(name="path", points=[(0, 0), (2, 0), (2, 2), (2, 2)]),
        Box(name="box2", size=(0.3, 0.3, 0.3), mass=2.0, position=(2.5, 0.0, 0.75 + 0.15)),
    ])


@pytest.fixture(scope="module")
def mixed_model(mixed_scene) -> SimModel:
    return SimModel(scene=mixed_scene)


def test_mjcf_compiles_and_free_object_order(mixed_scene, mixed_model):
    assert list(mixed_model.objects) == mixed_scene.free_objects == ["box1", "target", "box2"]
    assert mixed_scene.names == ["desk", "box1", "chair1", "target", "path", "box2"]
    for name in mixed_scene.names:
        _body(mixed_model, name)
    # The humanoid is intact beside the objects.
    assert mixed_model.mj.nu == 69


def test_box_mass_and_contact_params(mixed_model):
    m = mixed_model.mj
    assert m.body_mass[_body(mixed_model, "box1")] == pytest.approx(5.0)
    assert m.body_mass[_body(mixed_model, "box2")] == pytest.approx(2.0)
    assert m.body_mass[_body(mixed_model, "target")] == pytest.approx(10.0)
    g = _geom(mixed_model, "box1_geom")
    assert m.geom_condim[g] == 3 and m.geom_contype[g] == 1 and m.geom_conaffinity[g] == 1
    assert m.geom_friction[g, 0] == pytest.approx(1.0)
    joint = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "box1_joint")
    assert joint >= 0 and m.jnt_type[joint] == mujoco.mjtJoint.mjJNT_FREE


def test_resting_objects(mixed_scene, mixed_model):
    """Over 1 s the floor box stays at size_z/2, the box on the desk at 0.75 + size_z/2, the target upright."""
    data = _simulate(mixed_model, 1.0)
    m = mixed_model.mj
    qa1, _ = mixed_model.objects["box1"]
    qa2, _ = mixed_model.objects["box2"]
    qat, _ = mixed_model.objects["target"]
    np.testing.assert_allclose(data.qpos[qa1 : qa1 + 3], [1.0, 0.0, 0.15], atol=3e-3)
    np.testing.assert_allclose(data.qpos[qa2 : qa2 + 3], [2.5, 0.0, mixed_scene.object("desk").top[2] + 0.15], atol=3e-3)
    assert float(StrikeTarget.tilt_angle(torch.from_numpy(data.qpos[qat + 3 : qat + 7].copy()))) < 0.01
    assert np.abs(data.qvel[mixed_model.objects["box1"][1] :][:6]).max() < 0.05
    assert np.isfinite(data.qpos).all() and m.opt.timestep > 0


def test_dropped_box_lands_on_floor():
    scene = Scene(objects=[Box(name="crate", size=(0.4, 0.3, 0.2), position=(1.2, 0.3, 0.8), yaw=0.4)])
    model = SimModel(scene=scene)
    data = _simulate(model, 1.0)
    qa, _ = model.objects["crate"]
    np.testing.assert_allclose(data.qpos[qa + 2], 0.1, atol=3e-3)
    np.testing.assert_allclose(data.qpos[qa : qa + 2], [1.2, 0.3], atol=0.01)


def test_strike_target_tips_over():
    target = StrikeTarget(name="target", position=(2.0, 0, 0))
    model = SimModel(scene=Scene(objects=[target]))
    bid = _body(model, "target")
    qa, _ = model.objects["target"]

    def push(data, t):
        data.xfrc_applied[bid, :3] = (80.0, 0.0, 0.0) if t < 0.3 else 0.0

    data = _simulate(model, 1.5, push)
    tilt = float(StrikeTarget.tilt_angle(torch.from_numpy(data.qpos[qa + 3 : qa + 7].copy())))
    assert tilt > 1.0


def test_tilt_angle_batched():
    angles = torch.tensor([0.0, 0.5, 1.2, math.pi / 2, 3.0])
    axis = torch.tensor([[1.0, 0, 0], [0, 1.0, 0], [1.0, 1.0, 0], [0, 1.0, 0], [1.0, 0, 0]])
    axis = axis / axis.norm(dim=-1, keepdim=True)
    q = torch.cat([torch.cos(angles / 2)[:, None], torch.sin(angles / 2)[:, None] * axis], -1)
    yaw = torch.tensor([math.cos(0.35), 0, 0, math.sin(0.35)])  # yaw does not tilt
    from hetskills_runtime.character.rotations import quat_mul

    q = quat_mul(q, yaw.expand_as(q))
    out = StrikeTarget.tilt_angle(q.reshape(5, 1, 4) * 2.0)  # unnormalised, extra axis
    assert out.shape == (5, 1)
    torch.testing.assert_close(out[:, 0], angles, atol=1e-5, rtol=0)


def test_path_marker_is_visual_only(mixed_model):
    m = mixed_model.mj
    pid = _body(mixed_model, "path")
    geoms = [g for g in range(m.ngeom) if m.geom_bodyid[g] == pid]
    assert len(geoms) == 4 + 2  # four discs, two non-degenerate segments
    for g in geoms:
        assert m.geom_contype[g] == 0 and m.geom_conaffinity[g] == 0 and m.geom_group[g] == 2
    assert mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "path_joint") < 0


def test_chair_geometry(mixed_scene, mixed_model):
    chair = mixed_scene.object("chair1")
    assert chair.seat_top == pytest.approx((-1.5, 0.0, 0.45))
    assert chair.forward == pytest.approx((-1.0, 0.0, 0.0), abs=1e-9)
    data = mujoco.MjData(mixed_model.mj)
    mujoco.mj_forward(mixed_model.mj, data)
    seat = _geom(mixed_model, "chair1_seat")
    top = data.geom_xpos[seat, 2] + mixed_model.mj.geom_size[seat, 2]
    assert top == pytest.approx(chair.seat_top[2])
    back = data.geom_xpos[_geom(mixed_model, "chair1_back")]
    assert back[0] > chair.position[0]  # yaw = pi: the backrest is behind a sitter facing -x


def test_duplicate_names_rejected():
    with pytest.raises(pydantic.ValidationError, match="duplicate scene object name.*'box1'"):
        Scene(objects=[Box(name="box1", position=(1, 0, 0.15)), Chair(name="box1", position=(0, 1, 0))])


@pytest.mark.parametrize("bad", ["Pelvis", "L_Hand", "floor", "world", "root_anchor"])
def test_clashing_names_rejected(bad):
    with pytest.raises(pydantic.ValidationError, match=f"'{bad}' clashes with"):
        Scene.model_validate({"objects": [{"kind": "box", "name": bad, "position": [1, 0, 0.15]}]})


@pytest.mark.parametrize("bad", ["", "my box", "1box", 'a"b', "a<b"])
def test_invalid_xml_names_rejected(bad):
    with pytest.raises(pydantic.ValidationError, match="not a valid MJCF/XML name"):
        Box(name=bad, position=(0, 0, 0.15))


def test_mjcf_names_listed(mixed_scene, mixed_model):
    """mjcf_names() lists exactly the named elements each object adds to the model."""
    m = mixed_model.mj
    types = {"body": mujoco.mjtObj.mjOBJ_BODY, "geom": mujoco.mjtObj.mjOBJ_GEOM, "joint": mujoco.mjtObj.mjOBJ_JOINT,
             "site": mujoco.mjtObj.mjOBJ_SITE}
    listed = [key for obj in mixed_scene.objects for key in obj.mjcf_names()]
    assert len(listed) == len(set(listed))
    for kind, name in listed:
        assert mujoco.mj_name2id(m, types[kind], name) >= 0, (kind, name)
    ids = {_body(mixed_model, n) for n in mixed_scene.names}
    object_geoms = [g for g in range(m.ngeom) if m.geom_bodyid[g] in ids]
    assert len(object_geoms) == sum(kind == "geom" for kind, _ in listed)


def test_field_validation():
    with pytest.raises(pydantic.ValidationError):
        Box(name="b", position=(0, 0, 0.15), mass=-1)
    with pytest.raises(pydantic.ValidationError):
        Box(name="b", position=(0, 0, 0.15), colour=(1, 0, 0, 1))  # extra fields are forbidden
    with pytest.raises(pydantic.ValidationError):
        Box(name="b", position=(0, 0, float("nan")))
    with pytest.raises(pydantic.ValidationError):
        Scene.model_validate({"objects": [{"kind": "sofa", "name": "s", "position": [0, 0, 0]}]})
    with pytest.raises(pydantic.ValidationError):
        PathMarker(name="p", points=[])


def test_lookup_and_round_trip(mixed_scene):
    with pytest.raises(KeyError, match="'nope'.*'desk'.*'box2'"):
        mixed_scene.object("nope")
    assert isinstance(mixed_scene.object("target"), StrikeTarget)
    again = Scene.model_validate(mixed_scene.model_dump())
    assert again == mixed_scene
    assert Scene.model_validate_json(mixed_scene.model_dump_json()) == mixed_scene
    assert again.mjcf_worldbody() == mixed_scene.mjcf_worldbody()
    text = yaml.safe_dump({"scene": mixed_scene.model_dump(mode="json")})
    assert Scene.model_validate(yaml.safe_load(text)["scene"]) == mixed_scene
    assert "objects" in Scene.model_json_schema()["properties"]


def test_yaml_like_dict_parses():
    scene = Scene.model_validate({"objects": [{"kind": "box", "name": "box1", "position": [1, 0, 0.15]}]})
    box = scene.object("box1")
    assert isinstance(box, Box) and box.position == (1.0, 0.0, 0.15) and box.size == (0.4, 0.3, 0.3)
    assert Scene().mjcf_worldbody() == [] and Scene().free_objects == []


def test_backend_object_state():
    from hetskills_runtime.sim.backend import HumanoidState, make_backend

    scene = Scene(objects=[
        Box(name="box1", position=(1.0, 0.0, 0.15)),
        PathMarker(name="path", points=[(0, 0), (1, 0)]),
        StrikeTarget(name="target", position=(0.0, 2.0, 0.0)),
    ])
    model = SimModel(scene=scene)
    n = 2
    backend = make_backend("mujoco", model, n, threads=1)
    try:
        obj_pos, obj_rot = scene.initial_object_pose(n)
        obj_pos[1, 0] = torch.tensor([1.2, -0.4, 0.15])
        state = HumanoidState(
            root_pos=torch.tensor([[0.0, 0.0, model.standing_height]]).repeat(n, 1),
            root_rot=torch.tensor([[1.0, 0.0, 0.0, 0.0]]).repeat(n, 1),
            root_vel=torch.zeros(n, 3), root_angvel=torch.zeros(n, 3),
            hinge_pos=torch.zeros(n, 69), hinge_vel=torch.zeros(n, 69),
            object_pos=obj_pos, object_rot=obj_rot,
        )
        out = backend.reset(torch.arange(n), state)
        torch.testing.assert_close(out.object_pos, obj_pos)
        for _ in range(5):
            out = backend.step(torch.zeros(n, 69))
        assert out.object_pos.shape == (n, 2, 3) and out.object_rot.shape == (n, 2, 4)
        assert not out.faulted.any()
        torch.testing.assert_close(out.object_pos, obj_pos, atol=3e-3, rtol=0)
        assert StrikeTarget.tilt_angle(out.object_rot[:, 1]).max() < 0.01
    finally:
        backend.close()
