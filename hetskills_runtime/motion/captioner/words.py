"""Captioner, step 4: actions into deterministic sentences (see the package doc)."""

from __future__ import annotations

import hashlib

from ..clip import MotionClip
from .signals import (
    CaptionerConfig,
    DEFAULT_CONFIG,
    _SUBJECTS,
    _TRAVEL,
)
from .actions import (
    Action,
    Analysis,
    analyse,
)


# --- words ---------------------------------------------------------------------------------------

_DIRECTION_WORDS: dict[str, tuple[str, ...]] = {
    "forward": ("forward", "straight ahead", "ahead"),
    "backward": ("backwards", "backwards", "in reverse"),
    "left": ("sideways to the left", "to the left", "sideways to the left"),
    "right": ("sideways to the right", "to the right", "sideways to the right"),
    "forward-left": ("forward and to the left", "diagonally to the left", "ahead and to the left"),
    "forward-right": ("forward and to the right", "diagonally to the right", "ahead and to the right"),
    "backward-left": ("backwards and to the left", "diagonally back to the left", "back and to the left"),
    "backward-right": ("backwards and to the right", "diagonally back to the right", "back and to the right"),
}
_GAIT_VERBS = {"step": ("takes a few steps", "steps", "takes some slow steps"), "walk": ("walks", "walks", "moves"), "run": ("runs", "runs", "hurries")}
_POSTURE_PHRASES: dict[str, tuple[str, ...]] = {
    "stand": ("stands still", "stands in place", "stands"),
    "bend": ("bends forward", "leans forward", "bends over"),
    "crouch": ("crouches", "stays crouched", "squats down low"),
    "kneel": ("kneels", "kneels on the floor", "is on their knees"),
    "sit": ("sits", "sits on a seat", "stays seated"),
    "sit_ground": ("sits on the ground", "sits on the floor", "is sitting on the ground"),
    "all_fours": ("is on all fours", "stays on hands and knees", "kneels on all fours"),
    "lie": ("lies on the ground", "lies on the floor", "lies down on the ground"),
    "lie_raised": ("lies down", "lies stretched out", "reclines"),
    "lie_prone": ("lies face down on the ground", "lies on the stomach", "lies prone on the floor"),
    "lie_supine": ("lies on the back", "lies on the ground face up", "lies on the floor on the back"),
}
_EVENT_PHRASES: dict[str, tuple[str, ...]] = {
    "jump": ("jumps", "jumps up", "leaps"),
    "flip": ("does a flip", "flips over in the air", "does an acrobatic flip"),
    "arms_out": ("stretches both arms out to the sides", "holds the arms out to the sides", "stands with both arms spread out"),
    "push": ("pushes forward with both hands", "pushes something with both hands", "shoves forward with both arms"),
    "getup": ("gets up from the ground", "stands up from the floor", "gets back up on their feet"),
    "fall": ("falls down", "falls to the ground", "falls over"),
    "getdown": ("gets down on the ground", "lowers themselves to the floor", "goes down to the ground"),
    "liedown": ("lies down", "lies down on the ground", "lowers themselves to lie down"),
    "sitdown": ("sits down", "takes a seat", "sits down on a chair"),
    "standup": ("stands up", "rises to standing", "stands back up"),
    "standup_sit": ("stands up from the seat", "gets up from the chair", "rises from the seat"),
    "standup_crouch": ("stands back up", "rises from the crouch", "straightens up"),
    "crouchdown": ("crouches down", "squats down", "ducks down into a crouch"),
}


def _turn_words(a: Action, cfg: CaptionerConfig) -> tuple[str, ...]:
    deg = abs(a.degrees)
    if deg >= cfg.spin_degrees:
        return ("spins around", "turns a full circle", "spins in place")
    if deg >= cfg.turn_around_degrees:
        return ("turns around", "turns back", "turns around")
    return (f"turns {a.side}", f"turns to the {a.side}", f"turns {a.side}")


def _move_words(a: Action, cfg: CaptionerConfig) -> tuple[str, ...]:
    if a.gait in _TRAVEL:
        if a.after_turn == "around" and a.direction == "forward":
            back = {"step": "steps back", "walk": "walks back", "run": "runs back"}[a.gait]
            return (back, f"{back} the way they came", back)
        if a.after_turn == "side" and a.direction == "forward":
            verb = {"step": "stepping", "walk": "walking", "run": "running"}[a.gait]
            return (f"keeps {verb}", f"carries on {verb}", f"keeps {verb}")
        dirs = _DIRECTION_WORDS[a.direction]
        verbs = _GAIT_VERBS[a.gait]
        if a.posture == "crouch":
            return tuple(f"moves {d} in a crouch" for d in dirs)
        return tuple(f"{v} {d}" for v, d in zip(verbs, dirs))
    if a.gait == "move":
        if a.posture == "all_fours":
            return ("crawls on all fours", "crawls on hands and knees", "crawls along on all fours")
        return {
            "roll": ("rolls over on the ground", "rolls on the floor", "rolls over"),
            "crawl": ("crawls along the ground", "crawls on the floor", "crawls low along the ground"),
        }.get(a.detail, ("shifts around on the ground", "moves about on the floor", "shuffles along the ground"))
    if a.posture == "lie" and a.detail in ("raised", "prone", "supine"):
        return _POSTURE_PHRASES[f"lie_{a.detail}"]
    if a.posture == "sit_ground" and a.detail == "raised":
        return _POSTURE_PHRASES["sit"]
    return _POSTURE_PHRASES[a.posture]


