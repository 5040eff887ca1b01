"""``hetskills eval lafan``: the LAFAN1 in-betweening benchmark (L2Q, L2P, NPSS at 5/15/30/45 frames).

The zero-velocity and interpolation baselines and, unless ``--no-policy``, the in-betweening skill, all on the
same windows of the library's subject-5 LAFAN1 takes (the skill's ``lafan_benchmark`` module says how).
"""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from .common import LibraryOption, console, fail, library_dir
from .tracking import eval_app


@eval_app.command("lafan")
def eval_lafan(
    skills: Optional[Path] = typer.Option(None, "--skills", help="skill folder with shared_decoder + inbetweening "
                                          "(default: the registry's)"),
    library: Optional[Path] = LibraryOption,
    json_out: Optional[Path] = typer.Option(None, "--json", help="write the scores as JSON here"),
    no_policy: bool = typer.Option(False, "--no-policy", help="the two baselines only (no skill needed)"),
    num_envs: int = typer.Option(32, "--num-envs", min=1, help="windows simulated in parallel"),
    lengths: str = typer.Option("5,15,30,45", "--lengths", help="transition lengths, frames, comma-separated"),
    npss_spectrum: str = typer.Option("power", "--npss-spectrum", help="power: |FFT|^2 (NPSS's definition); real: Re(FFT)^2, "
                                      "as the published LAFAN1 figures were computed"),
) -> None:
    """Score in-betweening on 65-frame windows (every 40 frames) of the subject-5 LAFAN1 takes: 10 seed frames
    and the keyframe given, the transition filled by holding the last seed frame, by interpolation and by the
    physics skill; L2P is normalised by the other subjects' windows."""
    import json

    from ..skills import CheckpointError, get

    if npss_spectrum not in ("power", "real"):
        fail(f"--npss-spectrum must be power or real, got '{npss_spectrum}'")
    try:
        transitions = tuple(int(x) for x in lengths.split(",") if x.strip())
    except ValueError:
        fail(f"--lengths must be comma-separated integers, got '{lengths}'")
    try:
        evaluation = get("inbetweening").evaluation()
        policy = None if no_policy else evaluation.policy_from_skills(skills)
    except KeyError as exc:
        fail(str(exc.args[0]) if exc.args else str(exc))
    except (CheckpointError, FileNotFoundError, ValueError) as exc:
        fail(str(exc).splitlines()[0])
    methods = "the baselines" if policy is None else "the baselines and the in-betweening skill"
    console.print(f"LAFAN1 in-betweening benchmark: {methods}, transitions of {', '.join(map(str, transitions))} frames", highlight=False)
    try:
        result = evaluation.run_lafan_benchmark(library_dir(library), policy, transitions, num_envs=num_envs,
                                                 npss_spectrum=npss_spectrum)
    except (FileNotFoundError, ValueError) as exc:
        fail(str(exc).splitlines()[0])
    console.print(result.table(), highlight=False)
    console.print(f"{result.wall_time_s:.1f} s", highlight=False)
    if json_out is not None:
        json_out.parent.mkdir(parents=True, exist_ok=True)
        json_out.write_text(json.dumps(result.to_dict(), indent=1))
        console.print(f"wrote {json_out}")
