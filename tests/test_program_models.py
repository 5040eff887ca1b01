"""Program models: every skill's condition, initialization, terminate predicates, scene
references, sequence rules, and the checked-in JSON Schema (drift test)."""

from __future__ import annotations

import json

import pytest
from pydantic import ValidationError

from hetskills_runtime.program.loader import SCHEMA_PATH, program_json_schema, schema_text
from hetskills_runtime.program.models import (
    CONDITION_CLASSES, SKILLS, UNIT_CLASSES, AllOf, AnyOf, CarryToCondition, Initialization, KnockedDown, Lifted,
    Never, PathFollowCondition, Program, PutDownCondition, Reached, RelativeLocation, Retry, ScheduleComplete, Spawn,
    TextToMotionCondition, Timeout, TrackingCondition, TrackingUnit, iter_predicates,
)

SCENE = {
    "objects": [
        {"kind": "box", "name": "box1", "position": [1.0, 0.0, 0.65]},
        {"kind": "box", "name": "box2", "position": [1.0, 5.0, 0.65]},
        {"kind": "platform", "name": "desk", "position": [3.5, 2.5, 0.0]},
        {"kind": "chair", "name": "chair", "position": [0.0, 3.0, 0.0]},
        {"kind": "strike_target", "name": "target", "position": [2.0, -2.0, 0.0]},
        {"kind": "path_marker", "name": "route", "points": [[0, 0], [1, 1]]},
    ]
}

# One valid unit per skill (condition + terminate), in SKILLS order.
UNITS = {
    "tracking": {"condition": {"clip": "bn1_walk_normal_001", "start": 0.5, "end": 3.0, "speed": 1.5}},
    "text_to_motion": {"condition": {"arm_prompt": "waves", "body_prompt": "walks"}, "terminate": {"kind": "duration", "seconds": 3}},
    "vr_tracking": {"condition": {"file": "vr/session.npz", "align": "world"}},
    "inbetweening": {"condition": {"keyframes": [{"clip": "dm_backflip", "time": 0.5, "offset": 0.5},
                                                 {"clip": "dm_backflip", "time": 1.0, "offset": 0.4, "position": [1, 0], "heading": 0.3}]}},
    "scene_interaction": {"condition": {"object": "chair", "schedule": [{"pose": "sit", "duration": 1.5},
                                                                        {"pose": {"clip": "samp_sit", "time": 2.0}, "duration": 1.0, "offset": [0, 0, 0.5]}]}},
    "path_follow": {"condition": {"path": "route", "max_speed": 5.0, "max_acceleration": 2.0}, "terminate": {"kind": "schedule_complete"}},
    "strike": {"condition": {"target": "target", "style": "push"}, "terminate": {"kind": "knocked_down", "object": "target"}},
    "pick_up": {"condition": {"object": "box1"}, "terminate": {"kind": "lifted", "object": "box1", "height": 0.3, "frames": 10}},
    "carry_to": {"condition": {"target": {"object": "desk", "offset": [-0.8, 0]}}, "terminate": {"kind": "reached", "target": "desk", "radius": 1.0}},
    "put_down": {"condition": {"target": "desk", "placement": [0, 0.3]}, "terminate": {"kind": "placed", "object": "box1", "on": "desk"}},
}


def _program(*units: dict, scene: dict | None = None, **kw) -> Program:
    return Program.model_validate({"name": "p", "scene": SCENE if scene is None else scene, "units": list(units), **kw})


def _unit(skill: str, **override) -> dict:
    return {"skill": skill, **UNITS[skill], **override}


def _errors(exc: pytest.ExceptionInfo) -> list[tuple[tuple, str]]:
    return [(tuple(e["loc"]), e["msg"]) for e in exc.value.errors()]


def test_every_skill_of_the_paper_has_a_condition_type():
    assert SKILLS == ("tracking", "text_to_motion", "vr_tracking", "inbetweening", "scene_interaction",
                      "path_follow", "strike", "pick_up", "carry_to", "put_down")
    assert set(UNIT_CLASSES) == set(CONDITION_CLASSES) == set(SKILLS)
    # pick_up first so the carry_to/put_down without `object` have a held box.
    order = ["pick_up"] + [s for s in SKILLS if s != "pick_up"]
    prog = _program(*(_unit(s) for s in order))
    assert [u.skill for u in prog.units] == order
    for unit in prog.units:
        assert isinstance(unit, UNIT_CLASSES[unit.skill])
        assert isinstance(unit.condition, CONDITION_CLASSES[unit.skill])
    assert prog.held_object(order.index("put_down")) == "box1"


def test_schedule_skills_default_to_schedule_complete_others_need_terminate():
    prog = _program(_unit("tracking"))
    assert isinstance(prog.units[0].terminate, ScheduleComplete)
    with pytest.raises(ValidationError) as exc:
        _program({"skill": "pick_up", "condition": {"object": "box1"}})
    assert _errors(exc) == [(("units", 0, "pick_up", "terminate"), "Field required")]


