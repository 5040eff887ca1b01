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
"""

from __future__ import annotations

from contextvars import ContextVar
from pathlib import Path
from typing import Annotated, Any, Literal, Optional, Union

from pydantic import BaseModel, ConfigDict, Discriminator, Field, PrivateAttr, Tag, ValidationError, model_validator
from pydantic.functional_validators import AfterValidator
from pydantic_core import InitErrorDetails, PydanticCustomError

from ..character.skeleton import BODY_NAMES
from ..sim.scene import Scene

__all__ = [
    "SKILLS", "SCHEDULED_SKILLS", "CONDITION_CLASSES", "UNIT_CLASSES",
    "Program", "TaskUnit", "AnyTaskUnit", "Initialization", "Spawn", "ClipFrame", "RelativeLocation", "Retry",
    "TrackingCondition", "TextToMotionCondition", "VRTrackingCondition", "Keyframe", "InbetweeningCondition",
    "InteractionTarget", "SceneInteractionCondition", "PathFollowCondition", "StrikeCondition",
    "PickUpCondition", "CarryToCondition", "PutDownCondition",
    "TrackingUnit", "TextToMotionUnit", "VRTrackingUnit", "InbetweeningUnit", "SceneInteractionUnit",
    "PathFollowUnit", "StrikeUnit", "PickUpUnit", "CarryToUnit", "PutDownUnit",
    "Terminate", "Timeout", "Duration", "Reached", "Lifted", "Placed", "KnockedDown", "ScheduleComplete",
    "Never", "AnyOf", "AllOf", "iter_predicates", "located_error",
]

# -- shared field types ----------------------------------------------------------------------

Finite = Annotated[float, Field(allow_inf_nan=False)]
Seconds = Annotated[float, Field(gt=0, le=86400, allow_inf_nan=False)]
ClipTime = Annotated[float, Field(ge=0, allow_inf_nan=False)]
Frames = Annotated[int, Field(ge=1, le=100_000)]
Vec2 = tuple[Finite, Finite]
Vec3 = tuple[Finite, Finite, Finite]
Point = Annotated[list[Finite], Field(min_length=2, max_length=3)]
Text = Annotated[str, Field(min_length=1)]
MaxSpeed = Annotated[float, Field(gt=0, le=5.0, allow_inf_nan=False)]
MaxAcceleration = Annotated[float, Field(gt=0, le=2.0, allow_inf_nan=False)]
BodyName = Literal[BODY_NAMES]  # type: ignore[valid-type]

SKILLS: tuple[str, ...] = (
    "tracking", "text_to_motion", "vr_tracking", "inbetweening", "scene_interaction",
    "path_follow", "strike", "pick_up", "carry_to", "put_down",
)
"""Every skill of the paper, by the name a unit's ``skill`` takes."""

SCHEDULED_SKILLS: frozenset[str] = frozenset({"tracking", "vr_tracking", "inbetweening", "scene_interaction", "path_follow"})
"""Skills whose condition is a finite schedule (a clip, keyframes, targets, a timed path): ``schedule_complete`` applies."""


class _Model(BaseModel):
    # Instances passed into a Program (the builder) are re-validated there, so the scene
    # reference checks run on them too.
    model_config = ConfigDict(extra="forbid", revalidate_instances="always")


def located_error(title: str, errors: list[tuple[tuple, str, Any]]) -> ValidationError:
    """A ValidationError with one ``(loc, message, input)`` per problem; raised inside a
    validator, pydantic prefixes each loc with the location of the model being validated."""
    return ValidationError.from_exception_data(
        title,
        [InitErrorDetails(type=PydanticCustomError("program", "{msg}", {"msg": m}), loc=loc, input=i) for loc, m, i in errors],
    )


# -- scene references --------------------------------------------------------------------------

# name -> kind of the objects of the scene of the Program being validated (None outside one).
_SCENE: ContextVar[Optional[dict[str, str]]] = ContextVar("hetskills_program_scene", default=None)

