"""Reading the paper's Standardized Task Description format into blocks and sentences.

A description is an introduction (an optional ``# Title`` line and free text, whose sentence
"The task depicts a humanoid that ..." becomes the program's description) followed by one
block per skill::

    **Pick-up Skill (Box 1).**
    Initialization: Spawn the humanoid next to the first source table with the first box.
    Condition: Provide the box position of the first source table.
    Terminate: End when the humanoid stably lifts the first box for several consecutive frames.

A block's header may carry a label in parentheses or after a colon (``Text-to-Motion:
Punch.``); its fields may share the header's line or follow it on their own lines; any of the
three may be left out. Quoted text ("...", “...”, or LaTeX ````...''``) is kept verbatim.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from typing import Optional

FIELDS = ("initialization", "condition", "terminate")

_HEADER = re.compile(r"\*\*(?P<header>[^*\n]+?)\*\*")
_FIELD = re.compile(r"\b(?P<field>initialization|condition|terminate)\s*:", re.IGNORECASE)
_DEPICTS = re.compile(r"the task depicts (?:a|the) humanoid that (?P<what>.+?\.)(?:\s|$)", re.IGNORECASE | re.DOTALL)
_QUOTES = [(re.compile(r"``(.+?)''", re.DOTALL), r'"\1"'), (re.compile(r"[“”]"), '"'), (re.compile(r"[‘’]"), "'")]


class TaskDescriptionError(ValueError):
    """The text is not in the Standardized Task Description format; one located line per problem."""

    def __init__(self, problems: list[str]):
        self.problems = problems
        super().__init__("\n".join(problems))


@dataclass
class Sentence:
    """One field of a block: its text with quotes normalised, and where it is."""

    field: str
    text: str
    line: int

    @property
    def quoted(self) -> list[str]:
        return re.findall(r'"([^"]+)"', self.text)

    @property
    def plain(self) -> str:
        """Lower case, one space between words, no final period, quotes replaced by ``"Q"``."""
        text = re.sub(r'"[^"]+"', '"Q"', self.text)
        return re.sub(r"\s+", " ", text).strip().rstrip(".").strip().lower()


@dataclass
class Block:
    """One skill block: the header's skill words and label, and its fields."""

    header: str
    skill_words: str
    label: Optional[str]
    line: int
    fields: dict[str, Sentence] = field(default_factory=dict)


@dataclass
class TaskDescription:
    title: Optional[str]
    description: str
    blocks: list[Block]


def normalise_quotes(text: str) -> str:
    for pattern, repl in _QUOTES:
        text = pattern.sub(repl, text)
    return text


def _line_of(text: str, offset: int) -> int:
    return text.count("\n", 0, offset) + 1


def _split_header(header: str) -> tuple[str, Optional[str]]:
    header = header.strip().rstrip(".").strip()
    m = re.match(r"^(?P<skill>.+?)\s*\((?P<label>[^)]+)\)$", header)
    if m:
        return m["skill"].strip(), m["label"].strip()
    if ":" in header:
        skill, label = header.split(":", 1)
        return skill.strip(), label.strip() or None
    return header, None


def parse_task_description(text: str, filename: str = "<prompt>") -> TaskDescription:
    text = normalise_quotes(text)
    headers = list(_HEADER.finditer(text))
    if not headers:
        raise TaskDescriptionError([f"{filename}: no skill blocks; expected headers like **Pick-up Skill.** followed by "
                                    "Initialization:, Condition: and Terminate: lines"])
    intro = text[: headers[0].start()]
    title = next((ln[2:].strip() for ln in intro.splitlines() if ln.startswith("# ")), None)
    depicts = _DEPICTS.search(intro)
    description = ""
    if depicts:
        what = re.sub(r"\s+", " ", depicts["what"]).strip()
        description = "A humanoid " + what
    problems: list[str] = []
    blocks: list[Block] = []
    for i, h in enumerate(headers):
        end = headers[i + 1].start() if i + 1 < len(headers) else len(text)
        body_start = h.end()
        skill_words, label = _split_header(h["header"])
        block = Block(h["header"].strip(), skill_words, label, _line_of(text, h.start()))
        marks = list(_FIELD.finditer(text, body_start, end))
        before = text[body_start : marks[0].start() if marks else end].strip()
        if before:
            problems.append(f"{filename}:{_line_of(text, body_start)}: {block.header!r}: {before[:60]!r} is outside "
                            "Initialization:, Condition: and Terminate:")
        for j, m in enumerate(marks):
            stop = marks[j + 1].start() if j + 1 < len(marks) else end
            name = m["field"].lower()
            content = re.sub(r"\s+", " ", text[m.end() : stop]).strip()
            if name in block.fields:
                problems.append(f"{filename}:{_line_of(text, m.start())}: {block.header!r} has a second {m['field']}: field")
            elif not content:
                problems.append(f"{filename}:{_line_of(text, m.start())}: {block.header!r}: {m['field']}: is empty")
            else:
                block.fields[name] = Sentence(name, content, _line_of(text, m.start()))
        blocks.append(block)
    if problems:
        raise TaskDescriptionError(problems)
    return TaskDescription(title, description, blocks)
