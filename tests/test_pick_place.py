"""Stage 4's pick-and-place: the shared reward terms on hand-built states, the hands' contact forces in the
simulation readout, the three tasks' episodes (platforms, box, holding start), the latent-PPO stage on tiny
untrained networks with fake prompt embeddings, and the skills' export, load and begin / goal / status."""

import math
from types import SimpleNamespace

import pytest
import torch
from program_fixtures import export_untrained_tracking

from hetskills_runtime.character.skeleton import BODY_NAMES, NUM_DOFS
from hetskills_runtime.env.batched import EnvConfig
from hetskills_runtime.sim.backend import HumanoidState, make_backend
from hetskills_runtime.sim.model import SimConfig, SimModel
from hetskills_runtime.sim.observations import PROPRIO_DIM
from hetskills_runtime.sim.scene import Box, Scene
from skill_library.pick_place import common as C

R_HAND, L_HAND = BODY_NAMES.index("R_Hand"), BODY_NAMES.index("L_Hand")
SIZE = torch.tensor([0.4, 0.3, 0.3])
UNROTATED = torch.tensor([[1.0, 0.0, 0.0, 0.0]])
TINY_TASK = {"task.history_window": 6, "task.history_frames": 3}


# -- reward terms -----------------------------------------------------------------------------------
def test_r_lift_is_the_lowest_corners_share_of_the_way_from_the_source_to_0_8_m():
    h_src = torch.tensor([0.3, 0.3, 0.3, 0.3])
    z_min = torch.tensor([0.2, 0.3, 0.55, 1.2])  # below the surface, on it, half way, above the target
    torch.testing.assert_close(C.r_lift(z_min, h_src, 0.8), torch.tensor([0.0, 0.0, 0.5, 1.0]))
    torch.testing.assert_close(C.r_lift_hold(torch.tensor([-0.1, 0.4, 1.5])), torch.tensor([0.0, 0.4, 1.0]))


def test_the_lowest_corner_follows_the_boxs_rotation():
    pos = torch.tensor([[0.0, 0.0, 1.0], [0.0, 0.0, 1.0]])
    tilt = torch.tensor([[math.cos(math.pi / 8), math.sin(math.pi / 8), 0.0, 0.0]])  # 45 degrees about x
    rot = torch.cat([UNROTATED, tilt])
    got = C.lowest_corner(pos, rot, SIZE)
    torch.testing.assert_close(got, torch.tensor([0.85, 1.0 - 0.15 * math.sqrt(2)]))


def test_grasp_points_are_on_opposite_faces_nearest_the_hands():
    pos = torch.zeros(3, 3)
    right = torch.tensor([[0.0, -0.2, 0.0], [0.0, 0.2, 0.0], [0.3, 0.0, 0.0]])
    left = torch.tensor([[0.0, 0.2, 0.0], [0.0, -0.2, 0.0], [-0.3, 0.0, 0.0]])
    p_r, p_l, d_r, d_l = C.grasp_points(pos, UNROTATED.expand(3, 4), SIZE, right, left)
    torch.testing.assert_close(p_r, torch.tensor([[0.0, -0.15, 0.0], [0.0, 0.15, 0.0], [0.2, 0.0, 0.0]]))
    torch.testing.assert_close(p_l, -p_r)  # always the opposite face
    torch.testing.assert_close(d_r, torch.tensor([0.05, 0.05, 0.1]))
    torch.testing.assert_close(d_l, d_r)
    # A box turned 90 degrees: its +-x faces are now across y.
    p_r, _, d_r, _ = C.grasp_points(torch.zeros(1, 3), C.yaw_quat(torch.tensor([math.pi / 2])), SIZE, right[:1], left[:1])
    torch.testing.assert_close(p_r, torch.tensor([[0.0, -0.2, 0.0]]), atol=1e-6, rtol=0)
    torch.testing.assert_close(d_r, torch.tensor([0.0]), atol=1e-6, rtol=0)
    torch.testing.assert_close(C.r_grasp(torch.zeros(1), torch.zeros(1)), torch.ones(1))
    torch.testing.assert_close(C.r_grasp(torch.tensor([0.1]), torch.tensor([0.3])),
                               torch.tensor([0.5 * (math.exp(-0.3) + math.exp(-0.9))]))


