"""The offline planner: the paper's four prompts plan to the hand-written programs, and every
sentence, mention or header it cannot map is an error that says where and what it maps."""

from __future__ import annotations

from pathlib import Path

import pytest

from hetskills_runtime.planner import PlanError, load_scene, plan_offline, plan_offline_file
from hetskills_runtime.program.loader import dump_program, load_program, parse_program
from hetskills_runtime.sim.scene import Box, Platform, Scene

PROGRAMS = Path(__file__).resolve().parents[1] / "programs"
PAPER_PROMPTS = ["long_horizon", "two_boxes", "sit_strike_celebrate", "punch_kick_cartwheel"]
SHIPPED_PROMPTS = PAPER_PROMPTS + ["demo_tracking", "demo_skills"]  # the demos: prompts that plan to programs that run today

TWO_TABLES = Scene(objects=[
    Platform(name="table1", size=(0.6, 0.8, 0.5), position=(1.0, 0.0, 0.0)),
    Box(name="box1", size=(0.4, 0.3, 0.3), position=(1.0, 0.0, 0.65)),
    Platform(name="table2", size=(0.6, 0.8, 0.5), position=(1.0, 5.0, 0.0)),
    Box(name="box2", size=(0.4, 0.3, 0.3), position=(1.0, 5.0, 0.65)),
])


def _scene(name: str):
    path = PROGRAMS / "scenes" / f"{name}.yaml"
    return load_scene(path) if path.is_file() else None


@pytest.mark.parametrize("name", SHIPPED_PROMPTS)
def test_shipped_prompt_plans_to_the_hand_written_program(name):
    planned = plan_offline_file(PROGRAMS / "prompts" / f"{name}.md", scene=_scene(name))
    written = load_program(PROGRAMS / f"{name}.yaml")
    assert planned == written, f"planned:\n{dump_program(planned)}\nwritten:\n{dump_program(written)}"
    # What the CLI writes reads back as the same program.
    assert parse_program(dump_program(planned), "planned.yaml") == written


@pytest.mark.parametrize("name", ["long_horizon", "two_boxes", "sit_strike_celebrate"])
def test_shipped_scene_files_are_the_programs_scenes(name):
    assert _scene(name) == load_program(PROGRAMS / f"{name}.yaml").scene


def test_two_box_expansion_and_placements():
    program = plan_offline_file(PROGRAMS / "prompts" / "two_boxes.md", scene=_scene("two_boxes"))
    assert [u.name for u in program.units] == [
        "pick_up_box1", "carry_box1", "put_down_box1", "walk_to_table2", "pick_up_box2", "carry_box2", "put_down_box2"]
    # Two boxes on the 1.4 m wide desk: centred in its right and left halves.
    assert [u.condition.placement for u in program.units if u.skill == "put_down"] == [(0.0, -0.35), (0.0, 0.35)]
    # "in front of" a 0.7 m deep desk: 0.5 m from its -x edge.
    assert program.units[1].condition.target.offset == (-0.85, 0.0)


def test_fields_on_the_header_line_and_latex_quotes():
    text = ("**Text-to-Motion: Wave.** Condition: Set the text prompt to ``a person waves''. Terminate: End after 2.5 seconds.\n"
            "**Text-to-Motion Skill.** Condition: Set the arm prompt to “a person claps” and the body prompt to \"a person walks\". "
            "Terminate: Continue until the episode is externally stopped.\n")
    program = plan_offline(text, name="wave")
    assert [u.name for u in program.units] == ["wave", "text_to_motion"]
    assert program.units[0].condition.prompt == "a person waves"
    assert program.units[0].terminate.seconds == 2.5
    assert (program.units[1].condition.arm, program.units[1].condition.body) == ("a person claps", "a person walks")
    assert program.units[1].terminate.kind == "never"


def test_interaction_schedule_inserts_a_turn_and_reads_durations():
    scene = Scene.model_validate({"objects": [{"kind": "chair", "name": "armchair", "position": [2, 0, 0]}]})
    text = ("**Human-Scene Interaction Skill.**\nCondition: Specify a scheduled interaction sequence, including sitting down on the "
            "chair for 3 seconds, holding the seated pose, and standing up.\nTerminate: End when the interaction sequence is completed.\n")
    unit = plan_offline(text, scene=scene, name="sit").units[0]
    assert unit.name == "sit_on_armchair" and unit.condition.object == "armchair"
    assert [(t.pose, t.duration) for t in unit.condition.schedule] == [("turn", 1.5), ("sit", 3.0), ("sit", 2.0), ("stand", 2.0)]


