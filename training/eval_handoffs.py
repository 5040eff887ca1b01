"""Handoffs between tracking units: does the tracker carry a character from one clip into the next?

For P random ordered pairs ``(a, b)`` of clips, a two-unit program runs K episodes side by
side (episode e > 0 with its hinges perturbed, as ``hetskills exec --episodes``): ``a``
from its first frame, then ``b`` from ``a``'s final state (``from_previous``), once for
each ``blend_in`` value. A second unit is scored only in the episodes whose first unit
succeeded (ran its clip to the end without a fall).

    python -m training.eval_handoffs --pairs 12 --seed 0 --blend 0 0.3 \\
        [--clips-from docs/results/train_2step.json] [--episodes 4] [--episode-seed 0] [--json out/handoffs.json]

``--clips-from`` takes the clips that succeeded in a ``hetskills eval tracking --json`` file
(pairs of clips the tracker can already track alone); without it every library clip is drawn.
"""

from __future__ import annotations

import argparse
import json
import random
from dataclasses import asdict, dataclass, field
from pathlib import Path

import torch

from hetskills_runtime.motion.build import default_library_dir
from hetskills_runtime.motion.library import Manifest
from hetskills_runtime.program.builder import clip_frame, from_previous, program, schedule_complete, seq, spawn, tracking
from hetskills_runtime.program.compile import compile_program
from hetskills_runtime.program.executor import ProgramExecutor


@dataclass
class HandoffResult:
    first: str
    second: str
    blend_in: float
    eligible: int  # episodes whose first unit succeeded
    succeeded: int  # ... and whose second unit succeeded too
    seconds: list[float] = field(default_factory=list)  # how long each eligible second unit ran


def draw_pairs(clips: list[str], count: int, seed: int) -> list[tuple[str, str]]:
    """``count`` ordered pairs of two different clips, the same for the same seed."""
    if len(clips) < 2:
        raise ValueError(f"handoffs need at least 2 clips to pair, got {len(clips)}")
    rng = random.Random(seed)
    return [tuple(rng.sample(clips, 2)) for _ in range(count)]


def successful_clips(eval_json: str | Path) -> list[str]:
    data = json.loads(Path(eval_json).read_text())
    if "clips" not in data:
        raise ValueError(f"{eval_json}: expected the JSON of `hetskills eval tracking --json` (a 'clips' list)")
    return [c["clip_id"] for c in data["clips"] if c["success"]]


def run_handoff(first: str, second: str, blend_in: float, *, episodes: int, seed: int, library_dir: Path,
                skills_root: Path | None = None, max_unit_seconds: float = 60.0) -> HandoffResult:
    if blend_in < 0:
        raise ValueError(f"blend_in must be >= 0 s, got {blend_in:g}")
    prog = program(f"handoff_{first}_{second}", units=seq(
        tracking(first, init=spawn(pose=clip_frame(first, 0.0)), until=schedule_complete()),
        tracking(second, init=from_previous(), blend_in=blend_in, until=schedule_complete()),
    ))
    plan = compile_program(prog, skills_root=skills_root, library_dir=library_dir)
    outcomes = ProgramExecutor(plan, episodes=episodes, seed=seed, max_unit_seconds=max_unit_seconds).run()
    first_ok = {o.episode for o in outcomes if o.index == 0 and o.success}
    seconds = [o for o in outcomes if o.index == 1 and o.episode in first_ok]
    return HandoffResult(first, second, blend_in, len(seconds), sum(o.success for o in seconds), [round(o.seconds, 3) for o in seconds])


def totals(results: list[HandoffResult]) -> dict[float, tuple[int, int]]:
    out: dict[float, tuple[int, int]] = {}
    for r in results:
        ok, n = out.get(r.blend_in, (0, 0))
        out[r.blend_in] = (ok + r.succeeded, n + r.eligible)
    return out


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--pairs", type=int, default=12)
    ap.add_argument("--seed", type=int, default=0, help="draws the pairs")
    ap.add_argument("--episode-seed", type=int, default=0, help="the episodes' hinge perturbations")
    ap.add_argument("--blend", type=float, nargs="+", default=[0.0, 0.3], help="blend_in values (s) to compare")
    ap.add_argument("--episodes", type=int, default=4)
    ap.add_argument("--clips-from", type=Path, help="draw from the clips that succeeded in this eval JSON")
    ap.add_argument("--library", type=Path, default=None, help="library folder (default: .cache/library)")
    ap.add_argument("--skills", type=Path, default=None, help="skill checkpoint folder (default: the shipped ones)")
    ap.add_argument("--json", type=Path, help="write the per-pair results here")
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    library = args.library or default_library_dir()
    clips = successful_clips(args.clips_from) if args.clips_from else [e.id for e in Manifest.read(library).clips]
    results = []
    for a, b in draw_pairs(clips, args.pairs, args.seed):
        row = [run_handoff(a, b, blend, episodes=args.episodes, seed=args.episode_seed, library_dir=library, skills_root=args.skills)
               for blend in args.blend]
        results += row
        print(f"{a} -> {b}: " + "  ".join(f"blend {r.blend_in:g}: {r.succeeded}/{r.eligible}" for r in row), flush=True)
    for blend, (ok, n) in totals(results).items():
        print(f"blend_in {blend:g} s: second unit succeeded {ok}/{n}")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps({"pairs": args.pairs, "seed": args.seed, "episodes": args.episodes,
                                         "results": [asdict(r) for r in results]}, indent=1))


if __name__ == "__main__":
    main()
