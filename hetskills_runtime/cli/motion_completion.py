"""``hetskills eval vr|inbetween|hsi`` and ``hetskills vr|inbetween``: the motion-completion skills (stage 3).

The evaluations follow every clip of a split (VR: its head and hands; in-betweening: a keyframe every
second; scene interaction: sitting down on random chairs and standing up, or with ``--replay`` the clips
with furniture, to their keyframes) and print the skill's table;
``--record`` stores it in the skill's manifest (``metrics.<split>``). ``vr`` and ``inbetween`` render
one clip: the simulated humanoid, its reference (VR) or the keyframe it heads for (in-betweening) as a
translucent ghost, and for VR the three tracked targets as green spheres.
"""

from __future__ import annotations

import datetime
import os
import platform
from pathlib import Path
from typing import Optional

import typer

from .common import LibraryOption, console, fail, library_dir
from .tracking import eval_app

SkillsOption = typer.Option(None, "--skills", help="skill folder with shared_decoder + the skill (default: $HETSKILLS_SKILLS or the shipped skills)")
TARGET_RGBA = (0.1, 0.85, 0.2, 1.0)


def _evaluation_and_policy(skill: str, skills: Optional[Path]):
    from ..skills import CheckpointError, get

    try:
        evaluation = get(skill).evaluation()
        return evaluation, evaluation.policy_from_skills(skills)
    except KeyError as exc:
        fail(str(exc.args[0]) if exc.args else str(exc))
    except (CheckpointError, FileNotFoundError, ValueError) as exc:
        fail(str(exc).splitlines()[0])


def _library(library: Optional[Path], split: str | None = None, clip_ids: list[str] | None = None):
    from ..motion.library import MotionLibrary

    if split is not None and split not in ("train", "test"):
        fail(f"--split must be train or test, got '{split}'")
    try:
        return MotionLibrary(library_dir(library), split=split) if clip_ids is None else MotionLibrary(library_dir(library), clip_ids=clip_ids)
    except (FileNotFoundError, KeyError, ValueError) as exc:
        fail(str(exc).strip("'\""))


