"""The system prompt of the model-server planner: the task-unit language, every skill's condition
fields (trained ones marked), the terminate predicates, the motion library's clips, the scene and
the program JSON Schema, all generated from the models so the prompt follows the language."""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import get_args

from ..program.loader import program_json_schema
from ..program.models import CONDITION_CLASSES, SCHEDULED_SKILLS, SKILLS, Initialization
from ..program.terminate import Terminate
from ..sim.scene import Scene

__all__ = ["build_system_prompt"]

def _resolve(schema: dict, defs: dict) -> dict:
    ref = schema.get("$ref")
    if isinstance(ref, str) and ref.startswith("#/$defs/"):
        return defs.get(ref.rsplit("/", 1)[-1], {})
    return schema


def _clean(text: str) -> str:
    """A docstring or description on one line, reST double backticks as single ones."""
    text = re.sub(r":\w+:`~?\.?([^`]*)`", r"`\1`", text.replace("``", "`"))  # :attr:`x` -> `x`
    return " ".join(text.split())


def _num(v: float) -> str:
    return f"{v:g}"


def _type(s: dict, defs: dict, seen: set[str]) -> str:
    """A compact type: ``number > 0, <= 5``, ``[number, number]``, ``'kick' | 'push'``, ``RelativeLocation``."""
    ref = s.get("$ref")
    if isinstance(ref, str):
        name = ref.rsplit("/", 1)[-1]
        seen.add(name)
        return name
    disc = s.get("discriminator")
    if isinstance(disc, dict) and disc.get("propertyName") == "kind":
        seen.update(r["$ref"].rsplit("/", 1)[-1] for r in s.get("oneOf", []) if "$ref" in r)
        return "predicate"
    for key in ("anyOf", "oneOf"):
        if key in s:
            parts = [_type(b, defs, seen) for b in s[key] if b.get("type") != "null"]
            return " | ".join(dict.fromkeys(parts))
    if "const" in s:
        return repr(s["const"])
    if "enum" in s:
        return " | ".join(repr(v) for v in s["enum"])
    t = s.get("type")
    if t == "string":
        desc = s.get("description", "")
        m = re.match(r"Name of (an? [\w ]+?|a scene object)(?: of the scene)?\.$", desc)
        return f"name of {m.group(1)}" if m else "string"
    if t in ("number", "integer"):
        bounds = [f"{op} {_num(s[k])}" for k, op in (("exclusiveMinimum", ">"), ("minimum", ">="),
                                                      ("exclusiveMaximum", "<"), ("maximum", "<=")) if k in s]
        return t + (" " + ", ".join(bounds) if bounds else "")
    if t == "array":
        if "prefixItems" in s:
            return "[" + ", ".join(_type(x, defs, seen) for x in s["prefixItems"]) + "]"
        inner = _type(s.get("items", {}), defs, seen)
        lo, hi = s.get("minItems"), s.get("maxItems")
        size = f" ({lo}-{hi} items)" if lo is not None and hi is not None else (f" (at least {lo})" if lo else "")
        return f"list of {inner}{size}"
    if t == "boolean":
        return "true | false"
    if t == "object":
        return "mapping"
    return "any"


def _fields(schema: dict, defs: dict, seen: set[str], indent: str = "    ", skip: tuple[str, ...] = ()) -> list[str]:
    """One line per property: ``name: type, required|default x. description``."""
    schema = _resolve(schema, defs)
    required = set(schema.get("required", []))
    lines = []
    for name, prop in schema.get("properties", {}).items():
        if name in skip:
            continue
        kind = _type(prop, defs, seen)
        if name in required:
            flag = "required"
        elif "default" in prop and prop["default"] is not None:
            flag = "default " + json.dumps(prop["default"])
        else:
            flag = "optional"
        desc = _clean(prop.get("description", ""))
        if desc.lower().startswith(kind.lower()):  # an object reference that says only its type
            desc = ""
        lines.append(f"{indent}{name}: {kind}, {flag}" + (f". {desc}" if desc else ""))
    return lines


def _model_block(title: str, model_schema: dict, seen: set[str], skip: tuple[str, ...] = ()) -> list[str]:
    defs = model_schema.get("$defs", {})
    top = _resolve(model_schema, defs)
    head = f"- {title}: {_clean(top.get('description', ''))}".rstrip(": ")
    return [head, *_fields(top, defs, seen, skip=skip)]


def _predicate_classes() -> list[type]:
    union = get_args(Terminate)[0]
    return list(get_args(union))


def _describe_defs(names: set[str], all_defs: dict[str, dict], done: set[str]) -> list[str]:
    """Blocks for the nested types the fields named, and the ones those name, once each."""
    lines: list[str] = []
    todo = sorted(names - done)
    while todo:
        name = todo.pop(0)
        if name in done or name not in all_defs:
            continue
        done.add(name)
        seen: set[str] = set()
        lines += _model_block(name, {"$defs": all_defs, **all_defs[name]}, seen)
        todo += sorted(seen - done)
    return lines


