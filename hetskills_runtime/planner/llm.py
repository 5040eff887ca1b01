"""Plan a skill program with a language model behind any OpenAI-compatible chat-completions server
(OpenAI, vLLM, Ollama, llama.cpp's server, LM Studio), checking every answer and sending the
problems back until the program is valid.

:func:`plan_with_llm` sends a system prompt (:func:`~.system_prompt.build_system_prompt`: the task-unit language,
every skill's condition fields, the terminate predicates, the scene and the program JSON Schema)
and the user's prompt, then loops for at most ``max_rounds`` answers:

1. take the JSON object out of the answer (code fences, prose around it and ``<think>`` blocks
   are tolerated: the outermost ``{...}`` is taken);
2. put the given scene in (a scene given by the caller is fixed) and the name;
3. validate it with :func:`~hetskills_runtime.program.loader.parse_program` as ``answer-<round>.json``
   (the JSON re-indented, which is also what goes back to the model as its previous turn, so the
   problems' lines and columns point into it);
4. check what it still lacks to run here (:func:`~hetskills_runtime.program.compile.runnable_problems`):
   problems with ``require_runnable``, else warnings;
5. on problems, send them back (one located line each) and ask for the full corrected program.

The HTTP side (:class:`ChatClient`) retries 429, 5xx and reset connections with exponential backoff
(honouring ``Retry-After``), and in ``structured="auto"`` mode asks for schema-constrained output
first (``response_format`` ``json_schema``), falling back to ``json_object`` and then to plain text
when the server rejects it with HTTP 400 or 422 (or a 5xx whose message names the response format,
as llama-cpp-python's server does); the mode that worked is kept for later rounds.
Every failure is an :class:`LLMError` with a one-line message.

Transcript: a JSON Lines file, truncated when planning starts, then one record per line appended
(and closed) as things happen, so an interrupted run leaves a readable file. The API key and the
``Authorization`` header are never written (and any echo of the key is masked as ``***``).
Records (``time`` is ISO 8601 UTC)::

    {"type": "plan", "time", "url", "model", "prompt", "scene": bool, "config": {timeout_s, max_rounds,
     max_retries, backoff_s, structured, temperature, require_runnable}}
    {"type": "request", "round", "attempt", "time", "url", "model", "params": {"temperature",
     "response_format"}, "messages": [{role, content}, ...], "status": int | null, "elapsed_s",
     "content": str | null, "finish_reason", "usage", "error": str | null}
        one per HTTP attempt (retries and format fallbacks included); a json_schema response_format
        is written with "schema": "<program schema>" instead of the schema itself; "error" says why
        an attempt failed (an HTTP error message, a timeout, a reset) and "body" keeps the start of
        a body that is not a chat completion
    {"type": "fallback", "round", "time", "from", "to", "status", "message"}
        the server rejected a response_format; later requests use "to"
    {"type": "validation", "round", "time", "ok": bool, "problems": [str], "warnings": [str]}
    {"type": "result", "time", "ok": bool, "rounds": int, "warnings": [str], "error": str | null}
"""

from __future__ import annotations

import http.client
import ipaddress
import json
import re
import time
import urllib.error
import urllib.parse
import urllib.request
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, Literal, get_args

from ..program.compile import runnable_problems
from ..program.loader import ProgramError, parse_program, program_json_schema
from ..program.models import Program
from ..sim.scene import Scene
from .system_prompt import build_system_prompt

__all__ = [
    "ChatClient", "LLMConfig", "LLMError", "PlanResult", "Transcript",
    "build_system_prompt", "extract_json", "plan_with_llm",
]

Structured = Literal["auto", "json_schema", "json_object", "none"]
_FALLBACK: dict[str, str] = {"json_schema": "json_object", "json_object": "none"}
_MAX_BACKOFF_S = 30.0
_RETRY_STATUS = frozenset({429, 500, 502, 503, 504, 520, 521, 522, 523, 524, 529})
# Some servers (llama-cpp-python, ik_llama.cpp) refuse an unsupported response_format with HTTP 500.
_FORMAT_WORDS = re.compile(r"response_format|json_schema|json_object|grammar|schema", re.IGNORECASE)


