"""``hetskills sim``: simulation checks."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from .common import LibraryOption, console, fail, library_dir

sim_app = typer.Typer(no_args_is_help=True, help="Simulation checks.")


@sim_app.command("hold")
def sim_hold(
    clip_id: str = typer.Argument(..., help="clip id (see `hetskills data list`)"),
    out: Path = typer.Option(..., "--out", help="MP4 to write"),
    seconds: Optional[float] = typer.Option(None, "--seconds", help="at most this much of the clip"),
    library: Optional[Path] = LibraryOption,
) -> None:
    """PD targets = the clip's hinge angles, pelvis held on the reference path; renders the
    physics humanoid with the reference as a translucent ghost (checks actuation and joint conventions)."""
    from ..motion.library import MotionLibrary
    from ..sim.hold import render_hold

    try:
        lib = MotionLibrary(library_dir(library), clip_ids=[clip_id])
        path, err = render_hold(lib, clip_id, out, seconds)
    except (FileNotFoundError, KeyError, ValueError) as exc:
        fail(str(exc).strip("'\""))
    console.print(f"wrote {path}: mean body error against the reference {err.mean() * 100:.1f} cm (max {err.max() * 100:.1f} cm)")
