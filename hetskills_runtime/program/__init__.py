"""Skill programs: ``Seq(T_1..T_N)`` of task units ``(Initialization, Condition, Terminate)``.

- :mod:`.models`: the pydantic models (:class:`Program`, the per-skill units and conditions,
  initialization, terminate predicates); ``schemas/program.schema.json`` is generated from them.
- :mod:`.loader`: YAML loading with located errors (:class:`ProgramError`), :func:`dump_program`.
- :mod:`.builder`: the same programs built in Python (``program(..., units=seq(...))``).
- :mod:`.validate`: :func:`validate_file`, what ``hetskills validate`` runs per file.
"""

from .loader import ProgramError, dump_program, load_program, parse_program
from .models import Program
from .validate import validate_file

__all__ = ["Program", "ProgramError", "dump_program", "load_program", "parse_program", "validate_file"]
