"""Agreement of the motion captioner (hetskills_runtime/motion/captioner.py) with labelled clips.

    .venv/bin/python scripts/check_captioner.py [LIBRARY] [--show N] [--misses]

Reads a built library (default .cache/library; nothing is written) and checks the captioner's
decisions against the labels of the clips that have them:

- Bandai Namco 1 and 2 (``tags.content``): the direction of the longest travelling move against
  walk (forward), walk-back (backward), walk-left / walk-right (to that side: sideways or
  diagonally forward); run and dash (a run, forward); walk-turn-left/right (the largest turn named,
  to that side); raise-up-*-hands (hands raised; and which); and, as false alarms, the share of the
  other clips where a hand raise, a turn or a jump is named.
- DeepMimic: crawl (on the ground, moving), jump (a jump), getup_facedown / getup_faceup (gets up).

``--show N`` prints the captions of N clips of each LAFAN1 theme and SAMP kind; ``--misses``
the clips that disagree.
"""

from __future__ import annotations

import argparse
import sys
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from hetskills_runtime.motion.captioner import GROUNDED, Analysis, analyse, caption_analysis
from hetskills_runtime.motion.clip import MotionClip
from hetskills_runtime.motion.library import ClipEntry, Manifest

BANDAI = ("bandai-namco-1", "bandai-namco-2-subset")
Check = Callable[[Analysis], tuple[bool, str]]  # (agrees, what the captioner said)


def _direction(a: Analysis) -> str:
    move = a.locomotion()
    return f"{move.gait} {move.direction}" if move else "no travel"


def direction_is(*sectors: str) -> Check:
    def check(a: Analysis) -> tuple[bool, str]:
        move = a.locomotion()
        return bool(move and move.direction in sectors), _direction(a)

    return check


def runs_forward(a: Analysis) -> tuple[bool, str]:
    move = a.locomotion()
    return bool(move and move.gait == "run" and move.direction == "forward"), _direction(a)


def turns(side: str) -> Check:
    def check(a: Analysis) -> tuple[bool, str]:
        turn = a.main_turn()
        said = f"turn {turn.degrees:+.0f}" if turn else "no turn"
        return bool(turn and turn.side == side), said

    return check


def raises(side: str | None) -> Check:
    """Hands raised at all (side None), or this side ("both": both at once)."""

    def check(a: Analysis) -> tuple[bool, str]:
        said = a.raised_hands()
        ok = bool(said) if side is None else said == {side}
        return ok, ",".join(sorted(said)) or "none"

    return check


def on_the_ground_moving(a: Analysis) -> tuple[bool, str]:
    ground = a.seconds_in(*GROUNDED)
    moving = any(m.gait == "move" for m in a.of("move") if m.posture in GROUNDED)
    return ground >= 0.5 * a.duration and moving, f"{ground:.1f}/{a.duration:.1f} s on the ground, {'moving' if moving else 'still'}"


def has(kind: str) -> Check:
    def check(a: Analysis) -> tuple[bool, str]:
        found = a.of(kind)
        return bool(found), f"{len(found)} {kind}"

    return check


def never(kind: str) -> Check:
    """A false-alarm check: agrees when the captioner names no ``kind``."""

    def check(a: Analysis) -> tuple[bool, str]:
        found = a.of(kind)
        return not found, f"{len(found)} {kind}"

    return check


def no_named_turn(a: Analysis) -> tuple[bool, str]:
    turn = a.main_turn()
    return turn is None, f"turn {turn.degrees:+.0f}" if turn else "no turn"


@dataclass
class Row:
    name: str
    target: str
    select: Callable[[ClipEntry], bool]
    check: Check
    results: list[tuple[str, bool, str]] = field(default_factory=list)

    @property
    def agreement(self) -> float:
        return sum(ok for _, ok, _ in self.results) / max(1, len(self.results))


def _bandai(*contents: str) -> Callable[[ClipEntry], bool]:
    return lambda e: e.dataset in BANDAI and e.tags.get("content") in contents


def _bandai_other(*excluded_prefixes: str) -> Callable[[ClipEntry], bool]:
    return lambda e: e.dataset in BANDAI and not e.tags.get("content", "").startswith(excluded_prefixes)


def _deepmimic(*contents: str) -> Callable[[ClipEntry], bool]:
    return lambda e: e.dataset == "deepmimic" and e.tags.get("content") in contents