_ARTICLE = {"box": "a box", "platform": "a platform", "chair": "a chair", "strike_target": "a strike_target", "path_marker": "a path_marker"}


def _ref_check(kinds: tuple[str, ...]):
    def check(name: str) -> str:
        scene = _SCENE.get()
        if scene is None:
            return name
        if name not in scene:
            listing = ", ".join(scene) if scene else "the scene has no objects"
            raise PydanticCustomError("scene_ref", "{msg}", {"msg": f"{name!r} is not an object of the scene ({listing})"})
        if kinds and scene[name] not in kinds:
            wanted = " or ".join(_ARTICLE[k] for k in kinds)
            fitting = [n for n, k in scene.items() if k in kinds]
            listing = ", ".join(fitting) if fitting else "the scene has none"
            raise PydanticCustomError(
                "scene_ref_kind", "{msg}", {"msg": f"{name!r} is {_ARTICLE.get(scene[name], scene[name])}, expected {wanted} ({listing})"}
            )
        return name

    return check


def _ref(description: str, *kinds: str):
    return Annotated[str, Field(min_length=1, description=description), AfterValidator(_ref_check(kinds))]


AnyRef = _ref("Name of a scene object.")
BoxRef = _ref("Name of a box of the scene.", "box")
PlatformRef = _ref("Name of a platform of the scene.", "platform")
SeatRef = _ref("Name of a chair or platform of the scene.", "chair", "platform")
StrikeTargetRef = _ref("Name of a strike_target of the scene.", "strike_target")
PathMarkerRef = _ref("Name of a path_marker of the scene.", "path_marker")


def _type_tag(v: Any) -> Optional[str]:
    """Tag of a str | list | mapping union member, chosen by the input's type."""
    if isinstance(v, str):
        return "string"
    if isinstance(v, (list, tuple)):
        return "list"
    if isinstance(v, (dict, BaseModel)):
        return "mapping"
    return None


class RelativeLocation(_Model):
    """A point given relative to a scene object, in the object's frame."""

    object: AnyRef
    offset: Vec2 = Field(
        (0.0, 0.0),
        description="(dx, dy) from the object's position in its own frame (m): x forward (for a chair, the direction a "
        "sitter faces), y to the left.",
    )


Location = Annotated[
    Union[
        Annotated[AnyRef, Tag("string")],
        Annotated[Point, Tag("list")],
        Annotated[RelativeLocation, Tag("mapping")],
    ],
    Discriminator(
        _type_tag,
        custom_error_type="location",
        custom_error_message="expected an object name, a point [x, y] or [x, y, z], or a mapping {object, offset}",
    ),
]


# -- clip references -------------------------------------------------------------------------


class _ClipSource(_Model):
    clip: Optional[Text] = Field(None, description="Id of a clip of the motion library (see `hetskills data list`).")
    file: Optional[Text] = Field(None, description="A motion clip file (.npz MotionClip or .bvh), relative to the program file.")

    @model_validator(mode="after")
    def _one_source(self):
        if self.clip is not None and self.file is not None:
            raise located_error(type(self).__name__, [(("file",), "give either clip or file, not both", self.file)])
        if self.clip is None and self.file is None:
            raise located_error(type(self).__name__, [((), "expected a clip id (clip) or a clip file (file)", None)])
        return self


class ClipFrame(_ClipSource):
    """One frame of a motion clip, used as a pose."""

    time: ClipTime = Field(0.0, description="Time of the frame in the clip (s).")


Pose = Annotated[
    Union[Annotated[Literal["stand"], Tag("string")], Annotated[ClipFrame, Tag("mapping")]],
    Discriminator(_type_tag, custom_error_type="pose", custom_error_message="expected 'stand' or a clip frame {clip, time}"),
]


