"""The ``Skill`` interface: what the env, the executor, the trainers and the evaluations know of a skill.

A skill is one folder under ``skill_library/`` that subclasses :class:`Skill` and registers an
instance (:func:`hetskills_runtime.skills.register`). Everything else reaches it by name:

- the program language: ``unit_model`` is the pydantic task unit (its ``condition`` says what a
  unit of this skill asks for); ``hetskills schema`` collects them from the registry;
- the checkpoint loader: ``build_encoder(config)`` from the manifest's ``config``;
- the executor: ``begin(unit, context)`` resolves a unit's condition once (a clip aligned to the
  character, a text embedding, ...); then every control step ``goal(state, condition, t)`` gives
  the encoder's named inputs and ``status(state, condition, t)`` says whether the unit's own
  schedule is done and whether the character lost it; after each attempt of a unit,
  ``judge(unit, body_pos, dt, lengths)`` may score what the character did (optional: the base
  returns None, and the executor then keeps no positions for it);
- training and evaluation: ``training_task`` / ``evaluate`` (the skill folder's own modules;
  the runtime never imports them).

Encoders take the mapping of named observation groups (:mod:`hetskills_runtime.env.observation`)
and return ``{part: z_part}``; the frozen shared decoder reads ``proprioception``.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, ClassVar

from torch import Tensor, nn


@dataclass
class UnitContext:
    """What a skill may read when a unit begins (the executor fills it)."""

    state: Any  # the character's current rows (body_pos, body_rot, body_vel, body_angvel), one per episode
    library: Any  # the program's MotionLibrary (None when no unit names a clip)
    scene: Any  # the program's Scene
    starts_from_previous: bool  # the unit continues the previous unit's motion
    program_time: float  # seconds since the program started
    dt: float  # control step, s
    encoder: Any = None  # the unit's encoder (its config may say how much of the condition it reads)
    library_dir: Any = None  # the motion library folder the program was compiled against (for clips it does not name)
    program_dir: Any = None  # the program file's folder, which relative file paths resolve against (None: built in Python)


@dataclass
class UnitStatus:
    """One control step's verdict of a skill on its unit, per episode."""

    schedule_complete: Tensor  # (n,) bool: the condition's own timeline has ended (e.g. the clip played out)
    lost: Tensor  # (n,) bool: the character lost its condition (e.g. too far off the reference)
    lost_reason: str = "off condition"
    progress: float = 0.0  # 0..1, for the progress display


class Skill(ABC):
    name: ClassVar[str]  # the ``skill:`` value of its task units, and its checkpoint's name
    unit_model: ClassVar[type]  # the pydantic TaskUnit subclass of its units
    encoder_config: ClassVar[type]  # dataclass the manifest's "config" builds
    condition: ClassVar[str]  # the condition type its encoder reads (checked against the manifest)

    def build_encoder(self, config: Mapping[str, Any]) -> nn.Module:
        return self.encoder_class()(self.encoder_config(**config))

    @abstractmethod
    def encoder_class(self) -> type[nn.Module]: ...

    @abstractmethod
    def begin(self, unit: Any, context: UnitContext) -> Any:
        """The unit's condition resolved for this run (checked problems raise ``ValueError``)."""

    @abstractmethod
    def goal(self, state: Any, condition: Any, t: float) -> dict[str, Tensor]:
        """The encoder's named inputs at unit time ``t`` (s), for every row of ``state``."""

    @abstractmethod
    def status(self, state: Any, condition: Any, t: float) -> UnitStatus: ...

    def unit_problems(self, unit: Any, encoder: nn.Module) -> list[tuple[tuple, str]]:
        """Optional: why ``unit`` cannot run with this loaded checkpoint's ``encoder``, found before anything is simulated
        (``hetskills validate`` and the compile step of ``exec`` report them): (field path within the unit, e.g.
        ``("condition", "style")``, message) pairs; none by default."""
        return []

    def judge(self, unit: Any, body_pos: Tensor, dt: float, lengths: Tensor) -> list[dict | None] | None:
        """Optional: a verdict on how well one attempt of ``unit`` did what it asked, beyond surviving it.

        Called by the executor once per attempt, after it ends, with the simulated body positions of
        that attempt: ``body_pos`` (T, n, 24, 3), world frame, one row per control step from the
        unit's start (the state after each step), for the n episodes that ran the attempt; ``dt`` the
        control step (s); ``lengths`` (n,) long, how many of the T rows are episode k's own (its
        unit ended at that step; the rows after it follow the condition's last frame, not the unit).
        Returns one dict per episode (JSON-able numbers and strings; None: no verdict for that
        episode), or None for none at all. The executor stores episode k's dict on its
        :class:`~hetskills_runtime.program.executor.UnitOutcome` (``judged``) and the report
        averages the numbers per unit. Must not touch the simulation nor draw from torch's
        global random stream (results stay deterministic). A skill that does not override it costs
        nothing: the executor then keeps no positions.
        """
        return None

    def __repr__(self) -> str:
        return f"{type(self).__name__}(name={self.name!r})"
