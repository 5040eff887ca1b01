"""The Python builder: each shipped program rebuilt in Python equals the YAML-loaded model,
builder -> YAML -> model round trips, the fluent form, and builder errors."""

from __future__ import annotations

from pathlib import Path

import pytest
from pydantic import ValidationError

from hetskills_runtime.program.builder import (
    ProgramBuilder, all_of, any_of, box, carry_to, chair, clip_frame, duration, from_previous, inbetweening, keyframe,
    knocked_down, lifted, never, path_follow, path_marker, pick_up, placed, platform, pose_target, program, put_down,
    reached, relative, scene, scene_interaction, schedule_complete, seq, spawn, strike, strike_target, text_to_motion,
    timeout, tracking, vr_tracking,
)
from hetskills_runtime.program.loader import dump_program, load_program, parse_program
from hetskills_runtime.program.models import AllOf, AnyOf, Program, Retry

PROGRAMS = Path(__file__).resolve().parents[1] / "programs"
PI = 3.14159


def long_horizon() -> Program:
    front_of_chair = relative("chair", 0.8, 0.0)
    return program(
        "long_horizon",
        description="A humanoid retrieves a box from a source table, transports it to a nearby target platform, moves toward a "
        "chair, interacts with the scene, and finally performs an open-ended text-conditioned motion.",
        scene=scene(
            platform("source_table", [1.2, 0.0, 0.0], size=(0.6, 0.8, 0.5)),
            box("box1", [1.2, 0.0, 0.65], size=(0.4, 0.3, 0.3)),
            platform("target_platform", [4.0, 2.0, 0.0], size=(0.6, 0.8, 0.5)),
            chair("chair", [0.5, 4.5, 0.0], yaw=0.0),
        ),
        units=seq(
            pick_up("box1", name="pick_up_box1", init=spawn(near="source_table"),
                    until=lifted("box1", height=0.3, frames=10) | timeout(20)),
            carry_to(relative("target_platform", -0.8, 0.0), object="box1", max_speed=1.0, max_acceleration=1.0, name="carry_box1",
                     until=reached("target_platform", radius=1.0, frames=5) | timeout(30)),
            put_down("target_platform", object="box1", placement=(0.0, 0.0), name="put_down_box1",
                     until=placed("box1", on="target_platform", frames=10, released=True) | timeout(20)),
            path_follow(front_of_chair, max_speed=1.2, max_acceleration=1.0, name="walk_to_chair",
                        until=reached(front_of_chair, radius=0.3, frames=5) | timeout(30)),
            scene_interaction("chair", pose_target("turn", 1.5), pose_target("sit", 2.0), pose_target("stand", 2.0),
                              name="sit_on_chair", until=schedule_complete()),
            text_to_motion(arm="a person doing cartwheel", body="a person doing cartwheel", name="text_to_motion", until=never()),
        ),
    )


def two_boxes() -> Program:
    def pick_and_place(n: int, placement: tuple[float, float], first: bool):
        return seq(
            pick_up(f"box{n}", name=f"pick_up_box{n}", init=spawn(near="table1") if first else None,
                    until=lifted(f"box{n}", height=0.3, frames=10) | timeout(20)),
            carry_to(relative("desk", -0.85, 0.0), object=f"box{n}", max_speed=1.0, name=f"carry_box{n}",
                     until=reached("desk", radius=1.0, frames=5) | timeout(30)),
            put_down("desk", object=f"box{n}", placement=placement, name=f"put_down_box{n}",
                     until=placed(f"box{n}", on="desk", frames=10) | timeout(20)),
        )

    return program(
        "two_boxes",
        description="A humanoid retrieves a box from the first source table, transports it to a target desk, walks to a second "
        "source table, retrieves the second box, and transports it to the same target desk.",
        scene=scene(
            platform("table1", [1.0, 0.0, 0.0], size=(0.6, 0.8, 0.5)),
            box("box1", [1.0, 0.0, 0.65], size=(0.4, 0.3, 0.3)),
            platform("desk", [3.5, 2.5, 0.0], size=(0.7, 1.4, 0.75)),
            platform("table2", [1.0, 5.0, 0.0], size=(0.6, 0.8, 0.5)),
            box("box2", [1.0, 5.0, 0.65], size=(0.4, 0.3, 0.3), rgba=(0.85, 0.6, 0.25, 1.0)),
        ),
        units=seq(
            pick_and_place(1, (0.0, -0.35), first=True),
            path_follow(relative("table2", -0.8, 0.0), max_speed=1.2, name="walk_to_table2",
                        until=reached("table2", radius=1.0, frames=5) | timeout(30)),
            pick_and_place(2, (0.0, 0.35), first=False),
        ),
    )


