"""The FastAPI app behind `gaitpref serve`: the JSON API, the static page, playback data.

Bodies are pydantic models (gaitpref.app.requests): FastAPI validates them before a handler
runs, and the exception handlers here turn every failure (validation, a rule of the round,
an unknown route) into a 4xx with one line, {"error": "<what is wrong>"}; never a 500 for
bad input. Handlers hold no SQL: every read and write is a Store method.

Streaming: the requests that simulate (a new session, a ranking, a refine) answer with one
JSON object as before, or, when the request says `Accept: application/x-ndjson`, with a
stream of JSON lines as the work goes: {"event": "progress", "stage", "text"}, "learned"
(the fitted result before its rollout), "preview" (the poses of the first PREVIEW_SECONDS,
so the page plays them at once), then "done" ({"status", "body"}: the usual answer) or
"error" ({"status", "error"}). Whatever fails before the first line (validation, a busy
queue, the language model) is an ordinary error response. A new session's first line is
{"event": "session", "session_id", ...}: its row is stored before anything is simulated, and
GET /api/sessions/{id} says what a session's running request is doing ("working"), so a page
reloaded at any point of a wait finds the session and the wait again."""

from __future__ import annotations

import asyncio
import json
import logging
import math
import secrets
import shutil
import threading
import time
from contextlib import asynccontextmanager, contextmanager
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Callable, Iterator, TypeVar

from fastapi import FastAPI, Request
from fastapi.concurrency import run_in_threadpool
from fastapi.exceptions import RequestValidationError
from fastapi.responses import FileResponse, JSONResponse, Response, StreamingResponse
from fastapi.staticfiles import StaticFiles
from starlette.exceptions import HTTPException as StarletteHTTPException

from gaitpref.app.pipeline import PREVIEW_SECONDS, Learned, Pipeline, robot_command_json
from gaitpref.app.poses import model_geoms
from gaitpref.app.requests import (N_MAX, N_MIN, BehaviourRequest, DeleteRequest, EmptyRequest,
                                   RankingRequest, RenameRequest, SessionRequest,
                                   validation_message)
from gaitpref.app.store import NameTaken, NewCandidate, NewResult, Store, StoreConflict
from gaitpref.app.views import (behaviour_json, candidate_fields, candidate_json, is_study,
                                relative_json, result_fields, result_json)
from gaitpref.errors import GaitprefError, WorkerLost
from gaitpref.language.base import MAX_DESCRIPTION
from gaitpref.preference.ranking import Ranking
from gaitpref.task.omega import COMPONENTS, Omega

log = logging.getLogger("gaitpref.app")

T = TypeVar("T")

DEFAULT_N = 4
MAX_BODY = 64 * 1024  # bytes: the largest body any route needs is a ranking of 9 ids
NDJSON = "application/x-ndjson"

Emit = Callable[[dict], None]


def _quiet(event: dict) -> None:
    """emit for a caller that wants no stream (JSON answers, the study)."""


def _streamed(emit: Emit) -> bool:
    """Whether anyone plays a preview: a streaming client (the page), not a JSON answer."""
    return emit is not _quiet and getattr(emit, "streamed", True)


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

        tracked.streamed = emit is not _quiet  # type: ignore[attr-defined]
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


class ApiError(Exception):
    def __init__(self, status: int, message: str, headers: dict[str, str] | None = None,
                 extra: dict | None = None) -> None:
        super().__init__(message)
        self.status = status
        self.message = message
        self.headers = headers
        self.extra = extra  # more fields of the error body (e.g. a suggested name)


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
                    yield _line(value)
                elif kind == "done":
                    yield _line({"event": "done", "status": status, "body": value})
                    return
                else:
                    code, message, _ = error_of(value)
                    yield _line({"event": "error", "status": code, "error": message})
                    return
                item = await events.get()

        return StreamingResponse(lines(), status_code=status, media_type=NDJSON,
                                 headers={"Cache-Control": "no-store"})


def _line(event: dict) -> bytes:
    return json.dumps(event, separators=(",", ":")).encode() + b"\n"


