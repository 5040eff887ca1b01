"""The handoff evaluation: pairs drawn reproducibly, second units scored only after a successful first."""

import json

import pytest
from program_fixtures import export_untrained_tracking, write_standing_library

from training.eval_handoffs import draw_pairs, main, run_handoff, successful_clips, totals


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    root = tmp_path_factory.mktemp("handoffs")
    return write_standing_library(root / "lib", ["still_a", "still_b"], frames=10), export_untrained_tracking(root / "skills")


def test_pairs_are_reproducible_and_never_a_clip_with_itself():
    clips = [f"c{i}" for i in range(6)]
    pairs = draw_pairs(clips, 20, seed=3)
    assert pairs == draw_pairs(clips, 20, seed=3) and pairs != draw_pairs(clips, 20, seed=4)
    assert all(a != b for a, b in pairs)
    with pytest.raises(ValueError, match="at least 2 clips"):
        draw_pairs(["only"], 1, seed=0)


def test_clips_from_an_eval_json(tmp_path):
    path = tmp_path / "eval.json"
    path.write_text(json.dumps({"clips": [{"clip_id": "a", "success": True}, {"clip_id": "b", "success": False}]}))
    assert successful_clips(path) == ["a"]
    path.write_text("{}")
    with pytest.raises(ValueError, match="'clips' list"):
        successful_clips(path)


def test_second_unit_scored_after_a_successful_first(setup):
    library, skills = setup
    result = run_handoff("still_a", "still_b", 0.2, episodes=2, seed=0, library_dir=library, skills_root=skills)
    assert (result.first, result.second, result.blend_in) == ("still_a", "still_b", 0.2)
    assert 0 <= result.succeeded <= result.eligible <= 2 and len(result.seconds) == result.eligible
    assert totals([result, result]) == {0.2: (2 * result.succeeded, 2 * result.eligible)}
    with pytest.raises(ValueError, match="blend_in must be >= 0"):
        run_handoff("still_a", "still_b", -1.0, episodes=1, seed=0, library_dir=library, skills_root=skills)


def test_command_line_writes_every_pair_and_blend(setup, tmp_path, capsys):
    library, skills = setup
    out = tmp_path / "h.json"
    main(["--pairs", "2", "--blend", "0", "0.3", "--episodes", "1", "--library", str(library), "--skills", str(skills), "--json", str(out)])
    data = json.loads(out.read_text())
    assert [(r["blend_in"]) for r in data["results"]] == [0.0, 0.3, 0.0, 0.3]
    assert "blend_in 0.3 s: second unit succeeded" in capsys.readouterr().out
