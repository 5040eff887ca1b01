"""``hetskills data``: build the motion library, check its retargeting, list, caption and render its clips."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn
from rich.table import Table

from .common import LibraryOption, console, err_console, fail, library_dir

data_app = typer.Typer(no_args_is_help=True, help="Motion data: build the library, check retargeting, render clips.")


def _source_dir(source: Optional[Path]) -> Path:
    from ..character.skeleton import default_data_root

    found = source or default_data_root()
    if found is None:
        fail("no source data found: pass --source PATH (a folder like shared/data) or set HETSKILLS_DATA")
    return found


@data_app.command("build")
def data_build(
    source: Optional[Path] = typer.Option(None, "--source", help="source data folder (default: shared/data, auto-detected)"),
    library: Optional[Path] = LibraryOption,
    workers: int = typer.Option(2, "--workers", min=1, help="worker processes"),
    only: Optional[list[str]] = typer.Option(None, "--only", help="build only these clip ids or id prefixes"),
    keep_going: bool = typer.Option(False, "--keep-going", help="exit 0 even when some files were skipped"),
    amass: Optional[Path] = typer.Option(None, "--amass", help="AMASS folder (npz files) to import, or the root --humanml3d refers to"),
    samp: Optional[Path] = typer.Option(None, "--samp", help="SAMP folder (pkl files) to import"),
    humanml3d: Optional[Path] = typer.Option(None, "--humanml3d", help="HumanML3D folder (index.csv, texts/): import its captioned cuts of --amass"),
    joint_map: Optional[Path] = typer.Option(None, "--joint-map", help="YAML {SMPL body: source joint} (optionally 'up: z') for BVH files no preset matches"),
    up: Optional[str] = typer.Option(None, "--up", help="up axis of BVH files outside the known datasets: y (default) or z"),
) -> None:
    """Import and retarget every source file into the library (reuses what is built)."""
    from ..motion.build import BuildConfig, build_library
    from ..motion.sources import user_sources

    lib = library_dir(library)
    user = amass is not None or samp is not None or humanml3d is not None
    src = source if (source is not None or user) else _source_dir(None)
    if src is not None and not src.is_dir():
        fail(f"{src}: source data folder not found (--source)")
    up = _check_up_axis(up, joint_map)
    try:
        extra = user_sources(amass, samp, humanml3d)
    except (ValueError, FileNotFoundError) as exc:
        fail(str(exc))
    console.print(f"building [bold]{lib}[/] from {', '.join(str(p) for p in (src, amass, samp, humanml3d) if p is not None)}")
    columns = (TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(), TimeRemainingColumn())
    with Progress(*columns, console=console, transient=False) as bar:
        task = bar.add_task("importing", total=None)

        def on_progress(clip_id: str, done: int, total: int) -> None:
            bar.update(task, completed=done, total=total, description=f"importing {clip_id[:28]:<28}")

        try:
            summary = build_library(BuildConfig(src, lib, workers=workers, only=only, extra=extra, joint_map=joint_map, up=up), on_progress)
        except FileNotFoundError as exc:
            fail(str(exc))
    _print_build_summary(summary)
    if summary.skipped and not keep_going:
        raise typer.Exit(1)


def _check_up_axis(up: Optional[str], joint_map: Optional[Path]) -> Optional[str]:
    """``--up`` in lower case; fails on another value, on a --joint-map that cannot be read, or on one whose ``up:`` differs."""
    from ..motion.presets import UP_AXES, load_joint_map
    from ..motion.retarget import JointMapError

    if up is not None and up.lower() not in UP_AXES:
        fail(f"--up {up}: the up axis must be 'y' or 'z'")
    if joint_map is None:
        return up and up.lower()
    try:
        mapped = load_joint_map(joint_map).up
    except JointMapError as exc:
        fail(str(exc))
    if up is not None and mapped is not None and mapped != up.lower():
        fail(f"--up {up} contradicts 'up: {mapped}' in {joint_map}: give one of them")
    return up and up.lower()


def _print_build_summary(summary) -> None:
    per_split = {s: sum(1 for e in summary.entries if e.split == s) for s in ("train", "test")}
    console.print(
        f"[bold]{len(summary.entries)} clips[/] ({per_split['train']} train, {per_split['test']} test), "
        f"{summary.minutes_of_motion:.1f} minutes of motion; built {len(summary.built)}, reused {len(summary.reused)}, "
        f"skipped {len(summary.skipped)} source files; {summary.seconds:.0f} s"
    )
    table = Table(title="clips per dataset (a long take counts once as a source, once per segment as clips)", show_edge=False)
    for col in ("dataset", "sources", "clips", "train", "test", "hours", "with scene"):
        table.add_column(col, justify="left" if col == "dataset" else "right")
    for dataset in sorted({e.dataset for e in summary.entries}):
        rows = [e for e in summary.entries if e.dataset == dataset]
        # Segments overlap: the hours of a dataset count each take once.
        takes = {e.take or e.id: e for e in rows}
        hours = sum(max(r.take_start + r.duration for r in rows if (r.take or r.id) == t) for t in takes) / 3600
        table.add_row(
            dataset, str(len(takes)), str(len(rows)), str(sum(e.split == "train" for e in rows)), str(sum(e.split == "test" for e in rows)),
            f"{hours:.2f}", str(sum(bool(e.scene) for e in rows)),
        )
    console.print(table)
    table = Table(title="clips per content", show_edge=False)
    table.add_column("content")
    table.add_column("clips", justify="right")
    for content, count in sorted(summary.clips_per_content().items()):
        table.add_row(content, str(count))
    console.print(table)
    for s in summary.skipped:
        err_console.print(f"skipped {s.source}: {s.reason}", highlight=False, soft_wrap=True)


@data_app.command("check")
def data_check(library: Optional[Path] = LibraryOption) -> None:
    """Retargeting quality per dataset: joint error, foot sliding, penetration, floating, heel lift; clips lying down."""
    from ..motion.library import Manifest
    from ..motion.quality import LYING_FLAG_FRACTION, LYING_TILT_DEG, TARGET_MEAN_ERROR_CM, TARGET_PENETRATION_CM, summarize

    lib = library_dir(library)
    try:
        manifest = Manifest.read(lib)
    except (FileNotFoundError, ValueError) as exc:
        fail(str(exc))
    groups, lying = _read_records(lib, manifest)
    if not groups:
        fail(f"{lib}: no retargeting records (only BVH and DeepMimic imports are retargeted)")
    table = Table(title="retargeting quality (cm)")
    for col in ("dataset", "clips", "joint err mean", "p95", "target", "uniform-scale mean", "slide cm/frame", "penetration mean", "max", "floating mean",
                "heel lift mean", "lying"):
        table.add_column(col, justify="right" if col != "dataset" else "left")
    ok = True
    for dataset, records in sorted(groups.items()):
        q = summarize(dataset, records)
        target = TARGET_MEAN_ERROR_CM.get(dataset)
        met = (target is None or q.mean_error_cm <= target) and q.penetration_mean_cm <= TARGET_PENETRATION_CM
        ok &= met
        mark = "" if target is None else (f"<= {target:g} " + ("[green]ok[/]" if met else "[red]missed[/]"))
        table.add_row(
            dataset, str(q.clips), f"{q.mean_error_cm:.2f}", f"{q.p95_error_cm:.2f}", mark, f"{q.mean_error_uniform_cm:.2f}",
            f"{q.slide_cm_per_frame:.2f}", f"{q.penetration_mean_cm:.2f}", f"{q.penetration_max_cm:.2f}", f"{q.floating_mean_cm:.2f}",
            f"{q.heel_lift_mean_cm:.2f}", str(len(lying.get(dataset, []))),
        )
    console.print(table)
    console.print(
        "joint err: against the source re-proportioned to SMPL bone lengths; uniform-scale: against the source scaled by one factor. "
        f"Targets: mean joint error as listed, mean penetration <= {TARGET_PENETRATION_CM:g} cm. "
        f"lying: clips whose body lies along the floor (trunk and thighs within {LYING_TILT_DEG:g} deg of horizontal) "
        f"in over {LYING_FLAG_FRACTION:.0%} of their frames.",
        highlight=False,
    )
    _warn_lying(lying)
    if not ok:
        raise typer.Exit(1)


def _warn_lying(lying: dict[str, list[tuple[str, float]]]) -> None:
    from ..motion.quality import LYING_FLAG_FRACTION

    for dataset, flagged in sorted(lying.items()):
        for source_id, share in flagged:
            err_console.print(
                f"[yellow]warning:[/] {source_id} ({dataset}): the body lies along the floor in {share:.0%} of its frames "
                f"(flagged over {LYING_FLAG_FRACTION:.0%}); if the source is upright, its up axis is wrong: "
                "rebuild with --up z (or y), or 'up:' in its --joint-map",
                highlight=False, soft_wrap=True,
            )


def _read_records(lib: Path, manifest) -> tuple[dict[str, list[dict]], dict[str, list[tuple[str, float]]]]:
    """Per dataset: the retargeting records of its takes (the segments of a take share one), and the
    (take id, share of frames lying) of its takes that lie along the floor in over LYING_FLAG_FRACTION of their frames."""
    import numpy as np

    from ..motion.quality import LYING_FLAG_FRACTION, RECORD_DIR

    takes: dict[str, list] = {}
    for e in manifest.clips:
        takes.setdefault(e.take or e.id, []).append(e)
    groups: dict[str, list[dict]] = {}
    lying: dict[str, list[tuple[str, float]]] = {}
    for source_id, entries in takes.items():
        path = lib / RECORD_DIR / f"{source_id}.npz"
        if not path.is_file():
            continue
        with np.load(path) as rec:
            record = {k: rec[k] for k in rec.files}
        groups.setdefault(entries[0].dataset, []).append(record)
        share = _lying_share(lib, record, entries)
        if share > LYING_FLAG_FRACTION:
            lying.setdefault(entries[0].dataset, []).append((source_id, share))
    return groups, lying


def _lying_share(lib: Path, record: dict, entries: list) -> float:
    """The take's share of frames lying along the floor: from its record, else from its clip files (0 if unreadable)."""
    from ..motion.clip import ClipError
    from ..motion.quality import clips_lying_fraction

    if "lying_fraction" in record:
        return float(record["lying_fraction"])
    try:
        return clips_lying_fraction([lib / e.file for e in entries])
    except ClipError as exc:
        err_console.print(f"[yellow]warning:[/] {exc}", highlight=False, soft_wrap=True)
        return 0.0


