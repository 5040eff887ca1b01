"""Shared pieces of the skill-program models: the base model, located errors, field types and
scene references (checked against the scene of the :class:`~.models.Program` being validated)."""

from __future__ import annotations

from contextvars import ContextVar
from typing import Annotated, Any, Literal, Optional, Union

from pydantic import BaseModel, ConfigDict, Discriminator, Field, Tag, ValidationError
from pydantic.functional_validators import AfterValidator
from pydantic_core import InitErrorDetails, PydanticCustomError

from ..character.skeleton import BODY_NAMES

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
