import json

import pytest
import torch

from hetskills_runtime.decoder import DecoderConfig, SharedDecoder
from hetskills_runtime.skills.checkpoints import CheckpointError, MissingCheckpointError, load_module, save_module
from hetskills_runtime.skills import available, check_compatible, checkpoint_root, load_decoder, load_skill, skills
from hetskills_runtime.skills.registry import shipped_dir
from skill_library.tracking import TrackingEncoder, TrackingEncoderConfig
from skill_library.tracking.export import export_tracking

N = 5


def small_pair(seed: int = 0):
    torch.manual_seed(seed)
    decoder = SharedDecoder(DecoderConfig(state_hidden=[32], controller_hidden=[32], state_feature_dim=32, latent_dim=8))
    encoder = TrackingEncoder(TrackingEncoderConfig(hidden=[32], latent_dim=8))
    decoder.proprio_norm.update(torch.randn(64, 289) * 3 + 1)
    encoder.input_norm.update(torch.randn(64, encoder.config.input_dim) * 2 - 1)
    return encoder, decoder


def inputs():
    g = torch.Generator().manual_seed(1)
    return torch.randn(N, 289, generator=g), torch.randn(N, 2 * 576, generator=g), torch.randn(N, 69, generator=g)


COMMON = {"data": {"library": "lib", "clips": 3, "split": "train"}, "training": {"steps": 10, "seed": 0}, "metrics": {"x": 1.0}}


@pytest.fixture()
def exported(tmp_path):
    encoder, decoder = small_pair()
    export_tracking(tmp_path, encoder, decoder, COMMON)
    return tmp_path, encoder, decoder


def test_round_trip_outputs_identical(exported):
    root, encoder, decoder = exported
    dec2, dman = load_decoder(root)
    enc2, eman = load_skill("tracking", root)
    proprio, goal, prev = inputs()
    with torch.no_grad():
        obs = {"proprioception": proprio, "goal": goal, "history": prev}
        z1, z2 = encoder(obs), enc2(obs)
        for p in z1:
            assert torch.equal(z1[p], z2[p])
        assert torch.equal(decoder(proprio, z1), dec2(proprio, z2))
    assert dman["kind"] == "decoder" and eman["kind"] == "skill" and eman["condition"] == "tracking"
    assert eman["decoder_fingerprint"] == dman["fingerprint"] == decoder.fingerprint()
    assert dman["format_version"] == 1 and len(dman["weights_sha256"]) == 64
    assert eman["data"] == COMMON["data"] and eman["observation"]["parts"] == decoder.part_names
    assert eman["observation"]["latent_dim"] == 8 and "created" in eman
    check_compatible(dman, eman)


def test_frozen_decoder_and_running_norm_survive(exported):
    root, _, decoder = exported
    dec2, _ = load_decoder(root)
    assert not dec2.training
    assert not any(p.requires_grad for p in dec2.parameters())
    for name in ("mean", "var", "count"):
        assert torch.equal(getattr(dec2.proprio_norm, name), getattr(decoder.proprio_norm, name))
    assert dec2.proprio_norm.count.item() == 64
    dec3, _ = load_decoder(root, frozen=False)
    assert all(p.requires_grad for p in dec3.parameters())


def test_truncated_weights(exported):
    root = exported[0]
    path = root / "tracking.safetensors"
    path.write_bytes(path.read_bytes()[:-7])
    with pytest.raises(CheckpointError, match=r"tracking\.safetensors: file is damaged or truncated"):
        load_skill("tracking", root)


def test_not_safetensors_and_bad_manifest(exported):
    root = exported[0]
    import hashlib

    junk = b"definitely not a safetensors file"
    (root / "tracking.safetensors").write_bytes(junk)
    m = json.loads((root / "tracking.json").read_text())
    m["weights_sha256"] = hashlib.sha256(junk).hexdigest()
    (root / "tracking.json").write_text(json.dumps(m))
    with pytest.raises(CheckpointError, match="tracking.safetensors"):
        load_skill("tracking", root)
    (root / "tracking.json").write_text("{not json")
    with pytest.raises(CheckpointError, match=r"tracking\.json: manifest is damaged \(not valid JSON: "):
        load_skill("tracking", root)


def test_fingerprint_mismatch(exported):
    root = exported[0]
    path = root / "shared_decoder.json"
    m = json.loads(path.read_text())
    m["fingerprint"] = "0" * 64
    path.write_text(json.dumps(m))
    with pytest.raises(CheckpointError, match="fingerprint"):
        load_decoder(root)


