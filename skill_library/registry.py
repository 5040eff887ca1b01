"""The skill registry and where skill checkpoints live.

Every skill family registers a :class:`SkillSpec` (its encoder class and config dataclass).
Checkpoints (see :mod:`skill_library.checkpoints` for the format) sit in one folder:

``<root>/shared_decoder.{safetensors,json}``  the frozen shared decoder (kind ``decoder``)
``<root>/<skill>.{safetensors,json}``         one per skill (kind ``skill``)

``root`` is ``$HETSKILLS_SKILLS`` when set, else the package's ``skill_library/checkpoints/``
folder (:func:`shipped_dir`, created only when something is exported there).
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from torch import nn

from hetskills_runtime.character.skeleton import NUM_DOFS
from hetskills_runtime.decoder import DecoderConfig, SharedDecoder
from hetskills_runtime.sim.observations import GOAL_FRAME_DIM, PROPRIO_DIM

from .checkpoints import (
    CheckpointError,
    MissingCheckpointError,
    checkpoint_paths,
    load_module,
    save_module,
)
from .tracking import TrackingEncoder, TrackingEncoderConfig

DECODER_NAME = "shared_decoder"
ENV_VAR = "HETSKILLS_SKILLS"

__all__ = [
    "DECODER_NAME",
    "ENV_VAR",
    "SKILLS",
    "CheckpointError",
    "MissingCheckpointError",
    "SkillSpec",
    "available",
    "check_compatible",
    "checkpoint_root",
    "export_tracking",
    "load_decoder",
    "load_skill",
    "register",
    "shipped_dir",
]


@dataclass(frozen=True)
class SkillSpec:
    name: str
    condition: str
    encoder_class: type[nn.Module]
    config_class: type

    def build(self, config: Mapping[str, Any]) -> nn.Module:
        return self.encoder_class(self.config_class(**config))


SKILLS: dict[str, SkillSpec] = {}


def register(spec: SkillSpec, *, replace: bool = False) -> SkillSpec:
    """Add a skill family; registering a different spec under a taken name needs ``replace=True``."""
    if spec.name == DECODER_NAME:
        raise ValueError(f"{DECODER_NAME!r} is reserved for the shared decoder")
    old = SKILLS.get(spec.name)
    if old is not None and old != spec and not replace:
        raise ValueError(f"skill {spec.name!r} is already registered ({old}); pass replace=True to override")
    SKILLS[spec.name] = spec
    return spec


register(SkillSpec("tracking", TrackingEncoder.condition, TrackingEncoder, TrackingEncoderConfig))


def shipped_dir() -> Path:
    """``skill_library/checkpoints/`` inside the package (may not exist yet)."""
    return Path(__file__).resolve().parent / "checkpoints"


def checkpoint_root() -> Path:
    env = os.environ.get(ENV_VAR)
    return Path(env).expanduser() if env else shipped_dir()


def _root(root: Path | str | None) -> Path:
    return Path(root) if root is not None else checkpoint_root()


def load_decoder(root: Path | str | None = None, *, frozen: bool = True) -> tuple[SharedDecoder, dict]:
    """The shared decoder from ``<root>/shared_decoder``; frozen (eval, no grad) by default.

    The weights' fingerprint is recomputed and must equal the manifest's ``fingerprint``.
    """
    root = _root(root)
    stem = root / DECODER_NAME
    try:
        decoder, manifest = load_module(stem, lambda m: SharedDecoder(DecoderConfig(**m["config"])))
    except MissingCheckpointError as e:
        raise MissingCheckpointError(f"no shared decoder checkpoint in {root} (looked for {stem}.json/.safetensors)") from e
    if manifest["kind"] != "decoder":
        raise CheckpointError(f"{stem}.json: kind is {manifest['kind']!r}, expected 'decoder'")
    if "fingerprint" not in manifest:  # load_module verifies it when present
        raise CheckpointError(f'{stem}.json: manifest has no "fingerprint"; re-export the decoder')
    if frozen:
        decoder.eval()
        decoder.requires_grad_(False)
    return decoder, manifest


def load_skill(name: str, root: Path | str | None = None, *, frozen: bool = False) -> tuple[nn.Module, dict]:
    """A skill encoder from ``<root>/<name>``, built from its registered :class:`SkillSpec`."""
    if name not in SKILLS:
        raise KeyError(f"unknown skill {name!r}; registered skills: {', '.join(sorted(SKILLS)) or '(none)'}")
    spec = SKILLS[name]
    root = _root(root)
    stem = root / name
    try:
        module, manifest = load_module(stem, lambda m: spec.build(m["config"]))
    except MissingCheckpointError as e:
        raise MissingCheckpointError(
            f"skill {name!r} has no checkpoint yet (looked for {stem}.json and {stem}.safetensors); "
            f"train and export it, or point ${ENV_VAR} at a folder that has it"
        ) from e
    if manifest["kind"] != "skill":
        raise CheckpointError(f"{stem}.json: kind is {manifest['kind']!r}, expected 'skill'")
    condition = manifest.get("condition", spec.condition)
    if condition != spec.condition:
        raise CheckpointError(f"{stem}.json: condition {condition!r} does not match skill {name!r} ({spec.condition!r})")
    if frozen:
        module.eval()
        module.requires_grad_(False)
    return module, manifest


def check_compatible(decoder_manifest: Mapping[str, Any], *skill_manifests: Mapping[str, Any]) -> None:
    """Raise :class:`CheckpointError` naming every skill not trained against this decoder."""
    fp = decoder_manifest.get("fingerprint")
    if not isinstance(fp, str) or not fp:
        raise CheckpointError(f'decoder manifest {decoder_manifest.get("name", "?")!r} has no "fingerprint"')
    bad = []
    for m in skill_manifests:
        skill_fp = m.get("decoder_fingerprint")
        if skill_fp != fp:
            shown = str(skill_fp)[:12] if skill_fp else "none"
            bad.append(f"{m.get('name', '?')} (decoder {shown})")
    if bad:
        raise CheckpointError(
            f"skill(s) trained against a different shared decoder than {decoder_manifest.get('name', '?')} "
            f"(fingerprint {fp[:12]}): " + ", ".join(bad)
        )


def available(root: Path | str | None = None) -> dict[str, dict]:
    """``name -> manifest`` for every checkpoint (both files present, manifest readable) in ``root``."""
    root = _root(root)
    out: dict[str, dict] = {}
    if not root.is_dir():
        return out
    for manifest_path in sorted(root.glob("*.json")):
        stem = manifest_path.with_suffix("")
        weights_path, _ = checkpoint_paths(stem)
        if not weights_path.is_file():
            continue
        try:
            manifest = json.loads(manifest_path.read_text())
        except (OSError, json.JSONDecodeError, UnicodeDecodeError):
            continue
        if isinstance(manifest, dict) and manifest.get("kind") in ("decoder", "skill"):
            out[stem.name] = manifest
    return out


def export_tracking(
    root: Path | str, encoder: TrackingEncoder, decoder: SharedDecoder, manifest_common: Mapping[str, Any]
) -> None:
    """Save ``decoder`` as ``shared_decoder`` and ``encoder`` as ``tracking`` in ``root``.

    ``manifest_common`` (data, training, metrics, ...) goes into both manifests; ``name``,
    ``kind``, ``config`` and ``decoder_fingerprint`` are set here, ``observation`` and
    ``created`` are filled in unless given.
    """
    root = Path(root)
    ecfg, dcfg = encoder.config, decoder.config
    if ecfg.latent_dim != dcfg.latent_dim or list(encoder.part_names) != list(decoder.part_names):
        raise ValueError(
            f"encoder (latent {ecfg.latent_dim}, parts {encoder.part_names}) does not fit the decoder "
            f"(latent {dcfg.latent_dim}, parts {decoder.part_names})"
        )
    common = dict(manifest_common)
    observation = {
        "proprio": PROPRIO_DIM,
        "goal_frame": GOAL_FRAME_DIM,
        "future_frames": ecfg.future_frames,
        "prev_action": NUM_DOFS,
        "latent_dim": dcfg.latent_dim,
        "num_parts": dcfg.num_parts,
        "parts": list(decoder.part_names),
        **dict(common.pop("observation", None) or {}),
    }
    common.setdefault("created", datetime.now(timezone.utc).isoformat(timespec="seconds"))
    common["observation"] = observation
    for key in ("name", "kind", "condition", "config", "decoder_fingerprint", "fingerprint", "weights_sha256"):
        common.pop(key, None)

    save_module(root / DECODER_NAME, decoder, {**common, "name": DECODER_NAME, "kind": "decoder", "config": dcfg.to_dict()})
    save_module(
        root / "tracking",
        encoder,
        {
            **common,
            "name": "tracking",
            "kind": "skill",
            "condition": TrackingEncoder.condition,
            "config": ecfg.to_dict(),
            "decoder_fingerprint": decoder.fingerprint(),
        },
    )
