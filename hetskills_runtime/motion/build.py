"""Building a motion library from a folder of source files (``hetskills data build``).

Each source file is imported, retargeted to SMPL (BVH, DeepMimic, poselib), measured
(:mod:`.quality`), resampled to the library rate and written as ``clips/<id>.npz`` with its
record ``retarget/<id>.npz``. A long take (``SourceFile.segment_seconds``) is written as
overlapping segments ``<id>_s<k>`` that name the take; a sitting clip gets the chair fitted
from its motion (:mod:`.scene_fit`) in its manifest entry. Segments and SAMP clips, which have no
labels, are captioned from their own frames (:mod:`.recaption`, :mod:`.captioner`) unless
``caption_overrides.yaml`` gives their sentences. Files run in worker processes, one torch thread each. The
manifest is rewritten after every finished clip, so an interrupted build keeps its work;
a second build reuses every clip whose source digest and importer version are unchanged.
A file that cannot be imported is skipped with a one-line reason, whatever the error, even
a worker process that dies on it; every other file is still built. Nothing is created
before the source is found.
"""

from __future__ import annotations

import os
import time
from collections import Counter
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from contextlib import closing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterator

from .caption_overrides import DEFAULT_OVERRIDES, CaptionOverride, load_caption_overrides
from .clip import ClipError
from .library import ClipEntry, Manifest, SkippedFile
from .quality import RECORD_DIR, quality_record, save_record
from .recaption import captioned_by_motion, motion_caption_entry, refresh_motion_captions
from .retarget import JointMapError, RetargetConfig
from .sources import SourceFile, discover, file_digest

# Bump when importing or retargeting changes what a clip file contains.
IMPORTER_VERSION = 3
CLIP_DIR = "clips"


@dataclass
class BuildConfig:
    source: Path | None
    library: Path
    fps: float = 30.0
    workers: int = 2
    retarget: RetargetConfig = field(default_factory=RetargetConfig)
    only: list[str] | None = None  # clip ids (or id prefixes) to build, default all
    extra: list[SourceFile] = field(default_factory=list)  # user sources (AMASS, SAMP, HumanML3D)
    joint_map: Path | None = None  # YAML joint map for BVH files that match no preset
    up: str | None = None  # up axis ("y" or "z") of BVH files that use no preset; None: the joint map's, else Y
    caption_overrides: Path | None = DEFAULT_OVERRIDES  # hand-written captions for listed segments (None: none)


@dataclass
class BuildSummary:
    library: Path
    built: list[str]
    reused: list[str]
    skipped: list[SkippedFile]
    entries: list[ClipEntry]
    seconds: float

    @property
    def minutes_of_motion(self) -> float:
        return sum(e.duration for e in self.entries) / 60.0

    def clips_per_content(self) -> Counter:
        return Counter(e.tags.get("content", "?") for e in self.entries)


IMPORT_ERRORS = (ClipError, JointMapError, ValueError, KeyError, OSError)  # bad input; any other error is reported with its type
Outcome = tuple[list[ClipEntry] | None, str | None]  # (entries, None) or (None, why the file was skipped)
WORKER_DIED = "the import process died on this file (out of memory, or a crash in native code)"


def load_source(sf: SourceFile):
    """The file as a SourceMotion (needs retargeting) or a MotionClip (already SMPL)."""
    from .importers.bvh import bvh_source, parse_bvh
    from .importers.deepmimic import deepmimic_source

    if sf.kind == "bvh":
        return bvh_source(parse_bvh(sf.path), unit_scale=sf.unit_scale, up=_up_axis(sf), name=sf.clip_id, meta=dict(sf.tags))
    if sf.kind == "deepmimic":
        return deepmimic_source(sf.path, sf.character, meta=dict(sf.tags))
    if sf.kind == "poselib":
        from .importers.poselib import poselib_source

        return poselib_source(sf.path, meta=dict(sf.tags))
    if sf.kind == "amass":
        from .importers.amass import load_amass

        return load_amass(sf.path)
    if sf.kind == "samp":
        from .importers.samp import load_samp

        return load_samp(sf.path)
    if sf.kind == "humanml3d":
        from .importers.amass import load_amass
        from .importers.humanml3d import _import_row

        row, name, mirror, root, amass_root = sf.humanml3d
        item = _import_row(row, name, mirror, root, amass_root, lambda _: load_amass(sf.path))
        if isinstance(item, str):
            raise ClipError(f"{root / 'index.csv'}: line {row.line}: {item}")
        sf.captions = [c.text for c in item.captions]
        sf.caption_spans = [[c.start, c.end] for c in item.captions]
        return item.clip
    raise ValueError(f"{sf.path}: unknown source kind '{sf.kind}'")


