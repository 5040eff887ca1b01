"""The HSI encoder over the frozen shared decoder: ``policy(obs) -> (mean PD targets, latents)``, what PPO takes."""

from __future__ import annotations

from skill_library.inbetweening.policy import InbetweeningPolicy


class SceneInteractionPolicy(InbetweeningPolicy):
    """``(PD targets, concatenated latents)`` from proprioception, history, goal (the keyframe), memory;
    only the encoder's normalizers move (the decoder is frozen)."""

    def update_normalizers(self, obs) -> None:
        self.encoder.update_normalizers(obs)
