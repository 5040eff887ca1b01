"""The offline planner: a Standardized Task Description (the paper's prompt format) to a program,
deterministically, with no model.

Each block's header names the skill (``Pick-up Skill`` -> ``pick_up``; ``Pick-and-Place Skill``
expands to pick_up, carry_to and put_down); each sentence of its Initialization, Condition
and Terminate fields must match one of the forms listed in :data:`FORMS` for that field.
Object mentions resolve to scene objects (:mod:`.scene_refs`), quoted text becomes
text-to-motion prompts, clip ids (tracking, VR tracking, in-betweening keyframes) or a recorded
head/hands file, "N seconds" a duration, "several consecutive frames" a frame count and
"until the episode is externally stopped" ``never``. What the sentences leave open is filled by
the conventions below (speeds, timeouts, where "in front of" is), so equal descriptions give
equal programs. A sentence that matches no form is an error that quotes it, says where it is
and lists the forms that field accepts.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Optional, Union

from pydantic import ValidationError

from ..program.models import Program, program_model
from ..sim.scene import Scene
from .scene_refs import ORDINALS, MentionError, SceneRefs, words
from .task_description import Block, Sentence, TaskDescription, TaskDescriptionError, parse_task_description

# -- conventions for what a description leaves open --------------------------------------------

WALK_SPEED = 1.2  # m/s, path_follow
CARRY_SPEED = 1.0  # m/s, carry_to: slower with a box
SEVERAL_FRAMES = 10  # "for several consecutive frames" (30 Hz: a third of a second)
REACHED_FRAMES = 5  # a goal counts as reached after this many consecutive frames inside its radius
NEIGHBORHOOD_RADIUS = 1.0  # m: "the neighborhood / vicinity of X"
KNOCKED_DOWN_FRAMES = 15  # "remains in a knocked-down orientation"
# A unit whose goal never comes fails after this long instead of running forever.
TIMEOUT_S = {"pick_up": 20.0, "carry_to": 30.0, "put_down": 20.0, "path_follow": 30.0, "strike": 20.0}
POSE_DURATION_S = {"turn": 1.5, "sit": 2.0, "stand": 2.0, "lie": 2.0}

SKILL_WORDS: dict[str, str] = {
    "pick up": "pick_up", "pickup": "pick_up", "carry to": "carry_to", "carry": "carry_to", "put down": "put_down",
    "place": "put_down", "pick and place": "pick_and_place", "path follow": "path_follow", "path following": "path_follow",
    "locomotion": "path_follow", "walk": "path_follow", "human scene interaction": "scene_interaction",
    "scene interaction": "scene_interaction", "interaction": "scene_interaction", "strike": "strike",
    "text to motion": "text_to_motion", "motion tracking": "tracking", "tracking": "tracking",
    "vr tracking": "vr_tracking", "three point tracking": "vr_tracking", "3 point tracking": "vr_tracking",
    "motion in betweening": "inbetweening", "in betweening": "inbetweening", "motion inbetweening": "inbetweening",
    "inbetweening": "inbetweening",
}

_NUM = r"\d+(?:\.\d+)?"
_NUMBER = rf"({_NUM})"
_ORDINAL = "|".join(ORDINALS)

FORMS: dict[str, list[str]] = {
    "initialization": [
        "Spawn the humanoid at the scene origin.",
        "Spawn the humanoid next to <object> [with <box>].",
        "Use the final <skill> state as the initial state.",
        "Start from the final state of the <skill> skill (or the <unit> unit)[, with <box> on <platform>][, keeping its memory].",
        'Spawn the humanoid in the first frame (or the frame at <N> seconds) of the clip "<clip id>".',
    ],
    "terminate": [
        "End after <N> seconds.",
        "Continue until the episode is externally stopped.",
        "End when the humanoid [stably] lifts <box> [for several consecutive frames].",
        "End when the humanoid reaches the neighborhood (or vicinity) of <object>.",
        "End when the humanoid reaches the target location in front of <object>.",
        "End when <box> is successfully placed [on <platform>] [for several consecutive frames].",
        "End when the [full] interaction sequence (or schedule) is completed.",
        "End when <strike target> remains in a knocked-down orientation (or: is knocked down).",
        "End when the clip has played to the end (or: the last keyframe is reached).",
    ],
    "pick_up": ["Provide the box position [of <platform>]."],
    "carry_to": ["Generate and follow a path from the current position to (or toward) [the front of] <object> [while carrying <box>]."],
    "put_down": ["Provide the target platform position to the put-down policy.",
                 "Provide the [first|second|...] target placement position on <platform>."],
    "path_follow": ["Generate and follow a [straight] walking path toward a target location in front of <object>.",
                    "Generate and follow a [straight] walking path toward <object>."],
    "scene_interaction": ["Specify (or provide) a scheduled interaction (or inpainting target) sequence, including <pose>, "
                          "<pose> and <pose>[, and assign a duration to each target pose]; a pose is turning toward <object>, "
                          "sitting down [on <object>], holding the seated pose, standing up or lying down, each optionally "
                          "'for <N> seconds'."],
    "strike": ["Provide the <strike target> position[, and generate a full-body (kicking) or pushing striking motion ...]."],
    "text_to_motion": ['Set (or switch) the language embedding (or text prompt) to "<text>".', 'Set both prompts to "<text>".',
                       'Set the arm prompt to "<text>" and the body prompt to "<text>".'],
    "tracking": ['Track the clip "<clip id>".'],
    "vr_tracking": ['Follow the head and hands of the clip "<clip id>" [from <N> seconds][, aligned to the character (or the world)].',
                    'Follow the recorded head and hands in the file "<path>" [from <N> seconds][, aligned to the character (or the world)].'],
    "inbetweening": ['Reach the frames at <t1>, <t2>, ... and <tn> seconds of the clip "<clip id>", <dt> seconds apart'
                     '[, the first after <d0> seconds] (the first is <dt> seconds after the unit start by default).'],
    "pick_and_place": ["Reuse the same pick-up, carry-to, and put-down procedure for <box> by providing the <box> position, "
                       "the path from <platform> to <platform>, and the [first|second|...] target placement position."],
}


class PlanError(ValueError):
    """The description cannot be planned; one located line per problem."""

    def __init__(self, problems: list[str]):
        self.problems = problems
        super().__init__("\n".join(problems))


class _Unmapped(Exception):
    def __init__(self, sentence: Optional[Sentence], message: str):
        self.sentence, self.message = sentence, message


def skill_of(phrase: str) -> Optional[str]:
    """``"Pick-up Skill"`` -> ``pick_up``; None for words that name no skill."""
    key = " ".join(w for w in words(phrase.replace("-", " ")) if w not in {"skill", "the", "final", "state", "policy"}
                   and w not in ORDINALS)
    return SKILL_WORDS.get(key)


def _slug(text: str) -> str:
    return "_".join(words(text)) or "unit"


@dataclass
class _Unit:
    skill: str
    name: str
    data: dict[str, Any]  # the unit as program data (without name)


class _Planner:
    def __init__(self, desc: TaskDescription, scene: Scene, filename: str):
        self.desc, self.scene, self.filename = desc, scene, filename
        self.refs = SceneRefs(scene)
        self.units: list[_Unit] = []
        self.held: Optional[str] = None
        self.placements: list[tuple[dict, str, Optional[int]]] = []  # (put_down condition, platform, ordinal)

    # -- helpers ---------------------------------------------------------------------------------
    def _where(self, s: Optional[Sentence], block: Block) -> str:
        line = s.line if s is not None else block.line
        return f"{self.filename}:{line}"

    def _resolve(self, s: Sentence, mention: str, *kinds: str) -> str:
        try:
            return self.refs.resolve(mention, kinds)
        except MentionError as exc:
            raise _Unmapped(s, str(exc)) from None

    def _no_form(self, s: Sentence, forms_of: str, what: str) -> _Unmapped:
        forms = "; ".join(FORMS[forms_of])
        return _Unmapped(s, f"cannot map {what} {s.text!r}; it maps: {forms}")

    def _front(self, name: str) -> Union[str, dict]:
        offset = self.refs.front_offset(name)
        return name if offset is None else {"object": name, "offset": list(offset)}

    def _label_object(self, block: Block, *kinds: str) -> Optional[str]:
        if block.label is None:
            return None
        try:
            return self.refs.resolve(block.label, kinds)
        except MentionError:
            return None

    def _add(self, skill: str, base_name: str, data: dict) -> None:
        taken = {u.name for u in self.units}
        name, k = base_name, 2
        while name in taken:
            name, k = f"{base_name}_{k}", k + 1
        self.units.append(_Unit(skill, name, data))

    # -- fields shared by every skill -------------------------------------------------------------
    def initialization(self, block: Block, skill: str) -> Optional[dict]:
        s = block.fields.get("initialization")
        if s is None:
            return None
        text = s.plain
        if re.fullmatch(r"spawn the humanoid at the (?:scene )?origin", text):
            return {"spawn": {"position": [0.0, 0.0], "heading": 0.0}}
        m = re.fullmatch(r"spawn the humanoid (?:next to|near|beside) (?P<obj>.+?)(?: with (?P<box>.+))?", text)
        if m:
            near = self._resolve(s, m["obj"])
            if m["box"]:
                self._check_rests(s, self._resolve(s, m["box"], "box"), near)
            return {"spawn": {"near": near}}
        m = re.fullmatch(rf'spawn the humanoid (?:in|at) the (?:first frame|frame at {_NUMBER} seconds?) of the clip "q"', text)
        if m:
            return {"spawn": {"pose": {"clip": s.quoted[0], "time": float(m[1]) if m[1] else 0.0}}}
        keep = r"(?:,? keeping (?:its|the skill's|the) memory)?"
        m = re.fullmatch(rf"(?:use|start from) the final (?P<skill>.+?) state(?: as the initial state)?{keep}", text) or re.fullmatch(
            rf"(?:use|start from) the final state of (?P<skill>.+?)(?:, with (?P<box>.+?) on (?P<on>.+?))?{keep}", text
        )
        if m:
            if not self.units:
                raise _Unmapped(s, f"{s.text!r}: the first unit has no previous state to start from; spawn the humanoid instead")
            previous = self.units[-1]
            named_unit = re.sub(r"\s+(?:unit|skill)$", "", re.sub(r"^the\s+", "", m["skill"])).replace(" ", "_") == previous.name
            named = skill_of(m["skill"])
            if not named_unit and named is not None and named != previous.skill and not (named == "pick_and_place" and previous.skill == "put_down"):
                raise _Unmapped(s, f"{s.text!r}: the previous unit is {previous.name!r} ({previous.skill}), not a {named} unit")
            if m.groupdict().get("box"):
                self._check_rests(s, self._resolve(s, m["box"], "box"), self._resolve(s, m["on"], "platform"))
            if "keeping" in text:
                return {"from_previous": True, "memory": "keep"}
            return None  # units after the first start from the previous unit's final state by default
        raise self._no_form(s, "initialization", "the initialization")

    def _check_rests(self, s: Sentence, box: str, platform: str) -> None:
        if self.refs.get(platform).kind == "platform" and not self.refs.rests_on(box, platform):
            raise _Unmapped(s, f"{s.text!r}: in the scene, {box} does not rest on {platform}")

    def terminate(self, block: Block, skill: str, *, on: Optional[str] = None) -> dict:
        s = block.fields.get("terminate")
        if s is None:
            raise _Unmapped(None, f"{block.header!r} has no Terminate: field; it maps: " + "; ".join(FORMS["terminate"]))
        text = s.plain
        m = re.fullmatch(rf"end after {_NUMBER} seconds?", text)
        if m:
            return {"kind": "duration", "seconds": float(m[1])}
        if re.fullmatch(r"(?:continue|run) until the episode is (?:externally )?stopped", text):
            return {"kind": "never"}
        if re.fullmatch(r"end when the (?:full |whole |entire )?(?:interaction )?(?:sequence|schedule) is (?:completed?|finished)", text) or \
                re.fullmatch(r"end when the (?:clip has played to (?:the|its) end|last keyframe is reached)", text):
            return {"kind": "schedule_complete"}
        m = re.fullmatch(r"end when the humanoid (?:stably )?lifts (?P<box>.+?)(?P<several> for several consecutive frames)?", text)
        if m:
            return self._with_timeout(skill, {"kind": "lifted", "object": self._resolve(s, m["box"], "box"), "frames": SEVERAL_FRAMES})
        m = re.fullmatch(r"end when the humanoid reaches the (?:neighborhood|neighbourhood|vicinity) of (?P<obj>.+)", text)
        if m:
            target = self._resolve(s, m["obj"])
            return self._with_timeout(skill, {"kind": "reached", "target": target, "radius": NEIGHBORHOOD_RADIUS, "frames": REACHED_FRAMES})
        m = re.fullmatch(r"end when the humanoid reaches the (?:target )?(?:location|spot|position) in front of (?P<obj>.+)", text)
        if m:
            target = self._front(self._resolve(s, m["obj"]))
            return self._with_timeout(skill, {"kind": "reached", "target": target, "frames": REACHED_FRAMES})
        m = re.fullmatch(r"end when (?P<box>.+?) is successfully placed(?: on (?P<on>.+?))?(?: for several consecutive frames)?", text)
        if m:
            platform = self._resolve(s, m["on"], "platform") if m["on"] else on
            if platform is None:
                raise _Unmapped(s, f"{s.text!r}: say where the box is placed (on <platform>)")
            pred = {"kind": "placed", "object": self._resolve(s, m["box"], "box"), "on": platform, "frames": SEVERAL_FRAMES}
            return self._with_timeout(skill, pred)
        m = re.fullmatch(r"end when (?P<obj>.+?) (?:remains in a knocked[- ]down orientation|is knocked (?:down|over))", text)
        if m:
            pred = {"kind": "knocked_down", "object": self._resolve(s, m["obj"], "strike_target")}
            if "remains" in text:
                pred["frames"] = KNOCKED_DOWN_FRAMES
            return self._with_timeout(skill, pred)
        raise self._no_form(s, "terminate", "the terminate condition")

    @staticmethod
    def _with_timeout(skill: str, predicate: dict) -> dict:
        if skill not in TIMEOUT_S:
            return predicate
        return {"kind": "any", "of": [predicate, {"kind": "timeout", "seconds": TIMEOUT_S[skill]}]}

    def _unit(self, init: Optional[dict], condition: dict, terminate: dict, skill: str) -> dict:
        data: dict[str, Any] = {"skill": skill}
        if init is not None:
            data["initialization"] = init
        data["condition"] = condition
        data["terminate"] = terminate
        return data

    def _condition(self, block: Block, skill: str) -> Sentence:
        s = block.fields.get("condition")
        if s is None:
            raise _Unmapped(None, f"{block.header!r} has no Condition: field; it maps: " + "; ".join(FORMS[skill]))
        return s

    def _form(self, block: Block, skill: str, what: str, pattern: str) -> tuple[Sentence, re.Match]:
        """The block's Condition sentence and its match of ``pattern``; else the located error listing the skill's forms."""
        s = self._condition(block, skill)
        m = re.fullmatch(pattern, s.plain)
        if not m:
            raise self._no_form(s, skill, f"the {what} condition")
        return s, m

    # -- one method per skill ---------------------------------------------------------------------
    def pick_up(self, block: Block) -> None:
        s, m = self._form(block, "pick_up", "pick-up", r"provide the (?P<box>.+?) position(?: (?:of|on|at) (?P<where>.+))?")
        box = self._label_object(block, "box") or self._box_at(s, m["box"], m["where"])
        init = self.initialization(block, "pick_up")
        self.held = box
        self._add("pick_up", f"pick_up_{box}", self._unit(init, {"object": box}, self.terminate(block, "pick_up"), "pick_up"))

    def _box_at(self, s: Sentence, box_mention: str, where: Optional[str]) -> str:
        if where is None:
            return self._resolve(s, box_mention, "box")
        platform = self._resolve(s, where, "platform")
        on = [o.name for o in self.scene.objects if o.kind == "box" and self.refs.rests_on(o.name, platform)]
        if len(on) != 1:
            raise _Unmapped(s, f"{s.text!r}: {len(on)} boxes rest on {platform} ({', '.join(on) or 'none'}); name the box")
        return on[0]

    def carry_to(self, block: Block) -> None:
        s, m = self._form(block, "carry_to", "carry-to",
                          r"generate and follow a path from the current position (?:to|toward|towards) (?:the front of )?(?P<target>.+?)"
                          r"(?: while carrying (?P<box>.+))?")
        box = self._label_object(block, "box") or (self._resolve(s, m["box"], "box") if m["box"] else self.held)
        if box is None:
            raise _Unmapped(s, f"{s.text!r}: no box is held (no pick-up before) and none is named")
        target = self._resolve(s, m["target"])
        init = self.initialization(block, "carry_to")
        condition = {"object": box, "target": self._front(target), "max_speed": CARRY_SPEED}
        self._add("carry_to", f"carry_{box}", self._unit(init, condition, self.terminate(block, "carry_to"), "carry_to"))

    def put_down(self, block: Block) -> None:
        s = self._condition(block, "put_down")
        text = s.plain
        m = re.fullmatch(r"provide the (?P<target>.+?) position to the put[- ]down policy", text)
        ordinal = None
        if not m:
            m = re.fullmatch(rf"provide the (?:(?P<ordinal>{_ORDINAL}) )?(?:target )?placement position on (?P<target>.+)", text)
            if m and m["ordinal"]:
                ordinal = ORDINALS[m["ordinal"]]
        if not m:
            raise self._no_form(s, "put_down", "the put-down condition")
        platform = self._resolve(s, m["target"], "platform")
        box = self._label_object(block, "box") or self.held
        if box is None:
            raise _Unmapped(s, f"{s.text!r}: no box is held (no pick-up before)")
        self._put_down_unit(block, box, platform, ordinal, self.initialization(block, "put_down"))

    def _put_down_unit(self, block: Block, box: str, platform: str, ordinal: Optional[int], init: Optional[dict] = None) -> None:
        condition = {"object": box, "target": platform}
        self.placements.append((condition, platform, ordinal))
        data = self._unit(init, condition, self.terminate(block, "put_down", on=platform), "put_down")
        self.held = None
        self._add("put_down", f"put_down_{box}", data)

    def path_follow(self, block: Block) -> None:
        s, m = self._form(block, "path_follow", "path-follow",
                          r"generate and follow a (?P<shape>straight |random )?(?:walking )?path (?:to|toward|towards) "
                          r"(?:(?:a |the )?target location in front of (?P<front>.+)|(?P<target>.+))")
        name = self._resolve(s, m["front"] or m["target"])
        condition: dict[str, Any] = {"target": self._front(name)}
        if m["shape"]:
            condition["shape"] = m["shape"].strip()
        condition["max_speed"] = WALK_SPEED
        init = self.initialization(block, "path_follow")
        self._add("path_follow", f"walk_to_{name}", self._unit(init, condition, self.terminate(block, "path_follow"), "path_follow"))

    def scene_interaction(self, block: Block) -> None:
        s, m = self._form(block, "scene_interaction", "interaction",
                          r"(?:specify|provide) a scheduled (?:interaction|inpainting target|target) sequence, including (?P<items>.+?)"
                          r"(?:,? (?:and )?(?:assign a duration to each target (?:pose|frame)|with a (?:specified )?duration for each "
                          r"target (?:pose|frame)))?")
        schedule, seat = [], None
        for item in re.split(r",\s*(?:and\s+)?|\s+and\s+", m["items"]):
            item = item.strip()
            dm = re.search(rf"\s+for {_NUMBER} seconds?$", item)
            if dm:
                item = item[: dm.start()]
            om = re.search(r"\s(?:toward|towards|on|onto|from|in front of|to face) (?P<obj>(?:the|a) .+)$", item)
            if om:
                seat = self._resolve(s, om["obj"], "chair", "platform")
            if re.match(r"(?:turning|turn)\b", item):
                pose = "turn"
            elif re.match(r"(?:sitting|sit)\b", item):
                pose = "sit"
            elif re.match(r"(?:standing|stand)\b", item):
                pose = "stand"
            elif re.match(r"(?:lying|lie)\b", item):
                pose = "lie"
            elif re.match(r"(?:holding|hold)\b", item) and schedule:
                pose = schedule[-1]["pose"]
            else:
                raise _Unmapped(s, f"{s.text!r}: cannot map the pose {item!r}; it maps turning, sitting down, holding the "
                                   "seated pose, standing up, lying down")
            if pose == "sit" and (not schedule or schedule[-1]["pose"] not in ("turn", "sit")):
                # Sitting needs the humanoid in front of the seat with its back to it.
                schedule.append({"pose": "turn", "duration": POSE_DURATION_S["turn"]})
            schedule.append({"pose": pose, "duration": float(dm[1]) if dm else POSE_DURATION_S[pose]})
        if seat is None:
            seat = self._resolve(s, "the seat", "chair")
        init = self.initialization(block, "scene_interaction")
        verb = "sit_on" if any(t["pose"] == "sit" for t in schedule) else "lie_on" if any(t["pose"] == "lie" for t in schedule) else "interact_with"
        condition = {"object": seat, "schedule": schedule}
        self._add("scene_interaction", f"{verb}_{seat}", self._unit(init, condition, self.terminate(block, "scene_interaction"), "scene_interaction"))

    def strike(self, block: Block) -> None:
        s, m = self._form(block, "strike", "strike", r"provide the (?P<target>.+?) position(?:,? and (?P<rest>.+))?")
        target = self._resolve(s, m["target"], "strike_target")
        rest = words(m["rest"] or "")
        style = "push" if ("push" in rest or "pushing" in rest or "hands" in rest) else "kick"
        init = self.initialization(block, "strike")
        data = self._unit(init, {"target": target, "style": style}, self.terminate(block, "strike"), "strike")
        self._add("strike", f"strike_{target}", data)

    def text_to_motion(self, block: Block) -> None:
        s = self._condition(block, "text_to_motion")
        text, quoted = s.plain, s.quoted
        condition: Optional[dict] = None
        if re.fullmatch(r'set the arm prompt to "q" and the body prompt to "q"', text):
            condition = {"arm_prompt": quoted[0], "body_prompt": quoted[1]}
        elif re.fullmatch(r'set both prompts to "q"', text):
            condition = {"arm_prompt": quoted[0], "body_prompt": quoted[0]}
        elif re.fullmatch(r'(?:set|switch|change) (?:the )?(?:language embedding|text prompt|prompt|text) to "q"', text):
            condition = {"prompt": quoted[0]}
        if condition is None:
            raise self._no_form(s, "text_to_motion", "the text-to-motion condition")
        self._labelled_unit(block, "text_to_motion", condition, "text_to_motion")

    def _labelled_unit(self, block: Block, skill: str, condition: dict, default_name: str) -> None:
        """A unit named after the block's label (``Wave`` -> ``wave``), else after ``default_name``."""
        init = self.initialization(block, skill)
        name = _slug(block.label) if block.label else _slug(default_name)
        self._add(skill, name, self._unit(init, condition, self.terminate(block, skill), skill))

    def tracking(self, block: Block) -> None:
        s, _ = self._form(block, "tracking", "tracking", r'(?:track|follow) the (?:reference )?clip "q"')
        self._labelled_unit(block, "tracking", {"clip": s.quoted[0]}, s.quoted[0])

    def vr_tracking(self, block: Block) -> None:
        s, m = self._form(block, "vr_tracking", "VR-tracking",
                          r'follow the (?:recorded )?head and (?:both )?hands (?:of the (?:reference )?(?P<clip>clip)|in the (?:recorded )?file) '
                          rf'"q"(?: from (?P<start>{_NUM}) seconds?)?(?:,? aligned (?:to|with) the (?P<align>character|world))?')
        source = s.quoted[0]
        condition = {"clip": source} if m["clip"] else {"file": source}
        if m["start"]:
            condition["start"] = float(m["start"])
        if m["align"]:
            condition["align"] = m["align"]
        self._labelled_unit(block, "vr_tracking", condition, source if m["clip"] else Path(source).stem)

    def inbetweening(self, block: Block) -> None:
        s, m = self._form(block, "inbetweening", "in-betweening",
                          rf'reach the (?:key)?frames? at (?P<times>{_NUM}(?:(?:,? and |, ){_NUM})*) seconds? of the clip "q"'
                          rf'(?:, (?P<dt>{_NUM}) seconds? apart)?(?:,? (?:the )?first(?: one)? after (?P<first>{_NUM}) seconds?)?')
        times = [float(t) for t in re.findall(_NUM, m["times"])]
        offsets = [m["first"] or m["dt"]] + [m["dt"]] * (len(times) - 1)
        if None in offsets:
            raise _Unmapped(s, f"{s.text!r}: say how far apart the frames are (', <dt> seconds apart')")
        clip = s.quoted[0]
        keyframes = [{"clip": clip, "time": t, "offset": float(o)} for t, o in zip(times, offsets)]
        self._labelled_unit(block, "inbetweening", {"keyframes": keyframes}, clip)

    def pick_and_place(self, block: Block) -> None:
        s, m = self._form(block, "pick_and_place", "pick-and-place",
                          r"reuse the same pick[- ]up, carry[- ]to,? and put[- ]down procedure for (?P<box>.+?) by providing "
                          r"(?P<box2>.+?) position, the path from (?P<src>.+?) to (?P<dst>.+?),? and the (?:(?P<ordinal>" + _ORDINAL + r") )?"
                          r"(?:target )?placement position(?: on (?P<on>.+))?")
        box = self._label_object(block, "box") or self._resolve(s, m["box"], "box")
        if self._resolve(s, m["box2"], "box") != box:
            raise _Unmapped(s, f"{s.text!r}: the procedure is for {box} but the position given is of {self._resolve(s, m['box2'], 'box')}")
        self._resolve(s, m["src"], "platform")
        platform = self._resolve(s, m["on"] or m["dst"], "platform")
        init = self.initialization(block, "pick_up")
        # The same procedure as the earlier boxes': the pick-up and carry-to units end as theirs do.
        self.held = box
        lifted = {"kind": "lifted", "object": box, "frames": SEVERAL_FRAMES}
        self._add("pick_up", f"pick_up_{box}", self._unit(init, {"object": box}, self._with_timeout("pick_up", lifted), "pick_up"))
        reached = {"kind": "reached", "target": platform, "radius": NEIGHBORHOOD_RADIUS, "frames": REACHED_FRAMES}
        carry = {"object": box, "target": self._front(platform), "max_speed": CARRY_SPEED}
        self._add("carry_to", f"carry_{box}", self._unit(None, carry, self._with_timeout("carry_to", reached), "carry_to"))
        self._put_down_unit(block, box, platform, ORDINALS[m["ordinal"]] if m["ordinal"] else None)

    # -- the whole description ---------------------------------------------------------------------
    def plan(self) -> list[dict]:
        problems = []
        for block in self.desc.blocks:
            skill = skill_of(block.skill_words)
            if skill is None:
                known = ", ".join(sorted({k.title() for k in SKILL_WORDS}))
                problems.append(f"{self._where(None, block)}: {block.header!r} names no skill the offline planner maps (it maps: {known})")
                continue
            try:
                getattr(self, skill)(block)
            except _Unmapped as exc:
                problems.append(f"{self._where(exc.sentence, block)}: {exc.message}")
        if problems:
            raise PlanError(problems)
        self._assign_placements()
        return [{"name": u.name, **u.data} for u in self.units]

    def _assign_placements(self) -> None:
        """Spread the boxes put down on one platform across its width, in order (or by their ordinals)."""
        by_platform: dict[str, list[tuple[dict, Optional[int]]]] = {}
        for condition, platform, ordinal in self.placements:
            by_platform.setdefault(platform, []).append((condition, ordinal))
        for platform, items in by_platform.items():
            spots = self.refs.placements(platform, len(items))
            for i, (condition, ordinal) in enumerate(items):
                k = ordinal - 1 if ordinal is not None and ordinal <= len(items) else i
                condition["placement"] = list(spots[k])


