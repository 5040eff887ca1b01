"""Judging a unit's motion: the executor hands a skill's ``judge`` hook the attempt's body positions, the
verdicts land in results.json and the table; the text-to-motion judge ranks the prompt among 32 captions."""

import json
from pathlib import Path

import pytest
import torch
from program_fixtures import export_untrained_t2m, export_untrained_tracking, write_standing_library

from hetskills_runtime import skills
from hetskills_runtime.program.compile import compile_program
from hetskills_runtime.program.executor import ProgramExecutor
from hetskills_runtime.program.loader import load_program
from hetskills_runtime.program.report import build_report, report_table
from hetskills_runtime.record.mcap_recorder import McapRecorder
from hetskills_runtime.skills import Skill

ROOT = Path(__file__).resolve().parents[1]
LIBRARY = ROOT / ".cache" / "library"

PROGRAM = """\
name: two_stands
units:
  - name: stand
    skill: tracking
    initialization: {spawn: {pose: {clip: still, time: 0.0}}}
    condition: {clip: still}
    terminate: {kind: duration, seconds: 0.3}
  - name: again
    skill: tracking
    condition: {clip: still}
    terminate: {kind: duration, seconds: 0.2}
"""


@pytest.fixture(scope="module")
def plan(tmp_path_factory):
    root = tmp_path_factory.mktemp("judging")
    write_standing_library(root / "lib", ["still"], frames=31)
    skills_dir = export_untrained_tracking(root / "skills", seed=0)
    (root / "p.yaml").write_text(PROGRAM)
    return compile_program(load_program(root / "p.yaml"), skills_root=skills_dir, library_dir=root / "lib")


def run(plan, tmp_path, name):
    with McapRecorder(tmp_path / f"{name}.mcap", num_envs=2) as rec:
        ex = ProgramExecutor(plan, episodes=2, seed=1, recorder=rec, max_unit_seconds=2.0, end_on_fall=False)
        outcomes = ex.run()
    return ex, outcomes, build_report(plan.program, outcomes, 2, seed=1)


def test_the_executor_hands_the_hook_each_attempts_positions_and_reports_its_verdicts(plan, tmp_path, monkeypatch):
    _, _, plain = run(plan, tmp_path, "plain")
    calls = []

    def judge(self, unit, body_pos, dt, lengths):
        calls.append((unit.name, body_pos.clone(), dt, lengths.clone()))
        return [{"score": float(k), "tag": "fake"} for k in range(body_pos.shape[1])]

    tracking = type(skills.get("tracking"))
    monkeypatch.setattr(tracking, "judge", judge)
    ex, outcomes, report = run(plan, tmp_path, "judged")
    assert [c[0] for c in calls] == ["stand", "again"]
    for (name, body_pos, dt, lengths), want in zip(calls, (0.3, 0.2)):
        steps = [o.seconds for o in outcomes if o.name == name]
        assert body_pos.shape == (round(want / dt), 2, 24, 3) and dt == ex.dt
        assert [round(s / dt) for s in steps] == [body_pos.shape[0]] * 2 and lengths.tolist() == [body_pos.shape[0]] * 2
    torch.testing.assert_close(calls[-1][1][-1], ex.sim.readout().body_pos)  # the last row: the state after the last step
    assert ex.positions_kept == sum(c[1].shape[0] for c in calls)
    assert outcomes[0].judged == {"score": 0.0, "tag": "fake"} and outcomes[0].attempt_log[0]["judged"] == outcomes[0].judged
    report = json.loads(json.dumps(report))  # as results.json holds it
    assert [u["judged"] for u in report["units"]] == [{"episodes": 2, "score": 0.5, "tag": "fake"}] * 2
    assert report["episodes_detail"][1]["units"][0]["judged"] == {"score": 1.0, "tag": "fake"}
    # the verdicts add to the report and change nothing else, the recording included
    strip = lambda r: json.dumps({**r, "units": [{**u, "judged": None} for u in r["units"]],  # noqa: E731
                                  "episodes_detail": [{**e, "units": [{**u, "judged": None, "attempt_log": [
                                      {k: v for k, v in a.items() if k != "judged"} for a in u["attempt_log"]]}
                                      for u in e["units"]]} for e in r["episodes_detail"]]})
    assert strip(report) == json.dumps(plain)
    assert (tmp_path / "judged.mcap").read_bytes() == (tmp_path / "plain.mcap").read_bytes()
    units, _ = report_table(report)
    assert [c.header for c in units.columns][-1] == "on failure"  # no text ranks: no text column