class _Playback(_ClipSource):
    start: ClipTime = Field(0.0, description="Start of the played range in the clip (s).")
    end: Optional[Annotated[float, Field(gt=0, allow_inf_nan=False)]] = Field(
        None, description="End of the played range in the clip (s); default: the clip's end."
    )
    speed: Annotated[float, Field(gt=0, le=4.0, allow_inf_nan=False)] = Field(1.0, description="Playback speed (x real time).")
    align: Literal["character", "world"] = Field(
        "character",
        description="character: the clip's root path is moved and turned so that its frame at `start` sits at the "
        "character's root position and heading when the unit starts; world: played where it was recorded.",
    )

    @model_validator(mode="after")
    def _range(self):
        if self.end is not None and self.end <= self.start:
            raise located_error(type(self).__name__, [(("end",), f"expected end > start ({self.start:g} s), got {self.end:g}", self.end)])
        return self


# -- conditions ------------------------------------------------------------------------------


class TrackingCondition(_Playback):
    """Motion tracking: follow a reference clip (a time range of it, at a playback speed)."""


class VRTrackingCondition(_Playback):
    """VR tracking: follow head and both-hand trajectories (the Head, L_Hand and R_Hand bodies of
    the source); the rest of the body is the skill's own. ``file`` may also be a .npz with ``fps``
    and ``head``, ``left_hand``, ``right_hand`` arrays (T, 7): position xyz (m), quaternion wxyz."""


class TextToMotionCondition(_Model):
    """Text-to-motion: one prompt for both parts, or separate arm and body prompts."""

    prompt: Optional[Text] = Field(None, description="Prompt for both parts (arm and body).")
    arm_prompt: Optional[Text] = Field(None, description="Prompt for the arm part (overrides `prompt` for the arms).")
    body_prompt: Optional[Text] = Field(None, description="Prompt for the body part (overrides `prompt` for the body).")

    @model_validator(mode="after")
    def _both_parts(self):
        if self.arm is None or self.body is None:
            missing = "arm_prompt" if self.arm is None else "body_prompt"
            raise located_error("TextToMotionCondition", [((), f"expected prompt, or both arm_prompt and body_prompt ({missing} is missing)", None)])
        return self

    @property
    def arm(self) -> Optional[str]:
        return self.arm_prompt if self.arm_prompt is not None else self.prompt

    @property
    def body(self) -> Optional[str]:
        return self.body_prompt if self.body_prompt is not None else self.prompt


class Keyframe(ClipFrame):
    """An in-betweening target: a clip frame to be matched at a time offset."""

    offset: Seconds = Field(
        description="Time after the previous keyframe (the unit start for the first) at which the character should match "
        "this pose (s); the skill was trained on offsets of 5-30 frames (0.17-1 s)."
    )
    position: Optional[Vec2] = Field(
        None,
        description="World (x, y) of the keyframe's root (m). Default: the keyframes are moved and turned as a group so "
        "that the first one's root sits at the character's root at the unit start.",
    )
    heading: Optional[Finite] = Field(None, description="World heading of the keyframe's root (rad); default as for `position`.")


class InbetweeningCondition(_Model):
    """Motion in-betweening: reach sparse keyframe poses at given time offsets."""

    keyframes: list[Keyframe] = Field(min_length=1, description="Keyframes in time order.")


InteractionPose = Literal["turn", "sit", "stand", "lie"]


class InteractionTarget(_Model):
    """One target of a human-scene interaction schedule."""

    pose: Annotated[
        Union[Annotated[InteractionPose, Tag("string")], Annotated[ClipFrame, Tag("mapping")]],
        Discriminator(_type_tag, custom_error_type="pose", custom_error_message="expected turn, sit, stand, lie or a clip frame {clip, time}"),
    ] = Field(
        description="turn: standing just in front of the object, back to it (ready to sit); sit: seated on it; stand: "
        "stood up in front of it; lie: lying on it; or a clip frame (e.g. of a SAMP clip) placed by `offset`/`heading`."
    )
    duration: Seconds = Field(description="Time given to reach this target after the previous one (s); a repeated pose holds it.")
    offset: Optional[Vec3] = Field(
        None, description="Root position in the object's frame (m); default: the named pose's own. Required for a clip frame."
    )
    heading: Optional[Finite] = Field(None, description="Root heading relative to the object's forward direction (rad).")

    @model_validator(mode="after")
    def _clip_needs_offset(self):
        if isinstance(self.pose, ClipFrame) and self.offset is None:
            raise located_error("InteractionTarget", [((), "expected offset: a clip-frame pose needs its root position in the object's frame", None)])
        return self


