"""Which stage-1 weights ship: the selection rule of ``docs/tracking_results.md``, over eval JSONs.

Every candidate is a ``hetskills eval tracking --split train --steps 2 --json FILE`` result. The
ranking uses the train split alone (the test split plays no part):

1. a candidate that meets both train targets (success and MPJPE on tracked clips) ranks above one
   that does not;
2. then the higher number of tracked clips;
3. then the lower MPJPE on the tracked clips.

A candidate replaces the committed export only if it ranks strictly above it::

    python -m training.select_tracking runs/snap/*/train_*.json --against docs/results/train_2step.json
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import dataclass
from pathlib import Path


@dataclass(frozen=True)
class TrainTargets:
    min_success: float = 0.97
    max_mpjpe_success_mm: float = 45.0


@dataclass(frozen=True)
class Candidate:
    path: str
    clips: int
    tracked: int
    mpjpe_success_mm: float  # inf when no clip is tracked

    def meets(self, targets: TrainTargets) -> bool:
        return self.tracked / self.clips >= targets.min_success and self.mpjpe_success_mm <= targets.max_mpjpe_success_mm

    def key(self, targets: TrainTargets) -> tuple[bool, int, float]:
        return (self.meets(targets), self.tracked, -self.mpjpe_success_mm)


def load_candidate(path: str | Path) -> Candidate:
    """A train 2-step eval JSON as a candidate; a clear error names the file and what is wrong."""
    try:
        data = json.loads(Path(path).read_text())
    except (OSError, json.JSONDecodeError) as err:
        raise ValueError(f"{path}: not a readable eval JSON ({err})") from None
    for name in ("split", "steps", "clips", "mpjpe_success_mm"):
        if name not in data:
            raise ValueError(f"{path}: field '{name}' missing (expected the output of `hetskills eval tracking --json`)")
    if data["split"] != "train" or data["steps"] != 2:
        raise ValueError(f"{path}: the rule ranks train 2-step evaluations, this one is {data['split']} {data['steps']}-step")
    if not data["clips"]:
        raise ValueError(f"{path}: field 'clips' is empty")
    tracked = sum(bool(c["success"]) for c in data["clips"])
    mpjpe = data["mpjpe_success_mm"]
    return Candidate(str(path), len(data["clips"]), tracked, math.inf if mpjpe is None or tracked == 0 else float(mpjpe))


def rank(candidates: list[Candidate], targets: TrainTargets = TrainTargets()) -> list[Candidate]:
    """Best first; equal keys keep their given order."""
    return sorted(candidates, key=lambda c: c.key(targets), reverse=True)


def beats(candidate: Candidate, export: Candidate, targets: TrainTargets = TrainTargets()) -> bool:
    return candidate.key(targets) > export.key(targets)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m training.select_tracking", description=__doc__.splitlines()[0])
    parser.add_argument("candidates", nargs="+", help="train 2-step eval JSONs")
    parser.add_argument("--against", help="the committed export's train 2-step eval JSON")
    parser.add_argument("--min-success", type=float, default=TrainTargets.min_success)
    parser.add_argument("--max-mpjpe", type=float, default=TrainTargets.max_mpjpe_success_mm, help="mm, on tracked clips")
    args = parser.parse_args(argv)
    targets = TrainTargets(args.min_success, args.max_mpjpe)
    try:
        ranked = rank([load_candidate(p) for p in args.candidates], targets)
        export = load_candidate(args.against) if args.against else None
    except ValueError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    for c in ranked + ([export] if export else []):
        tag = " (committed export)" if c is export else ""
        print(f"{c.tracked}/{c.clips} tracked, {c.mpjpe_success_mm:.2f} mm, targets {'met' if c.meets(targets) else 'missed'}: {c.path}{tag}")
    best = ranked[0]
    if export is None:
        print(f"pick: {best.path}")
    else:
        print(f"pick: {best.path} ({'replaces' if beats(best, export, targets) else 'does not replace'} the committed export)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
