"""Reading pickles of plain data without running the code a pickle can name.

``pickle`` resolves every global a file refers to, so an untrusted pickle can call anything.
:class:`NumpyOnlyUnpickler` resolves only what a pickle of dicts, lists, scalars and numpy
arrays needs; any other reference raises :class:`pickle.UnpicklingError` naming it.
:func:`load_npy_object` reads a ``numpy.save`` file of an object (a dict) the same way.
"""

from __future__ import annotations

import io
import pickle
from pathlib import Path

import numpy as np
from numpy.lib import format as npy_format

ALLOWED_GLOBALS = frozenset({
    ("numpy._core.multiarray", "_reconstruct"),
    ("numpy._core.multiarray", "scalar"),
    ("numpy", "ndarray"),
    ("numpy", "dtype"),
    ("collections", "OrderedDict"),
    ("_codecs", "encode"),  # Python-3 protocol-2 pickles of bytes
})


class NumpyOnlyUnpickler(pickle.Unpickler):
    """Unpickler that resolves only the globals in :data:`ALLOWED_GLOBALS`."""

    def find_class(self, module: str, name: str) -> object:
        if module.startswith("numpy.core"):  # pickles written before numpy 2
            module = "numpy._core" + module[len("numpy.core"):]
        if (module, name) not in ALLOWED_GLOBALS:
            raise pickle.UnpicklingError(f"refers to {module}.{name}, which a pickle of plain data and numpy arrays does not need")
        return super().find_class(module, name)


def loads(raw: bytes) -> object:
    """Unpickles ``raw``; a Python-2 pickle (str objects holding raw bytes) is retried as latin1."""
    try:
        return NumpyOnlyUnpickler(io.BytesIO(raw)).load()
    except UnicodeDecodeError:
        return NumpyOnlyUnpickler(io.BytesIO(raw), encoding="latin1").load()


UNREADABLE = (pickle.UnpicklingError, EOFError, ValueError, TypeError, AttributeError, IndexError)
"""What unpickling a damaged or foreign file raises (besides OSError)."""


def read_dict(path: Path, *, npy: bool, kind: str, not_dict: str) -> dict:
    """The dict a pickle (``npy``: a ``numpy.save`` file) holds, or a ClipError naming ``path``:
    unreadable, not a readable ``kind``, or holding something else than ``not_dict`` says."""
    from ..clip import ClipError

    try:
        data = load_npy_object(path) if npy else loads(path.read_bytes())
    except OSError as exc:
        raise ClipError(f"{path}: cannot read ({exc})") from None
    except UNREADABLE as exc:
        raise ClipError(f"{path}: not a readable {kind} ({exc})") from None
    if not isinstance(data, dict):
        raise ClipError(f"{path}: holds a {type(data).__name__}, not {not_dict}")
    return data


def load_npy_object(path: Path) -> object:
    """The object a ``numpy.save(path, obj)`` file holds (an object array of shape () -> obj).

    Raises OSError when unreadable, ValueError when not an .npy file, and
    pickle.UnpicklingError when the pickle refers to anything but plain data.
    """
    with open(path, "rb") as f:
        version = npy_format.read_magic(f)
        if version == (1, 0):
            shape, _, dtype = npy_format.read_array_header_1_0(f)
        elif version == (2, 0):
            shape, _, dtype = npy_format.read_array_header_2_0(f)
        else:
            raise ValueError(f"{path}: .npy format version {version} is not supported (1.0 or 2.0 expected)")
        if dtype.hasobject:
            array = loads(f.read())
        else:
            array = np.fromfile(f, dtype=dtype).reshape(shape)
    if isinstance(array, np.ndarray) and array.dtype.hasobject and array.shape == ():
        return array.item()
    return array
