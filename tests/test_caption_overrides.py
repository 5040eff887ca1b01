"""The caption override file (loader, errors naming file and entry line), captions from motion
in the library build for segments and SAMP clips, and recaption() of an existing manifest."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

from hetskills_runtime.motion.caption_overrides import (
    DEFAULT_OVERRIDES,
    CaptionOverrideError,
    find_override,
    load_caption_overrides,
)
from hetskills_runtime.motion.clip import MotionClip
from hetskills_runtime.motion.library import ClipEntry, Manifest
from hetskills_runtime.motion.recaption import captioned_by_motion, recaption

sys.path.insert(0, str(Path(__file__).parent))
from test_captioner import straight  # noqa: E402  (synthetic clips)

GOOD = """\
# two entries
overrides:
  - clip: lafan_walk1_subject1
    start: 8.93
    end: 18.87
    sentences:
      - a person walks forward and waves
      - someone waves while walking
  - clip: samp_armchair001_s001
    sentences: [a person sits down in an armchair]
"""


def write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "caption_overrides.yaml"
    path.write_text(text)
    return path


def test_checked_in_file_is_valid_and_lists_none():
    assert DEFAULT_OVERRIDES.is_file()
    assert load_caption_overrides() == []
    assert "sentences" in DEFAULT_OVERRIDES.read_text()  # documented


def test_loads_entries_and_matches_segments_by_span(tmp_path):
    overrides = load_caption_overrides(write(tmp_path, GOOD))
    assert [(o.clip, o.start, o.end, o.sentences) for o in overrides] == [
        ("lafan_walk1_subject1", 8.93, 18.87, ("a person walks forward and waves", "someone waves while walking")),
        ("samp_armchair001_s001", None, None, ("a person sits down in an armchair",)),
    ]
    take = "lafan_walk1_subject1"
    assert find_override(overrides, f"{take}_s001", take, 8.933333, 9.933) is overrides[0]  # within 0.5 s
    assert find_override(overrides, f"{take}_s000", take, 0.0, 9.933) is None
    assert find_override(overrides, f"{take}_s002", take, 17.87, 9.93) is None
    assert find_override(overrides, "samp_armchair001_s001", "samp_armchair001", 8.0, 9.9) is overrides[1]
    assert find_override(overrides, "samp_armchair001_s002", "samp_armchair001", 16.0, 9.9) is None


@pytest.mark.parametrize("text", ["", "# nothing yet\n", "overrides:\n", "overrides: []\n"])
def test_empty_files_list_none(tmp_path, text):
    assert load_caption_overrides(write(tmp_path, text)) == []


def test_missing_file_lists_none(tmp_path):
    assert load_caption_overrides(tmp_path / "nope.yaml") == []


@pytest.mark.parametrize(
    "entry, line, message",
    [
        ("  - clip: x_s000\n    sentences: []\n", 6, "'sentences' must be a non-empty list"),
        ("  - clip: x_s000\n", 6, "'sentences' must be a non-empty list"),
        ("  - clip: x_s000\n    sentences: [ok, '']\n", 6, "non-empty strings"),
        ("  - sentences: [a person waves]\n", 6, "'clip' must be a clip or take id"),
        ("  - clip: x\n    start: 3\n    sentences: [a person waves]\n", 6, "give both 'start' and 'end'"),
        ("  - clip: x\n    start: 5\n    end: 2\n    sentences: [a person waves]\n", 6, "must be after 'start'"),
        ("  - clip: x\n    start: soon\n    end: 2\n    sentences: [a person waves]\n", 6, "'start' must be a number"),
        ("  - clip: x\n    sentence: [a person waves]\n", 6, "unknown key(s) sentence"),
        ("  - just a string\n", 6, "expected a mapping"),
    ],
)
def test_malformed_entry_names_file_entry_and_line(tmp_path, entry, line, message):
    text = "overrides:\n  - clip: fine\n    sentences:\n      - a person walks\n" + "  # the second entry\n" + entry
    path = write(tmp_path, text)
    with pytest.raises(CaptionOverrideError) as info:
        load_caption_overrides(path)
    text = str(info.value)
    assert text.startswith(f"{path}: entry 2 (line {line}): ") and message in text


@pytest.mark.parametrize(
    "text, message",
    [
        ("overrides:\n  - clip: [unclosed\n", "line 3: not valid YAML"),
        ("- clip: a\n", "expected a mapping with one key, 'overrides'"),
        ("overrides: {clip: a}\n", "'overrides' must be a list"),
        ("overrides: []\nextra: 1\n", "expected a mapping with one key"),
    ],
)
def test_malformed_file_names_the_file(tmp_path, text, message):
    path = write(tmp_path, text)
    with pytest.raises(CaptionOverrideError, match=message) as info:
        load_caption_overrides(path)
    assert str(info.value).startswith(str(path))


# --- recaption of an existing library ------------------------------------------------------


def entry(clip_id: str, dataset: str, captions=(), take=None, take_start=0.0, duration=3.0) -> ClipEntry:
    return ClipEntry(id=clip_id, file=f"clips/{clip_id}.npz", source=f"/src/{clip_id}", dataset=dataset, captions=list(captions),
                     tags={"content": "x"}, duration=duration, num_frames=int(duration * 30) + 1, fps=30.0, take=take, take_start=take_start)


@pytest.fixture
def library(tmp_path):
    folder = tmp_path / "lib"
    (folder / "clips").mkdir(parents=True)
    walks = {"bn1_walk_normal_001": (1.2, 0.0), "lafan_walk1_subject1_s000": (-1.2, 0.0), "lafan_walk1_subject1_s001": (1.2, 0.0),
             "samp_lie_down": (0.0, 1.2)}
    for clip_id, velocity in walks.items():
        straight(3.0, velocity).save(folder / "clips" / f"{clip_id}.npz")
    Manifest(clips=[
        entry("bn1_walk_normal_001", "bandai-namco-1", ["a person walks forward"]),
        entry("lafan_walk1_subject1_s000", "lafan1", take="lafan_walk1_subject1"),
        entry("lafan_walk1_subject1_s001", "lafan1", take="lafan_walk1_subject1", take_start=2.0),
        entry("samp_lie_down", "samp-unihsi"),
    ]).write(folder)
    return folder


def test_recaption_captions_segments_and_samp_clips_in_place(library, tmp_path):
    overrides = write(tmp_path, "overrides:\n  - clip: lafan_walk1_subject1\n    start: 2.0\n    end: 5.0\n    sentences: [a person strolls]\n"
                                "  - clip: nothing_like_this\n    sentences: [unused]\n")
    summary = recaption(library, overrides)
    assert summary.captioned == ["lafan_walk1_subject1_s000", "samp_lie_down"]
    assert summary.overridden == ["lafan_walk1_subject1_s001"]
    assert [o.clip for o in summary.unused_overrides] == ["nothing_like_this"]
    clips = {e.id: e for e in Manifest.read(library).clips}
    assert clips["bn1_walk_normal_001"].captions == ["a person walks forward"]  # templated: untouched
    assert "caption_source" not in clips["bn1_walk_normal_001"].tags
    back = clips["lafan_walk1_subject1_s000"]
    assert back.tags["caption_source"] == "captioner" and 2 <= len(back.captions) <= 4
    assert all("backwards" in c or "reverse" in c for c in back.captions)
    assert clips["lafan_walk1_subject1_s001"].captions == ["a person strolls"]
    assert clips["lafan_walk1_subject1_s001"].tags["caption_source"] == "override"
    assert all("sideways to the left" in c or "to the left" in c for c in clips["samp_lie_down"].captions)
    assert sorted(p.name for p in library.iterdir()) == ["clips", "manifest.json"]  # no temporary file left
    # Current entries are kept; dropping the override re-captions that segment from motion.
    again = recaption(library, overrides)
    assert again.unchanged == 3 and not again.captioned and not again.overridden
    third = recaption(library, tmp_path / "none.yaml")
    assert third.captioned == ["lafan_walk1_subject1_s001"]
    assert Manifest.read(library).entry("lafan_walk1_subject1_s001").tags["caption_source"] == "captioner"


def test_which_entries_are_captioned_from_motion():
    assert captioned_by_motion(entry("lafan_x_s000", "lafan1", take="lafan_x"))
    assert captioned_by_motion(entry("samp_sit", "samp-unihsi"))
    assert not captioned_by_motion(entry("bn1_walk", "bandai-namco-1", ["a person walks"]))
    assert not captioned_by_motion(entry("amass_x", "amass"))
    assert not captioned_by_motion(entry("hml_x", "humanml3d", ["a person waves"]))
    tagged = entry("lafan_x_s000", "lafan1", ["old words"], take="lafan_x")
    tagged.tags["caption_source"] = "captioner"
    assert captioned_by_motion(tagged)


def test_recaption_names_a_malformed_override_file(library, tmp_path):
    bad = write(tmp_path, "overrides:\n  - clip: x\n")
    with pytest.raises(CaptionOverrideError, match="entry 1 \\(line 2\\)"):
        recaption(library, bad)
    assert json.loads((library / "manifest.json").read_text())["clips"][1]["captions"] == []  # unchanged


# --- the library build ---------------------------------------------------------------------


def test_build_captions_segments_from_their_own_frames_and_keeps_them_on_reuse(tmp_path):
    from test_poselib_segments_chairs import write_skeleton_motion

    from hetskills_runtime.motion.build import BuildConfig, build_library
    from hetskills_runtime.motion.sources import SAMP_UNIHSI

    clips = tmp_path / "src" / SAMP_UNIHSI / "clips"
    clips.mkdir(parents=True)
    write_skeleton_motion(clips / "reach_test_001_reaching_001_reaching.npy", frames=12 * 30 + 1)  # a 12 s walk: 2 segments
    overrides = write(tmp_path, "overrides:\n  - clip: samp_reach_reach_test\n    start: 5.5\n    end: 12.0\n    sentences: [a person walks on]\n")
    library = tmp_path / "lib"
    entries = build_library(BuildConfig(tmp_path / "src", library, workers=1, caption_overrides=overrides)).entries
    assert [e.id for e in entries] == ["samp_reach_reach_test_s000", "samp_reach_reach_test_s001"]
    first, second = entries
    assert first.tags["caption_source"] == "captioner" and len(first.captions) == 3
    assert all("forward" in c or "ahead" in c for c in first.captions), first.captions
    assert (second.tags["caption_source"], second.captions) == ("override", ["a person walks on"])
    assert Manifest.read(library).entry(first.id).captions == first.captions
    # A rebuild reuses the clips and keeps their captions; without the override the segment is
    # captioned from its frames.
    again = build_library(BuildConfig(tmp_path / "src", library, workers=1, caption_overrides=None))
    assert again.reused == ["samp_reach_reach_test"] and not again.built
    kept = {e.id: e for e in again.entries}
    assert kept[first.id].captions == first.captions
    assert kept[second.id].tags["caption_source"] == "captioner" and kept[second.id].captions != ["a person walks on"]


def test_build_stops_on_a_malformed_override_file_before_writing(tmp_path):
    from test_poselib_segments_chairs import write_skeleton_motion

    from hetskills_runtime.motion.build import BuildConfig, build_library
    from hetskills_runtime.motion.sources import SAMP_UNIHSI

    clips = tmp_path / "src" / SAMP_UNIHSI / "clips"
    clips.mkdir(parents=True)
    write_skeleton_motion(clips / "sit_test.npy", frames=31)
    bad = write(tmp_path, "overrides:\n  - clip: samp_sit_test\n    sentences: nope\n")
    with pytest.raises(CaptionOverrideError, match="entry 1 \\(line 2\\)"):
        build_library(BuildConfig(tmp_path / "src", tmp_path / "lib", workers=1, caption_overrides=bad))
    assert not (tmp_path / "lib").exists()


def test_data_caption_command(library, tmp_path):
    from typer.testing import CliRunner

    from hetskills_runtime.cli import app

    runner = CliRunner()
    result = runner.invoke(app, ["data", "caption", "--library", str(library), "--overrides", str(tmp_path / "none.yaml")])
    assert result.exit_code == 0, result.output
    assert "captioned 3 clips from motion, 0 from overrides, 0 already current" in result.output
    bad = write(tmp_path, "overrides: 3\n")
    result = runner.invoke(app, ["data", "caption", "--library", str(library), "--overrides", str(bad)])
    assert result.exit_code == 2 and "'overrides' must be a list" in result.output
    result = runner.invoke(app, ["data", "caption", "--library", str(tmp_path / "empty")])
    assert result.exit_code == 2 and "no motion library here" in result.output
