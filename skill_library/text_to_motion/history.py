"""The observation history ``H_t`` of the text-to-motion skill: a batched ring buffer.

:class:`StateHistory` keeps the last ``window`` (default 60 = 2 s at 30 Hz) proprioception
frames of every environment and hands the encoder ``frames`` (default 6) of them, uniformly
subsampled and oldest first (paper sec. "Input Representation" and appendix: "6 history tokens
uniformly sampled from a 60-step history window").

Time convention. The buffer holds *past* frames only. At control step ``t`` the encoder reads
``s_t`` through the ``proprioception`` group (the *state token*) and ``H_t = sample()`` through
the ``memory`` group; after the step the caller :meth:`~StateHistory.push`-es ``s_t``. So at
step ``t`` the buffer holds ``s_{t-window} .. s_{t-1}`` and :meth:`~StateHistory.sample`
returns the frames ``window/frames * k`` steps back for ``k = frames .. 1``, i.e.
``s_{t-60}, s_{t-50}, ..., s_{t-10}`` for the defaults (:attr:`~StateHistory.offsets` =
``(60, 50, 40, 30, 20, 10)``). The current frame ``s_t`` is the state token, never a history
token. Example: after pushing frames ``0 .. 79`` the current step is ``t = 80`` and ``sample()``
returns frames ``20, 30, 40, 50, 60, 70``.

Episode starts overwrite one environment's whole window: :meth:`~StateHistory.fill` with a real
history segment (Randomized Memory Initialization: the ``window`` frames preceding the initial
state, oldest first) or :meth:`~StateHistory.fill_constant` with the initial frame repeated.
Every environment shares one write position, so :meth:`~StateHistory.push` and
:meth:`~StateHistory.sample` are single indexed tensor operations (no Python loop over envs).
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import Tensor

from hetskills_runtime.sim.observations import PROPRIO_DIM

__all__ = ["StateHistory", "history_offsets", "preceding_frames"]


def preceding_frames(clips: Tensor, times: Tensor, window: int, dt: float) -> tuple[Tensor, Tensor]:
    """Library queries ``(clip, time)`` of the ``window`` control steps before each of ``clips`` (n,) at
    ``times`` (n,) s, oldest first: ``n * window`` rows, row ``i * window + k`` for clip i (times clamped at 0),
    the history a start from that frame remembers (``StateHistory.fill`` after a reshape to (n, window, ...))."""
    back = torch.arange(window, 0, -1, dtype=torch.float64) * dt
    return clips.repeat_interleave(window), (times.double()[:, None] - back).clamp_min(0.0).reshape(-1)


def history_offsets(window: int, frames: int) -> tuple[int, ...]:
    """Steps back of the sampled frames, oldest first: ``window/frames * k`` for ``k = frames..1``
    (rounded to the nearest step when ``frames`` does not divide ``window``)."""
    if frames < 1 or window < frames:
        raise ValueError(f"need 1 <= frames <= window, got frames={frames}, window={window}")
    return tuple(int(round(window * k / frames)) for k in range(frames, 0, -1))


class StateHistory:
    """Ring buffer of the last ``window`` frames (``dim`` each) of ``num_envs`` environments."""

    def __init__(
        self,
        num_envs: int,
        dim: int = PROPRIO_DIM,
        window: int = 60,
        frames: int = 6,
        device: torch.device | str | None = None,
        dtype: torch.dtype = torch.float32,
    ):
        if num_envs < 1 or dim < 1:
            raise ValueError(f"need num_envs >= 1 and dim >= 1, got num_envs={num_envs}, dim={dim}")
        self.num_envs, self.dim, self.window, self.frames = num_envs, dim, window, frames
        self._offsets = history_offsets(window, frames)
        self.buffer = torch.zeros(num_envs, window, dim, device=device, dtype=dtype)
        self._offsets_t = torch.tensor(self._offsets, device=self.buffer.device)
        self._ages = torch.arange(window, 0, -1, device=self.buffer.device)  # window .. 1, oldest first
        self._next = 0  # slot the next push writes = slot of the oldest frame

    @property
    def offsets(self) -> tuple[int, ...]:
        """Steps back (from the current step ``t``) of the sampled frames, oldest first."""
        return self._offsets

    @property
    def device(self) -> torch.device:
        return self.buffer.device

    def _slots(self, ages: Tensor) -> Tensor:
        """Buffer slots of the frames ``ages`` steps back (1 = the newest pushed frame)."""
        return (self._next - ages) % self.window

    def _env_index(self, env_ids: Tensor | Sequence[int] | slice) -> Tensor:
        if isinstance(env_ids, slice):
            return torch.arange(self.num_envs, device=self.device)[env_ids]
        ids = torch.as_tensor(env_ids, device=self.device)
        if ids.dtype == torch.bool:
            if ids.shape != (self.num_envs,):
                raise ValueError(f"env mask must have shape ({self.num_envs},), got {tuple(ids.shape)}")
            return ids.nonzero().squeeze(1)
        return ids.reshape(-1).long()

    def push(self, x: Tensor) -> None:
        """Append the newest frame ``x`` (num_envs, dim) of every environment."""
        if x.shape != (self.num_envs, self.dim):
            raise ValueError(f"push expects ({self.num_envs}, {self.dim}), got {tuple(x.shape)}")
        self.buffer[:, self._next] = x
        self._next = (self._next + 1) % self.window

    def fill(self, env_ids: Tensor | Sequence[int] | slice, frames: Tensor) -> None:
        """Replace the whole window of ``env_ids`` by ``frames`` (n, window, dim), oldest first."""
        ids = self._env_index(env_ids)
        if frames.shape != (ids.numel(), self.window, self.dim):
            raise ValueError(f"fill expects ({ids.numel()}, {self.window}, {self.dim}), got {tuple(frames.shape)}")
        if ids.numel() == 0:
            return
        slots = self._slots(self._ages)
        self.buffer[ids.unsqueeze(1), slots.unsqueeze(0)] = frames.to(self.buffer)

    def fill_constant(self, env_ids: Tensor | Sequence[int] | slice, x: Tensor) -> None:
        """Replace the whole window of ``env_ids`` by one frame ``x`` (n, dim) repeated."""
        ids = self._env_index(env_ids)
        if x.shape != (ids.numel(), self.dim):
            raise ValueError(f"fill_constant expects ({ids.numel()}, {self.dim}), got {tuple(x.shape)}")
        if ids.numel() == 0:
            return
        self.buffer[ids] = x.to(self.buffer).unsqueeze(1)

    def window_frames(self) -> Tensor:
        """All frames (num_envs, window, dim), oldest first (a copy)."""
        return self.buffer[:, self._slots(self._ages)]

    def sample(self) -> Tensor:
        """``H_t``: the sampled frames (num_envs, frames * dim), oldest first (a copy)."""
        return self.buffer[:, self._slots(self._offsets_t)].reshape(self.num_envs, self.frames * self.dim)
