"""The handoff evaluation: pairs drawn reproducibly, second units scored only after a successful first."""

import json

import numpy as np
import pytest

from hetskills_runtime.decoder import DecoderConfig, SharedDecoder
from hetskills_runtime.motion.clip import MotionClip
from hetskills_runtime.motion.library import ClipEntry, Manifest
from hetskills_runtime.sim.model import SimModel
from skill_library.registry import export_tracking
from skill_library.tracking import TrackingEncoder, TrackingEncoderConfig
from training.eval_handoffs import draw_pairs, main, run_handoff, successful_clips, totals


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    root = tmp_path_factory.mktemp("handoffs")
    (root / "lib" / "clips").mkdir(parents=True)
    n = 10
    rot = np.zeros((n, 24, 4), np.float32)
    rot[..., 0] = 1
    pos = np.zeros((n, 3), np.float32)
    pos[:, 2] = SimModel().standing_height
    entries = []
    for name in ("still_a", "still_b"):
        MotionClip(30.0, pos, rot, name).save(root / "lib" / "clips" / f"{name}.npz")
        entries.append(ClipEntry(id=name, file=f"clips/{name}.npz", source="t", dataset="t", duration=0.3, num_frames=n, fps=30.0))
    Manifest(clips=entries).write(root / "lib")
    skills = root / "skills"
    export_tracking(skills, TrackingEncoder(TrackingEncoderConfig(hidden=[32])), SharedDecoder(DecoderConfig(state_hidden=[32], controller_hidden=[32])), {"data": {}, "training": {}})
    return root / "lib", skills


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