def test_r_force_needs_both_hands_within_0_1_m_and_saturates_at_10_n():
    force = torch.tensor([[20.0, 5.0], [20.0, 5.0], [20.0, 5.0], [30.0, 40.0], [0.0, 50.0]])
    d_r = torch.tensor([0.05, 0.15, 0.05, 0.0, 0.0])
    d_l = torch.tensor([0.05, 0.05, 0.12, 0.09, 0.0])
    torch.testing.assert_close(C.r_force(force, d_r, d_l), torch.tensor([0.5, 0.0, 0.0, 1.0, 0.0]))


def test_r_face_and_the_energy_term():
    root = torch.zeros(3, 3)
    rot = C.yaw_quat(torch.tensor([0.0, math.pi / 2, math.pi]))
    box = torch.tensor([[1.0, 0.0, 0.5]]).expand(3, 3)  # ahead of the first, to the right of the second, behind the third
    torch.testing.assert_close(C.r_face(root, rot, box), torch.tensor([1.0, 0.0, 0.0]), atol=1e-6, rtol=0)
    torch.testing.assert_close(C.energy(torch.tensor([0.0, 5e3, 1e6]), 1e-5, 0.1), torch.tensor([0.0, -0.05, -0.1]))


def test_the_box_observation_is_invariant_to_a_shared_yaw_and_shift():
    g = torch.Generator().manual_seed(0)
    n = 4
    root = torch.randn(n, 3, generator=g)
    heading = torch.rand(n, generator=g) * 6 - 3
    box = torch.randn(n, 3, generator=g)
    box_yaw = torch.rand(n, generator=g) * 6 - 3
    pr, pl = torch.randn(n, 3, generator=g), torch.randn(n, 3, generator=g)
    base = C.box_observation(root, C.yaw_quat(heading), box, C.yaw_quat(box_yaw), pr, pl)
    turn = C.yaw_quat(torch.full((n,), 0.7))
    from hetskills_runtime.character.rotations import quat_rotate

    shift = torch.tensor([2.0, -1.0, 0.0])

    def move(p):
        return quat_rotate(turn, p) + shift

    moved = C.box_observation(move(root), C.yaw_quat(heading + 0.7), move(box), C.yaw_quat(box_yaw + 0.7), move(pr), move(pl))
    torch.testing.assert_close(moved, base, atol=1e-5, rtol=1e-5)
    assert base.shape == (n, C.BOX_OBSERVATION)


# -- hand forces ----------------------------------------------------------------------------------
def test_hand_forces_are_measured_when_a_hand_presses_a_box_and_zero_apart():
    rest = SimModel()
    standing = make_backend("mujoco", rest, 1).readout()
    assert standing.hand_force.shape == (1, 2) and (standing.hand_force == 0).all()  # no free objects: zeros
    rh = standing.body_pos[0, R_HAND]
    scene = Scene(objects=[Box(name="b", position=tuple(float(x) for x in rh), size=(0.2, 0.2, 0.2), mass=1.0)])
    model = SimModel(SimConfig(hold_root=True), scene)
    assert model.hand_contact_adr.shape == (2, 1)
    sim = make_backend("mujoco", model, 2)
    n = 2
    state = HumanoidState(torch.tensor([[0.0, 0.0, model.standing_height]]).repeat(n, 1), UNROTATED.repeat(n, 1), torch.zeros(n, 3),
                          torch.zeros(n, 3), torch.zeros(n, NUM_DOFS), torch.zeros(n, NUM_DOFS))
    pos, rot = scene.initial_object_pose(n)
    pos[1, 0, 2] += 1.0  # the second world's box floats a metre above the hand
    state.object_pos, state.object_rot = pos, rot
    sim.reset(torch.arange(n), state)
    out = sim.step(torch.zeros(n, NUM_DOFS))
    assert out.hand_force.shape == (2, 2)
    assert out.hand_force[0, 0] > 10.0 and out.hand_force[0, 1] == 0.0  # the right hand (column 0) presses it
    assert (out.hand_force[1] == 0).all()


