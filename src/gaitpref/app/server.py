"""The FastAPI app behind `gaitpref serve`: the JSON API, the static page, playback data.

Handlers validate by hand so every bad input gets a 4xx with {"error": "<what is wrong>"};
exception handlers turn anything else (framework validation, unknown routes) into the same
shape, and never a 500 for bad input."""

from __future__ import annotations

import json
import logging
import math
import secrets
from contextlib import asynccontextmanager
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

from fastapi import FastAPI, Request
from fastapi.concurrency import run_in_threadpool
from fastapi.exceptions import RequestValidationError
from fastapi.responses import FileResponse, JSONResponse, Response
from fastapi.staticfiles import StaticFiles
from starlette.exceptions import HTTPException as StarletteHTTPException

from gaitpref.app.pipeline import Learned, Pipeline
from gaitpref.app.poses import model_geoms
from gaitpref.app.store import Store, dumps, now
from gaitpref.errors import GaitprefError
from gaitpref.task.omega import COMPONENTS, Omega, describe

log = logging.getLogger("gaitpref.app")

N_MIN, N_MAX = 2, 9
MAX_DESCRIPTION = 500
MAX_NAME = 100
MAX_BODY = 64 * 1024
BACKENDS = ("offline", "openai", "random")
LABELS = "ABCDEFGHIJKLMNOPQRSTUVWXYZ"


class ApiError(Exception):
    def __init__(self, status: int, message: str) -> None:
        super().__init__(message)
        self.status = status
        self.message = message


@dataclass
class Settings:
    data_dir: Path
    db_path: Path | None = None
    backend: str = "offline"
    policy: str = "learned"  # the shipped PPO policy (`serve --policy controller` for the gait controller)
    seconds: float = 10.0
    videos: bool = True
    study: Path | None = None
    extra: dict = field(default_factory=dict)

    @property
    def db(self) -> Path:
        return self.db_path or (self.data_dir / "gaitpref.sqlite3")


def static_dir() -> Path:
    return Path(str(resources.files("gaitpref.app").joinpath("static")))


# JSON views ----------------------------------------------------------------------------------
def _loads(text: str | None):
    return None if text is None else json.loads(text)


def rollout_urls(digest: str) -> dict:
    return {"video_url": f"/api/rollouts/{digest}/poses",
            "poses_url": f"/api/rollouts/{digest}/poses",
            "mp4_url": f"/api/rollouts/{digest}/video.mp4",
            "rollout": digest}


def candidate_json(row) -> dict:
    omega = Omega.from_sequence(json.loads(row["omega"]))
    return {"id": row["id"], "label": LABELS[row["idx"]], "index": row["idx"],
            "omega": omega.to_list(), "omega_words": describe(omega),
            "rationale": row["rationale"], **rollout_urls(row["rollout"]),
            "summary": json.loads(row["summary"])}


def result_json(row) -> dict:
    omega = Omega.from_sequence(json.loads(row["omega"]))
    deployed = Omega.from_sequence(json.loads(row["omega_deployed"]))
    return {"round": row["round"], "omega": omega.to_list(), "omega_deployed": deployed.to_list(),
            "omega_words": describe(deployed), "gait_weights": dict(zip(COMPONENTS[2:], omega.to_list()[2:])),
            "uncertainty": json.loads(row["uncertainty"]), "loss": row["loss"],
            "accuracy": row["accuracy"], **rollout_urls(row["rollout"]),
            "summary": json.loads(row["summary"]), "created": row["created"]}


def behaviour_json(row) -> dict:
    deployed = Omega.from_sequence(json.loads(row["omega_deployed"]))
    return {"id": row["id"], "name": row["name"], "session_id": row["session_id"],
            "round": row["round"], "description": row["description"],
            "omega": json.loads(row["omega"]), "omega_deployed": deployed.to_list(),
            "omega_words": describe(deployed), "uncertainty": json.loads(row["uncertainty"]),
            **rollout_urls(row["rollout"]), "summary": json.loads(row["summary"]),
            "export_url": f"/api/behaviours/{row['id']}/export", "created": row["created"]}


