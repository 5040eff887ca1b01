"""Scene objects for skill programs and tasks: boxes, platforms, chairs, strike targets, paths.

A :class:`Scene` is a pydantic model that a program's YAML ``scene:`` section parses into::

    scene:
      objects:
        - {kind: platform, name: desk, size: [1.2, 0.6, 0.75], position: [2, 0, 0]}
        - {kind: box, name: box1, position: [1, 0, 0.15]}
        - {kind: chair, name: chair1, position: [-1.5, 0, 0], yaw: 3.14159}
        - {kind: strike_target, name: target, position: [0, 2, 0]}
        - {kind: path_marker, name: path, points: [[0, 0], [2, 0], [2, 2]]}

:meth:`Scene.mjcf_worldbody` gives one ``<body>`` element per object, which
:class:`~.model.SimModel` inserts into the humanoid's ``<worldbody>``.

Conventions (world frame, Z up, metres, radians; ``yaw`` turns the object about +Z):

- :class:`Box` and :class:`StrikeTarget` are free-jointed (a ``<freejoint name="<name>_joint">``)
  and so become :attr:`SimModel.objects <.model.SimModel.objects>` entries, in the order
  :attr:`Scene.free_objects` lists them. Their ``position`` is the body origin, which is what
  ``HumanoidState.object_pos`` sets and ``SimReadout.object_pos`` reports: the centre of a
  box, the centre of the *base* of a strike target.
- :class:`Platform`, :class:`Chair` and :class:`PathMarker` are static (welded to the world);
  their ``position`` is the point on the floor (or wherever z puts it) under their centre.
- Colliding geoms use ``condim=3`` with the object's sliding ``friction`` (torsional and rolling
  as the humanoid's, 0.005 and 0.0001), ``contype=conaffinity=1`` so the humanoid's feet and hands
  push them; path markers are visual only (``contype=conaffinity=0``, geom group 2).
- MJCF element names all start with the object's name: body ``<name>``, joint ``<name>_joint``,
  geoms ``<name>_geom`` (box, platform, target), ``<name>_seat``/``<name>_back``/``<name>_leg<i>``
  (chair), ``<name>_wp<i>``/``<name>_seg<i>`` (path), site ``<name>_site`` (body origin).
"""

from __future__ import annotations

import math
import re
from typing import Annotated, ClassVar, Literal, Union

import torch
from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator
from torch import Tensor

from ..character.skeleton import BODY_NAMES

# The humanoid's sliding/torsional/rolling friction (HumanoidSpec.friction); objects set the first.
_TORSIONAL_FRICTION = 0.005
_ROLLING_FRICTION = 0.0001

# "root_anchor": the mocap body SimConfig(hold_root=True) adds (model.ROOT_ANCHOR).
RESERVED_NAMES: frozenset[str] = frozenset(BODY_NAMES) | {"floor", "world", "root_anchor"}
"""Object names that would clash with the humanoid's bodies, the floor, MuJoCo's world body or the root anchor."""

_NAME_RE = re.compile(r"^[A-Za-z_][A-Za-z0-9_.\-]*$")

Finite = Annotated[float, Field(allow_inf_nan=False)]
Length = Annotated[float, Field(gt=0, allow_inf_nan=False)]
Unit = Annotated[float, Field(ge=0, le=1, allow_inf_nan=False)]
Vec3 = tuple[Finite, Finite, Finite]
Vec2 = tuple[Finite, Finite]
RGBA = tuple[Unit, Unit, Unit, Unit]


def _fmt(*values: float) -> str:
    return " ".join(f"{float(v):.6g}" for v in values)


def _yaw_quat(yaw: float) -> tuple[float, float, float, float]:
    return (math.cos(yaw / 2.0), 0.0, 0.0, math.sin(yaw / 2.0))