def test_unknown_keys_rejected_everywhere():
    for bad in (
        _unit("tracking", colour="red"),
        _unit("tracking", condition={"clip": "x", "sped": 2}),
        _unit("tracking", initialization={"spawn": {"position": [0, 0], "facing": 1}}),
        _unit("pick_up", terminate={"kind": "lifted", "object": "box1", "hieght": 0.3}),
    ):
        with pytest.raises(ValidationError) as exc:
            _program(bad)
        assert exc.value.errors()[0]["type"] == "extra_forbidden"


@pytest.mark.parametrize(
    "field, value, ok",
    [("max_speed", 5.0, True), ("max_speed", 5.01, False), ("max_speed", 0.0, False),
     ("max_acceleration", 2.0, True), ("max_acceleration", 2.5, False)],
)
def test_path_limits_of_the_paper(field, value, ok):
    cond = {"waypoints": [[0, 0], [3, 0]], field: value}
    if ok:
        assert getattr(PathFollowCondition(**cond), field) == value
        assert getattr(CarryToCondition(target=[1, 2], **{field: value}), field) == value
    else:
        with pytest.raises(ValidationError):
            PathFollowCondition(**cond)
        with pytest.raises(ValidationError):
            CarryToCondition(target=[1, 2], **{field: value})


def test_condition_rules():
    with pytest.raises(ValidationError, match="give either clip or file, not both"):
        TrackingCondition(clip="a", file="b.npz")
    with pytest.raises(ValidationError, match="expected a clip id"):
        TrackingCondition()
    with pytest.raises(ValidationError, match="expected end > start"):
        TrackingCondition(clip="a", start=2.0, end=1.0)
    with pytest.raises(ValidationError, match="body_prompt is missing"):
        TextToMotionCondition(arm_prompt="waves")
    both = TextToMotionCondition(prompt="a person doing cartwheel")
    assert (both.arm, both.body) == ("a person doing cartwheel",) * 2
    split = TextToMotionCondition(prompt="x", body_prompt="walks")
    assert (split.arm, split.body) == ("x", "walks")
    with pytest.raises(ValidationError, match="exactly one of waypoints, path or target"):
        PathFollowCondition(waypoints=[(0, 0)], target="desk")
    with pytest.raises(ValidationError, match="shape applies only"):
        PathFollowCondition(waypoints=[(0, 0)], shape="random")
    assert PathFollowCondition(target=RelativeLocation(object="chair", offset=(0.8, 0))).target.offset == (0.8, 0)
    with pytest.raises(ValidationError, match="expected an object name, a point"):
        PathFollowCondition(target=5)
    with pytest.raises(ValidationError, match="clip-frame pose needs"):
        _program(_unit("scene_interaction", condition={"object": "chair", "schedule": [{"pose": {"clip": "s"}, "duration": 1}]}))
    assert PutDownCondition(target="desk").placement is None


def test_initialization_defaults_and_rules():
    init = Initialization()
    assert init.starts_from_previous and init.resolved_memory == "keep"
    spawned = Initialization(spawn=Spawn(near="desk"))
    assert not spawned.starts_from_previous and spawned.resolved_memory == "reset"
    assert Initialization(from_previous=False).starts_from_previous is False
    with pytest.raises(ValidationError, match="either from_previous: true or spawn"):
        Initialization(from_previous=True, spawn=Spawn())
    with pytest.raises(ValidationError, match="keep needs from_previous"):
        Initialization(spawn=Spawn(), memory="keep")
    with pytest.raises(ValidationError, match="either position or near"):
        Spawn(position=(0, 0), near="desk")
    with pytest.raises(ValidationError, match="bearing applies only with near"):
        Spawn(bearing=1.0)
    assert Spawn(pose={"clip": "bn1_walk_normal_001", "time": 0.0}).pose.clip == "bn1_walk_normal_001"


def test_terminate_predicates_and_combinators():
    pred = Lifted(object="box1") | Timeout(seconds=20) | Never()
    assert isinstance(pred, AnyOf) and [p.kind for p in pred.of] == ["lifted", "timeout", "never"]
    both = Reached(target=[1, 2]) & KnockedDown(object="t")
    assert isinstance(both, AllOf) and both.of[0].radius == 0.3 and both.of[1].angle == 78.0
    nested = AnyOf(of=[AllOf(of=[Timeout(seconds=1), ScheduleComplete()]), Never()])
    assert [(loc, p.kind) for loc, p in iter_predicates(nested)] == [
        ((), "any"), (("of", 0), "all"), (("of", 0, "of", 0), "timeout"), (("of", 0, "of", 1), "schedule_complete"), (("of", 1), "never")
    ]
    deep = {"kind": "any", "of": [{"kind": "all", "of": [{"kind": "any", "of": [{"kind": "duration", "seconds": 2}]}]}]}
    assert _program(_unit("text_to_motion", terminate=deep)).units[0].terminate.of[0].of[0].of[0].seconds == 2
    with pytest.raises(ValidationError):
        AnyOf(of=[])