# -- configuration and errors ----------------------------------------------------------------


@dataclass
class LLMConfig:
    """Where the model is and how to talk to it."""

    url: str  # the API base (http://localhost:11434/v1) or the full .../chat/completions URL
    model: str
    api_key: str | None = None
    api_key_env: str | None = None  # only named in messages (the caller reads the variable)
    timeout_s: float = 120.0  # per HTTP request
    max_rounds: int = 4  # model answers in all, the first included
    max_retries: int = 3  # per HTTP request, on 429, 5xx and reset connections
    backoff_s: float = 1.0  # first retry delay, doubled per retry; Retry-After wins; capped at 30 s
    structured: Structured = "auto"
    temperature: float = 0.0
    require_runnable: bool = False  # runnable problems (untrained skills, unknown clips) are problems, not warnings

    def __post_init__(self) -> None:
        if not self.url.startswith(("http://", "https://")):
            raise ValueError(f"model server URL {self.url!r} must start with http:// or https://")
        if not self.model:
            raise ValueError("no model name given")
        if self.timeout_s <= 0:
            raise ValueError(f"timeout_s must be > 0, got {self.timeout_s}")
        if self.max_rounds < 1:
            raise ValueError(f"max_rounds must be >= 1, got {self.max_rounds}")
        if self.max_retries < 0:
            raise ValueError(f"max_retries must be >= 0, got {self.max_retries}")
        if self.backoff_s < 0:
            raise ValueError(f"backoff_s must be >= 0, got {self.backoff_s}")
        if self.structured not in get_args(Structured):
            raise ValueError(f"structured must be one of {', '.join(get_args(Structured))}, got {self.structured!r}")

    @property
    def endpoint(self) -> str:
        """The chat-completions URL."""
        url = self.url.rstrip("/")
        return url if url.endswith("/chat/completions") else url + "/chat/completions"


class LLMError(RuntimeError):
    """Planning failed; ``str()`` is one line. ``problems`` holds the last round's problems, if any."""

    def __init__(self, message: str, problems: list[str] | None = None):
        super().__init__(message)
        self.problems = problems or []


class _Rejected(LLMError):
    """HTTP 400/422 (or a 5xx naming the response_format): the request, possibly its response_format, was refused."""

    def __init__(self, message: str, status: int, server_message: str):
        super().__init__(message)
        self.status, self.server_message = status, server_message


@dataclass
class PlanResult:
    program: Program
    rounds: int
    warnings: list[str] = field(default_factory=list)  # runnable problems, when not required
    transcript: Path | None = None


# -- transcript ------------------------------------------------------------------------------


def _now() -> str:
    return datetime.now(timezone.utc).isoformat(timespec="milliseconds")


class Transcript:
    """JSON Lines writer; each record is appended and the file closed at once."""

    def __init__(self, path: Path | None, secret: str | None = None):
        self.path = Path(path) if path is not None else None
        self._secret = secret or None

    def start(self) -> None:
        if self.path is not None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self.path.write_text("", encoding="utf-8")

    def write(self, record: dict[str, Any]) -> None:
        if self.path is None:
            return
        line = json.dumps({"type": record.pop("type"), "time": _now(), **record}, ensure_ascii=False)
        if self._secret and len(self._secret) >= 8:  # a very short "key" would mask ordinary text
            line = line.replace(self._secret, "***")
        with self.path.open("a", encoding="utf-8") as f:
            f.write(line + "\n")


# -- HTTP ------------------------------------------------------------------------------------


