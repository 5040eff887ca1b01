"""The ``hetskills`` command line."""

from __future__ import annotations

import os
import sys
from pathlib import Path
from typing import Optional

import typer
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn
from rich.table import Table

from .cli_common import LibraryOption, console, err_console, fail, library_dir
from .cli_tracking import eval_app, track

os.environ.setdefault("MUJOCO_GL", "egl")

app = typer.Typer(add_completion=False, no_args_is_help=True, help="HetSkills: composable physics-based character skills.")
data_app = typer.Typer(no_args_is_help=True, help="Motion data: build the library, check retargeting, render clips.")
app.add_typer(data_app, name="data")
sim_app = typer.Typer(no_args_is_help=True, help="Simulation checks.")
app.add_typer(sim_app, name="sim")


def _source_dir(source: Optional[Path]) -> Path:
    from .character.skeleton import default_data_root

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
    from .motion.build import BuildConfig, build_library
    from .motion.sources import user_sources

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
    from .motion.presets import UP_AXES, load_joint_map
    from .motion.retarget import JointMapError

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
    from .motion.library import Manifest
    from .motion.quality import LYING_FLAG_FRACTION, LYING_TILT_DEG, TARGET_MEAN_ERROR_CM, TARGET_PENETRATION_CM, summarize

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
    from .motion.quality import LYING_FLAG_FRACTION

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

    from .motion.quality import LYING_FLAG_FRACTION, RECORD_DIR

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
    from .motion.clip import ClipError
    from .motion.quality import clips_lying_fraction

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
    from .motion.library import SPLITS, Manifest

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
    from .motion.caption_overrides import DEFAULT_OVERRIDES
    from .motion.clip import ClipError
    from .motion.recaption import recaption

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
    from .motion.render import render_library_clip

    try:
        path = render_library_clip(library_dir(library), clip_id, out, compare=compare, width=width, height=height)
    except (FileNotFoundError, KeyError, ValueError) as exc:
        fail(str(exc).strip("'\""))
    console.print(f"wrote {path}")


@sim_app.command("hold")
def sim_hold(
    clip_id: str = typer.Argument(..., help="clip id (see `hetskills data list`)"),
    out: Path = typer.Option(..., "--out", help="MP4 to write"),
    seconds: Optional[float] = typer.Option(None, "--seconds", help="at most this much of the clip"),
    library: Optional[Path] = LibraryOption,
) -> None:
    """PD targets = the clip's hinge angles, pelvis held on the reference path; renders the
    physics humanoid with the reference as a translucent ghost (checks actuation and joint conventions)."""
    from .motion.library import MotionLibrary
    from .sim.hold import render_hold

    try:
        lib = MotionLibrary(library_dir(library), clip_ids=[clip_id])
        path, err = render_hold(lib, clip_id, out, seconds)
    except (FileNotFoundError, KeyError, ValueError) as exc:
        fail(str(exc).strip("'\""))
    console.print(f"wrote {path}: mean body error against the reference {err.mean() * 100:.1f} cm (max {err.max() * 100:.1f} cm)")


@app.command("demo")
def demo(
    clip_id: str = typer.Option("bn1_walk_normal_001", "--clip", help="clip rendered beside its source skeleton"),
    out: Path = typer.Option(Path("out/demo"), "--out", help="output folder"),
    library: Optional[Path] = LibraryOption,
    workers: int = typer.Option(2, "--workers", min=1),
) -> None:
    """The main job on the embedded default: build the starter library, render a retargeted clip
    beside its source, and run programs/demo_tracking.yaml with the shipped skills (MCAP + MP4)."""
    from .skills import available

    data_build(source=None, library=library, workers=workers, only=None, keep_going=True, amass=None, samp=None, humanml3d=None, joint_map=None, up=None)
    out.mkdir(parents=True, exist_ok=True)
    data_render(clip_id=clip_id, out=out / "retargeted.mp4", compare=True, library=library, width=640, height=480)
    program = Path(__file__).resolve().parents[1] / "programs" / "demo_tracking.yaml"
    if program.is_file() and {"shared_decoder", "tracking"} <= set(available()):
        exec_program(program_file=program, out=out / "program", episodes=1, seed=0, video=True, backend="mujoco",
                     max_unit_seconds=30.0, skills=None, library=library)
    else:
        console.print("no shipped tracking skill: skipped the demo program", highlight=False)


