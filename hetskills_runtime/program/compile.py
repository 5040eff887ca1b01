"""Compiling a program against the skill library and the motion library.

For each unit: its skill must be registered, have a checkpoint that loads intact (weights
matching the manifest's sha256 and fingerprint) whose condition type is the unit's, and every
skill must share the decoder's fingerprint; tracking clips must exist in the motion library
(a problem names the file:line of the field when the program was read from a file). The result is an :class:`ExecutionPlan`: the frozen shared decoder,
one encoder per skill (loaded once, swapped in per unit) and the units in order.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import partial
from pathlib import Path

from torch import nn

from ..motion.library import Manifest
from .models import Program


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
    clip_ids: list[str] = field(default_factory=list)  # clips the units play, spawn on or take keyframes from


Checkpoints = dict[str, tuple[nn.Module, dict]]  # checkpoint name -> (module, manifest)


def load_checkpoints(program: Program, skills_root: Path | None = None) -> tuple[Checkpoints, list[str]]:
    """Load the shared decoder and the program's skills as exec runs them: the weights' sha256
    against the manifest, the architecture built from its config, the fingerprints, the condition
    type, and one shared decoder for all. (What loaded, one problem line per what did not: no
    encoder registered, no checkpoint yet, or a damaged or mismatched checkpoint, named by path.)"""
    from ..skills import DECODER_NAME, CheckpointError, MissingCheckpointError, check_compatible, load_decoder, load_skill, skills

    loaded: Checkpoints = {}
    problems: list[str] = []
    for name in [*program.skills, DECODER_NAME]:
        if name != DECODER_NAME and name not in skills():
            problems.append(f"skill {name!r}: no encoder is registered for this skill yet (it arrives with its training stage)")
            continue
        load = partial(load_decoder, skills_root) if name == DECODER_NAME else partial(load_skill, name, skills_root, frozen=True)
        try:
            loaded[name] = load()
        except MissingCheckpointError:
            todo = "export stage 1" if name == DECODER_NAME else "train and export it, or set HETSKILLS_SKILLS"
            problems.append(f"skill {name!r}: no checkpoint yet ({todo})")
        except CheckpointError as exc:
            problems.append(f"skill {name!r}: {exc}")
    if DECODER_NAME in loaded:
        try:
            check_compatible(loaded[DECODER_NAME][1], *(m for n, (_, m) in loaded.items() if n != DECODER_NAME))
        except CheckpointError as exc:
            problems.append(str(exc))
    return loaded, problems


def _at(program: Program, path: tuple) -> str:
    """``file:line:col units[1].condition.clip`` where the program text has the field, else the path alone."""
    from .loader import format_path

    where = program.location(path)
    return f"{where} {format_path(path)}" if where else format_path(path)


def _plays_a_clip(unit) -> bool:
    """A unit whose condition plays a clip of the library or a file (tracking, VR tracking, ...)."""
    return hasattr(unit.condition, "clip") and hasattr(unit.condition, "file")


def _clip_refs(program: Program) -> list[tuple[tuple, str]]:
    """(data path, clip id) of every library clip the units name."""
    refs = []
    for i, unit in enumerate(program.units):
        if _plays_a_clip(unit) and unit.condition.file is None:
            refs.append((("units", i, "condition", "clip"), unit.condition.clip))
        spawn = unit.initialization.spawn
        pose = getattr(spawn, "pose", None) if spawn is not None else None
        if pose is not None and not isinstance(pose, str) and pose.clip is not None:
            refs.append((("units", i, "initialization", "spawn", "pose", "clip"), pose.clip))
        for k, key in enumerate(getattr(unit.condition, "keyframes", None) or []):  # in-betweening poses
            if key.clip is not None:
                refs.append((("units", i, "condition", "keyframes", k, "clip"), key.clip))
    return refs


def program_file_path(program: Program, file: str) -> Path:
    """A file a program names: as given when absolute, else against the program file's folder (the
    working directory for a program built in Python)."""
    path = Path(file).expanduser()
    if path.is_absolute() or program.source_path is None:
        return path
    return program.source_path.parent / path


def headset_file_problem(path: Path) -> str | None:
    """Why a VR tracking unit's head-and-hands file cannot be played, or None."""
    from ..motion.three_point import load_three_point
    from ..sim.model import SimConfig

    try:
        load_three_point(path, 1.0 / SimConfig().control_dt)  # the default control rate: the check, not the playback
    except ValueError as exc:
        return str(exc)
    return None


