"""`hetskills data build/check/list/render` on a small source folder made from shared/data."""

import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from hetskills_runtime.cli import app

DATA = Path(__file__).resolve().parents[2] / "shared" / "data"
pytestmark = pytest.mark.skipif(not (DATA / "bandai-namco-1").is_dir(), reason="shared/data not present")
runner = CliRunner()


@pytest.fixture(scope="module")
def source(tmp_path_factory):
    """Two Bandai Namco clips, one DeepMimic clip and a truncated BVH, linked from shared/data."""
    root = tmp_path_factory.mktemp("source")
    bn = root / "bandai-namco-1"
    (bn / "data").mkdir(parents=True)
    (bn / "cfg").symlink_to(DATA / "bandai-namco-1" / "cfg")
    for stem in ("dataset-1_bow_normal_001", "dataset-1_walk_normal_002"):
        for ext in (".bvh", ".json"):
            (bn / "data" / f"{stem}{ext}").symlink_to(DATA / "bandai-namco-1" / "data" / f"{stem}{ext}")
    text = (DATA / "bandai-namco-1" / "data" / "dataset-1_walk_normal_002.bvh").read_text()
    (bn / "data" / "dataset-1_walk_sad_009.bvh").write_text(text[: len(text) // 2])
    dm = root / "deepmimic"
    (dm / "motions").mkdir(parents=True)
    (dm / "characters").symlink_to(DATA / "deepmimic" / "characters")
    (dm / "motions" / "humanoid3d_jump.txt").symlink_to(DATA / "deepmimic" / "motions" / "humanoid3d_jump.txt")
    return root


@pytest.fixture(scope="module")
def built(source, tmp_path_factory):
    library = tmp_path_factory.mktemp("library")
    result = runner.invoke(app, ["data", "build", "--source", str(source), "--library", str(library), "--workers", "1"])
    return library, result


def test_build_imports_good_files_and_names_the_bad_one(built):
    library, result = built
    assert result.exit_code == 1, result.output
    assert "3 clips" in result.output and "skipped 1" in result.output
    assert "dataset-1_walk_sad_009.bvh:" in result.output and "truncated" in result.output
    manifest = json.loads((library / "manifest.json").read_text())
    ids = [c["id"] for c in manifest["clips"]]
    assert ids == ["bn1_bow_normal_001", "bn1_walk_normal_002", "dm_jump"]
    bow = manifest["clips"][0]
    assert bow["dataset"] == "bandai-namco-1" and bow["tags"]["content"] == "bow" and bow["fps"] == 30.0
    assert len(bow["captions"]) >= 3 and all("bow" in c for c in bow["captions"])
    assert manifest["skipped"][0]["source"].endswith("dataset-1_walk_sad_009.bvh")
    for clip in manifest["clips"]:
        assert (library / clip["file"]).is_file()


def test_second_build_reuses_and_keep_going_exits_zero(built, source):
    library, _ = built
    before = (library / "clips" / "dm_jump.npz").stat().st_mtime_ns
    result = runner.invoke(app, ["data", "build", "--source", str(source), "--library", str(library), "--keep-going"])
    assert result.exit_code == 0, result.output
    assert "built 0, reused 3" in result.output
    assert (library / "clips" / "dm_jump.npz").stat().st_mtime_ns == before


def test_check_reports_each_dataset(built):
    library, _ = built
    result = runner.invoke(app, ["data", "check", "--library", str(library)], env={"COLUMNS": "200"})
    assert result.exit_code == 0, result.output
    assert "bandai-namco-1" in result.output and "deepmimic" in result.output and "ok" in result.output
    assert "heel lift mean" in result.output


def test_render_writes_an_mp4_and_unknown_ids_fail_cleanly(built, tmp_path):
    library, _ = built
    out = tmp_path / "jump.mp4"
    result = runner.invoke(app, ["data", "render", "dm_jump", "--out", str(out), "--library", str(library), "--compare", "--width", "160", "--height", "120"])
    assert result.exit_code == 0, result.output
    assert out.stat().st_size > 1000
    result = runner.invoke(app, ["data", "render", "dm_nope", "--out", str(out), "--library", str(library)])
    assert result.exit_code == 2
    assert "unknown clip id 'dm_nope'" in result.output and "Traceback" not in result.output


def test_missing_library_is_one_clear_line(tmp_path):
    result = runner.invoke(app, ["data", "check", "--library", str(tmp_path / "none")])
    assert result.exit_code == 2
    assert "no motion library here" in result.output