app.add_typer(eval_app, name="eval")
app.command("track")(track)


# -- re-rendering program recordings (MCAP) ------------------------------------------------
@app.command("render")
def render(
    recording: Path = typer.Argument(..., help="program recording (.mcap) written by McapRecorder"),
    out: Path = typer.Option(..., "--out", help="MP4 to write"),
    env: int = typer.Option(0, "--env", min=0, help="environment to render"),
    width: int = typer.Option(640, "--width"),
    height: int = typer.Option(480, "--height"),
    fps: Optional[float] = typer.Option(None, "--fps", help="video frame rate (default: the recording's)"),
    no_scene: bool = typer.Option(False, "--no-scene", help="draw the humanoid only, without the recorded scene objects"),
) -> None:
    """Re-render one environment of a program recording (its /humanoid/qpos frames) to MP4."""
    from .record.replay import read_recording, render_recording

    try:
        rec = read_recording(recording)
        if env not in rec.qpos:
            fail(f"{recording}: no /humanoid/qpos frames for env {env} (envs with frames: {', '.join(map(str, rec.envs)) or 'none'})")
        columns = (TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(), TimeRemainingColumn())
        with Progress(*columns, console=console, transient=True) as bar:
            task = bar.add_task("rendering", total=rec.qpos[env].num_frames)
            path = render_recording(recording, out, env=env, width=width, height=height, fps=fps, scene=not no_scene,
                                    progress=lambda done, total: bar.update(task, completed=done))
    except (FileNotFoundError, KeyError, ValueError) as exc:
        fail(str(exc).strip("'\""))
    track = rec.qpos[env]
    note = "" if rec.status == "complete" else f" (recording status: {rec.status})"
    console.print(f"wrote {path}: {track.num_frames} frames of env {env} at {fps or track.fps:.3g} fps{note}", highlight=False, soft_wrap=True)


# -- skill programs: schema and validation ---------------------------------------------------


@app.command("schema")
def schema(
    out: Optional[Path] = typer.Option(None, "--out", help="file to write (default: schemas/program.schema.json of the repository)"),
) -> None:
    """Write the program JSON Schema generated from the models (checked in as schemas/program.schema.json)."""
    from .program.loader import SCHEMA_PATH, schema_text

    path = out or SCHEMA_PATH
    path.parent.mkdir(parents=True, exist_ok=True)
    text = schema_text()
    changed = not path.is_file() or path.read_text() != text
    path.write_text(text)
    console.print(f"wrote {path}" + ("" if changed else " (unchanged)"), highlight=False)


@app.command("validate")
def validate(
    programs: list[Path] = typer.Argument(..., help="program YAML files"),
    skills: Optional[Path] = typer.Option(None, "--skills", help="skill checkpoint folder (default: $HETSKILLS_SKILLS or the shipped ones)"),
    library: Optional[Path] = LibraryOption,
) -> None:
    """Validate programs without simulating: schema and models (exit 2 with located one-line
    messages when invalid), then the compile checks exec makes: skills with no checkpoint yet or a
    damaged one (loaded and verified), unknown clips (exit 1 when a valid program cannot run here
    yet). 'ok' for a program that can run."""
    from .program.compile import runnable_problems
    from .program.validate import ProgramError, validate_file

    invalid = not_runnable = 0
    for path in programs:
        try:
            program = validate_file(path)
        except ProgramError as exc:
            invalid += 1
            for line in str(exc).splitlines():
                err_console.print(line, markup=False, highlight=False, soft_wrap=True)
            continue
        problems, _ = runnable_problems(program, skills_root=skills, library_dir=library_dir(library))
        if problems:
            not_runnable += 1
            console.print(f"{path}: valid; cannot run yet:", markup=False, highlight=False, soft_wrap=True)
            for line in problems:
                console.print(f"  {line}", markup=False, highlight=False, soft_wrap=True)
        else:
            console.print(f"{path}: ok", markup=False, highlight=False, soft_wrap=True)
    if invalid:
        raise typer.Exit(2)
    if not_runnable:
        raise typer.Exit(1)