def clip_problems(program: Program, library_dir: Path | None = None) -> tuple[list[str], list[str]]:
    """(problems, clip ids): clip files the executor cannot read yet and clip ids the library lacks,
    each located at the field that names it."""
    from ..motion.build import default_library_dir

    library_dir = Path(library_dir or default_library_dir())
    problems = []
    for i, unit in enumerate(program.units):
        if not _plays_a_clip(unit) or unit.condition.file is None:
            continue
        where = _at(program, ("units", i, "condition", "file"))
        if unit.skill == "vr_tracking":  # recorded head and hands (motion/three_point.py), checked now, not mid-run
            problem = headset_file_problem(program_file_path(program, unit.condition.file))
            if problem:
                problems.append(f"{where}: {problem}")
        else:
            problems.append(f"{where}: clip files are not supported by the executor yet; import the file into a library")
    refs = _clip_refs(program)
    clip_ids = list(dict.fromkeys(c for _, c in refs))
    try:
        manifest = Manifest.read(library_dir)
    except (FileNotFoundError, ValueError) as exc:
        return problems + ([str(exc)] if refs else []), clip_ids
    known = {e.id for e in manifest.clips}
    for path, clip in refs:
        if clip not in known:
            close = manifest.similar_ids(clip)
            hint = f" (similar ids: {', '.join(close)})" if close else ""
            problems.append(f"{_at(program, path)}: {clip!r} is not a clip of the library {library_dir}{hint}")
    return problems, clip_ids


def unit_problems(program: Program, checkpoints: Checkpoints) -> list[str]:
    """What each skill says its loaded checkpoint cannot do of a unit (``Skill.unit_problems``, e.g. a strike style
    it was not trained for), located at the unit's field."""
    from ..skills import get

    problems = []
    for i, unit in enumerate(program.units):
        if unit.skill not in checkpoints:
            continue
        for path, message in get(unit.skill).unit_problems(unit, checkpoints[unit.skill][0]):
            problems.append(f"{_at(program, ('units', i, *path))}: {message}")
    return problems


def _check(program: Program, skills_root: Path | None, library_dir: Path | None) -> tuple[list[str], list[str], Checkpoints]:
    checkpoints, problems = load_checkpoints(program, skills_root)
    more, clip_ids = clip_problems(program, library_dir)
    return problems + unit_problems(program, checkpoints) + more, clip_ids, checkpoints


def runnable_problems(program: Program, *, skills_root: Path | None = None, library_dir: Path | None = None) -> tuple[list[str], list[str]]:
    """(problems, clip ids): why the program cannot run here, with the checks exec makes (the
    checkpoints loaded and verified, the clips looked up), one line per problem."""
    problems, clip_ids, _ = _check(program, skills_root, library_dir)
    return problems, clip_ids


def compile_program(program: Program, *, skills_root: Path | None = None, library_dir: Path | None = None) -> ExecutionPlan:
    """The :class:`ExecutionPlan`, or a :class:`CompileError` listing every problem :func:`runnable_problems` names."""
    from ..motion.build import default_library_dir

    from ..skills import DECODER_NAME

    problems, clip_ids, checkpoints = _check(program, skills_root, library_dir)
    if problems:
        raise CompileError(problems)
    decoder, decoder_manifest = checkpoints.pop(DECODER_NAME)
    encoders = {name: module for name, (module, _) in checkpoints.items()}
    manifests = {name: manifest for name, (_, manifest) in checkpoints.items()}
    return ExecutionPlan(program, decoder, decoder_manifest, encoders, manifests, Path(library_dir or default_library_dir()), clip_ids)
