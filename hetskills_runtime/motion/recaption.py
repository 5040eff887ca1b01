"""Captions from motion for the library clips that have no labels of their own.

LAFAN1 takes and the SAMP clips come without text, and a take's theme does not describe one of
its segments; these clips are captioned from their own frames by :mod:`.captioner` (tag
``caption_source: captioner``), unless ``caption_overrides.yaml`` lists them (tag
``caption_source: override``). The starter datasets keep their templated captions
(:mod:`.captions`), HumanML3D cuts their own.

``hetskills data build`` captions such clips as it writes them (:func:`motion_caption_entry`);
:func:`recaption` (``hetskills data caption``) redoes it on an existing library without
rebuilding it, after the captioner or the override file changed.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from .caption_overrides import DEFAULT_OVERRIDES, CaptionOverride, find_override, load_caption_overrides
from .captioner import CAPTIONER_VERSION, caption_clip
from .clip import MotionClip
from .library import ClipEntry, Manifest

CAPTIONER_SOURCE = "captioner"
OVERRIDE_SOURCE = "override"
# Datasets whose whole clips (not only segments) are captioned from motion: SAMP (the UniHSI
# conversion in shared/data, and SAMP pkl files given with --samp).
MOTION_CAPTIONED_DATASETS = ("samp-unihsi", "samp")
CAPTION_COUNT = 3


def captioned_by_motion(entry: ClipEntry) -> bool:
    """Whether the entry's captions come (or should come) from the captioner or an override:
    tagged so, or without captions and a segment of a take or a SAMP clip."""
    if entry.tags.get("caption_source") in (CAPTIONER_SOURCE, OVERRIDE_SOURCE):
        return True
    return not entry.captions and (entry.take is not None or entry.dataset in MOTION_CAPTIONED_DATASETS)


def motion_caption_entry(entry: ClipEntry, clip: MotionClip, overrides: list[CaptionOverride]) -> ClipEntry:
    """``entry`` with captions from its override, else from the captioner over ``clip`` (its frames)."""
    override = find_override(overrides, entry.id, entry.take, entry.take_start, entry.duration)
    if override is not None:
        captions, source = list(override.sentences), OVERRIDE_SOURCE
    else:
        captions, source = caption_clip(clip, entry.id, count=CAPTION_COUNT), CAPTIONER_SOURCE
    tags = dict(entry.tags, caption_source=source, captioner_version=str(CAPTIONER_VERSION))
    return entry.model_copy(update={"captions": captions, "caption_spans": [], "tags": tags})


def is_current(entry: ClipEntry, overrides: list[CaptionOverride]) -> bool:
    """Whether the entry's motion captions are what :func:`motion_caption_entry` would give now
    (without running the captioner: same captioner version, same override or none)."""
    override = find_override(overrides, entry.id, entry.take, entry.take_start, entry.duration)
    if override is not None:
        return entry.tags.get("caption_source") == OVERRIDE_SOURCE and entry.captions == list(override.sentences)
    return bool(entry.captions) and entry.tags.get("caption_source") == CAPTIONER_SOURCE and entry.tags.get("captioner_version") == str(CAPTIONER_VERSION)


def refresh_motion_captions(entry: ClipEntry, library: Path, overrides: list[CaptionOverride], force: bool = False) -> ClipEntry:
    """``entry`` re-captioned from its clip file when its captions are not current (or ``force``)."""
    if not force and is_current(entry, overrides):
        return entry
    return motion_caption_entry(entry, MotionClip.load(Path(library) / entry.file), overrides)


@dataclass
class RecaptionSummary:
    captioned: list[str] = field(default_factory=list)  # from the captioner
    overridden: list[str] = field(default_factory=list)  # from the override file
    unchanged: int = 0  # captioned from motion, already current
    unused_overrides: list[CaptionOverride] = field(default_factory=list)  # matching no clip


def recaption(library: str | Path, overrides_path: str | Path = DEFAULT_OVERRIDES, force: bool = False) -> RecaptionSummary:
    """Updates the captions of the library's motion-captioned clips (see :func:`captioned_by_motion`)
    in its manifest, in place: one atomic write of ``manifest.json`` at the end (the clips are
    untouched). Entries already current are kept unless ``force``."""
    library = Path(library)
    manifest = Manifest.read(library)
    overrides = load_caption_overrides(overrides_path)
    summary = RecaptionSummary()
    used: set[int] = set()
    clips = []
    for entry in manifest.clips:
        if captioned_by_motion(entry):
            new = refresh_motion_captions(entry, library, overrides, force=force)
            override = find_override(overrides, entry.id, entry.take, entry.take_start, entry.duration)
            if override is not None:
                used.add(id(override))
            if new is entry:
                summary.unchanged += 1
            else:
                (summary.overridden if new.tags["caption_source"] == OVERRIDE_SOURCE else summary.captioned).append(entry.id)
            entry = new
        clips.append(entry)
    summary.unused_overrides = [o for o in overrides if id(o) not in used]
    manifest.model_copy(update={"clips": clips}).write(library)
    return summary
