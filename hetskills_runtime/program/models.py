"""Skill programs: the paper's Standardized Task Description as pydantic v2 models.

A :class:`Program` is ``Seq(T_1..T_N)``: a scene of named objects and a list of task units
``T_i = (Initialization_i, Condition_i, Terminate_i)``, each run by one skill. ``units`` is
a discriminated union on ``skill``; the ``condition`` type follows the skill::

    name: pick_and_place
    scene:
      objects:
        - {kind: box, name: box1, position: [1.0, 0.0, 0.65]}
        - {kind: platform, name: desk, position: [3.5, 2.5, 0.0]}
    units:
      - skill: pick_up
        initialization: {spawn: {near: box1}}
        condition: {object: box1}
        terminate: {kind: lifted, object: box1, height: 0.3, frames: 10}
      - skill: carry_to
        condition: {object: box1, target: desk}
        terminate: {kind: any, of: [{kind: reached, target: desk, radius: 1.0}, {kind: timeout, seconds: 30}]}

Conventions: world frame, Z up, metres, seconds, radians (``heading``: rotation of the
character's facing direction about +Z, 0 = facing +x), except angles of tilt in degrees
where a field says so. Every model forbids unknown keys.

Object references (``object``, ``target``, ``near``, ``on``, ...) are checked against the
scene when a whole :class:`Program` is validated: a name that is not a scene object, or an
object of the wrong kind (``pick_up`` needs a box), is an error at that field. Units built
on their own (the builder) are checked once they are put into a program.

The conditions live in :mod:`.conditions`, the terminate predicates in :mod:`.terminate` and the
shared field types and scene references in :mod:`.common`; every public name is re-exported here.
"""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path
from typing import Annotated, Any, Literal, Optional, Union

from pydantic import BaseModel, Discriminator, Field, PrivateAttr, Tag, create_model, model_validator

from ..sim.scene import Scene
from .common import (  # noqa: F401  (re-exported: shared helpers and field types)
    _SCENE, AnyRef, Finite, Location, RelativeLocation, Text, Vec2, _Model, _type_tag, located_error,
)
from .conditions import (  # noqa: F401  (re-exported)
    CarryToCondition, ClipFrame, InbetweeningCondition, InteractionTarget, Keyframe, PathFollowCondition,
    PickUpCondition, Pose, PutDownCondition, SceneInteractionCondition, StrikeCondition, TextToMotionCondition,
    TrackingCondition, VRTrackingCondition,
)
from .terminate import (  # noqa: F401  (re-exported)
    AllOf, AnyOf, Duration, KnockedDown, Lifted, Never, Placed, Reached, ScheduleComplete, Terminate, Timeout,
    _Predicate, iter_predicates,
)

__all__ = [
    "SKILLS", "SCHEDULED_SKILLS", "CONDITION_CLASSES", "UNIT_CLASSES",
    "Program", "program_model", "registered_units", "TaskUnit", "AnyTaskUnit", "Initialization", "Spawn", "ClipFrame", "RelativeLocation", "Retry",
    "TrackingCondition", "TextToMotionCondition", "VRTrackingCondition", "Keyframe", "InbetweeningCondition",
    "InteractionTarget", "SceneInteractionCondition", "PathFollowCondition", "StrikeCondition",
    "PickUpCondition", "CarryToCondition", "PutDownCondition",
    "TrackingUnit", "TextToMotionUnit", "VRTrackingUnit", "InbetweeningUnit", "SceneInteractionUnit",
    "PathFollowUnit", "StrikeUnit", "PickUpUnit", "CarryToUnit", "PutDownUnit",
    "Terminate", "Timeout", "Duration", "Reached", "Lifted", "Placed", "KnockedDown", "ScheduleComplete",
    "Never", "AnyOf", "AllOf", "iter_predicates", "located_error",
]

SKILLS: tuple[str, ...] = (
    "tracking", "text_to_motion", "vr_tracking", "inbetweening", "scene_interaction",
    "path_follow", "strike", "pick_up", "carry_to", "put_down",
)
"""Every skill of the paper, by the name a unit's ``skill`` takes."""

SCHEDULED_SKILLS: frozenset[str] = frozenset({"tracking", "vr_tracking", "inbetweening", "scene_interaction", "path_follow"})
"""Skills whose condition is a finite schedule (a clip, keyframes, targets, a timed path): ``schedule_complete`` applies."""


# -- initialization --------------------------------------------------------------------------


