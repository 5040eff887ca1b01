"""Training curves: episode reward against environment samples for one or more runs (the paper's fig. RL-curve).

    .venv/bin/python scripts/plot_curves.py runs/path_follow runs/strike_push --out out/curves.png [--y episode_reward] [--smooth 10]

Stage 4's baseline figure (ours, the no-prior ablation, PPO from scratch on joint actions), one PNG per task::

    .venv/bin/python scripts/plot_curves.py runs/pick_up runs/pick_up_no_prior runs/pick_up_scratch \
        --label ours --label "no prior (residual only)" --label "PPO from scratch" \
        --title "pick-up: episode reward against samples" --smooth 10 --out out/pick_up_curves.png

Each RUN_DIR's ``metrics.jsonl`` (one JSON object per iteration, written by ``training/runner.py``) gives a line of
``samples`` (x) against ``--y`` (default ``episode_reward``); iterations without that figure (no episode ended) are
skipped. Drawn with PIL: axes with ticks, a legend of the run folders' names (or the ``--label`` given for each run, in order).
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

from PIL import Image, ImageDraw, ImageFont

COLOURS = ((31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189), (140, 86, 75), (227, 119, 194),
           (127, 127, 127), (188, 189, 34), (23, 190, 207))
WIDTH, HEIGHT = 900, 560
LEFT, RIGHT, TOP, BOTTOM = 80, 30, 40, 60


def read_curve(run: Path, y: str = "episode_reward") -> list[tuple[float, float]]:
    """(samples, y) of every iteration of ``run/metrics.jsonl`` that has both."""
    path = run / "metrics.jsonl" if run.is_dir() else run
    points = []
    for line in path.read_text().splitlines():
        if not line.strip():
            continue
        row = json.loads(line)
        if isinstance(row.get("samples"), (int, float)) and isinstance(row.get(y), (int, float)) and math.isfinite(row[y]):
            points.append((float(row["samples"]), float(row[y])))
    return points


def smooth(points: list[tuple[float, float]], window: int) -> list[tuple[float, float]]:
    """A trailing moving average of ``window`` iterations (1: the points as they are), in sample order."""
    points = sorted(points)
    if window <= 1:
        return points
    out, total = [], 0.0
    for i, (x, y) in enumerate(points):
        total += y - (points[i - window][1] if i >= window else 0.0)
        out.append((x, total / min(i + 1, window)))
    return out


def nice_ticks(lo: float, hi: float, count: int = 6) -> list[float]:
    """Round tick values covering [lo, hi] (about ``count`` of them)."""
    if hi <= lo:
        hi = lo + 1.0
    raw = (hi - lo) / max(1, count - 1)
    magnitude = 10 ** math.floor(math.log10(raw))
    step = next(m * magnitude for m in (1, 2, 2.5, 5, 10) if m * magnitude >= raw)
    first = math.floor(lo / step) * step
    ticks, t = [], first
    while t <= hi + 1e-9 * step:
        ticks.append(round(t, 10))
        t += step
    if ticks[-1] < hi:
        ticks.append(round(t, 10))
    return ticks


def tick_label(v: float) -> str:
    a = abs(v)
    if a >= 1e6:
        return f"{v / 1e6:g}M"
    if a >= 1e3:
        return f"{v / 1e3:g}k"
    return f"{v:.3g}"


def _font(size: int):
    try:
        return ImageFont.load_default(size=size)
    except TypeError:  # Pillow < 10.1
        return ImageFont.load_default()


def plot_curves(curves: dict[str, list[tuple[float, float]]], out: Path, y_label: str = "episode reward",
                title: str = "training curves") -> tuple[int, int]:
    """Draw ``{name: [(samples, y)]}`` into ``out`` (PNG); returns the image size."""
    curves = {k: v for k, v in curves.items() if v}
    if not curves:
        raise ValueError("no points to plot (no metrics.jsonl row has samples and the figure)")
    xs = [x for pts in curves.values() for x, _ in pts]
    ys = [y for pts in curves.values() for _, y in pts]
    xt, yt = nice_ticks(0.0 if min(xs) >= 0 else min(xs), max(xs)), nice_ticks(min(ys), max(ys))
    x0, x1, y0, y1 = xt[0], xt[-1], yt[0], yt[-1]
    pw, ph = WIDTH - LEFT - RIGHT, HEIGHT - TOP - BOTTOM

    def px(x: float, y: float) -> tuple[float, float]:
        return LEFT + (x - x0) / (x1 - x0) * pw, TOP + ph - (y - y0) / (y1 - y0) * ph

    img = Image.new("RGB", (WIDTH, HEIGHT), "white")
    draw = ImageDraw.Draw(img)
    font, small = _font(14), _font(12)
    draw.text((LEFT + pw / 2 - font.getlength(title) / 2, 10), title, fill="black", font=font)
    for t in xt:
        x, _ = px(t, y0)
        draw.line([x, TOP, x, TOP + ph], fill=(232, 232, 232))
        draw.line([x, TOP + ph, x, TOP + ph + 5], fill="black")
        label = tick_label(t)
        draw.text((x - small.getlength(label) / 2, TOP + ph + 8), label, fill="black", font=small)
    for t in yt:
        _, y = px(x0, t)
        draw.line([LEFT, y, LEFT + pw, y], fill=(232, 232, 232))
        draw.line([LEFT - 5, y, LEFT, y], fill="black")
        label = tick_label(t)
        draw.text((LEFT - 8 - small.getlength(label), y - 7), label, fill="black", font=small)
    draw.rectangle([LEFT, TOP, LEFT + pw, TOP + ph], outline="black")
    draw.text((LEFT + pw / 2 - 30, HEIGHT - 24), "samples", fill="black", font=font)
    draw.text((8, TOP - 24), y_label, fill="black", font=font)
    for k, (name, pts) in enumerate(curves.items()):
        colour = COLOURS[k % len(COLOURS)]
        line = [px(x, y) for x, y in sorted(pts)]
        if len(line) == 1:
            cx, cy = line[0]
            draw.ellipse([cx - 3, cy - 3, cx + 3, cy + 3], fill=colour)
        else:
            draw.line(line, fill=colour, width=2)
    # the legend, top left inside the axes
    lx, ly = LEFT + 12, TOP + 10
    box_w = 40 + int(max(small.getlength(n) for n in curves))
    draw.rectangle([lx - 6, ly - 6, lx + box_w, ly + 18 * len(curves)], fill="white", outline=(180, 180, 180))
    for k, name in enumerate(curves):
        colour = COLOURS[k % len(COLOURS)]
        y = ly + 18 * k + 6
        draw.line([lx, y, lx + 24, y], fill=colour, width=3)
        draw.text((lx + 30, y - 7), name, fill="black", font=small)
    out.parent.mkdir(parents=True, exist_ok=True)
    img.save(out)
    return img.size


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+", type=Path, help="run folders with metrics.jsonl (or metrics.jsonl files)")
    ap.add_argument("--out", type=Path, required=True, help="PNG to write")
    ap.add_argument("--y", default="episode_reward", help="the metrics.jsonl figure to plot (default episode_reward)")
    ap.add_argument("--title", default="", help="the figure's title")
    ap.add_argument("--smooth", type=int, default=1, help="moving average over this many iterations (default 1: none)")
    ap.add_argument("--label", action="append", default=[], help="the legend's name of each run, in order (default: the folder's)")
    args = ap.parse_args(argv)
    if args.label and len(args.label) != len(args.runs):
        ap.error(f"give one --label per run ({len(args.runs)} runs, {len(args.label)} labels)")
    curves = {}
    for k, run in enumerate(args.runs):
        name = args.label[k] if args.label else (run if run.is_dir() else run.parent).name
        if name in curves:
            name = str(run)
        curves[name] = smooth(read_curve(run, args.y), args.smooth)
    size = plot_curves(curves, args.out, args.y.replace("_", " "), args.title or f"{args.y.replace('_', ' ')} against samples")
    print(f"wrote {args.out} ({size[0]} x {size[1]}; " + ", ".join(f"{k}: {len(v)} points" for k, v in curves.items()) + ")")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
