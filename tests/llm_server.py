"""A scripted chat-completions server for tests: a real HTTP server on 127.0.0.1 (port 0, a daemon
thread) that answers ``POST /v1/chat/completions`` with the next reply of its script and records
every request it gets::

    with ScriptedServer([error(500, "overloaded"), answer(program_dict)]) as server:
        plan_with_llm(prompt, config=LLMConfig(url=server.url, model="m"))
        assert len(server.requests) == 2

Replies: :func:`answer` (a chat.completion whose ``choices[0].message.content`` is the given text,
or the given data as JSON), :func:`garbage` (text content that is no program), :func:`error` (an
HTTP status with an OpenAI-style ``{"error": {"message", "type"}}`` body), :func:`hang` (no answer
for a while, to outlast a client timeout), :func:`reject_format` (HTTP 400 refusing the request's
``response_format``), :func:`drop` (close the connection unanswered). Once the script is used up every request gets HTTP 500 ``script exhausted``.
Other paths get 404.
"""

from __future__ import annotations

import json
import threading
import time
from dataclasses import dataclass, field
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import Any

PATH = "/v1/chat/completions"


@dataclass
class Reply:
    status: int = 200
    body: Any = None  # JSON-serialisable, sent as application/json
    headers: dict[str, str] = field(default_factory=dict)
    delay_s: float = 0.0  # wait this long (or until the server closes) before answering
    drop: bool = False  # close the connection without answering


@dataclass
class Request:
    path: str
    headers: dict[str, str]  # names lower-cased
    body: Any  # the parsed JSON body (None if it was not JSON)


def _completion(content: str, finish_reason: str = "stop") -> dict[str, Any]:
    return {
        "id": "chatcmpl-test",
        "object": "chat.completion",
        "created": int(time.time()),
        "model": "scripted",
        "choices": [{"index": 0, "message": {"role": "assistant", "content": content}, "finish_reason": finish_reason}],
        "usage": {"prompt_tokens": 100, "completion_tokens": 50, "total_tokens": 150},
    }


def answer(content: str | dict, *, finish_reason: str = "stop") -> Reply:
    """A chat completion answering ``content`` (a dict is sent as its indented JSON text)."""
    text = json.dumps(content, indent=2) if isinstance(content, dict) else content
    return Reply(body=_completion(text, finish_reason))


def garbage(text: str = "Sure! Here is what the humanoid should do: walk to the desk, then sit.") -> Reply:
    return answer(text)


def error(status: int, message: str = "something went wrong", *, type: str = "server_error",
          headers: dict[str, str] | None = None) -> Reply:
    return Reply(status=status, body={"error": {"message": message, "type": type, "param": None, "code": None}},
                 headers=dict(headers or {}))


def hang(seconds: float = 5.0) -> Reply:
    """Answer only after ``seconds`` (cut short when the server closes)."""
    return Reply(body=_completion("{}"), delay_s=seconds)


def drop() -> Reply:
    """Close the connection without a response (the client sees a reset/remote disconnect)."""
    return Reply(drop=True)


def reject_format(message: str = "response_format type 'json_schema' is not supported by this server") -> Reply:
    return Reply(status=400, body={"error": {"message": message, "type": "invalid_request_error", "param": "response_format", "code": None}})


class ScriptedServer:
    """The server; ``url`` is its API base (``http://127.0.0.1:<port>/v1``), ``requests`` what it got."""

    def __init__(self, script: list[Reply]):
        self.script = list(script)
        self.requests: list[Request] = []
        self._lock = threading.Lock()
        self._closed = threading.Event()
        self._httpd = ThreadingHTTPServer(("127.0.0.1", 0), self._handler())
        self._httpd.daemon_threads = True
        self._thread = threading.Thread(target=self._httpd.serve_forever, kwargs={"poll_interval": 0.05}, daemon=True)

    @property
    def port(self) -> int:
        return self._httpd.server_address[1]

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}/v1"

    def __enter__(self) -> ScriptedServer:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._closed.set()
        self._httpd.shutdown()
        self._httpd.server_close()
        self._thread.join(timeout=5)

    def _next(self, request: Request) -> Reply:
        with self._lock:
            self.requests.append(request)
            if not self.script:
                return error(500, "script exhausted")
            return self.script.pop(0)

    def _handler(self) -> type[BaseHTTPRequestHandler]:
        server = self

        class Handler(BaseHTTPRequestHandler):
            protocol_version = "HTTP/1.1"

            def log_message(self, format: str, *args: Any) -> None:  # quiet
                pass

            def _send(self, reply: Reply) -> None:
                data = json.dumps(reply.body).encode()
                try:
                    self.send_response(reply.status)
                    self.send_header("Content-Type", "application/json")
                    self.send_header("Content-Length", str(len(data)))
                    for k, v in reply.headers.items():
                        self.send_header(k, v)
                    self.end_headers()
                    self.wfile.write(data)
                except (BrokenPipeError, ConnectionResetError):  # the client gave up (a timeout)
                    pass

            def do_POST(self) -> None:
                raw = self.rfile.read(int(self.headers.get("Content-Length") or 0))
                try:
                    body = json.loads(raw)
                except ValueError:
                    body = None
                if self.path != PATH:
                    self._send(Reply(status=404, body={"error": {"message": f"no route {self.path}", "type": "not_found"}}))
                    return
                reply = server._next(Request(self.path, {k.lower(): v for k, v in self.headers.items()}, body))
                if reply.delay_s and server._closed.wait(reply.delay_s):
                    return
                if reply.drop:
                    self.close_connection = True
                    return
                self._send(reply)

            def do_GET(self) -> None:
                self._send(Reply(status=404, body={"error": {"message": f"no route {self.path}", "type": "not_found"}}))

        return Handler