class SceneInteractionCondition(_Model):
    """Human-scene interaction: a schedule of target poses relative to an object, each with a duration."""

    object: SeatRef
    schedule: list[InteractionTarget] = Field(min_length=1, description="Target poses in order.")


def _max_speed():
    return Field(1.5, description="Top speed of the generated path target (m/s); at most 5 m/s as in the paper.")


def _max_acceleration():
    return Field(1.0, description="Acceleration limit of the generated path target (m/s^2); at most 2 m/s^2 as in the paper.")


class PathFollowCondition(_Model):
    """Path follow: waypoints (given, or a path_marker's), or a path generated toward a target."""

    waypoints: Optional[Annotated[list[Vec2], Field(min_length=1)]] = Field(None, description="World (x, y) waypoints in order (m).")
    path: Optional[PathMarkerRef] = Field(None, description="A path_marker of the scene whose points are the waypoints.")
    target: Optional[Location] = Field(None, description="Generate a path from the current position to this location.")
    shape: Literal["straight", "random"] = Field(
        "straight", description="Generated path (with `target`): straight, or a random smooth path as in training (seeded)."
    )
    max_speed: MaxSpeed = _max_speed()
    max_acceleration: MaxAcceleration = _max_acceleration()

    @model_validator(mode="after")
    def _one_path(self):
        given = [k for k in ("waypoints", "path", "target") if getattr(self, k) is not None]
        if len(given) != 1:
            loc = (given[1],) if len(given) > 1 else ()
            raise located_error("PathFollowCondition", [(loc, "expected exactly one of waypoints, path or target", None)])
        if self.shape != "straight" and self.target is None:
            raise located_error("PathFollowCondition", [(("shape",), "shape applies only to a path generated toward a target", self.shape)])
        return self


class StrikeCondition(_Model):
    """Strike: approach a target and knock it over, kicking or pushing."""

    target: StrikeTargetRef
    style: Literal["kick", "push"] = Field(description="kick: with the legs; push: with both hands.")


class PickUpCondition(_Model):
    """Pick-up: approach a box and lift it with both hands."""

    object: BoxRef


class CarryToCondition(_Model):
    """Carry-to: keep holding the box while following a path generated to the target."""

    object: Optional[BoxRef] = Field(None, description="The box carried; default: the object of the latest pick_up unit.")
    target: Location = Field(description="Where to carry it: an object (e.g. the target platform), a point, or a point relative to an object.")
    max_speed: MaxSpeed = _max_speed()
    max_acceleration: MaxAcceleration = _max_acceleration()


class PutDownCondition(_Model):
    """Put-down: place the box on a target platform and release it."""

    object: Optional[BoxRef] = Field(None, description="The box held; default: the object of the latest pick_up unit.")
    target: PlatformRef
    placement: Optional[Vec2] = Field(
        None,
        description="(dx, dy) of the box centre from the centre of the platform's top, in the platform's frame (m); "
        "default: wherever on the top the skill puts it.",
    )


# -- terminate predicates --------------------------------------------------------------------


