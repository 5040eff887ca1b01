"""``hetskills eval task NAME``: evaluate a stage-4 downstream skill in its own training task.

The runtime never imports the skill library by name: the registered skill hands over its evaluation module
(``skill.evaluation()``, as the text-to-motion and VR skills do).
"""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from .common import console, fail
from .tracking import eval_app

DOWNSTREAM_SKILLS = ("path_follow", "strike", "pick_up", "carry_to", "put_down")


def downstream_evaluation(skill: str):
    """The evaluation module of the registered downstream skill ``skill``."""
    from ..skills import get

    return get(skill).evaluation()


@eval_app.command("task")
def eval_task(
    skill: str = typer.Argument(..., metavar="NAME", help="path_follow, strike, pick_up, carry_to or put_down"),
    episodes: int = typer.Option(32, "--episodes", min=1, help="episodes to run"),
    seed: int = typer.Option(0, "--seed", help="the env's seed (episode draws)"),
    num_envs: int = typer.Option(32, "--num-envs", min=1, help="episodes run in parallel"),
    max_seconds: Optional[float] = typer.Option(None, "--max-seconds", min=0.05,
                                                help="episode time limit (default: the training config's)"),
    skills: Optional[Path] = typer.Option(None, "--skills", help="skill folder with shared_decoder + the skill (default: the registry's)"),
    json_out: Optional[Path] = typer.Option(None, "--json", help="write the report, every episode and the gate weights as JSON here"),
    gates_out: Optional[Path] = typer.Option(None, "--gates", help="draw one episode's gate weights as a heatmap PNG here"),
    gates_episode: int = typer.Option(0, "--gates-episode", min=0, help="the episode whose gate weights are kept and drawn"),
    video: Optional[Path] = typer.Option(None, "--video", help="render the first --video-episodes episodes as a grid MP4 here"),
    video_episodes: int = typer.Option(4, "--video-episodes", min=1, help="episodes in the --video grid (the first ones)"),
    moving_starts: float = typer.Option(0.0, "--moving-starts", min=0.0, max=1.0,
                                        help="path_follow: share of episodes that start mid-walk on a walking clip (default: all standing)"),
) -> None:
    """Run the skill's training task with the deterministic policy (the mean latent): success rate by the task's rule,
    mean episode reward and length, why episodes ended (fall, lost, timeout, ...), the naturalness statistics (mean joint
    power, mean jerk), wall time; one episode's gate weights (--gates-episode, default 0; none for a no-prior ablation);
    with --video the first episodes as a grid MP4 (one labelled tile each, failures red, the task's objects drawn)."""
    import json

    import torch
    from rich.table import Table

    from ..skills import CheckpointError

    if skill not in DOWNSTREAM_SKILLS:
        fail(f"NAME must be one of {', '.join(DOWNSTREAM_SKILLS)}, got '{skill}'")
    if video is not None and video.suffix.lower() != ".mp4":
        fail(f"--video must name an .mp4 file, got '{video}'")
    try:
        evaluation = downstream_evaluation(skill)
        policy, manifest = evaluation.load_downstream_policy(skill, skills)
        env = evaluation.make_eval_env(skill, manifest, min(num_envs, episodes), seed, max_seconds, moving_starts)
    except KeyError as exc:
        fail(str(exc.args[0]) if exc.args else str(exc))
    except (CheckpointError, FileNotFoundError, ValueError) as exc:
        fail(str(exc).splitlines()[0])
    torch.manual_seed(seed)
    labels = evaluation.prompt_labels(list(policy.part_names), manifest)
    console.print(f"{skill}: {episodes} episodes, {env.num_envs} in parallel, deterministic policy", highlight=False)
    if gates_episode >= episodes:
        fail(f"--gates-episode must be below --episodes ({episodes}), got {gates_episode}")
    result = evaluation.evaluate_downstream(policy, env, skill, episodes, labels, video=video_episodes if video is not None else 0,
                                            gate_episode=gates_episode)
    result.extra["seed"] = seed
    if moving_starts:
        result.extra["moving_starts"] = moving_starts
    table = Table(title=f"{skill} (iterations trained: {(manifest.get('training') or {}).get('iterations', '?')})")
    table.add_column("figure")
    table.add_column("value")
    for name, value in evaluation.summary_rows(result):
        table.add_row(name, value)
    console.print(table)
    if gates_out is not None and not result.gates.get("parts"):
        console.print(f"no gate weights to draw (the skill has no prior mixture: {manifest.get('ablation', 'no gates')})", highlight=False)
    elif gates_out is not None:
        shown = result.episodes[gates_episode]
        size = evaluation.draw_gate_heatmap(result.gates, gates_out, f"{skill}: gate weights per part and prompt, episode "
                                            f"{gates_episode} ({shown.reason})")
        console.print(f"wrote {gates_out} ({size[0]} x {size[1]})", highlight=False)
    if video is not None:
        shown = evaluation.render_episode_video(result, video)
        console.print(f"wrote {video} ({shown['episodes']} episodes, {shown['frames']} frames at {shown['fps']:g} fps)", highlight=False)
    if json_out is not None:
        json_out.parent.mkdir(parents=True, exist_ok=True)
        json_out.write_text(json.dumps(result.to_dict(), indent=1))
        console.print(f"wrote {json_out}", highlight=False)
