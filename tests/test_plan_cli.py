"""``hetskills plan``: offline and with a model server (the loopback test double), the files it
writes, and its one-line errors with exit status 2."""

from __future__ import annotations

import json
from pathlib import Path

from llm_server import ScriptedServer, answer, error
from typer.testing import CliRunner

from hetskills_runtime.cli import app
from hetskills_runtime.program.loader import load_program

PROGRAMS = Path(__file__).resolve().parents[1] / "programs"
runner = CliRunner()


def test_offline_plan_writes_the_hand_written_program(tmp_path):
    out = tmp_path / "planned" / "two_boxes.yaml"
    result = runner.invoke(app, ["plan", str(PROGRAMS / "prompts" / "two_boxes.md"), "--scene", str(PROGRAMS / "scenes" / "two_boxes.yaml"),
                                 "--out", str(out)])
    assert result.exit_code == 0, result.output
    assert load_program(out) == load_program(PROGRAMS / "two_boxes.yaml")
    assert out.read_text().startswith("# Planned by `hetskills plan` (offline) from ")
    assert "pick_up_box1" in result.output and "lifted | timeout 20s" in result.output
    assert "cannot run here yet" in result.output  # the skills it needs have no checkpoints yet
    assert not out.with_name("two_boxes.transcript.jsonl").exists()


def test_offline_plan_from_stdin_and_its_errors(tmp_path):
    text = '**Text-to-Motion: Wave.**\nCondition: Set the text prompt to "a person waves".\nTerminate: End after 2 seconds.\n'
    out = tmp_path / "wave.yaml"
    result = runner.invoke(app, ["plan", "-", "--out", str(out), "--name", "wave"], input=text)
    assert result.exit_code == 0, result.output
    program = load_program(out)
    assert program.name == "wave" and program.units[0].condition.prompt == "a person waves"

    bad = tmp_path / "bad.md"
    bad.write_text("**Text-to-Motion: Wave.**\nCondition: Wave at the camera.\nTerminate: End after 2 seconds.\n")
    result = runner.invoke(app, ["plan", str(bad), "--out", str(tmp_path / "bad.yaml")])
    assert result.exit_code == 2
    assert f"{bad}:2: cannot map the text-to-motion condition 'Wave at the camera.'" in result.output
    assert not (tmp_path / "bad.yaml").exists()

    result = runner.invoke(app, ["plan", str(bad), "--out", str(tmp_path / "x.yaml"), "--model", "m"])
    assert result.exit_code == 2 and "--model and --api-key-env need --llm URL" in result.output


def test_llm_plan_writes_the_program_and_its_transcript(tmp_path, monkeypatch):
    program = json.loads(json.dumps(load_program(PROGRAMS / "punch_kick_cartwheel.yaml").model_dump(mode="json")))
    monkeypatch.setenv("TEST_KEY", "sk-test-123")
    prompt = tmp_path / "moves.md"
    prompt.write_text("Punch for 5 seconds, kick for 3, then cartwheel for 5.\n")
    out = tmp_path / "moves.yaml"
    with ScriptedServer([error(503, "busy"), answer(program)]) as server:
        result = runner.invoke(app, ["plan", str(prompt), "--out", str(out), "--llm", server.url, "--model", "test-model",
                                     "--api-key-env", "TEST_KEY"])
    assert result.exit_code == 0, result.output
    planned = load_program(out)
    assert planned.name == "moves" and [u.name for u in planned.units] == ["punch", "forward_kick", "cartwheel"]
    transcript = tmp_path / "moves.transcript.jsonl"
    records = [json.loads(line) for line in transcript.read_text().splitlines()]
    assert [r["type"] for r in records] == ["plan", "request", "request", "validation", "result"]
    assert records[1]["status"] == 503 and records[2]["status"] == 200
    assert "sk-test-123" not in transcript.read_text()

    with ScriptedServer([error(401, "invalid api key")]) as server:
        result = runner.invoke(app, ["plan", str(prompt), "--out", str(out), "--llm", server.url, "--model", "m", "--api-key-env", "TEST_KEY"])
    assert result.exit_code == 2
    assert "authentication failed (HTTP 401: invalid api key); check the API key in $TEST_KEY" in result.output
    monkeypatch.delenv("TEST_KEY")
    result = runner.invoke(app, ["plan", str(prompt), "--out", str(out), "--llm", "http://127.0.0.1:9/v1", "--model", "m", "--api-key-env", "TEST_KEY"])
    assert result.exit_code == 2 and "--api-key-env TEST_KEY: the variable is not set" in result.output
