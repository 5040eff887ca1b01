"""``hetskills eval vr``: evaluate the VR tracking skill (head and hands of a clip -> the whole body)."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from .common import LibraryOption, console, fail, library_dir
from .tracking import eval_app


@eval_app.command("vr")
def eval_vr(
    split: str = typer.Option("test", "--split", help="train or test"),
    skills: Optional[Path] = typer.Option(None, "--skills", help="skill folder with shared_decoder + vr_tracking (default: the registry's)"),
    library: Optional[Path] = LibraryOption,
    num_envs: int = typer.Option(32, "--num-envs", min=1, help="clips followed in parallel"),
    json_out: Optional[Path] = typer.Option(None, "--json", help="write every clip's result as JSON here"),
) -> None:
    """Follow the head and hands of every clip of a split from its first frame: success (the tracked points'
    mean error never above 0.5 m), their error, and the whole body's MPJPE."""
    import json

    from ..motion.library import MotionLibrary
    from ..skills import CheckpointError, get

    if split not in ("train", "test"):
        fail(f"--split must be train or test, got '{split}'")
    try:
        evaluation = get("vr_tracking").evaluation()
        policy = evaluation.policy_from_skills(skills)
        lib = MotionLibrary(library_dir(library), split=split)
    except KeyError as exc:
        fail(str(exc.args[0]) if exc.args else str(exc))
    except (CheckpointError, FileNotFoundError, ValueError) as exc:
        fail(str(exc).splitlines()[0])
    console.print(f"following the head and hands of {len(lib)} {split} clips", highlight=False)
    result = evaluation.evaluate_vr(policy, lib, num_envs=num_envs)
    console.print(result.summary(), highlight=False)
    if json_out is not None:
        json_out.parent.mkdir(parents=True, exist_ok=True)
        json_out.write_text(json.dumps(result.to_dict(), indent=1))
        console.print(f"wrote {json_out}")