def _evaluate(skill: str, function: str, what: str, split: str, skills: Optional[Path], library: Optional[Path], num_envs: int,
              json_out: Optional[Path], record: bool, record_prefix: str = "", **options) -> None:
    """Run ``<skill's evaluation>.<function>(policy, library, num_envs=, **options)`` on a split; print, write and record its result
    (``metrics.<record_prefix><split>``)."""
    import json

    evaluation, policy = _evaluation_and_policy(skill, skills)
    lib = _library(library, split)
    console.print(what.format(n=len(lib), split=split), highlight=False)
    try:
        result = getattr(evaluation, function)(policy, lib, num_envs=num_envs, **options)
    except ValueError as exc:  # e.g. no chair clip in the split for the sit evaluation
        fail(str(exc).splitlines()[0])
    console.print(result.summary(), highlight=False)
    if json_out is not None:
        json_out.parent.mkdir(parents=True, exist_ok=True)
        json_out.write_text(json.dumps(result.to_dict(), indent=1))
        console.print(f"wrote {json_out}")
    if record:
        from ..motion.build import portable_path
        from ..skills import checkpoint_root
        from ..skills.checkpoints import record_metrics

        root = Path(skills) if skills is not None else checkpoint_root()
        ok = sum(c.success for c in result.clips)
        summary = {**result.to_dict(), "successes": ok, "clips": len(result.clips),  # the per-clip rows stay in --json
                   "library": portable_path(lib.folder), "machine": f"{platform.machine()} x{os.cpu_count()}",
                   "evaluated": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")}
        record_metrics(root / skill, record_prefix + split, summary)
        console.print(f"recorded metrics.{record_prefix}{split} in {root / (skill + '.json')}", highlight=False)


SplitOption = typer.Option("test", "--split", help="train or test")
JsonOption = typer.Option(None, "--json", help="write every clip's result as JSON here")
RecordOption = typer.Option(False, "--record", help="store the summary in the skill's manifest (metrics.<split>)")
EnvsOption = typer.Option(32, "--num-envs", min=1, help="clips played in parallel")


@eval_app.command("vr")
def eval_vr(split: str = SplitOption, skills: Optional[Path] = SkillsOption, library: Optional[Path] = LibraryOption,
            num_envs: int = EnvsOption, json_out: Optional[Path] = JsonOption, record: bool = RecordOption) -> None:
    """Follow the head and hands of every clip of a split from its first frame: success (the tracked points'
    mean error never above 0.5 m), their error, and the whole body's MPJPE."""
    _evaluate("vr_tracking", "evaluate_vr", "following the head and hands of {n} {split} clips", split, skills, library, num_envs,
              json_out, record)


@eval_app.command("inbetween")
def eval_inbetween(split: str = SplitOption, skills: Optional[Path] = SkillsOption, library: Optional[Path] = LibraryOption,
                   num_envs: int = EnvsOption, json_out: Optional[Path] = JsonOption, record: bool = RecordOption) -> None:
    """Play every clip of a split to a keyframe every second from its first frame: success (every keyframe
    reached within 0.5 m mean body error), keyframe error and keyframe pose error."""
    _evaluate("inbetweening", "evaluate_inbetweening", "playing {n} {split} clips to their keyframes", split, skills, library, num_envs,
              json_out, record)


@eval_app.command("hsi")
def eval_hsi(split: str = SplitOption, skills: Optional[Path] = SkillsOption, library: Optional[Path] = LibraryOption,
             num_envs: int = EnvsOption, json_out: Optional[Path] = JsonOption, record: bool = RecordOption,
             chairs: int = typer.Option(64, "--chairs", min=1, help="random chairs to sit on (the sit evaluation)"),
             seed: int = typer.Option(0, "--seed", help="seed of the chairs' poses and seat heights"),
             replay: bool = typer.Option(False, "--replay", help="replay the split's furniture clips to their keyframes instead")) -> None:
    """Sit down on random chairs (pose and yaw uniform, seat height 0.40-0.55 m, mostly heights no clip had)
    and stand up: success (the pelvis within 10 cm of the seat centre, above the seat, for >= 1 s, then standing,
    no fall). The split's chair clips give the poses. ``--replay``: play every clip of a split that has a chair
    or couch, its furniture in place, to its keyframes (sat / lay with the pelvis within 10 cm of the reference's)."""
    if replay:
        _evaluate("scene_interaction", "evaluate_scene_interaction", "playing the furniture clips of {n} {split} clips", split, skills,
                  library, num_envs, json_out, record, record_prefix="replay_")  # metrics.<split> is the sit evaluation's
        return
    _evaluate("scene_interaction", "evaluate_sitting", f"sitting down on {chairs} random chairs (poses from the {{split}} split's "
              "{n} clips) and standing up", split, skills, library, num_envs, json_out, record, chairs=chairs, seed=seed)


def _render(frames, out: Path, width: int, height: int, policy, lib) -> Path:
    from ..record.video import ClipRenderer, RenderOptions, write_mp4
    from ..sim.model import SimConfig

    sim = getattr(policy, "sim_config", None) or SimConfig()
    try:
        options = RenderOptions(width=width, height=height, fps=1.0 / sim.control_dt)
    except ValueError as exc:
        fail(str(exc))
    model = None
    if lib.entries[0].scene:  # the clip's chair, where the tracking world had it
        from ..sim.model import SimModel
        from ..sim.scene import Scene

        model = SimModel(sim, Scene.model_validate({"objects": lib.entries[0].scene})).mj
    with ClipRenderer(options, model) as renderer:
        return write_mp4((renderer.frame(q, ghost_qpos=g, overlays=o, dt=sim.control_dt) for q, g, o in frames(renderer)), out,
                         1.0 / sim.control_dt)


ClipArgument = typer.Argument(..., help="clip id (see `hetskills data list`)")
OutOption = typer.Option(..., "--out", help="MP4 to write")
SecondsOption = typer.Option(None, "--seconds", min=0.1, help="at most this much of the clip")


def vr(clip_id: str = ClipArgument, out: Path = OutOption, skills: Optional[Path] = SkillsOption, library: Optional[Path] = LibraryOption,
       seconds: Optional[float] = SecondsOption, width: int = typer.Option(640, "--width"), height: int = typer.Option(480, "--height")) -> None:
    """VR tracking of one clip from its first frame: the humanoid follows the clip's head and hands (green
    spheres); the whole reference is the translucent ghost."""
    import numpy as np

    from ..record.video import SkeletonOverlay

    evaluation, policy = _evaluation_and_policy("vr_tracking", skills)
    lib = _library(library, clip_ids=[clip_id])
    run = evaluation.follow_clip(policy, lib, clip_id, seconds=seconds)
    if not len(run["tracked_error"]):
        fail(f"{clip_id}: the simulation faulted on the first step")
    parents = np.full(3, -1)

    def frames(_renderer):
        for q, g, p in zip(run["sim_qpos"], run["ref_qpos"], run["targets"]):
            yield q, g, [SkeletonOverlay(p, parents, TARGET_RGBA, radius=0.06)]

    path = _render(frames, out, width, height, policy, lib)
    worst = float(run["tracked_error"].max())
    console.print(f"wrote {path}: {len(run['tracked_error'])} frames, head and hands {run['tracked_error'].mean() * 1000:.1f} mm "
                  f"(max {worst:.3f} m{', [red]failed[/]' if worst > 0.5 else ''}), MPJPE {run['body_error'].mean() * 1000:.1f} mm",
                  highlight=False)


def inbetween(clip_id: str = ClipArgument, out: Path = OutOption, skills: Optional[Path] = SkillsOption, library: Optional[Path] = LibraryOption,
              seconds: Optional[float] = SecondsOption, interval: float = typer.Option(1.0, "--interval", min=0.1, help="seconds between keyframes"),
              width: int = typer.Option(640, "--width"), height: int = typer.Option(480, "--height")) -> None:
    """In-betweening of one clip from its first frame: the humanoid is shown only a keyframe of the clip every
    ``--interval`` seconds (the translucent ghost is the keyframe it heads for)."""
    import numpy as np

    from ..sim.model import SimConfig

    evaluation, policy = _evaluation_and_policy("inbetweening", skills)
    lib = _library(library, clip_ids=[clip_id])
    steps = max(1, round(interval / (getattr(policy, "sim_config", None) or SimConfig()).control_dt))
    run = evaluation.play_clip(policy, lib, clip_id, interval=steps, seconds=seconds)
    if not len(run["sim_qpos"]):
        fail(f"{clip_id}: the simulation faulted on the first step")
    path = _render(lambda _r: ((q, g, ()) for q, g in zip(run["sim_qpos"], run["key_qpos"])), out, width, height, policy, lib)
    errors = run["keyframe_error"][np.isfinite(run["keyframe_error"])]
    worst = float(errors.max()) if len(errors) else float("nan")
    console.print(f"wrote {path}: {len(run['sim_qpos'])} frames, {len(errors)} keyframes, mean error {errors.mean() * 1000:.1f} mm "
                  f"(max {worst:.3f} m{', [red]failed[/]' if worst > 0.5 else ''})", highlight=False)
