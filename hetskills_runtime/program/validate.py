"""``hetskills validate``: schema + model validation of a program file.

:func:`validate_file` raises :class:`~.loader.ProgramError` (one located line per problem)
for an invalid program and otherwise returns the :class:`~.models.Program`. What a valid
program still needs to run here (skill checkpoints, library clips) is
:func:`~.compile.runnable_problems`, which the CLI reports after this.
"""

from __future__ import annotations

from pathlib import Path
from typing import Union

from .loader import ProgramError, load_program
from .models import Program

__all__ = ["ProgramError", "validate_file"]


def validate_file(path: Union[str, Path]) -> Program:
    """Load ``path`` (YAML) and validate it against the schema and the models."""
    return load_program(path)