@dataclass(frozen=True)
class Settings:
    data_dir: Path
    db_path: Path | None = None
    backend: str = "offline"
    policy: str = "controller"  # the gait controller; "learned": the shipped robot-format gait policy
    seconds: float = 10.0
    videos: bool = True
    max_queue: int = 8  # requests admitted to the compute path at once (one computes)
    max_sessions: int = 1000  # a session's rollouts take ~2.5 MB without video
    min_free_mb: int = 500  # work that writes rollouts stops below this much free disk

    @property
    def db(self) -> Path:
        return self.db_path or (self.data_dir / "gaitpref.sqlite3")


def static_dir() -> Path:
    return Path(str(resources.files("gaitpref.app").joinpath("static")))


def check_order(order: list[list[str]], ids: list[str]) -> list[list[int]]:
    """Groups of candidate ids (best first; a group is a tie) -> groups of candidate indices,
    every candidate of the round ranked exactly once."""
    index = {cid: i for i, cid in enumerate(ids)}
    seen: set[str] = set()
    groups: list[list[int]] = []
    for group in order:
        members = []
        for cid in group:
            if cid not in index:
                raise ApiError(400, f"{cid!r} is not a candidate of this round "
                                    f"(its candidates are {', '.join(ids)})")
            if cid in seen:
                raise ApiError(400, f"candidate {cid!r} appears more than once in the ranking")
            seen.add(cid)
            members.append(index[cid])
        groups.append(members)
    missing = [cid for cid in ids if cid not in seen]
    if missing:
        raise ApiError(400, f"the ranking is incomplete: {', '.join(missing)} not ranked; "
                            "rank every candidate of the round")
    Ranking(tuple(map(tuple, groups))).check_informative("candidate")  # a RankingError: 400
    return groups


