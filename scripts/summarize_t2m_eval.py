"""Summarise `hetskills eval t2m --json` results against what the teacher tracks.

    python scripts/summarize_t2m_eval.py docs/results/t2m/cpu_test.json --teacher docs/results/broad/shipped_test_2step.json

The student is distilled from the tracker, so the clips the tracker itself cannot track from the
first frame (`hetskills eval tracking --json`, the same split) bound what it can learn. Prints, per
start (first frame, neutral) and threshold, the success over every clip, over the clips the
teacher tracks, and over the others; then the successes of the teacher-tracked clips by group
(the library's dataset, or for the starter clips their content: walk, run, wave, ...).
"""

from __future__ import annotations

import argparse
import json
from collections import defaultdict

THRESHOLDS = (0.3, 0.5)


def success(clip: dict, threshold: float) -> bool:
    return not clip["faulted"] and clip["max_error_m"] <= threshold


def group_of(teacher_row: dict) -> str:
    if teacher_row["dataset"] in ("lafan1", "samp-unihsi"):
        return f"{teacher_row['dataset']} {teacher_row.get('content') or ''}".strip()
    return teacher_row.get("content") or teacher_row["dataset"]


def summary(t2m: dict, teacher: dict) -> dict:
    rows = {row["clip_id"]: row for row in teacher["clips"]}
    missing = sorted({c["clip_id"] for c in t2m["clips"]} - set(rows))
    if missing:
        raise SystemExit(f"the teacher's results have no row for {len(missing)} clip(s), e.g. {missing[0]}: evaluate the same split")
    table: dict[str, dict[str, str]] = {}
    groups: dict[str, list[int]] = defaultdict(lambda: [0, 0])
    for start in ("first", "neutral"):
        clips = [c for c in t2m["clips"] if c["start"] == start]
        tracked = [c for c in clips if rows[c["clip_id"]]["success"]]
        others = [c for c in clips if not rows[c["clip_id"]]["success"]]
        for t in THRESHOLDS:
            table[f"{start}@{t:g}m"] = {name: f"{sum(success(c, t) for c in subset)}/{len(subset)}"
                                        for name, subset in (("all", clips), ("teacher tracks", tracked), ("teacher fails", others))}
        if start == "neutral":
            for c in tracked:
                g = groups[group_of(rows[c["clip_id"]])]
                g[0] += success(c, 0.5)
                g[1] += 1
    return {"success": table, "neutral@0.5m of the teacher-tracked clips by group": {k: f"{a}/{b}" for k, (a, b) in sorted(groups.items())}}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("t2m", help="`hetskills eval t2m --json` file")
    parser.add_argument("--teacher", required=True, help="`hetskills eval tracking --json` file of the same split")
    args = parser.parse_args()
    with open(args.t2m) as f, open(args.teacher) as g:
        result = summary(json.load(f), json.load(g))
    print("| start@threshold | all | teacher tracks | teacher fails |")
    print("|---|---|---|---|")
    for key, row in result["success"].items():
        print(f"| {key} | {row['all']} | {row['teacher tracks']} | {row['teacher fails']} |")
    print()
    print("neutral start, 0.5 m, teacher-tracked clips by group: "
          + ", ".join(f"{k} {v}" for k, v in result["neutral@0.5m of the teacher-tracked clips by group"].items()))


if __name__ == "__main__":
    main()
