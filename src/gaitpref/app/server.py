"""The FastAPI app behind `gaitpref serve`: the JSON API, the static page, playback data.

Bodies are pydantic models (gaitpref.app.requests): FastAPI validates them before a handler
runs, and the exception handlers here turn every failure (validation, a rule of the round,
an unknown route) into a 4xx with one line, {"error": "<what is wrong>"}; never a 500 for
bad input. Handlers hold no SQL: every read and write is a Store method."""

from __future__ import annotations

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
from fastapi.responses import FileResponse, JSONResponse, Response
from fastapi.staticfiles import StaticFiles
from starlette.exceptions import HTTPException as StarletteHTTPException

from gaitpref.app.pipeline import Learned, Pipeline
from gaitpref.app.poses import model_geoms
from gaitpref.app.requests import (N_MAX, N_MIN, BehaviourRequest, EmptyRequest, RankingRequest,
                                   SessionRequest, validation_message)
from gaitpref.app.store import NewCandidate, NewResult, Store, StoreConflict
from gaitpref.app.views import behaviour_json, candidate_json, is_study, result_json
from gaitpref.errors import GaitprefError
from gaitpref.language.base import MAX_DESCRIPTION
from gaitpref.task.omega import COMPONENTS, Omega

log = logging.getLogger("gaitpref.app")

T = TypeVar("T")

DEFAULT_N = 4
MAX_BODY = 64 * 1024  # bytes: the largest body any route needs is a ranking of 9 ids


class ApiError(Exception):
    def __init__(self, status: int, message: str, headers: dict[str, str] | None = None) -> None:
        super().__init__(message)
        self.status = status
        self.message = message
        self.headers = headers


class ComputeQueue:
    """Admission to the compute path: requests that simulate or fit, which the pipeline's
    compute lock runs one at a time. At most `limit` are admitted at once, so waiting compute
    holds at most `limit` of the thread pool's threads (anyio's default is 40) and reads, which
    never take the lock, always find one; health runs on the event loop itself. One more is
    refused at once with 503 and a Retry-After of about one request's compute time."""

    def __init__(self, limit: int) -> None:
        self.limit = limit
        self.admitted = 0
        self.mean_s = 5.0  # a first guess at one request's compute, replaced as they finish
        self._lock = threading.Lock()

    def retry_after(self) -> int:
        return max(1, min(120, math.ceil(self.mean_s)))

    @contextmanager
    def admit(self) -> Iterator[None]:
        with self._lock:
            if self.admitted >= self.limit:
                raise ApiError(503, f"the server is busy: {self.admitted} requests are waiting "
                                    "for the simulator; try again shortly",
                               {"Retry-After": str(self.retry_after())})
            self.admitted += 1
            ahead = self.admitted
        t0 = time.monotonic()
        try:
            yield
        finally:
            each = (time.monotonic() - t0) / ahead  # it waited for those ahead of it, then ran
            with self._lock:
                self.admitted -= 1
                self.mean_s = 0.7 * self.mean_s + 0.3 * each

    async def run(self, fn: Callable[..., T], *args) -> T:
        """fn(*args) in the thread pool, admitted to the compute path."""
        with self.admit():
            return await run_in_threadpool(fn, *args)


@dataclass(frozen=True)
class Settings:
    data_dir: Path
    db_path: Path | None = None
    backend: str = "offline"
    policy: str = "learned"  # the shipped PPO policy; "controller": the gait controller alone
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
    if len(groups) == 1:
        raise ApiError(400, "the ranking ties every candidate, which says nothing to learn from; "
                            "order at least two groups")
    return groups


