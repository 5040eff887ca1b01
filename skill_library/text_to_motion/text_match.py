"""Text match of a text-to-motion unit: did the simulated motion follow the prompt?

A unit "succeeds" when the character does not fall before its duration ends, which says nothing of
whether it did what the prompt asked. :class:`TextMatchJudge` scores that with the shipped retrieval
evaluator (:mod:`.retrieval`, our TMR-style dual encoder trained on this repository's library), in
the HumanML3D retrieval protocol's terms: each episode's motion ranks the unit's prompt among 32
candidate captions, the prompt and 31 fixed distractors (:data:`DISTRACTORS`), by cosine similarity
in the evaluator's space. The rank is 1 + the number of distractors scoring at least as high (ties
count against the prompt, as in :func:`.retrieval.retrieval_metrics`).

Choices:

* The distractors are a fixed list checked in here, not the library's test captions, so the score is
  the same with or without a motion library on disk (it works offline, from the shipped evaluator
  and text encoder alone). They are short captions in the library's style over diverse actions
  (walk, run, sit, wave, kick, punch, bow, jump, turn, crouch, cartwheel, ...). A distractor whose
  frozen MiniLM embedding is a near-duplicate of the prompt's (cosine >= :data:`NEAR_DUPLICATE`, the
  evaluator's training negative filter) would be a second right answer, so it is dropped and the
  next spare of the list takes its place: the candidates stay 32.
* A unit with split prompts (arm and body differ) is scored on its body prompt: the evaluator reads
  the whole body's motion (root, legs and arms) and was trained on whole-body captions.
* An episode with less than :data:`MIN_SECONDS` of motion (a short unit, or an early fall) gets no
  rank (``text_unscored`` says why): the evaluator was trained on crops of 2 s and more, and under a
  second there is hardly a motion to name. A fall ends the episode's motion; the motion up to it is
  scored.
* Without an evaluator (:class:`.retrieval.EvaluatorMissingError`) there is no verdict (None); the run
  goes on. The evaluator and the distractors' embeddings are loaded once per judge (the skill
  instance: once per process).
"""

from __future__ import annotations

import os
from typing import Any

import torch
from torch import Tensor

CANDIDATES = 32  # the HumanML3D batch: the prompt and 31 distractors
NEAR_DUPLICATE = 0.9  # frozen-embedding cosine at or above which a distractor counts as the prompt itself
MIN_SECONDS = 1.0  # less motion than this gets no rank

# The first 31 are the distractors; the rest are spares for those dropped as near-duplicates of a prompt.
DISTRACTORS: tuple[str, ...] = (
    "a person walks forward",
    "a person runs forward",
    "a person walks backwards",
    "a person sits down",
    "a person stands up from the seat",
    "a person waves the right hand",
    "a person waves goodbye with both hands",
    "a person kicks with the right leg",
    "a person punches forward",
    "a person bends forward in a bow",
    "a person jumps in place",
    "a person turns around",
    "a person crouches down",
    "a person performs a cartwheel",
    "a person lies down",
    "a person crawls on all fours",
    "a person gets up from the ground",
    "a person raises both hands",
    "a person raises the left hand",
    "a person stretches both arms out to the sides",
    "a person spins around",
    "a person steps sideways to the left",
    "a person walks and turns right",
    "a person dances in place",
    "a person jumps while swinging the arms up and down",
    "a person stands still",
    "a person falls down",
    "a person points the way with an arm",
    "a person jogs in a circle",
    "a person kneels on the ground",
    "a person pushes forward with both hands",
    # spares
    "a person takes a few steps forward and then turns left",
    "a person does a flip",
    "a person strikes with a fist",
    "a person raises the right hand",
    "a person walks slowly like an old man",
    "a person hops on one leg",
    "a person throws a ball",
    "a person climbs up stairs",
    "a person squats down and stands back up",
)


class TextMatchJudge:
    """Ranks a unit's prompt among 32 captions for each episode's motion (see the module doc)."""

    def __init__(self, evaluator_dir: str | os.PathLike | None = None, text_encoder=None):
        self.evaluator_dir = evaluator_dir  # None: the shipped evaluator
        self._text_encoder = text_encoder  # None: the skill's frozen encoder
        self._model: Any = None
        self._missing: str | None = None  # why there is no evaluator, once known
        self._pool: Tensor | None = None  # (len(DISTRACTORS), 384) frozen embeddings
        self._prompts: dict[str, tuple[Tensor, list[int]]] = {}  # prompt -> its evaluator embedding row and distractor indices

    def text_encoder(self):
        if self._text_encoder is None:
            from .skill import text_encoder

            self._text_encoder = text_encoder()
        return self._text_encoder

    def evaluator(self):
        """The retrieval model, or None without one (``missing`` then says why)."""
        if self._model is None and self._missing is None:
            from .retrieval import EvaluatorMissingError, load_evaluator

            try:
                with torch.random.fork_rng(devices=[]):  # building the model draws initial weights: leave the global stream as it was
                    self._model = load_evaluator(self.evaluator_dir)
            except EvaluatorMissingError as exc:
                self._missing = str(exc)
        return self._model

    @property
    def missing(self) -> str | None:
        return self._missing

    def candidates(self, prompt: str) -> tuple[Tensor, list[int]]:
        """(CANDIDATES or fewer, embed_dim) evaluator text rows, the prompt's first, and the distractors' indices."""
        if prompt not in self._prompts:
            encoder, model = self.text_encoder(), self.evaluator()
            if self._pool is None:
                self._pool = encoder.encode(list(DISTRACTORS))
            raw = encoder.encode([prompt])[0]
            close = (self._pool @ raw) >= NEAR_DUPLICATE
            picked = [i for i in range(len(DISTRACTORS)) if not close[i]][: CANDIDATES - 1]
            text = model.encode_text(torch.cat((raw[None], self._pool[picked])))
            self._prompts[prompt] = (text, picked)
        return self._prompts[prompt]

    @torch.no_grad()
    def judge(self, prompt: str, body_pos: Tensor, dt: float, lengths: Tensor) -> list[dict | None] | None:
        """Per episode: {text_rank, text_r1, text_r5, text_candidates, text_cosine, text_prompt, text_scored}
        (or {text_unscored, text_prompt, text_scored: 0} under ``MIN_SECONDS``); None without an evaluator."""
        model = self.evaluator()
        if model is None:
            return None
        n = body_pos.shape[1]
        long_enough = [int(lengths[k]) * dt >= MIN_SECONDS - 1e-6 for k in range(n)]
        out: list[dict | None] = [
            {"text_prompt": prompt, "text_scored": 0,
             "text_unscored": f"under {MIN_SECONDS:g} s of motion"} for _ in range(n)]
        scored = [k for k in range(n) if long_enough[k]]
        if not scored:
            return out
        text, _ = self.candidates(prompt)
        motions = [body_pos[: int(lengths[k]), k] for k in scored]
        emb = model.encode_body_pos(motions, 1.0 / dt).to(torch.float64)
        sim = emb @ text.to(torch.float64).T  # (scored, candidates), column 0: the prompt
        ranks = (sim >= sim[:, :1]).sum(1)
        for row, k in enumerate(scored):
            rank = int(ranks[row])
            out[k] = {"text_rank": rank, "text_r1": float(rank <= 1), "text_r5": float(rank <= 5),
                      "text_candidates": int(text.shape[0]), "text_cosine": round(float(sim[row, 0]), 4),
                      "text_prompt": prompt, "text_scored": 1}
        return out
