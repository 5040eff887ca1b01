"""The executor's run report (issue 36): per-unit success, durations and failure reasons over K episodes,
handoff failures within 2 s of a switch, the failure policies (retry / skip / abort) on real failures,
layout jitter (seeded, per episode, read live by the skills), byte-identical MCAP for the same seed,
and `hetskills exec`'s results.json and grid video."""

import json
from types import SimpleNamespace

import pytest
import torch
from program_fixtures import export_untrained_tracking, write_standing_library
from typer.testing import CliRunner

from hetskills_runtime.cli import app
from hetskills_runtime.program.compile import compile_program
from hetskills_runtime.program.executor import ProgramExecutor, _Rows
from hetskills_runtime.program.loader import load_program
from hetskills_runtime.program.report import build_report, report_table
from hetskills_runtime.record.mcap_recorder import McapRecorder
from hetskills_runtime.record.replay import read_recording

# Every failure here is a real one of the executor: "align: world" leaves the clip at the origin, 2.2 m
# from the spawn, so the tracker is off its reference on the first step; a timeout predicate fails by definition.
POLICIES = """\
name: policies
units:
  - name: lost
    skill: tracking
    initialization: {spawn: {pose: {clip: still, time: 0.0}, position: [1.0, 2.0]}}
    condition: {clip: still, align: world}
    terminate: {kind: duration, seconds: 0.3}
    on_failure: {retry: 2}
  - name: stand
    skill: tracking
    initialization: {spawn: {pose: {clip: still, time: 0.0}}}
    condition: {clip: still}
    terminate: {kind: duration, seconds: 0.2}
  - name: late
    skill: tracking
    condition: {clip: still}
    terminate: {kind: timeout, seconds: 0.1}
    on_failure: skip
  - name: stop
    skill: tracking
    condition: {clip: still}
    terminate: {kind: timeout, seconds: 0.1}
    on_failure: abort
  - name: never
    skill: tracking
    condition: {clip: still}
    terminate: {kind: duration, seconds: 0.1}
"""

TWO = """\
name: two_units
scene:
  objects:
    - {kind: box, name: box1, position: [1.5, 0.0, 0.15]}
    - {kind: strike_target, name: target, position: [0.0, 1.5, 0.0]}
units:
  - name: stand
    skill: tracking
    initialization: {spawn: {pose: {clip: still, time: 0.0}}}
    condition: {clip: still}
    terminate: {kind: duration, seconds: 0.2}
  - name: again
    skill: tracking
    condition: {clip: still}
    terminate: {kind: schedule_complete}
"""


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    root = tmp_path_factory.mktemp("report")
    write_standing_library(root / "lib", ["still"], frames=10)
    skills = export_untrained_tracking(root / "skills", seed=0)
    for name, text in (("policies", POLICIES), ("two", TWO)):
        (root / f"{name}.yaml").write_text(text)
    return root, skills


def plan_of(setup, name):
    root, skills = setup
    return compile_program(load_program(root / f"{name}.yaml"), skills_root=skills, library_dir=root / "lib")


def test_failure_policies_on_real_failures_and_the_report(setup):
    plan = plan_of(setup, "policies")
    k = 2
    outcomes = ProgramExecutor(plan, episodes=k, seed=1, max_unit_seconds=2.0).run()
    by = {(o.index, o.episode): o for o in outcomes}
    for e in range(k):
        lost = by[0, e]  # retried twice from its spawn, failed every time, then the episode went on
        assert lost.attempts == 3 and not lost.success and lost.policy == "retried, then went on"
        assert [a["ended_by"] for a in lost.attempt_log] == ["off reference (mean body error > 0.5 m)"] * 3
        assert [a["attempt"] for a in lost.attempt_log] == [1, 2, 3]
        assert lost.attempt_log[1]["started_s"] > lost.attempt_log[0]["started_s"]
        assert by[1, e].success and by[1, e].policy == ""
        assert by[2, e].ended_by == "timeout" and by[2, e].policy == "skipped"
        assert by[2, e].seconds == pytest.approx(0.1, abs=0.04)
        assert by[3, e].ended_by == "timeout" and by[3, e].policy == "aborted"
        assert by[4, e].attempts == 0 and by[4, e].ended_by == "not run (aborted earlier)" and by[4, e].policy == "not run"

    report = build_report(plan.program, outcomes, k, seed=1)
    units = {u["name"]: u for u in report["units"]}
    assert units["lost"]["success_rate"] == 0 and units["lost"]["attempts"] == 3 * k
    assert units["lost"]["failures"] == {"off reference (mean body error > 0.5 m)": k}
    assert units["lost"]["on_failure"] == {"retry": 2} and units["lost"]["policy"] == {"retried, then went on": k}
    assert units["stand"]["success_rate"] == 1 and units["stand"]["mean_seconds"] == pytest.approx(0.2, abs=0.04)
    assert units["late"]["failures"] == {"timeout": k} and units["late"]["policy"] == {"skipped": k}
    assert units["stop"]["policy"] == {"aborted": k}
    assert units["never"]["ran"] == 0 and units["never"]["mean_seconds"] is None
    assert units["never"]["failures"] == {"not run (aborted earlier)": k}
    assert report["completed_all"] == 0
    hand = {(h["from"], h["to"]): h for h in report["handoffs"]}
    assert hand["lost", "stand"]["episodes"] == 0 and hand["lost", "stand"]["rate"] is None  # no successful unit before
    assert hand["stand", "late"]["from_previous"] and hand["stand", "late"]["episodes"] == k
    assert hand["stand", "late"]["failed_within_window"] == k and hand["stand", "late"]["kinds"] == {"timeout": k}
    assert hand["late", "stop"]["episodes"] == 0
    units_table, hand_table = report_table(report)
    assert units_table.row_count == 5 and hand_table.row_count == 4
    json.dumps(report)  # results.json