def sit_strike_celebrate() -> Program:
    front = relative("chair", 0.8, 0.0)
    return (
        ProgramBuilder(
            "sit_strike_celebrate",
            description="A humanoid walks to a chair, sits down and stands up, moves toward a target object and strikes it down, "
            "and then celebrates with an open-ended text-conditioned jumping motion.",
        )
        .object(chair("chair", [3.0, 0.0, 0.0], yaw=PI), strike_target("target", [0.5, -2.5, 0.0]))
        .path_follow(front, shape="straight", max_speed=1.2, name="walk_to_chair", init=spawn([0.0, 0.0], 0.0),
                     until=reached(front, radius=0.3, frames=5) | timeout(30))
        .scene_interaction("chair", pose_target("turn", 1.5), pose_target("sit", 2.0), pose_target("sit", 2.0),
                           pose_target("stand", 2.0), name="sit_on_chair", until=schedule_complete())
        .strike("target", "kick", name="strike_target", until=knocked_down("target", angle=78, frames=15) | timeout(20))
        .text_to_motion("a person jumping up and down, with their hands above their head.", name="text_to_motion", until=never())
        .build()
    )


def punch_kick_cartwheel() -> Program:
    return program(
        "punch_kick_cartwheel",
        description="A humanoid sequentially performs three text-conditioned motions, including punching, kicking, and "
        "cartwheeling, each for a specified duration.",
        units=seq(
            text_to_motion("person was fighting with a left punch", name="punch", until=duration(5)),
            text_to_motion("a person kicks forward.", name="forward_kick", until=duration(3)),
            text_to_motion("a person does a cartwheel.", name="cartwheel", until=duration(5)),
        ),
    )


def demo_tracking() -> Program:
    b = ProgramBuilder("demo_tracking", description="A humanoid waves with both hands, bows, then walks off, tracking three clips of the starter library.")
    wave = "bn2_wave-both-hands_normal_001"
    b.tracking(wave, name="wave", init=spawn(pose=clip_frame(wave, 0.0)), until=schedule_complete())
    for name, clip in (("bow", "bn1_bow_normal_001"), ("walk", "bn2_walk_normal_001")):
        b.tracking(clip, name=name, init=from_previous(memory="keep"), until=schedule_complete())
    return b.build()


def demo_skills() -> Program:
    b = ProgramBuilder("demo_skills", description="A humanoid waves (tracking), raises both hands and waves its right hand while "
                       "standing (text to motion), walks off (tracking), walks a left turn through three keyframes (motion "
                       "in-betweening), then walks out of the turn following a headset's head and hands (VR tracking).")
    wave = "bn2_wave-both-hands_normal_001"
    b.tracking(wave, name="wave", init=spawn(pose=clip_frame(wave, 0.0)), until=schedule_complete())
    b.text_to_motion("a person raises both hands", name="raise_hands", init=from_previous(memory="keep"), until=duration(3))
    b.text_to_motion(arm="a person waves the right hand", body="a person stands still", name="wave_right_hand",
                     init=from_previous(memory="keep"), until=duration(3))
    b.tracking("bn2_walk_normal_001", name="walk", init=from_previous(memory="keep"), until=schedule_complete())
    turn = "bn2_walk-turn-left_normal_005"
    b.inbetweening(*(keyframe(turn, t, 0.5 if t == 0 else 1.0) for t in (0.0, 1.0, 2.0)), name="keyframed_turn",
                   init=from_previous(memory="keep"), until=schedule_complete())
    b.vr_tracking(turn, start=2.0, align="character", name="headset", init=from_previous(memory="keep"), until=schedule_complete())
    return b.build()