def _scene_lines(scene: Scene) -> list[str]:
    lines = []
    for o in scene.objects:
        parts = [f"- {o.name}: {o.kind}"]
        for key in ("position", "size", "yaw", "points"):
            value = getattr(o, key, None)
            if value is None:
                continue
            shown = [[_num(x) for x in p] for p in value] if key == "points" else (
                [_num(x) for x in value] if isinstance(value, (tuple, list)) else _num(value))
            parts.append(f"{key} {json.dumps(shown).replace(chr(34), '')}")
        top = getattr(o, "top", None)
        if isinstance(top, tuple):
            parts.append(f"top at z {_num(top[2])}")
        lines.append(", ".join(parts))
    return lines


def _clip_lines(library_dir: Path | None) -> list[str]:
    """The library's clips, one line each (id, duration), for tracking units; nothing without a library."""
    from ..motion.build import default_library_dir
    from ..motion.library import Manifest

    try:
        clips = Manifest.read(library_dir or default_library_dir()).clips
    except (FileNotFoundError, ValueError):
        return []
    lines = ["", "# Motion library (clip ids for tracking units; initialization.spawn.pose may name a clip frame)"]
    return lines + [f"- {c.id}: {c.duration:.1f} s" for c in clips]


def build_system_prompt(scene: Scene | None = None, *, skills_root: Path | None = None, runnable_only: bool = False,
                        library_dir: Path | None = None) -> str:
    """The instructions for the model: the language, the skills (trained ones marked), the terminate
    predicates, the motion library's clip ids (when tracking runs here), the scene and the program JSON
    Schema. ``runnable_only``: ask for trained skills only."""
    from ..skills import DECODER_NAME, available

    trained = set(available(skills_root))
    runs_here = DECODER_NAME in trained
    schema = program_json_schema()
    all_defs = schema.get("$defs", {})
    named: set[str] = set()
    described: set[str] = {c.__name__ for c in CONDITION_CLASSES.values()} | {p.__name__ for p in _predicate_classes()}

    out = [
        "You write skill programs for HetSkills, a physically simulated humanoid whose skills are run one after "
        "another. Turn the user's request into one program.",
        "",
        "# The language",
        "A program is Seq(T_1..T_N): a name, a description, a scene of named objects, and `units`, a list of task "
        "units run in order. Each unit T_i = (initialization, condition, terminate) is run by one skill:",
        "- skill: the skill's name (below); it fixes the type of `condition`.",
        "- initialization: how the unit starts. Units after the first start from the previous unit's final state by "
        "default (leave initialization out); the first unit spawns standing at the origin unless `spawn` says otherwise.",
        "- condition: the skill's condition: its fields are listed with the skill.",
        "- terminate: when the unit ends: one predicate, or {\"kind\": \"any\"|\"all\", \"of\": [predicates]}. "
        "A timeout predicate is a failure; the others end the unit successfully.",
        "- name (optional, unique in the program) and on_failure: \"abort\" (default), \"skip\" or {\"retry\": n}.",
        "Conventions: world frame, Z up, metres, seconds, radians (heading 0 = facing +x, counter-clockwise positive). "
        "Object references (object, target, near, on, ...) must name objects of the scene, of the kind the field "
        "says. A carry_to or put_down unit without `object` handles the box of the latest pick_up unit.",
        "",
        "Initialization fields:",
        *_fields(Initialization.model_json_schema(), Initialization.model_json_schema().get("$defs", {}), named),
        "",
        "# Skills",
        "[trained]: a checkpoint is installed and the skill runs here now; [not trained yet]: valid in a program, "
        "but it cannot run here yet." + (" Use only [trained] skills." if runnable_only else ""),
    ]
    for skill in SKILLS:
        mark = "[trained]" if skill in trained and runs_here else "[not trained yet]"
        cls = CONDITION_CLASSES[skill]
        block = _model_block(f"{skill} {mark}", cls.model_json_schema(), named)
        end = ("terminate defaults to schedule_complete" if skill in SCHEDULED_SKILLS
               else "terminate is required (schedule_complete does not apply)")
        out += [block[0] + f" Its {end}. Condition fields:", *block[1:]]
    out += ["", "# Terminate predicates (\"kind\" selects one)"]
    for cls in _predicate_classes():
        kind = cls.model_fields["kind"].default
        block = _model_block(kind, cls.model_json_schema(), named, skip=("kind",))
        out += block
    nested = _describe_defs(named, all_defs, described)
    if nested:
        out += ["", "# Types used above", *nested]
    if "tracking" in trained and runs_here:
        out += _clip_lines(library_dir)
    out += ["", "# Scene"]
    if scene is not None:
        out.append("The scene is fixed: the program's `scene` will be replaced by this one, so refer to these objects "
                   "by name and do not add others.")
        out += _scene_lines(scene) if scene.objects else ["(no objects: only the humanoid and the floor)"]
    else:
        out.append("No scene is given: define the objects the task needs in `scene.objects` (or leave it "
                   "{\"objects\": []}). Object kinds:")
        out += _describe_defs({"Box", "Platform", "Chair", "StrikeTarget", "PathMarker"}, all_defs, set())
    out += [
        "",
        "# Answer",
        "Answer with ONE JSON object, the whole program, matching this JSON Schema; no prose, no comments, "
        "no code fences:",
        json.dumps(schema, separators=(",", ":"), ensure_ascii=False),
    ]
    return "\n".join(out) + "\n"