# validation ------------------------------------------------------------------------------------
async def json_body(request: Request) -> dict:
    raw = await request.body()
    if len(raw) > MAX_BODY:
        raise ApiError(413, f"request body is {len(raw)} bytes; the limit is {MAX_BODY}")
    if not raw.strip():
        raise ApiError(400, "request body is empty; expected a JSON object")
    try:
        body = json.loads(raw)
    except (ValueError, UnicodeDecodeError) as exc:
        raise ApiError(400, f"request body is not valid JSON: {exc}") from None
    if not isinstance(body, dict):
        raise ApiError(400, f"request body must be a JSON object, got {type(body).__name__}")
    return body


def check_text(value: Any, field: str, limit: int, empty_hint: str = "") -> str:
    """A required string field, whitespace collapsed, non-empty and at most `limit` chars."""
    if value is None:
        raise ApiError(400, f"{field} is missing")
    if not isinstance(value, str):
        raise ApiError(400, f"{field} must be a string, got {type(value).__name__}")
    text = " ".join(value.split())
    if not text:
        raise ApiError(400, f"{field} is empty{empty_hint}")
    if len(text) > limit:
        raise ApiError(400, f"{field} is {len(text)} characters; the limit is {limit}")
    return text


def check_description(value: Any) -> str:
    return check_text(value, "description", MAX_DESCRIPTION, "; say what behaviour you want")


def check_n(value: Any) -> int:
    if value is None:
        return 4
    if isinstance(value, bool) or not isinstance(value, int):
        raise ApiError(400, f"n must be an integer from {N_MIN} to {N_MAX}, got {value!r}")
    if not N_MIN <= value <= N_MAX:
        raise ApiError(400, f"n must be from {N_MIN} to {N_MAX}, got {value}")
    return value


def check_backend(value: Any, default: str) -> str:
    if value is None:
        return default
    if not isinstance(value, str) or value not in BACKENDS:
        raise ApiError(400, f"backend must be one of {', '.join(BACKENDS)}, got {value!r}")
    return value


def check_order(value: Any, ids: list[str]) -> list[list[int]]:
    """{"order": [[ids best first; an inner list is a tie]]} -> groups of candidate indices."""
    if value is None:
        raise ApiError(400, "order is missing; expected [[candidate ids, best first]], "
                            "an inner list being a tie")
    if not isinstance(value, list):
        raise ApiError(400, f"order must be a list of lists of candidate ids, got {type(value).__name__}")
    if not value:
        raise ApiError(400, "order is empty; rank every candidate")
    index = {cid: i for i, cid in enumerate(ids)}
    seen: set[str] = set()
    groups: list[list[int]] = []
    for g, group in enumerate(value):
        if isinstance(group, str):
            group = [group]  # a bare id is a group of one
        if not isinstance(group, list):
            raise ApiError(400, f"order[{g}] must be a list of candidate ids, got {type(group).__name__}")
        if not group:
            raise ApiError(400, f"order[{g}] is an empty group")
        members = []
        for cid in group:
            if not isinstance(cid, str):
                raise ApiError(400, f"candidate ids are strings; order[{g}] has {cid!r}")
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


def check_name(value: Any) -> str:
    return check_text(value, "name", MAX_NAME)


def check_id(value: Any, what: str) -> str:
    if value is None:
        raise ApiError(400, f"{what} is missing")
    if not isinstance(value, str):
        raise ApiError(400, f"{what} must be a string, got {type(value).__name__}")
    return value