# -- the tasks ------------------------------------------------------------------------------------
def test_the_pick_up_episode_puts_the_box_on_the_source_platform():
    from skill_library.pick_place.task_pick_up import SOURCE, PickUpTaskConfig, make_pick_up_env

    env = make_pick_up_env(EnvConfig(num_envs=3), PickUpTaskConfig(history_window=6, history_frames=3))
    obs = env.reset()
    assert obs.sizes() == {"proprioception": PROPRIO_DIM, "memory": 3 * PROPRIO_DIM, "task": 20, "history": NUM_DOFS}
    task = env.task
    top = task.top(SOURCE)
    distance = top[:, :2].norm(dim=-1)
    assert ((distance >= 0.5 - 1e-5) & (distance <= 1.5 + 1e-5)).all()
    assert ((top[:, 2] >= 0.1 - 1e-6) & (top[:, 2] <= 0.5 + 1e-6)).all()
    env.reset(None, {"distance": torch.tensor([1.0, 1.2, 0.8]), "direction": torch.tensor([0.0, math.pi / 2, -2.0]),
                     "surface": torch.tensor([0.1, 0.3, 0.5]), "heading": torch.zeros(3), "box_yaw": torch.zeros(3)})
    torch.testing.assert_close(task.top(SOURCE)[1], torch.tensor([0.0, 1.2, 0.3]), atol=1e-5, rtol=0)
    for _ in range(10):
        _, reward, terminated, _, info = env.step(env.readout.hinge_pos.clone())
    box = env.readout.object_pos[:, 0]
    # the box rests on the (mocap) platforms: its centre half its height above each surface, over the platform's centre
    torch.testing.assert_close(box[:, 2], torch.tensor([0.1, 0.3, 0.5]) + 0.15, atol=5e-3, rtol=0)
    torch.testing.assert_close(box[:, :2], task.top(SOURCE)[:, :2], atol=5e-3, rtol=0)
    terms = info["reward_terms"]
    assert set(terms) == {"lift", "grasp", "force", "face", "energy"} and not terminated.any()
    torch.testing.assert_close(reward, sum(terms.values()))
    assert (terms["lift"] == 0).all() and (terms["force"] == 0).all()  # resting, and no hand near it
    torch.testing.assert_close(terms["face"][0], torch.tensor(0.1), atol=1e-3, rtol=0)  # facing the box straight ahead


def test_carry_to_starts_holding_the_box_and_puts_the_platform_past_the_paths_end():
    from skill_library.pick_place.task_carry_to import TARGET, CarryToTaskConfig, make_carry_to_env

    env = make_carry_to_env(EnvConfig(num_envs=2), CarryToTaskConfig(history_window=6, history_frames=3))
    env.reset(None, {"heading": torch.tensor([0.0, 1.5])})
    task = env.task
    readout = env.readout
    _, _, d_r, d_l = C.grasp_points(readout.object_pos[:, 0], readout.object_rot[:, 0], SIZE, *C.hands(readout.body_pos))
    assert (d_r < 0.1).all() and (d_l < 0.1).all()  # the hands on opposite faces
    z_min = C.lowest_corner(readout.object_pos[:, 0], readout.object_rot[:, 0], SIZE)
    assert ((z_min > 0.55) & (z_min < 0.75)).all()  # held at about 0.8 m
    end, before = task.points[:, -1], task.points[:, -2]
    direction = (end - before) / (end - before).norm(dim=-1, keepdim=True)
    torch.testing.assert_close(task.top(TARGET)[:, :2], end + 0.85 * direction, atol=1e-5, rtol=0)
    length = task.cumulative[:, -1]
    assert ((length >= 2.0 - 1e-4) & (length <= 6.0 + 1e-4)).all()
    _, _, terminated, _, info = env.step(readout.hinge_pos.clone())
    assert set(info["reward_terms"]) == {"path", "face", "grasp", "force", "lift", "energy"}
    assert (info["reward_terms"]["force"] > 0).all()  # squeezed between the hands at the start
    assert not terminated.any()


