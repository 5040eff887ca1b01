"""Generates the SMPL humanoid MJCF from the skeleton.

Each body has its rest offset as ``pos`` and an identity frame; every non-root body
carries three hinges about its local x, y and z axes (in that order) and three position
actuators with the PD gains of :func:`~.skeleton.pd_gains`. Geoms are capsules along the
bones plus boxes for the feet, sized here (not from the SMPL mesh); the soles of the foot
and toe boxes lie in one plane so a standing foot makes flat contact.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from xml.sax.saxutils import quoteattr

import numpy as np

from .skeleton import BODY_NAMES, Skeleton, pd_gains, smpl_skeleton

# Capsule radii per body (metres), chosen for a ~70 kg adult at density 1000 kg/m^3.
_RADIUS = {
    "Hip": 0.072, "Knee": 0.052, "Torso": 0.098, "Spine": 0.098, "Neck": 0.048,
    "Thorax": 0.05, "Shoulder": 0.046, "Elbow": 0.04, "Wrist": 0.032,
}
FOOT_HALF_WIDTH = 0.045
SOLE_BELOW_TOE = 0.025  # the sole plane lies this far below the toe joint in the rest pose
HEEL_BEHIND_ANKLE = 0.06


@dataclass(frozen=True)
class HumanoidSpec:
    """Options of the generated model; the defaults are the project's humanoid."""

    density: float = 1000.0
    timestep: float = 1.0 / 120.0
    joint_range_deg: float = 180.0
    armature: float = 0.02
    friction: tuple[float, float, float] = (1.0, 0.005, 0.0001)
    self_collision: bool = True
    extra_worldbody: list[str] = field(default_factory=list)


def _fmt(v) -> str:
    return " ".join(f"{float(x):.6g}" for x in np.atleast_1d(v))


def _capsule(name: str, a: np.ndarray, b: np.ndarray, radius: float) -> str:
    return f'<geom name="{name}" type="capsule" fromto="{_fmt(a)} {_fmt(b)}" size="{radius:.4g}"/>'


def _box(name: str, lo: np.ndarray, hi: np.ndarray) -> str:
    centre, half = (lo + hi) / 2.0, (hi - lo) / 2.0
    return f'<geom name="{name}" type="box" pos="{_fmt(centre)}" size="{_fmt(half)}"/>'


FOOT_BOX_BODIES = ("L_Ankle", "L_Toe", "R_Ankle", "R_Toe")


def sole_height(skel: Skeleton) -> float:
    """World height of the sole plane in the rest pose, relative to the SMPL origin."""
    rest = skel.rest_positions()
    toe_ids = [i for i, n in enumerate(skel.names) if n.endswith("Toe")]
    return float(min(rest[toe_ids, 2])) - SOLE_BELOW_TOE


def foot_box_bounds(skel: Skeleton) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """(lo, hi) corners of the foot and toe boxes in their body frames."""
    rest = skel.rest_positions()
    sole_z = sole_height(skel)
    out = {}
    for name in FOOT_BOX_BODIES:
        i = skel.names.index(name)
        if name.endswith("Ankle"):
            toe = skel.offsets[skel.children(i)[0]]
            lo = np.array([-HEEL_BEHIND_ANKLE, -FOOT_HALF_WIDTH + toe[1] / 2, sole_z - rest[i, 2]])
            hi = np.array([toe[0], FOOT_HALF_WIDTH + toe[1] / 2, lo[2] + 0.075])
        else:
            lo = np.array([0.0, -FOOT_HALF_WIDTH, sole_z - rest[i, 2]])
            hi = np.array([0.055, FOOT_HALF_WIDTH, lo[2] + 0.045])
        out[name] = (lo, hi)
    return out


def _body_geoms(skel: Skeleton, i: int, sole_z: float, rest: np.ndarray) -> list[str]:
    """Geoms of body ``i`` in its own frame (identity-aligned with the world at rest)."""
    name = skel.names[i]
    kids = skel.children(i)
    geoms: list[str] = []
    g = f"{name}_geom"
    if name == "Pelvis":
        lh, rh = skel.offsets[BODY_NAMES.index("L_Hip")], skel.offsets[BODY_NAMES.index("R_Hip")]
        geoms.append(_capsule(g, lh * np.array([0.6, 0.6, 0.3]), rh * np.array([0.6, 0.6, 0.3]), 0.1))
    elif name in FOOT_BOX_BODIES:
        lo, hi = foot_box_bounds(skel)[name]
        geoms.append(_box(g, lo, hi))
    elif name == "Chest":
        lt, rt = skel.offsets[BODY_NAMES.index("L_Thorax")], skel.offsets[BODY_NAMES.index("R_Thorax")]
        geoms.append(_capsule(g, np.array([-0.01, lt[1] * 0.8, 0.06]), np.array([-0.01, rt[1] * 0.8, 0.06]), 0.11))
    elif name == "Head":
        geoms.append(f'<geom name="{g}" type="sphere" pos="0.02 0 0.09" size="0.1"/>')
    elif name.endswith("Hand"):
        side = 1.0 if name.startswith("L") else -1.0
        geoms.append(_box(g, np.array([-0.04, min(0, side * 0.09), -0.015]), np.array([0.04, max(0, side * 0.09), 0.015])))
    else:
        radius = next(r for key, r in _RADIUS.items() if name.endswith(key))
        child = skel.offsets[kids[0]]
        length = np.linalg.norm(child)
        trim = min(radius, 0.3 * length)
        direction = child / max(length, 1e-9)
        geoms.append(_capsule(g, direction * trim * 0.5, child - direction * trim, radius))
    return geoms