def _raise_words(a: Action) -> tuple[str, ...]:
    if a.side == "both":
        return ("raises both hands", "lifts both arms up", "puts both hands up")
    return (f"raises the {a.side} hand", f"lifts the {a.side} arm up", f"puts the {a.side} hand up")


def phrases(action: Action, cfg: CaptionerConfig = DEFAULT_CONFIG) -> tuple[str, ...]:
    """Verb phrases (without subject) that can name ``action``."""
    if action.kind == "move":
        return _move_words(action, cfg)
    if action.kind == "turn":
        return _turn_words(action, cfg)
    if action.kind == "raise":
        return _raise_words(action)
    if action.kind == "getup" and action.detail == "raised":  # from a bed or a sofa, not the floor
        return _EVENT_PHRASES["standup"]
    if action.kind == "standup" and action.side in ("sit", "crouch"):
        return _EVENT_PHRASES[f"standup_{action.side}"]
    return _EVENT_PHRASES[action.kind]


_EVENT_SALIENCE = {"raise": 6.0, "push": 6.0, "crouchdown": 6.0, "arms_out": 5.0}


def _salience(a: Action, cfg: CaptionerConfig) -> float:
    if a.kind == "turn":  # a turn while walking matters less than getting up or falling
        return 4.0 + abs(a.degrees) / 90.0
    if a.kind != "move":
        return _EVENT_SALIENCE.get(a.kind, 10.0) + 0.01 * a.duration  # what a caption must not leave out
    if a.gait == "still" and a.posture in ("stand", "bend"):
        return a.duration * cfg.still_salience * (3.0 if a.posture == "bend" else 1.0)
    return a.duration


def clauses(analysis: Analysis, cfg: CaptionerConfig = DEFAULT_CONFIG, limit: int | None = None) -> list[Action]:
    """The actions a caption names: the most salient ``limit`` (default max_clauses), in time order."""
    limit = limit or cfg.max_clauses
    acts = list(analysis.actions)
    # A move right after a posture change it follows from reads better as part of it
    # ("gets up from the ground" says the person then stands).
    acts = [a for a in acts if not (a.kind == "move" and a.gait == "still" and _follows_change(a, acts))]
    if len(acts) > 1:
        rest = [a for a in acts if not (a.kind == "move" and a.gait == "still" and a.posture == "stand")]
        acts = rest or acts
    chosen = sorted(sorted(acts, key=lambda a: -_salience(a, cfg))[:limit], key=lambda a: (a.start, a.kind != "move"))
    out: list[Action] = []
    for a in chosen:
        if out and phrases(out[-1], cfg) == phrases(a, cfg):
            continue
        out.append(a)
    return out


_CHANGES = ("getup", "standup", "sitdown", "liedown", "fall", "getdown", "crouchdown")


def _follows_change(a: Action, acts: list[Action]) -> bool:
    """Whether ``a`` holds the posture a posture change just reached ("gets up" implies standing)."""
    if a.posture not in ("stand", "sit", "lie", "crouch"):
        return False
    return any(c.kind in _CHANGES and c.posture == a.posture and abs(c.end - 0.5 - a.start) < 0.6 for c in acts)


def _pick(options: tuple[str, ...], key: str) -> str:
    return options[int(hashlib.sha1(key.encode()).hexdigest()[:8], 16) % len(options)]


def _sentence(subject: str, verbs: list[str], key: str) -> str:
    if len(verbs) == 1:
        return f"{subject} {verbs[0]}"
    then = _pick((", then ", " and then ", ", then "), key)
    return f"{subject} {', '.join(verbs[:-1])}{then}{verbs[-1]}"


def caption_analysis(analysis: Analysis, clip_id: str, count: int = 3, cfg: CaptionerConfig = DEFAULT_CONFIG) -> list[str]:
    """``count`` distinct captions (2-4 sensible) for an analysed clip, deterministic per id."""
    full = clauses(analysis, cfg)
    if not full:
        return []
    short = clauses(analysis, cfg, limit=2 if len(full) > 2 else 1)
    seed = int(hashlib.sha1(clip_id.encode()).hexdigest()[:8], 16)
    out: list[str] = []
    for k in range(4 * count):
        use = short if (k % 3 == 2 and len(full) > 1) else full
        subject = _SUBJECTS[(seed + k) % len(_SUBJECTS)]
        verbs = [_pick(phrases(a, cfg), f"{clip_id}/{k}/{i}") if k else phrases(a, cfg)[0] for i, a in enumerate(use)]
        text = _sentence(subject, verbs, f"{clip_id}/{k}")
        if text not in out:
            out.append(text)
        if len(out) == count:
            break
    return out


def caption_clip(clip: MotionClip, clip_id: str | None = None, count: int = 3, cfg: CaptionerConfig = DEFAULT_CONFIG) -> list[str]:
    """Captions of what ``clip`` shows (``clip_id`` picks the wording; default the clip's name)."""
    return caption_analysis(analyse(clip, cfg), clip_id or clip.name, count, cfg)
