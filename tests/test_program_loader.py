"""YAML loading with located errors, the shipped programs, dumping round trips, the
`hetskills validate`/`schema` commands, and a fuzz test: never a traceback, always a
`file:line:col path: message` ProgramError."""

from __future__ import annotations

import copy
import re
from pathlib import Path

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from hetskills_runtime.cli import app
from hetskills_runtime.program.loader import ProgramError, dump_program, format_path, load_program, parse_program
from hetskills_runtime.program.models import Program

ROOT = Path(__file__).resolve().parents[1]
PROGRAMS = sorted((ROOT / "programs").glob("*.yaml"))
LOCATED = re.compile(r"^\S+\.yaml:\d+:\d+ \S+: \S.*$")

# -- the five hand-broken programs and the exact messages they get -----------------------------

TWO_BOXES_WRONG_OBJECT = """\
name: two_boxes
scene:
  objects:
    - {kind: box, name: box1, position: [1.0, 0.0, 0.65]}
    - {kind: box, name: box2, position: [1.0, 5.0, 0.65]}
    - {kind: platform, name: desk, position: [3.5, 2.5, 0.0]}
units:
  - skill: pick_up
    condition: {object: box1}
    terminate: {kind: lifted, object: box1}
  - skill: carry_to
    condition: {object: box1, target: desk}
    terminate: {kind: reached, target: desk, radius: 1.0}
  - skill: pick_up
    condition:
      object: box3
    terminate: {kind: lifted, object: box2}
"""

UNKNOWN_KEY = """\
name: demo
units:
  - skill: tracking
    condition: {clip: bn1_walk_normal_001, sped: 2.0}
"""

BAD_TYPE = """\
name: punch
units:
  - skill: text_to_motion
    condition: {prompt: person was fighting with a left punch}
    terminate: {kind: duration, seconds: five}
"""

TOO_FAST = """\
name: sprint
units:
  - skill: path_follow
    condition:
      waypoints: [[0, 0], [10, 0]]
      max_speed: 6.0
    terminate: {kind: schedule_complete}
"""

MISSING_CONDITION = """\
name: demo
units:
  - skill: tracking
    condition: {clip: bn1_walk_normal_001}
  - skill: tracking
    terminate: {kind: schedule_complete}
"""

BROKEN = {
    "two_boxes.yaml": (TWO_BOXES_WRONG_OBJECT,
                       "two_boxes.yaml:16:15 units[2].condition.object: 'box3' is not an object of the scene (box1, box2, desk)"),
    "unknown_key.yaml": (UNKNOWN_KEY,
                         "unknown_key.yaml:4:44 units[0].condition.sped: unknown key; did you mean 'speed'? "
                         "expected one of: clip, file, start, end, speed, align, blend_in, reanchor"),
    "bad_type.yaml": (BAD_TYPE, "bad_type.yaml:5:42 units[0].terminate.seconds: expected a number, got 'five'"),
    "too_fast.yaml": (TOO_FAST, "too_fast.yaml:6:18 units[0].condition.max_speed: expected a number <= 5, got 6.0"),
    "missing_condition.yaml": (MISSING_CONDITION,
                               "missing_condition.yaml:5:5 units[1].condition: missing; expected a mapping with keys "
                               "clip, file, start, end, speed, align, blend_in, reanchor"),
}


def _message(text: str, name: str) -> str:
    with pytest.raises(ProgramError) as exc:
        parse_program(text, name)
    return str(exc.value)


@pytest.mark.parametrize("name", sorted(BROKEN))
def test_hand_broken_programs(name):
    text, expected = BROKEN[name]
    assert _message(text, name) == expected