def _error(text: str, scene: Scene | None = None) -> str:
    with pytest.raises(PlanError) as info:
        plan_offline(text, scene=scene, name="t", filename="task.md")
    return str(info.value)


def test_unmappable_sentence_names_the_sentence_its_line_and_the_forms():
    text = ("# T\n\n**Text-to-Motion: Punch.**\nCondition: Make the humanoid do something cool.\nTerminate: End after 5 seconds.\n")
    msg = _error(text)
    assert msg.startswith("task.md:4: cannot map the text-to-motion condition 'Make the humanoid do something cool.'; it maps: ")
    assert 'Set (or switch) the language embedding (or text prompt) to "<text>".' in msg


def test_unmappable_terminate_lists_the_terminate_forms():
    msg = _error("**Text-to-Motion: A.**\nCondition: Set the text prompt to \"a person runs\".\nTerminate: Stop when bored.\n")
    assert msg.startswith("task.md:3: cannot map the terminate condition 'Stop when bored.'; it maps: End after <N> seconds.;")


def test_every_problem_is_reported_not_just_the_first():
    text = ("**Juggling Skill.**\nCondition: Juggle.\nTerminate: End after 1 second.\n"
            "**Text-to-Motion: A.**\nCondition: Dance.\nTerminate: End after 1 second.\n")
    lines = _error(text).splitlines()
    assert len(lines) == 2
    assert lines[0].startswith("task.md:1: 'Juggling Skill.' names no skill the offline planner maps (it maps: ")
    assert lines[1].startswith("task.md:5: cannot map the text-to-motion condition 'Dance.'")


def test_ambiguous_and_unknown_mentions():
    pick = "**Pick-up Skill.**\nInitialization: Spawn the humanoid next to {}.\nCondition: Provide the box position of the first table.\n" \
           "Terminate: End when the humanoid stably lifts the first box for several consecutive frames.\n"
    assert "task.md:2: 'the table' could be any of table1 (platform), table2 (platform); say which" in _error(pick.format("the table"), TWO_TABLES)
    assert "task.md:2: 'the fridge' names no object of the scene" in _error(pick.format("the fridge"), TWO_TABLES)
    assert "'the third table': there is no third of table1 (platform), table2 (platform)" in _error(pick.format("the third table"), TWO_TABLES)
    program = plan_offline(pick.format("the second table"), scene=TWO_TABLES, name="t")
    assert program.units[0].initialization.spawn.near == "table2"
    assert program.units[0].condition.object == "box1"  # the box on the first table


def test_mentions_need_a_scene():
    msg = _error("**Strike Skill.**\nCondition: Provide the target object position.\nTerminate: End when the target object is knocked down.\n")
    assert "task.md:2: 'target object' needs a scene object, and the scene is empty (give one with --scene)" in msg


def test_scene_assertions_and_previous_state_are_checked():
    text = ("**Pick-up Skill (Box 1).**\nInitialization: Spawn the humanoid next to the first table with the second box.\n"
            "Condition: Provide the box position.\nTerminate: End when the humanoid stably lifts the first box.\n")
    assert "task.md:2: 'Spawn the humanoid next to the first table with the second box.': in the scene, box2 does not rest on table1" \
        in _error(text, TWO_TABLES)
    text = ("**Text-to-Motion: A.**\nCondition: Set the text prompt to \"a person runs\".\nTerminate: End after 1 second.\n"
            "**Text-to-Motion: B.**\nInitialization: Start from the final state of the strike skill.\n"
            "Condition: Set the text prompt to \"a person sits\".\nTerminate: End after 1 second.\n")
    assert "task.md:5: 'Start from the final state of the strike skill.': the previous unit is 'a' (text_to_motion), not a strike unit" \
        in _error(text)
    text = "**Text-to-Motion: A.**\nInitialization: Use the final pick-up state as the initial state.\nCondition: Set the text prompt to \"x\".\n" \
           "Terminate: End after 1 second.\n"
    assert "the first unit has no previous state to start from" in _error(text)