def test_schedule_complete_only_for_scheduled_skills():
    bad = {"kind": "any", "of": [{"kind": "duration", "seconds": 1}, {"kind": "schedule_complete"}]}
    with pytest.raises(ValidationError) as exc:
        _program(_unit("text_to_motion", terminate=bad))
    assert _errors(exc) == [(("units", 0, "text_to_motion", "terminate", "of", 1, "kind"),
                             "text_to_motion has no schedule to complete; use duration, never or a task predicate")]


def test_scene_references_name_the_scene_objects():
    with pytest.raises(ValidationError) as exc:
        _program(_unit("pick_up", condition={"object": "box3"}, terminate={"kind": "lifted", "object": "desk"}))
    assert _errors(exc) == [
        (("units", 0, "pick_up", "condition", "object"), "'box3' is not an object of the scene (box1, box2, desk, chair, target, route)"),
        (("units", 0, "pick_up", "terminate", "lifted", "object"), "'desk' is a platform, expected a box (box1, box2)"),
    ]
    with pytest.raises(ValidationError, match=r"'box1' is a box, expected a chair or a platform \(desk, chair\)"):
        _program(_unit("scene_interaction", condition={"object": "box1", "schedule": [{"pose": "sit", "duration": 1}]}))
    with pytest.raises(ValidationError, match=r"'ghost' is not an object of the scene \(the scene has no objects\)"):
        _program(_unit("tracking", initialization={"spawn": {"near": "ghost"}}), scene={})
    with pytest.raises(ValidationError, match="'nowhere' is not an object"):
        _program(_unit("path_follow", condition={"target": {"object": "nowhere"}}))
    # Outside a program the references are not checked (the builder checks them in program()).
    assert TrackingUnit(condition=TrackingCondition(clip="x"), initialization=Initialization(spawn=Spawn(near="ghost")))


def test_sequence_rules():
    with pytest.raises(ValidationError) as exc:
        _program(_unit("tracking", initialization={"from_previous": True}), _unit("tracking", name="a"), _unit("tracking", name="a"),
                 _unit("put_down"))
    assert _errors(exc) == [
        (("units", 0, "initialization", "from_previous"), "the first unit has no previous unit; use spawn (or leave initialization out)"),
        (("units", 2, "name"), "duplicate unit name 'a' (also units[1])"),
        (("units", 3, "condition", "object"), "missing; put_down needs the box (no earlier pick_up unit to take it from)"),
    ]
    with pytest.raises(ValidationError, match="no previous unit to keep memory from"):
        _program(_unit("tracking", initialization={"memory": "keep"}))
    with pytest.raises(ValidationError):
        _program()


def test_on_failure_policies():
    prog = _program(_unit("tracking"), _unit("tracking", on_failure="skip"), _unit("tracking", on_failure={"retry": 3}))
    assert [u.on_failure for u in prog.units] == ["abort", "skip", Retry(retry=3)]
    for bad in ("explode", {"retry": 0}, 3):
        with pytest.raises(ValidationError):
            _program(_unit("tracking", on_failure=bad))


def test_instances_are_revalidated_inside_a_program():
    unit = TrackingUnit(condition=TrackingCondition(clip="x"), initialization=Initialization(spawn=Spawn(near="ghost")))
    with pytest.raises(ValidationError, match="'ghost' is not an object of the scene"):
        Program(name="p", units=[unit])


def test_schema_covers_every_skill_and_limits():
    schema = program_json_schema()
    units = schema["properties"]["units"]["items"]
    assert units["discriminator"]["propertyName"] == "skill"
    assert sorted(units["discriminator"]["mapping"]) == sorted(SKILLS)
    path = schema["$defs"]["PathFollowCondition"]["properties"]
    assert path["max_speed"]["maximum"] == 5.0 and path["max_acceleration"]["maximum"] == 2.0
    for name, d in schema["$defs"].items():
        if d.get("type") == "object":
            assert d.get("additionalProperties") is False, name
            for field, prop in d.get("properties", {}).items():
                if field not in ("kind", "skill"):
                    assert prop.get("description"), f"{name}.{field} has no description"


def test_checked_in_schema_matches_the_models():
    """schemas/program.schema.json is generated by `hetskills schema`; regenerate it after model changes."""
    assert SCHEMA_PATH.is_file(), "run `hetskills schema`"
    assert SCHEMA_PATH.read_text() == schema_text(), "schemas/program.schema.json drifted from the models: run `hetskills schema`"
    assert json.loads(SCHEMA_PATH.read_text())["$schema"].endswith("2020-12/schema")
