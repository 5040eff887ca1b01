"""The clips a DAgger stage distils on: those its teacher can track.

DAgger's labels are only as good as the teacher: on a clip that the frozen tracker cannot track
from the first frame, its labels lead off the clip and the episode ends within a second. A
distillation stage (text-to-motion, VR tracking, in-betweening) may therefore train on the clips
that a tracking evaluation of the teacher marks successful (``hetskills eval tracking --split
train --json FILE``): ``data.teacher_tracked: FILE``. The evaluation stays on every clip.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

from hetskills_runtime.motion.library import Manifest, MotionLibrary

from .tracking import DataConfig


@dataclass
class DistilledData(DataConfig):
    """The tracking stage's data (library, split, excluded content) and the teacher's evaluation to
    keep the clips it tracks (empty: every clip)."""

    teacher_tracked: str = ""


def tracked_clip_ids(ids: list[str], results: str | Path) -> list[str]:
    """The clips of ``ids`` that a tracking evaluation's JSON (``hetskills eval tracking --json``) marks successful."""
    try:
        rows = json.loads(Path(results).read_text())["clips"]
        success = {row["clip_id"]: bool(row["success"]) for row in rows}
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise ValueError(f"data.teacher_tracked: {results} is not a readable tracking evaluation (`hetskills eval tracking --json`): {exc}") from exc
    missing = [i for i in ids if i not in success]
    if missing:
        raise ValueError(f"data.teacher_tracked: {results} has no result for {len(missing)} of the {len(ids)} clips (e.g. {missing[0]}); "
                         "evaluate the teacher on this library's split again")
    kept = [i for i in ids if success[i]]
    if not kept:
        raise ValueError(f"data.teacher_tracked: the teacher tracked none of the {len(ids)} clips in {results}")
    return kept


def distilled_library(data: DistilledData, contact_window: int) -> MotionLibrary:
    """The split's clips less the excluded content, less (with ``teacher_tracked``) those the teacher does not track."""
    from hetskills_runtime.motion.build import default_library_dir

    folder = Path(data.library or default_library_dir())
    if not data.teacher_tracked:
        return MotionLibrary(folder, split=data.split, contact_window=contact_window, exclude_content=data.exclude_content)
    excluded = set(data.exclude_content)
    ids = [e.id for e in Manifest.read(folder).clips if e.split == data.split and e.tags.get("content") not in excluded]
    if not ids:
        raise ValueError(f"{folder}: no {data.split} clips outside content {sorted(excluded)}")
    return MotionLibrary(folder, clip_ids=tracked_clip_ids(ids, data.teacher_tracked), contact_window=contact_window)