def humanoid_mjcf(skeleton: Skeleton | None = None, spec: HumanoidSpec | None = None, model_name: str = "smpl_humanoid") -> str:
    """The humanoid (and a floor) as an MJCF string; the root starts standing on the floor."""
    skel = skeleton or smpl_skeleton()
    spec = spec or HumanoidSpec()
    rest = skel.rest_positions()
    sole_z = sole_height(skel)
    root_height = float(rest[0, 2]) - sole_z
    rng = np.deg2rad(spec.joint_range_deg)

    lines: list[str] = []

    def emit_body(i: int, depth: int) -> None:
        pad = "  " * depth
        name = skel.names[i]
        pos = np.array([0.0, 0.0, root_height]) if i == 0 else skel.offsets[i]
        lines.append(f'{pad}<body name="{name}" pos="{_fmt(pos)}">')
        if i == 0:
            lines.append(f'{pad}  <freejoint name="root"/>')
        else:
            for axis, vec in zip("xyz", ("1 0 0", "0 1 0", "0 0 1")):
                lines.append(f'{pad}  <joint name="{name}_{axis}" axis="{vec}" range="{-rng:.5f} {rng:.5f}"/>')
        for geom in _body_geoms(skel, i, sole_z, rest):
            lines.append(f"{pad}  {geom}")
        lines.append(f'{pad}  <site name="{name}_site" size="0.01" group="3"/>')
        for k in skel.children(i):
            emit_body(k, depth + 1)
        lines.append(f"{pad}</body>")

    emit_body(0, 2)
    actuators = []
    for name in skel.names[1:]:
        kp, kd = pd_gains(name)
        for axis in "xyz":
            actuators.append(
                f'    <position name="{name}_{axis}" joint="{name}_{axis}" kp="{kp:g}" kv="{kd:g}" '
                f'ctrlrange="{-rng:.5f} {rng:.5f}"/>'
            )
    contype = 1 if spec.self_collision else 0
    extra = "\n".join("    " + e for e in spec.extra_worldbody)
    return f"""<mujoco model={quoteattr(model_name)}>
  <compiler angle="radian" autolimits="true"/>
  <option timestep="{spec.timestep:.8g}" integrator="implicitfast"/>
  <visual>
    <headlight ambient="0.4 0.4 0.4" diffuse="0.6 0.6 0.6"/>
    <global offwidth="1280" offheight="720"/>
  </visual>
  <default>
    <joint armature="{spec.armature:g}" damping="0" limited="true"/>
    <geom density="{spec.density:g}" friction="{_fmt(spec.friction)}" contype="{contype}" conaffinity="1" condim="3" rgba="0.8 0.55 0.4 1"/>
  </default>
  <asset>
    <texture name="sky" type="skybox" builtin="gradient" rgb1="0.55 0.65 0.8" rgb2="0.15 0.17 0.22" width="256" height="256"/>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.22 0.25 0.3" rgb2="0.32 0.35 0.4" width="512" height="512" mark="edge" markrgb="0.5 0.5 0.55"/>
    <material name="grid" texture="grid" texrepeat="1 1" texuniform="true" reflectance="0.05"/>
  </asset>
  <worldbody>
    <light name="sun" pos="0 0 6" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" size="0 0 0.05" material="grid" rgba="1 1 1 1" contype="1" conaffinity="1"/>
{extra}
{chr(10).join(lines)}
  </worldbody>
  <contact>
{chr(10).join(_rest_pose_excludes(skel))}
  </contact>
  <actuator>
{chr(10).join(actuators)}
  </actuator>
</mujoco>
"""


# Pairs of bodies whose geoms touch in the rest pose (beyond parent/child, which MuJoCo
# already filters): trunk segments and the shoulder girdle. Contacts between them would
# only push the rest pose apart.
_EXCLUDED_PAIRS = (
    ("Pelvis", "Spine"), ("Torso", "Chest"), ("Spine", "Neck"), ("Spine", "L_Thorax"), ("Spine", "R_Thorax"),
    ("Chest", "Head"), ("Chest", "L_Shoulder"), ("Chest", "R_Shoulder"), ("L_Thorax", "R_Thorax"),
    ("L_Thorax", "Neck"), ("R_Thorax", "Neck"), ("L_Thorax", "Head"), ("R_Thorax", "Head"),
    ("Pelvis", "L_Knee"), ("Pelvis", "R_Knee"), ("L_Hip", "R_Hip"), ("L_Thorax", "L_Elbow"), ("R_Thorax", "R_Elbow"),
)


def _rest_pose_excludes(skel: Skeleton) -> list[str]:
    return [f'    <exclude body1="{a}" body2="{b}"/>' for a, b in _EXCLUDED_PAIRS if a in skel.names and b in skel.names]


def build_model(skeleton: Skeleton | None = None, spec: HumanoidSpec | None = None):
    import mujoco

    return mujoco.MjModel.from_xml_string(humanoid_mjcf(skeleton, spec))
