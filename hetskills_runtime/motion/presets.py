"""Named joint maps (SMPL body -> source joint) and per-format source conventions."""

from __future__ import annotations

from pathlib import Path

import yaml

from .retarget import JointMap, JointMapError

BANDAI_NAMCO = JointMap(
    "bandai_namco",
    {
        "Pelvis": "Hips",
        "L_Hip": "UpperLeg_L", "L_Knee": "LowerLeg_L", "L_Ankle": "Foot_L", "L_Toe": "Toes_L",
        "R_Hip": "UpperLeg_R", "R_Knee": "LowerLeg_R", "R_Ankle": "Foot_R", "R_Toe": "Toes_R",
        "Torso": "Spine", "Chest": "Chest", "Neck": "Neck", "Head": "Head",
        "L_Thorax": "Shoulder_L", "L_Shoulder": "UpperArm_L", "L_Elbow": "LowerArm_L", "L_Wrist": "Hand_L",
        "R_Thorax": "Shoulder_R", "R_Shoulder": "UpperArm_R", "R_Elbow": "LowerArm_R", "R_Wrist": "Hand_R",
    },
)

CMU = JointMap(
    "cmu",
    {
        "Pelvis": "Hips",
        "L_Hip": "LeftHip", "L_Knee": "LeftKnee", "L_Ankle": "LeftAnkle", "L_Toe": "LeftToe",
        "R_Hip": "RightHip", "R_Knee": "RightKnee", "R_Ankle": "RightAnkle", "R_Toe": "RightToe",
        "Torso": "lowerback", "Spine": "Chest", "Chest": "Chest2", "Neck": "Neck", "Head": "Head",
        "L_Thorax": "LeftCollar", "L_Shoulder": "LeftShoulder", "L_Elbow": "LeftElbow", "L_Wrist": "LeftWrist", "L_Hand": "lhand",
        "R_Thorax": "RightCollar", "R_Shoulder": "RightShoulder", "R_Elbow": "RightElbow", "R_Wrist": "RightWrist", "R_Hand": "rhand",
    },
)

DEEPMIMIC = JointMap(
    "deepmimic",
    {
        "Pelvis": "root",
        "L_Hip": "left_hip", "L_Knee": "left_knee", "L_Ankle": "left_ankle", "L_Toe": "left_toe",
        "R_Hip": "right_hip", "R_Knee": "right_knee", "R_Ankle": "right_ankle", "R_Toe": "right_toe",
        "Spine": "chest", "Neck": "neck", "Head": "head",
        "L_Shoulder": "left_shoulder", "L_Elbow": "left_elbow", "L_Wrist": "left_wrist",
        "R_Shoulder": "right_shoulder", "R_Elbow": "right_elbow", "R_Wrist": "right_wrist",
    },
)

# LAFAN1 (Ubisoft La Forge): Hips, Spine/Spine1/Spine2, Neck, Head, <Side>Shoulder/Arm/ForeArm/Hand,
# <Side>UpLeg/Leg/Foot/Toe. Its three spine joints stand for SMPL's Torso, Spine and Chest.
LAFAN1 = JointMap(
    "lafan1",
    {
        "Pelvis": "Hips",
        "L_Hip": "LeftUpLeg", "L_Knee": "LeftLeg", "L_Ankle": "LeftFoot", "L_Toe": "LeftToe",
        "R_Hip": "RightUpLeg", "R_Knee": "RightLeg", "R_Ankle": "RightFoot", "R_Toe": "RightToe",
        "Torso": "Spine", "Spine": "Spine1", "Chest": "Spine2", "Neck": "Neck", "Head": "Head",
        "L_Thorax": "LeftShoulder", "L_Shoulder": "LeftArm", "L_Elbow": "LeftForeArm", "L_Wrist": "LeftHand",
        "R_Thorax": "RightShoulder", "R_Shoulder": "RightArm", "R_Elbow": "RightForeArm", "R_Wrist": "RightHand",
    },
)

# The 15-body AMP / DeepMimic humanoid of poselib files (ASE, AMP, CALM, UniHSI, ProtoMotions).
# It has no toes and no head end: the poselib importer adds virtual ``<side>_toe`` and
# ``head_top`` joints (see importers/poselib.py), as the DeepMimic importer does.
AMP_HUMANOID = JointMap(
    "amp_humanoid",
    {
        "Pelvis": "pelvis",
        "L_Hip": "left_thigh", "L_Knee": "left_shin", "L_Ankle": "left_foot", "L_Toe": "left_toe",
        "R_Hip": "right_thigh", "R_Knee": "right_shin", "R_Ankle": "right_foot", "R_Toe": "right_toe",
        "Spine": "torso", "Neck": "head", "Head": "head_top",
        "L_Shoulder": "left_upper_arm", "L_Elbow": "left_lower_arm", "L_Wrist": "left_hand",
        "R_Shoulder": "right_upper_arm", "R_Elbow": "right_lower_arm", "R_Wrist": "right_hand",
    },
)

PRESETS: dict[str, JointMap] = {m.name: m for m in (BANDAI_NAMCO, CMU, DEEPMIMIC, LAFAN1, AMP_HUMANOID)}


def preset(name: str) -> JointMap:
    try:
        return PRESETS[name]
    except KeyError:
        raise JointMapError(f"unknown joint-map preset '{name}'; presets: {', '.join(PRESETS)}") from None


def detect_preset(joint_names: list[str]) -> JointMap | None:
    """The preset all of whose source joints the skeleton has, if exactly one fits."""
    names = set(joint_names)
    fits = [m for m in PRESETS.values() if set(m.pairs.values()) <= names]
    return fits[0] if len(fits) == 1 else None


UP_AXES = ("y", "z")


def load_joint_map(path: str | Path) -> JointMap:
    """A YAML mapping ``{SMPL body: source joint}``, plus an optional ``up: y`` or ``up: z``: the
    up axis of the BVH files it maps (default Y)."""
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise JointMapError(f"{path}: cannot read joint map ({exc})") from exc
    if not isinstance(data, dict) or not all(isinstance(k, str) and isinstance(v, str) for k, v in data.items()):
        raise JointMapError(f"{path}: a joint map is a YAML mapping of SMPL body names to source joint names (and an optional 'up: y' or 'up: z')")
    pairs = dict(data)
    up = pairs.pop("up", None)
    if up is not None and up.lower() not in UP_AXES:
        raise JointMapError(f"{path}: 'up: {up}' must be 'y' or 'z' (the source's up axis)")
    return JointMap(path.stem, pairs, up=None if up is None else up.lower())
