"""User-study mode (`gaitpref serve --study study.toml`): the paper's active user study.

Per described behaviour (a trial), the participant ranks n candidates twice, blinded and in
random order: the language prior's (LGPL) and uniform random ones (PL) -- the same ranking
budget for both. L2R is the generator's best guess; L2RF lets the participant give one round
of text feedback on L2R's behaviour (the generator's `revise`). Then the final behaviour of
each method plays in a random, blinded order; the participant rates each 1-7 and picks the
best. Everything is stored in the app's SQLite database; `gaitpref report DB` summarises it.

study.toml:
    [study]
    title = "Pupper study"        # optional
    n = 4                         # candidates per ranking (2-9)
    tasks = ["a nervous dog"]     # optional fixed descriptions; empty: participants describe
"""

from __future__ import annotations

import json
import random
import secrets
import tomllib
from dataclasses import dataclass
from pathlib import Path

from fastapi import FastAPI
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import FileResponse, JSONResponse

from gaitpref.app.requests import (N_MAX, N_MIN, FeedbackRequest, RatingsRequest, TrialRequest)
from gaitpref.app.server import App, ApiError, rollout_urls, static_dir
from gaitpref.errors import ConfigError
from gaitpref.task.omega import Omega

METHODS = ("LGPL", "PL", "L2R", "L2RF")


@dataclass(frozen=True)
class StudyConfig:
    title: str = "gaitpref user study"
    n: int = 4
    tasks: tuple[str, ...] = ()


def load_study(path: Path) -> StudyConfig:
    try:
        raw = tomllib.loads(Path(path).read_text())
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise ConfigError(f"cannot read the study file {path}: {exc}") from None
    table = raw.get("study", {})
    if not isinstance(table, dict):
        raise ConfigError(f"{path}: [study] must be a table")
    unknown = set(table) - {"title", "n", "tasks"}
    if unknown:
        raise ConfigError(f"{path}: unknown [study] keys: {', '.join(sorted(unknown))}")
    n = table.get("n", 4)
    if isinstance(n, bool) or not isinstance(n, int) or not N_MIN <= n <= N_MAX:
        raise ConfigError(f"{path}: n must be an integer from {N_MIN} to {N_MAX}, got {n!r}")
    tasks = table.get("tasks", [])
    if not isinstance(tasks, list) or not all(isinstance(t, str) and t.strip() for t in tasks):
        raise ConfigError(f"{path}: tasks must be a list of non-empty strings")
    title = table.get("title", StudyConfig.title)
    if not isinstance(title, str):
        raise ConfigError(f"{path}: title must be a string")
    return StudyConfig(title=title, n=n, tasks=tuple(t.strip() for t in tasks))


class Study:
    def __init__(self, app: App, config: StudyConfig) -> None:
        self.app = app
        self.store = app.store
        self.config = config

    def _trial(self, trial_id: str):
        row = self.store.trial(trial_id)
        if row is None:
            raise ApiError(404, f"no trial {trial_id!r}")
        return row

    def start(self, participant: str, description: str) -> dict:
        n = self.config.n
        lgpl = self.app.create_session(description, n, self.app.settings.backend, kind="study-lgpl")
        pl = self.app.create_session(description, n, "random", kind="study-pl")
        l2r = self.app.pipeline.generator().best_guess(description)
        stored = self.app.pipeline.simulate([l2r])[0]
        trial_id = "t" + secrets.token_hex(5)
        sets = [("LGPL", lgpl), ("PL", pl)]
        random.SystemRandom().shuffle(sets)
        self.store.add_trial(trial_id, participant, description, lgpl["session_id"],
                             pl["session_id"], [m for m, _ in sets], l2r.to_list(), stored.hash,
                             stored.summary)
        return {"trial_id": trial_id, "description": description,
                "sets": [{"set": i + 1, "session_id": s["session_id"], "candidates": s["candidates"]}
                         for i, (_, s) in enumerate(sets)],
                "l2r": rollout_urls(stored.hash)}

    def feedback(self, trial_id: str, text: str) -> dict:
        trial = self._trial(trial_id)
        current = Omega.from_sequence(json.loads(trial["l2r_omega"]))
        revised = self.app.pipeline.generator().revise(trial["description"], current, text)
        stored = self.app.pipeline.simulate([revised.deployed()])[0]
        self.store.set_feedback(trial_id, text, revised.to_list(), stored.hash, stored.summary)
        return {"trial_id": trial_id, **rollout_urls(stored.hash)}

    def finals(self, trial_id: str) -> dict:
        trial = self._trial(trial_id)
        rollouts = {}
        for method, sid in (("LGPL", trial["lgpl_session"]), ("PL", trial["pl_session"])):
            result = self.store.latest_result(sid)
            if result is None:
                raise ApiError(409, "rank both sets of candidates first")
            rollouts[method] = result["rollout"]
        if trial["l2rf_rollout"] is None:
            raise ApiError(409, "give your feedback on the first behaviour first")
        rollouts["L2R"], rollouts["L2RF"] = trial["l2r_rollout"], trial["l2rf_rollout"]
        order = json.loads(trial["final_order"]) if trial["final_order"] else None
        if order is None:
            order = list(METHODS)
            random.SystemRandom().shuffle(order)
            order = self.store.fix_final_order(trial_id, order)
        return {"trial_id": trial_id, "description": trial["description"],
                "behaviours": [{"label": str(i + 1), **rollout_urls(rollouts[m])}
                               for i, m in enumerate(order)]}

    def rate(self, trial_id: str, ratings: dict[str, int], best: str) -> dict:
        trial = self._trial(trial_id)
        if not trial["final_order"]:
            raise ApiError(409, "watch the final behaviours first")
        order = json.loads(trial["final_order"])
        labels = [str(i + 1) for i in range(len(order))]
        if sorted(ratings) != labels:
            raise ApiError(400, f"ratings must map every label {', '.join(labels)} to 1-7")
        if best not in labels:
            raise ApiError(400, f"best must be one of {', '.join(labels)}, got {best!r}")
        by_method = {order[int(k) - 1]: v for k, v in ratings.items()}
        self.store.set_ratings(trial_id, by_method, order[int(best) - 1])
        return {"trial_id": trial_id, "done": True}


def attach_study(app: FastAPI, path: Path) -> Study:
    config = load_study(path)
    study = Study(app.state.gaitpref, config)
    app.state.study = study

    @app.get("/study", include_in_schema=False)
    def page():
        return FileResponse(static_dir() / "study.html", headers={"Cache-Control": "no-cache"})

    @app.get("/api/study")
    def info():
        return {"title": config.title, "n": config.n, "tasks": list(config.tasks)}

    @app.post("/api/study/trials", status_code=201)
    async def start(body: TrialRequest):
        out = await run_in_threadpool(study.start, body.participant, body.description)
        return JSONResponse(out, status_code=201)

    @app.post("/api/study/trials/{trial_id}/feedback")
    async def feedback(trial_id: str, body: FeedbackRequest):
        return await run_in_threadpool(study.feedback, trial_id, body.text)

    @app.get("/api/study/trials/{trial_id}/finals")
    async def finals(trial_id: str):
        return await run_in_threadpool(study.finals, trial_id)

    @app.post("/api/study/trials/{trial_id}/ratings")
    async def rate(trial_id: str, body: RatingsRequest):
        return await run_in_threadpool(study.rate, trial_id, body.ratings, body.best)

    return study
