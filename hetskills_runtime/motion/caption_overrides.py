"""Hand-written captions that replace the captioner's for listed clips or segments.

The library build captions LAFAN1 segments and SAMP clips from their motion
(:mod:`.captioner`); where that gets a segment wrong, or misses what matters in it, an entry in
``hetskills_runtime/motion/data/caption_overrides.yaml`` (checked in) gives its sentences::

    overrides:
      - clip: lafan_obstacles1_subject5   # a take: its segment [start, end] (seconds into the take)
        start: 17.87
        end: 27.8
        sentences:
          - a person climbs over an obstacle, then walks on
      - clip: samp_armchair001_s001       # or a clip / segment id itself (start and end optional)
        sentences:
          - a person sits down in an armchair

A segment matches when ``start`` and ``end`` are within :data:`SPAN_TOLERANCE` seconds of its span
in the take (``take_start`` and ``take_start + duration`` in the manifest; ``hetskills data list``
shows the ids). ``hetskills data build`` and ``hetskills data caption`` read the file; a malformed
entry stops them with the file, the entry number and its line.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import yaml

DEFAULT_OVERRIDES = Path(__file__).resolve().parent / "data" / "caption_overrides.yaml"
SPAN_TOLERANCE = 0.5  # s: segments overlap by 1 s, so their spans differ by several seconds
_KEYS = {"clip", "start", "end", "sentences"}


class CaptionOverrideError(ValueError):
    """The override file is malformed; the message names the file, the entry and its line."""


@dataclass(frozen=True)
class CaptionOverride:
    clip: str  # a take id (with start and end) or a clip id
    start: float | None
    end: float | None
    sentences: tuple[str, ...]
    where: str  # "FILE: entry N (line L)", for messages

    def matches(self, clip_id: str, take: str | None, take_start: float, duration: float) -> bool:
        """Whether this override is for the clip ``clip_id`` (a segment of ``take`` starting
        ``take_start`` seconds into it, or a whole clip when ``take`` is None)."""
        if self.clip == clip_id:
            return self.start is None or self._span_is(take_start if take else 0.0, duration)
        return take is not None and self.clip == take and self._span_is(take_start, duration)

    def _span_is(self, start: float, duration: float) -> bool:
        assert self.start is not None and self.end is not None
        return abs(self.start - start) <= SPAN_TOLERANCE and abs(self.end - (start + duration)) <= SPAN_TOLERANCE


def load_caption_overrides(path: str | Path = DEFAULT_OVERRIDES) -> list[CaptionOverride]:
    """The overrides in ``path`` (none when the file is missing, empty or lists none)."""
    path = Path(path)
    if not path.is_file():
        return []
    text = path.read_text()
    try:
        root = yaml.compose(text)
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        line = f"line {mark.line + 1}: " if mark is not None else ""
        raise CaptionOverrideError(f"{path}: {line}not valid YAML ({getattr(exc, 'problem', None) or exc})") from None
    if data is None:
        return []
    if not isinstance(data, dict) or set(data) - {"overrides"}:
        raise CaptionOverrideError(f"{path}: expected a mapping with one key, 'overrides' (a list of entries)")
    items = data.get("overrides") or []
    if not isinstance(items, list):
        raise CaptionOverrideError(f"{path}: 'overrides' must be a list of entries")
    nodes = _entry_nodes(root)
    out: list[CaptionOverride] = []
    for k, item in enumerate(items):
        line = nodes[k].start_mark.line + 1 if k < len(nodes) else None
        where = f"{path}: entry {k + 1}" + (f" (line {line})" if line else "")
        out.append(_entry(item, where))
    return out


def _entry_nodes(root) -> list:
    """The YAML nodes of the entries (for their line numbers)."""
    if not isinstance(root, yaml.MappingNode):
        return []
    for key, value in root.value:
        if key.value == "overrides" and isinstance(value, yaml.SequenceNode):
            return list(value.value)
    return []


def _entry(item, where: str) -> CaptionOverride:
    if not isinstance(item, dict):
        raise CaptionOverrideError(f"{where}: expected a mapping with clip, start, end, sentences; got {item!r}")
    unknown = set(item) - _KEYS
    if unknown:
        raise CaptionOverrideError(f"{where}: unknown key(s) {', '.join(sorted(map(str, unknown)))}; the keys are clip, start, end, sentences")
    clip = item.get("clip")
    if not isinstance(clip, str) or not clip.strip():
        raise CaptionOverrideError(f"{where}: 'clip' must be a clip or take id, got {clip!r}")
    start, end = item.get("start"), item.get("end")
    if (start is None) != (end is None):
        raise CaptionOverrideError(f"{where}: give both 'start' and 'end' (seconds into the take), or neither")
    for name, value in (("start", start), ("end", end)):
        if value is not None and (isinstance(value, bool) or not isinstance(value, (int, float)) or value < 0):
            raise CaptionOverrideError(f"{where}: '{name}' must be a number of seconds >= 0, got {value!r}")
    if start is not None and not end > start:
        raise CaptionOverrideError(f"{where}: 'end' ({end}) must be after 'start' ({start})")
    sentences = item.get("sentences")
    if not isinstance(sentences, list) or not sentences or not all(isinstance(s, str) and s.strip() for s in sentences):
        raise CaptionOverrideError(f"{where}: 'sentences' must be a non-empty list of non-empty strings, got {sentences!r}")
    return CaptionOverride(
        clip.strip(), None if start is None else float(start), None if end is None else float(end),
        tuple(s.strip() for s in sentences), where,
    )


def find_override(overrides: list[CaptionOverride], clip_id: str, take: str | None, take_start: float, duration: float) -> CaptionOverride | None:
    """The first override that matches the clip (see :meth:`CaptionOverride.matches`)."""
    for o in overrides:
        if o.matches(clip_id, take, take_start, duration):
            return o
    return None
