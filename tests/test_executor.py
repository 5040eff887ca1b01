"""Compiling and executing programs (tracking units) with freshly initialised skills."""

import pytest
import torch
from program_fixtures import export_untrained_tracking, write_standing_library

from hetskills_runtime.program.compile import CompileError, compile_program, runnable_problems
from hetskills_runtime.program.executor import ProgramExecutor
from hetskills_runtime.program.loader import load_program
from hetskills_runtime.record.mcap_recorder import McapRecorder
from hetskills_runtime.record.replay import read_recording

PROGRAM = """\
name: two_clips
units:
  - name: stand
    skill: tracking
    initialization: {spawn: {pose: {clip: still, time: 0.0}, position: [1.0, 2.0], heading: 1.0}}
    condition: {clip: still}
    terminate: {kind: duration, seconds: 0.3}
  - name: again
    skill: tracking
    initialization: {from_previous: true}
    condition: {clip: still, start: 0.2}
    terminate: {kind: schedule_complete}
    on_failure: skip
"""


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    root = tmp_path_factory.mktemp("exec")
    write_standing_library(root / "lib", ["still"], frames=16)
    skills = export_untrained_tracking(root / "skills")
    (root / "p.yaml").write_text(PROGRAM)
    return root, skills


def test_runs_units_in_order_and_records_them(setup, tmp_path):
    root, skills = setup
    plan = compile_program(load_program(root / "p.yaml"), skills_root=skills, library_dir=root / "lib")
    with McapRecorder(tmp_path / "run.mcap", num_envs=2) as rec:
        ex = ProgramExecutor(plan, episodes=2, recorder=rec, max_unit_seconds=2.0, end_on_fall=False)
        out = ex.run()
    assert [(o.index, o.episode) for o in out] == [(0, 0), (0, 1), (1, 0), (1, 1)]
    assert out[0].ended_by == "duration" and out[0].success and out[0].seconds == pytest.approx(0.3, abs=0.04)
    assert out[2].ended_by == "schedule_complete" and out[2].seconds == pytest.approx(0.3, abs=0.04)  # 0.5 s clip from 0.2 s
    rec = read_recording(tmp_path / "run.mcap")
    events = [(e["index"], e["event"]) for e in rec.unit_events]
    assert events.count((0, "start")) == 1 and events.count((1, "end")) == 2
    assert rec.message_counts["/humanoid/qpos"] == 2 * round(0.6 / (1 / 30))


def test_spawn_places_the_character(setup):
    root, skills = setup
    plan = compile_program(load_program(root / "p.yaml"), skills_root=skills, library_dir=root / "lib")
    ex = ProgramExecutor(plan, episodes=1, max_unit_seconds=0.1)
    ex._initialize(plan.program.units[0], __import__("torch").tensor([0]))
    r = ex.sim.readout()
    assert r.body_pos[0, 0, :2].tolist() == pytest.approx([1.0, 2.0], abs=1e-5)
    from hetskills_runtime.character.rotations import heading_angle

    assert float(heading_angle(r.body_rot[:, 0])[0]) == pytest.approx(1.0, abs=1e-4)


def test_same_seed_same_result(setup):
    root, skills = setup
    plan = compile_program(load_program(root / "p.yaml"), skills_root=skills, library_dir=root / "lib")
    runs = []
    for _ in range(2):
        ex = ProgramExecutor(plan, episodes=2, seed=5, max_unit_seconds=1.0)
        ex.run()
        runs.append(ex.sim.readout().body_pos.clone())
    assert (runs[0] == runs[1]).all()


def test_compile_reports_missing_skills_and_clips(setup, tmp_path):
    root, skills = setup
    (tmp_path / "q.yaml").write_text(PROGRAM.replace("condition: {clip: still, start: 0.2}", "condition: {clip: nope}"))
    program = load_program(tmp_path / "q.yaml")
    problems, _ = runnable_problems(program, skills_root=skills, library_dir=root / "lib")
    assert problems == [f"{tmp_path / 'q.yaml'}:11:23 units[1].condition.clip: 'nope' is not a clip of the library {root / 'lib'}"]
    with pytest.raises(CompileError, match="no checkpoint yet"):
        compile_program(program, skills_root=tmp_path / "empty", library_dir=root / "lib")


def test_compile_refuses_a_skill_trained_against_another_decoder(setup, tmp_path):
    import shutil

    root, skills = setup
    other = tmp_path / "other"
    export_untrained_tracking(other)
    mixed = tmp_path / "mixed"
    shutil.copytree(skills, mixed)
    for ext in (".json", ".safetensors"):  # the tracking skill of another stage-1 run
        shutil.copy(other / f"tracking{ext}", mixed / f"tracking{ext}")
    with pytest.raises(CompileError, match=r"different shared decoder .*: tracking \(decoder "):
        compile_program(load_program(root / "p.yaml"), skills_root=mixed, library_dir=root / "lib")


