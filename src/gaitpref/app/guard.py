"""What every request passes before the FastAPI app sees it (the outermost ASGI layer).

A body that declares a Content-Length over the limit is refused here with the API's JSON
413, before a byte of it is read. (FastAPI's own max_body_size, set on the app, counts the
bytes of a chunked body as they arrive and stops at the limit; but for a declared length
Starlette's RequestBodyLimitMiddleware replaces whatever response the app sends with a
plain-text 413, starlette/middleware/body_limit.py send_with_limit, which would break the
{"error": ...} contract.)"""

from __future__ import annotations

import json

from starlette.types import ASGIApp, Receive, Scope, Send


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
    def __init__(self, app: ASGIApp, max_body: int) -> None:
        self.app = app
        self.max_body = max_body

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] == "http":
            length = _header(scope, b"content-length")
            if length is not None and length.strip().isdigit() and int(length) > self.max_body:
                await send_error(send, 413, f"request body is {int(length)} bytes; the limit is "
                                            f"{self.max_body}", close=True)
                return
        await self.app(scope, receive, send)
