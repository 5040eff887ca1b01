"""The stage-1 selection rule: both train targets first, then tracked clips, then MPJPE."""

import json

import pytest

from training.select_tracking import beats, load_candidate, main, rank


def _eval_json(tmp_path, name, tracked, clips=455, mpjpe=44.0, split="train", steps=2):
    path = tmp_path / f"{name}.json"
    rows = [{"clip_id": f"c{i}", "success": i < tracked} for i in range(clips)]
    path.write_text(json.dumps({"split": split, "steps": steps, "clips": rows, "mpjpe_success_mm": mpjpe}))
    return path


def test_meeting_both_train_targets_outranks_more_clips(tmp_path):
    export = load_candidate(_eval_json(tmp_path, "export", 443, mpjpe=46.6))  # 97.4%, misses 45 mm
    met = load_candidate(_eval_json(tmp_path, "met", 442, mpjpe=43.8))  # 97.1%, 43.8 mm
    short = load_candidate(_eval_json(tmp_path, "short", 441, mpjpe=43.2))  # 96.9%: one clip below 97%
    assert rank([short, export, met]) == [met, export, short]
    assert beats(met, export) and not beats(export, met) and not beats(short, export)


def test_ties_in_clips_go_to_the_lower_mpjpe_and_equal_keys_do_not_replace(tmp_path):
    a = load_candidate(_eval_json(tmp_path, "a", 442, mpjpe=44.1))
    b = load_candidate(_eval_json(tmp_path, "b", 442, mpjpe=43.8))
    assert rank([a, b]) == [b, a]
    assert not beats(load_candidate(_eval_json(tmp_path, "b2", 442, mpjpe=43.8)), b)


def test_no_tracked_clip_ranks_last(tmp_path):
    none = load_candidate(_eval_json(tmp_path, "none", 0, mpjpe=None))
    one = load_candidate(_eval_json(tmp_path, "one", 1, mpjpe=300.0))
    assert rank([none, one]) == [one, none]


def test_a_test_split_eval_is_rejected_with_its_file(tmp_path):
    path = _eval_json(tmp_path, "test2", 86, clips=90, split="test")
    with pytest.raises(ValueError, match=r"test2\.json: the rule ranks train 2-step evaluations, this one is test 2-step"):
        load_candidate(path)


def test_a_missing_field_is_named(tmp_path):
    path = tmp_path / "bad.json"
    path.write_text(json.dumps({"split": "train", "steps": 2, "clips": []}))
    with pytest.raises(ValueError, match=r"bad\.json: field 'mpjpe_success_mm' missing"):
        load_candidate(path)


def test_cli_prints_the_pick_and_whether_it_replaces_the_export(tmp_path, capsys):
    export = _eval_json(tmp_path, "export", 443, mpjpe=46.6)
    cands = [_eval_json(tmp_path, "c1", 441, mpjpe=43.3), _eval_json(tmp_path, "c2", 442, mpjpe=43.8)]
    assert main([str(p) for p in cands] + ["--against", str(export)]) == 0
    out = capsys.readouterr().out
    assert out.splitlines()[0].startswith("442/455 tracked, 43.80 mm, targets met")
    assert f"pick: {cands[1]} (replaces the committed export)" in out
    assert main([str(tmp_path / "missing.json")]) == 2
    assert "missing.json: not a readable eval JSON" in capsys.readouterr().err
