"""The clips a DAgger stage distils on: data.teacher_tracked keeps those its teacher's tracking evaluation passed."""

import json

import pytest
from program_fixtures import write_standing_library

from hetskills_runtime.motion.library import Manifest
from training.stages.teacher_data import DistilledData, distilled_library, tracked_clip_ids


def test_the_filter_keeps_the_clips_the_teacher_tracked_and_names_a_stale_file(tmp_path):
    results = tmp_path / "teacher_train.json"
    results.write_text(json.dumps({"clips": [{"clip_id": "walk", "success": True}, {"clip_id": "fall", "success": False},
                                             {"clip_id": "sit", "success": True}]}))
    assert tracked_clip_ids(["walk", "fall", "sit"], results) == ["walk", "sit"]
    with pytest.raises(ValueError, match=r"teacher_train.json has no result for 1 of the 2 clips \(e.g. dance\)"):
        tracked_clip_ids(["walk", "dance"], results)
    with pytest.raises(ValueError, match="tracked none of the 1 clips"):
        tracked_clip_ids(["fall"], results)
    (tmp_path / "broken.json").write_text("{")
    with pytest.raises(ValueError, match="broken.json is not a readable tracking evaluation"):
        tracked_clip_ids(["walk"], tmp_path / "broken.json")


def test_a_distilled_library_is_the_split_less_excluded_content_less_what_the_teacher_fails(tmp_path):
    folder = write_standing_library(tmp_path / "lib", ["walk", "fall", "sit", "lie", "held_out"], frames=31)
    manifest = Manifest.read(folder)
    for entry in manifest.clips:
        entry.split = "test" if entry.id == "held_out" else "train"
        entry.tags = {"content": "lie_down" if entry.id == "lie" else entry.id}
    manifest.write(folder)
    results = tmp_path / "teacher_train.json"
    results.write_text(json.dumps({"clips": [{"clip_id": c, "success": c != "fall"} for c in ("walk", "fall", "sit", "lie")]}))

    every = distilled_library(DistilledData(library=str(folder), exclude_content=["lie_down"]), contact_window=7)
    assert [e.id for e in every.entries] == ["walk", "fall", "sit"]
    tracked = distilled_library(DistilledData(library=str(folder), exclude_content=["lie_down"], teacher_tracked=str(results)), 7)
    assert [e.id for e in tracked.entries] == ["walk", "sit"]


def test_the_vr_and_inbetweening_cpu_configs_distil_on_what_the_teacher_tracks():
    from pathlib import Path

    from training.stages.inbetweening import load_inbetween_config
    from training.stages.vr_tracking import load_vr_config

    root = Path(__file__).resolve().parents[1]
    for cfg in (load_vr_config(root / "training/configs/vr_cpu.yaml"), load_inbetween_config(root / "training/configs/inbetween_cpu.yaml")):
        assert cfg.data.teacher_tracked == "docs/results/broad/shipped_train_2step.json"
        assert (root / cfg.data.teacher_tracked).is_file()