def test_more_located_messages():
    cases = {
        "name: x\nunits:\n  - skill: trackin\n    condition: {clip: a}\n":
            "x.yaml:3:12 units[0].skill: unknown skill 'trackin' (did you mean 'tracking'?); expected one of: carry_to, "
            "inbetweening, path_follow, pick_up, put_down, scene_interaction, strike, text_to_motion, tracking, vr_tracking",
        "name: x\nunits:\n  - skill: tracking\n    condition: {clip: a}\n    terminate: {kind: any, of: [{kind: reach}]}\n":
            "x.yaml:5:40 units[0].terminate.of[0].kind: unknown kind 'reach' (did you mean 'reached'?); expected one of: "
            "all, any, duration, knocked_down, lifted, never, placed, reached, schedule_complete, timeout",
        "name: x\nunits:\n  - skill: tracking\n    condition: {clip: a}\n    on_failure: {retry: 0}\n":
            "x.yaml:5:25 units[0].on_failure.retry: expected an integer >= 1, got 0",
        "name: x\nunits: []\n": "x.yaml:2:8 units: expected at least 1 item, got 0",
        "name: x\n": "x.yaml:1:1 units: missing; expected a list of mappings with skill: carry_to, inbetweening, path_follow, "
                     "pick_up, put_down, scene_interaction, strike, text_to_motion, tracking, vr_tracking",
        "name: x\nunits:\n  - skill: tracking\n    condition: {clip: a, file: b.npz}\n":
            "x.yaml:4:32 units[0].condition.file: give either clip or file, not both",
        "name: x\nunits:\n  - skill: tracking\n    initialization: {from_previous: true}\n    condition: {clip: a}\n":
            "x.yaml:4:37 units[0].initialization.from_previous: the first unit has no previous unit; use spawn (or leave "
            "initialization out)",
        "name: x\nunits:\n  - skill: text_to_motion\n    condition: {prompt: hi}\n    terminate: {kind: schedule_complete}\n":
            "x.yaml:5:23 units[0].terminate.kind: text_to_motion has no schedule to complete; use duration, never or a task predicate",
        "name: x\nscene:\n  objects:\n    - {kind: box, name: b, position: [1, 0]}\nunits:\n  - skill: pick_up\n"
        "    condition: {object: b}\n    terminate: {kind: placed, object: b, on: b}\n":
            "x.yaml:4:38 scene.objects[0].position: expected exactly 3 items, got 2",
        "name: x\nunits:\n  - skill: tracking\n    condition: {clip: a, speed: .inf}\n":
            "x.yaml:4:33 units[0].condition.speed: expected a number <= 4, got inf",
        "name: x\nname: y\n": "x.yaml:2:1 name: duplicate key 'name' (first at line 1)",
        "name: [x\n": "x.yaml:2:1 yaml: while parsing a flow sequence did not find expected ',' or ']'",
        "": "x.yaml:1:1 yaml: empty document; expected a mapping with name, scene and units",
        "- 1\n": "x.yaml:1:1 program: expected a mapping with keys name, description, scene, units, got a list of 1 item",
        "name: !!python/object:os.system {}\n": "x.yaml:1:7 name: unsupported YAML tag 'tag:yaml.org,2002:python/object:os.system'",
        "a: &a [*a]\n": "x.yaml:1:4 a[0]: recursive alias",
    }
    for text, expected in cases.items():
        assert _message(text, "x.yaml") == expected, text


def test_all_problems_reported_one_line_each_sorted():
    text = "name: x\nunits:\n  - skill: tracking\n    condition: {clip: 5, speed: fast}\n  - skill: nope\n"
    lines = _message(text, "m.yaml").splitlines()
    assert lines == [
        "m.yaml:4:23 units[0].condition.clip: expected a string, got 5",
        "m.yaml:4:33 units[0].condition.speed: expected a number, got 'fast'",
        "m.yaml:5:12 units[1].skill: unknown skill 'nope'; expected one of: carry_to, inbetweening, path_follow, pick_up, "
        "put_down, scene_interaction, strike, text_to_motion, tracking, vr_tracking",
    ]


def test_yaml12_booleans_keep_on_a_key():
    text = ("name: x\nscene:\n  objects:\n    - {kind: box, name: b, position: [1, 0, 0.15]}\n    - {kind: platform, name: t, position: [2, 0, 0]}\n"
            "units:\n  - skill: put_down\n    condition: {object: b, target: t}\n    terminate: {kind: placed, object: b, on: t, released: yes}\n")
    assert _message(text, "b.yaml") == "b.yaml:9:59 units[0].terminate.released: expected true or false, got 'yes'"
    prog = parse_program(text.replace("yes", "true"))
    assert prog.units[0].terminate.on == "t"