class SceneObject(BaseModel):
    """Fields and checks every scene object shares."""

    model_config = ConfigDict(extra="forbid")

    kind: str = Field(description="Object type discriminator (each subclass fixes it).")
    name: str = Field(
        description="Unique name; the MuJoCo body name and the prefix of its geoms and joint. Letters, digits, "
        "'_', '-', '.', starting with a letter or '_'; not a humanoid body name, 'floor', 'world' or 'root_anchor'.",
    )

    @field_validator("name")
    @classmethod
    def _check_name(cls, v: str) -> str:
        if not _NAME_RE.match(v):
            raise ValueError(
                f"object name {v!r} is not a valid MJCF/XML name (use letters, digits, '_', '-', '.', "
                "starting with a letter or '_')"
            )
        if v in RESERVED_NAMES:
            what = {"floor": "the floor", "world": "MuJoCo's world body", "root_anchor": "the simulator's root anchor body"}
            what = what.get(v, "a humanoid body")
            raise ValueError(f"object name {v!r} clashes with {what}; choose another name")
        return v

    #: True for free-jointed (movable) objects, which SimModel lists in ``objects``.
    free: ClassVar[bool] = False

    def anchor_xy(self) -> tuple[float, float]:
        """World (x, y) a spawn ``near`` this object measures from: its position (a path marker: its first point)."""
        return float(self.position[0]), float(self.position[1])

    def footprint_reach(self, bearing: float) -> float:
        """Distance (m) from :meth:`anchor_xy` to the edge of the object's floor footprint along the world
        direction ``bearing`` (rad). Rectangular objects use their extents; the base class has none (0)."""
        extents = self.footprint_half_extents()
        if extents is None:
            return 0.0
        hx, hy = extents
        local = bearing - float(getattr(self, "yaw", 0.0))
        dx, dy = abs(math.cos(local)), abs(math.sin(local))
        return min(hx / dx if dx > 1e-9 else math.inf, hy / dy if dy > 1e-9 else math.inf)

    def footprint_half_extents(self) -> tuple[float, float] | None:
        """Half extents (local x, y) of the floor footprint, or None for objects without one."""
        return None

    def mjcf(self) -> str:  # pragma: no cover - abstract
        raise NotImplementedError

    def mjcf_names(self) -> list[tuple[str, str]]:
        """(element kind, name) of every named MJCF element this object adds; each name is
        ``<object name>_<suffix>`` with no '_' in the suffix (except the body, ``<object name>``)."""
        return [("body", self.name), ("site", f"{self.name}_site")]

    def _site(self) -> str:
        return f'<site name="{self.name}_site" size="0.02" group="3"/>'

    def _contact_attrs(self, friction: float) -> str:
        return (
            f'contype="1" conaffinity="1" condim="3" '
            f'friction="{_fmt(friction, _TORSIONAL_FRICTION, _ROLLING_FRICTION)}"'
        )


class Box(SceneObject):
    """A free-jointed box that can be picked up, carried and put down."""

    kind: Literal["box"] = Field("box", description="Object type discriminator.")
    free: ClassVar[bool] = True
    size: tuple[Length, Length, Length] = Field(
        (0.4, 0.3, 0.3), description="Full extents along the box's local x, y, z (m)."
    )
    mass: Annotated[float, Field(gt=0, allow_inf_nan=False)] = Field(5.0, description="Mass (kg).")
    friction: Annotated[float, Field(ge=0, allow_inf_nan=False)] = Field(1.0, description="Sliding friction coefficient.")
    position: Vec3 = Field(description="Initial world position of the box centre (m); z = size_z/2 rests on the floor.")
    yaw: Finite = Field(0.0, description="Initial rotation about +Z (rad).")
    rgba: RGBA = Field((0.3, 0.55, 0.85, 1.0), description="Colour, red green blue alpha in [0, 1].")

    @property
    def quat(self) -> tuple[float, float, float, float]:
        """Initial orientation, wxyz."""
        return _yaw_quat(self.yaw)

    def footprint_half_extents(self) -> tuple[float, float]:
        return self.size[0] / 2.0, self.size[1] / 2.0

    def mjcf(self) -> str:
        half = [s / 2.0 for s in self.size]
        return (
            f'<body name="{self.name}" pos="{_fmt(*self.position)}" quat="{_fmt(*self.quat)}">'
            f'<freejoint name="{self.name}_joint"/>'
            f'<geom name="{self.name}_geom" type="box" size="{_fmt(*half)}" mass="{self.mass:.8g}" '
            f'{self._contact_attrs(self.friction)} rgba="{_fmt(*self.rgba)}"/>'
            f"{self._site()}</body>"
        )

    def mjcf_names(self) -> list[tuple[str, str]]:
        return super().mjcf_names() + [("joint", f"{self.name}_joint"), ("geom", f"{self.name}_geom")]


