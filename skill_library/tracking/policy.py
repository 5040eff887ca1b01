"""The tracking encoder and the shared decoder as one policy: observation groups -> PD targets."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import torch
from torch import Tensor, nn

from hetskills_runtime.decoder import DecoderConfig, SharedDecoder
from hetskills_runtime.sim.model import SimConfig

from .encoder import TrackingEncoder, TrackingEncoderConfig, duplicate_first_frame


class TrackingPolicy(nn.Module):
    """``(mean PD targets, concatenated latents)`` of an observation (groups proprioception, goal, history)."""

    def __init__(self, encoder: TrackingEncoder, decoder: SharedDecoder):
        super().__init__()
        self.encoder, self.decoder = encoder, decoder
        self.num_parts = len(decoder.part_names)
        self.sim_config: SimConfig | None = None  # the simulation it was trained in, when known

    def forward(self, obs: Mapping[str, Tensor]) -> tuple[Tensor, Tensor]:
        latents = self.encoder(obs)
        action = self.decoder(obs["proprioception"], latents)
        return action, torch.cat([latents[p] for p in self.decoder.part_names], dim=-1)

    def update_normalizers(self, obs: Mapping[str, Tensor], decoder: bool = True) -> None:
        if decoder:  # False: the decoder is frozen, its input statistics too
            self.decoder.proprio_norm.update(obs["proprioception"])
        self.encoder.input_norm.update(self.encoder.inputs(obs))


def one_step(obs: Mapping[str, Tensor], future_frames: int) -> dict[str, Tensor]:
    """1-step inference: the goal's first frame duplicated into every slot."""
    return {**obs, "goal": duplicate_first_frame(obs["goal"], future_frames)}


def policy_from_checkpoint(path: str | Path) -> TrackingPolicy:
    """The policy of a stage-1 trainer checkpoint (``checkpoint.pt`` or a committed resume point), in
    eval mode, built from the networks its saved config names; ``sim_config`` is the run's.
    Raises :class:`FileNotFoundError` for a missing file, :class:`ValueError` for an unusable one."""
    path = Path(path)
    if path.is_dir():
        path = path / "checkpoint.pt"
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no trainer checkpoint here")
    try:
        state = torch.load(path, map_location="cpu", weights_only=False)
        config = state["config"]
        model = config.get("model", config)  # the config tree keeps the networks under "model"
        policy = TrackingPolicy(TrackingEncoder(TrackingEncoderConfig(**model["encoder"])), SharedDecoder(DecoderConfig(**model["decoder"])))
        policy.load_state_dict(state["policy"])
        sim = (config.get("env") or config).get("sim")
    except (KeyError, RuntimeError, ValueError, TypeError, OSError, EOFError, AttributeError) as exc:
        raise ValueError(f"{path}: not a usable tracking checkpoint ({str(exc).splitlines()[0] if str(exc) else type(exc).__name__})") from exc
    policy.sim_config = sim_config_from(sim, f"{path}: config.sim")
    return policy.eval()


def sim_config_from(data, where: str) -> SimConfig | None:
    """A :class:`SimConfig` from a saved dict (None when there is none or it no longer fits)."""
    if not isinstance(data, dict):
        return None
    from hetskills_runtime.config import from_dict

    try:
        return from_dict(SimConfig, data, where=where)
    except (ValueError, TypeError):
        return None


def policy_from_skills(root: str | Path | None = None) -> TrackingPolicy:
    """The shared decoder and the tracking skill from a skill folder (default: the registry's root),
    checked to belong together; ``sim_config`` from the skill's manifest. Raises the registry's
    ``CheckpointError`` / ``MissingCheckpointError``."""
    from hetskills_runtime.skills import check_compatible, load_decoder, load_skill
    from hetskills_runtime.skills.registry import trained_sim_config

    decoder, decoder_manifest = load_decoder(root, frozen=True)
    encoder, skill_manifest = load_skill("tracking", root)
    check_compatible(decoder_manifest, skill_manifest)
    policy = TrackingPolicy(encoder, decoder)
    policy.sim_config = trained_sim_config(skill_manifest)
    return policy.eval()
