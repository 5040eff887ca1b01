"""``hetskills eval tracking`` and ``hetskills track``: evaluate and watch a tracking policy."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Optional

import typer
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

from ..constants import FAILURE_DISTANCE
from ..motion.build import portable_path
from .common import LibraryOption, console, fail, library_dir

eval_app = typer.Typer(no_args_is_help=True, help="Evaluate trained skills.")
SkillsOption = typer.Option(None, "--skills", help="skill folder with shared_decoder + tracking (default: $HETSKILLS_SKILLS or the shipped skills)")
CheckpointOption = typer.Option(None, "--checkpoint", help="trainer checkpoint.pt (or its run folder) instead of --skills")


def _tracking_skill():
    """The registered tracking skill (the runtime reaches its evaluation through the registry)."""
    from ..skills import get

    try:
        return get("tracking")
    except KeyError as exc:
        fail(str(exc.args[0]))


def _tracking_policy(skills: Optional[Path], checkpoint: Optional[Path]):
    """The tracking policy from --checkpoint or --skills; one-line errors (exit 2) otherwise."""
    from ..skills import CheckpointError, checkpoint_root

    tracking = _tracking_skill()
    if skills is not None and checkpoint is not None:
        fail("pass either --skills or --checkpoint, not both")
    try:
        if checkpoint is not None:
            return tracking.policy_from_checkpoint(checkpoint), str(checkpoint)
        policy = tracking.policy_from_skills(skills)
        return policy, str(skills or checkpoint_root())
    except (FileNotFoundError, ValueError, CheckpointError) as exc:
        fail(str(exc).splitlines()[0] if str(exc) else type(exc).__name__)


@eval_app.command("tracking")
def eval_tracking(
    split: Optional[str] = typer.Option(None, "--split", help="train or test [default: test, or every --clip's split]"),
    clip: Optional[list[str]] = typer.Option(None, "--clip", help="evaluate only this clip (repeatable)"),
    steps: int = typer.Option(2, "--steps", help="future frames the policy sees: 1 (first frame duplicated) or 2"),
    skills: Optional[Path] = SkillsOption,
    checkpoint: Optional[Path] = CheckpointOption,
    library: Optional[Path] = LibraryOption,
    num_envs: int = typer.Option(32, "--num-envs", min=1, help="clips tracked in parallel"),
    json_out: Optional[Path] = typer.Option(None, "--json", help="write the full result (every clip) as JSON here"),
    worst: int = typer.Option(20, "--worst", min=0, help="clips shown in the table, worst first"),
    by: Optional[list[str]] = typer.Option(None, "--by", help="also a success table per dataset or per content (kind of motion); repeatable"),
    record: bool = typer.Option(False, "--record", help="store the summary in the evaluated tracking manifest (metrics.<split>_<steps>step)"),
    action_noise: float = typer.Option(0.0, "--action-noise", min=0.0, help="Gaussian noise (rad) on every PD target: a robustness probe (training uses 0.055)"),
    seed: int = typer.Option(0, "--seed", help="seed of --action-noise"),
    dataset: Optional[list[str]] = typer.Option(None, "--dataset", help="only the clips of this dataset (repeatable), e.g. lafan1"),
    exclude_content: Optional[list[str]] = typer.Option(None, "--exclude-content", help="leave out clips of this content (repeatable), e.g. lie_down"),
) -> None:
    """Track every clip of a split (or the --clip ones) from its first frame, deterministic unless
    --action-noise: success rate (mean body error never above 0.5 m) and MPJPE."""
    import json

    from ..motion.library import MotionLibrary

    evaluation = _tracking_skill().evaluation()
    GROUP_KEYS = evaluation.GROUP_KEYS

    if split is not None and split not in ("train", "test"):
        fail(f"--split must be train or test, got '{split}'")
    if steps not in (1, 2):
        fail(f"--steps must be 1 or 2, got {steps}")
    by = by or []
    for key in by:
        if key not in GROUP_KEYS:
            fail(f"--by must be one of {', '.join(GROUP_KEYS)}, got '{key}'")
    if record and checkpoint is not None:
        fail("--record stores the metrics in a skill folder's tracking manifest; it does not apply to --checkpoint")
    if record and (clip or action_noise or dataset or exclude_content):
        fail("--record stores a whole split's deterministic metrics; it does not apply with --clip, --action-noise, --dataset or --exclude-content")
    policy, source = _tracking_policy(skills, checkpoint)
    try:
        if clip:
            lib = MotionLibrary(library_dir(library), clip_ids=list(dict.fromkeys(clip)))
            outside = next((e for e in lib.entries if e.split != split), None) if split is not None else None
            if outside is not None:
                fail(f"--clip {outside.id} is in the {outside.split} split, not {split}")
        elif dataset or exclude_content:
            from ..motion.library import Manifest

            split = split or "test"
            entries = Manifest.read(library_dir(library)).clips
            known = sorted({e.dataset for e in entries})
            unknown = [d for d in dataset or [] if d not in known]
            if unknown:
                fail(f"--dataset {', '.join(unknown)}: not in the library; its datasets: {', '.join(known)}")
            ids = [e.id for e in entries if e.split == split and (not dataset or e.dataset in dataset)
                   and e.tags.get("content") not in set(exclude_content or [])]
            if not ids:
                fail(f"no {split} clips of dataset(s) {', '.join(dataset or known)} outside content {', '.join(exclude_content or [])}")
            lib = MotionLibrary(library_dir(library), clip_ids=ids)
        else:
            split = split or "test"
            lib = MotionLibrary(library_dir(library), split=split)
    except KeyError as exc:
        fail(str(exc.args[0]) if exc.args else str(exc))
    except (FileNotFoundError, ValueError) as exc:
        fail(str(exc))
    noise = f", action noise {action_noise} rad, seed {seed}" if action_noise else ""
    console.print(f"evaluating {source} on {len(lib)} {split or 'selected'} clips ({steps}-step, {min(num_envs, len(lib))} envs{noise})", highlight=False)
    columns = (TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(), TimeRemainingColumn())
    with Progress(*columns, console=console, transient=True) as bar:
        task = bar.add_task("clips", total=len(lib))
        try:
            result = evaluation.evaluate_tracking(policy, lib, steps=steps, num_envs=num_envs, split=split, action_noise=action_noise, seed=seed,
                                       progress=lambda done, total: bar.update(task, completed=done))
        except ValueError as exc:
            fail(str(exc))
    if worst:
        console.print(result.table(worst))
    for key in by:
        console.print(result.group_table(key))
    console.print(result.summary(), highlight=False)
    if json_out is not None:
        json_out.parent.mkdir(parents=True, exist_ok=True)
        json_out.write_text(json.dumps({"source": portable_path(source), "library": portable_path(lib.folder), **result.to_dict()}, indent=1))
        console.print(f"wrote {json_out}")
    if record:
        import datetime
        import platform

        from ..skills.checkpoints import record_metrics

        summary = {k: v for k, v in result.to_dict().items() if k not in ("clips", "extra")}
        ok = sum(c.success for c in result.clips)
        summary.update(successes=ok, clips=len(result.clips), library=portable_path(lib.folder),
                       machine=f"{platform.machine()} x{os.cpu_count()}", evaluated=datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"))
        record_metrics(Path(source) / "tracking", f"{split}_{steps}step", summary)
        console.print(f"recorded metrics.{split}_{steps}step in {Path(source) / 'tracking.json'}", highlight=False)


def track(
    clip_id: str = typer.Argument(..., help="clip id (see `hetskills data list`)"),
    out: Path = typer.Option(..., "--out", help="MP4 to write"),
    skills: Optional[Path] = SkillsOption,
    checkpoint: Optional[Path] = CheckpointOption,
    library: Optional[Path] = LibraryOption,
    seconds: Optional[float] = typer.Option(None, "--seconds", help="at most this much of the clip"),
    width: int = typer.Option(640, "--width"),
    height: int = typer.Option(480, "--height"),
) -> None:
    """Physics tracking of one clip from its first frame (deterministic, 2-step), rendered with the
    reference as a translucent ghost."""
    from ..motion.library import MotionLibrary

    track_clip = _tracking_skill().evaluation().track_clip

    policy, _ = _tracking_policy(skills, checkpoint)
    try:
        lib = MotionLibrary(library_dir(library), clip_ids=[clip_id])
    except (FileNotFoundError, KeyError, ValueError) as exc:
        fail(str(exc).strip("'\""))
    try:
        sim_q, ref_q, err = track_clip(policy, lib, clip_id, seconds=seconds, steps=2)
    except ValueError as exc:
        fail(str(exc))
    if len(err) == 0:
        fail(f"{clip_id}: the simulation faulted on the first step")
    from ..record.video import ClipRenderer, RenderOptions, write_mp4

    from ..sim.model import SimConfig

    dt = (getattr(policy, "sim_config", None) or SimConfig()).control_dt
    try:
        options = RenderOptions(width=width, height=height, fps=1.0 / dt)
    except ValueError as exc:
        fail(str(exc))
    model = None
    if lib.entries[0].scene:  # the clip's chair, where the tracking world had it
        from ..sim.model import SimModel
        from ..sim.scene import Scene

        model = SimModel(getattr(policy, "sim_config", None) or SimConfig(), Scene.model_validate({"objects": lib.entries[0].scene})).mj
    with ClipRenderer(options, model) as renderer:
        path = write_mp4((renderer.frame(s, ghost_qpos=r, dt=dt) for s, r in zip(sim_q, ref_q)), out, 1.0 / dt)
    failed = err.max() > FAILURE_DISTANCE
    console.print(
        f"wrote {path}: {len(err)} frames, MPJPE {err.mean() * 1000:.1f} mm (max mean body error {err.max():.3f} m"
        + (f", [red]failed[/]: above {FAILURE_DISTANCE} m)" if failed else ")"),
        highlight=False,
    )