def test_not_a_task_description():
    assert _error("Walk to the chair and sit down.") == (
        "task.md: no skill blocks; expected headers like **Pick-up Skill.** followed by Initialization:, Condition: and Terminate: lines")
    assert "task.md:1: 'Text-to-Motion: A.' has no Terminate: field; it maps: End after <N> seconds." in _error(
        "**Text-to-Motion: A.** Condition: Set the text prompt to \"a person runs\".")


def test_scene_file_errors_are_located(tmp_path):
    bad = tmp_path / "scene.yaml"
    bad.write_text("objects:\n  - {kind: box, name: b}\n")
    with pytest.raises(PlanError) as info:
        load_scene(bad)
    assert f"{bad}: objects[0].box.position: Field required" in str(info.value)
    assert load_scene(PROGRAMS / "two_boxes.yaml") == load_program(PROGRAMS / "two_boxes.yaml").scene  # a program's scene


def test_a_new_description_over_a_new_scene(tmp_path):
    """Not one of the paper's prompts: other object names, kinds words, a yawed platform, fields on the header line."""
    scene = Scene.model_validate({"objects": [
        {"kind": "platform", "name": "shelf", "size": [0.5, 1.0, 0.9], "position": [2.0, 1.0, 0.0]},
        {"kind": "box", "name": "crate", "size": [0.3, 0.3, 0.3], "position": [2.0, 1.0, 1.05]},
        {"kind": "platform", "name": "counter", "size": [0.6, 1.2, 0.9], "position": [-2.0, 3.0, 0.0], "yaw": 1.5708},
        {"kind": "chair", "name": "stool", "position": [0.0, -2.0, 0.0]},
        {"kind": "strike_target", "name": "dummy", "position": [3.0, -3.0, 0.0]},
    ]})
    text = (
        "**Pick-up Skill (Crate).**\nInitialization: Spawn the humanoid next to the shelf with the crate.\n"
        "Condition: Provide the crate position.\nTerminate: End when the humanoid stably lifts the crate for several consecutive frames.\n"
        "**Carry-to Skill.** Condition: Generate and follow a path from the current position toward the counter. "
        "Terminate: End when the humanoid reaches the neighborhood of the counter.\n"
        "**Put-down Skill.** Condition: Provide the target placement position on the counter. Terminate: End when the crate is successfully placed.\n"
        "**Human-Scene Interaction Skill.** Condition: Specify a scheduled interaction sequence, including turning toward the stool, "
        "sitting down for 3 seconds, and standing up. Terminate: End when the interaction sequence is completed.\n"
        "**Strike Skill.** Condition: Provide the dummy position, and generate a pushing striking motion with both hands. "
        "Terminate: End when the dummy is knocked down.\n"
    )
    program = plan_offline(text, scene=scene, name="tidy")
    assert [u.name for u in program.units] == ["pick_up_crate", "carry_crate", "put_down_crate", "sit_on_stool", "strike_dummy"]
    assert program.units[0].initialization.spawn.near == "shelf"
    assert program.units[1].condition.target.offset == (-0.8, 0.0) and program.units[1].condition.object == "crate"
    assert program.units[2].condition.placement == (0.0, 0.0) and program.units[2].terminate.of[0].on == "counter"
    assert [(t.pose, t.duration) for t in program.units[3].condition.schedule] == [("turn", 1.5), ("sit", 3.0), ("stand", 2.0)]
    assert program.units[4].condition.style == "push" and program.units[4].terminate.of[0].frames == 10


def test_every_skill_reads_its_initialization():
    """An Initialization sentence is never skipped: a put-down that names the wrong previous skill is refused."""
    scene = Scene(objects=[*TWO_TABLES.objects])
    text = ("**Pick-up Skill (Box 1).**\nCondition: Provide the box position.\nTerminate: End when the humanoid stably lifts the first box.\n"
            "**Put-down Skill.**\nInitialization: Start from the final state of the strike skill.\n"
            "Condition: Provide the target placement position on the second table.\nTerminate: End when the box is successfully placed.\n")
    assert "task.md:5: 'Start from the final state of the strike skill.': the previous unit is 'pick_up_box1' (pick_up), not a strike unit" \
        in _error(text, scene)