class Platform(SceneObject):
    """A static table or platform: one box geom fixed to the world."""

    kind: Literal["platform"] = Field("platform", description="Object type discriminator.")
    size: tuple[Length, Length, Length] = Field(
        (1.2, 0.6, 0.75), description="Full extents along local x, y, z (m); z is the height of the top surface above the base."
    )
    position: Vec3 = Field(description="World position of the centre of the platform's base (m); z = 0 stands on the floor.")
    yaw: Finite = Field(0.0, description="Rotation about +Z (rad).")
    friction: Annotated[float, Field(ge=0, allow_inf_nan=False)] = Field(1.0, description="Sliding friction coefficient.")
    rgba: RGBA = Field((0.55, 0.42, 0.3, 1.0), description="Colour, red green blue alpha in [0, 1].")

    def footprint_half_extents(self) -> tuple[float, float]:
        return self.size[0] / 2.0, self.size[1] / 2.0

    @property
    def top(self) -> tuple[float, float, float]:
        """World position of the centre of the top surface (m)."""
        x, y, z = self.position
        return (x, y, z + self.size[2])

    def mjcf(self, mocap: bool = False) -> str:
        """The platform's body; ``mocap`` makes it a mocap body (see :meth:`Chair.mjcf`)."""
        sx, sy, sz = self.size
        mocap_attr = ' mocap="true"' if mocap else ""
        return (
            f'<body name="{self.name}" pos="{_fmt(*self.position)}" quat="{_fmt(*_yaw_quat(self.yaw))}"{mocap_attr}>'
            f'<geom name="{self.name}_geom" type="box" pos="0 0 {sz / 2:.6g}" size="{_fmt(sx / 2, sy / 2, sz / 2)}" '
            f'{self._contact_attrs(self.friction)} rgba="{_fmt(*self.rgba)}"/>'
            f"{self._site()}</body>"
        )

    def mjcf_names(self) -> list[tuple[str, str]]:
        return super().mjcf_names() + [("geom", f"{self.name}_geom")]


CHAIR_SEAT_THICKNESS = 0.05
CHAIR_BACK_THICKNESS = 0.05
CHAIR_LEG_WIDTH = 0.04


class Chair(SceneObject):
    """A static chair: seat slab, backrest and four legs.

    In its own frame the sitter faces +x and the backrest stands at the -x edge of the seat;
    ``yaw`` turns the chair, so a sitter faces :attr:`forward`.
    """

    kind: Literal["chair"] = Field("chair", description="Object type discriminator.")
    position: Vec3 = Field(description="World position of the point on the floor under the seat centre (m).")
    yaw: Finite = Field(0.0, description="Rotation about +Z (rad); 0 = a sitter faces +x.")
    seat_height: Annotated[float, Field(gt=CHAIR_SEAT_THICKNESS, allow_inf_nan=False)] = Field(
        0.45, description="Height of the seat surface above `position` (m)."
    )
    # 0.6 m deep: the library's sitters lean back with the pelvis 0.2-0.5 m ahead of the backrest (motion/scene_fit.py)
    seat_size: tuple[Length, Length] = Field((0.6, 0.45), description="Seat depth (local x) and width (local y) (m).")
    back_height: Annotated[float, Field(ge=0, allow_inf_nan=False)] = Field(
        0.45, description="Height of the backrest above the seat surface (m); 0 = a stool."
    )
    friction: Annotated[float, Field(ge=0, allow_inf_nan=False)] = Field(1.0, description="Sliding friction coefficient.")
    rgba: RGBA = Field((0.42, 0.28, 0.18, 1.0), description="Colour, red green blue alpha in [0, 1].")

    def footprint_half_extents(self) -> tuple[float, float]:
        return self.seat_size[0] / 2.0, self.seat_size[1] / 2.0

    @property
    def seat_top(self) -> tuple[float, float, float]:
        """World position of the centre of the seat surface (m)."""
        x, y, z = self.position
        return (x, y, z + self.seat_height)

    @property
    def forward(self) -> tuple[float, float, float]:
        """World direction a seated character faces (unit, horizontal)."""
        return (math.cos(self.yaw), math.sin(self.yaw), 0.0)

    def mjcf(self, mocap: bool = False) -> str:
        """The chair's body; ``mocap`` makes it a mocap body, which the simulator can move between
        episodes (the clip chairs of a tracking world) while it stays immovable to contacts."""
        d, w = self.seat_size
        h, t, bt, lw = self.seat_height, CHAIR_SEAT_THICKNESS, CHAIR_BACK_THICKNESS, CHAIR_LEG_WIDTH
        n = self.name
        contact = self._contact_attrs(self.friction)
        rgba = f'rgba="{_fmt(*self.rgba)}"'
        geoms = [
            f'<geom name="{n}_seat" type="box" pos="0 0 {h - t / 2:.6g}" size="{_fmt(d / 2, w / 2, t / 2)}" {contact} {rgba}/>'
        ]
        if self.back_height > 0:
            geoms.append(
                f'<geom name="{n}_back" type="box" pos="{_fmt(-d / 2 + bt / 2, 0, h + self.back_height / 2)}" '
                f'size="{_fmt(bt / 2, w / 2, self.back_height / 2)}" {contact} {rgba}/>'
            )
        leg_h = h - t
        for i, (sx, sy) in enumerate(((1, 1), (1, -1), (-1, 1), (-1, -1))):
            geoms.append(
                f'<geom name="{n}_leg{i}" type="box" pos="{_fmt(sx * (d / 2 - lw / 2), sy * (w / 2 - lw / 2), leg_h / 2)}" '
                f'size="{_fmt(lw / 2, lw / 2, leg_h / 2)}" {contact} {rgba}/>'
            )
        mocap_attr = ' mocap="true"' if mocap else ""
        return (
            f'<body name="{n}" pos="{_fmt(*self.position)}" quat="{_fmt(*_yaw_quat(self.yaw))}"{mocap_attr}>'
            + "".join(geoms)
            + f"{self._site()}</body>"
        )

    def mjcf_names(self) -> list[tuple[str, str]]:
        names = [("geom", f"{self.name}_seat")] + [("geom", f"{self.name}_leg{i}") for i in range(4)]
        if self.back_height > 0:
            names.append(("geom", f"{self.name}_back"))
        return super().mjcf_names() + names