# the app -----------------------------------------------------------------------------------------
class App:
    """The handlers' state and logic, framework-free (sync: they run in the thread pool)."""

    def __init__(self, settings: Settings) -> None:
        self.settings = settings
        self.store = Store(settings.db)
        self.queue = ComputeQueue(settings.max_queue)
        self.pipeline = Pipeline(settings.data_dir, settings.backend, settings.policy,
                                 settings.seconds, self.store if settings.videos else None)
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
                       checked: bool = False) -> dict:
        """checked: the caller made room already (a study trial starts two sessions)."""
        if not checked:
            self.check_room(new_sessions=1)
        proposals = self.pipeline.propose(description, n, seed=0, backend=backend)
        candidates = self._simulate_candidates(proposals)
        # The id is the session's only key (whoever has it may rank, refine and save): 128
        # random bits, and never listed anywhere public.
        session_id = secrets.token_hex(16)
        self.store.create_session(session_id, description, n, backend, self.settings.policy, kind,
                                  candidates)
        return self.round_json(session_id, 1)

    def _simulate_candidates(self, proposals: list[tuple[Omega, str]]) -> list[NewCandidate]:
        stored = self.pipeline.simulate([o for o, _ in proposals])
        return [NewCandidate("c" + secrets.token_hex(5), omega.to_list(), why, s.hash, s.summary)
                for (omega, why), s in zip(proposals, stored)]

    def round_json(self, session_id: str, round_: int) -> dict:
        session = self.store.session(session_id)
        return {"session_id": session_id, "round": round_, "description": session["description"],
                "n": session["n"],
                "candidates": [candidate_json(r, is_study(session))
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
            rounds.append({
                "round": r["round"], "source": r["source"], "created": r["created"],
                "candidates": [candidate_json(c, blind) for c in
                               self.store.candidates(session_id, r["round"])],
                "ranking": json.loads(latest["ranking"]) if latest else None,
                "rankings": [{"order": json.loads(k["ranking"]), "created": k["created"]}
                             for k in rankings],
                "result": result_json(result) if result else None,
            })
        latest_result = self.store.latest_result(session_id)
        return {"session_id": session_id, "description": session["description"],
                "n": session["n"], "policy": session["policy"], "created": session["created"],
                # a study set's method stays hidden from its participant
                "backend": None if blind else session["backend"],
                "kind": "study" if blind else session["kind"], "rounds": rounds,
                "round": rounds[-1]["round"] if rounds else 0,
                "result": result_json(latest_result) if latest_result else None}

    # ranking -> result ------------------------------------------------------------------------
    def submit_ranking(self, session_id: str, order: list[list[str]], study: bool = False) -> dict:
        self.require_session(session_id, study)
        round_ = self.store.latest_round(session_id)
        cands = self.store.candidates(session_id, round_)
        groups = check_order(order, [c["id"] for c in cands])
        self.check_room()
        ranking = [[cands[i]["id"] for i in g] for g in groups]
        # The ranking is committed before the fit starts: a server killed while fitting keeps
        # it and fits it on its next start (recover).
        ranking_id = self.store.add_ranking(session_id, round_, ranking)
        try:
            row = self._fit(session_id, round_, ranking_id, cands, groups)
        except GaitprefError:  # the ranking itself cannot be learned from: take it back
            self.store.drop_ranking(ranking_id)
            raise
        return {"session_id": session_id, **result_json(row)}

    def _fit(self, session_id: str, round_: int, ranking_id: int, cands, groups):
        learned = self.pipeline.learn([c["rollout"] for c in cands], groups)
        stored = self.pipeline.simulate([learned.deployed])[0]
        self.store.add_result(ranking_id, session_id, round_, NewResult(
            learned.omega.to_list(), learned.deployed.to_list(), learned.uncertainty,
            _finite(learned.loss), learned.accuracy, stored.hash, stored.summary))
        return self.store.result_for(ranking_id)

    def _fit_stored(self, ranking) -> object:
        cands = self.store.candidates(ranking["session_id"], ranking["round"])
        index = {c["id"]: i for i, c in enumerate(cands)}
        groups = [[index[cid] for cid in g] for g in json.loads(ranking["ranking"])]
        return self._fit(ranking["session_id"], ranking["round"], ranking["id"], cands, groups)

    def recover(self) -> int:
        """Fit every ranking whose fit a stop cut off; the number fitted."""
        done = 0
        for ranking in self.store.pending_rankings():
            try:
                self._fit_stored(ranking)
                done += 1
            except GaitprefError as exc:  # e.g. its rollout files were deleted; keep the ranking
                log.warning("ranking %s of session %s not recovered: %s", ranking["id"],
                            ranking["session_id"], exc)
        return done

    def _result(self, session_id: str, round_: int):
        """The result of the round's latest ranking (fitted now if a stop cut it off)."""
        ranking = self.store.latest_ranking(session_id, round_)
        if ranking is None:
            return None
        return self.store.result_for(ranking["id"]) or self._fit_stored(ranking)

    def refine(self, session_id: str) -> dict:
        session = self.require_session(session_id)
        round_ = self.store.latest_round(session_id)
        result = self._result(session_id, round_)
        if result is None:
            raise ApiError(409, f"round {round_} has no ranking yet; rank its candidates first")
        learned = Learned(Omega.from_sequence(json.loads(result["omega"])),
                          Omega.from_sequence(json.loads(result["omega_deployed"])),
                          json.loads(result["uncertainty"]), result["loss"], result["accuracy"], 0.0)
        seed = int(session_id[:8], 16) + round_ if _is_hex(session_id[:8]) else round_
        self.check_room()
        candidates = self._simulate_candidates(self.pipeline.refine(learned, session["n"], seed))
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
        self.store.add_behaviour(behaviour_id, name, session_id, result["id"])
        return behaviour_json(self.store.behaviour(behaviour_id))

    def behaviour(self, behaviour_id: str) -> dict:
        row = self.store.behaviour(behaviour_id)
        if row is None:
            raise ApiError(404, f"no behaviour {behaviour_id!r}")
        return behaviour_json(row)


def _finite(x: float) -> float:
    return float(x) if math.isfinite(x) else 1e300


def _is_hex(text: str) -> bool:
    return bool(text) and all(c in "0123456789abcdef" for c in text)


def error_response(status: int, message: str, headers: dict | None = None) -> JSONResponse:
    # A message may quote input; a lone surrogate in it must not turn the 4xx into a 500.
    message = message.encode("utf-8", "backslashreplace").decode("utf-8")
    return JSONResponse({"error": message}, status_code=status, headers=headers)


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


def create_app(settings: Settings) -> FastAPI:
    state = App(settings)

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

    app = FastAPI(title="gaitpref", docs_url=None, redoc_url=None, openapi_url=None,
                  lifespan=lifespan, max_body_size=MAX_BODY)
    app.state.gaitpref = state

    @app.exception_handler(ApiError)
    async def _api_error(request: Request, exc: ApiError):
        return error_response(exc.status, exc.message, exc.headers)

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
        from gaitpref.language.errors import LLMError

        if isinstance(exc, LLMError):  # the language model failed, not the request
            log.warning("language backend failed on %s: %s", request.url.path, exc)
            return error_response(502, f"the language backend failed: {llm_failure(exc)}; the "
                                       "server's log has the details")
        return error_response(400, str(exc))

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

    @app.post("/api/sessions", status_code=201)
    async def create_session(body: SessionRequest):
        out = await state.queue.run(state.create_session, body.description, body.n or DEFAULT_N,
                                    body.backend or settings.backend)
        return JSONResponse(out, status_code=201)

    @app.get("/api/sessions/{session_id}")
    async def get_session(session_id: str):
        return await run_in_threadpool(state.history, session_id)

    @app.post("/api/sessions/{session_id}/ranking")
    async def ranking(session_id: str, body: RankingRequest):
        return await state.queue.run(state.submit_ranking, session_id, body.order)

    @app.post("/api/sessions/{session_id}/refine")
    async def refine(session_id: str, body: EmptyRequest):
        return await state.queue.run(state.refine, session_id)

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

    @app.get("/api/behaviours/{behaviour_id}/export")
    async def export_behaviour(behaviour_id: str):
        b = await run_in_threadpool(state.behaviour, behaviour_id)
        doc = {"format": "gaitpref-behaviour/1", "name": b["name"], "description": b["description"],
               "omega": b["omega"], "omega_deployed": b["omega_deployed"],
               "omega_words": b["omega_words"], "components": list(COMPONENTS),
               "uncertainty": b["uncertainty"], "summary": b["summary"], "policy": settings.policy,
               "round": b["round"], "created": b["created"],
               "rollout": b["rollout"]}
        safe = "".join(ch if ch.isalnum() or ch in "-_" else "_" for ch in b["name"])[:60] or "behaviour"
        return Response(json.dumps(doc, indent=2) + "\n", media_type="application/json",
                        headers={"Content-Disposition": f'attachment; filename="{safe}.json"'})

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
