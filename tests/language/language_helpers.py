"""A scripted chat-completions server on loopback, for the LLM backend tests."""

from __future__ import annotations

import json
import socket
import threading
import time
from dataclasses import dataclass, field
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

# A scripted chat-completions server -----------------------------------------------------------
@dataclass
class Reply:
    content: str | None = None
    status: int = 200
    delay: float = 0.0
    refusal: str | None = None
    finish_reason: str = "stop"
    echo_auth: bool = False  # an error body that repeats the Authorization header, as some servers do
    raw: bytes | None = None  # a body sent as it is (with content_type), whatever the protocol says
    content_type: str = "application/json"


@dataclass
class Script:
    replies: list[Reply] = field(default_factory=list)
    requests: list[dict] = field(default_factory=list)
    lock: threading.Lock = field(default_factory=threading.Lock)

    def next(self) -> Reply:
        with self.lock:
            if not self.replies:
                return Reply(status=500, content="script exhausted")
            return self.replies.pop(0)


def _completion(body: dict, reply: Reply) -> dict:
    return {
        "id": "chatcmpl-test", "object": "chat.completion", "created": int(time.time()),
        "model": body.get("model", "test-model"),
        "choices": [{"index": 0, "finish_reason": reply.finish_reason,
                     "message": {"role": "assistant", "content": reply.content,
                                 "refusal": reply.refusal}}],
        "usage": {"prompt_tokens": 1, "completion_tokens": 1, "total_tokens": 2},
    }


class _Handler(BaseHTTPRequestHandler):
    script: Script  # set on the subclass per server

    def log_message(self, *args) -> None:  # keep test output clean
        pass

    def do_POST(self) -> None:  # noqa: N802 (http.server's naming)
        length = int(self.headers.get("Content-Length", "0"))
        body = json.loads(self.rfile.read(length) or b"{}")
        with self.script.lock:
            self.script.requests.append({"path": self.path, "body": body,
                                         "auth": self.headers.get("Authorization")})
        reply = self.script.next()
        if reply.delay:
            time.sleep(reply.delay)
        if reply.status == 200:
            payload = _completion(body, reply)
        else:
            message = reply.content or f"status {reply.status}"
            if reply.echo_auth:
                message += f"; request headers: Authorization: {self.headers.get('Authorization')}"
            payload = {"error": {"message": message,
                                 "type": "test_error", "code": reply.status}}
        data = json.dumps(payload).encode() if reply.raw is None else reply.raw
        try:
            self.send_response(reply.status)
            self.send_header("Content-Type", reply.content_type)
            self.send_header("Content-Length", str(len(data)))
            self.end_headers()
            self.wfile.write(data)
        except (BrokenPipeError, ConnectionResetError):
            pass  # the client gave up (the timeout case)


@dataclass
class ChatServer:
    script: Script
    base_url: str

    def queue(self, *replies: Reply) -> None:
        self.script.replies.extend(replies)

    @property
    def requests(self) -> list[dict]:
        return self.script.requests


def start_server() -> tuple[ChatServer, ThreadingHTTPServer]:
    script = Script()
    handler = type("Handler", (_Handler,), {"script": script})
    server = ThreadingHTTPServer(("127.0.0.1", 0), handler)
    server.daemon_threads = True
    threading.Thread(target=server.serve_forever, kwargs={"poll_interval": 0.05},
                     daemon=True).start()
    return ChatServer(script, f"http://127.0.0.1:{server.server_address[1]}/v1"), server


def candidates_json(cands, reasoning="step by step: the description implies...") -> str:
    return json.dumps({"reasoning": reasoning,
                       "candidates": [{"velocity": v, "pitch": p, "gait": g} for v, p, g in cands]})


FOUR = [(-0.25, -0.15, "trot"), (-0.2, -0.15, "bound"), (0.0, -0.15, "pace"), (-0.1, 0.0, "trot")]


class HungServer:
    """A loopback TCP server that accepts every connection and never answers (nor closes)."""

    def __init__(self) -> None:
        self.sock = socket.socket()
        self.sock.bind(("127.0.0.1", 0))
        self.sock.listen(16)
        self.held: list[socket.socket] = []
        self.base_url = f"http://127.0.0.1:{self.sock.getsockname()[1]}/v1"
        threading.Thread(target=self._accept, daemon=True).start()

    def _accept(self) -> None:
        while True:
            try:
                conn, _ = self.sock.accept()
            except OSError:  # closed
                return
            self.held.append(conn)

    def close(self) -> None:
        self.sock.close()
        for conn in self.held:
            conn.close()