def _terminate_summary(pred) -> str:
    """``lifted | timeout 20s``: a predicate tree in one line."""
    if pred.kind in ("any", "all"):
        return (" | " if pred.kind == "any" else " & ").join(_terminate_summary(p) for p in pred.of)
    seconds = getattr(pred, "seconds", None)
    return f"{pred.kind} {seconds:g}s" if seconds is not None else pred.kind


@app.command("plan")
def plan_command(
    prompt_file: str = typer.Argument(..., help="the prompt: a Standardized Task Description file, or - for standard input"),
    out: Path = typer.Option(..., "--out", help="program YAML to write"),
    scene_file: Optional[Path] = typer.Option(None, "--scene", help="scene YAML (objects: [...]) or a program whose scene to use"),
    name: Optional[str] = typer.Option(None, "--name", help="program name (default: the prompt file's name, or its title)"),
    llm: Optional[str] = typer.Option(None, "--llm", help="OpenAI-compatible server URL, e.g. http://localhost:11434/v1 (default: the offline planner)"),
    model: Optional[str] = typer.Option(None, "--model", help="model name on the server (with --llm)"),
    api_key_env: Optional[str] = typer.Option(None, "--api-key-env", help="environment variable holding the API key (with --llm)"),
    rounds: int = typer.Option(4, "--rounds", min=1, help="model answers tried, each repaired with the previous one's errors (with --llm)"),
    timeout_s: float = typer.Option(120.0, "--timeout", min=0.1, help="seconds to wait for one model answer (with --llm)"),
    runnable: bool = typer.Option(False, "--runnable", help="also send back what keeps a valid program from running here (with --llm)"),
) -> None:
    """Plan a prompt into a program: offline (the paper's Standardized Task Description format, no
    model), or with a model server (--llm), whose answers are validated and repaired. The program is
    validated like `hetskills validate`; with --llm, a transcript of every exchange is written
    beside it (<out stem>.transcript.jsonl)."""
    from .planner import PlanError, load_scene, plan
    from .planner.llm import LLMError
    from .program.compile import runnable_problems
    from .program.loader import dump_program

    if prompt_file == "-":
        text, filename = sys.stdin.read(), "<stdin>"
    else:
        try:
            text, filename = Path(prompt_file).read_text(encoding="utf-8"), prompt_file
        except (OSError, UnicodeDecodeError) as exc:
            fail(f"{prompt_file}: cannot read the prompt: {getattr(exc, 'strerror', None) or exc}")
    if name is None and prompt_file != "-":
        name = "_".join(Path(prompt_file).stem.replace("-", "_").split())
    llm_config = None
    if llm is not None:
        from .planner.llm import LLMConfig

        if model is None:
            fail("--llm needs --model NAME (the model to ask on that server)")
        key = None
        if api_key_env is not None:
            key = os.environ.get(api_key_env)
            if not key:
                fail(f"--api-key-env {api_key_env}: the variable is not set")
        llm_config = LLMConfig(url=llm, model=model, api_key=key, api_key_env=api_key_env, timeout_s=timeout_s,
                               max_rounds=rounds, require_runnable=runnable)
    elif model is not None or api_key_env is not None:
        fail("--model and --api-key-env need --llm URL")
    transcript = out.with_name(out.stem + ".transcript.jsonl") if llm_config is not None else None
    try:
        scene = load_scene(scene_file) if scene_file is not None else None
        out.parent.mkdir(parents=True, exist_ok=True)
        planned = plan(text, scene=scene, name=name, filename=filename, llm=llm_config, transcript=transcript)
    except PlanError as exc:
        for line in str(exc).splitlines():
            err_console.print(line, markup=False, highlight=False, soft_wrap=True)
        raise typer.Exit(2)
    except LLMError as exc:  # the model server's errors: one line
        fail(str(exc))
    program = planned.program
    header = f"# Planned by `hetskills plan` ({planned.planner}" + (f", {model}, {planned.rounds} round(s)" if llm_config else "") + f") from {filename}.\n"
    out.write_text(header + dump_program(program), encoding="utf-8")
    table = Table(title=f"{program.name}: {len(program.units)} units")
    for col in ("unit", "skill", "terminate"):
        table.add_column(col)
    for unit in program.units:
        table.add_row(unit.name or "", unit.skill, _terminate_summary(unit.terminate))
    console.print(table)
    console.print(f"wrote {out}" + (f" (transcript: {planned.transcript})" if planned.transcript else ""), highlight=False)
    problems = planned.warnings if llm_config is not None else runnable_problems(program)[0]
    if problems:
        console.print("valid; cannot run here yet:", highlight=False)
        for line in problems:
            console.print(f"  {line}", markup=False, highlight=False, soft_wrap=True)