ARM_GESTURES = ("raise-up", "wave", "bye", "byebye", "guide", "call", "respond", "dance", "slash", "punch", "bow")


def rows() -> list[Row]:
    return [
        Row("walk -> forward", ">= 95% (direction, together)", _bandai("walk"), direction_is("forward")),
        Row("walk-back -> backward", "", _bandai("walk-back"), direction_is("backward")),
        Row("walk-left -> left", "", _bandai("walk-left"), direction_is("left", "forward-left")),
        Row("walk-right -> right", "", _bandai("walk-right"), direction_is("right", "forward-right")),
        Row("run, dash -> runs forward", "report", _bandai("run", "dash"), runs_forward),
        Row("walk-turn-left -> turns left", "report", _bandai("walk-turn-left"), turns("left")),
        Row("walk-turn-right -> turns right", "report", _bandai("walk-turn-right"), turns("right")),
        Row("raise-up-*-hands -> hands raised", "report", _bandai("raise-up-both-hands", "raise-up-left-hand", "raise-up-right-hand"), raises(None)),
        Row("raise-up-both-hands -> both", "report", _bandai("raise-up-both-hands"), raises("both")),
        Row("raise-up-left-hand -> left", "report", _bandai("raise-up-left-hand"), raises("left")),
        Row("raise-up-right-hand -> right", "report", _bandai("raise-up-right-hand"), raises("right")),
        Row("other Bandai, no arm gesture -> no raise", "false alarms", _bandai_other(*ARM_GESTURES), never("raise")),
        Row("Bandai walk/run/dash/back/left/right -> no turn", "false alarms", _bandai("walk", "run", "dash", "walk-back", "walk-left", "walk-right"), no_named_turn),
        Row("Bandai (all) -> no jump", "false alarms", lambda e: e.dataset in BANDAI, never("jump")),
        Row("DeepMimic crawl -> on the ground, moving", "report", _deepmimic("crawl"), on_the_ground_moving),
        Row("DeepMimic jump -> jumps", "report", _deepmimic("jump"), has("jump")),
        Row("DeepMimic getup_* -> gets up", "report", _deepmimic("getup_facedown", "getup_faceup"), has("getup")),
    ]


DIRECTION_ROWS = 4  # the first rows: the >= 95% target is on their clips together


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("library", nargs="?", default=".cache/library", type=Path)
    parser.add_argument("--show", type=int, default=0, help="print the captions of N clips per LAFAN1 theme / SAMP kind")
    parser.add_argument("--misses", action="store_true", help="list the clips that disagree")
    args = parser.parse_args(argv)
    manifest = Manifest.read(args.library)
    table = rows()
    analyses: dict[str, Analysis] = {}

    def analysis(e: ClipEntry) -> Analysis:
        if e.id not in analyses:
            analyses[e.id] = analyse(MotionClip.load(args.library / e.file))
        return analyses[e.id]

    for e in manifest.clips:
        for row in table:
            if row.select(e):
                ok, said = row.check(analysis(e))
                row.results.append((e.id, ok, said))
    width = max(len(r.name) for r in table)
    print(f"{'check':{width}}  clips  agree  target")
    for k, row in enumerate(table):
        agree = sum(ok for _, ok, _ in row.results)
        print(f"{row.name:{width}}  {len(row.results):5d}  {100 * row.agreement:5.1f}%  {row.target} ({agree}/{len(row.results)})")
        if k == DIRECTION_ROWS - 1:
            together = [ok for r in table[:DIRECTION_ROWS] for _, ok, _ in r.results]
            print(f"{'  walk / back / left / right together':{width}}  {len(together):5d}  {100 * sum(together) / max(1, len(together)):5.1f}%  >= 95%")
    if args.misses:
        print("\ndisagreements:")
        for row in table:
            for clip_id, ok, said in row.results:
                if not ok:
                    print(f"  {row.name}: {clip_id}: {said}")
    if args.show:
        by_kind: dict[str, list[ClipEntry]] = defaultdict(list)
        for e in manifest.clips:
            if e.dataset in ("lafan1", "samp-unihsi"):
                by_kind[f"{e.dataset}/{e.tags.get('content', '?')}"].append(e)
        print("\ncaptions from motion:")
        for kind, entries in sorted(by_kind.items()):
            step = max(1, len(entries) // args.show)
            for e in entries[::step][: args.show]:
                print(f"  [{kind}] {e.id}: {' | '.join(caption_analysis(analysis(e), e.id))}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