def test_a_skill_without_the_hook_keeps_no_positions(plan, tmp_path):
    assert type(skills.get("tracking")).judge is Skill.judge
    ex, outcomes, report = run(plan, tmp_path, "plain")
    assert ex.positions_kept == 0
    assert all(o.judged is None for o in outcomes) and all(u["judged"] is None for u in report["units"])
    assert all("judged" not in a for o in outcomes for a in o.attempt_log)


def test_text_to_motion_units_get_a_text_match_in_results_and_the_table(tmp_path):
    folder = export_untrained_t2m(tmp_path / "skills", seed=0)
    (tmp_path / "p.yaml").write_text(
        "name: t2m\nunits:\n"
        "  - {name: wave, skill: text_to_motion, condition: {arm_prompt: a person waves both hands, body_prompt: a person stands still},"
        " terminate: {kind: duration, seconds: 1.2}}\n"
        "  - {name: blink, skill: text_to_motion, condition: {prompt: a person jumps}, terminate: {kind: duration, seconds: 0.2}}\n")
    plan = compile_program(load_program(tmp_path / "p.yaml"), skills_root=folder)
    outcomes = ProgramExecutor(plan, episodes=2, end_on_fall=False).run()
    report = json.loads(json.dumps(build_report(plan.program, outcomes, 2)))
    wave, blink = (u["judged"] for u in report["units"])
    assert wave["text_candidates"] == 32 and wave["text_prompt"] == "a person stands still" and wave["text_scored"] == 1
    assert 1 <= wave["text_rank"] <= 32 and wave["text_r1"] <= wave["text_r5"]
    assert blink == {"episodes": 2, "text_prompt": "a person jumps", "text_scored": 0, "text_unscored": "under 1 s of motion"}
    units, _ = report_table(report)
    assert [c.header for c in units.columns][-1] == "text match R@1 / R@5"
    cells = list(units.columns[-1].cells)
    assert cells[0] == f"{wave['text_r1']:.0%} / {wave['text_r5']:.0%}, rank {wave['text_rank']:.1f}/32"
    assert cells[1] == "not scored (too short)"


def test_the_text_judge_says_nothing_without_an_evaluator(tmp_path):
    from skill_library.text_to_motion.text_match import TextMatchJudge

    skill = skills.get("text_to_motion")
    unit = load_program_text(tmp_path, "a person punches forward").units[0]
    before = getattr(skill, "_text_match", None)
    skill._text_match = TextMatchJudge(tmp_path / "empty")
    try:
        assert skill.judge(unit, torch.zeros(40, 2, 24, 3), 1 / 30, torch.tensor([40, 40])) is None
        assert "no retrieval evaluator" in skill._text_match.missing
    finally:
        skill._text_match = before


def load_program_text(tmp_path, prompt):
    (tmp_path / "one.yaml").write_text(f"name: one\nunits:\n  - {{skill: text_to_motion, condition: {{prompt: {prompt}}}, "
                                       "terminate: {kind: duration, seconds: 2}}\n")
    return load_program(tmp_path / "one.yaml")


@pytest.mark.skipif(not (LIBRARY / "manifest.json").is_file(), reason="no motion library at .cache/library")
def test_the_text_judge_ranks_a_ground_truth_clips_caption_first_and_a_wrong_one_low(tmp_path):
    from hetskills_runtime.motion.library import Manifest, MotionLibrary

    ids = {"bn1_punch_normal_001", "dm_cartwheel"}
    if not ids <= {e.id for e in Manifest.read(LIBRARY).clips}:
        pytest.skip("the library lacks the punch and cartwheel clips")
    library = MotionLibrary(LIBRARY, clip_ids=sorted(ids))
    skill = skills.get("text_to_motion")
    index = {e.id: i for i, e in enumerate(library.entries)}
    for clip_id, right, wrong in [("dm_cartwheel", "a person does a cartwheel.", "a person walks forward"),
                                  ("bn1_punch_normal_001", "a person punches forward", "a person sits down")]:
        i = index[clip_id]
        clip = library.clips[i]
        frames = torch.arange(clip.num_frames)
        motion = library.state([i] * clip.num_frames, frames / clip.fps).body_pos[:, None].expand(-1, 2, -1, -1)
        lengths = torch.tensor([clip.num_frames, int(clip.fps * 0.5)])  # the second episode "fell" after 0.5 s
        good = skill.judge(load_program_text(tmp_path, right).units[0], motion, 1 / clip.fps, lengths)
        bad = skill.judge(load_program_text(tmp_path, wrong).units[0], motion, 1 / clip.fps, lengths)
        assert good[0]["text_rank"] == 1 and good[0]["text_r1"] == 1.0 and good[0]["text_candidates"] == 32, (right, good)
        assert bad[0]["text_rank"] > 5 and bad[0]["text_r5"] == 0.0, (wrong, bad)
        assert good[1]["text_scored"] == 0 and "text_rank" not in good[1]
