"""``hetskills eval t2m`` and ``hetskills t2m``: evaluate the text-to-motion skill, and render one prompt."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from .common import LibraryOption, console, fail, library_dir
from .tracking import eval_app

SkillsOption = typer.Option(None, "--skills", help="skill folder with shared_decoder + text_to_motion (default: $HETSKILLS_SKILLS or the shipped skills)")


def _skill():
    from ..skills import get

    try:
        return get("text_to_motion")
    except KeyError as exc:
        fail(str(exc.args[0]))


@eval_app.command("t2m")
def eval_t2m(
    split: str = typer.Option("test", "--split", help="train or test"),
    skills: Optional[Path] = SkillsOption,
    library: Optional[Path] = LibraryOption,
    json_out: Optional[Path] = typer.Option(None, "--json", help="write every clip's result as JSON here"),
    record: bool = typer.Option(False, "--record", help="store the success table and retrieval in the skill's manifest (metrics.<split>)"),
    give_future: bool = typer.Option(False, "--give-future", help="hand the policy the reference future (the 'w/ residual' ablation's diagnostic; a text-to-motion rollout has none)"),
) -> None:
    """Generate every captioned clip of a split (2-9 s) from its first caption, from the clip's first frame and
    from a neutral standing pose: success at 0.3 m and 0.5 m mean body error against the aligned clip."""
    import json

    from ..skills import CheckpointError

    if split not in ("train", "test"):
        fail(f"--split must be train or test, got '{split}'")
    if record and give_future:
        fail("--record stores the skill's text-to-motion metrics; --give-future is a diagnostic that does not apply")
    evaluation = _skill().evaluation()
    try:
        policy = evaluation.policy_from_skills(skills)
        lib, captions = evaluation.captioned_test_set(library_dir(library), split)
    except (CheckpointError, FileNotFoundError, ValueError) as exc:
        fail(str(exc).splitlines()[0])
    console.print(f"generating {len(lib)} {split} clips from their captions (first frame and neutral starts)", highlight=False)
    result = evaluation.evaluate_t2m(policy, lib, captions, sim=policy.sim_config, give_future=give_future)
    console.print(evaluation.success_table(result, f"text-to-motion, {split} split ({len(lib)} clips)"))
    retrieval = {}
    try:
        retrieval = evaluation.retrieval_rows(result, lib, captions)
    except (FileNotFoundError, ValueError) as exc:  # no shipped evaluator, or fewer clips than one batch of 32
        console.print(f"retrieval: skipped ({str(exc).splitlines()[0]})", highlight=False)
    for name, row in retrieval.items():
        console.print(f"retrieval, {name}: " + ", ".join(f"R@{k} {row[f'R@{k}']:.3f}" for k in (1, 2, 3, 5)) + f", MedR {row['MedR']:.2f}",
                      highlight=False)
    if json_out is not None:
        json_out.parent.mkdir(parents=True, exist_ok=True)
        json_out.write_text(json.dumps({**result.to_dict(), "retrieval": retrieval}, indent=1, default=float))
        console.print(f"wrote {json_out}")
    if record:
        _record(skills, split, result, retrieval, lib)


def _record(skills: Optional[Path], split: str, result, retrieval: dict, lib) -> None:
    import datetime
    import os
    import platform

    from ..motion.build import portable_path
    from ..skills import checkpoint_root
    from ..skills.checkpoints import record_metrics

    root = Path(skills) if skills is not None else checkpoint_root()
    summary = {"success": result.table(), "retrieval": retrieval, "clips": len(lib), "library": portable_path(lib.folder),
               "wall_time_s": result.wall_time_s, "machine": f"{platform.machine()} x{os.cpu_count()}",
               "evaluated": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")}
    record_metrics(root / "text_to_motion", split, summary)
    console.print(f"recorded metrics.{split} in {root / 'text_to_motion.json'}", highlight=False)


def t2m(
    prompt: str = typer.Argument(..., help='what the character does, e.g. "a person waves both hands"'),
    out: Path = typer.Option(..., "--out", help="MP4 to write"),
    seconds: float = typer.Option(6.0, "--seconds", min=0.1, help="how long to follow the prompt"),
    arm_prompt: Optional[str] = typer.Option(None, "--arm-prompt", help="a different prompt for the arms"),
    skills: Optional[Path] = SkillsOption,
    library: Optional[Path] = LibraryOption,
) -> None:
    """Render one prompt from a neutral standing start (a one-unit program, run by `hetskills exec`)."""
    import shutil

    import yaml

    from .programs import exec_program

    condition = {"prompt": prompt} if arm_prompt is None else {"arm_prompt": arm_prompt, "body_prompt": prompt}
    program = {"name": "t2m", "description": f"text to motion: {prompt}",
               "units": [{"skill": "text_to_motion", "condition": condition, "terminate": {"kind": "duration", "seconds": seconds}}]}
    folder = out.with_suffix("")
    folder.mkdir(parents=True, exist_ok=True)
    program_file = folder / "program.yaml"
    program_file.write_text(yaml.safe_dump(program, sort_keys=False))
    exec_program(program_file=program_file, out=folder, episodes=1, seed=0, video=True, backend="mujoco",
                 max_unit_seconds=seconds + 1.0, skills=skills, library=library)
    shutil.copyfile(folder / "run.mp4", out)
    console.print(f"wrote {out} (program, recording and results in {folder})", highlight=False)
