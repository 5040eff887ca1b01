"""One-row network inference in one compiled call (numba): the executor's one-episode networks.

At batch 1 every linear layer is a matrix-vector product, and its time goes into reading the
weights: the tracking encoder and the shared decoder hold 12.5 MB of them, more than a core's
cache keeps from one control step to the next. MKL's batch-1 product reads them at about half
the speed of a plain streaming loop on this machine (a 512 x 1510 layer from memory: 250 us
against 125); the kernel walks the weights row by row, in memory order, sums each row in SIMD
lanes and fuses the bias and the SiLU. The sums are reassociated float32 sums, so the outputs
are torch's to float32 rounding (about 1e-7 relative), not bit-equal.

One call runs several MLPs ("heads") of one row: each reads the concatenation of some of the
given input pieces, optionally through a :class:`~.normalizer.RunningNorm`, and writes its
outputs to given columns of one output row. So the concatenations, the normalisation and the
scatter into the action cost no torch operations of their own (at batch 1 each costs about as
much as a small layer's arithmetic): the tracking encoder is one call, the shared decoder two.

It runs without autograd only (``torch.no_grad``/``inference_mode``), on one float32 CPU row,
for MLPs of Linear layers each optionally followed by SiLU (:func:`~.decoder.mlp`'s); callers
take the torch path wherever :func:`heads` returns None. ``HETSKILLS_FUSED=0`` turns it off, as
it does the simulation's fused kernels.
"""

from __future__ import annotations

import weakref
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor, nn

from .sim import fused_kernels

try:
    import numba
except ImportError:  # pragma: no cover - numba is a declared dependency; the torch path still works without it
    numba = None


def _jit(fn):
    # reassoc: the dot products may be summed in SIMD lanes; contract: multiply-adds may fuse. No fast-math
    # beyond those two, so NaN and infinity propagate as in torch.
    return numba.njit(fastmath={"reassoc", "contract"}, nogil=True, cache=True)(fn) if numba is not None else fn


@_jit
def _layers(x, weights, biases, silu, first, last):
    """``x`` (D,) through layers ``first .. last - 1`` of ``weights``: ``h = W h + b``, then SiLU where ``silu[layer]``."""
    h = x
    for layer in range(first, last):
        w, b = weights[layer], biases[layer]
        y = np.empty(w.shape[0], dtype=np.float32)
        for i in range(w.shape[0]):
            acc = np.float32(0.0)
            for k in range(w.shape[1]):
                acc += w[i, k] * h[k]
            acc += b[i]
            if silu[layer]:
                acc = acc / (np.float32(1.0) + np.exp(-acc))
            y[i] = acc
        h = y
    return h


@_jit
def _heads(pieces, head_pieces, mean, var, eps, clip, weights, biases, silu, head_layers, columns, out):
    """Head h: the pieces ``head_pieces[h]`` (up to the first -1) side by side, normalised as
    :class:`~.normalizer.RunningNorm` does where ``mean`` is not empty, through layers
    ``head_layers[h] .. head_layers[h + 1] - 1``, into ``out[columns[h, j]]``."""
    for h in range(head_pieces.shape[0]):
        width = 0
        for j in range(head_pieces.shape[1]):
            if head_pieces[h, j] < 0:
                break
            width += pieces[head_pieces[h, j]].shape[0]
        x = np.empty(width, dtype=np.float32)
        at = 0
        for j in range(head_pieces.shape[1]):
            if head_pieces[h, j] < 0:
                break
            piece = pieces[head_pieces[h, j]]
            x[at : at + piece.shape[0]] = piece
            at += piece.shape[0]
        if mean.shape[0] > 0:
            for k in range(width):
                v = (x[k] - mean[k]) / np.sqrt(var[k] + eps)
                if v < -clip:  # comparisons, not min/max: NaN stays NaN, as in torch's clamp
                    v = -clip
                elif v > clip:
                    v = clip
                x[k] = v
        y = _layers(x, weights, biases, silu, head_layers[h], head_layers[h + 1])
        for j in range(y.shape[0]):
            out[columns[h, j]] = y[j]


@dataclass(frozen=True)
class _Arguments:
    """What the kernel reads for one set of heads: numpy views of the weights, biases and norm statistics (so they
    follow in-place updates), the layer structure, the pieces each head reads and the columns it writes."""

    weights: tuple[np.ndarray, ...]
    biases: tuple[np.ndarray, ...]
    silu: np.ndarray
    head_layers: np.ndarray
    head_pieces: np.ndarray
    columns: np.ndarray
    mean: np.ndarray
    var: np.ndarray
    eps: np.float32
    clip: np.float32
    width: int  # of the output row


# Per owner (the module a set of heads belongs to), its arguments and the key they were made under; weak, so an
# entry goes with its module.
_ARGUMENTS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
_NO_STATISTICS = np.empty(0, dtype=np.float32)


def _key(mlps: Sequence[nn.Sequential], norm: nn.Module | None, columns: Sequence[Tensor] | None) -> tuple:
    """The layers and where every tensor the kernel reads lies: a changed layer, a replaced or moved parameter
    changes it. (A kept numpy view keeps the old storage alive, so no new tensor can take its address.)"""
    modules = tuple(m for layers in mlps for m in layers._modules.values())
    tensors = [p for m in modules for p in m._parameters.values() if p is not None]
    if norm is not None:
        tensors += [norm.mean, norm.var]
    tensors += list(columns or ())
    return modules, tuple(t.data_ptr() for t in tensors)