@app.command("exec")
def exec_program(
    program_file: Path = typer.Argument(..., help="program YAML"),
    out: Path = typer.Option(Path("out/run"), "--out", help="folder for run.mcap, run.mp4 and results.json"),
    episodes: int = typer.Option(1, "--episodes", min=1, help="episodes run side by side (different seeds)"),
    seed: int = typer.Option(0, "--seed"),
    video: bool = typer.Option(False, "--video", help="also write run.mp4 (episode 0)"),
    backend: str = typer.Option("mujoco", "--backend", help="mujoco or mujoco_warp"),
    max_unit_seconds: float = typer.Option(60.0, "--max-unit-seconds", help="stop a unit that has not ended after this long"),
    skills: Optional[Path] = typer.Option(None, "--skills", help="skill checkpoint folder (default: $HETSKILLS_SKILLS or the shipped ones)"),
    library: Optional[Path] = LibraryOption,
) -> None:
    """Run a skill program: one simulation, the shared decoder, the units' encoders swapped in turn."""
    import json

    from .program.compile import CompileError, compile_program
    from .program.executor import ProgramExecutor
    from .program.validate import ProgramError, validate_file
    from .record.mcap_recorder import McapRecorder
    from .sim.backend import check_backend

    try:
        check_backend(backend)
    except ValueError as exc:
        fail(f"--backend: {exc}")
    try:
        program = validate_file(program_file)
        plan = compile_program(program, skills_root=skills, library_dir=library_dir(library))
    except (ProgramError, CompileError) as exc:
        for line in str(exc).splitlines():
            err_console.print(line, markup=False, highlight=False, soft_wrap=True)
        raise typer.Exit(2)
    out.mkdir(parents=True, exist_ok=True)
    mcap_path = out / "run.mcap"
    columns = (TextColumn("{task.description}"), BarColumn(), TimeElapsedColumn())
    with Progress(*columns, console=console) as bar, McapRecorder(mcap_path, scene=program.scene, num_envs=episodes) as recorder:
        tasks = [bar.add_task(f"{i}: {u.name or u.skill} ({u.skill})", total=1.0) for i, u in enumerate(program.units)]
        executor = ProgramExecutor(plan, episodes=episodes, seed=seed, backend=backend, recorder=recorder,
                                   max_unit_seconds=max_unit_seconds, progress=lambda i, f: bar.update(tasks[i], completed=f))
        outcomes = executor.run()
    table = Table(title=f"{program.name}: {episodes} episode(s)")
    for col in ("unit", "skill", "ended by", "seconds", "success"):
        table.add_column(col)
    for i, unit in enumerate(program.units):
        rows = [o for o in outcomes if o.index == i]
        ends = sorted({o.ended_by for o in rows})
        rate = sum(o.success for o in rows) / len(rows)
        mean_s = sum(o.seconds for o in rows) / len(rows)
        table.add_row(rows[0].name, unit.skill, ", ".join(ends), f"{mean_s:.2f}", f"{rate:.0%}" if episodes > 1 else ("yes" if rate else "no"))
    console.print(table)
    (out / "results.json").write_text(json.dumps([o.__dict__ for o in outcomes], indent=1))
    console.print(f"recording: {mcap_path}", highlight=False)
    if video:
        from .record.replay import render_recording

        path = render_recording(mcap_path, out / "run.mp4", env=0)
        console.print(f"video: {path}", highlight=False)


def main() -> None:  # pragma: no cover
    app(prog_name="hetskills")


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
