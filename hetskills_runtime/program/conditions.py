"""The skills' conditions (``Condition_i`` of a task unit), and the clip references they use."""

from __future__ import annotations

from typing import Annotated, Literal, Optional, Union

from pydantic import Discriminator, Field, Tag, model_validator

from .common import (
    BoxRef, ClipTime, Finite, Location, MaxAcceleration, MaxSpeed, PathMarkerRef, PlatformRef, SeatRef,
    Seconds, StrikeTargetRef, Text, Vec2, Vec3, _Model, _type_tag, located_error,
)

__all__ = [
    "ClipFrame", "TrackingCondition", "TextToMotionCondition", "VRTrackingCondition", "Keyframe", "InbetweeningCondition",
    "InteractionTarget", "SceneInteractionCondition", "PathFollowCondition", "StrikeCondition",
    "PickUpCondition", "CarryToCondition", "PutDownCondition",
]


# -- clip references -------------------------------------------------------------------------


class _ClipSource(_Model):
    clip: Optional[Text] = Field(None, description="Id of a clip of the motion library (see `hetskills data list`).")
    file: Optional[Text] = Field(None, description="A file instead of a library clip, relative to the program file: for vr_tracking a recorded head/hands .csv or .npz (docs/skills.md); other skills read library clips only.")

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

    blend_in: Annotated[float, Field(ge=0, le=5.0, allow_inf_nan=False)] = Field(
        0.0,
        description="Seconds over which the reference goes from the character's own pose and momentum into the clip, "
        "for a unit that starts from the previous unit's state (0: the clip from its first frame).",
    )
    reanchor: Optional[Annotated[float, Field(gt=0, le=0.5, allow_inf_nan=False)]] = Field(
        None,
        description="When the reference's root is more than this many metres (horizontally) from the character's, "
        "the rest of the clip is moved by that gap, so that only the pose is tracked, not the place: for a unit such as "
        "coming to a stop after a walk, where the character's momentum carries it past a clip that stands still. "
        "Default: off (the clip stays where `align` put it, and a character 0.5 m from it has lost it).",
    )


class VRTrackingCondition(_Playback):
    """VR tracking: follow head and both-hand trajectories (the Head, L_Hand and R_Hand bodies of
    the source); the rest of the body is the skill's own. ``file`` is recorded headset data, not a
    clip: a .npz with ``head``, ``left_hand``, ``right_hand`` arrays (T, 7) = position xyz (m),
    quaternion wxyz, and ``fps`` (or ``time`` (T,) s), or a .csv with a ``time,head_x,...,right_hand_qz``
    header (:mod:`hetskills_runtime.motion.three_point`; world frame, Z up). ``start``/``end`` are
    seconds from the file's first sample; ``align: character`` places its head at the character's."""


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
