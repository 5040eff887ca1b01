"""The text-to-motion skill as the runtime sees it: units follow a prompt (one, or one per body part).

``begin`` embeds the unit's prompts with the frozen text encoder (arm and body may differ) and
starts the history the encoder remembers: the character's current state repeated (the executor
keeps no state history across units). ``goal`` gives the proprioception, the embeddings and the six
history frames; the unit has no schedule of its own and no reference to lose, so it ends by its
Terminate predicate (``duration``, a task predicate or ``never``) or a fall. Surviving it says
nothing of whether the motion followed the prompt, so after each attempt ``judge`` scores that: the
text match of :mod:`.text_match` (the prompt's rank among 32 captions by the shipped retrieval
evaluator; the body prompt where arm and body differ).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor, nn

from hetskills_runtime.program.models import TextToMotionUnit
from hetskills_runtime.sim.observations import PROPRIO_DIM, proprioception
from hetskills_runtime.skills import Skill, UnitContext, UnitStatus

from .encoder import TextToMotionEncoder, TextToMotionEncoderConfig
from .history import StateHistory

_TEXT_ENCODER = None


def text_encoder():
    """The frozen text encoder, loaded once per process."""
    global _TEXT_ENCODER
    if _TEXT_ENCODER is None:
        from .text_encoder import TextEncoder

        _TEXT_ENCODER = TextEncoder()
    return _TEXT_ENCODER


@dataclass
class PromptCondition:
    text: Tensor  # (n, parts * 384): each part's prompt embedding, in the decoder's part order
    history: StateHistory
    last: Tensor  # (n, 289) the proprioception goal() saw last


def prompt_embeddings(arm: str, body: str, n: int, num_parts: int) -> Tensor:
    """(n, num_parts * 384): the arm prompt for the arm part, the body prompt for the others (one part: the body's)."""
    from hetskills_runtime.character.skeleton import part_dof_indices

    vectors = text_encoder().encode([arm, body])
    parts = [vectors[0] if name == "arm" else vectors[1] for name in part_dof_indices(num_parts)]
    return torch.cat(parts).expand(n, -1).clone()


class TextToMotionSkill(Skill):
    name = "text_to_motion"
    unit_model = TextToMotionUnit
    encoder_config = TextToMotionEncoderConfig
    condition = TextToMotionEncoder.condition

    def encoder_class(self) -> type[nn.Module]:
        return TextToMotionEncoder

    def begin(self, unit: TextToMotionUnit, context: UnitContext) -> PromptCondition:
        cfg = context.encoder.config if context.encoder is not None else TextToMotionEncoderConfig()
        state = context.state
        n = state.body_pos.shape[0]
        now = proprioception(state.body_pos, state.body_rot, state.body_vel, state.body_angvel)
        history = StateHistory(n, PROPRIO_DIM, cfg.history_window, cfg.history_frames)
        history.fill_constant(torch.arange(n), now)
        text = prompt_embeddings(unit.condition.arm, unit.condition.body, n, cfg.num_parts)
        return PromptCondition(text, history, now)

    def goal(self, state, condition: PromptCondition, t: float) -> dict[str, Tensor]:
        now = proprioception(state.body_pos, state.body_rot, state.body_vel, state.body_angvel)
        if t > 0:  # the state of the step before joins the history (as in training)
            condition.history.push(condition.last)
        condition.last = now
        return {"proprioception": now, "goal": condition.text, "memory": condition.history.sample()}

    def status(self, state, condition: PromptCondition, t: float) -> UnitStatus:
        n = state.body_pos.shape[0]
        none = torch.zeros(n, dtype=torch.bool)
        return UnitStatus(schedule_complete=none, lost=none.clone())

    def judge(self, unit: TextToMotionUnit, body_pos: Tensor, dt: float, lengths: Tensor) -> list[dict | None] | None:
        """The text match of each episode's motion (:class:`.text_match.TextMatchJudge`; None without an evaluator)."""
        if getattr(self, "_text_match", None) is None:
            from .text_match import TextMatchJudge

            self._text_match = TextMatchJudge()  # the evaluator and the distractors' embeddings, loaded once
        return self._text_match.judge(unit.condition.body, body_pos, dt, lengths)

    def evaluation(self):
        from . import eval as evaluation

        return evaluation
