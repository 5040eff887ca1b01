"""`hetskills data build/check/list` on small synthetic sources: bad files, missing folders, up axes, lying clips."""

import json
import os
import shutil
import zipfile

import numpy as np
import pytest
from typer.testing import CliRunner

from bvh_fixtures import humanoid_bvh
from hetskills_runtime.character.skeleton import default_data_root
from hetskills_runtime.cli import app
from hetskills_runtime.motion import build
from hetskills_runtime.motion.build import BuildConfig, build_library
from hetskills_runtime.motion.presets import LAFAN1, load_joint_map
from hetskills_runtime.motion.retarget import JointMapError

pytestmark = pytest.mark.skipif(default_data_root() is None, reason="shared/data (the SMPL skeleton) not present")
runner = CliRunner()
WIDE = {"COLUMNS": "250"}


def damaged_npz(path):
    """An AMASS-like npz whose 'poses' member fails its CRC check when read."""
    np.savez(path, poses=np.zeros((20, 156)), trans=np.zeros((20, 3)), mocap_framerate=30.0)
    data = bytearray(path.read_bytes())
    data[400:420] = b"x" * 20
    path.write_bytes(bytes(data))


def invoke(*args):
    return runner.invoke(app, [str(a) for a in args], env=WIDE)


def manifest(library):
    return json.loads((library / "manifest.json").read_text())


@pytest.fixture(scope="module")
def source(tmp_path_factory):
    """An upright (Y up) BVH, the same skeleton written Z up, and a damaged AMASS npz."""
    root = tmp_path_factory.mktemp("source")
    (root / "upright.bvh").write_text(humanoid_bvh("y"))
    (root / "zup.bvh").write_text(humanoid_bvh("z"))
    damaged_npz(root / "broken.npz")
    return root


@pytest.fixture(scope="module")
def built(source, tmp_path_factory):
    library = tmp_path_factory.mktemp("library")
    return library, invoke("data", "build", "--source", source, "--library", library, "--workers", 1)


def test_a_damaged_file_is_skipped_by_name_and_the_rest_is_built(built):
    library, result = built
    assert result.exit_code == 1, result.output
    assert "built 2, reused 0, skipped 1" in result.output
    assert "broken.npz: " in result.output and "cannot read 'poses'" in result.output
    data = manifest(library)
    assert [c["id"] for c in data["clips"]] == ["src_upright", "src_zup"]
    assert [s["source"].rsplit("/", 1)[-1] for s in data["skipped"]] == ["broken.npz"]


def test_check_flags_the_z_up_bvh_imported_as_y_up(built):
    library, _ = built
    result = invoke("data", "check", "--library", library)
    assert result.exit_code == 0, result.output
    assert "warning: src_zup (other): the body lies along the floor in 100% of its frames (flagged over 80%)" in result.output
    assert "--up z" in result.output and "src_upright" not in result.output
    row = next(line for line in result.output.splitlines() if line.strip("│ ").startswith("other"))
    assert row.rstrip(" │").endswith("1")  # the per-dataset count of lying clips


def test_check_measures_records_built_before_lying_was_recorded(built, tmp_path):
    library, _ = built
    old = tmp_path / "old"
    shutil.copytree(library, old)
    for record in (old / "retarget").glob("*.npz"):
        with np.load(record) as rec:
            arrays = {k: rec[k] for k in rec.files if k != "lying_fraction"}
        np.savez(record, **arrays)
    result = invoke("data", "check", "--library", old)
    assert result.exit_code == 0, result.output
    assert "warning: src_zup (other): the body lies along the floor in 100%" in result.output
    assert "src_upright" not in result.output


def test_up_z_imports_the_z_up_bvh_upright(source, built, tmp_path):
    library = tmp_path / "library"
    shutil.copytree(built[0], library)  # src_zup was built Y up there: --up z must not reuse it
    result = invoke("data", "build", "--source", source, "--library", library, "--only", "src_zup", "--up", "z", "--workers", 1)
    assert result.exit_code == 0, result.output
    assert "built 1, reused 0" in result.output
    assert manifest(library)["clips"][0]["tags"]["up"] == "z"
    result = invoke("data", "check", "--library", library)
    assert result.exit_code == 0, result.output
    assert "warning" not in result.output
    result = invoke("data", "build", "--source", source, "--library", library, "--only", "src_zup", "--up", "z")
    assert result.exit_code == 0 and "built 0, reused 1" in result.output, result.output


