"""Typed configs: nested dataclasses built from YAML dicts, unknown keys rejected by path."""

from __future__ import annotations

import dataclasses
import typing


def load_yaml_config(cls, path, overrides: dict | None = None, upgrade=None):
    """``cls`` from the YAML file at ``path`` (None: defaults) with ``overrides`` (dotted keys -> values,
    e.g. from ``--set``) applied, then ``upgrade(data)`` (e.g. an older config form) and :func:`from_dict`."""
    from pathlib import Path

    import yaml

    data: dict = {}
    if path is not None:
        try:
            data = yaml.safe_load(Path(path).read_text()) or {}
        except (OSError, yaml.YAMLError) as exc:
            raise ValueError(f"{path}: cannot read the config ({exc})") from exc
    for key, value in (overrides or {}).items():
        node = data
        *parents, leaf = key.split(".")
        for p in parents:
            node = node.setdefault(p, {})
        node[leaf] = value
    if upgrade is not None:
        data = upgrade(data)
    return from_dict(cls, data, where=str(path or "config"))


def from_dict(cls, data: dict, where: str = "config"):
    """``cls(**data)`` recursively for dataclass fields; errors name the dotted field path."""
    if not isinstance(data, dict):
        raise ValueError(f"{where}: expected a mapping for {cls.__name__}, got {type(data).__name__}")
    hints = typing.get_type_hints(cls)
    known = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - set(known))
    if unknown:
        raise ValueError(f"{where}: unknown key(s) {', '.join(unknown)} for {cls.__name__}; expected: {', '.join(known)}")
    values = {}
    for name, value in data.items():
        kind = hints[name]
        if dataclasses.is_dataclass(kind) and isinstance(kind, type):
            values[name] = from_dict(kind, value, f"{where}.{name}")
        else:
            values[name] = value
    return cls(**values)
