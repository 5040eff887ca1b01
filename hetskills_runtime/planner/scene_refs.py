"""Resolving the object mentions of a task description ("the first source table", "the target
desk", "Box 2") to the names of a scene's objects, and the places a planner derives from them.

A mention is matched word by word against the object names (``table1`` -> ``table``, ``1``;
``target_platform`` -> ``target``, ``platform``) and against the words for each object kind
(table, desk, platform -> platform; chair, seat -> chair; ...). The best-scoring objects win;
an ordinal ("first", "second") picks among them in scene order, otherwise the match must be
unique. Anything else is a :class:`MentionError` that lists the objects that were considered.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import Optional, Sequence

from ..sim.scene import Box, Chair, Platform, Scene, SceneObject

# Words that name an object kind; "object" alone fits any kind.
KIND_WORDS: dict[str, tuple[str, ...]] = {
    "box": ("box",), "crate": ("box",), "package": ("box",),
    "table": ("platform",), "desk": ("platform",), "platform": ("platform",), "shelf": ("platform",), "counter": ("platform",),
    "chair": ("chair",), "seat": ("chair",), "stool": ("chair",), "sofa": ("chair",), "bench": ("chair", "platform"),
    "target": ("strike_target",), "dummy": ("strike_target",), "pillar": ("strike_target",),
    "marker": ("path_marker",), "markers": ("path_marker",), "path": ("path_marker",),
    "object": ("box", "platform", "chair", "strike_target", "path_marker"),
}
ORDINALS = {"first": 1, "second": 2, "third": 3, "fourth": 4, "fifth": 5, "sixth": 6, "1st": 1, "2nd": 2, "3rd": 3, "4th": 4}
_FILLER = {"the", "a", "an", "of", "its", "their", "same", "nearby", "given"}

# Where a humanoid stands "in front of" an object: a platform's -x side (its own frame) at
# this gap from the edge; a chair's +x side (the way a sitter faces) at this distance.
PLATFORM_FRONT_GAP = 0.5
CHAIR_FRONT_DISTANCE = 0.8


class MentionError(ValueError):
    """A mention that names no object, or several."""


def words(text: str) -> list[str]:
    return re.findall(r"[a-z]+|\d+", text.lower().replace("_", " "))


@dataclass
class SceneRefs:
    scene: Scene

    def resolve(self, mention: str, kinds: Sequence[str] = ()) -> str:
        """The name of the object ``mention`` refers to; ``kinds`` restricts the candidates."""
        objects = [o for o in self.scene.objects if not kinds or o.kind in kinds]
        wanted = " or ".join(kinds) if kinds else "object"
        if not self.scene.objects:
            raise MentionError(f"{mention!r} needs a scene object, and the scene is empty (give one with --scene)")
        if not objects:
            raise MentionError(f"{mention!r}: the scene has no {wanted} ({self._listing(self.scene.objects)})")
        tokens = [w for w in words(mention) if w not in _FILLER]
        exact = [o for o in objects if "".join(words(o.name)) == "".join(tokens)]
        if len(exact) == 1:
            return exact[0].name
        ordinal = next((ORDINALS[w] for w in tokens if w in ORDINALS), None)
        tokens = [w for w in tokens if w not in ORDINALS]
        heads = [w for w in tokens if w in KIND_WORDS]
        if heads:  # the last kind word is the head noun: "the target desk" is a desk
            objects = [o for o in objects if o.kind in KIND_WORDS[heads[-1]] or heads[-1] in words(o.name)]
        if not objects:
            raise MentionError(f"{mention!r} names no {wanted} of the scene ({self._listing(self.scene.objects)})")
        scores = [self._score(o, tokens) for o in objects]
        best = max(scores)
        if best == 0:
            raise MentionError(f"{mention!r} names no {wanted} of the scene ({self._listing(objects)})")
        tops = [o for o, s in zip(objects, scores) if s == best]
        if ordinal is not None:
            if ordinal > len(tops):
                raise MentionError(f"{mention!r}: there is no {_ORDINAL_WORD.get(ordinal, ordinal)} of {self._listing(tops)}")
            return tops[ordinal - 1].name
        if len(tops) > 1:
            raise MentionError(f"{mention!r} could be any of {self._listing(tops)}; say which (first, second, ... or its name)")
        return tops[0].name

    @staticmethod
    def _score(obj: SceneObject, tokens: list[str]) -> int:
        name = set(words(obj.name))
        return 2 * len(name.intersection(tokens)) + sum(1 for w in tokens if obj.kind in KIND_WORDS.get(w, ()))

    @staticmethod
    def _listing(objects: Sequence[SceneObject]) -> str:
        return ", ".join(f"{o.name} ({o.kind})" for o in objects)

    def get(self, name: str) -> SceneObject:
        return next(o for o in self.scene.objects if o.name == name)

    def front_offset(self, name: str) -> Optional[tuple[float, float]]:
        """The offset (object frame) of the spot in front of the object; None where that is the object itself."""
        obj = self.get(name)
        if isinstance(obj, Platform):
            return (-round(obj.size[0] / 2 + PLATFORM_FRONT_GAP, 3), 0.0)
        if isinstance(obj, Chair):
            return (CHAIR_FRONT_DISTANCE, 0.0)
        return None

    def rests_on(self, box: str, platform: str) -> bool:
        """Whether the box's centre lies over the platform's top (in the platform's frame)."""
        b, p = self.get(box), self.get(platform)
        if not isinstance(b, Box) or not isinstance(p, Platform):
            return False
        dx, dy = b.position[0] - p.position[0], b.position[1] - p.position[1]
        c, s = math.cos(-p.yaw), math.sin(-p.yaw)
        lx, ly = c * dx - s * dy, s * dx + c * dy
        return abs(lx) <= p.size[0] / 2 and abs(ly) <= p.size[1] / 2 and b.position[2] >= p.position[2] + p.size[2] - 1e-6

    def placements(self, platform: str, count: int) -> list[tuple[float, float]]:
        """``count`` box places spread evenly across the platform's width (its local y), -y first."""
        width = self.get(platform).size[1]
        return [(0.0, round(-width / 2 + width * (i + 0.5) / count, 3)) for i in range(count)]


_ORDINAL_WORD = {v: k for k, v in ORDINALS.items() if not k[0].isdigit()}
