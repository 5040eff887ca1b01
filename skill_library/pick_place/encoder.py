"""The pick-and-place skills' encoders: the generic language-guided encoder under each stage's condition.

Each is :class:`~skill_library.language_guided.LanguageGuidedEncoder` (the frozen prior with its prompt
embeddings, the trained gates and residuals); ``task_dim`` defaults to its task's ``task`` group:
pick-up 20 (the box 15, the source platform 5), carry-to 30 (the box 15, 5 path targets 10, the target
platform 5), put-down 20 (the box 15, the target platform 5).
"""

from __future__ import annotations

from dataclasses import dataclass

from skill_library.language_guided import LanguageGuidedEncoder, LanguageGuidedEncoderConfig


@dataclass
class PickUpEncoderConfig(LanguageGuidedEncoderConfig):
    task_dim: int = 20


@dataclass
class CarryToEncoderConfig(LanguageGuidedEncoderConfig):
    task_dim: int = 30


@dataclass
class PutDownEncoderConfig(LanguageGuidedEncoderConfig):
    task_dim: int = 20


class PickUpEncoder(LanguageGuidedEncoder):
    condition = "pick_up"
    config_class = PickUpEncoderConfig


class CarryToEncoder(LanguageGuidedEncoder):
    condition = "carry_to"
    config_class = CarryToEncoderConfig


class PutDownEncoder(LanguageGuidedEncoder):
    condition = "put_down"
    config_class = PutDownEncoderConfig


# The paper's instruction set for pick-and-place, all three stages (appendix table "instructions").
PICK_PLACE_ARM_PROMPTS: tuple[str, ...] = (
    "a man lifts something on his left and places it down on his right",  # Lift
    "the person is moving or carrying something",  # Carry
)
PICK_PLACE_BODY_PROMPTS: tuple[str, ...] = (
    "a person walks to his right",  # Right
    "the person was walking forward then turn left",  # Left
    "a man stands still",  # Stand
)


def padded_prompts(arm: list[str], body: list[str]) -> tuple[list[str], list[str]]:
    """The arm and body sets at one size M (the mixture has one M for every part): the shorter set repeats its last
    prompt. A repeated candidate leaves the set of latents the softmax gate can mix (the convex hull) unchanged."""
    m = max(len(arm), len(body))
    return (list(arm) + [arm[-1]] * (m - len(arm)) if arm else [], list(body) + [body[-1]] * (m - len(body)) if body else [])
