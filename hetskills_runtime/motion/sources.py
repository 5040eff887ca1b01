"""Finding source motion files under a data root and describing each as a library clip.

Known layouts (see ``shared/data/README.md``): ``bandai-namco-1/``, ``bandai-namco-2-subset/``
(BVH + a label JSON beside each file), ``deepmimic/`` (``motions/*.txt`` +
``characters/humanoid3d.txt``), ``cmu-sample/`` (CMU BVH), ``lafan1/`` (LAFAN1 BVH takes,
subject 5 is test), ``samp-unihsi/clips/`` (poselib ``SkeletonMotion`` npy on the AMP humanoid:
sit, lie-down and reaching clips; a fixed 10% of each kind is test). Long takes of the last two
are cut into overlapping segments at build time (:attr:`SourceFile.segment_seconds`). Any other
``*.bvh`` under the root is imported with the joint-map preset its joint names match, any other
``*.npz`` as AMASS.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field
from pathlib import Path

from .captions import make_captions

BANDAI_1 = "bandai-namco-1"
BANDAI_2 = "bandai-namco-2-subset"
DEEPMIMIC = "deepmimic"
CMU = "cmu-sample"
LAFAN1 = "lafan1"
SAMP_UNIHSI = "samp-unihsi"
LAFAN1_TEST_SUBJECT = "subject5"  # the dataset's own test subject
SAMP_TEST_FRACTION = 0.1
SEGMENT_SECONDS = 9.0  # long takes become segments of at most this length (9 s: every one also fits the 2-9 s text-to-motion set) ...
SEGMENT_OVERLAP = 1.0  # ... overlapping by this much
DEEPMIMIC_TEST = ("jog", "dance_b", "getup_faceup")
BANDAI_1_TEST_FRACTION = 0.1


@dataclass
class SourceFile:
    path: Path
    dataset: str
    kind: str  # "bvh" | "deepmimic" | "amass" | "samp" | "humanml3d" | "poselib"
    clip_id: str
    preset: str | None = None
    unit_scale: float = 0.01
    tags: dict[str, str] = field(default_factory=dict)
    captions: list[str] = field(default_factory=list)
    split: str = "train"
    character: Path | None = None  # DeepMimic character file
    humanml3d: tuple | None = None  # (IndexRow, output name, mirror?, HumanML3D root, AMASS root) of one cut
    caption_spans: list[list[float]] = field(default_factory=list)  # seconds, per caption (HumanML3D)
    joint_map: Path | None = None  # YAML joint map for a BVH that matches no preset
    up: str | None = None  # a BVH's up axis, "y" or "z" (None: its joint map's ``up:``, else Y)
    segment_seconds: float | None = None  # cut the imported clip into segments of at most this length
    segment_overlap: float = SEGMENT_OVERLAP
    fit_scene: str | None = None  # "chair" (a sitting clip) or "couch" (lying down): fit what it rests on (motion/scene_fit.py)


def file_digest(path: Path) -> str:
    return hashlib.sha1(path.read_bytes()).hexdigest()


def _labels(folder: Path) -> tuple[list[str], list[str]]:
    def read(name: str) -> list[str]:
        lines = (folder / "cfg" / name).read_text().split()
        return [line.split("_", 1)[1] for line in lines]

    return read("content_label.txt"), read("style_label.txt")


def _bandai(root: Path, folder_name: str, prefix: str) -> list[SourceFile]:
    folder = root / folder_name
    contents, styles = _labels(folder)
    out = []
    for bvh in sorted((folder / "data").glob("*.bvh")):
        # dataset-1_walk-back_tired_001 -> content, style, take; the label JSON wins.
        parts = bvh.stem.split("_")
        if len(parts) != 4:
            continue  # not a dataset file name; picked up by the generic BVH pass
        _, content, style, take = parts
        label_file = bvh.with_suffix(".json")
        if label_file.is_file():
            try:
                label = json.loads(label_file.read_text())
                content, style = contents[label["content"]], styles[label["style"]]
            except (OSError, ValueError, KeyError, IndexError):
                pass  # fall back to the file name's labels
        clip_id = f"{prefix}_{content}_{style}_{take}"
        out.append(
            SourceFile(
                bvh, folder_name, "bvh", clip_id, "bandai_namco", 0.01,
                {"content": content, "style": style, "take": take},
                make_captions(clip_id, content, style),
            )
        )
    return out


def _deepmimic(root: Path) -> list[SourceFile]:
    folder = root / DEEPMIMIC
    character = folder / "characters" / "humanoid3d.txt"
    out = []
    for txt in sorted((folder / "motions").glob("*.txt")):
        content = txt.stem.removeprefix("humanoid3d_")
        clip_id = f"dm_{content}"
        out.append(
            SourceFile(
                txt, DEEPMIMIC, "deepmimic", clip_id, "deepmimic", 1.0, {"content": content},
                make_captions(clip_id, content), "test" if content in DEEPMIMIC_TEST else "train", character,
            )
        )
    return out


def _cmu(root: Path) -> list[SourceFile]:
    out = []
    for bvh in sorted((root / CMU).glob("*.bvh")):
        content = bvh.stem
        clip_id = f"cmu_{content}"
        captions = make_captions(clip_id, content) if content in _known_contents() else [f"a person does {content.replace('_', ' ')}"]
        # CMU BVH units: the skeleton is scaled to SMPL size anyway; 0.0564 m/unit is the usual factor.
        out.append(SourceFile(bvh, CMU, "bvh", clip_id, "cmu", 0.0564, {"content": content}, captions))
    return out


def _lafan1(root: Path) -> list[SourceFile]:
    out = []
    for bvh in sorted((root / LAFAN1).glob("*.bvh")):
        theme, _, subject = bvh.stem.rpartition("_")
        content = theme.rstrip("0123456789")  # dance1 -> dance, fallAndGetUp2 -> fallAndGetUp
        out.append(
            SourceFile(
                bvh, LAFAN1, "bvh", f"lafan_{bvh.stem}", "lafan1", 0.01,
                {"content": content, "theme": theme, "subject": subject},
                split="test" if subject == LAFAN1_TEST_SUBJECT else "train",
                segment_seconds=SEGMENT_SECONDS,
            )
        )
    return out


def samp_content(stem: str) -> tuple[str, str]:
    """(content, short name) of a samp-unihsi clip file stem: sit, lie_down or reach."""
    if stem.endswith("_reaching"):
        short = stem.split("_001_")[0]  # s2_mediaroom2_desk_2_mediaroom2_0_001_reaching_001_reaching -> s2_mediaroom2_desk_2_mediaroom2_0
        return "reach", f"reach_{short}"
    if stem.startswith("lie_down"):
        return "lie_down", stem
    return "sit", stem


def _samp_unihsi(root: Path) -> list[SourceFile]:
    out = []
    for npy in sorted((root / SAMP_UNIHSI / "clips").glob("*.npy")):
        content, short = samp_content(npy.stem)
        tags = {"content": content}
        if content == "sit":
            tags["object"] = "armchair" if npy.stem.startswith("armchair") else "chair"
        out.append(
            SourceFile(
                npy, SAMP_UNIHSI, "poselib", f"samp_{short}", "amp_humanoid", 1.0, tags,
                segment_seconds=SEGMENT_SECONDS, fit_scene={"sit": "chair", "lie_down": "couch"}.get(content),
            )
        )
    # A fixed 10% of each kind: the clips with the smallest sha1(clip id).
    for content in sorted({f.tags["content"] for f in out}):
        pool = sorted((f for f in out if f.tags["content"] == content), key=lambda f: hashlib.sha1(f.clip_id.encode()).hexdigest())
        for f in pool[: max(1, round(SAMP_TEST_FRACTION * len(pool)))]:
            f.split = "test"
    return out


def _known_contents() -> set[str]:
    from .captions import CONTENT_PHRASES

    return set(CONTENT_PHRASES)


def _generic(root: Path, known: set[Path]) -> list[SourceFile]:
    out = []
    for path in sorted(root.rglob("*")):
        if path in known or not path.is_file() or any(p.name.startswith(".") for p in path.parents):
            continue
        if path.suffix.lower() == ".bvh":
            kind = "bvh"
        elif path.suffix.lower() == ".npz" and path.parent.name != "smpl-skeleton":
            kind = "amass"
        else:
            continue
        name = path.relative_to(root).with_suffix("").as_posix().replace("/", "_").replace(" ", "_")
        out.append(SourceFile(path, "other", kind, f"src_{name}", None, 0.01, {"content": path.stem}))
    return out


def assign_bandai_1_test(files: list[SourceFile]) -> None:
    """A fixed 10% of dataset 1: the clips with the smallest sha1(clip id)."""
    pool = sorted((f for f in files if f.dataset == BANDAI_1), key=lambda f: hashlib.sha1(f.clip_id.encode()).hexdigest())
    for f in pool[: round(BANDAI_1_TEST_FRACTION * len(pool))]:
        f.split = "test"


def discover(root: str | Path) -> list[SourceFile]:
    """Every importable source file under ``root``, with ids, captions and the fixed split."""
    root = Path(root)
    if not root.is_dir():
        raise FileNotFoundError(f"{root}: source data folder not found")
    files: list[SourceFile] = []
    if (root / BANDAI_1 / "data").is_dir():
        files += _bandai(root, BANDAI_1, "bn1")
    if (root / BANDAI_2 / "data").is_dir():
        part = _bandai(root, BANDAI_2, "bn2")
        for f in part:
            f.split = "test" if f.tags["take"] == "005" else "train"
        files += part
    if (root / DEEPMIMIC / "motions").is_dir():
        files += _deepmimic(root)
    if (root / CMU).is_dir():
        files += _cmu(root)
    assign_bandai_1_test(files)
    if (root / LAFAN1).is_dir():
        files += _lafan1(root)
    if (root / SAMP_UNIHSI / "clips").is_dir():
        files += _samp_unihsi(root)
    files += _generic(root, {f.path for f in files} | {f.character for f in files if f.character})
    return files


def user_sources(amass: Path | None = None, samp: Path | None = None, humanml3d: Path | None = None) -> list[SourceFile]:
    """AMASS npz files, SAMP pkl files and HumanML3D cuts from folders the user gives.

    With ``humanml3d``, ``amass`` is the AMASS root its ``index.csv`` paths point into and
    only the HumanML3D cuts are imported (with their captions), not whole AMASS files.
    """
    files: list[SourceFile] = []
    if humanml3d is not None:
        if amass is None:
            raise ValueError("--humanml3d needs --amass: the AMASS folder its index.csv refers to")
        from .importers.humanml3d import _jobs, amass_file, read_index

        for row, name, mirror in _jobs(read_index(Path(humanml3d)), include_mirrored=False):
            path = amass_file(row.source_path, Path(amass))
            files.append(SourceFile(path, "humanml3d", "humanml3d", f"hml_{name}", tags={"content": "humanml3d"}, humanml3d=(row, name, mirror, Path(humanml3d), Path(amass))))
    elif amass is not None:
        for path in sorted(Path(amass).rglob("*.npz")):
            if path.name.endswith("shape.npz"):
                continue
            name = path.relative_to(amass).with_suffix("").as_posix().replace("/", "_")
            files.append(SourceFile(path, "amass", "amass", f"amass_{name}", tags={"content": path.stem}, captions=[]))
    if samp is not None:
        for path in sorted(Path(samp).rglob("*.pkl")):
            files.append(SourceFile(path, "samp", "samp", f"samp_{path.stem}", tags={"content": path.stem}, captions=[]))
    return files
