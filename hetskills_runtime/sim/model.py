"""The simulated world: humanoid MJCF + scene objects + sensors, and its index maps.

Sensors (read batched from every substep by the backends):
- ``<body>_contact``: ``found`` and net contact ``force`` (world frame) on each body (4 values);
- ``<actuator>_force``: actuator force of each of the 69 position actuators;
- ``<joint>_vel``: velocity of each of the 69 hinges (with the forces: joint power);
- ``<object>_<hand>_contact`` (``hand`` R_Hand, then L_Hand), one per free scene object (a box, a strike
  target) and hand: ``found`` and the net contact force between that hand and that object (4 values),
  what ``SimReadout.hand_force`` reads (:data:`HAND_BODIES`). A world without free objects has none;
- ``<object>_<group>_touch``, one per free scene object and :data:`TOUCH_GROUPS` entry: how many contacts the
  object has with that part of the humanoid (a subtree: the whole humanoid, each leg, each hand with its wrist),
  what ``SimReadout.object_touch`` reads (which bodies strike a target).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import mujoco
import numpy as np

from ..character.mjcf import HumanoidSpec, humanoid_mjcf
from ..character.skeleton import BODY_NAMES, NUM_DOFS


@dataclass(frozen=True)
class SimConfig:
    """Physics timing: ``physics_hz`` substeps, ``substeps`` per control step."""

    physics_hz: float = 120.0
    substeps: int = 4
    hold_root: bool = False  # test mode: weld the pelvis to a mocap anchor (see MujocoBackend.set_root_anchor)
    humanoid: HumanoidSpec = field(default_factory=HumanoidSpec)

    @property
    def control_hz(self) -> float:
        return self.physics_hz / self.substeps

    @property
    def control_dt(self) -> float:
        return self.substeps / self.physics_hz


HAND_BODIES = ("R_Hand", "L_Hand")
"""The hands of ``SimReadout.hand_force``, in its column order."""


TOUCH_GROUPS = (("humanoid", "Pelvis"), ("left_leg", "L_Hip"), ("right_leg", "R_Hip"), ("left_hand", "L_Wrist"), ("right_hand", "R_Wrist"))
"""The parts of ``SimReadout.object_touch``, in its column order: (name, the body whose subtree the part is)."""


def _hand_sensor_name(obj: str, hand: str) -> str:
    return f"{obj}_{hand}_contact"


def _touch_sensor_name(obj: str, group: str) -> str:
    return f"{obj}_{group}_touch"


def _sensor_block(free_objects: list[str] = ()) -> str:
    lines = ["  <sensor>"]
    for name in BODY_NAMES:
        lines.append(f'    <contact name="{name}_contact" body1="{name}" data="found force" reduce="netforce" num="1"/>')
    for name in BODY_NAMES[1:]:
        for axis in "xyz":
            lines.append(f'    <actuatorfrc name="{name}_{axis}_force" actuator="{name}_{axis}"/>')
    for name in BODY_NAMES[1:]:
        for axis in "xyz":
            lines.append(f'    <jointvel name="{name}_{axis}_vel" joint="{name}_{axis}"/>')
    for obj in free_objects:
        for hand in HAND_BODIES:
            lines.append(f'    <contact name="{_hand_sensor_name(obj, hand)}" body1="{hand}" body2="{obj}" data="found force" '
                         'reduce="netforce" num="1"/>')
    for obj in free_objects:
        for group, root in TOUCH_GROUPS:
            lines.append(f'    <contact name="{_touch_sensor_name(obj, group)}" subtree1="{root}" body2="{obj}" data="found"/>')
    lines.append("  </sensor>")
    return "\n".join(lines)


def world_mjcf(config: SimConfig, scene=None, free_objects: list[str] = ()) -> str:
    """The humanoid with ``scene``'s objects (an object with ``mjcf_worldbody()``) and the sensors; ``free_objects``
    (the free-jointed object bodies) get the hand-object contact sensors."""
    extra = list(scene.mjcf_worldbody()) if scene is not None else []
    if config.hold_root:
        # At the pelvis' rest pose, so the weld's reference relative pose is identity.
        extra.append(f'<body name="{ROOT_ANCHOR}" mocap="true" pos="0 0 {_standing_height(config)}"/>')
    spec = HumanoidSpec(**{**config.humanoid.__dict__, "timestep": 1.0 / config.physics_hz, "extra_worldbody": extra})
    xml = humanoid_mjcf(spec=spec)
    blocks = _sensor_block(list(free_objects))
    if config.hold_root:
        blocks += f'\n  <equality>\n    <weld body1="{ROOT_ANCHOR}" body2="Pelvis" solref="0.01 1"/>\n  </equality>'
    return xml.replace("</mujoco>", blocks + "\n</mujoco>")


ROOT_ANCHOR = "root_anchor"


def _standing_height(config: SimConfig) -> float:
    m = mujoco.MjModel.from_xml_string(humanoid_mjcf(spec=config.humanoid))
    return float(m.body_pos[1, 2])


class SimModel:
    """A compiled world and where the humanoid and objects live in its arrays."""

    def __init__(self, config: SimConfig | None = None, scene=None):
        self.config = config or SimConfig()
        self.scene = scene
        self.xml = world_mjcf(self.config, scene)
        self.mj = mujoco.MjModel.from_xml_string(self.xml)
        free = list(self._object_joints())
        if free:  # again, with the hand-object contact sensors of the free objects (an 11 ms compile)
            self.xml = world_mjcf(self.config, scene, free)
            self.mj = mujoco.MjModel.from_xml_string(self.xml)
        m = self.mj
        root = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "root")
        self.root_qpos = int(m.jnt_qposadr[root])
        self.root_qvel = int(m.jnt_dofadr[root])
        hinge_ids = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, f"{b}_{a}") for b in BODY_NAMES[1:] for a in "xyz"]
        self.hinge_qpos = np.array([m.jnt_qposadr[j] for j in hinge_ids])
        self.hinge_qvel = np.array([m.jnt_dofadr[j] for j in hinge_ids])
        self.body_ids = np.array([mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, b) for b in BODY_NAMES])
        self.actuator_ids = np.array([mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, f"{b}_{a}") for b in BODY_NAMES[1:] for a in "xyz"])
        if len(self.hinge_qpos) != NUM_DOFS or (self.body_ids < 0).any():
            raise RuntimeError("humanoid model is missing bodies or hinges")
        self._sensor_slices()
        self.objects = self._object_joints()
        self.state_spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
        self.state_size = mujoco.mj_stateSize(m, self.state_spec)
        self.kp = m.actuator_gainprm[self.actuator_ids, 0].copy()
        self.kd = -m.actuator_biasprm[self.actuator_ids, 2].copy()

    def _sensor_slices(self) -> None:
        m = self.mj

        def adr(name: str) -> int:
            sid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SENSOR, name)
            return int(m.sensor_adr[sid])

        self.contact_adr = np.array([adr(f"{b}_contact") for b in BODY_NAMES])  # 4 values each
        self.force_adr = np.array([adr(f"{b}_{a}_force") for b in BODY_NAMES[1:] for a in "xyz"])
        self.jointvel_adr = np.array([adr(f"{b}_{a}_vel") for b in BODY_NAMES[1:] for a in "xyz"])
        # (2, K): where each hand-object contact sensor starts (found, then the force's 3 values), hands as HAND_BODIES
        objects = list(self._object_joints())
        self.hand_contact_adr = np.array([[adr(_hand_sensor_name(o, h)) for o in objects] for h in HAND_BODIES],
                                         dtype=np.int64).reshape(len(HAND_BODIES), len(objects))
        # (K, G): each object-part touch sensor (one value: the contacts found), parts as TOUCH_GROUPS
        self.object_touch_adr = np.array([[adr(_touch_sensor_name(o, g)) for g, _ in TOUCH_GROUPS] for o in objects],
                                         dtype=np.int64).reshape(len(objects), len(TOUCH_GROUPS))

    def _object_joints(self) -> dict[str, tuple[int, int]]:
        """Free-jointed scene objects: name -> (qpos address, qvel address)."""
        out = {}
        m = self.mj
        for j in range(m.njnt):
            if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE and j != mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "root"):
                body = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, int(m.jnt_bodyid[j]))
                out[body] = (int(m.jnt_qposadr[j]), int(m.jnt_dofadr[j]))
        return out

    def mocap_index(self, body: str) -> int:
        """Index of mocap body ``body`` in mocap_pos/mocap_quat."""
        bid = mujoco.mj_name2id(self.mj, mujoco.mjtObj.mjOBJ_BODY, body)
        if bid < 0 or self.mj.body_mocapid[bid] < 0:
            raise KeyError(f"'{body}' is not a mocap body of this model")
        return int(self.mj.body_mocapid[bid])

    @cached_property
    def standing_height(self) -> float:
        """Pelvis height of the rest pose standing on the floor."""
        return float(self.mj.body_pos[self.body_ids[0], 2])
