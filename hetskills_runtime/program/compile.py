"""Compiling a program against the skill library and the motion library.

For each unit: its skill must be registered, have a checkpoint whose condition type is the
unit's, and every skill must share the decoder's fingerprint; tracking clips must exist in
the motion library. The result is an :class:`ExecutionPlan`: the frozen shared decoder,
one encoder per skill (loaded once, swapped in per unit) and the units in order.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from torch import nn

from ..motion.library import Manifest
from .models import Program, TrackingUnit


class CompileError(ValueError):
    """The program cannot run here; one line per problem."""

    def __init__(self, problems: list[str]):
        self.problems = problems
        super().__init__("\n".join(problems))


@dataclass
class ExecutionPlan:
    program: Program
    decoder: nn.Module
    decoder_manifest: dict
    encoders: dict[str, nn.Module]  # skill name -> encoder
    skill_manifests: dict[str, dict]
    library_dir: Path
    clip_ids: list[str] = field(default_factory=list)  # clips the tracking units need


def skill_status(program: Program, skills_root: Path | None = None) -> dict[str, str]:
    """skill -> "ok" or why it cannot be loaded (no encoder registered, no checkpoint yet)."""
    from skill_library.registry import SKILLS, available

    present = available(skills_root)
    status = {}
    for skill in program.skills:
        if skill not in SKILLS:
            status[skill] = "no encoder is registered for this skill yet (it arrives with its training stage)"
        elif skill not in present:
            status[skill] = "no checkpoint yet (train and export it, or set HETSKILLS_SKILLS)"
        elif present[skill].get("condition") != SKILLS[skill].condition:
            status[skill] = f"checkpoint condition {present[skill].get('condition')!r} is not {SKILLS[skill].condition!r}"
        else:
            status[skill] = "ok"
    if "shared_decoder" not in present:
        status["shared_decoder"] = "no checkpoint yet (export stage 1)"
    return status


def runnable_problems(program: Program, *, skills_root: Path | None = None, library_dir: Path | None = None) -> tuple[list[str], list[str]]:
    """(problems, clip ids): why the program cannot run here (missing skills or clips), without loading weights."""
    from ..motion.build import default_library_dir

    problems = [f"skill {name!r}: {why}" for name, why in skill_status(program, skills_root).items() if why != "ok"]
    library_dir = Path(library_dir or default_library_dir())
    clip_ids: list[str] = []
    try:
        known = {e.id for e in Manifest.read(library_dir).clips}
    except (FileNotFoundError, ValueError) as exc:
        known = None
        if any(isinstance(u, TrackingUnit) and u.condition.clip for u in program.units):
            problems.append(str(exc))
    for i, unit in enumerate(program.units):
        refs = []
        if isinstance(unit, TrackingUnit):
            if unit.condition.file is not None:
                problems.append(f"units[{i}].condition.file: clip files are not supported by the executor yet; import the file into a library")
            else:
                refs.append(("condition.clip", unit.condition.clip))
        spawn = unit.initialization.spawn
        pose = getattr(spawn, "pose", None) if spawn is not None else None
        if pose is not None and not isinstance(pose, str) and pose.clip is not None:
            refs.append(("initialization.spawn.pose.clip", pose.clip))
        for where, clip in refs:
            if known is not None and clip not in known:
                problems.append(f"units[{i}].{where}: {clip!r} is not a clip of the library {library_dir}")
            clip_ids.append(clip)
    return problems, list(dict.fromkeys(clip_ids))


def compile_program(program: Program, *, skills_root: Path | None = None, library_dir: Path | None = None) -> ExecutionPlan:
    from skill_library.registry import check_compatible, load_decoder, load_skill

    from ..motion.build import default_library_dir

    problems, clip_ids = runnable_problems(program, skills_root=skills_root, library_dir=library_dir)
    if problems:
        raise CompileError(problems)
    decoder, decoder_manifest = load_decoder(skills_root)
    encoders, manifests = {}, {}
    for skill in program.skills:
        encoder, manifest = load_skill(skill, skills_root, frozen=True)
        encoders[skill], manifests[skill] = encoder, manifest
    check_compatible(decoder_manifest, *manifests.values())
    return ExecutionPlan(program, decoder, decoder_manifest, encoders, manifests, Path(library_dir or default_library_dir()), clip_ids)
