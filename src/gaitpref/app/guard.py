"""What every request passes before the FastAPI app sees it (the outermost ASGI layer).

- Host: a server on loopback answers only to loopback names (localhost, 127.0.0.1, ::1, the
  address it listens on). DNS rebinding lets a page on evil.example reach 127.0.0.1 under
  the name evil.example; the browser then sends Host: evil.example, which is refused (400).
  On any other address there is no list (the names it is reached by are not known) and
  `gaitpref serve` warns.
- POST/PUT/PATCH bodies must be JSON (Content-Type application/json or */*+json), else 415:
  text/plain, form and multipart bodies (or none) are what a cross-site page may send without
  a CORS preflight ("simple" requests); a JSON content type always needs one, and this server
  answers no preflight.
- A body that declares a Content-Length over the limit is refused here with the API's JSON
413, before a byte of it is read. (FastAPI's own max_body_size, set on the app, counts the
bytes of a chunked body as they arrive and stops at the limit; but for a declared length
Starlette's RequestBodyLimitMiddleware replaces whatever response the app sends with a
plain-text 413, starlette/middleware/body_limit.py send_with_limit, which would break the
{"error": ...} contract.)"""

from __future__ import annotations

import ipaddress
import json

from starlette.types import ASGIApp, Receive, Scope, Send

LOOPBACK_NAMES = frozenset({"localhost", "127.0.0.1", "::1"})


def is_loopback(host: str) -> bool:
    name = host.strip().strip("[]").lower().rstrip(".")
    if name == "localhost":
        return True
    try:
        return ipaddress.ip_address(name).is_loopback
    except ValueError:
        return False


def allowed_hosts(listen_host: str) -> frozenset[str] | None:
    """The Host names a server listening on `listen_host` answers to; None: any."""
    if not is_loopback(listen_host):
        return None
    return LOOPBACK_NAMES | {listen_host.strip().strip("[]").lower().rstrip(".")}


def host_name(header: str) -> str:
    """'Example.com:8000' -> 'example.com', '[::1]:8000' -> '::1'."""
    value = header.strip().lower()
    if value.startswith("["):
        return value[1:value.find("]")] if "]" in value else value
    if value.count(":") == 1:
        value = value.split(":", 1)[0]
    return value.rstrip(".")


def is_json(content_type: str | None) -> bool:
    if not content_type:
        return False
    media = content_type.split(";", 1)[0].strip().lower()
    kind, _, sub = media.partition("/")
    return kind == "application" and (sub == "json" or sub.endswith("+json"))


async def send_error(send: Send, status: int, message: str, headers: dict[str, str] | None = None,
                     close: bool = False) -> None:
    body = json.dumps({"error": message}).encode()  # ensure_ascii: any input echoed is safe
    head = [(b"content-type", b"application/json"), (b"content-length", str(len(body)).encode())]
    head += [(k.lower().encode(), v.encode()) for k, v in (headers or {}).items()]
    if close:  # uvicorn then closes the connection instead of reading what the client still sends
        head.append((b"connection", b"close"))
    await send({"type": "http.response.start", "status": status, "headers": head})
    await send({"type": "http.response.body", "body": body})


def _header(scope: Scope, name: bytes) -> str | None:
    for key, value in scope.get("headers", ()):
        if key == name:
            return value.decode("latin-1")
    return None


class RequestGuard:
    def __init__(self, app: ASGIApp, max_body: int, hosts: frozenset[str] | None) -> None:
        self.app = app
        self.max_body = max_body
        self.hosts = hosts

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] == "http":
            if self.hosts is not None:
                host = _header(scope, b"host")
                if host is None or host_name(host) not in self.hosts:
                    await send_error(send, 400, f"the Host header {host!r} is not one this server "
                                                f"answers to ({', '.join(sorted(self.hosts))}); "
                                                "it serves loopback only", close=True)
                    return
            if scope["method"] in ("POST", "PUT", "PATCH"):
                ctype = _header(scope, b"content-type")
                if not is_json(ctype):
                    got = f"got {ctype!r}" if ctype else "none was given"
                    await send_error(send, 415, "request bodies must be JSON: send Content-Type: "
                                                f"application/json ({got})", close=True)
                    return
            length = _header(scope, b"content-length")
            if length is not None and length.strip().isdigit() and int(length) > self.max_body:
                await send_error(send, 413, f"request body is {int(length)} bytes; the limit is "
                                            f"{self.max_body}", close=True)
                return
        await self.app(scope, receive, send)


# connections -------------------------------------------------------------------------------------
REQUEST_TIMEOUT = 10.0  # seconds for a whole request (head and body, at most 64 KB) to arrive
KEEP_ALIVE = 5  # seconds an idle connection is kept between requests (uvicorn's default)


def deadline_protocol(request_timeout: float = REQUEST_TIMEOUT):
    """uvicorn's h11 protocol with one more timeout: a request must arrive whole within
    `request_timeout` of the connection opening or of the previous response, else the
    connection is closed. uvicorn has none: its timeout_keep_alive is armed only once a
    response is complete (uvicorn/protocols/http/h11_impl.py, on_response_complete; not in
    connection_made) and every byte received cancels it (data_received), so a connection that
    sends nothing, or a byte at a time, is held for ever (the request-start and request-complete
    timeouts of uvicorn issue #157 are still open). An ASGI middleware cannot close it: the app
    is called only once the head has been parsed."""
    import h11
    from uvicorn.protocols.http.h11_impl import H11Protocol

    class DeadlineH11Protocol(H11Protocol):
        _deadline = None

        def connection_made(self, transport) -> None:
            super().connection_made(transport)
            self._arm()

        def on_response_complete(self) -> None:
            super().on_response_complete()
            self._arm()  # the next request's time starts now

        def connection_lost(self, exc) -> None:
            if self._deadline is not None:
                self._deadline.cancel()
            super().connection_lost(exc)

        def _arm(self) -> None:
            if self._deadline is not None:
                self._deadline.cancel()
            self._deadline = self.loop.call_later(request_timeout, self._timed_out)

        def _timed_out(self) -> None:
            # IDLE: no request yet (or a partial head); SEND_BODY: the body is still coming.
            # DONE: the request is in and the app is working on it, which takes its own time.
            waiting = self.conn.their_state in (h11.IDLE, h11.SEND_BODY)
            if waiting and not self.transport.is_closing():
                self.transport.close()

    return DeadlineH11Protocol
