"""The app's user study (`gaitpref serve --study study.toml`): the paper's active user study
with people, not the simulated study of gaitpref.study.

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

import dataclasses
import random
import secrets
from dataclasses import dataclass
from pathlib import Path

from fastapi import FastAPI
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import FileResponse, HTMLResponse, JSONResponse, Response

from gaitpref.app.errors import ApiError, or_404
from gaitpref.app.requests import (N_MAX, N_MIN, FeedbackRequest, RankingRequest, RatingsRequest,
                                   TrialRequest)
from gaitpref.app.service import Service, page_html
from gaitpref.app.store import StoreConflict
from gaitpref.config import coerce_table, section
from gaitpref.errors import ConfigError
from gaitpref.files import load_toml

METHODS = ("LGPL", "PL", "L2R", "L2RF")


@dataclass(frozen=True)
class UserStudyConfig:
    title: str = "gaitpref user study"
    n: int = 4
    tasks: tuple[str, ...] = ()

    def validate(self, source: str) -> "UserStudyConfig":
        if not N_MIN <= self.n <= N_MAX:
            raise ConfigError(f"{source}: n must be an integer from {N_MIN} to {N_MAX}, got {self.n!r}")
        if not all(t.strip() for t in self.tasks):
            raise ConfigError(f"{source}: tasks must be a list of non-empty strings")
        return self


def load_user_study(path: Path) -> UserStudyConfig:
    source = str(path)
    table = section(load_toml(path, "the study file"), "study", source)
    config = UserStudyConfig(**coerce_table(UserStudyConfig, table, source, "study")).validate(source)
    return dataclasses.replace(config, tasks=tuple(t.strip() for t in config.tasks))


class UserStudy:
    """Blinding: the participant addresses a trial's sets by number, never by session id, and
    sees no rationale. A set's candidates carry only an id and a label (no omega, words or
    summary: the prior's candidates cluster where random ones do not, and the numbers would say
    which set is which), and every behaviour of a trial (candidates, L2R, the finals) plays from
    a trial URL that carries no rollout hash and is served with no ETag, no Last-Modified and
    no-store, so no URL can be matched to another by name, validator or cache. Once the finals
    are shown the rankings and feedback are fixed (in the store's transactions: a ranking or
    feedback that loses the race is a 409 and changes nothing) and the L2R URL closes; once
    rated, the trial takes nothing more."""

    def __init__(self, service: Service, config: UserStudyConfig) -> None:
        self.service = service
        self.store = service.store
        self.config = config

    def _trial(self, trial_id: str):
        return or_404(self.store.trial(trial_id), f"no trial {trial_id!r}")

    def _open(self, trial_id: str, what: str):
        """The trial, if it still takes `what` (rankings, feedback)."""
        trial = self._trial(trial_id)
        if trial["completed"] is not None:
            raise ApiError(409, f"this trial is complete; it takes no more {what}")
        if trial["final_order"] is not None:
            raise ApiError(409, f"the final behaviours have been shown; this trial takes no "
                                f"more {what}")
        return trial

    def start(self, participant: str, description: str) -> dict:
        n = self.config.n
        self.service.check_room(new_sessions=2)
        lgpl = self.service.create_session(description, n, self.service.settings.backend, kind="study-lgpl",
                                       checked=True)
        pl = self.service.create_session(description, n, "random", kind="study-pl", checked=True)
        l2r = self.service.pipeline.generators.get().best_guess(description)
        stored = self.service.pipeline.simulate([l2r])[0]
        trial_id = "t" + secrets.token_hex(8)
        sets = [("LGPL", lgpl), ("PL", pl)]
        random.SystemRandom().shuffle(sets)
        self.store.add_trial(trial_id, participant, description, lgpl["session_id"],
                             pl["session_id"], [m for m, _ in sets], l2r, stored.hash,
                             stored.summary)
        return {"trial_id": trial_id, "description": description,
                "sets": [{"set": i + 1, "candidates": [blind_candidate(trial_id, i + 1, c)
                                                       for c in s["candidates"]]}
                         for i, (_, s) in enumerate(sets)],
                "l2r": trial_urls(trial_id, "l2r")}

    def _set_session(self, trial, set_number: int) -> str:
        order = trial["set_order"]
        if not 1 <= set_number <= len(order):
            raise ApiError(404, f"trial {trial['id']} has sets 1 to {len(order)}, not {set_number}")
        return trial["lgpl_session"] if order[set_number - 1] == "LGPL" else trial["pl_session"]

    def rank_set(self, trial_id: str, set_number: int, order: list[list[str]]) -> dict:
        trial = self._open(trial_id, "rankings")
        session_id = self._set_session(trial, set_number)
        result = self.service.submit_ranking(session_id, order, from_user_study=True)
        return {"trial_id": trial_id, "set": set_number, "round": result["round"], "ranked": True}

    def feedback(self, trial_id: str, text: str) -> dict:
        trial = self._open(trial_id, "feedback")
        self.service.check_room()
        revised = self.service.pipeline.generators.get().revise(trial["description"], trial["l2r_omega"],
                                                            text)
        stored = self.service.pipeline.simulate([revised.deployed()])[0]
        try:
            self.store.set_feedback(trial_id, text, revised, stored.hash, stored.summary)
        except StoreConflict:  # the finals were shown while it was simulated: they stay
            raise ApiError(409, "the final behaviours have been shown meanwhile; this trial takes "
                                "no more feedback and this one was not kept") from None
        return {"trial_id": trial_id, "revised": True}

    def _rollouts(self, trial) -> dict[str, str]:
        rollouts = {}
        for method, sid in (("LGPL", trial["lgpl_session"]), ("PL", trial["pl_session"])):
            result = self.store.latest_result(sid)
            if result is None:
                raise ApiError(409, "rank both sets of candidates first")
            rollouts[method] = result["rollout"]
        if trial["l2rf_rollout"] is None:
            raise ApiError(409, "give your feedback on the first behaviour first")
        rollouts["L2R"], rollouts["L2RF"] = trial["l2r_rollout"], trial["l2rf_rollout"]
        return rollouts

    def finals(self, trial_id: str) -> dict:
        trial = self._trial(trial_id)
        self._rollouts(trial)  # everything ranked and revised?
        order = trial["final_order"]
        if order is None:
            order = list(METHODS)
            random.SystemRandom().shuffle(order)
            order = self.store.fix_final_order(trial_id, order)
        return {"trial_id": trial_id, "description": trial["description"],
                "behaviours": [{"label": str(i + 1), **trial_urls(trial_id, f"finals/{i + 1}")}
                               for i in range(len(order))]}

    def l2r_rollout(self, trial_id: str) -> str:
        """The rollout behind the trial's L2R URL, until the finals are shown."""
        trial = self._trial(trial_id)
        if trial["final_order"] is not None:
            raise ApiError(409, "the final behaviours have been shown; the first behaviour plays "
                                "among them now")
        return trial["l2r_rollout"]

    def final_rollout(self, trial_id: str, which: str) -> str:
        """The rollout behind a final's label, once the finals are shown."""
        trial = self._trial(trial_id)
        order = trial["final_order"] or []
        if which not in [str(i + 1) for i in range(len(order))]:
            raise ApiError(404, f"trial {trial_id} has no final behaviour {which!r} (yet)")
        return self._rollouts(trial)[order[int(which) - 1]]

    def candidate_rollout(self, trial_id: str, set_number: int, candidate_id: str) -> str:
        """The rollout of a candidate of a trial's set, by the ids the participant was given."""
        session_id = self._set_session(self._trial(trial_id), set_number)
        for row in self.store.candidates(session_id, self.store.latest_round(session_id)):
            if row["id"] == candidate_id:
                return row["rollout"]
        raise ApiError(404, f"set {set_number} of trial {trial_id} has no candidate {candidate_id!r}")

    def rate(self, trial_id: str, ratings: dict[str, int], best: str) -> dict:
        trial = self._trial(trial_id)
        if trial["completed"] is not None:
            raise ApiError(409, "this trial is rated already; ratings are given once")
        if not trial["final_order"]:
            raise ApiError(409, "watch the final behaviours first")
        order = trial["final_order"]
        labels = [str(i + 1) for i in range(len(order))]
        if sorted(ratings) != labels:
            raise ApiError(400, f"ratings must map every label {', '.join(labels)} to 1-7")
        if best not in labels:
            raise ApiError(400, f"best must be one of {', '.join(labels)}, got {best!r}")
        by_method = {order[int(k) - 1]: v for k, v in ratings.items()}
        if not self.store.set_ratings(trial_id, by_method, order[int(best) - 1]):
            raise ApiError(409, "this trial is rated already; ratings are given once")
        return {"trial_id": trial_id, "done": True}