# the app -----------------------------------------------------------------------------------------
class App:
    """The handlers' state and logic, framework-free (sync: they run in the thread pool)."""

    def __init__(self, settings: Settings, pipeline: Pipeline | None = None) -> None:
        self.settings = settings
        self.store = Store(settings.db)
        self.pipeline = pipeline or Pipeline(settings.data_dir, settings.backend, settings.policy,
                                             settings.seconds, settings.videos)
        self._model_json: bytes | None = None

    def model_json(self) -> bytes:
        if self._model_json is None:
            self._model_json = json.dumps(model_geoms(), separators=(",", ":")).encode()
        return self._model_json

    # sessions ---------------------------------------------------------------------------------
    def create_session(self, description: str, n: int, backend: str, kind: str = "interactive") -> dict:
        proposals = self.pipeline.propose(description, n, seed=0, backend=backend)
        stored = self.pipeline.simulate([o for o, _ in proposals])
        session_id = secrets.token_hex(6)
        with self.store.tx() as db:
            db.execute("INSERT INTO sessions (id, description, n, backend, policy, kind, created) "
                       "VALUES (?, ?, ?, ?, ?, ?, ?)",
                       (session_id, description, n, backend, self.settings.policy, kind, now()))
            self._insert_round(db, session_id, 1, "language", proposals, stored)
        return self.round_json(session_id, 1)

    def _insert_round(self, db, session_id, round_, source, proposals, stored) -> None:
        db.execute("INSERT INTO rounds (session_id, round, source, created) VALUES (?, ?, ?, ?)",
                   (session_id, round_, source, now()))
        for idx, ((omega, why), s) in enumerate(zip(proposals, stored)):
            db.execute("INSERT INTO candidates (id, session_id, round, idx, omega, rationale, "
                       "rollout, summary) VALUES (?, ?, ?, ?, ?, ?, ?, ?)",
                       ("c" + secrets.token_hex(5), session_id, round_, idx, dumps(omega.to_list()),
                        why, s.hash, dumps(s.summary)))

    def round_json(self, session_id: str, round_: int) -> dict:
        session = self.store.session(session_id)
        return {"session_id": session_id, "round": round_, "description": session["description"],
                "n": session["n"],
                "candidates": [candidate_json(r) for r in self.store.candidates(session_id, round_)]}

    def require_session(self, session_id: str):
        session = self.store.session(session_id)
        if session is None:
            raise ApiError(404, f"no session {session_id!r}")
        return session

    def history(self, session_id: str) -> dict:
        session = self.require_session(session_id)
        rounds = []
        for r in self.store.rounds(session_id):
            rankings = self.store.rankings(session_id, r["round"])
            latest = rankings[-1] if rankings else None
            result = self.store.result_for(latest["id"]) if latest else None
            rounds.append({
                "round": r["round"], "source": r["source"], "created": r["created"],
                "candidates": [candidate_json(c) for c in self.store.candidates(session_id, r["round"])],
                "ranking": json.loads(latest["ranking"]) if latest else None,
                "rankings": [{"order": json.loads(k["ranking"]), "created": k["created"]}
                             for k in rankings],
                "result": result_json(result) if result else None,
            })
        latest_result = self.store.latest_result(session_id)
        return {"session_id": session_id, "description": session["description"],
                "n": session["n"], "backend": session["backend"], "policy": session["policy"],
                "kind": session["kind"], "created": session["created"], "rounds": rounds,
                "round": rounds[-1]["round"] if rounds else 0,
                "result": result_json(latest_result) if latest_result else None}

    def submit_ranking(self, session_id: str, order: Any) -> dict:
        self.require_session(session_id)
        round_ = self.store.latest_round(session_id)
        cands = self.store.candidates(session_id, round_)
        groups = check_order(order, [c["id"] for c in cands])
        ranking = [[cands[i]["id"] for i in g] for g in groups]
        # The ranking is committed before the fit starts: a server killed while learning keeps
        # it, and the result is recomputed from it (refine does so if it is missing).
        with self.store.tx() as db:
            cur = db.execute("INSERT INTO rankings (session_id, round, ranking, created) "
                             "VALUES (?, ?, ?, ?)", (session_id, round_, dumps(ranking), now()))
            ranking_id = int(cur.lastrowid)
        return self._learn(session_id, round_, ranking_id, cands, groups)

    def _learn(self, session_id: str, round_: int, ranking_id: int, cands, groups) -> dict:
        learned = self.pipeline.learn([c["rollout"] for c in cands], groups)
        stored = self.pipeline.simulate([learned.deployed])[0]
        with self.store.tx() as db:
            db.execute("INSERT INTO results (ranking_id, session_id, round, omega, omega_deployed, "
                       "uncertainty, loss, accuracy, rollout, summary, created) "
                       "VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                       (ranking_id, session_id, round_, dumps(learned.omega.to_list()),
                        dumps(learned.deployed.to_list()), dumps(learned.uncertainty),
                        _finite(learned.loss), learned.accuracy, stored.hash, dumps(stored.summary),
                        now()))
        row = self.store.result_for(ranking_id)
        return {"session_id": session_id, **result_json(row)}

    def _result_or_recover(self, session_id: str, round_: int):
        ranking = self.store.latest_ranking(session_id, round_)
        if ranking is None:
            return None
        result = self.store.result_for(ranking["id"])
        if result is None:  # killed between the ranking and its fit: fit it now
            cands = self.store.candidates(session_id, round_)
            index = {c["id"]: i for i, c in enumerate(cands)}
            groups = [[index[cid] for cid in g] for g in json.loads(ranking["ranking"])]
            self._learn(session_id, round_, ranking["id"], cands, groups)
            result = self.store.result_for(ranking["id"])
        return result

    def refine(self, session_id: str) -> dict:
        session = self.require_session(session_id)
        round_ = self.store.latest_round(session_id)
        result = self._result_or_recover(session_id, round_)
        if result is None:
            raise ApiError(409, f"round {round_} has no ranking yet; rank its candidates first")
        learned = Learned(Omega.from_sequence(json.loads(result["omega"])),
                          Omega.from_sequence(json.loads(result["omega_deployed"])),
                          json.loads(result["uncertainty"]), result["loss"], result["accuracy"], 0.0)
        seed = int(session_id[:8], 16) + round_ if _is_hex(session_id[:8]) else round_
        proposals = self.pipeline.refine(learned, session["n"], seed)
        stored = self.pipeline.simulate([o for o, _ in proposals])
        with self.store.tx() as db:
            if self.store.latest_round(session_id) != round_:
                raise ApiError(409, "another refine of this session finished first; reload it")
            self._insert_round(db, session_id, round_ + 1, "refine", proposals, stored)
        return self.round_json(session_id, round_ + 1)

    # behaviours -------------------------------------------------------------------------------
    def save_behaviour(self, name: str, session_id: str) -> dict:
        self.require_session(session_id)
        round_ = self.store.latest_round(session_id)
        result = self._result_or_recover(session_id, round_) or self.store.latest_result(session_id)
        if result is None:
            raise ApiError(409, "this session has nothing learned yet; rank and learn first")
        behaviour_id = "b" + secrets.token_hex(5)
        with self.store.tx() as db:
            db.execute("INSERT INTO behaviours (id, name, session_id, result_id, created) "
                       "VALUES (?, ?, ?, ?, ?)", (behaviour_id, name, session_id, result["id"], now()))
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