def test_a_retry_of_a_from_previous_unit_starts_where_its_first_attempt_did(setup):
    plan = plan_of(setup, "two")
    unit = plan.program.units[1].model_copy(update={"terminate": plan.program.units[0].terminate.model_copy(), "on_failure": "skip"})
    ex = ProgramExecutor(plan, episodes=2, seed=3, max_unit_seconds=1.0, end_on_fall=False)
    ex._run_unit(0, plan.program.units[0], torch.arange(2))
    ids = torch.arange(2)
    ex._run_unit(1, unit, ids, keep_start=True)
    start = ex._start_state
    moved = ex.sim.readout().body_pos[:, 0].clone()
    kept_hinges = start[0].hinge_pos.clone()
    ex._initialize(unit, ids, (start[0], start[1]))
    back = ex.sim.readout()
    assert torch.allclose(back.body_pos[:, 0], start[0].root_pos, atol=1e-5)
    assert not torch.allclose(moved, start[0].root_pos, atol=1e-5)  # the unit had moved the character meanwhile
    # Fresh joint noise on the start's angles (a deterministic skill would repeat its failure), the start itself kept.
    from hetskills_runtime.program.executor import RETRY_JOINT_NOISE

    offset = back.hinge_pos - kept_hinges
    assert torch.equal(start[0].hinge_pos, kept_hinges)
    assert 0.5 * RETRY_JOINT_NOISE < float(offset.std()) < 1.5 * RETRY_JOINT_NOISE and float(offset.abs().max()) < 6 * RETRY_JOINT_NOISE
    ex._initialize(unit, ids, (start[0], start[1]))
    assert not torch.allclose(ex.sim.readout().hinge_pos, back.hinge_pos, atol=1e-4)  # each retry its own draw


def test_an_episode_outside_the_attempt_waits_paused(setup):
    plan = plan_of(setup, "two")
    ex = ProgramExecutor(plan, episodes=2, seed=3, max_unit_seconds=1.0, end_on_fall=False)
    ex._run_unit(0, plan.program.units[0], torch.arange(2))  # both episodes, then episode 1 alone goes on (as a retry's attempt)
    before = ex.sim.readout()
    pose, joints, target = before.body_pos[0].clone(), before.hinge_pos[0].clone(), ex.prev_action[0].clone()
    other = before.body_pos[1].clone()
    ex._run_unit(1, plan.program.units[1], torch.tensor([1]))
    after = ex.sim.readout()
    assert torch.allclose(after.body_pos[0], pose, atol=1e-6) and torch.allclose(after.hinge_pos[0], joints, atol=1e-6)
    assert torch.equal(ex.prev_action[0], target)  # its history too: the next unit starts where its own ended
    assert not torch.allclose(after.body_pos[1], other, atol=1e-4)  # the one in the attempt moved


