"""Build programs in Python: the same :class:`~.models.Program` the YAML loader produces.

Functional form::

    from hetskills_runtime.program.builder import *

    prog = program(
        "pick_and_place",
        scene=scene(platform("table", [1.0, 0, 0], size=(0.6, 0.8, 0.5)), box("box1", [1.0, 0, 0.65]),
                    platform("desk", [3.5, 2.5, 0])),
        units=seq(
            pick_up("box1", init=spawn(near="table"), until=lifted("box1", height=0.3, frames=10) | timeout(20)),
            carry_to("desk", object="box1", until=reached("desk", radius=1.0) | timeout(30)),
            put_down("desk", object="box1", until=placed("box1", on="desk")),
        ),
    )

Fluent form: ``ProgramBuilder("demo").tracking("bn1_walk_normal_001").tracking("bn1_bow_normal_001").build()``.

Every skill function takes the unit's common keywords: ``until`` (the terminate predicate;
required for skills without a schedule), ``init`` (an :class:`Initialization`, a
:class:`Spawn` or :func:`from_previous`), ``memory``, ``name`` and ``on_failure`` (``"abort"``,
``"skip"`` or an int n for ``{retry: n}``). Scene references are checked by :func:`program`.
"""

from __future__ import annotations

from typing import Any, Iterable, Optional, Sequence, Union

from ..sim.scene import Box, Chair, PathMarker, Platform, Scene, StrikeTarget
from .models import (
    UNIT_CLASSES, AllOf, AnyOf, CarryToCondition, ClipFrame, Duration, InbetweeningCondition, Initialization,
    InteractionTarget, Keyframe, KnockedDown, Lifted, Never, PathFollowCondition, PickUpCondition, Placed, Program,
    PutDownCondition, Reached, RelativeLocation, Retry, SceneInteractionCondition, ScheduleComplete, Spawn,
    StrikeCondition, TaskUnit, TextToMotionCondition, Timeout, TrackingCondition, VRTrackingCondition,
)

__all__ = [
    "program", "seq", "ProgramBuilder",
    "tracking", "text_to_motion", "vr_tracking", "inbetweening", "keyframe", "scene_interaction", "pose_target",
    "path_follow", "strike", "pick_up", "carry_to", "put_down",
    "spawn", "from_previous", "clip_frame", "relative",
    "timeout", "duration", "reached", "lifted", "placed", "knocked_down", "schedule_complete", "never", "any_of", "all_of",
    "scene", "box", "platform", "chair", "strike_target", "path_marker",
]


def _given(**kwargs: Any) -> dict[str, Any]:
    """Only the keywords actually given (None = leave the model's default)."""
    return {k: v for k, v in kwargs.items() if v is not None}


# -- initialization, locations, poses --------------------------------------------------------


def spawn(position: Optional[Sequence[float]] = None, heading: Optional[float] = None, *, pose: Union[str, ClipFrame, None] = None,
          near: Optional[str] = None, distance: Optional[float] = None, bearing: Optional[float] = None) -> Spawn:
    """A spawn: at ``position`` (x, y) with ``heading``, or ``near`` an object; ``pose`` 'stand' or :func:`clip_frame`."""
    return Spawn(**_given(position=tuple(position) if position is not None else None, heading=heading, pose=pose,
                          near=near, distance=distance, bearing=bearing))


def from_previous(memory: Optional[str] = None) -> Initialization:
    """Start from the previous unit's final state (written out, as ``from_previous: true``)."""
    return Initialization(**_given(from_previous=True, memory=memory))


def clip_frame(clip: Optional[str] = None, time: float = 0.0, *, file: Optional[str] = None) -> ClipFrame:
    return ClipFrame(**_given(clip=clip, file=file), time=time)


def relative(object: str, dx: float = 0.0, dy: float = 0.0) -> RelativeLocation:
    """A point (dx, dy) from ``object`` in the object's frame (x forward, y left)."""
    return RelativeLocation(object=object, offset=(dx, dy))


def _init(init: Union[Initialization, Spawn, None], memory: Optional[str]) -> Optional[Initialization]:
    if init is None:
        return Initialization(memory=memory) if memory is not None else None
    if isinstance(init, Spawn):
        return Initialization(**_given(spawn=init, memory=memory))
    if isinstance(init, Initialization):
        return init.model_copy(update={"memory": memory}) if memory is not None else init
    raise TypeError(f"init must be an Initialization, a Spawn or from_previous(), got {type(init).__name__}")


def _unit(skill: str, condition: Any, until: Any, init: Any, memory: Optional[str], name: Optional[str],
          on_failure: Union[str, int, Retry, None]) -> TaskUnit:
    cls = UNIT_CLASSES[skill]
    if until is None and cls.model_fields["terminate"].is_required():
        raise TypeError(f"{skill}() needs until=: a terminate predicate (e.g. duration(5), never(), or a task predicate)")
    if isinstance(on_failure, int) and not isinstance(on_failure, bool):
        on_failure = Retry(retry=on_failure)
    return cls(**_given(name=name, initialization=_init(init, memory), condition=condition, terminate=until, on_failure=on_failure))


