"""Stage 4's naturalness check: the evaluation reports of a skill and its baselines side by side.

    .venv/bin/python scripts/compare_naturalness.py out/pick_up.json out/pick_up_no_prior.json out/pick_up_scratch.json \\
        --label ours --label "no prior" --label scratch [--markdown out/pick_up_naturalness.md]

Each JSON is a report of ``hetskills eval task NAME --json`` (the skill, the no-prior ablation's skill) or of
``python -m training.train_scratch --config ... --evaluate N --json`` (the scratch baseline). The table has per run:
episodes, success rate, mean episode reward, mean joint power (W) and mean jerk (m/s^3) (``naturalness`` of the
report: means over the episodes of each episode's mean), and both figures relative to the first run.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def rows(reports: dict[str, dict]) -> list[list[str]]:
    """The table: a header, then one row per report (the first is the reference of the ratios)."""
    out = [["run", "episodes", "success", "reward", "joint power (W)", "jerk (m/s^3)", "power / first", "jerk / first"]]
    first = next(iter(reports.values())).get("naturalness") or {}

    def ratio(value, ref):
        return f"{value / ref:.2f}" if isinstance(value, (int, float)) and isinstance(ref, (int, float)) and ref else "n/a"

    def number(value, fmt):
        return format(value, fmt) if isinstance(value, (int, float)) else "n/a"

    for name, r in reports.items():
        nat = r.get("naturalness") or {}
        power, jerk = nat.get("mean_joint_power_w"), nat.get("mean_jerk_m_s3")
        out.append([name, str(r.get("episodes", "?")), number(100 * r["success_rate"], ".1f") + "%" if r.get("success_rate") is not None
                    else "n/a", number(r.get("mean_reward"), ".3f"), number(power, ".1f"), number(jerk, ".1f"),
                    ratio(power, first.get("mean_joint_power_w")), ratio(jerk, first.get("mean_jerk_m_s3"))])
    return out


def markdown(table: list[list[str]]) -> str:
    lines = ["| " + " | ".join(table[0]) + " |", "|" + "---|" * len(table[0])]
    return "\n".join(lines + ["| " + " | ".join(r) + " |" for r in table[1:]]) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("reports", nargs="+", type=Path, help="evaluation reports (JSON)")
    ap.add_argument("--label", action="append", default=[], help="each report's name, in order (default: the file's stem)")
    ap.add_argument("--markdown", type=Path, default=None, help="also write the table as Markdown here")
    args = ap.parse_args(argv)
    if args.label and len(args.label) != len(args.reports):
        ap.error(f"give one --label per report ({len(args.reports)} reports, {len(args.label)} labels)")
    reports = {}
    for k, path in enumerate(args.reports):
        reports[args.label[k] if args.label else path.stem] = json.loads(path.read_text())
    table = rows(reports)
    widths = [max(len(r[c]) for r in table) for c in range(len(table[0]))]
    for r in table:
        print("  ".join(cell.ljust(w) for cell, w in zip(r, widths)))
    if args.markdown is not None:
        args.markdown.parent.mkdir(parents=True, exist_ok=True)
        args.markdown.write_text(markdown(table))
        print(f"wrote {args.markdown}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