# the app -----------------------------------------------------------------------------------------
class App:
    """The handlers' state and logic, framework-free (sync: they run in the thread pool)."""

    def __init__(self, settings: Settings, executor=None) -> None:
        """executor: where rollouts simulate (gaitpref.executor; default this process)."""
        self.settings = settings
        self.store = Store(settings.db)
        self.work = Work()
        self.pipeline = Pipeline(settings.data_dir, settings.backend, settings.policy,
                                 settings.seconds, self.store if settings.videos else None,
                                 executor=executor)
        self.queue = ComputeQueue(settings.max_queue, self.pipeline.executor.slots)
        self._model_json: bytes | None = None

    def model_json(self) -> bytes:
        if self._model_json is None:
            self._model_json = json.dumps(model_geoms(), separators=(",", ":")).encode()
        return self._model_json

    # limits -----------------------------------------------------------------------------------
    def check_room(self, new_sessions: int = 0) -> None:
        """507 before any work when the sessions cap or the disk would be passed."""
        if new_sessions:
            held, cap = self.store.count_sessions(), self.settings.max_sessions
            if held + new_sessions > cap:
                raise ApiError(507, f"this server holds {held} sessions and takes at most {cap} "
                                    "(serve --max-sessions); no new session can be started")
        free_mb = shutil.disk_usage(self.settings.data_dir).free // (1 << 20)
        if free_mb < self.settings.min_free_mb:
            raise ApiError(507, f"the server's data disk has {free_mb} MB free and keeps at least "
                                f"{self.settings.min_free_mb} MB (serve --min-free-mb); nothing "
                                "new can be simulated")

    # sessions ---------------------------------------------------------------------------------
    def create_session(self, description: str, n: int, backend: str, kind: str = "interactive",
                       checked: bool = False, emit: Emit = _quiet) -> dict:
        """checked: the caller made room already (a study trial starts two sessions)."""
        if not checked:
            self.check_room(new_sessions=1)
        proposals, understanding = self.pipeline.propose(description, n, seed=0, backend=backend)
        # The id is the session's only key (whoever has it may rank, refine and save): 128
        # random bits, and never listed anywhere public.
        session_id = secrets.token_hex(16)
        self.store.create_session(session_id, description, n, backend, self.settings.policy, kind,
                                  understanding=understanding)
        emit({"event": "session", "session_id": session_id, "round": 1,
              "description": description, "n": n, "understanding": understanding})
        return self._first_round(session_id, description, n, proposals, emit)

    def _first_round(self, session_id: str, description: str, n: int,
                     proposals: list[tuple[Omega, str]], emit: Emit = _quiet) -> dict:
        head = {"session_id": session_id, "round": 1, "description": description, "n": n,
                "source": "language", "relative_to": None}
        with self.work.track(session_id, "round", 1, emit) as emit:
            candidates = self._simulate_candidates(proposals, emit, head)
            self.store.add_round(session_id, 1, "language", candidates)
        return self.round_json(session_id, 1)

    def _simulate_candidates(self, proposals: list[tuple[Omega, str]], emit: Emit, head: dict,
                             last: Omega | None = None) -> list[NewCandidate]:
        """The candidates' rollouts; `emit` gets a "preview" of them (their first seconds, with
        the fields the cards show) before the rest is simulated."""
        ids = ["c" + secrets.token_hex(5) for _ in proposals]
        omegas = [o for o, _ in proposals]

        def preview(poses: list[dict]) -> None:
            emit({"event": "preview", "kind": "round", **head, "seconds": self.settings.seconds,
                  "preview_seconds": min(PREVIEW_SECONDS, self.settings.seconds),
                  "candidates": [{**candidate_fields(cid, i, omega, why, last=last), "poses": p}
                                 for i, (cid, (omega, why), p) in
                                 enumerate(zip(ids, proposals, poses))]})
            if self.settings.seconds > PREVIEW_SECONDS:
                emit(_progress("finishing", f"simulating the rest of the {self.settings.seconds:g} s"))

        self._wait_note(emit)
        emit(_progress("simulating", f"simulating {len(omegas)} candidates"))
        stored = self.pipeline.simulate(omegas, on_preview=preview if _streamed(emit) else None)
        return [NewCandidate(cid, omega.to_list(), why, s.hash, s.summary)
                for cid, (omega, why), s in zip(ids, proposals, stored)]

    def _wait_note(self, emit: Emit) -> None:
        if self.pipeline.busy():
            emit(_progress("waiting", "waiting for the simulator: another request is running"))

    def last_result_omega(self, session_id: str, round_: int) -> Omega | None:
        """The deployed result a refine round `round_` was built around (round_ - 1's)."""
        if round_ <= 1:
            return None
        ranking = self.store.latest_ranking(session_id, round_ - 1)
        result = self.store.result_for(ranking["id"]) if ranking else None
        return None if result is None else Omega.from_sequence(json.loads(result["omega_deployed"]))

    def _round_head(self, session, round_: int, source: str) -> dict:
        last = self.last_result_omega(session["id"], round_) if source == "refine" else None
        return {"session_id": session["id"], "round": round_, "description": session["description"],
                "n": session["n"], "source": source,
                "relative_to": None if last is None else relative_json(round_ - 1, last)}

    def round_json(self, session_id: str, round_: int) -> dict:
        session = self.store.session(session_id)
        source = next(r["source"] for r in self.store.rounds(session_id) if r["round"] == round_)
        head = self._round_head(session, round_, source)
        last = None if head["relative_to"] is None else Omega.from_sequence(head["relative_to"]["omega"])
        return {**head, "candidates": [candidate_json(r, is_study(session), last)
                                       for r in self.store.candidates(session_id, round_)]}

    def require_session(self, session_id: str, study: bool = False):
        """The session; a user-study set only when `study` (the study's own routes, which
        keep its trial's rules: ranked once the finals are shown, closed once rated)."""
        session = self.store.session(session_id)
        if session is None:
            raise ApiError(404, f"no session {session_id!r}")
        if is_study(session) and not study:
            raise ApiError(409, "this session is a set of a user-study trial; it is ranked on "
                                "the study page and cannot be changed here")
        return session

    def history(self, session_id: str) -> dict:
        session = self.require_session(session_id, study=True)
        blind = is_study(session)
        rounds = []
        for r in self.store.rounds(session_id):
            rankings = self.store.rankings(session_id, r["round"])
            latest = rankings[-1] if rankings else None
            result = self.store.result_for(latest["id"]) if latest else None
            head = self._round_head(session, r["round"], r["source"])
            last = (None if head["relative_to"] is None
                    else Omega.from_sequence(head["relative_to"]["omega"]))
            rounds.append({
                "round": r["round"], "source": r["source"], "created": r["created"],
                "relative_to": head["relative_to"],
                "candidates": [candidate_json(c, blind, last) for c in
                               self.store.candidates(session_id, r["round"])],
                "ranking": json.loads(latest["ranking"]) if latest else None,
                "rankings": [{"order": json.loads(k["ranking"]), "created": k["created"]}
                             for k in rankings],
                "result": result_json(result) if result else None,
            })
        latest_result = self.store.latest_result(session_id)
        understanding = session["understanding"] if "understanding" in session.keys() else None
        return {"session_id": session_id, "description": session["description"],
                "n": session["n"], "policy": session["policy"], "created": session["created"],
                "understanding": None if understanding is None else json.loads(understanding),
                # what a request of this session is doing now (a reloaded page waits for it)
                "working": self.work.of(session_id),
                # the library entries this session's id may rename or delete
                "saved": [] if blind else self.store.behaviour_ids_of(session_id),
                # a study set's method stays hidden from its participant
                "backend": None if blind else session["backend"],
                "kind": "study" if blind else session["kind"], "rounds": rounds,
                "round": rounds[-1]["round"] if rounds else 0,
                "result": result_json(latest_result) if latest_result else None}

    # ranking -> result ------------------------------------------------------------------------
    def submit_ranking(self, session_id: str, order: list[list[str]], study: bool = False,
                       emit: Emit = _quiet) -> dict:
        self.require_session(session_id, study)
        round_ = self.store.latest_round(session_id)
        if round_ == 0:
            raise ApiError(409, "this session's candidates are still being made; rank them once "
                                "they are shown")
        cands = self.store.candidates(session_id, round_)
        groups = check_order(order, [c["id"] for c in cands])
        self.check_room()
        ranking = [[cands[i]["id"] for i in g] for g in groups]
        # The ranking is committed before the fit starts: a server killed while fitting keeps
        # it and fits it on its next start (recover).
        try:
            ranking_id = self.store.add_ranking(session_id, round_, ranking)
        except StoreConflict as exc:
            raise ApiError(409, str(exc)) from None
        try:
            with self.work.track(session_id, "result", round_, emit) as emit:
                row = self._fit(session_id, round_, ranking_id, cands, groups, emit)
        except GaitprefError:  # the ranking itself cannot be learned from: take it back
            self.store.drop_ranking(ranking_id)
            raise
        except StoreConflict as exc:  # a study trial's finals were fixed while it was fitted
            self.store.drop_ranking(ranking_id)
            raise ApiError(409, f"{exc}; this ranking came too late and was not kept") from None
        return {"session_id": session_id, **result_json(row)}

    def _fit(self, session_id: str, round_: int, ranking_id: int, cands, groups,
             emit: Emit = _quiet):
        self._wait_note(emit)
        emit(_progress("learning", "learning from your ranking"))
        learned = self.pipeline.learn([c["rollout"] for c in cands], groups)
        emit({"event": "learned", "session_id": session_id,
              **result_fields(round_, learned.omega, learned.deployed, learned.uncertainty,
                              _finite(learned.loss), learned.accuracy,
                              learned.gait_probabilities)})
        emit(_progress("simulating", "simulating the learned behaviour"))

        def preview(poses: list[dict]) -> None:
            emit({"event": "preview", "kind": "result", "session_id": session_id, "round": round_,
                  "seconds": self.settings.seconds,
                  "preview_seconds": min(PREVIEW_SECONDS, self.settings.seconds),
                  "poses": poses[0]})
            if self.settings.seconds > PREVIEW_SECONDS:
                emit(_progress("finishing", f"simulating the rest of the {self.settings.seconds:g} s"))

        stored = self.pipeline.simulate([learned.deployed],
                                        on_preview=preview if _streamed(emit) else None)[0]
        self.store.add_result(ranking_id, session_id, round_, NewResult(
            learned.omega.to_list(), learned.deployed.to_list(), learned.uncertainty,
            _finite(learned.loss), learned.accuracy, stored.hash, stored.summary,
            learned.gait_probabilities))
        return self.store.result_for(ranking_id)

    def _fit_stored(self, ranking) -> object:
        cands = self.store.candidates(ranking["session_id"], ranking["round"])
        index = {c["id"]: i for i, c in enumerate(cands)}
        groups = [[index[cid] for cid in g] for g in json.loads(ranking["ranking"])]
        return self._fit(ranking["session_id"], ranking["round"], ranking["id"], cands, groups)

    def recover(self) -> int:
        """Make the first round of every session a stop cut off before it had one, and fit
        every ranking whose fit a stop cut off; the number recovered."""
        done = 0
        for session in self.store.sessions_without_rounds():
            if is_study(session):  # its trial was never stored: nobody can reach it
                continue
            try:
                proposals, _ = self.pipeline.propose(session["description"], session["n"], seed=0,
                                                     backend=session["backend"])
                self._first_round(session["id"], session["description"], session["n"], proposals)
                done += 1
            except (GaitprefError, StoreConflict) as exc:  # e.g. the LLM is unreachable now
                log.warning("session %s: its first round not recovered: %s", session["id"], exc)
        for ranking in self.store.pending_rankings():
            try:
                self._fit_stored(ranking)
                done += 1
            except GaitprefError as exc:  # e.g. its rollout files were deleted; keep the ranking
                log.warning("ranking %s of session %s not recovered: %s", ranking["id"],
                            ranking["session_id"], exc)
            except StoreConflict:  # a study trial's finals were fixed before it was fitted
                self.store.drop_ranking(ranking["id"])
        return done

    def _result(self, session_id: str, round_: int):
        """The result of the round's latest ranking (fitted now if a stop cut it off)."""
        ranking = self.store.latest_ranking(session_id, round_)
        if ranking is None:
            return None
        return self.store.result_for(ranking["id"]) or self._fit_stored(ranking)

    def refine(self, session_id: str, emit: Emit = _quiet) -> dict:
        session = self.require_session(session_id)
        round_ = self.store.latest_round(session_id)
        result = self._result(session_id, round_)
        if result is None:
            raise ApiError(409, f"round {round_} has no ranking yet; rank its candidates first")
        probs = result["gait_probabilities"]
        learned = Learned(Omega.from_sequence(json.loads(result["omega"])),
                          Omega.from_sequence(json.loads(result["omega_deployed"])),
                          json.loads(result["uncertainty"]), result["loss"], result["accuracy"], 0.0,
                          None if probs is None else json.loads(probs))
        seed = int(session_id[:8], 16) + round_ if _is_hex(session_id[:8]) else round_
        self.check_room()
        head = {"session_id": session_id, "round": round_ + 1, "description": session["description"],
                "n": session["n"], "source": "refine",
                "relative_to": relative_json(round_, learned.deployed)}
        with self.work.track(session_id, "round", round_ + 1, emit) as emit:
            seen = {Omega.from_sequence(json.loads(c["omega"])).gait
                    for r in range(1, round_ + 1) for c in self.store.candidates(session_id, r)}
            candidates = self._simulate_candidates(self.pipeline.refine(learned, session["n"], seed, seen),
                                                   emit, head, last=learned.deployed)
            try:
                self.store.add_round(session_id, round_ + 1, "refine", candidates)
            except StoreConflict:
                raise ApiError(409, "another refine of this session finished first; reload it") from None
        return self.round_json(session_id, round_ + 1)

    # behaviours -------------------------------------------------------------------------------
    def save_behaviour(self, name: str, session_id: str) -> dict:
        self.require_session(session_id)
        round_ = self.store.latest_round(session_id)
        result = self._result(session_id, round_) or self.store.latest_result(session_id)
        if result is None:
            raise ApiError(409, "this session has nothing learned yet; rank and learn first")
        behaviour_id = "b" + secrets.token_hex(5)
        with _name_conflict():
            self.store.add_behaviour(behaviour_id, name, session_id, result["id"])
        return behaviour_json(self.store.behaviour(behaviour_id))

    def behaviour(self, behaviour_id: str) -> dict:
        return behaviour_json(self._behaviour_row(behaviour_id))

    def _behaviour_row(self, behaviour_id: str):
        row = self.store.behaviour(behaviour_id)
        if row is None:
            raise ApiError(404, f"no behaviour {behaviour_id!r}")
        return row

    def _owned(self, behaviour_id: str, session_id: str):
        """The behaviour, if `session_id` is the key of the session it was saved from."""
        row = self._behaviour_row(behaviour_id)
        if not secrets.compare_digest(row["session_id"].encode(), session_id.encode()):
            raise ApiError(403, "only the session this behaviour was saved from may change it; "
                                "session_id is not that session")
        return row

    def rename_behaviour(self, behaviour_id: str, name: str, session_id: str) -> dict:
        self._owned(behaviour_id, session_id)
        with _name_conflict():
            self.store.rename_behaviour(behaviour_id, name)
        return behaviour_json(self.store.behaviour(behaviour_id))

    def delete_behaviour(self, behaviour_id: str, session_id: str) -> dict:
        row = self._owned(behaviour_id, session_id)
        self.store.delete_behaviour(behaviour_id)
        return {"id": behaviour_id, "name": row["name"], "deleted": True}


