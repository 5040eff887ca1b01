"""Caption phrases for every source label, make_captions, and source discovery/splits."""

import hashlib
import re
from collections import Counter
from pathlib import Path

import pytest

from hetskills_runtime.motion import sources
from hetskills_runtime.motion.captions import CONTENT_PHRASES, STYLE_PHRASES, make_captions
from hetskills_runtime.motion.sources import discover

DATA = Path(__file__).resolve().parents[2] / "shared" / "data"
BANDAI = ("bandai-namco-1", "bandai-namco-2-subset")


def need_data():
    if not DATA.is_dir():
        pytest.skip(f"{DATA} not found")


def labels(dataset, kind):
    path = DATA / dataset / "cfg" / f"{kind}_label.txt"
    if not path.is_file():
        pytest.skip(f"{path} not found")
    out = []
    for line in path.read_text().split():
        prefix, label = line.split("_", 1)
        assert re.fullmatch(r"dataset-\d", prefix), line
        out.append(label)
    return out


def deepmimic_names():
    folder = DATA / "deepmimic" / "motions"
    if not folder.is_dir():
        pytest.skip(f"{folder} not found")
    return sorted(p.stem.removeprefix("humanoid3d_") for p in folder.glob("humanoid3d_*.txt"))


# --- phrase tables ------------------------------------------------------------------------


@pytest.mark.parametrize("dataset", BANDAI)
def test_every_bandai_content_has_phrases(dataset):
    contents = labels(dataset, "content")
    assert len(contents) >= 10
    missing = [c for c in contents if c not in CONTENT_PHRASES]
    assert not missing, f"{dataset}: no CONTENT_PHRASES for {missing}"


@pytest.mark.parametrize("dataset", BANDAI)
def test_every_bandai_style_has_phrases(dataset):
    styles = labels(dataset, "style")
    assert len(styles) >= 7
    missing = [s for s in styles if s not in STYLE_PHRASES]
    assert not missing, f"{dataset}: no STYLE_PHRASES for {missing}"


def test_every_deepmimic_motion_has_phrases():
    names = deepmimic_names()
    assert len(names) == 20
    missing = [n for n in names if n not in CONTENT_PHRASES]
    assert not missing, f"no CONTENT_PHRASES for DeepMimic motions {missing}"


def test_phrase_tables_are_well_formed():
    for content, verbs in CONTENT_PHRASES.items():
        assert len(verbs) >= 2, content
        assert all(v and v == v.strip() for v in verbs), content
        assert len(set(verbs)) == len(verbs), content
    for style, manners in STYLE_PHRASES.items():
        assert len(manners) >= 2, style
        assert all(m == m.strip() for m in manners), style
        assert any(manners), style


# --- make_captions ------------------------------------------------------------------------


@pytest.mark.parametrize("count", [1, 3, 4, 6])
def test_make_captions_count_distinct_non_empty(count):
    for clip_id, content, style in [
        ("bn1_walk_happy_001", "walk", "happy"),
        ("bn2_run_normal_003", "run", "normal"),
        ("dm_backflip", "backflip", None),
        ("bn1_bow_tired_001", "bow", "tired"),
    ]:
        caps = make_captions(clip_id, content, style, count=count)
        assert len(caps) == count, (clip_id, caps)
        assert len(set(caps)) == count, (clip_id, caps)
        for c in caps:
            assert c.strip() == c and len(c.split()) >= 2, c
            assert "  " not in c and not c.endswith(","), c


def test_make_captions_default_count_is_four():
    assert len(make_captions("bn1_kick_angry_001", "kick", "angry")) == 4


def test_make_captions_more_than_six():
    caps = make_captions("bn1_walk_happy_001", "walk", "happy", count=8)
    assert len(caps) == 8 and len(set(caps)) == 8


def test_make_captions_use_the_phrases():
    caps = make_captions("bn1_punch_angry_002", "punch", "angry", count=6)
    for c in caps:
        assert any(v in c for v in CONTENT_PHRASES["punch"]), c
        assert any(m in c for m in STYLE_PHRASES["angry"]), c
    # Without a style, the caption is subject + verb only.
    for c in make_captions("dm_cartwheel", "cartwheel", count=6):
        assert any(c.endswith(v) for v in CONTENT_PHRASES["cartwheel"]), c


def test_make_captions_deterministic_per_id():
    a = make_captions("bn2_walk_exhausted_004", "walk", "exhausted")
    b = make_captions("bn2_walk_exhausted_004", "walk", "exhausted")
    assert a == b


