"""The LLM planner against a real (scripted) chat-completions server on loopback: the repair loop,
retries, timeouts, auth and connection errors, the structured-output fallback, the system prompt,
runnable checks, and the transcript."""

from __future__ import annotations

import copy
import json
import re
import socket
import time
from pathlib import Path

import pytest
from llm_server import ScriptedServer, answer, drop, error, garbage, hang, reject_format
from program_fixtures import export_untrained_tracking

from hetskills_runtime.motion.library import ClipEntry, Manifest
from hetskills_runtime.planner.llm import LLMConfig, LLMError, build_system_prompt, extract_json, plan_with_llm
from hetskills_runtime.program.loader import load_program
from hetskills_runtime.program.models import SKILLS

ROOT = Path(__file__).resolve().parents[1]
TWO_BOXES = load_program(ROOT / "programs" / "two_boxes.yaml")
DEMO_TRACKING = load_program(ROOT / "programs" / "demo_tracking.yaml")
SCENE = TWO_BOXES.scene
PROMPT = "Put both boxes on the desk: box1 from table1 first, then box2 from table2."
SECRET = "sk-test-0123456789abcdef"


def data(program) -> dict:
    return program.model_dump(mode="json", exclude_none=True)


def config(server: ScriptedServer, **kw) -> LLMConfig:
    return LLMConfig(url=server.url, model="qwen2.5:14b", backoff_s=0.01, **kw)


def records(path: Path) -> list[dict]:
    return [json.loads(line) for line in path.read_text().splitlines()]


