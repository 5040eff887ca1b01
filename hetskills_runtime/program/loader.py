"""Load skill programs from YAML with errors that point: ``file:line:col path: what was expected``.

Loading composes the YAML into nodes (keeping every node's line and column), builds plain
data from them (duplicate keys, non-string keys, unknown tags and alias bombs are errors),
validates it against the JSON Schema (``schemas/program.schema.json``, generated from the
models by ``hetskills schema``) for precise locations, then with the pydantic models for the
semantic checks (scene references, exclusive fields, sequence rules). Every problem becomes
one line of a :class:`ProgramError`::

    two_boxes.yaml:41:17 units[2].condition.object: 'box3' is not an object of the scene (box1, box2, desk)

Lines and columns are 1-based. :func:`dump_program` writes a program back as YAML.
"""

from __future__ import annotations

import ast
import difflib
import json
import math
import re
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any, Iterable, Optional, Union

import yaml
from pydantic import BaseModel, ValidationError

from .models import Program, program_model, registered_units

__all__ = [
    "SCHEMA_PATH", "Problem", "ProgramError", "dump_program", "load_program", "parse_program",
    "program_json_schema", "save_program", "schema_text",
]

SCHEMA_PATH = Path(__file__).resolve().parents[2] / "schemas" / "program.schema.json"
"""The checked-in schema (``schemas/program.schema.json`` at the repository root)."""

MAX_NODES = 200_000
MAX_DEPTH = 64
MAX_PROBLEMS = 50

Path_ = tuple[Union[str, int], ...]


# -- errors ----------------------------------------------------------------------------------


@dataclass(frozen=True)
class Problem:
    """One located problem. ``line``/``column`` are 1-based (None when the file could not be read)."""

    file: str
    line: Optional[int]
    column: Optional[int]
    path: str
    message: str

    def __str__(self) -> str:
        where = f"{self.file}:{self.line}:{self.column}" if self.line is not None else self.file
        return f"{where} {self.path}: {self.message}"


class ProgramError(ValueError):
    """An invalid program; ``str()`` is one line per problem, ``problems`` the located list."""

    def __init__(self, problems: list[Problem]):
        self.problems = problems
        super().__init__("\n".join(str(p) for p in problems))


_PLAIN_KEY = re.compile(r"[A-Za-z_][A-Za-z0-9_\-]*")


def format_path(path: Iterable[Union[str, int]]) -> str:
    """``('units', 2, 'condition', 'object')`` -> ``units[2].condition.object``; ``program`` for the root."""
    path = list(path)
    out = ""
    for k in path[:24]:
        if isinstance(k, int):
            out += f"[{k}]"
        elif _PLAIN_KEY.fullmatch(k):  # whole key: "A\n" (a YAML key can end in a newline) is quoted
            out += f".{k}" if out else k
        else:  # odd keys (spaces, dots, control characters) quoted, escaped, never blank
            esc = k.encode("unicode_escape").decode("ascii").replace("'", "\\'").replace(" ", "\\x20")
            out += f"['{esc}']"
    if len(path) > 24:
        out += "..."
    return out or "program"


class _Located(Exception):
    def __init__(self, mark, message: str, path: Path_ = ()):
        self.mark, self.message, self.path = mark, message, path


# -- YAML with positions ---------------------------------------------------------------------


class _Loader(getattr(yaml, "CSafeLoader", yaml.SafeLoader)):  # libyaml when available
    """SafeLoader with YAML 1.2 booleans: only true/false, so keys like ``on`` (``placed.on``)
    and values like ``yes``/``no``/``off`` stay strings."""


_BOOL = "tag:yaml.org,2002:bool"
_Loader.yaml_implicit_resolvers = {
    first: [(tag, rx) for tag, rx in resolvers if tag != _BOOL]
    for first, resolvers in yaml.SafeLoader.yaml_implicit_resolvers.items()
}
_Loader.add_implicit_resolver(_BOOL, re.compile(r"^(?:true|True|TRUE|false|False|FALSE)$"), list("tTfF"))


