"""`hetskills eval vr|inbetween` and `hetskills vr|inbetween` on tiny untrained skills and a standing library."""

import json

import numpy as np
import pytest
from test_inbetweening import inbetween_registered  # noqa: F401  (fixture)
from test_vr_tracking import vr_registered  # noqa: F401  (fixture)
from typer.testing import CliRunner

from hetskills_runtime.cli import app

runner = CliRunner()


def _invoke(args):
    result = runner.invoke(app, args, env={"COLUMNS": "200"})
    assert result.exit_code == 0, result.output
    return result.output


def test_eval_vr_prints_the_table_and_records_it_in_the_manifest(vr_registered, tmp_path):  # noqa: F811
    out = _invoke(["eval", "vr", "--split", "train", "--skills", str(vr_registered), "--library", str(tmp_path / "lib"),
                   "--json", str(tmp_path / "vr.json"), "--record"])
    assert "VR tracking: success" in out and "/1 clips, head and hands within 0.5 m" in out
    rows = json.loads((tmp_path / "vr.json").read_text())
    assert [c["clip_id"] for c in rows["clips"]] == ["still"]
    metrics = json.loads((vr_registered / "vr_tracking.json").read_text())["metrics"]["train"]
    assert metrics["clips"] == 1 and metrics["successes"] == int(rows["clips"][0]["success"]) and "machine" in metrics
    bad = runner.invoke(app, ["eval", "vr", "--split", "val", "--skills", str(vr_registered), "--library", str(tmp_path / "lib")])
    assert bad.exit_code == 2 and "--split must be train or test, got 'val'" in bad.output


def test_vr_renders_a_clip_with_its_three_targets(vr_registered, tmp_path):  # noqa: F811
    from skill_library.vr_tracking.eval import follow_clip, policy_from_skills
    from hetskills_runtime.motion.library import MotionLibrary

    lib = MotionLibrary(tmp_path / "lib")
    run = follow_clip(policy_from_skills(vr_registered), lib, "still")
    frames = len(run["tracked_error"])
    assert frames == 15 and run["sim_qpos"].shape == run["ref_qpos"].shape == (frames, 76) and run["targets"].shape == (frames, 3, 3)
    # The targets are the reference's head and hands: the head well above the hands of a standing T-pose.
    assert (run["targets"][:, 0, 2] > run["targets"][:, 1:, 2].max(axis=1)).all()
    out = _invoke(["vr", "still", "--out", str(tmp_path / "vr.mp4"), "--skills", str(vr_registered), "--library", str(tmp_path / "lib"),
                   "--width", "160", "--height", "120"])
    assert (tmp_path / "vr.mp4").stat().st_size > 1000 and "15 frames" in out and "head and hands" in out
    missing = runner.invoke(app, ["vr", "nope", "--out", str(tmp_path / "x.mp4"), "--skills", str(vr_registered),
                                  "--library", str(tmp_path / "lib")])
    assert missing.exit_code == 2 and "nope" in missing.output and not (tmp_path / "x.mp4").exists()


def test_inbetween_evaluates_and_renders_the_keyframes(inbetween_registered, tmp_path):  # noqa: F811
    from skill_library.inbetweening.eval import play_clip, policy_from_skills
    from hetskills_runtime.motion.library import MotionLibrary

    out = _invoke(["eval", "inbetween", "--split", "train", "--skills", str(inbetween_registered), "--library", str(tmp_path / "lib")])
    assert "in-betweening: success" in out
    run = play_clip(policy_from_skills(inbetween_registered), MotionLibrary(tmp_path / "lib"), "still", interval=5)
    reached = np.isfinite(run["keyframe_error"])
    assert run["sim_qpos"].shape == run["key_qpos"].shape == (15, 76)
    assert np.flatnonzero(reached).tolist() == [4, 9, 14]  # a keyframe every 5 steps, the last at the clip's end
    assert run["seconds_left"][reached] == pytest.approx(0.0, abs=1e-6) and run["seconds_left"][0] == pytest.approx(4 / 30, abs=1e-4)
    out = _invoke(["inbetween", "still", "--out", str(tmp_path / "ib.mp4"), "--interval", "0.2", "--skills", str(inbetween_registered),
                   "--library", str(tmp_path / "lib"), "--width", "160", "--height", "120"])
    assert (tmp_path / "ib.mp4").stat().st_size > 1000 and "3 keyframes" in out
