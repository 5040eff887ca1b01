"""The path-follow skill's encoder: the frozen language prior and the trained gates and residuals, one checkpoint.

``PathFollowEncoder(config)(obs) -> {part: z_hat_p}``: the generic
:class:`~skill_library.language_guided.LanguageGuidedEncoder` under the condition ``path_follow``. Its task
observation is the target now and ``future_points - 1`` previews (``task_dim = 2 * future_points``, 10).
"""

from __future__ import annotations

from dataclasses import dataclass

from skill_library.language_guided import LanguageGuidedEncoder, LanguageGuidedEncoderConfig


@dataclass
class PathFollowEncoderConfig(LanguageGuidedEncoderConfig):
    """The generic config; ``task_dim`` defaults to 10 (2 x 5 future points)."""


class PathFollowEncoder(LanguageGuidedEncoder):
    condition = "path_follow"
    config_class = PathFollowEncoderConfig