def _one_line(text: str, limit: int = 300) -> str:
    text = " ".join(str(text).split())
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _server_message(raw: bytes) -> str | None:
    """The message of an error body: OpenAI's {"error": {"message"}}, {"error": "..."}, FastAPI's {"detail"}."""
    try:
        body = json.loads(raw.decode("utf-8", "replace"))
    except ValueError:
        return None
    if not isinstance(body, dict):
        return None
    err = body.get("error", body)
    if isinstance(err, str):
        return _one_line(err)
    if isinstance(err, dict):
        for key in ("message", "detail", "msg"):
            msg = err.get(key)
            if isinstance(msg, str) and msg:
                return _one_line(msg)
            if isinstance(msg, list) and msg:  # FastAPI validation errors: [{loc, msg, type}, ...]
                first = msg[0]
                text = first.get("msg", str(first)) if isinstance(first, dict) else str(first)
                return _one_line(text + (f" (+{len(msg) - 1} more)" if len(msg) > 1 else ""))
    return None


def _retry_after(headers: Any) -> float | None:
    value = headers.get("Retry-After") if headers is not None else None
    try:
        seconds = float(value) if value is not None else None
    except ValueError:  # an HTTP date: use our own backoff
        return None
    return seconds if seconds is not None and seconds >= 0 else None


def _is_loopback(url: str) -> bool:
    host = urllib.parse.urlsplit(url).hostname or ""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def _reason(exc: BaseException) -> str:
    reason = getattr(exc, "reason", exc)
    if isinstance(reason, BaseException):
        text = getattr(reason, "strerror", None) or str(reason) or type(reason).__name__
    else:
        text = str(reason)
    return _one_line(text, 200)


class _Timeout(Exception):
    pass


class _Reset(Exception):
    pass


def _plural(n: int, word: str) -> str:
    return f"{n} {word}" if n == 1 else f"{n} {word}s"


