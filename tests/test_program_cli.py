"""`hetskills validate` and `hetskills exec` as a new user meets them (issue 31): a one-line error
for an unknown backend before anything is written, the checkpoint checks of exec in validate (a
damaged checkpoint is not "no checkpoint yet"), and unknown clip ids located at file:line."""

import pytest
from program_fixtures import export_untrained_tracking, write_standing_library
from typer.testing import CliRunner

from hetskills_runtime.cli import app
from hetskills_runtime.program.compile import runnable_problems
from hetskills_runtime.program.loader import load_program

PROGRAM = """\
name: stand_twice
units:
  - name: stand
    skill: tracking
    initialization: {spawn: {pose: {clip: still, time: 0.0}}}
    condition: {clip: still}
    terminate: {kind: duration, seconds: 0.1}
  - name: again
    skill: tracking
    initialization: {from_previous: true}
    condition:
      clip: stil
"""

runner = CliRunner()


@pytest.fixture(scope="module")
def lib(tmp_path_factory):
    return write_standing_library(tmp_path_factory.mktemp("lib") / "lib", ["still", "walk"], frames=8)


@pytest.fixture
def skills(tmp_path):
    return export_untrained_tracking(tmp_path / "skills")


def write_program(folder, text=PROGRAM.replace("clip: stil\n", "clip: still\n")):
    path = folder / "p.yaml"
    path.write_text(text)
    return path


def run(*args: str):
    result = runner.invoke(app, list(args))
    assert "Traceback" not in result.output and (result.exception is None or isinstance(result.exception, SystemExit))
    return result


def test_exec_refuses_an_unknown_backend_in_one_line_before_writing(tmp_path, lib, skills):
    out = tmp_path / "out"
    result = run("exec", str(write_program(tmp_path)), "--backend", "bogus", "--out", str(out), "--skills", str(skills),
                 "--library", str(lib))
    assert result.exit_code == 2
    assert result.stderr == "error: --backend: unknown backend 'bogus' (known backends: mujoco, mujoco_warp)\n"
    assert not out.exists()


def test_validate_reports_truncated_weights_as_exec_does(tmp_path, lib, skills):
    program = str(write_program(tmp_path))
    assert run("validate", program, "--skills", str(skills), "--library", str(lib)).stdout == f"{program}: ok\n"
    weights = skills / "tracking.safetensors"
    weights.write_bytes(weights.read_bytes()[:-100])
    damaged = (f"skill 'tracking': {weights}: file is damaged or truncated (sha256 mismatch with tracking.json); "
               "re-export or re-download it")
    result = run("validate", program, "--skills", str(skills), "--library", str(lib))
    assert result.exit_code == 1
    assert result.stdout == f"{program}: valid; cannot run yet:\n  {damaged}\n"
    result = run("exec", program, "--out", str(tmp_path / "out"), "--skills", str(skills), "--library", str(lib))
    assert result.exit_code == 2 and result.stderr == f"{damaged}\n"
    assert not (tmp_path / "out").exists()


def test_validate_tells_a_damaged_manifest_from_a_missing_checkpoint(tmp_path, lib, skills):
    program = str(write_program(tmp_path))
    manifest = skills / "tracking.json"
    manifest.write_text(manifest.read_text()[:200])
    result = run("validate", program, "--skills", str(skills), "--library", str(lib))
    assert result.exit_code == 1
    lines = result.stdout.splitlines()
    assert lines[0] == f"{program}: valid; cannot run yet:" and len(lines) == 2
    assert lines[1].startswith(f"  skill 'tracking': {manifest}: manifest is damaged (not valid JSON: ")
    assert lines[1].endswith("); re-export or re-download it") and "no checkpoint yet" not in result.stdout
    for ext in (".json", ".safetensors"):
        (skills / f"tracking{ext}").unlink()
    result = run("validate", program, "--skills", str(skills), "--library", str(lib))
    assert result.exit_code == 1
    assert result.stdout == (f"{program}: valid; cannot run yet:\n"
                             "  skill 'tracking': no checkpoint yet (train and export it, or set HETSKILLS_SKILLS)\n")


def test_validate_reports_a_skill_of_another_decoder(tmp_path, lib, skills):
    other = export_untrained_tracking(tmp_path / "other")
    for ext in (".json", ".safetensors"):
        (skills / f"tracking{ext}").write_bytes((other / f"tracking{ext}").read_bytes())
    result = run("validate", str(write_program(tmp_path)), "--skills", str(skills), "--library", str(lib))
    assert result.exit_code == 1
    assert "  skill(s) trained against a different shared decoder than shared_decoder (fingerprint " in result.stdout


def test_unknown_clip_ids_point_at_their_field(tmp_path, lib, skills):
    text = PROGRAM.replace("pose: {clip: still", "pose: {clip: wakl")
    path = write_program(tmp_path, text)
    problems, clip_ids = runnable_problems(load_program(path), skills_root=skills, library_dir=lib)
    assert problems == [
        f"{path}:5:43 units[0].initialization.spawn.pose.clip: 'wakl' is not a clip of the library {lib} (similar ids: walk)",
        f"{path}:12:13 units[1].condition.clip: 'stil' is not a clip of the library {lib} (similar ids: still)",
    ]
    assert clip_ids == ["still", "wakl", "stil"]
    result = run("validate", str(path), "--skills", str(skills), "--library", str(lib))
    assert result.exit_code == 1 and result.stdout.splitlines()[1:] == [f"  {p}" for p in problems]
    result = run("exec", str(path), "--out", str(tmp_path / "out"), "--skills", str(skills), "--library", str(lib))
    assert result.exit_code == 2 and result.stderr.splitlines() == problems


def test_a_program_built_in_code_names_the_field_alone(lib, skills):
    import yaml

    from hetskills_runtime.program.models import Program

    program = Program.model_validate(yaml.safe_load(PROGRAM))
    problems, _ = runnable_problems(program, skills_root=skills, library_dir=lib)
    assert problems == [f"units[1].condition.clip: 'stil' is not a clip of the library {lib} (similar ids: still)"]
