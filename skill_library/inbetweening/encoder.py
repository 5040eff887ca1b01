"""The in-betweening skill's encoder (``F^moc`` for in-betweening, paper appendix "Motion in-betweening").

``z_p = F_p(s_t, a_{t-1}, H_t, g_t)`` for each body part p, deterministic, ``latent_dim`` each: two
part-wise Transformer encoders, the text-to-motion encoder's (:class:`~skill_library.text_to_motion.encoder.TextToMotionEncoder`,
whose blocks run unchanged) with the *keyframe token* in the place of the language token. It reads
the observation groups (sizes from :func:`observation_sizes`):

* ``proprioception`` (N, 289): ``s_t``;
* ``history`` (N, 69): the previous action ``a_{t-1}``;
* ``goal`` (N, 433): the next keyframe's pose and its time offset (:func:`~skill_library.inbetweening.goal.keyframe_goal`),
  one token shared by both parts;
* ``memory`` (N, 3 * 289): ``H_t``, three history frames uniformly sampled from a 30-step window,
  oldest first (``s_{t-30}, s_{t-20}, s_{t-10}``, :class:`~skill_library.text_to_motion.history.StateHistory`).

Tokens per part: ``[state (s_t, a_{t-1}), keyframe, history_1 .. history_3]``, 256-d. The keyframe
features are normalised by their own :class:`~hetskills_runtime.normalizer.RunningNorm`
(``goal_norm``; the language token was not normalised), updated with the other two through
:meth:`InbetweeningEncoder.update_normalizers`.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict, dataclass

from torch import Tensor

from hetskills_runtime.character.skeleton import NUM_DOFS
from hetskills_runtime.normalizer import RunningNorm
from hetskills_runtime.sim.observations import PROPRIO_DIM
from skill_library.text_to_motion.encoder import MEMORY_GROUP, TextToMotionEncoder, TextToMotionEncoderConfig

from .goal import KEYFRAME_GOAL_DIM


@dataclass
class InbetweeningEncoderConfig:
    num_parts: int = 2
    latent_dim: int = 64
    token_dim: int = 256  # the paper: "Transformer-based prior modules embed all input tokens into 256-d"
    layers: int = 2
    heads: int = 4
    feedforward: int = 512
    history_frames: int = 3  # the paper: 3 historical poses ...
    history_window: int = 30  # ... uniformly sampled from a 30-step window
    activation: str = "gelu"

    __post_init__ = TextToMotionEncoderConfig.__post_init__  # the same checks
    num_tokens = TextToMotionEncoderConfig.num_tokens  # state, keyframe, history frames

    @property
    def text_dim(self) -> int:
        """Input size of the second token (the language token's place in the shared blocks): the keyframe goal."""
        return KEYFRAME_GOAL_DIM

    residual_future = False  # the text-to-motion ablation does not apply

    def to_dict(self) -> dict:
        return asdict(self)


def observation_sizes(config: InbetweeningEncoderConfig | None = None) -> dict[str, int]:
    """Size of every observation group the encoder reads."""
    cfg = config or InbetweeningEncoderConfig()
    return {"proprioception": PROPRIO_DIM, "goal": KEYFRAME_GOAL_DIM, "history": NUM_DOFS, MEMORY_GROUP: cfg.history_frames * PROPRIO_DIM}


class InbetweeningEncoder(TextToMotionEncoder):
    condition = "inbetweening"

    def __init__(self, config: InbetweeningEncoderConfig | None = None):
        super().__init__(config or InbetweeningEncoderConfig())
        self.goal_norm = RunningNorm(KEYFRAME_GOAL_DIM)

    def observation_sizes(self) -> dict[str, int]:
        return observation_sizes(self.config)

    def update_normalizers(self, obs: Mapping[str, Tensor]) -> None:
        super().update_normalizers(obs)
        self.goal_norm.update(obs["goal"].detach())

    def forward(self, obs: Mapping[str, Tensor]) -> dict[str, Tensor]:
        self._check(obs)
        state = self.state_norm(self._state(obs))
        frames = self.history_norm(self._frames(obs))
        keyframe = self.goal_norm(obs["goal"])
        return {p: enc(state, keyframe, frames) for p, enc in self.encoders.items()}