def _progress(stage: str, text: str) -> dict:
    return {"event": "progress", "stage": stage, "text": text}


@contextmanager
def _name_conflict() -> Iterator[None]:
    try:
        yield
    except NameTaken as exc:
        raise ApiError(409, f"a behaviour named {exc.name!r} is in the library already; choose "
                            f"another name (e.g. {exc.suggestion!r}) or rename the saved one",
                       extra={"suggestion": exc.suggestion}) from None


def attachment(name: str, suffix: str) -> str:
    """Content-Disposition for a download named after `name`: an ASCII filename for old
    clients and RFC 5987's filename* with the name in UTF-8 (a header is Latin-1: a name with
    other letters in the plain filename was a 500)."""
    from urllib.parse import quote

    stem = name[:60]
    ascii_stem = "".join(ch if ch.isascii() and (ch.isalnum() or ch in "-_") else "_" for ch in stem)
    return (f'attachment; filename="{ascii_stem or "behaviour"}{suffix}"; '
            f"filename*=UTF-8''{quote(stem + suffix, safe='')}")


def _finite(x: float) -> float:
    return float(x) if math.isfinite(x) else 1e300


def _is_hex(text: str) -> bool:
    return bool(text) and all(c in "0123456789abcdef" for c in text)


def error_response(status: int, message: str, headers: dict | None = None,
                   extra: dict | None = None) -> JSONResponse:
    # A message may quote input; a lone surrogate in it must not turn the 4xx into a 500.
    message = message.encode("utf-8", "backslashreplace").decode("utf-8")
    return JSONResponse({"error": message, **(extra or {})}, status_code=status, headers=headers)