class StrikeTarget(SceneObject):
    """A free-jointed upright cylinder standing on the floor, to be struck and knocked over.

    The body origin is the centre of the cylinder's base (``position``); the cylinder's axis is
    the body's local +Z, so :meth:`tilt_angle` of its orientation is how far it has toppled.
    """

    kind: Literal["strike_target"] = Field("strike_target", description="Object type discriminator.")
    free: ClassVar[bool] = True
    position: Vec3 = Field(description="Initial world position of the centre of the base (m); z = 0 stands on the floor.")
    yaw: Finite = Field(0.0, description="Initial rotation about +Z (rad).")
    height: Length = Field(1.6, description="Height of the cylinder (m).")
    radius: Length = Field(0.15, description="Radius of the cylinder (m).")
    mass: Annotated[float, Field(gt=0, allow_inf_nan=False)] = Field(10.0, description="Mass (kg).")
    friction: Annotated[float, Field(ge=0, allow_inf_nan=False)] = Field(1.0, description="Sliding friction coefficient.")
    rgba: RGBA = Field((0.85, 0.2, 0.2, 1.0), description="Colour, red green blue alpha in [0, 1].")

    @property
    def quat(self) -> tuple[float, float, float, float]:
        """Initial orientation, wxyz."""
        return _yaw_quat(self.yaw)

    def footprint_reach(self, bearing: float) -> float:
        return float(self.radius)

    @staticmethod
    def tilt_angle(quat: Tensor) -> Tensor:
        """Angle (rad, in [0, pi]) between the body's local +Z and world +Z, for wxyz ``quat`` (..., 4).

        Batched over leading axes; the quaternion need not be normalised.
        """
        q = torch.as_tensor(quat)
        if not q.is_floating_point():
            q = q.double()
        w, x, y, z = q.unbind(-1)
        upright = w * w + z * z
        tilted = x * x + y * y
        return torch.atan2(2.0 * torch.sqrt(upright * tilted), upright - tilted)

    def mjcf(self) -> str:
        h = self.height
        return (
            f'<body name="{self.name}" pos="{_fmt(*self.position)}" quat="{_fmt(*self.quat)}">'
            f'<freejoint name="{self.name}_joint"/>'
            f'<geom name="{self.name}_geom" type="cylinder" pos="0 0 {h / 2:.6g}" size="{_fmt(self.radius, h / 2)}" '
            f'mass="{self.mass:.8g}" {self._contact_attrs(self.friction)} rgba="{_fmt(*self.rgba)}"/>'
            f"{self._site()}</body>"
        )

    def mjcf_names(self) -> list[tuple[str, str]]:
        return super().mjcf_names() + [("joint", f"{self.name}_joint"), ("geom", f"{self.name}_geom")]