def test_make_captions_vary_across_ids():
    sets = {tuple(make_captions(f"bn1_walk_happy_{i:03d}", "walk", "happy")) for i in range(20)}
    assert len(sets) >= 3
    firsts = {make_captions(f"bn1_run_sad_{i:03d}", "run", "sad")[0] for i in range(20)}
    assert len(firsts) >= 3


def test_tired_walk_back_captions():
    caps = make_captions("bn1_walk-back_tired_001", "walk-back", "tired")
    assert len(caps) == 4
    for c in caps:
        assert re.search(r"\bback(wards)?\b", c), c
        assert re.search(r"tired|weari|weary|exhausted", c), c


def test_unknown_content_or_style_raises_key_error():
    with pytest.raises(KeyError, match="moonwalk"):
        make_captions("x", "moonwalk")
    with pytest.raises(KeyError, match="sleepy"):
        make_captions("x", "walk", "sleepy")


# --- discover -----------------------------------------------------------------------------


@pytest.fixture(scope="module")
def discovered():
    need_data()
    return discover(DATA)


def test_discover_counts_per_dataset(discovered):
    counts = Counter(f.dataset for f in discovered)
    assert counts == {"bandai-namco-1": 174, "bandai-namco-2-subset": 350, "deepmimic": 20, "cmu-sample": 1, "lafan1": 27, "samp-unihsi": 68}
    assert len(discovered) == 545 + 27 + 68
    assert "other" not in counts


def test_discover_kinds_and_presets(discovered):
    by_ds = {}
    for f in discovered:
        by_ds.setdefault(f.dataset, set()).add((f.kind, f.preset, f.unit_scale))
    assert by_ds["bandai-namco-1"] == {("bvh", "bandai_namco", 0.01)}
    assert by_ds["bandai-namco-2-subset"] == {("bvh", "bandai_namco", 0.01)}
    assert by_ds["deepmimic"] == {("deepmimic", "deepmimic", 1.0)}
    assert {k for k, _, _ in by_ds["cmu-sample"]} == {"bvh"}
    assert by_ds["lafan1"] == {("bvh", "lafan1", 0.01)}
    assert by_ds["samp-unihsi"] == {("poselib", "amp_humanoid", 1.0)}
    for f in discovered:
        assert f.path.is_file(), f.path
        if f.dataset == "deepmimic":
            assert f.character is not None and f.character.name == "humanoid3d.txt" and f.character.is_file()


def test_discover_unique_ids_and_captions(discovered):
    ids = [f.clip_id for f in discovered]
    assert len(set(ids)) == len(ids), [i for i, n in Counter(ids).items() if n > 1]
    for f in discovered:
        if f.segment_seconds is None:  # long takes are captioned per segment (not at discovery)
            assert f.captions and all(c.strip() for c in f.captions), f.clip_id
    prefixes = Counter(f.clip_id.split("_")[0] for f in discovered)
    assert prefixes == {"bn1": 174, "bn2": 350, "dm": 20, "cmu": 1, "lafan": 27, "samp": 68}


def test_discover_bandai_tags_match_file_names(discovered):
    for f in discovered:
        if not f.dataset.startswith("bandai"):
            continue
        _, content, style, take = f.path.stem.split("_")
        assert f.tags == {"content": content, "style": style, "take": take}, f.path.name
        assert f.clip_id.endswith(f"_{content}_{style}_{take}")
        assert f.tags["content"] in CONTENT_PHRASES and f.tags["style"] in STYLE_PHRASES


def test_split_dataset_2_take_005(discovered):
    bn2 = [f for f in discovered if f.dataset == "bandai-namco-2-subset"]
    test = [f for f in bn2 if f.split == "test"]
    assert len(test) == 70
    assert all(f.tags["take"] == "005" for f in test)
    assert all(f.split == "train" for f in bn2 if f.tags["take"] != "005")
    assert Counter(f.tags["take"] for f in bn2) == {t: 70 for t in ("001", "002", "003", "004", "005")}


def test_split_dataset_1_ten_percent(discovered):
    bn1 = [f for f in discovered if f.dataset == "bandai-namco-1"]
    test = {f.clip_id for f in bn1 if f.split == "test"}
    assert len(test) == 17 == round(0.1 * len(bn1))
    # The fixed rule: the 17 ids with the smallest sha1.
    expected = sorted(bn1, key=lambda f: hashlib.sha1(f.clip_id.encode()).hexdigest())[:17]
    assert test == {f.clip_id for f in expected}