# -- skills ----------------------------------------------------------------------------------


def tracking(clip: Optional[str] = None, *, file: Optional[str] = None, start: Optional[float] = None, end: Optional[float] = None,
             speed: Optional[float] = None, align: Optional[str] = None, blend_in: Optional[float] = None, until=None, init=None,
             memory=None, name=None, on_failure=None) -> TaskUnit:
    """Track a library clip (or clip ``file``), optionally a time range at a playback speed, blending in from the
    character's own pose over ``blend_in`` seconds."""
    cond = TrackingCondition(**_given(clip=clip, file=file, start=start, end=end, speed=speed, align=align, blend_in=blend_in))
    return _unit("tracking", cond, until, init, memory, name, on_failure)


def vr_tracking(clip: Optional[str] = None, *, file: Optional[str] = None, start: Optional[float] = None, end: Optional[float] = None,
                speed: Optional[float] = None, align: Optional[str] = None, until=None, init=None, memory=None, name=None,
                on_failure=None) -> TaskUnit:
    """Follow the head and hands of a clip (or a head/hands trajectory file)."""
    cond = VRTrackingCondition(**_given(clip=clip, file=file, start=start, end=end, speed=speed, align=align))
    return _unit("vr_tracking", cond, until, init, memory, name, on_failure)


def text_to_motion(prompt: Optional[str] = None, *, arm: Optional[str] = None, body: Optional[str] = None, until=None, init=None,
                   memory=None, name=None, on_failure=None) -> TaskUnit:
    """Text-to-motion with one prompt, or separate ``arm``/``body`` prompts."""
    cond = TextToMotionCondition(**_given(prompt=prompt, arm_prompt=arm, body_prompt=body))
    return _unit("text_to_motion", cond, until, init, memory, name, on_failure)


def keyframe(clip: Optional[str] = None, time: float = 0.0, offset: float = 0.5, *, file: Optional[str] = None,
             position: Optional[Sequence[float]] = None, heading: Optional[float] = None) -> Keyframe:
    return Keyframe(**_given(clip=clip, file=file, position=tuple(position) if position is not None else None, heading=heading),
                    time=time, offset=offset)


def inbetweening(*keyframes: Keyframe, until=None, init=None, memory=None, name=None, on_failure=None) -> TaskUnit:
    """Reach the keyframes (see :func:`keyframe`) at their time offsets."""
    return _unit("inbetweening", InbetweeningCondition(keyframes=list(keyframes)), until, init, memory, name, on_failure)


def pose_target(pose: Union[str, ClipFrame], duration: float, *, offset: Optional[Sequence[float]] = None,
                heading: Optional[float] = None) -> InteractionTarget:
    """One interaction target: 'turn', 'sit', 'stand', 'lie' or a :func:`clip_frame`, reached in ``duration`` s."""
    return InteractionTarget(pose=pose, duration=duration, **_given(offset=tuple(offset) if offset is not None else None, heading=heading))


def scene_interaction(object: str, *schedule: InteractionTarget, until=None, init=None, memory=None, name=None,
                      on_failure=None) -> TaskUnit:
    """Interact with ``object`` through a schedule of :func:`pose_target` s."""
    cond = SceneInteractionCondition(object=object, schedule=list(schedule))
    return _unit("scene_interaction", cond, until, init, memory, name, on_failure)


def path_follow(target=None, *, waypoints: Optional[Iterable[Sequence[float]]] = None, path: Optional[str] = None,
                shape: Optional[str] = None, max_speed: Optional[float] = None, max_acceleration: Optional[float] = None,
                until=None, init=None, memory=None, name=None, on_failure=None) -> TaskUnit:
    """Follow ``waypoints``, a scene ``path`` marker, or a path generated toward ``target``."""
    cond = PathFollowCondition(**_given(
        target=target, waypoints=[tuple(w) for w in waypoints] if waypoints is not None else None, path=path,
        shape=shape, max_speed=max_speed, max_acceleration=max_acceleration,
    ))
    return _unit("path_follow", cond, until, init, memory, name, on_failure)


def strike(target: str, style: str, *, until=None, init=None, memory=None, name=None, on_failure=None) -> TaskUnit:
    """Knock ``target`` over with a ``kick`` or a ``push``."""
    return _unit("strike", StrikeCondition(target=target, style=style), until, init, memory, name, on_failure)


def pick_up(object: str, *, until=None, init=None, memory=None, name=None, on_failure=None) -> TaskUnit:
    """Pick up the box ``object``."""
    return _unit("pick_up", PickUpCondition(object=object), until, init, memory, name, on_failure)


def carry_to(target, *, object: Optional[str] = None, max_speed: Optional[float] = None, max_acceleration: Optional[float] = None,
             until=None, init=None, memory=None, name=None, on_failure=None) -> TaskUnit:
    """Carry the held box (or ``object``) to ``target``: an object, a point or :func:`relative`."""
    cond = CarryToCondition(**_given(object=object, target=target, max_speed=max_speed, max_acceleration=max_acceleration))
    return _unit("carry_to", cond, until, init, memory, name, on_failure)


