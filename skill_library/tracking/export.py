"""Exporting stage 1: the shared decoder and the tracking encoder as safetensors checkpoints."""

from __future__ import annotations

from collections.abc import Mapping
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from hetskills_runtime.character.skeleton import NUM_DOFS
from hetskills_runtime.decoder import SharedDecoder
from hetskills_runtime.sim.observations import GOAL_FRAME_DIM, PROPRIO_DIM
from hetskills_runtime.skills import DECODER_NAME, save_module

from .encoder import TrackingEncoder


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
