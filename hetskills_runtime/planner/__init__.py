"""From a prompt to a skill program.

- :func:`plan_offline` parses the paper's Standardized Task Description deterministically
  (:mod:`.offline`); the default, needing no model.
- :func:`~.llm.plan_with_llm` asks an OpenAI-compatible chat-completions server and repairs
  its answer with the validator's located errors (:mod:`.llm`).

:func:`plan` picks one: the model server when ``llm`` is given, else the offline planner.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Optional, Union

import yaml
from pydantic import ValidationError

from ..program.models import Program
from ..sim.scene import Scene
from .offline import FORMS, PlanError, plan_offline, plan_offline_file

if TYPE_CHECKING:
    from .llm import LLMConfig

__all__ = ["FORMS", "PlanError", "Planned", "load_scene", "plan", "plan_offline", "plan_offline_file"]


@dataclass
class Planned:
    program: Program
    planner: str  # "offline" or "llm"
    rounds: int = 0  # model rounds (llm)
    warnings: list[str] = field(default_factory=list)  # what the valid program still needs to run here
    transcript: Optional[Path] = None


def load_scene(path: Union[str, Path]) -> Scene:
    """A scene file: ``objects: [...]`` (a program's ``scene:`` section on its own), or a program file (its scene)."""
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError) as exc:
        raise PlanError([f"{path}: cannot read the scene file: {getattr(exc, 'strerror', None) or exc}"]) from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"{path}:{mark.line + 1}" if mark is not None else str(path)
        raise PlanError([f"{where}: not YAML: {getattr(exc, 'problem', None) or exc}"]) from None
    if isinstance(data, dict) and "scene" in data and "objects" not in data:
        data = data["scene"]
    if not isinstance(data, dict):
        raise PlanError([f"{path}: expected a mapping with objects: [...] (a scene), got {type(data).__name__}"])
    try:
        return Scene.model_validate(data)
    except ValidationError as exc:
        lines = []
        for e in exc.errors(include_url=False):
            loc = "".join(f"[{k}]" if isinstance(k, int) else (f".{k}" if i else k) for i, k in enumerate(e["loc"]))
            lines.append(f"{path}: {loc or 'scene'}: {e['msg']}")
        raise PlanError(lines) from None


def plan(prompt: str, *, scene: Optional[Scene] = None, name: Optional[str] = None, filename: str = "<prompt>",
         llm: Optional["LLMConfig"] = None, transcript: Optional[Path] = None) -> Planned:
    """Plan ``prompt``: with the model server of ``llm`` when given, else offline."""
    if llm is None:
        return Planned(plan_offline(prompt, scene=scene, name=name, filename=filename), "offline")
    from .llm import plan_with_llm

    result = plan_with_llm(prompt, config=llm, scene=scene, name=name, transcript=transcript)
    return Planned(result.program, "llm", result.rounds, list(result.warnings), result.transcript)
