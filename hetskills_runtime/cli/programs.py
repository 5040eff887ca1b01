"""``hetskills schema``, ``validate``, ``plan``, ``exec`` and ``render``: write, check, plan and run skill
programs, and re-render their recordings."""

from __future__ import annotations

import os
import sys
from pathlib import Path
from typing import Optional

import typer
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn
from rich.table import Table

from .common import LibraryOption, console, err_console, fail, library_dir


# -- re-rendering program recordings (MCAP) ------------------------------------------------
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
    from ..record.replay import read_recording, render_recording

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


# -- skill programs: schema, validation, planning, execution ---------------------------------
def schema(
    out: Optional[Path] = typer.Option(None, "--out", help="file to write (default: schemas/program.schema.json of the repository)"),
) -> None:
    """Write the program JSON Schema generated from the models (checked in as schemas/program.schema.json)."""
    from ..program.loader import SCHEMA_PATH, schema_text

    path = out or SCHEMA_PATH
    path.parent.mkdir(parents=True, exist_ok=True)
    text = schema_text()
    changed = not path.is_file() or path.read_text() != text
    path.write_text(text)
    console.print(f"wrote {path}" + ("" if changed else " (unchanged)"), highlight=False)


def validate(
    programs: list[Path] = typer.Argument(..., help="program YAML files"),
    skills: Optional[Path] = typer.Option(None, "--skills", help="skill checkpoint folder (default: $HETSKILLS_SKILLS or the shipped ones)"),
    library: Optional[Path] = LibraryOption,
) -> None:
    """Validate programs without simulating: schema and models (exit 2 with located one-line
    messages when invalid), then the compile checks exec makes: skills with no checkpoint yet or a
    damaged one (loaded and verified), unknown clips (exit 1 when a valid program cannot run here
    yet). 'ok' for a program that can run."""
    from ..program.compile import runnable_problems
    from ..program.validate import ProgramError, validate_file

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
    from ..planner import PlanError, load_scene, plan
    from ..planner.llm import LLMError
    from ..program.compile import runnable_problems
    from ..program.loader import dump_program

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
        from ..planner.llm import LLMConfig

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


def exec_program(
    program_file: Path = typer.Argument(..., help="program YAML"),
    out: Path = typer.Option(Path("out/run"), "--out", help="folder for run.mcap, run.mp4 and results.json"),
    episodes: int = typer.Option(1, "--episodes", min=1, help="episodes run side by side (different seeds)"),
    seed: int = typer.Option(0, "--seed"),
    jitter: float = typer.Option(0.0, "--jitter", min=0.0, help="per episode, shift each spawn and each free scene object "
                                 "(box, strike target) horizontally by up to this many metres (seeded by --seed)"),
    jitter_yaw: float = typer.Option(5.0, "--jitter-yaw", min=0.0, help="with --jitter: and turn them by up to this many degrees"),
    video: bool = typer.Option(False, "--video", help="also write run.mp4 (one episode; several: a grid, one tile per episode)"),
    backend: str = typer.Option("mujoco", "--backend", help="mujoco or mujoco_warp"),
    max_unit_seconds: float = typer.Option(60.0, "--max-unit-seconds", help="stop a unit that has not ended after this long"),
    skills: Optional[Path] = typer.Option(None, "--skills", help="skill checkpoint folder (default: $HETSKILLS_SKILLS or the shipped ones)"),
    library: Optional[Path] = LibraryOption,
) -> None:
    """Run a skill program: one simulation, the shared decoder, the units' encoders swapped in turn.
    Writes run.mcap and results.json (per unit: success rate over the episodes, mean duration,
    failure reasons; per switch: how often the next unit failed within 2 s; the share of episodes
    that completed every unit) and prints the same as tables."""
    import json

    from ..program.compile import CompileError, compile_program
    from ..program.executor import ProgramExecutor
    from ..program.report import build_report, report_table
    from ..program.validate import ProgramError, validate_file
    from ..record.mcap_recorder import McapRecorder
    from ..sim.backend import check_backend

    # called as a function (`hetskills demo`) without the newer options: their defaults, not typer's OptionInfo
    jitter = jitter if isinstance(jitter, (int, float)) else 0.0
    jitter_yaw = jitter_yaw if isinstance(jitter_yaw, (int, float)) else 5.0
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
                                   max_unit_seconds=max_unit_seconds, progress=lambda i, f: bar.update(tasks[i], completed=f),
                                   jitter=jitter, jitter_yaw=jitter_yaw)
        outcomes = executor.run()
    report = build_report(program, outcomes, episodes, seed=seed, jitter=jitter, jitter_yaw=executor.jitter_yaw,
                          layout=executor.layout)
    for table in report_table(report):
        if table is not None:
            console.print(table)
    if executor.start_error is not None:
        report["stopped"] = executor.start_error
    (out / "results.json").write_text(json.dumps(report, indent=1))
    console.print(f"results: {out / 'results.json'}", highlight=False)
    console.print(f"recording: {mcap_path}", highlight=False)
    if executor.start_error is not None:
        err_console.print(f"{program_file}: stopped: {executor.start_error}", markup=False, highlight=False, soft_wrap=True)
        raise typer.Exit(1)
    if video:
        from ..record.replay import render_grid, render_recording

        if episodes == 1:
            path = render_recording(mcap_path, out / "run.mp4", env=0)
        else:
            failures = {}
            for o in sorted(outcomes, key=lambda o: o.index):
                if not o.success and o.episode not in failures and o.attempts > 0:
                    failures[o.episode] = (o.ended_s, f"{o.name}: {o.ended_by}")
            path = render_grid(mcap_path, out / "run.mp4", failures=failures)
        console.print(f"video: {path}", highlight=False)
