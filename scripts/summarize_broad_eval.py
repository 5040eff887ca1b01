"""Summarise `hetskills eval tracking --json` results as the rows of docs/motion_foundation.md's table.

    python scripts/summarize_broad_eval.py docs/results/broad/before_test_2step.json [more.json ...]

Rows: the starter clips (Bandai Namco 1 and 2, DeepMimic, CMU sample), LAFAN1, the SAMP sitters (with how many
sat on the seat: the pelvis within 10 cm of the reference on >= 90% of its seated frames), lie-down, reach, all.
Each row: successes/clips and the MPJPE (mm, per frame) over the tracked (successful) clips.
"""

from __future__ import annotations

import json
import sys

from skill_library.evaluation import weighted_mean

STARTER = {"bandai-namco-1", "bandai-namco-2-subset", "deepmimic", "cmu-sample"}


def rows(clips: list[dict]) -> dict[str, str]:
    groups = {
        "starter": [c for c in clips if c["dataset"] in STARTER],
        "lafan1": [c for c in clips if c["dataset"] == "lafan1"],
        "samp sit": [c for c in clips if c["dataset"] == "samp-unihsi" and c["content"] == "sit"],
        "samp lie down": [c for c in clips if c["dataset"] == "samp-unihsi" and c["content"] == "lie_down"],
        "circle reach": [c for c in clips if c["dataset"] == "samp-unihsi" and c["content"] == "reach"],
        "all": clips,
    }
    out = {}
    for name, group in groups.items():
        ok = [c for c in group if c["success"]]
        mm = weighted_mean([c["mpjpe_mm"] for c in ok], [c["frames"] for c in ok])  # per frame, as the eval's own
        text = f"{len(ok)}/{len(group)}, {mm:.1f} mm"
        if name == "samp sit":
            seated = [c for c in group if c.get("seated_frames")]
            text += f"; sat on the seat {sum(c['seated_pelvis_ok'] >= 0.9 for c in seated)}/{len(seated)}"
        out[name] = text
    return out


def main(paths: list[str]) -> None:
    results = [(p, rows(json.load(open(p))["clips"])) for p in paths]
    for name in results[0][1]:
        print(f"{name:14s} " + " | ".join(r[name] for _, r in results))


if __name__ == "__main__":
    main(sys.argv[1:])