def _up_axis(sf: SourceFile) -> str:
    """A BVH's up axis: the one given for it, else its YAML joint map's ``up:``, else Y."""
    if sf.up is not None:
        return sf.up
    if sf.joint_map is not None and sf.preset is None:
        from .presets import load_joint_map

        return load_joint_map(sf.joint_map).up or "y"
    return "y"


def _joint_map(sf: SourceFile, joint_names: list[str]):
    from .presets import detect_preset, preset

    if sf.preset:
        return preset(sf.preset)
    if sf.joint_map is not None:
        from .presets import load_joint_map

        return load_joint_map(sf.joint_map)
    found = detect_preset(joint_names)
    if found is None:
        raise JointMapError(
            f"{sf.path}: no joint-map preset matches this skeleton's joints ({', '.join(joint_names)}); "
            "give one with --joint-map FILE.yaml mapping SMPL bodies to these joints, e.g. '{Pelvis: Hips, L_Hip: LeftUpLeg, ...}'"
        )
    return found


def import_file(sf: SourceFile, library: Path, fps: float, cfg: RetargetConfig, overrides: list[CaptionOverride] | None = None) -> list[ClipEntry]:
    """Imports one file into ``library`` (one clip, or the segments of a long take); raises one
    of IMPORT_ERRORS on bad input. Segments and SAMP clips get captions from their own frames, or
    from ``overrides`` (default: the checked-in override file)."""
    import torch

    from .clip import segment_bounds
    from .retarget import SourceMotion, retarget

    torch.set_num_threads(1)
    loaded = load_source(sf)
    record_path = library / RECORD_DIR / f"{sf.clip_id}.npz"
    if isinstance(loaded, SourceMotion):
        result = retarget(loaded, _joint_map(sf, loaded.joint_names), cfg)
        save_record(record_path, quality_record(result, loaded))
        clip = result.clip
    else:
        clip = loaded
        record_path.unlink(missing_ok=True)
    clip.name, clip.source = sf.clip_id, str(sf.path)
    clip = clip.resample(fps)
    scene = []
    tags = dict(sf.tags, source_sha1=file_digest(sf.path), importer_version=str(IMPORTER_VERSION))
    if sf.kind == "bvh" and _up_axis(sf) != "y":
        tags["up"] = _up_axis(sf)  # a rebuild with another up axis re-imports the file
    if sf.segment_seconds:
        tags["segments"] = segmenting(sf)  # a rebuild with other segment lengths re-cuts the take
    if sf.fit_scene:
        from .scene_fit import SCENE_FIT_VERSION, fit_scene

        scene = fit_scene(clip, sf.fit_scene)
        tags["scene_fit_version"] = str(SCENE_FIT_VERSION)
    bounds = segment_bounds(clip.num_frames, clip.fps, sf.segment_seconds, sf.segment_overlap) if sf.segment_seconds else [(0, clip.num_frames)]
    entries = []
    for k, (start, end) in enumerate(bounds):
        segmented = len(bounds) > 1
        clip_id = f"{sf.clip_id}_s{k:03d}" if segmented else sf.clip_id
        part = clip.frames(start, end) if segmented else clip
        part.name = clip_id
        part.save(library / CLIP_DIR / f"{clip_id}.npz")
        entry = ClipEntry(
            id=clip_id, file=f"{CLIP_DIR}/{clip_id}.npz", source=str(sf.path), dataset=sf.dataset,
            captions=sf.captions, caption_spans=sf.caption_spans, tags=tags, split=sf.split,
            duration=part.duration, num_frames=part.num_frames, fps=part.fps,
            take=sf.clip_id if segmented else None, take_start=round(start / clip.fps, 6), scene=scene,
        )
        if captioned_by_motion(entry):
            entry = motion_caption_entry(entry, part, load_caption_overrides() if overrides is None else overrides)
        entries.append(entry)
    return entries


