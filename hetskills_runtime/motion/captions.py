"""Natural-language captions built from motion labels (the text side of text-to-motion).

Each content label has a few verb phrases ("walks backwards", "steps back"), each style a
few manner phrases ("looking tired", "in a tired way"); a clip's captions pair them with
varied subjects. The choice is deterministic per clip id, so a rebuild gives the same text.
"""

from __future__ import annotations

import hashlib

_SUBJECTS = ("a person", "someone", "the person", "a man", "a woman", "a character")

CONTENT_PHRASES: dict[str, tuple[str, ...]] = {
    "walk": ("walks forward", "walks", "takes a walk straight ahead"),
    "run": ("runs forward", "runs", "jogs quickly ahead"),
    "dash": ("dashes forward", "sprints ahead", "runs at full speed"),
    "walk-back": ("walks backwards", "steps backwards", "walks back"),
    "walk-left": ("walks to the left", "steps sideways to the left", "moves left"),
    "walk-right": ("walks to the right", "steps sideways to the right", "moves right"),
    "walk-turn-left": ("walks and turns left", "walks forward then turns to the left", "turns left while walking"),
    "walk-turn-right": ("walks and turns right", "walks forward then turns to the right", "turns right while walking"),
    "bow": ("bows", "bows politely", "bends forward in a bow"),
    "bye": ("waves goodbye", "says goodbye with a wave", "waves a hand to say bye"),
    "byebye": ("waves goodbye with both hands", "waves both hands to say bye-bye", "waves farewell enthusiastically"),
    "guide": ("guides someone with a hand gesture", "points the way with an arm", "gestures to show the way"),
    "respond": ("responds with a gesture", "reacts and answers someone", "nods and gestures in reply"),
    "call": ("calls someone over", "beckons someone to come", "waves someone closer"),
    "punch": ("throws a punch", "punches forward", "strikes with a fist"),
    "kick": ("kicks", "does a kick", "kicks forward with one leg"),
    "slash": ("slashes with a sword", "swings a blade", "makes a slashing attack"),
    "dance-short": ("dances", "does a short dance", "dances to music"),
    "dance-long": ("dances for a while", "does a long dance", "keeps dancing"),
    "wave-both-hands": ("waves both hands", "waves with both arms", "greets by waving both hands"),
    "wave-left-hand": ("waves the left hand", "waves with the left arm", "greets with the left hand"),
    "wave-right-hand": ("waves the right hand", "waves with the right arm", "greets with the right hand"),
    "raise-up-both-hands": ("raises both hands", "lifts both arms up", "puts both hands up in the air"),
    "raise-up-left-hand": ("raises the left hand", "lifts the left arm up", "puts the left hand up"),
    "raise-up-right-hand": ("raises the right hand", "lifts the right arm up", "puts the right hand up"),
    # DeepMimic clips
    "backflip": ("does a backflip", "performs a back flip", "flips backwards"),
    "cartwheel": ("does a cartwheel", "performs a cartwheel", "wheels sideways over the hands"),
    "crawl": ("crawls on hands and knees", "crawls forward", "moves forward on all fours"),
    "dance_a": ("dances", "does a dance", "dances energetically"),
    "dance_b": ("dances", "does a different dance", "dances in place"),
    "dance_spin": ("dances and spins", "spins while dancing", "does a spinning dance move"),
    "getup_facedown": ("gets up from lying face down", "stands up from the ground, starting face down", "pushes up off the floor and stands"),
    "getup_faceup": ("gets up from lying on the back", "stands up from the ground, starting face up", "rises from the floor to standing"),
    "jog": ("jogs", "jogs forward", "runs at an easy pace"),
    "jump": ("jumps", "jumps forward", "leaps with both feet"),
    "roll": ("rolls on the ground", "does a forward roll", "rolls over"),
    "sideflip": ("does a side flip", "flips sideways", "performs a side flip"),
    "spin": ("spins around", "turns a full circle", "spins in place"),
    "spinkick": ("does a spinning kick", "spins and kicks", "performs a spin kick"),
    "stealthy_walk": ("sneaks forward", "walks stealthily", "tiptoes forward quietly"),
    "zombie_walk": ("walks like a zombie", "shambles forward like a zombie", "staggers with arms out like a zombie"),
    "jumping_jacks": ("does jumping jacks", "jumps while swinging the arms up and down", "does star jumps"),
}

STYLE_PHRASES: dict[str, tuple[str, ...]] = {
    "normal": ("", "", "normally"),
    "happy": ("happily", "looking happy", "in a cheerful way"),
    "sad": ("sadly", "looking sad", "in a gloomy way"),
    "angry": ("angrily", "looking angry", "in a furious way"),
    "proud": ("proudly", "looking proud", "with a proud posture"),
    "not-confident": ("shyly", "without confidence", "looking unsure"),
    "masculinity": ("in a masculine way", "with a manly swagger", "in a macho style"),
    "masculine": ("in a masculine way", "with a manly swagger", "in a macho style"),
    "feminine": ("in a feminine way", "gracefully", "with a feminine style"),
    "childish": ("like a child", "in a childish way", "playfully like a kid"),
    "youthful": ("in a youthful way", "energetically like a young person", "with youthful energy"),
    "old": ("like an old person", "slowly like an elderly person", "with an aged gait"),
    "elderly": ("like an elderly person", "slowly like an old person", "with an aged posture"),
    "tired": ("looking tired", "wearily", "as if exhausted"),
    "exhausted": ("looking exhausted", "wearily", "as if worn out"),
    "active": ("actively", "energetically", "with lots of energy"),
    "musical": ("like in a musical", "theatrically", "with a musical flair"),
    "giant": ("like a giant", "with heavy giant steps", "in a lumbering giant style"),
    "chimpira": ("like a thug", "with a punk swagger", "in a delinquent style"),
}


def make_captions(clip_id: str, content: str, style: str | None = None, count: int = 4) -> list[str]:
    """``count`` distinct captions for a clip of ``content`` performed in ``style`` (fewer
    only when the phrase tables run out of combinations)."""
    if content not in CONTENT_PHRASES:
        raise KeyError(f"no caption phrases for content '{content}'")
    if style is not None and style not in STYLE_PHRASES:
        raise KeyError(f"no caption phrases for style '{style}'")
    seed = int(hashlib.sha1(clip_id.encode()).hexdigest()[:8], 16)
    verbs = CONTENT_PHRASES[content]
    manners = STYLE_PHRASES[style] if style else ("",)
    # Every (verb, manner) pair in a clip-specific order, then again with other subjects.
    pairs = [(v, m) for m in manners for v in verbs]
    order = sorted(range(len(pairs)), key=lambda i: hashlib.sha1(f"{clip_id}/{i}".encode()).digest())
    captions: list[str] = []
    for k in range(len(pairs) * len(_SUBJECTS)):
        verb, manner = pairs[order[k % len(pairs)]]
        subject = _SUBJECTS[(seed + k + k // len(pairs)) % len(_SUBJECTS)]
        if manner.startswith(("looking", "as if", "like", "with", "in a", "without")):
            text = f"{subject} {verb}, {manner}"
        elif manner:
            text = f"{subject} {verb} {manner}"
        else:
            text = f"{subject} {verb}"
        if text not in captions:
            captions.append(text)
        if len(captions) == count:
            break
    return captions
