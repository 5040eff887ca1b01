"""The checkpoint format shared by the decoder and every skill encoder.

A checkpoint is two files side by side, named after one *stem* (``<root>/tracking``):

``<stem>.safetensors``
    The module's full ``state_dict`` (parameters **and** persistent buffers such as the
    :class:`~hetskills_runtime.normalizer.RunningNorm` statistics), CPU tensors, written with
    :func:`safetensors.torch.save`.
``<stem>.json``
    The *manifest*: pretty-printed JSON describing what the weights are.

Manifest schema (format_version 1)::

    {
      "format_version": 1,                 # added by save_module
      "name": "tracking",                  # required: checkpoint / skill name
      "kind": "decoder" | "skill",         # required
      "condition": "tracking",             # skills: the condition type the encoder reads
      "config": {...},                     # required: dataclass dict of the module config
                                           #   (DecoderConfig / TrackingEncoderConfig / ...),
                                           #   the factory builds the architecture from it
      "observation": {                     # dims the module was trained with
        "proprio": 289, "goal_frame": 576, "future_frames": 2, "prev_action": 69,
        "latent_dim": 64, "num_parts": 2, "parts": ["upper", "lower"]
      },
      "decoder_fingerprint": "<sha256>",   # required for skills: the "fingerprint" of the
                                           #   shared decoder they were trained against
      "data": {"library": "...", "clips": 123, "split": "train", "clip_ids": [...]},
      "training": {"steps": ..., "iterations": ..., "wall_time_s": ..., "machine": ...,
                   "device": ..., "seed": ..., "config": {...}},
      "metrics": {...},
      "created": "2025-01-01T00:00:00+00:00",  # ISO 8601
      "weights_sha256": "<sha256>",        # added by save_module: sha256 of the .safetensors bytes
      "fingerprint": "<sha256>"            # added by save_module: weights_fingerprint(state_dict)
    }

Only ``name``, ``kind``, ``config`` (and ``decoder_fingerprint`` for skills) are validated;
any other key is kept as is. Both files are written atomically (temporary file in the same
folder, then :func:`os.replace`), weights first, manifest last.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import tempfile
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import torch
from safetensors import SafetensorError
from safetensors.torch import load as st_load
from safetensors.torch import save as st_save
from torch import nn

from ..decoder import weights_fingerprint

FORMAT_VERSION = 1
KINDS = ("decoder", "skill", "baseline")  # baseline: a training baseline's policy (stage 4's scratch PPO), never loaded as a skill

__all__ = [
    "FORMAT_VERSION",
    "KINDS",
    "CheckpointError",
    "MissingCheckpointError",
    "checkpoint_paths",
    "load_module",
    "read_manifest",
    "save_module",
    "validate_manifest",
]


class CheckpointError(RuntimeError):
    """A checkpoint is missing, damaged, or does not fit the module asked for."""


class MissingCheckpointError(CheckpointError):
    """Neither file of a checkpoint exists."""


def checkpoint_paths(path: Path | str) -> tuple[Path, Path]:
    """``(<path>.safetensors, <path>.json)`` for a stem (suffixes are appended, never replaced)."""
    path = Path(path)
    return path.with_name(path.name + ".safetensors"), path.with_name(path.name + ".json")


def _json_default(obj: Any) -> Any:
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return dataclasses.asdict(obj)
    if isinstance(obj, Path):
        return str(obj)
    if isinstance(obj, torch.Tensor):
        return obj.detach().cpu().tolist()
    if hasattr(obj, "tolist"):  # numpy arrays and scalars
        return obj.tolist()
    if isinstance(obj, (set, frozenset, tuple)):
        return list(obj)
    raise TypeError(f"manifest value of type {type(obj).__name__} is not JSON serialisable: {obj!r}")


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _atomic_write(target: Path, data: bytes) -> None:
    fd, tmp = tempfile.mkstemp(dir=target.parent, prefix=f".{target.name}.", suffix=".tmp")
    try:
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp's 0600 would hide shared checkpoints from other users
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, target)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise


def validate_manifest(manifest: Mapping[str, Any], source: str = "manifest") -> None:
    """Check the keys this format relies on; raise :class:`CheckpointError` naming ``source``."""
    if not isinstance(manifest, Mapping):
        raise CheckpointError(f"{source}: manifest must be a JSON object, got {type(manifest).__name__}")
    problems = []
    if not isinstance(manifest.get("name"), str) or not manifest.get("name"):
        problems.append('"name" must be a non-empty string')
    if manifest.get("kind") not in KINDS:
        problems.append(f'"kind" must be one of {list(KINDS)}, got {manifest.get("kind")!r}')
    if not isinstance(manifest.get("config"), Mapping):
        problems.append('"config" must be an object (the module config as a dict)')
    if manifest.get("kind") == "skill":
        fp = manifest.get("decoder_fingerprint")
        if not isinstance(fp, str) or not fp:
            problems.append('skills need "decoder_fingerprint" (the fingerprint of their shared decoder)')
    version = manifest.get("format_version", FORMAT_VERSION)
    if not isinstance(version, int) or version > FORMAT_VERSION:
        problems.append(f"format_version {version!r} is newer than this code understands ({FORMAT_VERSION})")
    if problems:
        raise CheckpointError(f"{source}: invalid manifest: " + "; ".join(problems))


def save_module(path: Path | str, module: nn.Module, manifest: Mapping[str, Any]) -> Path:
    """Write ``<path>.safetensors`` and ``<path>.json``; return the ``.safetensors`` path.

    ``manifest`` is not modified; the written copy gains ``format_version``,
    ``weights_sha256`` and ``fingerprint`` (and ``config`` from ``module.config`` when absent).
    """
    weights_path, manifest_path = checkpoint_paths(path)
    weights_path.parent.mkdir(parents=True, exist_ok=True)

    state = {k: v.detach().cpu().clone().contiguous() for k, v in module.state_dict().items()}
    out = dict(manifest)
    if "config" not in out and dataclasses.is_dataclass(getattr(module, "config", None)):
        out["config"] = dataclasses.asdict(module.config)
    # round-trip through JSON now so the config is a plain dict before validation
    out = json.loads(json.dumps(out, default=_json_default))
    out["format_version"] = FORMAT_VERSION
    validate_manifest(out, manifest_path.name)

    blob = st_save(state, metadata={"format_version": str(FORMAT_VERSION), "name": out["name"], "kind": out["kind"]})
    out["weights_sha256"] = hashlib.sha256(blob).hexdigest()
    out["fingerprint"] = weights_fingerprint(state)
    text = json.dumps(out, indent=2, default=_json_default) + "\n"

    _atomic_write(weights_path, blob)
    _atomic_write(manifest_path, text.encode())
    return weights_path


def read_manifest(path: Path | str) -> dict[str, Any]:
    """Read and validate ``<path>.json`` (``path`` is the stem)."""
    _, manifest_path = checkpoint_paths(path)
    if not manifest_path.is_file():
        raise CheckpointError(f"{manifest_path}: manifest not found")
    try:
        manifest = json.loads(manifest_path.read_text())
    except OSError as e:
        raise CheckpointError(f"{manifest_path}: cannot read the manifest ({e.strerror or e})") from e
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise CheckpointError(f"{manifest_path}: manifest is damaged (not valid JSON: {e}); re-export or re-download it") from e
    validate_manifest(manifest, str(manifest_path))
    return manifest


def record_metrics(path: Path | str, key: str, metrics: Mapping[str, Any]) -> dict[str, Any]:
    """Set ``manifest["metrics"][key] = metrics`` in ``<path>.json`` (atomically); the weights
    and their hashes are untouched. Returns the updated manifest."""
    _, manifest_path = checkpoint_paths(path)
    manifest = read_manifest(path)
    manifest.setdefault("metrics", {})[key] = dict(metrics)
    _atomic_write(manifest_path, (json.dumps(manifest, indent=2, default=_json_default) + "\n").encode())
    return manifest


def _few(keys: list[str], n: int = 5) -> str:
    shown = ", ".join(keys[:n])
    return shown + (f", ... ({len(keys)} in all)" if len(keys) > n else "")


def load_module(
    path: Path | str, module_factory: Callable[[dict[str, Any]], nn.Module]
) -> tuple[nn.Module, dict[str, Any]]:
    """Load a checkpoint written by :func:`save_module`.

    Checks the weights' sha256 against the manifest, builds ``module_factory(manifest)``,
    loads the state dict strictly, and checks the manifest's ``fingerprint`` when present.
    Every failure is a :class:`CheckpointError` naming the file concerned.
    """
    weights_path, manifest_path = checkpoint_paths(path)
    if not weights_path.exists() and not manifest_path.exists():
        raise MissingCheckpointError(f"no checkpoint at {Path(path)} (neither {weights_path.name} nor {manifest_path.name})")
    manifest = read_manifest(path)
    if not weights_path.is_file():
        raise CheckpointError(f"{weights_path}: weights file not found (its manifest {manifest_path.name} exists)")

    try:
        blob = weights_path.read_bytes()
    except OSError as e:
        raise CheckpointError(f"{weights_path}: cannot read the weights ({e.strerror or e})") from e
    expected = manifest.get("weights_sha256")
    if not isinstance(expected, str):
        raise CheckpointError(f'{manifest_path}: manifest has no "weights_sha256"; re-export it')
    if hashlib.sha256(blob).hexdigest() != expected:
        raise CheckpointError(
            f"{weights_path}: file is damaged or truncated (sha256 mismatch with {manifest_path.name}); "
            "re-export or re-download it"
        )
    try:
        state = st_load(blob)
    except (SafetensorError, ValueError, OSError) as e:
        raise CheckpointError(f"{weights_path}: not a readable safetensors file ({e})") from e

    try:
        module = module_factory(manifest)
    except Exception as e:
        raise CheckpointError(f"{manifest_path}: cannot build the module from its config ({type(e).__name__}: {e})") from e

    expected_keys = set(module.state_dict())
    missing = sorted(expected_keys - set(state))
    unexpected = sorted(set(state) - expected_keys)
    if missing or unexpected:
        parts = []
        if missing:
            parts.append(f"missing keys: {_few(missing)}")
        if unexpected:
            parts.append(f"unexpected keys: {_few(unexpected)}")
        raise CheckpointError(f"{weights_path.name} does not fit the module built from {manifest_path.name}: " + "; ".join(parts))
    try:
        module.load_state_dict(state, strict=True)
    except RuntimeError as e:  # shape mismatches
        raise CheckpointError(f"{weights_path.name} does not fit the module built from {manifest_path.name}: {e}") from e

    fingerprint = manifest.get("fingerprint")
    if fingerprint is not None:
        actual = weights_fingerprint(module.state_dict())
        if actual != fingerprint:
            raise CheckpointError(
                f"{manifest_path.name}: fingerprint {str(fingerprint)[:12]} does not match the weights in "
                f"{weights_path.name} ({actual[:12]}); the manifest was edited or belongs to other weights"
            )
    return module, manifest