def test_unreadable_file(tmp_path):
    with pytest.raises(ProgramError) as exc:
        load_program(tmp_path / "missing.yaml")
    assert str(exc.value) == f"{tmp_path / 'missing.yaml'} program: cannot read the file: No such file or directory"


# -- the shipped programs ----------------------------------------------------------------------


def test_shipped_programs():
    names = {p.name for p in PROGRAMS}
    assert {"long_horizon.yaml", "two_boxes.yaml", "sit_strike_celebrate.yaml", "punch_kick_cartwheel.yaml", "demo_tracking.yaml"} <= names
    progs = {p.stem: load_program(p) for p in PROGRAMS}
    assert progs["long_horizon"].skills == ["pick_up", "carry_to", "put_down", "path_follow", "scene_interaction", "text_to_motion"]
    assert progs["two_boxes"].skills == ["pick_up", "carry_to", "put_down", "path_follow"]
    assert [u.skill for u in progs["two_boxes"].units] == ["pick_up", "carry_to", "put_down", "path_follow", "pick_up", "carry_to", "put_down"]
    assert progs["sit_strike_celebrate"].skills == ["path_follow", "scene_interaction", "strike", "text_to_motion"]
    assert [u.condition.prompt for u in progs["punch_kick_cartwheel"].units] == [
        "person was fighting with a left punch", "a person kicks forward.", "a person does a cartwheel."]
    assert [u.terminate.seconds for u in progs["punch_kick_cartwheel"].units] == [5, 3, 5]
    demo = progs["demo_tracking"]
    assert demo.skills == ["tracking"] and 3 <= len(demo.units) <= 4
    assert all(u.initialization.starts_from_previous for u in demo.units[1:])
    assert all(u.terminate.kind == "schedule_complete" for u in demo.units)
    assert progs["long_horizon"].units[-1].condition.arm == progs["long_horizon"].units[-1].condition.body == "a person doing cartwheel"
    assert progs["long_horizon"].source_path == (ROOT / "programs" / "long_horizon.yaml").resolve()


def test_demo_clips_exist_in_the_starter_library():
    from hetskills_runtime.motion.build import default_library_dir
    from hetskills_runtime.motion.library import Manifest

    try:
        ids = {e.id for e in Manifest.read(default_library_dir()).clips}
    except FileNotFoundError:
        pytest.skip("starter library not built (`hetskills data build`)")
    for name in ("demo_tracking", "demo_skills"):
        demo = load_program(ROOT / "programs" / f"{name}.yaml")
        assert {u.condition.clip for u in demo.units if u.skill == "tracking"} <= ids


@pytest.mark.parametrize("path", PROGRAMS, ids=lambda p: p.name)
def test_yaml_model_yaml_round_trip(path):
    prog = load_program(path)
    text = dump_program(prog)
    again = parse_program(text, "dumped.yaml")
    assert again == prog
    assert dump_program(again) == text
    assert list(yaml.safe_load(text)) == [k for k in ("name", "description", "scene", "units") if k in yaml.safe_load(text)]


def test_dump_keeps_discriminators_and_drops_defaults():
    prog = parse_program("name: x\nunits:\n  - skill: tracking\n    condition: {clip: a, speed: 1.0}\n")
    assert yaml.safe_load(dump_program(prog)) == {
        "name": "x", "units": [{"skill": "tracking", "condition": {"clip": "a"}, "terminate": {"kind": "schedule_complete"}}]}


# -- CLI ---------------------------------------------------------------------------------------


def test_cli_validate(tmp_path):
    runner = CliRunner()
    result = runner.invoke(app, ["validate", *map(str, PROGRAMS)])
    # 0: all can run; 1: valid, but the compile checks name skills with no checkpoint yet.
    assert result.exit_code in (0, 1), result.output
    verdicts = [line for line in result.stdout.splitlines() if not line.startswith(" ")]
    assert len(verdicts) == len(PROGRAMS)
    for path, line in zip(PROGRAMS, verdicts):
        assert line in (f"{path}: ok", f"{path}: valid; cannot run yet:"), line
    bad = tmp_path / "two_boxes.yaml"
    bad.write_text(TWO_BOXES_WRONG_OBJECT)
    result = runner.invoke(app, ["validate", str(PROGRAMS[0]), str(bad)])
    assert result.exit_code == 2
    assert result.exception is None or isinstance(result.exception, SystemExit)
    assert "Traceback" not in result.output
    assert f"{bad}:16:15 units[2].condition.object: 'box3' is not an object of the scene (box1, box2, desk)" in result.stderr


