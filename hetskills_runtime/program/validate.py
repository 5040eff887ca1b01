"""``hetskills validate``: schema + model validation of program files, then the compile hook.

:func:`validate_file` is what the CLI calls for every file. It raises
:class:`~.loader.ProgramError` (one located line per problem) for an invalid program and
otherwise returns the :class:`~.models.Program` after calling :func:`compile_check` on it.
"""

from __future__ import annotations

from pathlib import Path
from typing import Union

from .loader import ProgramError, load_program
from .models import Program

__all__ = ["ProgramError", "compile_check", "validate_file"]


def compile_check(program: Program) -> None:
    """Checks against the skill library and the scene that need more than the models (the
    compiler's, once it exists): raise :class:`ProgramError` for a program that cannot run.
    For now schema and model validation are all there is, so this accepts every program."""
    return None


def validate_file(path: Union[str, Path]) -> Program:
    """Load ``path`` (YAML), validate it against the schema and the models, then run
    :func:`compile_check`; the validated program, or :class:`ProgramError`."""
    program = load_program(path)
    compile_check(program)
    return program
