"""A small synthetic humanoid BVH on the SMPL skeleton's proportions, written Y up or Z up."""

from __future__ import annotations

import numpy as np

from hetskills_runtime.character.skeleton import BODY_NAMES, smpl_skeleton
from hetskills_runtime.motion.presets import LAFAN1

# LAFAN1 joint names (so the preset is detected), SMPL names for the two unmapped hand ends.
NAMES = {body: LAFAN1.pairs.get(body, body) for body in BODY_NAMES}


def _axes(v: np.ndarray, up: str) -> np.ndarray:
    """A project (Z up) vector in the file's axes: Y up files store (y, z, x), Z up files (x, y, z)."""
    return np.array([v[1], v[2], v[0]]) if up == "y" else np.asarray(v)


def humanoid_bvh(up: str = "y", prefix: str = "", frames: int = 12, fps: float = 30.0) -> str:
    """A T-pose walking forward at 0.3 m/s, centimetres; joint names ``prefix + NAMES[body]``."""
    skel = smpl_skeleton()
    children = {i: [j for j, p in enumerate(skel.parents) if p == i] for i in range(len(BODY_NAMES))}
    lines = ["HIERARCHY"]

    def joint(i: int, depth: int) -> None:
        pad = "  " * depth
        kind = "ROOT" if skel.parents[i] < 0 else "JOINT"
        offset = np.zeros(3) if kind == "ROOT" else _axes(skel.offsets[i], up) * 100
        channels = "6 Xposition Yposition Zposition Zrotation Yrotation Xrotation" if kind == "ROOT" else "3 Zrotation Yrotation Xrotation"
        lines.extend([f"{pad}{kind} {prefix}{NAMES[BODY_NAMES[i]]}", f"{pad}{{", f"{pad}  OFFSET {' '.join(f'{x:.4f}' for x in offset)}",
                      f"{pad}  CHANNELS {channels}"])
        for c in children[i]:
            joint(c, depth + 1)
        if not children[i]:
            end = _axes(skel.offsets[i] * 0.5, up) * 100
            lines.extend([f"{pad}  End Site", f"{pad}  {{", f"{pad}    OFFSET {' '.join(f'{x:.4f}' for x in end)}", f"{pad}  }}"])
        lines.append(f"{pad}}}")

    joint(0, 0)
    lines += ["MOTION", f"Frames: {frames}", f"Frame Time: {1.0 / fps:.6f}"]
    rest = len(BODY_NAMES) * 3
    for t in range(frames):
        root = _axes(np.array([0.3 * t / fps, 0.0, 0.93]), up) * 100
        lines.append(" ".join(f"{x:.4f}" for x in root) + " 0" * rest)
    return "\n".join(lines) + "\n"