class _Doc:
    """Plain data built from YAML nodes plus the (line, column) of every value and key."""

    def __init__(self, text: str):
        self.values: dict[Path_, tuple[int, int]] = {}
        self.keys: dict[Path_, tuple[int, int]] = {}
        self._count = 0
        loader = _Loader(text)
        try:
            node = loader.get_single_node()
            if node is None:
                raise _Located(None, "empty document; expected a mapping with name, scene and units")
            self._loader = loader
            self.data = self._build(node, (), frozenset())
        finally:
            loader.dispose()

    @staticmethod
    def _pos(mark) -> tuple[int, int]:
        return (mark.line + 1, mark.column + 1)

    def _build(self, node, path: Path_, active: frozenset) -> Any:
        self._count += 1
        if self._count > MAX_NODES:
            raise _Located(node.start_mark, f"document too large (more than {MAX_NODES} nodes after expanding aliases)", path)
        if len(path) > MAX_DEPTH:
            raise _Located(node.start_mark, f"nested more than {MAX_DEPTH} levels deep", path)
        if id(node) in active:
            raise _Located(node.start_mark, "recursive alias", path)
        self.values.setdefault(path, self._pos(node.start_mark))
        if isinstance(node, yaml.ScalarNode):
            return self._scalar(node, path)
        active = active | {id(node)}
        if isinstance(node, yaml.SequenceNode):
            if node.tag != "tag:yaml.org,2002:seq":
                raise _Located(node.start_mark, f"unsupported YAML tag {node.tag!r}", path)
            return [self._build(child, path + (i,), active) for i, child in enumerate(node.value)]
        if node.tag != "tag:yaml.org,2002:map":
            raise _Located(node.start_mark, f"unsupported YAML tag {node.tag!r}", path)
        try:
            self._loader.flatten_mapping(node)
        except yaml.constructor.ConstructorError as e:
            raise _Located(e.problem_mark or node.start_mark, e.problem or str(e), path) from None
        out: dict[str, Any] = {}
        for key_node, value_node in node.value:
            if not isinstance(key_node, yaml.ScalarNode):
                raise _Located(key_node.start_mark, "keys must be plain strings, got a collection", path)
            key = self._scalar(key_node, path)
            if not isinstance(key, str):
                raise _Located(key_node.start_mark, f"keys must be strings, got {_got(key)}", path)
            if key in out:
                first = self.keys[path + (key,)]
                raise _Located(key_node.start_mark, f"duplicate key {key!r} (first at line {first[0]})", path + (key,))
            self.keys[path + (key,)] = self._pos(key_node.start_mark)
            out[key] = self._build(value_node, path + (key,), active)
        return out

    def _scalar(self, node, path: Path_) -> Any:
        try:
            return self._loader.construct_object(node, deep=True)
        except yaml.constructor.ConstructorError as e:
            raise _Located(e.problem_mark or node.start_mark, e.problem or str(e), path) from None
        except (ValueError, TypeError, OverflowError) as e:  # e.g. an invalid !!timestamp or !!binary
            raise _Located(node.start_mark, f"cannot read {node.tag.rsplit(':', 1)[-1]} value: {e}", path) from None

    def position(self, path: Path_, key: bool = False) -> tuple[int, int]:
        """Position of the value (or the key) at ``path``, else of its nearest ancestor."""
        if key and path in self.keys:
            return self.keys[path]
        while path not in self.values and path:
            path = path[:-1]
        return self.values.get(path, (1, 1))