def test_layout_jitter_is_per_episode_seeded_and_read_live(setup):
    from skill_library.strike.skill import StrikeSkill

    plan = plan_of(setup, "two")
    scene_pos = torch.tensor([[1.5, 0.0, 0.15], [0.0, 1.5, 0.0]])

    def start(seed, jitter):
        ex = ProgramExecutor(plan, episodes=4, seed=seed, jitter=jitter, jitter_yaw=5.0)
        ex._initialize(plan.program.units[0], torch.arange(4))
        return ex, ex.sim.readout()

    ex, r = start(7, 0.1)
    offsets = r.object_pos[:, :, :2] - scene_pos[:, :2]
    assert offsets.abs().max() <= 0.1 + 1e-4 and offsets.abs().max() > 0.01
    assert (offsets[0] - offsets[1]).abs().max() > 1e-3  # each episode its own layout
    assert torch.allclose(r.object_pos[:, :, 2], scene_pos[:, 2].expand(4, 2), atol=1e-4)  # horizontal only
    assert torch.allclose(offsets, ex.object_offset, atol=1e-4)
    assert torch.allclose(r.body_pos[:, 0, :2], ex.spawn_offset, atol=1e-4)  # the clip frame's root is at the origin
    assert ex.spawn_yaw.abs().max() <= 0.0873 + 1e-6 and ex.layout[1]["objects"]["box1"]["offset"] == pytest.approx(ex.object_offset[1, 0].tolist(), abs=1e-5)
    # A unit that targets an object reads the jittered pose of its episode (the strike skill's target, live)
    target, _ = StrikeSkill._target(_Rows(r, torch.arange(4)), SimpleNamespace(index=1, scene_pos=None, scene_rot=None))
    assert torch.allclose(target, r.object_pos[:, 1])
    _, again = start(7, 0.1)
    assert torch.equal(again.object_pos, r.object_pos) and torch.equal(again.body_pos, r.body_pos)
    _, other = start(8, 0.1)
    assert not torch.allclose(other.object_pos, r.object_pos)
    _, none = start(7, 0.0)
    assert torch.allclose(none.object_pos, scene_pos.expand(4, 2, 3), atol=1e-5)
    with pytest.raises(ValueError, match="jitter"):
        ProgramExecutor(plan, episodes=1, jitter=-0.1)


def test_the_same_seed_writes_a_byte_identical_recording(setup, tmp_path):
    plan = plan_of(setup, "two")
    paths = []
    for i in range(2):
        path = tmp_path / f"run{i}.mcap"
        with McapRecorder(path, scene=plan.program.scene, num_envs=2) as rec:
            ProgramExecutor(plan, episodes=2, seed=4, recorder=rec, jitter=0.05, max_unit_seconds=1.0).run()
        paths.append(path)
    assert paths[0].read_bytes() == paths[1].read_bytes()
    assert read_recording(paths[0]).message_counts["/humanoid/qpos"] > 0


def test_exec_writes_the_report_and_a_grid_video(setup, tmp_path):
    root, skills = setup
    out = tmp_path / "out"
    result = CliRunner().invoke(app, ["exec", str(root / "two.yaml"), "--episodes", "3", "--seed", "2", "--jitter", "0.05",
                                      "--video", "--out", str(out), "--skills", str(skills), "--library", str(root / "lib"),
                                      "--max-unit-seconds", "1"])
    assert result.exit_code == 0, result.output
    report = json.loads((out / "results.json").read_text())
    assert report["episodes"] == 3 and report["jitter_m"] == 0.05 and len(report["units"]) == 2
    assert len(report["handoffs"]) == 1 and report["handoffs"][0]["window_s"] == 2.0
    assert [len(e["units"]) for e in report["episodes_detail"]] == [2, 2, 2] and "layout" in report["episodes_detail"][0]
    assert "completed every unit" in result.output and "handoffs" in result.output
    import imageio.v3 as iio

    frames = iio.imread(out / "run.mp4")
    rec = read_recording(out / "run.mcap")
    assert frames.shape[0] == rec.qpos[0].num_frames
    assert frames.shape[1:3] == (2 * 240, 2 * 320)  # 3 tiles on a 2 x 2 grid of 320 x 240


def test_exec_called_as_a_function_as_the_demo_does(setup, tmp_path):
    from hetskills_runtime.cli.programs import exec_program

    root, skills = setup
    exec_program(program_file=root / "two.yaml", out=tmp_path / "out", episodes=1, seed=0, video=False, backend="mujoco",
                 max_unit_seconds=1.0, skills=skills, library=root / "lib")
    report = json.loads((tmp_path / "out" / "results.json").read_text())
    assert report["jitter_m"] == 0.0 and report["episodes"] == 1
