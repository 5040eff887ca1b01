"""The runtime's skill registry and where skill checkpoints live.

Skills register themselves (:func:`register`); the runtime finds the skill packages through the
``hetskills.skills`` entry points (``pyproject.toml``; the ``skill_library`` package is one), each
a callable that registers its skills and may name the folder its shipped checkpoints sit in, so
the runtime never imports a skill package by name.

Checkpoints sit in one folder:

``<root>/shared_decoder.{safetensors,json}``  the frozen shared decoder (kind ``decoder``)
``<root>/<skill>.{safetensors,json}``         one per skill (kind ``skill``)

``root`` is ``$HETSKILLS_SKILLS`` when set, else the shipped folder a skill package declared.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from importlib.metadata import entry_points
from pathlib import Path
from typing import Any

from ..decoder import DecoderConfig, SharedDecoder
from .base import Skill
from .checkpoints import CheckpointError, MissingCheckpointError, checkpoint_paths, load_module

DECODER_NAME = "shared_decoder"
ENV_VAR = "HETSKILLS_SKILLS"
ENTRY_POINT_GROUP = "hetskills.skills"

_SKILLS: dict[str, Skill] = {}
_SHIPPED: list[Path] = []
_plugins_loaded = False


def register(skill: Skill, *, replace: bool = False) -> Skill:
    """Add a skill; registering another skill under a taken name needs ``replace=True``."""
    if skill.name == DECODER_NAME:
        raise ValueError(f"{DECODER_NAME!r} is reserved for the shared decoder")
    old = _SKILLS.get(skill.name)
    if old is not None and type(old) is not type(skill) and not replace:
        raise ValueError(f"skill {skill.name!r} is already registered ({old!r}); pass replace=True to override")
    _SKILLS[skill.name] = skill
    return skill


def unregister(name: str) -> None:
    _SKILLS.pop(name, None)


def add_shipped_dir(path: Path | str) -> None:
    """A folder of shipped checkpoints (the root when ``$HETSKILLS_SKILLS`` is unset; the first one added wins)."""
    path = Path(path)
    if path not in _SHIPPED:
        _SHIPPED.append(path)


def load_plugins() -> None:
    """Runs every ``hetskills.skills`` entry point once (each registers its package's skills)."""
    global _plugins_loaded
    if _plugins_loaded:
        return
    _plugins_loaded = True
    for ep in sorted(entry_points(group=ENTRY_POINT_GROUP), key=lambda e: e.name):
        ep.load()(register=register, add_shipped_dir=add_shipped_dir)


def skills() -> dict[str, Skill]:
    """Every registered skill by name (the entry points loaded first)."""
    load_plugins()
    return dict(_SKILLS)


def get(name: str) -> Skill:
    known = skills()
    if name not in known:
        raise KeyError(f"unknown skill {name!r}; registered skills: {', '.join(sorted(known)) or '(none)'}")
    return known[name]


def shipped_dir() -> Path | None:
    load_plugins()
    return _SHIPPED[0] if _SHIPPED else None


def checkpoint_root() -> Path:
    env = os.environ.get(ENV_VAR)
    if env:
        return Path(env).expanduser()
    shipped = shipped_dir()
    if shipped is None:
        raise MissingCheckpointError(f"no skill package declares a checkpoint folder; set ${ENV_VAR}")
    return shipped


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


def load_skill(name: str, root: Path | str | None = None, *, frozen: bool = False):
    """A skill encoder from ``<root>/<name>``, built by its registered :class:`Skill`."""
    skill = get(name)
    root = _root(root)
    stem = root / name
    try:
        module, manifest = load_module(stem, lambda m: skill.build_encoder(m["config"]))
    except MissingCheckpointError as e:
        raise MissingCheckpointError(
            f"skill {name!r} has no checkpoint yet (looked for {stem}.json and {stem}.safetensors); "
            f"train and export it, or point ${ENV_VAR} at a folder that has it"
        ) from e
    if manifest["kind"] != "skill":
        raise CheckpointError(f"{stem}.json: kind is {manifest['kind']!r}, expected 'skill'")
    condition = manifest.get("condition", skill.condition)
    if condition != skill.condition:
        raise CheckpointError(f"{stem}.json: condition {condition!r} does not match skill {name!r} ({skill.condition!r})")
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


def trained_sim_config(manifest: Mapping[str, Any]):
    """The :class:`~hetskills_runtime.sim.model.SimConfig` a checkpoint was trained in (its manifest's
    ``training.config``, flat or under ``env``), or None when the manifest has none that still fits."""
    from ..config import from_dict
    from ..sim.model import SimConfig

    config = (manifest.get("training") or {}).get("config") or {}
    sim = (config.get("env") or config).get("sim") if isinstance(config, dict) else None
    if not isinstance(sim, dict):
        return None
    try:
        return from_dict(SimConfig, sim, where=f"{manifest.get('name', '?')}.json training.config.sim")
    except (ValueError, TypeError):
        return None


def available(root: Path | str | None = None) -> dict[str, dict]:
    """``name -> manifest`` for every checkpoint (both files present, manifest readable) in ``root``."""
    try:
        root = _root(root)
    except MissingCheckpointError:
        return {}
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