def trial_urls(trial_id: str, which: str) -> dict:
    """A trial's playback URLs for one behaviour (see views.rollout_urls: video_url is the
    poses file's former name)."""
    base = f"/api/study/trials/{trial_id}/{which}"
    return {"video_url": f"{base}/poses", "poses_url": f"{base}/poses",
            "mp4_url": f"{base}/video.mp4"}


def blind_candidate(trial_id: str, set_number: int, candidate: dict) -> dict:
    """What a participant is told of a candidate: its id (to rank by), label and trial URLs."""
    return {"id": candidate["id"], "label": candidate["label"], "index": candidate["index"],
            **trial_urls(trial_id, f"sets/{set_number}/candidates/{candidate['id']}")}


def _blind_file(path: Path, media_type: str) -> Response:
    """The file's bytes with no validator or date (FileResponse adds an ETag and Last-Modified
    from the file's stat, which matched a final to the set or the moment that made it)."""
    return Response(path.read_bytes(), media_type=media_type, headers={"Cache-Control": "no-store"})


def attach_user_study(app: FastAPI, path: Path) -> UserStudy:
    """The user study's page and routes on `app`, for the study file at `path`."""
    config = load_user_study(path)
    study = UserStudy(app.state.gaitpref, config)
    app.state.study = study
    _trial_routes(app, study)
    _playback_routes(app, study)
    return study


