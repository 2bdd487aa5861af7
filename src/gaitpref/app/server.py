"""The FastAPI app behind `gaitpref serve`: the routes of the JSON API, the static page and the
playback data, each a thin call into the service (gaitpref.app.service).

Bodies are pydantic models (gaitpref.app.requests): FastAPI validates them before a handler
runs, and gaitpref.app.errors turns every failure into a 4xx with one line, {"error": "<what
is wrong>"}; never a 500 for bad input. Handlers hold no SQL and no rules of their own.

The requests that simulate (a new session, a ranking, a refine) answer with one JSON object,
or, when the request says `Accept: application/x-ndjson`, with a stream of JSON lines as the
work goes (gaitpref.app.compute). A new session's first line is {"event": "session",
"session_id", ...}: its row is stored before anything is simulated, and GET
/api/sessions/{id} says what a session's running request is doing ("working"), so a page
reloaded at any point of a wait finds the session and the wait again."""

from __future__ import annotations

import json
import logging
from contextlib import asynccontextmanager
from typing import Callable

from fastapi import FastAPI, Request
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import FileResponse, HTMLResponse, JSONResponse, Response
from fastapi.staticfiles import StaticFiles

from gaitpref.app.compute import NDJSON
from gaitpref.app.errors import ApiError, install_error_handlers
from gaitpref.app.pipeline import robot_command_json
from gaitpref.app.requests import (N_MAX, N_MIN, BehaviourRequest, DeleteRequest, EmptyRequest,
                                   RankingRequest, RenameRequest, SessionRequest)
from gaitpref.app.service import DEFAULT_N, Service, Settings, attachment, page_html, static_dir
from gaitpref.app.views import behaviour_json
from gaitpref.language.base import MAX_DESCRIPTION
from gaitpref.task.omega import COMPONENTS, Omega

log = logging.getLogger("gaitpref.app")

MAX_BODY = 64 * 1024  # bytes: the largest body any route needs is a ranking of 9 ids


def create_app(settings: Settings, executor=None) -> FastAPI:
    """executor: where rollouts simulate (gaitpref.executor; default this process); the app
    closes it when it stops."""
    state = Service(settings, executor)
    app = FastAPI(title="gaitpref", docs_url=None, redoc_url=None, openapi_url=None,
                  lifespan=_lifespan(state), max_body_size=MAX_BODY)
    app.state.gaitpref = state
    install_error_handlers(app, MAX_BODY)
    _page_routes(app)
    _session_routes(app, state)
    _behaviour_routes(app, state)
    _rollout_routes(app, state)
    return app


def _lifespan(state: Service):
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

    return lifespan


def _page_routes(app: FastAPI) -> None:
    static = static_dir()

    @app.get("/", include_in_schema=False)
    def index():
        return HTMLResponse(page_html("index.body.html", "gaitpref: shape how the robot moves", "app.js"),
                            headers={"Cache-Control": "no-cache"})

    app.mount("/static", StaticFiles(directory=static), name="static")


def _session_routes(app: FastAPI, state: Service) -> None:
    settings = state.settings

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


def _behaviour_routes(app: FastAPI, state: Service) -> None:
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
        doc = export_json(b, state.settings.policy)
        return Response(json.dumps(doc, indent=2) + "\n", media_type="application/json",
                        headers={"Content-Disposition": attachment(b["name"], ".json")})


def export_json(b: dict, policy: str) -> dict:
    """A saved behaviour's download (`b`: its behaviour_json), with the robot's command."""
    return {"format": "gaitpref-behaviour/1", "name": b["name"], "description": b["description"],
            "omega": b["omega"], "omega_deployed": b["omega_deployed"],
            "omega_words": b["omega_words"], "components": list(COMPONENTS),
            "uncertainty": b["uncertainty"], "summary": b["summary"], "policy": policy,
            "round": b["round"], "created": b["created"],
            "rollout": b["rollout"],
            "robot": robot_command_json(Omega.from_sequence(b["omega_deployed"]))}


def _rollout_routes(app: FastAPI, state: Service) -> None:
    rollouts = state.pipeline.rollouts

    @app.get("/api/rollouts/{digest}/poses")
    def poses(digest: str):
        path = rollouts.poses_path(digest)
        if path is None:
            raise ApiError(404, f"no rollout {digest!r}")
        return FileResponse(path, media_type="application/json",
                            headers={"Cache-Control": "public, max-age=31536000, immutable"})

    @app.get("/api/rollouts/{digest}/summary")
    def summary(digest: str):
        if not rollouts.exists(digest):
            raise ApiError(404, f"no rollout {digest!r}")
        return FileResponse(rollouts.summary_path(digest), media_type="application/json")

    @app.get("/api/rollouts/{digest}/video.mp4")
    def video(digest: str):
        if not rollouts.exists(digest):
            raise ApiError(404, f"no rollout {digest!r}")
        return FileResponse(state.video_file(digest), media_type="video/mp4")