def _parse_yaml(text: str, filename: str) -> _Doc:
    def problem(mark, message: str, path: Path_ = ()) -> ProgramError:
        line, col = (mark.line + 1, mark.column + 1) if mark is not None else (1, 1)
        return ProgramError([Problem(filename, line, col, format_path(path) if path else "yaml", message)])

    try:
        return _Doc(text)
    except _Located as e:
        raise problem(e.mark, e.message, e.path) from None
    except yaml.MarkedYAMLError as e:
        mark = e.problem_mark or e.context_mark
        message = " ".join(x for x in (e.context, e.problem) if x) or str(e).splitlines()[0]
        raise problem(mark, message) from None
    except yaml.YAMLError as e:  # e.g. a reader error on control characters
        mark = getattr(e, "mark", None) or None
        raise problem(mark, str(e).splitlines()[0] if str(e) else "not valid YAML") from None
    except RecursionError:
        raise problem(None, "nested too deeply") from None


# -- JSON Schema -----------------------------------------------------------------------------


def program_json_schema() -> dict:
    """The program JSON Schema, generated from :func:`~.models.program_model` (the registered skills' units included)."""
    schema = program_model().model_json_schema()
    return {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "$id": "https://hetskills.dev/schemas/program.schema.json",
        **schema,
    }


def schema_text() -> str:
    """The schema as written to ``schemas/program.schema.json`` (stable formatting)."""
    return json.dumps(program_json_schema(), indent=2, ensure_ascii=False) + "\n"


def _validator():
    return _validator_for(registered_units())


@lru_cache(maxsize=4)
def _validator_for(extra_units: tuple):
    """A Draft 2020-12 validator for the program schema whose oneOf/anyOf descend only into
    the branch the instance selects (by the schema's ``discriminator``, else by JSON type) when
    exactly one can match; equivalent to plain oneOf/anyOf there, and fast."""
    import jsonschema
    from jsonschema.exceptions import ValidationError as SchemaError

    # The checked-in schema, unless a registered skill brings a unit it does not have yet (until `hetskills schema`).
    schema = json.loads(SCHEMA_PATH.read_text()) if SCHEMA_PATH.is_file() and not extra_units else program_json_schema()
    helper = _SchemaErrors(schema)
    base = jsonschema.Draft202012Validator

    def select(instance: Any, branches: list, here: dict) -> Union[int, SchemaError, None]:
        disc = here.get("discriminator")
        if isinstance(disc, dict) and disc.get("mapping") and isinstance(instance, dict):
            prop, mapping = disc["propertyName"], disc["mapping"]
            names = ", ".join(mapping)
            if prop not in instance:
                return SchemaError(f"missing; expected one of: {names}", validator="discriminator", path=[prop])
            tag = instance[prop]
            if not isinstance(tag, str) or tag not in mapping:
                close = difflib.get_close_matches(str(tag), list(mapping), n=1)
                hint = f" (did you mean {close[0]!r}?)" if close else ""
                return SchemaError(f"unknown {prop} {_got(tag)}{hint}; expected one of: {names}", validator="discriminator", path=[prop])
            found = [i for i, b in enumerate(branches) if b.get("$ref") == mapping[tag]]
            return found[0] if len(found) == 1 else None
        kind = _json_type(instance)
        fits = [i for i, b in enumerate(branches) if (t := helper.types(b)) is None or kind in t]
        return fits[0] if len(fits) == 1 else None

    def dispatch(fallback):
        def keyword(validator, branches, instance, here):
            chosen = select(instance, branches, here)
            if isinstance(chosen, SchemaError):
                yield chosen
            elif chosen is None:
                yield from fallback(validator, branches, instance, here)
            else:
                yield from validator.descend(instance, branches[chosen], schema_path=chosen)

        return keyword

    cls = jsonschema.validators.extend(
        base, {"oneOf": dispatch(base.VALIDATORS["oneOf"]), "anyOf": dispatch(base.VALIDATORS["anyOf"])}
    )
    return cls(schema), schema