def _chain(modules: Sequence[nn.Module]) -> tuple[list[nn.Linear], list[bool]] | None:
    """The Linear layers of one MLP and whether a SiLU follows each; None for any other structure."""
    linears: list[nn.Linear] = []
    silu: list[bool] = []
    for layer in modules:
        kind = type(layer)
        if kind is nn.Linear and layer.bias is not None:
            linears.append(layer)
            silu.append(False)
        elif kind is nn.SiLU and linears and not silu[-1]:
            silu[-1] = True
        else:
            return None
    if not linears or any(a.out_features != b.in_features for a, b in zip(linears, linears[1:])):
        return None
    return linears, silu


def _float32_cpu(t: Tensor) -> bool:
    return t.dtype == torch.float32 and t.device.type == "cpu" and t.is_contiguous()


def _padded(rows: Sequence[Sequence[int]], fill: int) -> np.ndarray:
    """(len(rows), longest) int64 array of ``rows``, each padded with ``fill``."""
    out = np.full((len(rows), max(len(r) for r in rows)), fill, dtype=np.int64)
    for h, r in enumerate(rows):
        out[h, : len(r)] = r
    return out


def _make_arguments(mlps, piece_widths, inputs_of, norm, columns, width) -> _Arguments | None:
    chains = [_chain(tuple(layers._modules.values())) for layers in mlps]
    if any(c is None for c in chains):
        return None
    linears = [m for c in chains for m in c[0]]
    tensors = [t for m in linears for t in (m.weight, m.bias)] + ([norm.mean, norm.var] if norm is not None else [])
    if not all(_float32_cpu(t) for t in tensors):
        return None
    # The kernel reads without bounds checks: every head's input and output must fit.
    in_widths = [sum(piece_widths[p] for p in ids) for ids in inputs_of]
    out_widths = [c[0][-1].out_features for c in chains]
    if [c[0][0].in_features for c in chains] != in_widths or (norm is not None and any(w != norm.mean.shape[0] for w in in_widths)):
        return None
    if columns is None:  # the heads' outputs side by side
        starts = np.cumsum([0] + out_widths)
        columns, width = [torch.arange(a, b) for a, b in zip(starts[:-1], starts[1:])], int(starts[-1])
    columns = [c.to(torch.long).tolist() for c in columns]
    if [len(c) for c in columns] != out_widths or any(j < 0 or j >= width for c in columns for j in c):
        return None
    statistics = (norm.mean.detach().numpy(), norm.var.detach().numpy()) if norm is not None else (_NO_STATISTICS, _NO_STATISTICS)
    return _Arguments(
        weights=tuple(m.weight.detach().numpy() for m in linears), biases=tuple(m.bias.detach().numpy() for m in linears),
        silu=np.array([s for c in chains for s in c[1]]), head_layers=np.cumsum([0] + [len(c[0]) for c in chains]).astype(np.int64),
        head_pieces=_padded(inputs_of, -1), columns=_padded(columns, 0), mean=statistics[0], var=statistics[1],
        eps=np.float32(norm.eps if norm is not None else 0.0), clip=np.float32(norm.clip if norm is not None else 0.0), width=width,
    )


def _arguments(owner, mlps, piece_widths, inputs_of, norm, columns, width) -> _Arguments | None:
    """The kernel's arguments for these heads (made once per owner and kept while :func:`_key` and the
    input shapes stay), None where the kernel does not apply."""
    key = (_key(mlps, norm, columns), piece_widths, inputs_of, width)
    kept = _ARGUMENTS.get(owner)
    if kept is not None and kept[0] == key:
        return kept[1]
    arguments = _make_arguments(mlps, piece_widths, inputs_of, norm, columns, width)
    _ARGUMENTS[owner] = (key, arguments)
    return arguments


def heads(owner: nn.Module, mlps: Sequence[nn.Sequential], pieces: Sequence[Tensor], inputs_of: Sequence[Sequence[int]] | None = None,
          norm: nn.Module | None = None, columns: Sequence[Tensor] | None = None, width: int | None = None) -> Tensor | None:
    """The MLPs ``mlps`` of one row in one compiled call: MLP h reads the pieces ``inputs_of[h]`` (default: all)
    side by side, through ``norm`` (a RunningNorm) if given, and writes its outputs to columns ``columns[h]``
    (constant index tensors) of the returned (1, ``width``) row, whose other columns are zero (neither given: the
    heads' outputs side by side). ``owner`` keeps the prepared arguments (one set of heads per owner). None where the
    kernel does not apply (autograd on, pieces that are not one float32 CPU row, a layer other than Linear and SiLU,
    no numba): then take the torch path."""
    if torch.is_grad_enabled() or not fused_kernels.available(*pieces):
        return None
    if any(p.dim() != 2 or p.shape[0] != 1 or p.dtype != torch.float32 for p in pieces):
        return None
    inputs_of = tuple(tuple(ids) for ids in inputs_of) if inputs_of is not None else (tuple(range(len(pieces))),) * len(mlps)
    if (columns is None) == (width is not None):
        raise ValueError("heads(): give the output columns and the row's width together, or neither")
    arguments = _arguments(owner, mlps, tuple(p.shape[1] for p in pieces), inputs_of, norm, columns, width)
    if arguments is None:
        return None
    out = torch.zeros(1, arguments.width, dtype=torch.float32)
    _heads(tuple(fused_kernels.as_numpy(p)[0] for p in pieces), arguments.head_pieces, arguments.mean, arguments.var, arguments.eps,
           arguments.clip, arguments.weights, arguments.biases, arguments.silu, arguments.head_layers, arguments.columns, out.numpy()[0])
    return out
