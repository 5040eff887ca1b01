"""``hetskills demo``: the main job on the embedded default, end to end."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from .common import LibraryOption, console
from .data import data_build, data_render
from .programs import exec_program


def demo(
    clip_id: str = typer.Option("bn1_walk_normal_001", "--clip", help="clip rendered beside its source skeleton"),
    out: Path = typer.Option(Path("out/demo"), "--out", help="output folder"),
    library: Optional[Path] = LibraryOption,
    workers: int = typer.Option(2, "--workers", min=1),
) -> None:
    """The main job on the embedded default: build the starter library, render a retargeted clip
    beside its source, and run the demo program with the shipped skills (MCAP + MP4):
    programs/demo_skills.yaml (tracking, text to motion, tracking, motion in-betweening, VR tracking)
    when those skills are shipped, else programs/demo_tracking.yaml (tracking alone)."""
    from ..skills import available

    data_build(source=None, library=library, workers=workers, only=None, keep_going=True, amass=None, samp=None, humanml3d=None, joint_map=None, up=None)
    out.mkdir(parents=True, exist_ok=True)
    data_render(clip_id=clip_id, out=out / "retargeted.mp4", compare=True, library=library, width=640, height=480)
    programs = Path(__file__).resolve().parents[2] / "programs"
    shipped = set(available())
    if {"shared_decoder", "tracking", "text_to_motion", "inbetweening", "vr_tracking"} <= shipped:
        program = programs / "demo_skills.yaml"
    elif {"shared_decoder", "tracking"} <= shipped:
        program = programs / "demo_tracking.yaml"
    else:
        console.print("no shipped tracking skill: skipped the demo program", highlight=False)
        return
    console.print(f"running {program.name}", highlight=False)
    exec_program(program_file=program, out=out / "program", episodes=1, seed=0, video=True, backend="mujoco",
                 max_unit_seconds=30.0, skills=None, library=library)