def _trial_routes(app: FastAPI, study: UserStudy) -> None:
    state, config = study.service, study.config

    @app.get("/study", include_in_schema=False)
    def page():
        return HTMLResponse(page_html("study.body.html", "gaitpref user study", "study.js"),
                            headers={"Cache-Control": "no-cache"})

    @app.get("/api/study")
    def info():
        return {"title": config.title, "n": config.n, "tasks": list(config.tasks)}

    @app.post("/api/study/trials", status_code=201)
    async def start(body: TrialRequest):
        out = await state.queue.run(study.start, body.participant, body.description)
        return JSONResponse(out, status_code=201)

    @app.post("/api/study/trials/{trial_id}/sets/{set_number}/ranking")
    async def rank_set(trial_id: str, set_number: int, body: RankingRequest):
        return await state.queue.run(study.rank_set, trial_id, set_number, body.order)

    @app.post("/api/study/trials/{trial_id}/feedback")
    async def feedback(trial_id: str, body: FeedbackRequest):
        return await state.queue.run(study.feedback, trial_id, body.text)

    @app.get("/api/study/trials/{trial_id}/finals")
    async def finals(trial_id: str):
        return await run_in_threadpool(study.finals, trial_id)

    @app.post("/api/study/trials/{trial_id}/ratings")
    async def rate(trial_id: str, body: RatingsRequest):
        return await run_in_threadpool(study.rate, trial_id, body.ratings, body.best)


def _playback_routes(app: FastAPI, study: UserStudy) -> None:
    state = study.service

    def _checked(digest: str) -> str:
        if not state.pipeline.rollouts.exists(digest):
            raise ApiError(404, "this behaviour's rollout is missing from the data directory")
        return digest

    def _poses(digest: str) -> Response:
        return _blind_file(state.pipeline.rollouts.poses_path(_checked(digest)), "application/json")

    def _video(digest: str) -> Response:
        return _blind_file(state.video_file(_checked(digest)), "video/mp4")

    for suffix, serve in (("poses", _poses), ("video.mp4", _video)):
        _behaviour_files(app, study, suffix, serve)


def _behaviour_files(app: FastAPI, study: UserStudy, suffix: str, serve) -> None:
    """The routes that play a trial's behaviours as `suffix` (poses or video.mp4)."""
    base = "/api/study/trials/{trial_id}"

    @app.get(f"{base}/l2r/{suffix}")
    def l2r(trial_id: str):
        return serve(study.l2r_rollout(trial_id))

    @app.get(f"{base}/finals/{{label}}/{suffix}")
    def final(trial_id: str, label: str):
        return serve(study.final_rollout(trial_id, label))

    @app.get(f"{base}/sets/{{set_number}}/candidates/{{candidate_id}}/{suffix}")
    def candidate(trial_id: str, set_number: int, candidate_id: str):
        return serve(study.candidate_rollout(trial_id, set_number, candidate_id))