def _reason(exc: BaseException) -> str:
    """One line saying why a file was skipped; errors outside IMPORT_ERRORS also name their type."""
    lines = str(exc).strip().splitlines()
    text = lines[0] if lines else ""
    if isinstance(exc, IMPORT_ERRORS) and text:
        return text
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def _worker(sf: SourceFile, library: Path, fps: float, cfg: RetargetConfig, overrides: list[CaptionOverride] | None = None) -> Outcome:
    try:
        return import_file(sf, library, fps, cfg, overrides), None
    except Exception as exc:  # any failure on one file skips that file, never the build
        return None, _reason(exc)


def _in_processes(
    todo: list[SourceFile], workers: int, library: Path, fps: float, cfg: RetargetConfig, overrides: list[CaptionOverride] | None = None,
) -> Iterator[tuple[SourceFile, Outcome]]:
    """``_worker`` on every file, in ``workers`` one-process pools given one file at a time, so that a
    process that dies is pinned on its file (which is skipped) and only its pool is replaced."""
    queue = list(reversed(todo))
    pools = [ProcessPoolExecutor(1) for _ in range(workers)]
    running: dict[Future, tuple[SourceFile, int]] = {}

    def submit(slot: int) -> None:
        if queue:
            sf = queue.pop()
            running[pools[slot].submit(_worker, sf, library, fps, cfg, overrides)] = (sf, slot)

    try:
        for slot in range(workers):
            submit(slot)
        while running:
            for future in wait(running, return_when=FIRST_COMPLETED).done:
                sf, slot = running.pop(future)
                try:
                    outcome = future.result()
                except BrokenProcessPool:
                    pools[slot].shutdown(wait=False)
                    pools[slot] = ProcessPoolExecutor(1)
                    outcome = None, WORKER_DIED
                except Exception as exc:  # e.g. a result that could not be sent back
                    outcome = None, _reason(exc)
                submit(slot)
                yield sf, outcome
    finally:
        for pool in pools:
            pool.shutdown(wait=True, cancel_futures=True)


def segmenting(sf: SourceFile) -> str | None:
    """How a source's long take is cut (``"<max s>/<overlap s>"``), None when it is not."""
    return f"{sf.segment_seconds:g}/{sf.segment_overlap:g}" if sf.segment_seconds else None


def _reusable(entries: list[ClipEntry], sf: SourceFile, library: Path, fps: float) -> bool:
    try:
        digest = file_digest(sf.path)
        up = _up_axis(sf) if sf.kind == "bvh" else "y"
    except (OSError, JointMapError):
        return False  # unreadable now: importing it says why
    if sf.fit_scene:
        from .scene_fit import SCENE_FIT_VERSION

        if any(e.tags.get("scene_fit_version") != str(SCENE_FIT_VERSION) for e in entries):
            return False
    return bool(entries) and all(
        entry.tags.get("importer_version") == str(IMPORTER_VERSION)
        and abs(entry.fps - fps) < 1e-6
        and (library / entry.file).is_file()
        and entry.tags.get("source_sha1") == digest
        and entry.tags.get("up", "y") == up
        and entry.tags.get("segments") == segmenting(sf)
        for entry in entries
    )


def _reused_entries(previous: list[ClipEntry], sf: SourceFile, library: Path, overrides: list[CaptionOverride]) -> list[ClipEntry] | None:
    """The entries of a reused file with labels, captions and split from the current discovery,
    not the old manifest; captions from motion are redone from the clip file unless still current.
    None when a clip file cannot be read (the file is then imported again)."""
    out = []
    for entry in previous:
        entry = entry.model_copy(update={"split": sf.split, "dataset": sf.dataset})
        if not sf.captions and captioned_by_motion(entry):
            try:
                entry = refresh_motion_captions(entry, library, overrides)
            except ClipError:
                return None
        elif sf.kind == "humanml3d":
            pass  # its captions come from its index row at import (discovery has none): keep them
        else:
            tags = {k: v for k, v in entry.tags.items() if k not in ("caption_source", "captioner_version")}
            entry = entry.model_copy(update={"captions": sf.captions, "tags": tags})
        out.append(entry)
    return out