class ChatClient:
    """A chat-completions client: retries, structured-output negotiation, transcript records.

    ``round`` tags the transcript records; the planner sets it before each request.
    """

    def __init__(self, config: LLMConfig, *, transcript: Transcript | None = None, schema: dict | None = None):
        self.config = config
        self.url = config.endpoint
        self.transcript = transcript or Transcript(None)
        self.round = 0
        self.finish_reason: str | None = None  # of the last answer
        # The structured-output mode in use; in auto mode it starts at json_schema and falls back.
        self.mode: str = "json_schema" if config.structured == "auto" else config.structured
        self._schema = schema
        # Loopback servers are never reached through an http(s)_proxy from the environment.
        handlers = [urllib.request.ProxyHandler({})] if _is_loopback(self.url) else []
        self._opener = urllib.request.build_opener(*handlers)

    def _response_format(self, mode: str) -> dict | None:
        if mode == "json_schema":
            if self._schema is None:
                self._schema = program_json_schema()
            return {"type": "json_schema", "json_schema": {"name": "skill_program", "schema": self._schema}}
        if mode == "json_object":
            return {"type": "json_object"}
        return None

    def complete(self, messages: list[dict[str, str]], response_format: dict | None = None) -> str:
        """The assistant message content of one chat completion.

        ``response_format`` given: sent as is. Otherwise the configured structured mode's, with the
        auto-mode fallback json_schema -> json_object -> none when the server refuses one (HTTP 400/422,
        or a 5xx naming the response format).
        """
        try:
            if response_format is not None:
                return self._send(messages, response_format)
            while True:
                try:
                    return self._send(messages, self._response_format(self.mode))
                except _Rejected as exc:
                    nxt = _FALLBACK.get(self.mode)
                    if self.config.structured != "auto" or nxt is None:
                        raise
                    self.transcript.write({"type": "fallback", "round": self.round, "from": self.mode, "to": nxt,
                                           "status": exc.status, "message": exc.server_message})
                    self.mode = nxt
        except _Rejected as exc:  # callers see a plain LLMError
            raise LLMError(str(exc)) from None

    def _send(self, messages: list[dict[str, str]], response_format: dict | None) -> str:
        cfg, url = self.config, self.url
        body: dict[str, Any] = {"model": cfg.model, "messages": messages, "temperature": cfg.temperature, "stream": False}
        if response_format is not None:
            body["response_format"] = response_format
        params: dict[str, Any] = {"temperature": cfg.temperature, "response_format": _shown_format(response_format)}
        data = json.dumps(body, ensure_ascii=False).encode("utf-8")
        headers = {"Content-Type": "application/json", "Accept": "application/json", "User-Agent": "hetskills-planner"}
        if cfg.api_key:
            headers["Authorization"] = f"Bearer {cfg.api_key}"
        attempts = cfg.max_retries + 1
        for attempt in range(1, attempts + 1):
            record: dict[str, Any] = {"type": "request", "round": self.round, "attempt": attempt, "url": url,
                                      "model": cfg.model, "params": params, "messages": messages, "status": None}
            t0 = time.monotonic()
            try:
                status, resp_headers, raw = self._post(data, headers)
            except _Timeout:
                error = f"no answer from {url} within {cfg.timeout_s:g} s"
                self._log(record, t0, error=error)
                raise LLMError(error) from None
            except _Reset as exc:
                self._log(record, t0, error=f"connection reset: {exc}")
                if attempt < attempts:
                    time.sleep(self._delay(attempt, None))
                    continue
                raise LLMError(f"{url}: connection reset after {_plural(attempts, 'attempt')}: {exc}") from None
            except urllib.error.URLError as exc:
                error = f"cannot reach the model server at {url}: {_reason(exc)}"
                self._log(record, t0, error=error)
                raise LLMError(error) from None
            record["status"] = status
            if status >= 400:
                message = _server_message(raw) or _one_line(raw.decode("utf-8", "replace")) or http.client.responses.get(status, "")
                self._log(record, t0, error=message)
                if status in (401, 403):
                    raise LLMError(f"{url}: authentication failed (HTTP {status}: {message}); {self._key_hint()}")
                if status in (400, 422) or (response_format is not None and status >= 500 and _FORMAT_WORDS.search(message)):
                    raise _Rejected(f"{url}: HTTP {status}: {message}", status, message)
                if status in _RETRY_STATUS:
                    if attempt < attempts:
                        time.sleep(self._delay(attempt, _retry_after(resp_headers)))
                        continue
                    raise LLMError(f"{url}: HTTP {status} after {_plural(attempts, 'attempt')}: {message}")
                if status == 404 and _server_message(raw) is None:
                    message += " (check the URL: the API base, like http://localhost:11434/v1, or the full .../chat/completions URL)"
                raise LLMError(f"{url}: HTTP {status}: {message}")
            try:
                content, extra = self._content(raw)
            except LLMError as exc:
                self._log(record, t0, error=str(exc), body=raw[:2000].decode("utf-8", "replace"))
                raise
            self.finish_reason = extra.get("finish_reason")
            self._log(record, t0, content=content, **extra)
            return content
        raise AssertionError("unreachable")  # the loop returns or raises

    def _post(self, data: bytes, headers: dict[str, str]) -> tuple[int, Any, bytes]:
        request = urllib.request.Request(self.url, data=data, headers=headers, method="POST")
        try:
            with self._opener.open(request, timeout=self.config.timeout_s) as resp:
                return resp.status, resp.headers, resp.read()
        except urllib.error.HTTPError as exc:
            try:
                raw = exc.read()
            except (OSError, http.client.HTTPException):
                raw = b""
            return exc.code, exc.headers, raw
        except TimeoutError:
            raise _Timeout() from None
        except urllib.error.URLError as exc:
            if isinstance(exc.reason, TimeoutError):
                raise _Timeout() from None
            if isinstance(exc.reason, (ConnectionResetError, ConnectionAbortedError, BrokenPipeError)):
                raise _Reset(_reason(exc)) from None
            raise
        except (ConnectionResetError, ConnectionAbortedError, BrokenPipeError, http.client.HTTPException) as exc:
            # RemoteDisconnected is a ConnectionResetError; IncompleteRead an HTTPException
            raise _Reset(_one_line(str(exc) or type(exc).__name__, 200)) from None

    def _content(self, raw: bytes) -> tuple[str, dict[str, Any]]:
        def bad(why: str) -> LLMError:
            return LLMError(f"{self.url}: the answer is not a chat completion ({why}): {_one_line(raw.decode('utf-8', 'replace'), 120)}")

        try:
            body = json.loads(raw.decode("utf-8"))
        except (UnicodeDecodeError, ValueError):
            raise bad("not JSON") from None
        if not isinstance(body, dict):
            raise bad("not a JSON object")
        if "choices" not in body and "error" in body:  # an error reported with HTTP 200
            raise LLMError(f"{self.url}: the server answered with an error: {_server_message(raw) or 'no message'}")
        choices = body.get("choices")
        if not isinstance(choices, list) or not choices or not isinstance(choices[0], dict):
            raise bad("no choices")
        message = choices[0].get("message")
        if not isinstance(message, dict):
            raise bad("choices[0] has no message")
        content = message.get("content")
        if content is None:
            refusal = message.get("refusal")
            if isinstance(refusal, str) and refusal:
                raise LLMError(f"the model refused: {_one_line(refusal)}")
            content = ""
        if isinstance(content, list):  # content parts: [{"type": "text", "text": ...}]
            content = "".join(p.get("text", "") for p in content if isinstance(p, dict))
        if not isinstance(content, str):
            raise bad("choices[0].message.content is not text")
        return content, {"finish_reason": choices[0].get("finish_reason"), "usage": body.get("usage")}

    def _delay(self, attempt: int, retry_after: float | None) -> float:
        delay = retry_after if retry_after is not None else self.config.backoff_s * 2 ** (attempt - 1)
        return min(delay, _MAX_BACKOFF_S)

    def _key_hint(self) -> str:
        cfg = self.config
        if cfg.api_key_env:
            return f"check the API key in ${cfg.api_key_env}"
        return "check the API key" if cfg.api_key else "no API key was given"

    def _log(self, record: dict[str, Any], t0: float, **extra: Any) -> None:
        record["elapsed_s"] = round(time.monotonic() - t0, 3)
        record.update({"content": None, "error": None})
        record.update(extra)
        self.transcript.write(record)