def test_vr_tracking_forms():
    text = ('**VR Tracking Skill: Headset.**\nCondition: Follow the head and hands of the clip "bn2_walk_normal_001", aligned to the '
            'character.\nTerminate: End when the clip has played to the end.\n'
            '**Three-Point Tracking Skill.**\nCondition: Follow the head and hands of the clip "bn2_walk_normal_001".\n'
            'Terminate: End after 4 seconds.\n'
            '**VR Tracking Skill.**\nCondition: Follow the recorded head and hands in the file "recordings/session1.csv", aligned to '
            'the world.\nTerminate: End when the clip has played to the end.\n')
    program = plan_offline(text, name="vr")
    assert [(u.name, u.skill) for u in program.units] == [
        ("headset", "vr_tracking"), ("bn_2_walk_normal_001", "vr_tracking"), ("session_1", "vr_tracking")]
    headset, plain, recorded = program.units
    assert (headset.condition.clip, headset.condition.align, headset.terminate.kind) == ("bn2_walk_normal_001", "character", "schedule_complete")
    assert "align" not in plain.condition.model_fields_set and plain.terminate.seconds == 4.0
    assert (recorded.condition.file, recorded.condition.clip, recorded.condition.align) == ("recordings/session1.csv", None, "world")


def _keyframes(unit) -> list[tuple[str, float, float]]:
    return [(k.clip, k.time, k.offset) for k in unit.condition.keyframes]


def test_inbetweening_forms():
    clip = "bn2_walk-turn-left_normal_005"
    text = (f'**Motion In-betweening Skill: Turn.**\nCondition: Reach the frames at 0, 1.5 and 3 seconds of the clip "{clip}", '
            '1.5 seconds apart, the first after 0.5 seconds.\nTerminate: End when the last keyframe is reached.\n'
            f'**Inbetweening Skill.**\nCondition: Reach the frames at 1 and 2 seconds of the clip "{clip}", 0.8 seconds apart.\n'
            'Terminate: End when the last keyframe is reached.\n')
    program = plan_offline(text, name="keys")
    # unlabelled: named after the clip, as tracking units are
    assert [(u.name, u.skill) for u in program.units] == [("turn", "inbetweening"), ("bn_2_walk_turn_left_normal_005", "inbetweening")]
    assert _keyframes(program.units[0]) == [(clip, 0.0, 0.5), (clip, 1.5, 1.5), (clip, 3.0, 1.5)]
    assert _keyframes(program.units[1]) == [(clip, 1.0, 0.8), (clip, 2.0, 0.8)]  # the first dt after the unit start
    assert program.units[0].terminate.kind == "schedule_complete"


def test_unmappable_inbetweening_sentence():
    msg = _error('# T\n\n**Motion In-betweening Skill.**\nCondition: Reach a nice pose of the clip "dm_backflip" soon.\n'
                 'Terminate: End when the last keyframe is reached.\n')
    assert msg.startswith("task.md:4: cannot map the in-betweening condition 'Reach a nice pose of the clip \"dm_backflip\" soon.'; "
                          "it maps: Reach the frames at <t1>, <t2>, ... and <tn> seconds of the clip \"<clip id>\", <dt> seconds apart")
    msg = _error('**Motion In-betweening Skill.**\nCondition: Reach the frames at 1 and 2 seconds of the clip "dm_backflip".\n'
                 'Terminate: End when the last keyframe is reached.\n')
    assert msg == ("task.md:2: 'Reach the frames at 1 and 2 seconds of the clip \"dm_backflip\".': say how far apart the frames are "
                   "(', <dt> seconds apart')")


def test_a_vr_unit_can_start_later_in_its_clip():
    text = ('**VR Tracking Skill: Out of the turn.**\nCondition: Follow the head and hands of the clip "bn2_walk-turn-left_normal_005" '
            'from 2 seconds, aligned to the character.\nTerminate: End when the clip has played to the end.\n')
    [unit] = plan_offline(text, name="vr").units
    assert unit.name == "out_of_the_turn" and unit.condition.start == 2.0 and unit.condition.align == "character"