def put_down(target: str, *, object: Optional[str] = None, placement: Optional[Sequence[float]] = None, until=None, init=None,
             memory=None, name=None, on_failure=None) -> TaskUnit:
    """Put the held box (or ``object``) down on the platform ``target`` (at ``placement`` on its top)."""
    cond = PutDownCondition(**_given(object=object, target=target, placement=tuple(placement) if placement is not None else None))
    return _unit("put_down", cond, until, init, memory, name, on_failure)


# -- terminate predicates --------------------------------------------------------------------


def timeout(seconds: float) -> Timeout:
    """Fail the unit after ``seconds``."""
    return Timeout(seconds=seconds)


def duration(seconds: float) -> Duration:
    """End the unit (successfully) after ``seconds``."""
    return Duration(seconds=seconds)


def reached(target, radius: Optional[float] = None, frames: Optional[int] = None, body: Optional[str] = None) -> Reached:
    return Reached(**_given(target=target, radius=radius, frames=frames, body=body))


def lifted(object: str, height: Optional[float] = None, frames: Optional[int] = None) -> Lifted:
    return Lifted(**_given(object=object, height=height, frames=frames))


def placed(object: str, on: str, frames: Optional[int] = None, released: Optional[bool] = None) -> Placed:
    return Placed(**_given(object=object, on=on, frames=frames, released=released))


def knocked_down(object: str, angle: Optional[float] = None, frames: Optional[int] = None) -> KnockedDown:
    return KnockedDown(**_given(object=object, angle=angle, frames=frames))


def schedule_complete() -> ScheduleComplete:
    return ScheduleComplete()


def never() -> Never:
    return Never()


def any_of(*predicates) -> AnyOf:
    """Ends when any predicate holds (also ``a | b``)."""
    return AnyOf(of=list(predicates))


def all_of(*predicates) -> AllOf:
    """Ends when all predicates hold (also ``a & b``)."""
    return AllOf(of=list(predicates))


# -- scene and program -----------------------------------------------------------------------


def box(name: str, position: Sequence[float], **kw: Any) -> Box:
    return Box(name=name, position=tuple(position), **kw)


def platform(name: str, position: Sequence[float], **kw: Any) -> Platform:
    return Platform(name=name, position=tuple(position), **kw)


def chair(name: str, position: Sequence[float], **kw: Any) -> Chair:
    return Chair(name=name, position=tuple(position), **kw)


def strike_target(name: str, position: Sequence[float], **kw: Any) -> StrikeTarget:
    return StrikeTarget(name=name, position=tuple(position), **kw)


def path_marker(name: str, points: Iterable[Sequence[float]], **kw: Any) -> PathMarker:
    return PathMarker(name=name, points=[tuple(p) for p in points], **kw)


def scene(*objects) -> Scene:
    return Scene(objects=list(objects))


def seq(*units: Union[TaskUnit, Iterable[TaskUnit]]) -> list[TaskUnit]:
    """The program's unit sequence ``Seq(T_1..T_N)``; nested sequences are flattened."""
    out: list[TaskUnit] = []
    for u in units:
        if isinstance(u, TaskUnit):
            out.append(u)
        elif isinstance(u, (list, tuple)):
            out.extend(seq(*u))
        else:
            raise TypeError(f"seq() takes task units (or lists of them), got {type(u).__name__}")
    return out


def program(name: str, *, units: Iterable[TaskUnit], scene: Optional[Scene] = None, description: Optional[str] = None) -> Program:
    """The :class:`Program`; validates scene references and sequence rules (pydantic ValidationError)."""
    return Program(**_given(name=name, description=description, scene=scene), units=seq(*units))


class ProgramBuilder:
    """Fluent form: every skill function is a method that appends its unit and returns the builder."""

    def __init__(self, name: str, scene: Optional[Scene] = None, description: Optional[str] = None):
        self.name, self.scene, self.description = name, scene, description
        self.units: list[TaskUnit] = []

    def add(self, *units: Union[TaskUnit, Iterable[TaskUnit]]) -> "ProgramBuilder":
        self.units.extend(seq(*units))
        return self

    def object(self, *objects) -> "ProgramBuilder":
        """Add scene objects (:func:`box`, :func:`platform`, ...)."""
        self.scene = Scene(objects=[*(self.scene.objects if self.scene else []), *objects])
        return self

    def build(self) -> Program:
        return program(self.name, units=self.units, scene=self.scene, description=self.description)


def _fluent(fn):
    def method(self: ProgramBuilder, *args: Any, **kwargs: Any) -> ProgramBuilder:
        return self.add(fn(*args, **kwargs))

    method.__name__, method.__doc__ = fn.__name__, fn.__doc__
    return method


for _fn in (tracking, text_to_motion, vr_tracking, inbetweening, scene_interaction, path_follow, strike, pick_up, carry_to, put_down):
    setattr(ProgramBuilder, _fn.__name__, _fluent(_fn))
del _fn
