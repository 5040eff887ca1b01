"""Terminate predicates (``Terminate_i`` of a task unit): when a unit ends, and whether it failed."""

from __future__ import annotations

from typing import Annotated, Literal, Union

from pydantic import Field

from .common import BodyName, BoxRef, Frames, Location, PlatformRef, Seconds, StrikeTargetRef, _Model

__all__ = [
    "Terminate", "Timeout", "Duration", "Reached", "Lifted", "Placed", "KnockedDown", "ScheduleComplete",
    "Never", "AnyOf", "AllOf", "iter_predicates",
]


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
