"""The compute path: admission of the requests that simulate or fit (ComputeQueue), their
answers streamed as NDJSON while the work goes, and what each session's running request is
doing (Work), for a page that reloads mid-wait.

A streamed answer is a series of JSON lines: {"event": "progress", "stage", "text"},
"learned" (the fitted result before its rollout), "preview" (the poses of the first
PREVIEW_SECONDS, so the page plays them at once), then "done" ({"status", "body"}: the usual
answer) or "error" ({"status", "error"}). Whatever fails before the first line (validation, a
busy queue, the language model) is an ordinary error response."""

from __future__ import annotations

import asyncio
import json
import math
import threading
import time
from contextlib import contextmanager
from typing import Callable, Iterator, TypeVar

from fastapi.concurrency import run_in_threadpool
from fastapi.responses import Response, StreamingResponse

from gaitpref.app.errors import ApiError, error_of
from gaitpref.errors import WorkerLost

T = TypeVar("T")

NDJSON = "application/x-ndjson"

Emit = Callable[[dict], None]


def quiet(event: dict) -> None:
    """emit for a caller that wants no stream (JSON answers, the study)."""


def streamed(emit: Emit) -> bool:
    """Whether anyone plays a preview: a streaming client (the page), not a JSON answer."""
    return emit is not quiet and getattr(emit, "streamed", True)


class Work:
    """What each session's running request is doing, for a page that reloads mid-wait: its
    kind ("round": candidates being made, "result": a ranking being learned), the round, the
    latest progress words and the preview sent so far. In memory: a stop ends the work, and
    recover() finishes what it had stored at the next start."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._by_session: dict[str, dict] = {}

    @contextmanager
    def track(self, session_id: str, kind: str, round_: int, emit: Emit) -> Iterator[Emit]:
        entry = {"kind": kind, "round": round_, "stage": "queued", "text": "waiting to start",
                 "since": time.time(), "preview": None, "learned": None}
        with self._lock:
            self._by_session[session_id] = entry

        def tracked(event: dict) -> None:
            name = event.get("event")
            with self._lock:
                if name == "progress":
                    entry.update(stage=event["stage"], text=event["text"])
                elif name in ("preview", "learned"):
                    entry[name] = event
            emit(event)

        tracked.streamed = emit is not quiet  # type: ignore[attr-defined]
        try:
            yield tracked
        finally:
            with self._lock:
                if self._by_session.get(session_id) is entry:
                    del self._by_session[session_id]

    def of(self, session_id: str) -> dict | None:
        with self._lock:
            entry = self._by_session.get(session_id)
            return None if entry is None else dict(entry)


class ComputeQueue:
    """Admission to the compute path: requests that simulate or fit, which the pipeline's
    executor runs `workers` at a time (one, in this process, by default). At most `limit`
    wait or compute on one worker (so `limit - 1 + workers` are admitted at once), so waiting
    compute holds a bounded share of the thread pool's threads (anyio's default is 40) and
    reads, which never wait for a worker, always find one; health runs on the event loop
    itself. One more is refused at once with 503 and a Retry-After of about one request's
    compute time. A worker lost under a request fails it with 503 too: nothing of it was
    kept (a ranking it carried is taken back), so it can simply be sent again."""

    def __init__(self, limit: int, workers: int = 1) -> None:
        self.workers = workers
        self.limit = limit - 1 + workers
        self.admitted = 0
        self.mean_s = 5.0  # a first guess at one request's compute, replaced as they finish
        self._lock = threading.Lock()
        self._tasks: set[asyncio.Future] = set()

    def retry_after(self) -> int:
        return max(1, min(120, math.ceil(self.mean_s)))

    def _enter(self) -> tuple[int, float]:
        with self._lock:
            if self.admitted >= self.limit:
                raise ApiError(503, f"the server is busy: {self.admitted} requests are waiting "
                                    "for the simulator; try again shortly",
                               {"Retry-After": str(self.retry_after())})
            self.admitted += 1
            return self.admitted, time.monotonic()

    def _leave(self, ticket: tuple[int, float]) -> None:
        ahead, t0 = ticket
        # it waited for those ahead of it, `workers` at a time, then ran
        each = (time.monotonic() - t0) / math.ceil(ahead / self.workers)
        with self._lock:
            self.admitted -= 1
            self.mean_s = 0.7 * self.mean_s + 0.3 * each

    @contextmanager
    def admit(self) -> Iterator[None]:
        ticket = self._enter()
        try:
            yield
        finally:
            self._leave(ticket)

    def _call(self, fn: Callable[..., T], *args, **kwargs) -> T:
        try:
            return fn(*args, **kwargs)
        except WorkerLost as exc:
            raise ApiError(503, f"{exc}; nothing of this request was kept, send it again",
                           {"Retry-After": str(self.retry_after())}) from None

    async def run(self, fn: Callable[..., T], *args) -> T:
        """fn(*args) in the thread pool, admitted to the compute path."""
        with self.admit():
            return await run_in_threadpool(self._call, fn, *args)

    async def stream(self, fn: Callable[..., dict], *args, status: int = 200) -> Response:
        """fn(*args, emit=...) in the thread pool, admitted to the compute path, answered as
        NDJSON: each emitted event as it happens, then "done" with fn's answer. The work runs
        to its end even if the client leaves (its results are stored: a reload finds them)."""
        ticket = self._enter()  # a 503 before anything is sent
        loop = asyncio.get_running_loop()
        events: asyncio.Queue = asyncio.Queue()

        def put(item) -> None:
            loop.call_soon_threadsafe(events.put_nowait, item)

        def work() -> None:
            try:
                put(("done", self._call(fn, *args, emit=lambda event: put(("event", event)))))
            except Exception as exc:  # noqa: BLE001 (sent to the client as an error event)
                put(("error", exc))

        async def run_work() -> None:
            try:
                await run_in_threadpool(work)
            finally:
                self._leave(ticket)

        task = asyncio.ensure_future(run_work())
        self._tasks.add(task)  # the loop keeps only weak references to tasks
        task.add_done_callback(self._tasks.discard)
        first = await events.get()
        if first[0] == "error":  # nothing sent yet: an ordinary error response
            raise first[1]

        async def lines():
            item = first
            while True:
                kind, value = item
                if kind == "event":
                    yield ndjson_line(value)
                elif kind == "done":
                    yield ndjson_line({"event": "done", "status": status, "body": value})
                    return
                else:
                    code, message, _ = error_of(value)
                    yield ndjson_line({"event": "error", "status": code, "error": message})
                    return
                item = await events.get()

        return StreamingResponse(lines(), status_code=status, media_type=NDJSON,
                                 headers={"Cache-Control": "no-store"})


def ndjson_line(event: dict) -> bytes:
    return json.dumps(event, separators=(",", ":")).encode() + b"\n"
