"""``hetskills eval t2m``: the success table of a skill folder, recorded into its manifest with --record."""

import json

from program_fixtures import export_untrained_t2m, write_standing_library
from typer.testing import CliRunner

from hetskills_runtime.cli import app
from hetskills_runtime.motion.library import Manifest

runner = CliRunner()


def test_eval_t2m_records_the_success_table_in_the_skill_manifest(tmp_path):
    library = write_standing_library(tmp_path / "library", ["stand_a", "stand_b"], frames=61)
    manifest = Manifest.read(library)
    for entry, caption in zip(manifest.clips, ["a person stands still", "a man stands"]):
        entry.split, entry.captions = "test", [caption]
    manifest.write(library)
    skills = export_untrained_t2m(tmp_path / "skills")

    result = runner.invoke(app, ["eval", "t2m", "--split", "test", "--skills", str(skills), "--library", str(library), "--record",
                                 "--json", str(tmp_path / "t2m.json")])
    assert result.exit_code == 0, result.output
    recorded = json.loads((skills / "text_to_motion.json").read_text())["metrics"]["test"]
    assert recorded["clips"] == 2 and set(recorded["success"]) == {"first@0.3m", "first@0.5m", "neutral@0.3m", "neutral@0.5m"}
    written = json.loads((tmp_path / "t2m.json").read_text())
    assert recorded["success"] == written["success"] and len(written["clips"]) == 4  # 2 clips x 2 starts
    assert all(0.0 <= v <= 1.0 for v in recorded["success"].values())
    assert "retrieval: skipped (retrieval_metrics: 2 pairs, fewer than one batch of 32)" in result.output


def test_eval_t2m_refuses_record_with_the_future_diagnostic(tmp_path):
    result = runner.invoke(app, ["eval", "t2m", "--record", "--give-future"])
    assert result.exit_code == 2
    assert "--give-future is a diagnostic" in result.output