class Spawn(_Model):
    """Place the humanoid: at a position, or next to an object (facing it by default)."""

    position: Optional[Vec2] = Field(
        None,
        description="World (x, y) of the root (m); the pose stands on the floor. Default: a clip-frame pose's own root "
        "position, else the origin.",
    )
    heading: Optional[Finite] = Field(
        None, description="World heading (rad, 0 = facing +x). Default: facing the object with `near`, else the pose's own (stand: 0)."
    )
    pose: Pose = Field("stand", description="stand (the rest pose, standing) or a clip frame {clip, time}.")
    near: Optional[AnyRef] = Field(None, description="Spawn next to this scene object instead of at `position`.")
    distance: Annotated[float, Field(gt=0, le=20, allow_inf_nan=False)] = Field(
        0.4, description="With `near`: gap between the root and the edge of the object's footprint (m)."
    )
    bearing: Optional[Finite] = Field(
        None,
        description="With `near`: world direction from the object to the spawn point (rad); default: toward the origin "
        "(+x when the object is at the origin).",
    )

    @model_validator(mode="after")
    def _placement(self):
        if self.near is not None and self.position is not None:
            raise located_error("Spawn", [(("position",), "give either position or near, not both", list(self.position))])
        if self.near is None and self.bearing is not None:
            raise located_error("Spawn", [(("bearing",), "bearing applies only with near", self.bearing)])
        return self


class Initialization(_Model):
    """How a unit starts: from the previous unit's final state, or a (re)spawn; and the skill's memory."""

    from_previous: Optional[bool] = Field(
        None,
        description="Start from the previous unit's final state (the default for every unit after the first; the "
        "first unit spawns standing at the origin unless `spawn` says otherwise).",
    )
    spawn: Optional[Spawn] = Field(None, description="Reset the humanoid to this state before the unit (objects stay as they are).")
    memory: Optional[Literal["reset", "keep", "random"]] = Field(
        None,
        description="The skill's history (past poses and the previous action): reset = filled with the unit's initial "
        "state; keep = carried over from the previous unit; random = random samples, as training's random starts. "
        "Default: keep after from_previous, reset after a spawn.",
    )

    @model_validator(mode="after")
    def _consistent(self):
        if self.from_previous and self.spawn is not None:
            raise located_error("Initialization", [(("spawn",), "give either from_previous: true or spawn, not both", None)])
        if self.memory == "keep" and not self.starts_from_previous:
            raise located_error("Initialization", [(("memory",), "keep needs from_previous (a spawn starts a new history)", "keep")])
        return self

    @property
    def starts_from_previous(self) -> bool:
        """Whether the unit starts from the previous unit's final state (False: it spawns)."""
        return self.from_previous if self.from_previous is not None else self.spawn is None

    @property
    def resolved_memory(self) -> str:
        return self.memory or ("keep" if self.starts_from_previous else "reset")


class Retry(_Model):
    """Run a failed unit again, up to ``retry`` more times, each from its initialization."""

    retry: Annotated[int, Field(ge=1, le=100)] = Field(description="Extra attempts.")


OnFailure = Annotated[
    Union[Annotated[Literal["abort", "skip"], Tag("string")], Annotated[Retry, Tag("mapping")]],
    Discriminator(_type_tag, custom_error_type="on_failure", custom_error_message="expected abort, skip or {retry: n}"),
]


# -- task units ------------------------------------------------------------------------------


class TaskUnit(_Model):
    """``T_i = (Initialization, Condition, Terminate)`` plus the skill it runs, a name and a failure policy."""

    name: Optional[Text] = Field(None, description="Unit name (unique in the program), used in logs and recordings.")
    skill: str = Field(description="The skill that runs the unit.")
    initialization: Initialization = Field(default_factory=Initialization, description="How the unit starts.")
    condition: _Model = Field(description="The skill's condition.")
    terminate: Terminate = Field(description="When the unit ends: a predicate, or any/all of several.")
    on_failure: OnFailure = Field(
        "abort", description="On a failure (a fall, divergence, a timeout predicate): abort the program, skip to the next unit, or {retry: n}."
    )

    @model_validator(mode="after")
    def _schedule(self):
        if self.skill not in SCHEDULED_SKILLS:
            bad = [loc for loc, p in iter_predicates(self.terminate) if isinstance(p, ScheduleComplete)]
            if bad:
                msg = f"{self.skill} has no schedule to complete; use duration, never or a task predicate"
                raise located_error("TaskUnit", [(("terminate",) + loc + ("kind",), msg, "schedule_complete") for loc in bad])
        return self