def _got(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if v is None:
        return "null"
    if isinstance(v, str):
        return repr(v) if len(v) <= 40 else repr(v[:37] + "...")
    if isinstance(v, float):
        return repr(v) if math.isfinite(v) else str(v)
    if isinstance(v, int):
        return str(v) if abs(v) < 10**30 else "a huge integer"
    if isinstance(v, list):
        return f"a list of {len(v)} item{'' if len(v) == 1 else 's'}"
    if isinstance(v, dict):
        return "a mapping"
    return f"a {type(v).__name__}"


class _SchemaErrors:
    """Turns jsonschema errors into (path, at_key, message), choosing union branches by tag or type."""

    def __init__(self, root: dict):
        self.root = root

    def resolve(self, schema: Any) -> dict:
        seen = 0
        while isinstance(schema, dict) and "$ref" in schema and seen < 32:
            ref = schema["$ref"]
            node: Any = self.root
            for part in ref.lstrip("#/").split("/"):
                node = node[part] if part else node
            schema, seen = node, seen + 1
        return schema if isinstance(schema, dict) else {}

    def types(self, schema: Any) -> Optional[set[str]]:
        """JSON types the schema can accept (``number`` covers integers); None if not known."""
        s = self.resolve(schema)
        if "const" in s:
            return {_json_type(s["const"])}
        if "enum" in s:
            return {_json_type(v) for v in s["enum"]}
        t = s.get("type")
        if isinstance(t, str):
            return {"number"} if t == "integer" else {t}
        if isinstance(t, list):
            return {"number" if x == "integer" else x for x in t}
        out: set[str] = set()
        for key in ("oneOf", "anyOf"):
            for sub in s.get(key, []):
                t = self.types(sub)
                if t is None:
                    return None
                out |= t
        if not out and "properties" in s:
            out.add("object")
        return out or None

    def describe(self, schema: Any) -> str:
        s = self.resolve(schema)
        if "const" in s:
            return repr(s["const"])
        if "enum" in s:
            vals = [repr(v) for v in s["enum"]]
            return vals[0] if len(vals) == 1 else "one of " + ", ".join(vals)
        disc = s.get("discriminator")
        if isinstance(disc, dict) and disc.get("mapping"):
            return f"a mapping with {disc['propertyName']}: " + ", ".join(disc["mapping"])
        for key in ("oneOf", "anyOf"):
            if key in s:
                parts = [self.describe(x) for x in s[key] if self.resolve(x).get("type") != "null"]
                return " or ".join(dict.fromkeys(parts))
        t = s.get("type")
        if t == "object":
            disc = s.get("discriminator")
            keys = list(s.get("properties", {}))
            return "a mapping with keys " + ", ".join(keys) if keys and not disc else "a mapping"
        if t == "array":
            prefix = s.get("prefixItems")
            if prefix:
                inner = self.describe(prefix[0])
                return f"a list of {len(prefix)} {_plural(inner)}"
            lo, hi = s.get("minItems"), s.get("maxItems")
            inner = _plural(self.describe(s.get("items", {}))) if s.get("items") else "items"
            if lo is not None and hi is not None and lo != hi:
                return f"a list of {lo} to {hi} {inner}"
            return f"a list of {inner}"
        return {"string": "a string", "number": "a number", "integer": "an integer", "boolean": "true or false",
                "null": "null"}.get(t, "a value")

    def explain(self, err) -> list[tuple[Path_, bool, str]]:
        path: Path_ = tuple(err.absolute_path)
        inst, v, vv, schema = err.instance, err.validator, err.validator_value, err.schema
        if v == "discriminator":
            return [(path, False, err.message)]
        if v in ("oneOf", "anyOf"):
            return self._union(err, path)
        if v == "type":
            return [(path, False, f"expected {self.describe(schema)}, got {_got(inst)}")]
        if v == "required":
            key = _quoted(err.message, "is a required property")
            sub = schema.get("properties", {}).get(key, {})
            return [(path + (key,), False, f"missing; expected {self.describe(sub)}")]
        if v == "additionalProperties":
            allowed = list(schema.get("properties", {}))
            out = []
            for key in inst:
                if key not in allowed:
                    close = difflib.get_close_matches(str(key), allowed, n=1)
                    hint = f"did you mean {close[0]!r}? " if close else ""
                    out.append((path + (key,), True, f"unknown key; {hint}expected one of: {', '.join(allowed)}"))
            return out
        if v in ("const", "enum"):
            return [(path, False, f"expected {self.describe(schema)}, got {_got(inst)}")]
        if v in ("minimum", "maximum", "exclusiveMinimum", "exclusiveMaximum"):
            op = {"minimum": ">=", "maximum": "<=", "exclusiveMinimum": ">", "exclusiveMaximum": "<"}[v]
            what = "an integer" if schema.get("type") == "integer" else "a number"
            return [(path, False, f"expected {what} {op} {vv:g}, got {_got(inst)}")]
        if v in ("minItems", "maxItems"):
            lo, hi = schema.get("minItems"), schema.get("maxItems")
            n = len(inst)
            if lo is not None and lo == hi:
                want = f"exactly {lo} item{'s' if lo != 1 else ''}"
            elif v == "minItems":
                want = f"at least {vv} item{'s' if vv != 1 else ''}"
            else:
                want = f"at most {vv} items"
            return [(path, False, f"expected {want}, got {n}")]
        if v == "minLength":
            return [(path, False, "expected a non-empty string" if vv == 1 else f"expected at least {vv} characters")]
        if v == "maxLength":
            return [(path, False, f"expected at most {vv} characters")]
        if v == "pattern":
            return [(path, False, f"expected a string matching {vv}, got {_got(inst)}")]
        return [(path, False, err.message)]

    def _union(self, err, path: Path_) -> list[tuple[Path_, bool, str]]:
        # The validator descends into the one branch an instance selects (by discriminator
        # or JSON type); a oneOf/anyOf error left here means no branch fits the instance.
        return [(path, False, f"expected {self.describe(err.schema)}, got {_got(err.instance)}")]


def _plural(desc: str) -> str:
    """``a number`` -> ``numbers``, ``a mapping with keys x`` -> ``mappings with keys x``, ..."""
    for a, b in (("a number", "numbers"), ("a string", "strings"), ("an integer", "integers"),
                 ("a mapping", "mappings"), ("a list", "lists")):
        if desc == a or desc.startswith(a + " "):
            return b + desc[len(a):]
    return desc


def _json_type(v: Any) -> str:
    if isinstance(v, bool):
        return "boolean"
    if v is None:
        return "null"
    if isinstance(v, (int, float)):
        return "number"
    if isinstance(v, str):
        return "string"
    if isinstance(v, list):
        return "array"
    if isinstance(v, dict):
        return "object"
    return type(v).__name__


def _quoted(message: str, suffix: str) -> str:
    head = message[: -len(suffix)].strip() if message.endswith(suffix) else message
    try:
        value = ast.literal_eval(head)
        return value if isinstance(value, str) else head
    except (ValueError, SyntaxError):
        return head


# -- pydantic errors -------------------------------------------------------------------------


def _walk_loc(data: Any, loc: tuple) -> tuple[Path_, Optional[str]]:
    """The data path a pydantic ``loc`` names (union tags skipped) and a missing key at its end."""
    path: Path_ = ()
    node = data
    for i, k in enumerate(loc):
        if isinstance(node, dict) and isinstance(k, str) and k in node:
            path, node = path + (k,), node[k]
        elif isinstance(node, list) and isinstance(k, int) and 0 <= k < len(node):
            path, node = path + (k,), node[k]
        elif i == len(loc) - 1 and isinstance(node, dict) and isinstance(k, str) and not k.startswith(("function-", "tagged-")):
            return path, k
    return path, None


def _pydantic_message(e: dict) -> str:
    msg = e.get("msg", "")
    for prefix in ("Value error, ", "Assertion failed, "):
        if msg.startswith(prefix):
            msg = msg[len(prefix):]
    if e.get("type") == "missing":
        return "missing (required)"
    if msg.startswith("Input should be "):
        return "expected " + msg[len("Input should be "):] + f", got {_got(e.get('input'))}"
    return msg


# -- public API ------------------------------------------------------------------------------


def parse_program(text: str, filename: str = "<string>") -> Program:
    """Validate YAML ``text`` as a program; :class:`ProgramError` (located lines) if invalid."""
    doc = _parse_yaml(text, filename)
    data = doc.data

    def problems(items: Iterable[tuple[Path_, bool, str]]) -> ProgramError:
        seen, out = set(), []
        for path, at_key, message in items:
            line, col = doc.position(path, at_key)
            p = Problem(filename, line, col, format_path(path), message)
            if (p.line, p.column, p.path, p.message) not in seen:
                seen.add((p.line, p.column, p.path, p.message))
                out.append(p)
        out.sort(key=lambda p: (p.line or 0, p.column or 0))
        if len(out) > MAX_PROBLEMS:
            rest = len(out) - MAX_PROBLEMS
            out = out[:MAX_PROBLEMS] + [Problem(filename, out[MAX_PROBLEMS].line, out[MAX_PROBLEMS].column, "program", f"... and {rest} more problems")]
        return ProgramError(out)

    validator, schema = _validator()
    explain = _SchemaErrors(schema)
    try:
        errors = list(validator.iter_errors(data))
    except RecursionError:
        raise problems([((), False, "nested too deeply")]) from None
    if errors:
        raise problems(item for err in errors for item in explain.explain(err))
    try:
        program = program_model().model_validate(data)
    except ValidationError as exc:
        items = []
        for e in exc.errors(include_url=False):
            path, missing = _walk_loc(data, tuple(e["loc"]))
            message = _pydantic_message(e)
            if missing is not None:
                items.append((path + (missing,), False, message))
            else:
                items.append((path, False, message))
        raise problems(items) from None
    except RecursionError:
        raise problems([((), False, "nested too deeply")]) from None
    program._source_name, program._positions = filename, dict(doc.values)  # for located compile problems
    return program


def load_program(path: Union[str, Path]) -> Program:
    """Load and validate a program file; errors name the file as given."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        reason = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)
        raise ProgramError([Problem(str(path), None, None, "program", f"cannot read the file: {reason}")]) from None
    program = parse_program(text, str(path))
    program._source_path = path.resolve()
    return program


# -- dumping ---------------------------------------------------------------------------------

_ALWAYS = frozenset({"kind", "skill", "terminate"})


def _plain(value: Any) -> Any:
    if isinstance(value, BaseModel):
        out: dict[str, Any] = {}
        for name, field in type(value).model_fields.items():
            v = getattr(value, name)
            if name not in _ALWAYS and not field.is_required():
                if v == field.get_default(call_default_factory=True):
                    continue
            out[name] = _plain(v)
        return out
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    return value


class _Dumper(yaml.SafeDumper):
    pass


def _represent_list(dumper: yaml.SafeDumper, data: list):
    flow = all(isinstance(x, (int, float, str, bool)) or x is None for x in data) and len(data) <= 8
    return dumper.represent_sequence("tag:yaml.org,2002:seq", data, flow_style=flow)


_Dumper.add_representer(list, _represent_list)


def dump_program(program: Program) -> str:
    """The program as YAML: fields in model order, defaults left out (``kind``, ``skill`` and ``terminate`` always kept)."""
    data = _plain(program)
    return yaml.dump(data, Dumper=_Dumper, sort_keys=False, default_flow_style=False, allow_unicode=True, width=100)


def save_program(program: Program, path: Union[str, Path]) -> Path:
    path = Path(path)
    path.write_text(dump_program(program), encoding="utf-8")
    return path