def build_library(cfg: BuildConfig, progress: Callable[[str, int, int], None] | None = None) -> BuildSummary:
    start = time.time()
    library = Path(cfg.library)
    files = (discover(cfg.source) if cfg.source is not None else []) + list(cfg.extra)
    for f in files:
        if f.kind == "bvh" and f.preset is None:
            f.joint_map = cfg.joint_map or f.joint_map
            f.up = cfg.up or f.up
    if cfg.only:
        files = [f for f in files if any(f.clip_id == o or f.clip_id.startswith(o) for o in cfg.only)]
    if not files:
        raise FileNotFoundError(f"{cfg.source}: no importable motion files found")
    overrides = load_caption_overrides(cfg.caption_overrides) if cfg.caption_overrides is not None else []  # a bad file stops here
    (library / CLIP_DIR).mkdir(parents=True, exist_ok=True)
    (library / RECORD_DIR).mkdir(parents=True, exist_ok=True)
    old: dict[str, list[ClipEntry]] = {}  # source clip id (the take of a segment) -> its entries
    try:
        for e in Manifest.read(library).clips:
            old.setdefault(e.take or e.id, []).append(e)
    except (FileNotFoundError, ValueError):
        pass
    entries: dict[str, ClipEntry] = {}
    reused, todo = [], []
    for sf in files:
        previous = old.get(sf.clip_id, [])
        kept = _reused_entries(previous, sf, library, overrides) if _reusable(previous, sf, library, cfg.fps) else None
        if kept is not None:
            entries.update((e.id, e) for e in kept)
            reused.append(sf.clip_id)
        else:
            todo.append(sf)
    skipped: list[SkippedFile] = []
    built: list[str] = []
    order = {sf.clip_id: i for i, sf in enumerate(files)}

    def rank(e: ClipEntry) -> tuple[int, float]:
        return order.get(e.take or e.id, len(order)), e.take_start

    def write_manifest() -> None:
        ordered = sorted(entries.values(), key=rank)
        Manifest(fps=cfg.fps, clips=ordered, skipped=skipped).write(library)

    done = len(reused)
    if progress:
        progress("", done, len(files))
    workers = max(1, min(cfg.workers, len(todo)))
    if todo and workers == 1:
        results = ((sf, _worker(sf, library, cfg.fps, cfg.retarget, overrides)) for sf in todo)
        _collect(results, entries, built, skipped, write_manifest, progress, done, len(files))
    elif todo:
        with closing(_in_processes(todo, workers, library, cfg.fps, cfg.retarget, overrides)) as results:
            _collect(results, entries, built, skipped, write_manifest, progress, done, len(files))
    write_manifest()
    ordered = sorted(entries.values(), key=rank)
    return BuildSummary(library, built, reused, skipped, ordered, time.time() - start)


def _collect(results, entries, built, skipped, write_manifest, progress, done, total) -> None:
    for sf, (made, error) in results:
        if made is not None:
            for entry in made:
                entries[entry.id] = entry
            built.append(sf.clip_id)
        else:
            skipped.append(SkippedFile(source=str(sf.path), reason=error or "unknown error"))
        write_manifest()
        done += 1
        if progress:
            progress(sf.clip_id, done, total)


def _source_checkout() -> Path | None:
    """The source checkout this package runs from (an editable install), or None when installed elsewhere."""
    repo = Path(__file__).resolve().parents[2]
    return repo if (repo / "pyproject.toml").is_file() else None


def portable_path(path: str | Path) -> str:
    """``path`` as it should appear in a committed manifest: relative to the source checkout when inside it,
    ``~/...`` when under the home folder, else absolute. Keeps one machine's folder names out of the repo."""
    resolved = Path(path).resolve()
    repo, home = _source_checkout(), Path.home().resolve()
    if repo is not None and resolved.is_relative_to(repo):
        return resolved.relative_to(repo).as_posix()
    if resolved.is_relative_to(home):
        return "~/" + resolved.relative_to(home).as_posix()
    return resolved.as_posix()


def default_library_dir() -> Path:
    """``$HETSKILLS_LIBRARY``, else ``.cache/library`` in the source checkout, else ``~/.cache/hetskills/library``."""
    env = os.environ.get("HETSKILLS_LIBRARY")
    if env:
        return Path(env)
    repo = _source_checkout()
    if repo is not None:
        return repo / ".cache" / "library"
    return Path.home() / ".cache" / "hetskills" / "library"
