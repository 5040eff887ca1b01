"""A contact sheet: evenly spaced frames of an MP4 in one PNG grid, each labelled with its time.

    python scripts/contact_sheet.py out/broad/clip.mp4 docs/media/clip.png [--frames 8] [--columns 4] [--width 320]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import imageio.v3 as iio
from PIL import Image, ImageDraw


def contact_sheet(video: str, out: str, frames: int = 8, columns: int = 4, width: int = 320) -> None:
    all_frames = iio.imread(video, plugin="FFMPEG")  # (T, H, W, 3); the clips are seconds long
    fps = float(iio.immeta(video, plugin="FFMPEG").get("fps", 30.0))
    total = len(all_frames)
    if total < 1:
        raise ValueError(f"{video}: no frames")
    picks = [round(i * (total - 1) / max(frames - 1, 1)) for i in range(frames)]
    tiles = []
    for index in picks:
        image = Image.fromarray(all_frames[index])
        image = image.resize((width, round(image.height * width / image.width)))
        ImageDraw.Draw(image).text((6, 6), f"{index / fps:.1f} s", fill=(255, 255, 255))
        tiles.append(image)
    rows = -(-len(tiles) // columns)
    sheet = Image.new("RGB", (columns * width, rows * tiles[0].height), "black")
    for k, tile in enumerate(tiles):
        sheet.paste(tile, ((k % columns) * width, (k // columns) * tile.height))
    Path(out).parent.mkdir(parents=True, exist_ok=True)
    sheet.save(out)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("video")
    parser.add_argument("out")
    parser.add_argument("--frames", type=int, default=8)
    parser.add_argument("--columns", type=int, default=4)
    parser.add_argument("--width", type=int, default=320)
    args = parser.parse_args()
    contact_sheet(args.video, args.out, args.frames, args.columns, args.width)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