_SCHEDULE_END = Field(default_factory=ScheduleComplete, description="When the unit ends (default: the schedule is complete).")


class TrackingUnit(TaskUnit):
    skill: Literal["tracking"] = "tracking"
    condition: TrackingCondition = Field(description="The reference clip (a time range of it, at a playback speed).")
    terminate: Terminate = _SCHEDULE_END


class TextToMotionUnit(TaskUnit):
    skill: Literal["text_to_motion"] = "text_to_motion"
    condition: TextToMotionCondition = Field(description="One prompt, or arm and body prompts.")


class VRTrackingUnit(TaskUnit):
    skill: Literal["vr_tracking"] = "vr_tracking"
    condition: VRTrackingCondition = Field(description="The head and hands trajectory source.")
    terminate: Terminate = _SCHEDULE_END


class InbetweeningUnit(TaskUnit):
    skill: Literal["inbetweening"] = "inbetweening"
    condition: InbetweeningCondition = Field(description="Keyframes with time offsets.")
    terminate: Terminate = _SCHEDULE_END


class SceneInteractionUnit(TaskUnit):
    skill: Literal["scene_interaction"] = "scene_interaction"
    condition: SceneInteractionCondition = Field(description="The object and the scheduled target poses with durations.")
    terminate: Terminate = _SCHEDULE_END


class PathFollowUnit(TaskUnit):
    skill: Literal["path_follow"] = "path_follow"
    condition: PathFollowCondition = Field(description="Waypoints, a path marker, or a target to generate a path toward; speed and acceleration limits.")


class StrikeUnit(TaskUnit):
    skill: Literal["strike"] = "strike"
    condition: StrikeCondition = Field(description="The target and kick or push.")


class PickUpUnit(TaskUnit):
    skill: Literal["pick_up"] = "pick_up"
    condition: PickUpCondition = Field(description="The box to pick up.")


class CarryToUnit(TaskUnit):
    skill: Literal["carry_to"] = "carry_to"
    condition: CarryToCondition = Field(description="The target (object or position) and the path limits.")


class PutDownUnit(TaskUnit):
    skill: Literal["put_down"] = "put_down"
    condition: PutDownCondition = Field(description="The target platform (and placement on it).")


UNIT_CLASSES: dict[str, type[TaskUnit]] = {
    "tracking": TrackingUnit, "text_to_motion": TextToMotionUnit, "vr_tracking": VRTrackingUnit,
    "inbetweening": InbetweeningUnit, "scene_interaction": SceneInteractionUnit, "path_follow": PathFollowUnit,
    "strike": StrikeUnit, "pick_up": PickUpUnit, "carry_to": CarryToUnit, "put_down": PutDownUnit,
}
CONDITION_CLASSES: dict[str, type[_Model]] = {s: c.model_fields["condition"].annotation for s, c in UNIT_CLASSES.items()}
assert tuple(UNIT_CLASSES) == SKILLS

AnyTaskUnit = Annotated[
    Union[
        TrackingUnit, TextToMotionUnit, VRTrackingUnit, InbetweeningUnit, SceneInteractionUnit,
        PathFollowUnit, StrikeUnit, PickUpUnit, CarryToUnit, PutDownUnit,
    ],
    Field(discriminator="skill"),
]


# -- the program -----------------------------------------------------------------------------


def _scene_kinds(data: Any) -> Optional[dict[str, str]]:
    """name -> kind of the scene objects in raw or validated program data; None if unreadable."""
    scene = data.get("scene", {}) if isinstance(data, dict) else getattr(data, "scene", None)
    if isinstance(scene, Scene):
        return {o.name: o.kind for o in scene.objects}
    if scene is None:
        return {}
    objects = scene.get("objects", []) if isinstance(scene, dict) else None
    if not isinstance(objects, list):
        return None
    out: dict[str, str] = {}
    for o in objects:
        if isinstance(o, BaseModel):
            o = o.model_dump()
        if isinstance(o, dict) and isinstance(o.get("name"), str) and isinstance(o.get("kind"), str):
            out.setdefault(o["name"], o["kind"])
    return out