def _error(status: int, message: str) -> JSONResponse:
    return JSONResponse({"error": message}, status_code=status)


def create_app(settings: Settings, pipeline: Pipeline | None = None, warm: bool = True) -> FastAPI:
    state = App(settings, pipeline)

    @asynccontextmanager
    async def lifespan(app: FastAPI):
        if warm:  # load the embedder, policy and MuJoCo before the first request
            await run_in_threadpool(state.pipeline.warm_up)
        yield
        state.pipeline.close()

    app = FastAPI(title="gaitpref", docs_url=None, redoc_url=None, openapi_url=None,
                  lifespan=lifespan)
    app.state.gaitpref = state

    @app.exception_handler(ApiError)
    async def _api_error(request: Request, exc: ApiError):
        return _error(exc.status, exc.message)

    @app.exception_handler(RequestValidationError)
    async def _validation(request: Request, exc: RequestValidationError):
        parts = []
        for e in exc.errors():
            where = ".".join(str(p) for p in e.get("loc", ()) if p != "body")
            parts.append(f"{where}: {e.get('msg')}" if where else str(e.get("msg")))
        return _error(400, "; ".join(parts) or "invalid request")

    @app.exception_handler(StarletteHTTPException)
    async def _http(request: Request, exc: StarletteHTTPException):
        message = exc.detail if isinstance(exc.detail, str) else "request failed"
        if exc.status_code == 404 and message == "Not Found":
            message = f"no such resource: {request.url.path}"
        elif exc.status_code == 405:
            message = f"{request.method} is not allowed on {request.url.path}"
        return _error(exc.status_code, message)

    @app.exception_handler(GaitprefError)
    async def _gaitpref(request: Request, exc: GaitprefError):
        from gaitpref.language.errors import LLMError

        if isinstance(exc, LLMError):  # the language model failed, not the request
            return _error(502, f"the language backend failed: {exc}")
        return _error(400, str(exc))

    @app.exception_handler(Exception)
    async def _internal(request: Request, exc: Exception):
        log.exception("internal error on %s", request.url.path)
        return _error(500, f"internal error: {type(exc).__name__}")

    # the page ---------------------------------------------------------------------------------
    static = static_dir()

    @app.get("/", include_in_schema=False)
    def index():
        return FileResponse(static / "index.html", headers={"Cache-Control": "no-cache"})

    app.mount("/static", StaticFiles(directory=static), name="static")

    # the API ----------------------------------------------------------------------------------
    @app.get("/api/health")
    def health():
        return {"ok": True, "backend": settings.backend, "policy": settings.policy,
                "seconds": settings.seconds, "n_min": N_MIN, "n_max": N_MAX,
                "max_description": MAX_DESCRIPTION}

    @app.get("/api/model")
    def model():
        return Response(state.model_json(), media_type="application/json",
                        headers={"Cache-Control": "public, max-age=3600"})

    @app.post("/api/sessions", status_code=201)
    async def create_session(request: Request):
        body = await json_body(request)
        description = check_description(body.get("description"))
        n = check_n(body.get("n"))
        backend = check_backend(body.get("backend"), settings.backend)
        out = await run_in_threadpool(state.create_session, description, n, backend)
        return JSONResponse(out, status_code=201)

    @app.get("/api/sessions/{session_id}")
    async def get_session(session_id: str):
        return await run_in_threadpool(state.history, session_id)

    @app.post("/api/sessions/{session_id}/ranking")
    async def ranking(session_id: str, request: Request):
        body = await json_body(request)
        if "order" not in body:
            raise ApiError(400, "order is missing; expected {\"order\": [[ids best first]]}")
        return await run_in_threadpool(state.submit_ranking, session_id, body["order"])

    @app.post("/api/sessions/{session_id}/refine")
    async def refine(session_id: str, request: Request):
        raw = await request.body()
        if raw.strip():  # no body needed; if one is sent it must at least be a JSON object
            await json_body(request)
        return await run_in_threadpool(state.refine, session_id)

    @app.get("/api/behaviours")
    async def behaviours():
        rows = await run_in_threadpool(state.store.behaviours)
        return {"behaviours": [behaviour_json(r) for r in rows]}

    @app.post("/api/behaviours", status_code=201)
    async def save_behaviour(request: Request):
        body = await json_body(request)
        name = check_name(body.get("name"))
        session_id = check_id(body.get("session_id"), "session_id")
        out = await run_in_threadpool(state.save_behaviour, name, session_id)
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
               "session_id": b["session_id"], "round": b["round"], "created": b["created"],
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