class PathMarker(SceneObject):
    """Visual-only waypoints (flat discs) joined by thin segments; no physics."""

    kind: Literal["path_marker"] = Field("path_marker", description="Object type discriminator.")
    points: list[Vec2] = Field(min_length=1, description="Waypoints (x, y) in the world (m), in path order.")
    height: Finite = Field(0.01, description="Height of the markers above the floor (m).")
    radius: Length = Field(0.06, description="Radius of each waypoint disc (m).")
    segments: bool = Field(True, description="Also draw a thin line between consecutive waypoints.")
    rgba: RGBA = Field((0.2, 0.85, 0.35, 0.7), description="Colour, red green blue alpha in [0, 1].")

    def anchor_xy(self) -> tuple[float, float]:
        return float(self.points[0][0]), float(self.points[0][1])

    def _segment_ids(self) -> list[int]:
        if not self.segments:
            return []
        return [
            i for i in range(len(self.points) - 1)
            if math.dist(self.points[i], self.points[i + 1]) > 1e-6
        ]

    def mjcf(self) -> str:
        n, z = self.name, self.height
        visual = f'contype="0" conaffinity="0" group="2" mass="0.001" rgba="{_fmt(*self.rgba)}"'
        geoms = [
            f'<geom name="{n}_wp{i}" type="cylinder" pos="{_fmt(x, y, z)}" size="{_fmt(self.radius, 0.002)}" {visual}/>'
            for i, (x, y) in enumerate(self.points)
        ]
        for i in self._segment_ids():
            (x0, y0), (x1, y1) = self.points[i], self.points[i + 1]
            geoms.append(
                f'<geom name="{n}_seg{i}" type="capsule" fromto="{_fmt(x0, y0, z, x1, y1, z)}" '
                f'size="{self.radius / 4:.6g}" {visual}/>'
            )
        return f'<body name="{n}">' + "".join(geoms) + f"{self._site()}</body>"

    def mjcf_names(self) -> list[tuple[str, str]]:
        names = [("geom", f"{self.name}_wp{i}") for i in range(len(self.points))]
        names += [("geom", f"{self.name}_seg{i}") for i in self._segment_ids()]
        return super().mjcf_names() + names


AnySceneObject = Annotated[Union[Box, Platform, Chair, StrikeTarget, PathMarker], Field(discriminator="kind")]


class Scene(BaseModel):
    """The objects of a world besides the humanoid and the floor."""

    model_config = ConfigDict(extra="forbid")

    objects: list[AnySceneObject] = Field(
        default_factory=list,
        description="Scene objects, each with a `kind`: box, platform, chair, strike_target or path_marker.",
    )

    @model_validator(mode="after")
    def _check_unique(self) -> "Scene":
        # Every generated MJCF name is "<object name>_<suffix without '_'>", and the humanoid's
        # are "<body>_<suffix>" or have no '_', so unique, non-reserved object names suffice.
        seen: dict[str, int] = {}
        dups: list[str] = []
        for obj in self.objects:
            seen[obj.name] = seen.get(obj.name, 0) + 1
            if seen[obj.name] == 2:
                dups.append(obj.name)
        if dups:
            raise ValueError("duplicate scene object name(s): " + ", ".join(repr(d) for d in dups))
        return self

    @property
    def names(self) -> list[str]:
        """Object names, in scene order."""
        return [o.name for o in self.objects]

    @property
    def free_objects(self) -> list[str]:
        """Names of the free-jointed objects, in the order :attr:`SimModel.objects` lists them."""
        return [o.name for o in self.objects if o.free]

    def object(self, name: str) -> SceneObject:
        """The object called ``name``; KeyError listing the names present otherwise."""
        for o in self.objects:
            if o.name == name:
                return o
        raise KeyError(f"no scene object named {name!r}; the scene has: {', '.join(map(repr, self.names)) or '(none)'}")

    def mjcf_worldbody(self) -> list[str]:
        """One MJCF ``<body>`` element per object, for ``HumanoidSpec.extra_worldbody``."""
        return [o.mjcf() for o in self.objects]

    def initial_object_pose(self, num_envs: int | None = None, dtype: torch.dtype = torch.float32) -> tuple[Tensor, Tensor]:
        """Initial (position, wxyz rotation) of the free objects, (K, 3) and (K, 4), or (N, K, ...) for
        ``num_envs`` = N; what ``HumanoidState.object_pos``/``object_rot`` take for a reset to the scene."""
        free = [o for o in self.objects if o.free]
        pos = torch.tensor([list(o.position) for o in free], dtype=dtype).reshape(len(free), 3)
        rot = torch.tensor([list(o.quat) for o in free], dtype=dtype).reshape(len(free), 4)
        if num_envs is not None:
            pos = pos.expand(num_envs, -1, -1).clone()
            rot = rot.expand(num_envs, -1, -1).clone()
        return pos, rot