class Program(_Model):
    """A skill program: ``Seq(T_1..T_N)`` over a scene."""

    name: Text = Field(description="Program name.")
    description: str = Field("", description="What the program does, in words.")
    scene: Scene = Field(default_factory=Scene, description="Objects of the world besides the humanoid and the floor.")
    units: list[AnyTaskUnit] = Field(min_length=1, description="The task units, run in order (the program's Seq).")

    _source_path: Optional[Path] = PrivateAttr(None)
    _source_name: Optional[str] = PrivateAttr(None)  # the file name errors give (as the loader was given it)
    _positions: dict[tuple, tuple[int, int]] = PrivateAttr(default_factory=dict)  # data path -> (line, column)

    @model_validator(mode="wrap")
    @classmethod
    def _with_scene(cls, data: Any, handler):
        token = _SCENE.set(_scene_kinds(data))
        try:
            return handler(data)
        finally:
            _SCENE.reset(token)

    @model_validator(mode="after")
    def _sequence(self):
        errors: list[tuple[tuple, str, Any]] = []
        first = self.units[0].initialization
        if first.from_previous:
            errors.append((("units", 0, "initialization", "from_previous"),
                           "the first unit has no previous unit; use spawn (or leave initialization out)", True))
        elif first.memory == "keep":
            errors.append((("units", 0, "initialization", "memory"), "the first unit has no previous unit to keep memory from", "keep"))
        seen: dict[str, int] = {}
        held: Optional[str] = None
        for i, unit in enumerate(self.units):
            if unit.name is not None:
                if unit.name in seen:
                    errors.append((("units", i, "name"), f"duplicate unit name {unit.name!r} (also units[{seen[unit.name]}])", unit.name))
                seen.setdefault(unit.name, i)
            if isinstance(unit, PickUpUnit):
                held = unit.condition.object
            elif isinstance(unit, (CarryToUnit, PutDownUnit)) and unit.condition.object is None and held is None:
                errors.append((("units", i, "condition", "object"), f"missing; {unit.skill} needs the box (no earlier pick_up unit to take it from)", None))
        if errors:
            raise located_error("Program", errors)
        return self

    def __eq__(self, other: object) -> bool:
        """Equal content (the file a program was loaded from does not count)."""
        if not isinstance(other, Program):
            return NotImplemented
        return type(self) is type(other) and self.__dict__ == other.__dict__

    @property
    def source_path(self) -> Optional[Path]:
        """The file the program was loaded from (relative clip files resolve against its folder), if any."""
        return self._source_path

    def location(self, path: tuple) -> Optional[str]:
        """``file:line:col`` of the value at ``path`` (``("units", 1, "condition", "clip")``) in the
        text the program was parsed from; None for a program built in code or a defaulted field."""
        pos = self._positions.get(tuple(path))
        return f"{self._source_name}:{pos[0]}:{pos[1]}" if pos is not None and self._source_name else None

    def held_object(self, index: int) -> Optional[str]:
        """The box a carry_to/put_down unit at ``index`` handles: its own ``object`` or the latest pick_up's."""
        unit = self.units[index]
        own = getattr(unit.condition, "object", None)
        if own is not None:
            return own
        for u in reversed(self.units[:index]):
            if isinstance(u, PickUpUnit):
                return u.condition.object
        return None

    @property
    def skills(self) -> list[str]:
        """The skills the program uses, in first-use order."""
        return list(dict.fromkeys(u.skill for u in self.units))


# -- the language over the registered skills -----------------------------------------------------


def registered_units() -> tuple[type[TaskUnit], ...]:
    """Unit models of registered skills that the language does not define itself (a new skill's own)."""
    from ..skills import skills

    known = set(UNIT_CLASSES.values())
    return tuple(s.unit_model for _, s in sorted(skills().items()) if s.unit_model not in known)


def program_model() -> type[Program]:
    """:class:`Program` over the language's units and every registered skill's unit model
    (what the loader validates against and ``hetskills schema`` writes)."""
    extra = registered_units()
    return _program_with(extra) if extra else Program


@lru_cache(maxsize=8)
def _program_with(extra: tuple[type[TaskUnit], ...]) -> type[Program]:
    for unit in extra:
        tag = unit.model_fields["skill"].annotation
        if getattr(tag, "__origin__", None) is not Literal:
            raise TypeError(f"{unit.__name__}.skill must be a Literal of the skill's name (the units' discriminator)")
    units = Annotated[Union[(*UNIT_CLASSES.values(), *extra)], Field(discriminator="skill")]
    field = Program.model_fields["units"]
    return create_model("Program", __base__=Program, units=(list[units], Field(min_length=1, description=field.description)))