BUILT = {"long_horizon": long_horizon, "two_boxes": two_boxes, "sit_strike_celebrate": sit_strike_celebrate,
         "punch_kick_cartwheel": punch_kick_cartwheel, "demo_tracking": demo_tracking, "demo_skills": demo_skills}


@pytest.mark.parametrize("name", sorted(BUILT))
def test_builder_equals_yaml(name):
    built = BUILT[name]()
    loaded = load_program(PROGRAMS / f"{name}.yaml")
    assert built == loaded
    text = dump_program(built)
    assert text == dump_program(loaded)
    assert parse_program(text, f"{name}.yaml") == built


def test_every_skill_builds_and_round_trips():
    prog = program(
        "all_skills",
        scene=scene(box("b", [1, 0, 0.15]), platform("t", [2, 0, 0]), chair("c", [0, 2, 0]), strike_target("s", [3, 3, 0]),
                    path_marker("route", [[0, 0], [1, 0], [1, 1]])),
        units=[
            tracking("dm_cartwheel", start=0.2, end=2.0, speed=0.8, align="world", init=spawn(pose=clip_frame("dm_cartwheel", 0.2))),
            vr_tracking("bn1_walk_normal_001", until=schedule_complete() | timeout(10)),
            inbetweening(keyframe("dm_backflip", 0.3, 0.5), keyframe("dm_backflip", 1.0, 0.6, position=(1, 0), heading=0.5)),
            scene_interaction("c", pose_target("sit", 1.0), pose_target(clip_frame("dm_crawl", 1.0), 1.0, offset=(0.2, 0, 0.5))),
            path_follow(path="route", until=all_of(reached([1, 1]), duration(1)) | timeout(30), on_failure="skip"),
            path_follow(waypoints=[(0, 0), (2, 2)], max_speed=5.0, max_acceleration=2.0, until=schedule_complete()),
            strike("s", "push", until=knocked_down("s"), init=spawn(near="s", distance=1.0), memory="random"),
            pick_up("b", until=lifted("b")),
            carry_to([2.0, 0.0], until=any_of(reached("t", radius=0.8), timeout(20))),
            put_down("t", until=placed("b", on="t"), on_failure=Retry(retry=1)),
            text_to_motion(arm="waves", body="stands still", until=never()),
        ],
    )
    text = dump_program(prog)
    assert parse_program(text, "all.yaml") == prog
    assert prog.skills == ["tracking", "vr_tracking", "inbetweening", "scene_interaction", "path_follow", "strike",
                           "pick_up", "carry_to", "put_down", "text_to_motion"]
    assert prog.held_object(9) == "b"


def test_predicate_operators_flatten():
    p = lifted("b") | timeout(20) | never()
    assert isinstance(p, AnyOf) and len(p.of) == 3
    q = reached([0, 0]) & duration(1) & never()
    assert isinstance(q, AllOf) and len(q.of) == 3


def test_builder_errors():
    with pytest.raises(TypeError, match=r"pick_up\(\) needs until="):
        pick_up("box1")
    with pytest.raises(TypeError, match="seq"):
        seq("tracking")
    with pytest.raises(ValidationError, match="'box3' is not an object of the scene"):
        program("p", scene=scene(box("box1", [1, 0, 0.15])), units=seq(pick_up("box3", until=lifted("box1"))))
    with pytest.raises(ValidationError, match="less than or equal to 5"):
        path_follow(waypoints=[(0, 0)], max_speed=6.0, until=schedule_complete())
    with pytest.raises(ValidationError, match="the first unit has no previous unit"):
        program("p", units=[tracking("a", init=from_previous())])
    assert tracking("a", on_failure=3).on_failure == Retry(retry=3)