class _Predicate(_Model):
    kind: str

    def __or__(self, other: "_Predicate") -> "AnyOf":
        """``a | b``: ends when either holds (nested ``any`` flattened)."""
        return AnyOf(of=[*(self.of if isinstance(self, AnyOf) else [self]), other])

    def __and__(self, other: "_Predicate") -> "AllOf":
        """``a & b``: ends when both hold (nested ``all`` flattened)."""
        return AllOf(of=[*(self.of if isinstance(self, AllOf) else [self]), other])


class Timeout(_Predicate):
    """The unit fails once it has run this long (a failure; see ``on_failure``)."""

    kind: Literal["timeout"] = "timeout"
    seconds: Seconds = Field(description="Time limit (s).")


class Duration(_Predicate):
    """The unit ends (successfully) after this long."""

    kind: Literal["duration"] = "duration"
    seconds: Seconds = Field(description="Duration (s).")


class Reached(_Predicate):
    """A body is within ``radius`` (horizontally) of a target for ``frames`` consecutive control frames."""

    kind: Literal["reached"] = "reached"
    target: Location = Field(description="An object (its position), a point, or a point relative to an object.")
    radius: Annotated[float, Field(gt=0, le=100, allow_inf_nan=False)] = Field(0.3, description="Horizontal distance (m).")
    frames: Frames = Field(1, description="Consecutive control frames (30 Hz).")
    body: BodyName = Field("Pelvis", description="The body measured (an SMPL body name).")


class Lifted(_Predicate):
    """A box is held up: its lowest corner at least ``height`` above where it rested at the unit start."""

    kind: Literal["lifted"] = "lifted"
    object: BoxRef
    height: Annotated[float, Field(gt=0, le=3, allow_inf_nan=False)] = Field(0.3, description="Lift (m).")
    frames: Frames = Field(10, description="Consecutive control frames (30 Hz).")


class Placed(_Predicate):
    """A box rests on a platform (and, with ``released``, neither hand touches it)."""

    kind: Literal["placed"] = "placed"
    object: BoxRef
    on: PlatformRef
    frames: Frames = Field(10, description="Consecutive control frames (30 Hz).")
    released: bool = Field(True, description="Also require both hands to have let go of the box.")


class KnockedDown(_Predicate):
    """A strike target is tilted at least ``angle`` from upright."""

    kind: Literal["knocked_down"] = "knocked_down"
    object: StrikeTargetRef
    angle: Annotated[float, Field(gt=0, le=180, allow_inf_nan=False)] = Field(
        78.0, description="Tilt from upright (degrees); the strike task counts about 78 degrees as knocked over."
    )
    frames: Frames = Field(10, description="Consecutive control frames (30 Hz) it stays down.")


class ScheduleComplete(_Predicate):
    """The condition's schedule has played to its end: the tracking/VR clip range, the last
    keyframe or interaction target, the end of a timed path."""

    kind: Literal["schedule_complete"] = "schedule_complete"


class Never(_Predicate):
    """Runs until the program is stopped from outside (Ctrl-C, the caller, an episode limit)."""

    kind: Literal["never"] = "never"


class AnyOf(_Predicate):
    """Ends when any of the predicates holds (the first that holds names the end)."""

    kind: Literal["any"] = "any"
    of: list["Terminate"] = Field(min_length=1, description="Predicates.")


class AllOf(_Predicate):
    """Ends when all of the predicates hold at once."""

    kind: Literal["all"] = "all"
    of: list["Terminate"] = Field(min_length=1, description="Predicates.")


Terminate = Annotated[
    Union[Timeout, Duration, Reached, Lifted, Placed, KnockedDown, ScheduleComplete, Never, AnyOf, AllOf],
    Field(discriminator="kind"),
]
AnyOf.model_rebuild()
AllOf.model_rebuild()


def iter_predicates(pred: _Predicate, loc: tuple = ()):
    """``(loc, predicate)`` for ``pred`` and every predicate nested in it, depth first."""
    yield loc, pred
    if isinstance(pred, (AnyOf, AllOf)):
        for i, p in enumerate(pred.of):
            yield from iter_predicates(p, loc + ("of", i))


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