def test_split_deepmimic_and_cmu(discovered):
    dm_test = {f.clip_id for f in discovered if f.dataset == "deepmimic" and f.split == "test"}
    assert dm_test == {"dm_jog", "dm_dance_b", "dm_getup_faceup"}
    assert all(f.split == "train" for f in discovered if f.dataset == "cmu-sample")
    starter = [f for f in discovered if f.dataset not in ("lafan1", "samp-unihsi")]
    assert Counter(f.split for f in starter) == {"test": 70 + 17 + 3, "train": 545 - 90}


def test_split_lafan1_subject_5_and_samp_ten_percent_per_kind(discovered):
    lafan = [f for f in discovered if f.dataset == "lafan1"]
    assert {f.clip_id for f in lafan if f.split == "test"} == {
        "lafan_fallAndGetUp1_subject5", "lafan_ground1_subject5", "lafan_obstacles1_subject5"}
    assert all(f.segment_seconds == 9.0 and f.segment_overlap == 1.0 for f in lafan)
    samp = [f for f in discovered if f.dataset == "samp-unihsi"]
    assert Counter(f.tags["content"] for f in samp) == {"sit": 39, "lie_down": 18, "reach": 11}
    for content, count in (("sit", 4), ("lie_down", 2), ("reach", 1)):
        kind = [f for f in samp if f.tags["content"] == content]
        expected = sorted(kind, key=lambda f: hashlib.sha1(f.clip_id.encode()).hexdigest())[:count]
        assert {f.clip_id for f in kind if f.split == "test"} == {f.clip_id for f in expected}
    assert all(f.fit_scene == {"sit": "chair", "lie_down": "couch"}.get(f.tags["content"]) for f in samp)


def test_discover_is_deterministic(discovered):
    again = discover(DATA)
    assert [(f.clip_id, f.split, f.captions) for f in again] == [(f.clip_id, f.split, f.captions) for f in discovered]


def test_discover_tired_walk_back_has_matching_captions(discovered):
    f = next(f for f in discovered if f.clip_id == "bn1_walk-back_tired_001")
    assert f.captions == make_captions(f.clip_id, "walk-back", "tired")


def test_discover_missing_root(tmp_path):
    with pytest.raises(FileNotFoundError, match="source data folder not found"):
        discover(tmp_path / "nope")


def test_discover_generic_files(tmp_path):
    (tmp_path / "extra" / "sub dir").mkdir(parents=True)
    (tmp_path / "extra" / "sub dir" / "my_take.bvh").write_text("HIERARCHY\n")
    (tmp_path / "amass.npz").write_bytes(b"")
    (tmp_path / "smpl-skeleton").mkdir()
    (tmp_path / "smpl-skeleton" / "skel.npz").write_bytes(b"")
    (tmp_path / ".hidden").mkdir()
    (tmp_path / ".hidden" / "x.bvh").write_text("")
    (tmp_path / "notes.txt").write_text("")
    files = discover(tmp_path)
    got = {(f.clip_id, f.kind, f.dataset) for f in files}
    assert got == {("src_extra_sub_dir_my_take", "bvh", "other"), ("src_amass", "amass", "other")}
    assert all(f.split == "train" for f in files)


def test_discover_bandai_label_json_wins(tmp_path):
    """A label JSON beside the BVH overrides the labels in the file name."""
    folder = tmp_path / sources.BANDAI_1
    (folder / "cfg").mkdir(parents=True)
    (folder / "data").mkdir()
    (folder / "cfg" / "content_label.txt").write_text("dataset-1_walk\ndataset-1_run\n")
    (folder / "cfg" / "style_label.txt").write_text("dataset-1_normal\ndataset-1_happy\n")
    (folder / "data" / "dataset-1_walk_normal_001.bvh").write_text("")
    (folder / "data" / "dataset-1_walk_normal_001.json").write_text('{"content": 1, "style": 1}')
    (folder / "data" / "dataset-1_walk_normal_002.bvh").write_text("")
    (folder / "data" / "dataset-1_walk_normal_002.json").write_text("not json")
    files = {f.clip_id: f for f in discover(tmp_path)}
    assert set(files) == {"bn1_run_happy_001", "bn1_walk_normal_002"}
    assert files["bn1_run_happy_001"].tags == {"content": "run", "style": "happy", "take": "001"}