def error_of(exc: Exception) -> tuple[int, str, dict | None]:
    """(status, one-line message, headers) for an error raised by a handler's work."""
    from gaitpref.language.errors import LLMError

    if isinstance(exc, ApiError):
        return exc.status, exc.message, exc.headers
    if isinstance(exc, LLMError):  # the language model failed, not the request
        log.warning("language backend failed: %s", exc)
        return 502, (f"the language backend failed: {llm_failure(exc)}; the server's log has "
                     "the details"), None
    if isinstance(exc, GaitprefError):
        return 400, str(exc), None
    log.error("internal error", exc_info=exc)
    return 500, f"internal error: {type(exc).__name__}", None


def llm_failure(exc: Exception) -> str:
    """What went wrong with the LLM, in words of the app's own: an upstream message can hold
    the base URL's credentials or the request's headers (some servers echo Authorization), so
    none of its text reaches an HTTP client; the operator finds it in the log."""
    from gaitpref.language import errors

    for kind, words in ((errors.LLMAuthError, "the LLM server rejected the API key"),
                        (errors.LLMTimeoutError, "the LLM server did not answer in time"),
                        (errors.LLMConnectionError, "the LLM server could not be reached"),
                        (errors.LLMRefusalError, "the model declined to answer"),
                        (errors.LLMResponseError, "the model gave no usable answer")):
        if isinstance(exc, kind):
            return words
    return "the LLM server refused or failed the request"


