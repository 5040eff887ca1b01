"""The strike skill's encoder: the frozen language prior under the kick or push prompts and the trained gates and residuals.

``StrikeEncoder(config)(obs) -> {part: z_hat_p}``: the generic
:class:`~skill_library.language_guided.LanguageGuidedEncoder` under the condition ``strike``. Its config
records the ``style`` (``kick`` or ``push``) whose prompts (:data:`STRIKE_PROMPTS`, the paper's table
"instructions", the same for arm and body) it was trained with; the task observation is the target's
base and up axis in the heading frame (``task_dim`` 6).
"""

from __future__ import annotations

from dataclasses import dataclass

from skill_library.language_guided import LanguageGuidedEncoder, LanguageGuidedEncoderConfig

__all__ = ["STRIKE_PROMPTS", "STRIKE_STYLES", "StrikeEncoder", "StrikeEncoderConfig"]

# The paper's instruction sets for strike (appendix table "instructions"): the same three for arm and body.
STRIKE_PROMPTS: dict[str, tuple[str, ...]] = {
    "kick": ("a person does a high kick with their right leg",
             "this person kicked with their right leg",
             "a man runs forward fast"),
    "push": ("a person pushes something forward with both hands",
             "a person walks up to an object and shoves it",
             "a man runs forward fast"),
}
STRIKE_STYLES = tuple(STRIKE_PROMPTS)


@dataclass
class StrikeEncoderConfig(LanguageGuidedEncoderConfig):
    task_dim: int = 6
    style: str = ""  # kick or push: the prompt set it was trained with ("" = unknown)


class StrikeEncoder(LanguageGuidedEncoder):
    condition = "strike"
    config_class = StrikeEncoderConfig
