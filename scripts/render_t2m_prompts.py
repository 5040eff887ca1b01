"""Render the text-to-motion skill's qualitative prompts from the neutral start, with a contact sheet each.

The prompts are the paper's qualitative ones that the library's captions cover (cartwheel, kick, walk,
run, wave both hands, sit down, punch) and the instruction sets of the downstream tasks (path follow,
strike, pick and place; skill_library's PATH_FOLLOW_PROMPTS, STRIKE_PROMPTS and the pick-place arm and
body prompts). Each runs as ``hetskills t2m PROMPT --seconds S --out OUT/<slug>.mp4`` (a one-unit
program from the neutral standing pose); its contact sheet goes to SHEETS/<slug>.png and every
outcome to OUT/prompts.json and OUT/prompts.md (the unit's end: ``duration`` when it stood the whole
time; the text match: the prompt's rank among 32 captions by the retrieval evaluator, 1 = best).

    python scripts/render_t2m_prompts.py --skills DIR [--out out/t2m_prompts] [--sheets docs/media/t2m] [--seconds 6]
"""

from __future__ import annotations

import argparse
import json
import re
import subprocess
import sys
from pathlib import Path

from contact_sheet import contact_sheet

QUALITATIVE = (
    "a person does a cartwheel",
    "a person kicks forward with one leg",
    "a person walks forward",
    "a person runs forward",
    "a woman waves both hands actively",
    "a person sits",
    "a person punches forward",
)


def instruction_prompts() -> list[str]:
    from skill_library.language_prior import PATH_FOLLOW_PROMPTS
    from skill_library.pick_place.encoder import PICK_PLACE_ARM_PROMPTS, PICK_PLACE_BODY_PROMPTS
    from skill_library.strike.encoder import STRIKE_PROMPTS

    prompts = [*PATH_FOLLOW_PROMPTS, *(p for style in STRIKE_PROMPTS.values() for p in style), *PICK_PLACE_ARM_PROMPTS,
               *PICK_PLACE_BODY_PROMPTS]
    return list(dict.fromkeys(p for p in prompts if p not in QUALITATIVE))


def slug(prompt: str) -> str:
    return re.sub(r"[^a-z0-9]+", "_", prompt.lower()).strip("_")[:60]


def render(prompt: str, skills: Path, out: Path, seconds: float) -> dict:
    video = out / f"{slug(prompt)}.mp4"
    command = [sys.executable, "-m", "hetskills_runtime.cli", "t2m", prompt, "--seconds", str(seconds), "--out", str(video),
               "--skills", str(skills)]
    run = subprocess.run(command, capture_output=True, text=True)
    if run.returncode != 0:
        return {"prompt": prompt, "error": (run.stderr or run.stdout).strip().splitlines()[-1:]}
    results = json.loads((video.with_suffix("") / "results.json").read_text())
    unit = results["episodes_detail"][0]["units"][0]
    judged = unit.get("judged") or {}
    return {"prompt": prompt, "video": str(video), "ended_by": unit["ended_by"], "seconds": unit["seconds"],
            "text_rank": judged.get("text_rank"), "text_candidates": judged.get("text_candidates")}


def markdown(rows: list[dict]) -> str:
    lines = ["| prompt | ended by | text match rank | contact sheet |", "|---|---|---|---|"]
    for row in rows:
        if "error" in row:
            lines.append(f"| {row['prompt']} | error: {' '.join(row['error'])} | | |")
            continue
        rank = f"{row['text_rank']}/{row['text_candidates']}" if row.get("text_rank") is not None else "-"
        lines.append(f"| {row['prompt']} | {row['ended_by']} at {row['seconds']:.1f} s | {rank} | `{row.get('sheet', '')}` |")
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--skills", type=Path, required=True, help="skill folder with shared_decoder + text_to_motion")
    parser.add_argument("--out", type=Path, default=Path("out/t2m_prompts"))
    parser.add_argument("--sheets", type=Path, default=Path("docs/media/t2m"))
    parser.add_argument("--seconds", type=float, default=6.0)
    parser.add_argument("--only", nargs="*", default=None, help="these prompts instead of the default set")
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    prompts = args.only or [*QUALITATIVE, *instruction_prompts()]
    rows = []
    for prompt in prompts:
        row = render(prompt, args.skills, args.out, args.seconds)
        if "video" in row:
            sheet = args.sheets / f"{slug(prompt)}.png"
            contact_sheet(row["video"], str(sheet), frames=8, columns=8, width=160)
            row["sheet"] = str(sheet)
        rows.append(row)
        print(json.dumps(row), flush=True)
    (args.out / "prompts.json").write_text(json.dumps(rows, indent=1))
    (args.out / "prompts.md").write_text(markdown(rows))
    print(f"wrote {args.out / 'prompts.json'} and prompts.md")


if __name__ == "__main__":
    main()