def test_joint_map_up_key_sets_the_up_axis(tmp_path):
    src = tmp_path / "src"
    src.mkdir()
    (src / "drawing.bvh").write_text(humanoid_bvh("z", prefix="ad_"))  # no preset matches these names
    mapping = tmp_path / "drawing.yaml"
    mapping.write_text("up: z\n" + "".join(f"{body}: ad_{joint}\n" for body, joint in LAFAN1.pairs.items()))
    library = tmp_path / "library"
    result = invoke("data", "build", "--source", src, "--library", library, "--joint-map", mapping, "--workers", 1)
    assert result.exit_code == 0, result.output
    result = invoke("data", "check", "--library", library)
    assert result.exit_code == 0 and "warning" not in result.output, result.output
    result = invoke("data", "build", "--source", src, "--library", library, "--joint-map", mapping, "--up", "y")
    assert result.exit_code == 2
    assert f"--up y contradicts 'up: z' in {mapping}" in result.output and "Traceback" not in result.output


def test_load_joint_map_reads_up_and_keeps_the_other_keys_as_bodies(tmp_path):
    path = tmp_path / "map.yaml"
    path.write_text("up: Z\nPelvis: root\nHead: head\n")
    jmap = load_joint_map(path)
    assert jmap.up == "z" and jmap.pairs == {"Pelvis": "root", "Head": "head"}
    path.write_text("Pelvis: root\n")
    assert load_joint_map(path).up is None
    path.write_text("up: x\nPelvis: root\n")
    with pytest.raises(JointMapError, match=r"map.yaml: 'up: x' must be 'y' or 'z'"):
        load_joint_map(path)


def test_bad_up_values_fail_in_one_line(source, tmp_path):
    result = invoke("data", "build", "--source", source, "--library", tmp_path / "lib", "--up", "x")
    assert result.exit_code == 2
    assert "--up x: the up axis must be 'y' or 'z'" in result.output
    assert not (tmp_path / "lib").exists()


def test_missing_source_creates_nothing(tmp_path):
    library = tmp_path / "library"
    result = invoke("data", "build", "--source", tmp_path / "nope", "--library", library)
    assert result.exit_code == 2
    assert f"{tmp_path / 'nope'}: source data folder not found" in result.output and "Traceback" not in result.output
    assert not library.exists()
    with pytest.raises(FileNotFoundError, match="source data folder not found"):
        build_library(BuildConfig(tmp_path / "nope", library))
    assert not library.exists()


def test_list_rejects_an_unknown_split(built):
    library, _ = built
    result = invoke("data", "list", "--library", library, "--split", "bogus")
    assert result.exit_code == 2
    assert "--split bogus: unknown split; the splits are train, test" in result.output
    result = invoke("data", "list", "--library", library, "--split", "train")
    assert result.exit_code == 0 and "src_upright" in result.output


@pytest.fixture
def three_sources(tmp_path):
    src = tmp_path / "src"
    src.mkdir()
    for name in ("a", "b", "c"):
        (src / f"{name}.bvh").write_text(humanoid_bvh("y", frames=8))
    return src


def failing_import(monkeypatch, failures):
    """``import_file`` that fails as ``failures[clip id]`` says; forked workers inherit it."""
    real = build.import_file

    def fake(sf, *args):
        how = failures.get(sf.clip_id)
        if how == "die":
            os._exit(3)
        if how is not None:
            raise how
        return real(sf, *args)

    monkeypatch.setattr(build, "import_file", fake)


@pytest.mark.parametrize("workers", [1, 2])
def test_an_unexpected_error_skips_only_its_file(three_sources, tmp_path, monkeypatch, workers):
    failing_import(monkeypatch, {"src_b": zipfile.BadZipFile("Bad CRC-32 for file 'poses.npy'")})
    library = tmp_path / "library"
    result = invoke("data", "build", "--source", three_sources, "--library", library, "--workers", workers)
    assert result.exit_code == 1, result.output
    assert f"skipped {three_sources / 'b.bvh'}: BadZipFile: Bad CRC-32 for file 'poses.npy'" in result.output
    assert [c["id"] for c in manifest(library)["clips"]] == ["src_a", "src_c"]


def test_a_worker_that_dies_skips_only_its_file(three_sources, tmp_path, monkeypatch):
    failing_import(monkeypatch, {"src_a": "die", "src_c": RuntimeError("")})
    library = tmp_path / "library"
    result = invoke("data", "build", "--source", three_sources, "--library", library, "--workers", 2)
    assert result.exit_code == 1, result.output
    assert f"skipped {three_sources / 'a.bvh'}: the import process died on this file" in result.output
    assert f"skipped {three_sources / 'c.bvh'}: RuntimeError" in result.output
    data = manifest(library)
    assert [c["id"] for c in data["clips"]] == ["src_b"]
    assert len(data["skipped"]) == 2