def test_blend_in_applies_to_a_unit_that_starts_from_the_previous_state(setup):
    from hetskills_runtime.skills import UnitContext, get

    root, skills = setup
    plan = compile_program(load_program(root / "p.yaml"), skills_root=skills, library_dir=root / "lib")
    ex = ProgramExecutor(plan, episodes=2, max_unit_seconds=0.1)
    first, second = plan.program.units
    tracking = get("tracking")
    state = ex.sim.readout()

    def blending(unit, seconds):
        return unit.model_copy(update={"condition": unit.condition.model_copy(update={"blend_in": seconds})})

    def transition(unit, program_time):
        context = UnitContext(state, ex.library, plan.program.scene, unit.initialization.starts_from_previous, program_time, ex.dt)
        return tracking.begin(unit, context).transition

    assert transition(second, 1.0) is None  # blend_in defaults to 0
    assert transition(blending(first, 0.3), 1.0) is None  # a spawn starts on its clip
    blend = transition(blending(second, 0.3), 1.0)
    assert blend is not None and blend.seconds == 0.3
    assert transition(blending(second, 0.3), 0.0) is None  # no previous unit yet


def test_losing_the_reference_is_told_apart_from_a_fall(setup, tmp_path):
    root, skills = setup
    far = PROGRAM.replace("condition: {clip: still}", "condition: {clip: still, align: world}")  # the clip stays at the origin
    (tmp_path / "far.yaml").write_text(far)
    plan = compile_program(load_program(tmp_path / "far.yaml"), skills_root=skills, library_dir=root / "lib")
    out = ProgramExecutor(plan, episodes=1, max_unit_seconds=1.0).run()
    assert out[0].ended_by == "off reference (mean body error > 0.5 m)" and not out[0].success
    assert out[0].seconds == pytest.approx(1 / 30, abs=1e-4)  # the spawn is 2.2 m from the clip: the first step


def test_reanchor_moves_the_clip_to_a_character_that_drifted_from_it(setup, tmp_path):
    from hetskills_runtime.skills import UnitContext, get

    root, skills = setup
    anchored = PROGRAM.replace("condition: {clip: still}", "condition: {clip: still, align: world, reanchor: 0.25}")
    (tmp_path / "anchored.yaml").write_text(anchored)
    plan = compile_program(load_program(tmp_path / "anchored.yaml"), skills_root=skills, library_dir=root / "lib")
    out = ProgramExecutor(plan, episodes=1, max_unit_seconds=1.0).run()
    assert out[0].ended_by != "off reference (mean body error > 0.5 m)"  # the same spawn 2.2 m from the clip loses it at once without

    ex = ProgramExecutor(plan, episodes=2, max_unit_seconds=0.1)
    tracking, state = get("tracking"), ex.sim.readout()
    context = UnitContext(state, ex.library, plan.program.scene, False, 0.0, ex.dt)
    schedule = tracking.begin(plan.program.units[0], context)
    clip_xy = schedule.reference(0.0, 1).root_pos[:, :2]
    root_xy = clip_xy + torch.tensor([[1.0, -0.5], [0.1, 0.0]])  # episode 0 1.1 m from its clip, episode 1 within 0.25 m
    moved = schedule.reanchor_to(root_xy, 0.0)
    assert moved.tolist() == [True, False]
    after = schedule.reference(0.0, 1).root_pos[:, :2]
    assert torch.allclose(after[0], root_xy[0], atol=1e-5)  # episode 0's clip now starts under its character
    assert (after[1] - root_xy[1]).norm() == pytest.approx(0.1, abs=1e-5)  # episode 1's stays where align put it


def test_spawn_near_an_object_stands_beyond_its_footprint_facing_it():
    import math
    from types import SimpleNamespace

    from hetskills_runtime.program.models import Spawn
    from hetskills_runtime.sim.scene import Box, Chair, Scene, StrikeTarget

    scene = Scene(objects=[Chair(name="chair", position=(3.0, 0.0, 0.0), seat_height=0.45, seat_size=(0.45, 0.45)),
                           Box(name="box", position=(0.0, 2.0, 0.15), size=(0.4, 0.3, 0.3), yaw=math.pi / 2),
                           StrikeTarget(name="pole", position=(0.0, 0.0, 0.0), radius=0.2)])
    executor = SimpleNamespace(program=SimpleNamespace(scene=scene))
    place = lambda **kw: ProgramExecutor._spawn_placement(executor, Spawn(**kw))  # noqa: E731

    (x, y), heading = place(near="chair")  # toward the origin: -x, 0.4 m beyond the seat's front edge (0.225 m)
    assert (x, y) == pytest.approx((3.0 - 0.225 - 0.4, 0.0)) and heading == pytest.approx(0.0)  # facing +x, the chair
    (x, y), heading = place(near="box", distance=0.5)  # toward the origin: -y; turned 90 deg, its 0.4 m side spans y
    assert (x, y) == pytest.approx((0.0, 2.0 - 0.2 - 0.5), abs=1e-6) and heading == pytest.approx(math.pi / 2)
    (x, y), heading = place(near="pole", bearing=math.pi / 2, heading=1.0)  # at the origin: the given bearing, heading kept
    assert (x, y) == pytest.approx((0.0, 0.6), abs=1e-6) and heading == 1.0
    assert place(position=(1.0, 2.0)) == ((1.0, 2.0), None)