def plan_offline(text: str, *, scene: Optional[Scene] = None, name: Optional[str] = None, filename: str = "<prompt>") -> Program:
    """Plan a Standardized Task Description into a validated :class:`Program`; :class:`PlanError` if it cannot."""
    try:
        desc = parse_task_description(text, filename)
    except TaskDescriptionError as exc:
        raise PlanError(exc.problems) from None
    scene = scene or Scene()
    units = _Planner(desc, scene, filename).plan()
    data = {"name": name or _slug(desc.title or Path(filename).stem), "description": desc.description,
            "scene": scene.model_dump(mode="json"), "units": units}
    try:
        return program_model().model_validate(data)
    except ValidationError as exc:  # a planned program the models refuse is a planner bug or an odd scene: say so
        lines = [f"{filename}: the planned program is invalid at {'.'.join(map(str, e['loc']))}: {e['msg']}" for e in exc.errors()]
        raise PlanError(lines) from None


def plan_offline_file(path: Union[str, Path], *, scene: Optional[Scene] = None, name: Optional[str] = None) -> Program:
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise PlanError([f"{path}: cannot read the file: {getattr(exc, 'strerror', None) or exc}"]) from None
    return plan_offline(text, scene=scene, name=name or _slug(path.stem), filename=str(path))


__all__ = ["FORMS", "PlanError", "plan_offline", "plan_offline_file", "skill_of"]