def _body_problem(exc: Exception) -> str:
    """FastAPI answers 400 "There was an error parsing the body" for any failure reading or
    decoding the body (fastapi/routing.py, get_request_handler); say which."""
    cause = exc.__cause__
    if isinstance(cause, RecursionError):
        return "request body is nested too deeply"
    if isinstance(cause, UnicodeDecodeError):
        return "request body is not valid UTF-8 JSON"
    return "the request body could not be read"


def create_app(settings: Settings, executor=None) -> FastAPI:
    """executor: where rollouts simulate (gaitpref.executor; default this process); the app
    closes it when it stops."""
    state = App(settings, executor)

    @asynccontextmanager
    async def lifespan(app: FastAPI):
        # Load the embedder, policy and MuJoCo before the first request, then finish the fits
        # a stop cut off, so a restarted server shows every submitted ranking's result.
        await run_in_threadpool(state.pipeline.warm_up)
        await run_in_threadpool(state.model_json)
        recovered = await run_in_threadpool(state.recover)
        if recovered:
            log.warning("fitted %d ranking(s) that the last stop cut off", recovered)
        yield
        state.pipeline.close()
        state.pipeline.executor.close()

    app = FastAPI(title="gaitpref", docs_url=None, redoc_url=None, openapi_url=None,
                  lifespan=lifespan, max_body_size=MAX_BODY)
    app.state.gaitpref = state

    @app.exception_handler(ApiError)
    async def _api_error(request: Request, exc: ApiError):
        return error_response(exc.status, exc.message, exc.headers, exc.extra)

    @app.exception_handler(RequestValidationError)
    async def _validation(request: Request, exc: RequestValidationError):
        return error_response(400, validation_message(list(exc.errors())))

    @app.exception_handler(StarletteHTTPException)
    async def _http(request: Request, exc: StarletteHTTPException):
        message = exc.detail if isinstance(exc.detail, str) else "request failed"
        headers = None
        if exc.status_code == 404 and message == "Not Found":
            message = f"no such resource: {request.url.path}"
        elif exc.status_code == 405:
            message = f"{request.method} is not allowed on {request.url.path}"
        elif exc.status_code == 413:  # FastAPI stopped reading a chunked body at the limit
            message = f"request body is over the limit of {MAX_BODY} bytes"
            headers = {"Connection": "close"}  # else uvicorn reads (and drops) the rest of it
        elif exc.status_code == 400 and message == "There was an error parsing the body":
            message = _body_problem(exc)
        return error_response(exc.status_code, message, headers)

    @app.exception_handler(GaitprefError)
    async def _gaitpref(request: Request, exc: GaitprefError):
        status, message, _ = error_of(exc)
        return error_response(status, message)

    @app.exception_handler(Exception)
    async def _internal(request: Request, exc: Exception):
        log.exception("internal error on %s", request.url.path)
        return error_response(500, f"internal error: {type(exc).__name__}")

    # the page ---------------------------------------------------------------------------------
    static = static_dir()

    @app.get("/", include_in_schema=False)
    def index():
        return FileResponse(static / "index.html", headers={"Cache-Control": "no-cache"})

    app.mount("/static", StaticFiles(directory=static), name="static")

    # the API ----------------------------------------------------------------------------------
    @app.get("/api/health")
    async def health():
        return {"ok": True, "backend": settings.backend, "policy": settings.policy,
                "seconds": settings.seconds, "n_min": N_MIN, "n_max": N_MAX,
                "max_description": MAX_DESCRIPTION}

    @app.get("/api/model")
    async def model():  # made at warm-up
        return Response(state.model_json(), media_type="application/json",
                        headers={"Cache-Control": "public, max-age=3600"})

    async def compute(request: Request, fn: Callable[..., dict], *args, status: int = 200):
        """fn's answer as one JSON object, or streamed as NDJSON if the client asks."""
        if NDJSON in request.headers.get("accept", ""):
            return await state.queue.stream(fn, *args, status=status)
        return JSONResponse(await state.queue.run(fn, *args), status_code=status)

    @app.post("/api/sessions", status_code=201)
    async def create_session(request: Request, body: SessionRequest):
        return await compute(request, state.create_session, body.description,
                             body.n or DEFAULT_N, body.backend or settings.backend, status=201)

    @app.get("/api/sessions/{session_id}")
    async def get_session(session_id: str):
        return await run_in_threadpool(state.history, session_id)

    @app.post("/api/sessions/{session_id}/ranking")
    async def ranking(request: Request, session_id: str, body: RankingRequest):
        return await compute(request, state.submit_ranking, session_id, body.order)

    @app.post("/api/sessions/{session_id}/refine")
    async def refine(request: Request, session_id: str, body: EmptyRequest):
        return await compute(request, state.refine, session_id)

    @app.get("/api/behaviours")
    async def behaviours():
        rows = await run_in_threadpool(state.store.behaviours)
        return {"behaviours": [behaviour_json(r) for r in rows]}

    @app.post("/api/behaviours", status_code=201)
    async def save_behaviour(body: BehaviourRequest):
        out = await run_in_threadpool(state.save_behaviour, body.name, body.session_id)
        return JSONResponse(out, status_code=201)

    @app.get("/api/behaviours/{behaviour_id}")
    async def get_behaviour(behaviour_id: str):
        return await run_in_threadpool(state.behaviour, behaviour_id)

    @app.patch("/api/behaviours/{behaviour_id}")
    async def rename_behaviour(behaviour_id: str, body: RenameRequest):
        return await run_in_threadpool(state.rename_behaviour, behaviour_id, body.name,
                                       body.session_id)

    # DELETE is never a CORS "simple" request (a cross-site page needs a preflight, which this
    # server does not answer), so the guard's JSON rule for POST bodies is not needed here.
    @app.delete("/api/behaviours/{behaviour_id}")
    async def delete_behaviour(behaviour_id: str, body: DeleteRequest):
        return await run_in_threadpool(state.delete_behaviour, behaviour_id, body.session_id)

    @app.get("/api/behaviours/{behaviour_id}/export")
    async def export_behaviour(behaviour_id: str):
        b = await run_in_threadpool(state.behaviour, behaviour_id)
        doc = {"format": "gaitpref-behaviour/1", "name": b["name"], "description": b["description"],
               "omega": b["omega"], "omega_deployed": b["omega_deployed"],
               "omega_words": b["omega_words"], "components": list(COMPONENTS),
               "uncertainty": b["uncertainty"], "summary": b["summary"], "policy": settings.policy,
               "round": b["round"], "created": b["created"],
               "rollout": b["rollout"],
               "robot": robot_command_json(Omega.from_sequence(b["omega_deployed"]))}
        return Response(json.dumps(doc, indent=2) + "\n", media_type="application/json",
                        headers={"Content-Disposition": attachment(b["name"], ".json")})

    @app.get("/api/rollouts/{digest}/poses")
    def poses(digest: str):
        path = state.pipeline.poses_path(digest)
        if path is None:
            raise ApiError(404, f"no rollout {digest!r}")
        return FileResponse(path, media_type="application/json",
                            headers={"Cache-Control": "public, max-age=31536000, immutable"})

    @app.get("/api/rollouts/{digest}/summary")
    def summary(digest: str):
        if not state.pipeline.rollout_exists(digest):
            raise ApiError(404, f"no rollout {digest!r}")
        return FileResponse(state.pipeline.rollout_dir / digest / "summary.json",
                            media_type="application/json")

    @app.get("/api/rollouts/{digest}/video.mp4")
    def video(digest: str):
        if not state.pipeline.rollout_exists(digest):
            raise ApiError(404, f"no rollout {digest!r}")
        try:
            path = state.pipeline.video_path(digest, render=True)
        except Exception as exc:  # no GL here, say so rather than 500
            raise ApiError(503, f"the video could not be rendered on this machine: {exc}") from None
        return FileResponse(path, media_type="video/mp4")

    return app