def test_put_down_success_freezes_every_term_at_its_maximum():
    from skill_library.pick_place.task_put_down import TARGET, PutDownTaskConfig, make_put_down_env

    cfg = PutDownTaskConfig(history_window=6, history_frames=3)
    env = make_put_down_env(EnvConfig(num_envs=2), cfg)
    env.reset(None, {"distance": torch.tensor([1.0, 1.0]), "bearing": torch.zeros(2), "surface": torch.tensor([0.6, 0.6]),
                     "heading": torch.zeros(2)})
    task = env.task
    torch.testing.assert_close(task.top(TARGET), torch.tensor([[1.0, 0.0, 0.6]] * 2), atol=1e-5, rtol=0)
    # World 0: the box already resting on the platform, the arms down at the sides (released); world 1 holds it.
    state = task.holding(2, torch.zeros(2))
    state.hinge_pos[0] = 0.0
    state.object_pos[0, 0] = torch.tensor([1.0, 0.0, 0.6 + 0.15 + 1e-3])
    state.object_rot[0, 0] = UNROTATED[0]
    env.readout = env.sim.reset(torch.arange(2), state)
    env.prev_action[:] = state.hinge_pos
    _, reward, _, _, info = env.step(state.hinge_pos.clone())
    terms = info["reward_terms"]
    assert bool(info["placed"][0]) and not bool(info["placed"][1])
    for name, weight in zip(("prog", "place", "succ", "grasp", "force", "lift"), cfg.weights):
        torch.testing.assert_close(terms[name][0], torch.tensor(weight))
    torch.testing.assert_close(reward[0], torch.tensor(1.0) + terms["energy"][0])
    assert terms["succ"][1] == 0.0 and terms["place"][1] == 0.0  # 1 m away: outside r_place's 0.5 m


# -- the stage and the skills ---------------------------------------------------------------------
def _stage(tmp_path, task="pick_up"):
    from downstream_fixtures import fake_encode, tiny_prior

    from training.stages.pick_place import load_pick_place_config, pick_place_stage

    skills = export_untrained_tracking(tmp_path / "skills", seed=0)
    overrides = {"env.num_envs": 2, "algorithm.steps_per_env": 4, "algorithm.minibatches": 2, "model.critic_hidden": [16],
                 "model.hidden": [16], **TINY_TASK, "skills": str(skills), "runner.out": str(tmp_path / "run"),
                 "runner.resume_from": ""}  # the config resumes from the committed run, whose networks are full size
    cfg = load_pick_place_config(task, f"training/configs/{task}_cpu.yaml", overrides)
    return pick_place_stage(task, cfg, prior=tiny_prior(), encode=fake_encode), skills


def test_the_pick_up_stage_trains_the_mixture_with_the_papers_prompts(tmp_path):
    from skill_library.pick_place.encoder import PICK_PLACE_ARM_PROMPTS, PICK_PLACE_BODY_PROMPTS

    stage, _ = _stage(tmp_path)
    m = stage.cfg.model
    assert m.prompts_body == list(PICK_PLACE_BODY_PROMPTS) and m.prompts_arm[:2] == list(PICK_PLACE_ARM_PROMPTS)
    assert m.prompts_arm[2] == PICK_PLACE_ARM_PROMPTS[1] and stage.policy.prior.num_branches == 3
    before = [p.clone() for p in stage.policy.mixture.parameters()]
    stats = stage.train(1)
    assert stats["iteration"] == 1 and math.isfinite(stats["mean_reward"])
    assert not all(torch.equal(a, b) for a, b in zip(stage.policy.mixture.parameters(), before))


END = {"kind": "timeout", "seconds": 20}