def test_cli_schema(tmp_path):
    out = tmp_path / "s.json"
    result = CliRunner().invoke(app, ["schema", "--out", str(out)])
    assert result.exit_code == 0, result.output
    assert out.read_text() == (ROOT / "schemas" / "program.schema.json").read_text()


# -- fuzzing: never a traceback, always located ------------------------------------------------

_VALID = [yaml.safe_load(p.read_text().replace(" on: ", " 'on': ")) for p in PROGRAMS]
_SCALARS = st.one_of(
    st.none(), st.booleans(), st.integers(-10**20, 10**20), st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=12), st.sampled_from(["box1", "desk", "chair", "tracking", "pick_up", "any", "never", "stand", "kick"]),
)
_VALUES = st.recursive(_SCALARS, lambda inner: st.one_of(
    st.lists(inner, max_size=4), st.dictionaries(st.text(max_size=8), inner, max_size=4)), max_leaves=12)


def _assert_located(text: str) -> None:
    try:
        result = parse_program(text, "fuzz.yaml")
    except ProgramError as exc:
        lines = str(exc).splitlines()
        assert lines and all(LOCATED.match(line) for line in lines), lines
        assert all(p.line is not None and p.line >= 1 and p.column >= 1 for p in exc.problems)
    else:
        assert isinstance(result, Program)


def _paths(node, path=()):
    yield path
    if isinstance(node, dict):
        for k, v in node.items():
            yield from _paths(v, path + (k,))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            yield from _paths(v, path + (i,))


@st.composite
def _mutated(draw):
    data = copy.deepcopy(draw(st.sampled_from(_VALID)))
    for _ in range(draw(st.integers(1, 3))):
        paths = [p for p in _paths(data) if p]
        path = draw(st.sampled_from(paths))
        parent = data
        for k in path[:-1]:
            parent = parent[k]
        key = path[-1]
        op = draw(st.sampled_from(["replace", "delete", "rename", "add"]))
        if op == "replace":
            parent[key] = draw(_VALUES)
        elif op == "delete":
            del parent[key]
        elif op == "rename" and isinstance(parent, dict):
            parent[draw(st.text(min_size=1, max_size=8))] = parent.pop(key)
        elif op == "add" and isinstance(parent[key], dict):
            parent[key][draw(st.text(min_size=1, max_size=8))] = draw(_VALUES)
        elif op == "add" and isinstance(parent[key], list):
            parent[key].append(draw(_VALUES))
    text = yaml.safe_dump(data, sort_keys=False, allow_unicode=True)
    if draw(st.booleans()) and draw(st.booleans()):
        text = text[: draw(st.integers(0, len(text)))]  # truncated documents
    return text


_FUZZ = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


@_FUZZ
@given(_mutated())
def test_fuzz_mutated_valid_programs(text):
    _assert_located(text)


@_FUZZ
@given(st.one_of(_VALUES.map(lambda v: yaml.safe_dump(v, allow_unicode=True)), st.text(max_size=200)))
def test_fuzz_random_documents(text):
    _assert_located(text)


def test_a_key_ending_in_a_newline_is_quoted_on_its_one_line():
    """Found by the fuzz test: ``? 'A\\n\\n  '`` is the key "A\\n", which once printed raw and split the message."""
    assert format_path(["units", 0, "A\n"]) == "units[0]['A\\n']"
    with pytest.raises(ProgramError) as err:
        parse_program("? 'A\n\n  '\n: null\n", "fuzz.yaml")
    assert "fuzz.yaml:1:3 ['A\\n']: unknown key; expected one of: name, description, scene, units" in str(err.value).splitlines()