def _shown_format(response_format: dict | None) -> dict | None:
    """The response_format as written to the transcript: the (large) program schema elided."""
    if response_format is None or response_format.get("type") != "json_schema":
        return response_format
    inner = dict(response_format.get("json_schema") or {})
    inner["schema"] = "<program schema>"
    return {**response_format, "json_schema": inner}


# -- answers ---------------------------------------------------------------------------------

_THINK = re.compile(r"<think>.*?</think>", re.DOTALL | re.IGNORECASE)
_FENCE = re.compile(r"```[ \t]*(?:json|JSON|json5)?[ \t]*\n(.*?)```", re.DOTALL)


def _no_duplicates(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in pairs:
        if key in out:
            raise ValueError(f"duplicate key {key!r}")
        out[key] = value
    return out


def extract_json(text: str) -> dict[str, Any]:
    """The JSON object of an answer: the outermost ``{...}``, inside a code fence if there is one.

    Raises ValueError with ``answer is not a JSON object: <why> at line L column C`` (of the answer).
    """
    base = 0
    body = _THINK.sub(lambda m: "\n" * m.group(0).count("\n"), text)  # keep line numbers
    fence = _FENCE.search(body)
    if fence and "{" in fence.group(1):
        base, body = fence.start(1), fence.group(1)
    start, end = body.find("{"), body.rfind("}")
    if start < 0 or end < start:
        got = _one_line(text, 80) or "an empty answer"
        raise ValueError(f"answer is not a JSON object: no {{...}} in it (got: {got})")
    try:
        data = json.loads(body[start:end + 1], object_pairs_hook=_no_duplicates)
    except json.JSONDecodeError as exc:
        offset = base + start + exc.pos
        line = text.count("\n", 0, offset) + 1
        column = offset - (text.rfind("\n", 0, offset) + 1) + 1
        raise ValueError(f"answer is not a JSON object: {exc.msg} at line {line} column {column}") from None
    except ValueError as exc:  # a duplicate key
        raise ValueError(f"answer is not a JSON object: {exc}") from None
    return data


def _slug(prompt: str) -> str:
    words = re.findall(r"[a-z0-9]+", prompt.lower())[:6]
    return "_".join(words)[:48].strip("_") or "plan"


# -- planning --------------------------------------------------------------------------------


def plan_with_llm(
    prompt: str,
    *,
    config: LLMConfig,
    scene: Scene | None = None,
    name: str | None = None,
    transcript: Path | None = None,
) -> PlanResult:
    """Ask the model for a program doing ``prompt``; repair it until it validates (and runs, with
    ``require_runnable``). Raises :class:`LLMError`."""
    if not prompt.strip():
        raise LLMError("the prompt is empty")
    log = Transcript(transcript, config.api_key)
    log.start()
    log.write({"type": "plan", "url": config.endpoint, "model": config.model, "prompt": prompt, "scene": scene is not None,
               "config": {k: getattr(config, k) for k in ("timeout_s", "max_rounds", "max_retries", "backoff_s",
                                                          "structured", "temperature", "require_runnable")}})
    client = ChatClient(config, transcript=log)
    messages = [
        {"role": "system", "content": build_system_prompt(scene, runnable_only=config.require_runnable)},
        {"role": "user", "content": prompt},
    ]
    problems: list[str] = []
    try:
        for rnd in range(1, config.max_rounds + 1):
            client.round = rnd
            answer = client.complete(messages)
            shown, program, problems, warnings = _check(answer, rnd, config, scene, name or None, prompt, client.finish_reason)
            log.write({"type": "validation", "round": rnd, "ok": not problems, "problems": problems, "warnings": warnings})
            if not problems:
                assert program is not None
                log.write({"type": "result", "ok": True, "rounds": rnd, "warnings": warnings, "error": None})
                return PlanResult(program, rnd, warnings, log.path)
            messages = [*messages, {"role": "assistant", "content": shown}, {"role": "user", "content": _repair_request(problems, rnd)}]
        more = f" (+{len(problems) - 1} more)" if len(problems) > 1 else ""
        see = f"; see {log.path}" if log.path is not None else ""
        raise LLMError(
            f"the model did not produce a valid program in {_plural(config.max_rounds, 'round')}; "
            f"last problems: {problems[0]}{more}{see}",
            problems,
        )
    except LLMError as exc:
        log.write({"type": "result", "ok": False, "rounds": client.round, "warnings": [], "error": str(exc)})
        raise


def _check(
    answer: str, rnd: int, config: LLMConfig, scene: Scene | None, name: str | None, prompt: str,
    finish_reason: str | None,
) -> tuple[str, Program | None, list[str], list[str]]:
    """(what goes back as the assistant turn, the program or None, problems, warnings) of one answer."""
    try:
        data = extract_json(answer)
    except ValueError as exc:
        problem = str(exc)
        if finish_reason == "length":
            problem += " (the answer was cut off at the server's token limit)"
        return answer if answer.strip() else "(no answer)", None, [problem], []
    if scene is not None:
        data["scene"] = scene.model_dump(mode="json")
    if name is not None:
        data["name"] = name
    elif not isinstance(data.get("name"), str) or not data["name"].strip():
        data["name"] = _slug(prompt)
    text = json.dumps(data, indent=2, ensure_ascii=False)
    try:
        program = parse_program(text, f"answer-{rnd}.json")
    except ProgramError as exc:
        return text, None, [str(p) for p in exc.problems], []
    runnable, _ = runnable_problems(program)
    if config.require_runnable and runnable:
        return text, None, [f"cannot run here: {p}" for p in runnable], []
    return text, program, [], runnable


def _repair_request(problems: list[str], rnd: int) -> str:
    return (
        f"That program has problems, one per line (a file:line:column refers to your previous answer as shown "
        f"above, answer-{rnd}.json):\n"
        + "\n".join(problems)
        + "\nFix them and answer with the full corrected program: one JSON object, no prose."
    )