def test_the_exports_load_as_the_skills_and_the_skills_run_on_a_state(tmp_path):
    from hetskills_runtime.program.models import Program
    from hetskills_runtime.skills.checkpoints import load_module
    from skill_library.pick_place.skill import CarryToSkill, PickUpSkill, PutDownSkill

    program = Program.model_validate({"name": "p", "scene": {"objects": [
        {"kind": "platform", "name": "table", "size": [0.6, 0.8, 0.5], "position": [1.0, 0.0, 0.0]},
        {"kind": "box", "name": "box1", "size": [0.4, 0.3, 0.3], "position": [1.0, 0.0, 0.65]},
        {"kind": "platform", "name": "desk", "size": [0.7, 1.4, 0.75], "position": [3.5, 0.0, 0.0]}]},
        "units": [{"skill": "pick_up", "condition": {"object": "box1"}, "terminate": END},
                  {"skill": "carry_to", "condition": {"object": "box1", "target": {"object": "desk", "offset": [-0.85, 0.0]}},
                   "terminate": END},
                  {"skill": "put_down", "condition": {"object": "box1", "target": "desk", "placement": [0.0, -0.3]},
                   "terminate": END}]})
    n = 2
    body_pos = torch.zeros(n, 24, 3)
    body_pos[:, :, 2] = 0.9
    body_rot = UNROTATED.expand(n, 24, 4).clone()
    zeros = torch.zeros(n, 24, 3)

    def state(box_pos):
        return SimpleNamespace(body_pos=body_pos, body_rot=body_rot, body_vel=zeros, body_angvel=zeros,
                               object_pos=torch.tensor(box_pos).expand(n, 1, 3).clone(), object_rot=UNROTATED.expand(n, 1, 4).clone())

    for k, (task, skill) in enumerate((("pick_up", PickUpSkill()), ("carry_to", CarryToSkill()), ("put_down", PutDownSkill()))):
        stage, root = _stage(tmp_path / task, task)
        stage.export(root)
        encoder, manifest = load_module(root / task, lambda m: skill.build_encoder(m["config"]))
        assert manifest["condition"] == task and encoder.config.task_dim == skill.task_dim
        start = state([1.0, 0.0, 0.65])
        schedule = skill.begin(program.units[k], SimpleNamespace(state=start, scene=program.scene, encoder=encoder))
        goal = skill.goal(start, schedule, 0.0)
        assert set(goal) == {"proprioception", "memory", "task"} and goal["task"].shape == (n, skill.task_dim)
        z = encoder({**goal, "history": torch.zeros(n, NUM_DOFS)})
        assert z["arm"].shape == (n, 64) and torch.isfinite(z["body"]).all()
        with pytest.raises(ValueError, match="object_pos"):
            skill.goal(SimpleNamespace(body_pos=body_pos, body_rot=body_rot, body_vel=zeros, body_angvel=zeros), schedule, 0.1)
        status = skill.status(start, schedule, 0.0)
        assert not status.schedule_complete.any() and not status.lost.any()
    pick, carry, put = PickUpSkill(), CarryToSkill(), PutDownSkill()
    # pick-up: the source platform is the table under the box; lifted 0.3 m: complete; on the floor: lost
    c = pick.begin(program.units[0], SimpleNamespace(state=state([1.0, 0.0, 0.65]), scene=program.scene, encoder=None))
    torch.testing.assert_close(c.top[0], torch.tensor([1.0, 0.0, 0.5]))
    assert pick.status(state([1.0, 0.0, 0.96]), c, 1.0).schedule_complete.all()
    assert pick.status(state([1.3, 0.0, 0.15]), c, 1.0).lost.all()
    # carry-to: the path to the desk's offset point; the platform observed is the desk; dropped: lost
    c = carry.begin(program.units[1], SimpleNamespace(state=state([0.4, 0.0, 0.8]), scene=program.scene, encoder=None))
    torch.testing.assert_close(c.extra["points"][0, -1], torch.tensor([2.65, 0.0]))
    torch.testing.assert_close(c.top[0], torch.tensor([3.5, 0.0, 0.75]))
    assert carry.status(state([0.4, 0.0, 0.2]), c, 0.1).lost.all()
    # put-down: the placement point on the desk; resting there with the hands away: complete
    c = put.begin(program.units[2], SimpleNamespace(state=state([0.4, 0.0, 0.8]), scene=program.scene, encoder=None))
    torch.testing.assert_close(c.top[0], torch.tensor([3.5, -0.3, 0.75]))
    assert put.status(state([3.5, -0.3, 0.75 + 0.15]), c, 1.0).schedule_complete.all()
    assert not put.status(state([3.5, -0.3, 1.2]), c, 1.0).schedule_complete.any()
