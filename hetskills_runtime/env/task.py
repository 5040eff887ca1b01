"""What a training or evaluation task gives the batched env (:class:`~.batched.BatchedEnv`).

The env owns the backend, the clocks, auto-reset and the previous action; a task owns what an
episode is (how it starts, which reference or goal it follows), its goal features, its named
reward terms and when it ends. One file per task, in its skill's folder.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Protocol

from torch import Tensor

from ..sim.backend import HumanoidState


@dataclass
class EpisodeStart:
    """How the episodes of some environments begin."""

    state: HumanoidState  # the character's (and objects') initial state, one row per environment
    prev_action: Tensor  # (n, 69) the action history's first entry (usually the initial hinge angles)
    time: Tensor  # (n,) float64: the task clock at the start (e.g. the clip time a tracking episode starts at)
    episode: dict[str, Tensor] = field(default_factory=dict)  # what identifies the episode (e.g. clip ids), per row


@dataclass
class TaskStep:
    reward: Tensor  # (N,)
    terms: dict[str, Tensor]  # the weighted reward terms by name
    terminated: Tensor  # (N,) bool: the task failed (early termination); faults are added by the env
    truncated: Tensor  # (N,) bool: the task's own end (e.g. the clip played out); the time limit is the env's
    info: dict[str, Tensor] = field(default_factory=dict)


class Task(Protocol):
    def scene(self) -> Any:
        """Scene objects this task adds to the world (or None)."""

    def observation_sizes(self) -> dict[str, int]:
        """Size of each observation group the task gives (``observe``'s keys)."""

    def bind(self, env: Any) -> None:
        """Called once by the env when it is built (the task may read ``env.sim``, ``env.generator``, ``env.dt``)."""

    def start(self, ids: Tensor, options: dict[str, Tensor] | None) -> EpisodeStart:
        """Begins episodes in ``ids`` (drawn, or as ``options`` say: the keys of ``EpisodeStart.episode`` and ``time``)."""

    def observe(self, readout: Any, rows: Tensor | None = None) -> dict[str, Tensor]:
        """The task's observation groups (``proprioception``, ``goal``, ``task``) of ``rows`` (default: all)."""

    def evaluate(self, readout: Any, actions: Tensor, prev_action: Tensor) -> TaskStep:
        """Reward, termination and truncation of the step that just ran (the env's clocks have advanced)."""

    def end(self, episode: dict[str, Tensor], terminated: Tensor) -> None:
        """Some episodes ended (``episode``: their rows of ``EpisodeStart.episode``), e.g. to update a sampler."""

    def state_dict(self) -> dict:
        """What a resumed run must restore (e.g. the sampler's failure rates)."""

    def load_state_dict(self, state: dict) -> None: ...


class NoEpisodeMemory:
    """For a task that keeps nothing across episodes: ``end`` does nothing and there is no state to resume."""

    def end(self, episode: dict[str, Tensor], terminated: Tensor) -> None:
        pass

    def state_dict(self) -> dict:
        return {}

    def load_state_dict(self, state: dict) -> None:
        pass