def test_check_compatible_names_skill(exported, tmp_path_factory):
    root, _, _ = exported
    other = tmp_path_factory.mktemp("other")
    enc_b, dec_b = small_pair(seed=1)
    export_tracking(other, enc_b, dec_b, COMMON)
    _, dman = load_decoder(root)
    _, foreign = load_skill("tracking", other)
    with pytest.raises(CheckpointError, match=r"tracking \(decoder " + foreign["decoder_fingerprint"][:12]) as e:
        check_compatible(dman, foreign)
    assert dman["fingerprint"][:12] in str(e.value)


def test_unknown_and_missing(tmp_path, monkeypatch):
    with pytest.raises(KeyError, match="tracking"):
        load_skill("nope", tmp_path)
    with pytest.raises(MissingCheckpointError, match="no checkpoint yet"):
        load_skill("tracking", tmp_path)
    with pytest.raises(MissingCheckpointError):
        load_decoder(tmp_path)
    assert set(skills()) == {"tracking", "text_to_motion", "vr_tracking", "inbetweening", "scene_interaction", "path_follow",
                             "strike", "pick_up", "carry_to", "put_down"}  # found through the skill_library entry point
    monkeypatch.setenv("HETSKILLS_SKILLS", str(tmp_path))
    assert checkpoint_root() == tmp_path
    monkeypatch.delenv("HETSKILLS_SKILLS")
    assert checkpoint_root() == shipped_dir() and shipped_dir().name == "checkpoints"


def test_available_lists_both(exported):
    root = exported[0]
    found = available(root)
    assert set(found) == {"shared_decoder", "tracking"}
    assert found["tracking"]["condition"] == "tracking"
    assert available(root / "absent") == {}
    assert not list(root.glob("*.tmp"))


def test_strict_keys(tmp_path):
    encoder, _ = small_pair()
    save_module(tmp_path / "enc", encoder, {"name": "enc", "kind": "decoder", "config": encoder.config.to_dict()})
    bigger = lambda m: TrackingEncoder(TrackingEncoderConfig(**{**m["config"], "hidden": [32, 16]}))  # noqa: E731
    with pytest.raises(CheckpointError, match="keys"):
        load_module(tmp_path / "enc", bigger)
    with pytest.raises(CheckpointError, match="decoder_fingerprint"):
        save_module(tmp_path / "s", encoder, {"name": "s", "kind": "skill", "config": {}})


def test_recorded_metrics_leave_the_weights_loadable(exported):
    from hetskills_runtime.skills.checkpoints import read_manifest, record_metrics

    root, encoder, _ = exported
    before = (root / "tracking.safetensors").read_bytes()
    record_metrics(root / "tracking", "test_2step", {"success_rate": 0.25, "mpjpe_mm": 812.5})
    record_metrics(root / "tracking", "train_2step", {"success_rate": 0.5})
    manifest = read_manifest(root / "tracking")
    assert manifest["metrics"] == {"x": 1.0, "test_2step": {"success_rate": 0.25, "mpjpe_mm": 812.5}, "train_2step": {"success_rate": 0.5}}
    assert (root / "tracking.safetensors").read_bytes() == before
    loaded, _ = load_skill("tracking", root)
    for a, b in zip(encoder.state_dict().values(), loaded.state_dict().values()):
        assert torch.equal(a, b)


def test_eval_record_needs_a_skill_folder(tmp_path):
    from typer.testing import CliRunner

    from hetskills_runtime.cli import app

    result = CliRunner().invoke(app, ["eval", "tracking", "--record", "--checkpoint", str(tmp_path / "checkpoint.pt")])
    assert result.exit_code == 2 and "--record stores the metrics in a skill folder's tracking manifest" in result.output


def test_portable_path_keeps_machine_folders_out_of_manifests(tmp_path, monkeypatch):
    from pathlib import Path

    from hetskills_runtime.motion.build import portable_path

    repo = Path(__file__).resolve().parents[1]
    assert portable_path(repo / ".cache" / "library") == ".cache/library"
    assert portable_path(repo / "skill_library" / ".." / "skill_library" / "checkpoints") == "skill_library/checkpoints"
    monkeypatch.setenv("HOME", str(tmp_path))
    assert portable_path(tmp_path / "data" / "library") == "~/data/library"
    assert portable_path("/") == "/"


def test_shipped_manifests_name_no_absolute_paths():
    """The committed export and evaluation files must read the same on every clone."""
    from pathlib import Path

    repo = Path(__file__).resolve().parents[1]
    files = sorted((repo / "skill_library" / "checkpoints").glob("*.json")) + sorted((repo / "docs" / "results").glob("*.json"))
    assert files
    for path in files:
        text = path.read_text()
        for key in ('"library": "/', '"source": "/'):
            assert key not in text, f"{path.relative_to(repo)} holds an absolute path ({key}...)"