@data_app.command("list")
def data_list(library: Optional[Path] = LibraryOption, split: Optional[str] = typer.Option(None, "--split", help="only this split: train or test")) -> None:
    """Clips of the library: id, split, duration, first caption."""
    from ..motion.library import SPLITS, Manifest

    if split is not None and split not in SPLITS:
        fail(f"--split {split}: unknown split; the splits are {', '.join(SPLITS)}")
    try:
        manifest = Manifest.read(library_dir(library))
    except (FileNotFoundError, ValueError) as exc:
        fail(str(exc))
    table = Table(show_edge=False)
    for col in ("id", "split", "seconds", "caption"):
        table.add_column(col)
    for e in manifest.clips:
        if split is None or e.split == split:
            table.add_row(e.id, e.split, f"{e.duration:.1f}", e.captions[0] if e.captions else "")
    console.print(table)


@data_app.command("caption")
def data_caption(
    library: Optional[Path] = LibraryOption,
    overrides: Optional[Path] = typer.Option(None, "--overrides", help="caption override YAML (default: hetskills_runtime/motion/data/caption_overrides.yaml)"),
    force: bool = typer.Option(False, "--force", help="re-caption every segment / SAMP clip, current or not"),
) -> None:
    """Captions from motion for the library's segments and SAMP clips, in its manifest (no rebuild)."""
    from ..motion.caption_overrides import DEFAULT_OVERRIDES
    from ..motion.clip import ClipError
    from ..motion.recaption import recaption

    try:
        summary = recaption(library_dir(library), overrides or DEFAULT_OVERRIDES, force=force)
    except (FileNotFoundError, ValueError, ClipError) as exc:
        fail(str(exc))
    console.print(f"captioned {len(summary.captioned)} clips from motion, {len(summary.overridden)} from overrides, {summary.unchanged} already current")
    for o in summary.unused_overrides:
        err_console.print(f"[yellow]warning:[/] {o.where}: matches no clip (clip '{o.clip}')", highlight=False, soft_wrap=True)


@data_app.command("render")
def data_render(
    clip_id: str = typer.Argument(..., help="clip id (see `hetskills data list`)"),
    out: Path = typer.Option(..., "--out", help="MP4 to write"),
    compare: bool = typer.Option(False, "--compare", help="draw the source skeleton beside the retargeted humanoid"),
    library: Optional[Path] = LibraryOption,
    width: int = typer.Option(640, "--width"),
    height: int = typer.Option(480, "--height"),
) -> None:
    """Render a library clip kinematically to MP4."""
    from ..motion.render import render_library_clip

    try:
        path = render_library_clip(library_dir(library), clip_id, out, compare=compare, width=width, height=height)
    except (FileNotFoundError, KeyError, ValueError) as exc:
        fail(str(exc).strip("'\""))
    console.print(f"wrote {path}")