@pytest.fixture(autouse=True)
def runtime(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """A skills folder with (untrained) tracking and decoder checkpoints and a library with the demo
    clips, so what is runnable does not depend on this checkout (the runnable checks load them)."""
    skills = export_untrained_tracking(tmp_path / "skills")
    library = tmp_path / "library"
    library.mkdir()
    clips = [u.condition.clip for u in DEMO_TRACKING.units]
    Manifest(clips=[ClipEntry(id=c, file=f"clips/{c}.npz", source=c, dataset="test", duration=2.0, num_frames=60, fps=30.0)
                    for c in clips]).write(library)
    monkeypatch.setenv("HETSKILLS_SKILLS", str(skills))
    monkeypatch.setenv("HETSKILLS_LIBRARY", str(library))
    return skills


# -- (a) the repair loop -----------------------------------------------------------------------


def _no_condition(d: dict) -> dict:
    del d["units"][1]["condition"]
    return d


def _unknown_object(d: dict) -> dict:
    d["units"][0]["condition"]["object"] = "box3"
    return d


@pytest.mark.parametrize(
    "breaks, expected",
    [
        (_no_condition, r"answer-1\.json:\d+:\d+ units\[1\]\.condition: missing"),
        (_unknown_object, r"answer-1\.json:\d+:\d+ units\[0\]\.condition\.object: 'box3' is not an object of the scene \(table1, box1, desk, table2, box2\)"),
    ],
    ids=["missing-condition", "object-not-in-scene"],
)
def test_invalid_then_corrected_converges_in_two_rounds(tmp_path, breaks, expected):
    wrong = breaks(copy.deepcopy(data(TWO_BOXES)))
    fixed = "Here is the corrected program:\n```json\n" + json.dumps(data(TWO_BOXES), indent=2) + "\n```\nLet me know if it works."
    transcript = tmp_path / "two_boxes.transcript.jsonl"
    with ScriptedServer([answer(wrong), answer(fixed)]) as server:
        result = plan_with_llm(PROMPT, config=config(server, api_key=SECRET, api_key_env="OPENAI_API_KEY"),
                               scene=SCENE, name="two_boxes", transcript=transcript)

    assert result.rounds == 2
    assert result.program == TWO_BOXES
    assert result.program.scene == SCENE
    assert result.transcript == transcript
    assert any("skill 'pick_up'" in w for w in result.warnings)  # not runnable here: a warning

    assert len(server.requests) == 2
    assert all(r.headers["authorization"] == f"Bearer {SECRET}" for r in server.requests)
    second = server.requests[1].body["messages"]
    assert [m["role"] for m in second] == ["system", "user", "assistant", "user"]
    assert re.search(expected, second[-1]["content"]), second[-1]["content"]

    text = transcript.read_text()
    assert SECRET not in text and "Bearer" not in text
    recs = records(transcript)
    assert [r["type"] for r in recs] == ["plan", "request", "validation", "request", "validation", "result"]
    req1, val1, req2, val2 = recs[1:5]
    assert [r["round"] for r in (req1, val1, req2, val2)] == [1, 1, 2, 2]
    assert req1["status"] == 200 and req1["content"] == json.dumps(wrong, indent=2) and req1["elapsed_s"] >= 0
    assert req1["params"]["response_format"]["json_schema"]["schema"] == "<program schema>"
    assert req2["messages"] == second
    assert not val1["ok"] and re.match(expected, val1["problems"][0]) and val1["problems"][0] in second[-1]["content"]
    assert val2["ok"] and val2["problems"] == []
    assert recs[-1]["ok"] and recs[-1]["rounds"] == 2


# -- (b) never converges ---------------------------------------------------------------------


def test_garbage_every_round_gives_up(tmp_path):
    transcript = tmp_path / "t.jsonl"
    with ScriptedServer([garbage(), garbage(), garbage()]) as server:
        with pytest.raises(LLMError) as e:
            plan_with_llm(PROMPT, config=config(server, max_rounds=3), scene=SCENE, transcript=transcript)
    msg = str(e.value)
    assert msg.startswith("the model did not produce a valid program in 3 rounds; last problems: answer is not a JSON object: ")
    assert msg.endswith(f"; see {transcript}") and "\n" not in msg
    assert len(server.requests) == 3
    last = records(transcript)[-1]
    assert last["type"] == "result" and not last["ok"] and last["error"] == msg


def test_bad_json_is_located_in_the_answer():
    with pytest.raises(ValueError, match=r"answer is not a JSON object: Expecting ',' delimiter at line 3 column 3"):
        extract_json('Sure:\n{"name": "x"\n  "units": []}')


@pytest.mark.parametrize(
    "text",
    [
        '{"name": "x"}',
        'Here you go:\n```json\n{"name": "x"}\n```\nEnjoy!',
        '<think>the {scene} has boxes</think>\n{"name": "x"}',
        'The program is {"name": "x"} as requested.',
    ],
)
def test_extract_json_tolerates_fences_and_prose(text):
    assert extract_json(text) == {"name": "x"}


# -- (c) retries -----------------------------------------------------------------------------


@pytest.mark.parametrize(
    "first",
    [error(500, "internal error"), error(503, "overloaded"), error(429, "rate limited", headers={"Retry-After": "0"}), drop()],
    ids=["500", "503", "429-retry-after", "connection-reset"],
)
def test_server_error_then_success_retries(first):
    with ScriptedServer([first, answer(data(TWO_BOXES))]) as server:
        result = plan_with_llm(PROMPT, config=config(server), scene=SCENE)
    assert result.rounds == 1 and result.program.units == TWO_BOXES.units
    assert len(server.requests) == 2
    assert "authorization" not in server.requests[0].headers  # no key, no header
    assert server.requests[0].body == server.requests[1].body


def test_server_errors_past_the_retries():
    with ScriptedServer([error(503, "model is loading")] * 3) as server:
        with pytest.raises(LLMError) as e:
            plan_with_llm(PROMPT, config=config(server, max_retries=2), scene=SCENE)
    assert str(e.value) == f"{server.url}/chat/completions: HTTP 503 after 3 attempts: model is loading"


def test_connection_resets_past_the_retries():
    with ScriptedServer([drop(), drop()]) as server:
        with pytest.raises(LLMError, match=r"/v1/chat/completions: connection reset after 2 attempts: "):
            plan_with_llm(PROMPT, config=config(server, max_retries=1), scene=SCENE)
    assert len(server.requests) == 2


# -- (d)-(f) timeouts, auth, unreachable -------------------------------------------------------


def test_hang_past_the_timeout():
    with ScriptedServer([hang(10)]) as server:
        t0 = time.monotonic()
        with pytest.raises(LLMError) as e:
            plan_with_llm(PROMPT, config=config(server, timeout_s=0.5, max_retries=0), scene=SCENE)
        assert time.monotonic() - t0 < 3
    assert str(e.value) == f"no answer from {server.url}/chat/completions within 0.5 s"


def test_auth_failure_names_the_variable_and_does_not_retry():
    with ScriptedServer([error(401, "Incorrect API key provided: sk-test-***cdef.", type="invalid_request_error")]) as server:
        with pytest.raises(LLMError) as e:
            plan_with_llm(PROMPT, config=config(server, api_key=SECRET, api_key_env="OPENAI_API_KEY"), scene=SCENE)
    assert str(e.value) == (f"{server.url}/chat/completions: authentication failed (HTTP 401: Incorrect API key provided: "
                            "sk-test-***cdef.); check the API key in $OPENAI_API_KEY")
    assert len(server.requests) == 1


def test_unreachable_server():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    with pytest.raises(LLMError) as e:
        plan_with_llm(PROMPT, config=LLMConfig(url=f"http://127.0.0.1:{port}/v1", model="m"), scene=SCENE)
    assert str(e.value) == f"cannot reach the model server at http://127.0.0.1:{port}/v1/chat/completions: Connection refused"


def test_url_forms():
    assert LLMConfig(url="http://localhost:11434/v1/", model="m").endpoint == "http://localhost:11434/v1/chat/completions"
    full = "https://api.example.com/v1/chat/completions"
    assert LLMConfig(url=full, model="m").endpoint == full
    with pytest.raises(ValueError, match="must start with http"):
        LLMConfig(url="localhost:11434", model="m")


# -- (g) structured output -------------------------------------------------------------------


@pytest.mark.parametrize(
    "rejection, status",
    [
        (reject_format("response_format type 'json_schema' is not supported"), 400),
        # llama-cpp-python's and ik_llama.cpp's servers refuse it with a 500
        (error(500, 'response_format type must be one of "text" or "json_object", but got: json_schema'), 500),
    ],
    ids=["400", "500-naming-the-format"],
)
def test_json_schema_rejected_falls_back_to_json_object(tmp_path, rejection, status):
    transcript = tmp_path / "t.jsonl"
    wrong = _unknown_object(copy.deepcopy(data(TWO_BOXES)))
    with ScriptedServer([rejection, answer(wrong), answer(data(TWO_BOXES))]) as server:
        result = plan_with_llm(PROMPT, config=config(server), scene=SCENE, transcript=transcript)
    assert result.rounds == 2
    formats = [r.body.get("response_format") for r in server.requests]
    assert formats[0]["type"] == "json_schema" and formats[0]["json_schema"]["name"] == "skill_program"
    assert "$defs" in formats[0]["json_schema"]["schema"]
    assert formats[1:] == [{"type": "json_object"}] * 2  # the working mode is kept for round 2
    recs = records(transcript)
    fallback = [r for r in recs if r["type"] == "fallback"]
    assert len(fallback) == 1 and fallback[0]["from"] == "json_schema" and fallback[0]["to"] == "json_object"
    assert fallback[0]["status"] == status and "json_schema" in fallback[0]["message"]
    assert [r["status"] for r in recs if r["type"] == "request"] == [status, 200, 200]  # no retry of the refusal


def test_fixed_structured_mode_does_not_fall_back():
    with ScriptedServer([reject_format("unsupported response_format")]) as server:
        with pytest.raises(LLMError) as e:
            plan_with_llm(PROMPT, config=config(server, structured="json_schema"), scene=SCENE)
    assert str(e.value) == f"{server.url}/chat/completions: HTTP 400: unsupported response_format"
    assert type(e.value) is LLMError


def test_no_structured_output():
    with ScriptedServer([answer(data(TWO_BOXES))]) as server:
        plan_with_llm(PROMPT, config=config(server, structured="none"), scene=SCENE)
    assert "response_format" not in server.requests[0].body


# -- (h) the system prompt -------------------------------------------------------------------


def test_system_prompt_lists_scene_skills_and_training(runtime):
    prompt = build_system_prompt(SCENE, skills_root=runtime)
    for o in SCENE.objects:
        assert re.search(rf"^- {o.name}: {o.kind}, position \[", prompt, re.M), o.name
    assert "- box1: box, position [1, 0, 0.65], size [0.4, 0.3, 0.3], yaw 0" in prompt
    assert "scene is fixed" in prompt
    for skill in SKILLS:
        assert re.search(rf"^- {skill} \[(trained|not trained yet)\]: ", prompt, re.M), skill
    assert "- tracking [trained]: " in prompt and "- pick_up [not trained yet]: " in prompt
    assert "    style: 'kick' | 'push', required. kick: with the legs; push: with both hands." in prompt
    assert "    radius: number > 0, <= 100, default 0.3. Horizontal distance (m)." in prompt  # reached
    for kind in ("timeout", "duration", "reached", "lifted", "placed", "knocked_down", "schedule_complete", "never", "any", "all"):
        assert re.search(rf"^- {kind}: ", prompt, re.M), kind
    assert '"$defs"' in prompt  # the schema

    bare = build_system_prompt(None, skills_root=runtime.parent / "nothing")
    assert "No scene is given" in bare and "- Box: " in bare and "[trained]:" not in bare.split("# Skills")[1].split("\n- ")[1]


# -- (i) runnable ----------------------------------------------------------------------------


def test_require_runnable_sends_untrained_skills_back():
    with ScriptedServer([answer(data(TWO_BOXES)), answer(data(DEMO_TRACKING))]) as server:
        result = plan_with_llm("Walk, wave, then bow.", config=config(server, require_runnable=True))
    assert result.rounds == 2 and result.warnings == []
    assert result.program.skills == ["tracking"]
    feedback = server.requests[1].body["messages"][-1]["content"]
    assert "cannot run here: skill 'pick_up': no checkpoint yet" in feedback
    assert "Use only [trained] skills." in server.requests[0].body["messages"][0]["content"]


def test_untrained_skills_are_warnings_without_require_runnable():
    with ScriptedServer([answer(data(TWO_BOXES))]) as server:
        result = plan_with_llm(PROMPT, config=config(server))
    assert result.rounds == 1 and len(server.requests) == 1
    assert sorted(w.split("'")[1] for w in result.warnings) == ["carry_to", "path_follow", "pick_up", "put_down"]


def test_system_prompt_lists_the_library_clips_when_tracking_runs_here():
    text = build_system_prompt(None)
    assert "# Motion library (clip ids for tracking units" in text
    for unit in DEMO_TRACKING.units:
        assert f"- {unit.condition.clip}: 2.0 s" in text
