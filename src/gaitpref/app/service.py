"""The app's service: sessions, rounds, rankings and results, refines and the behaviour
library, framework-free (the routes in gaitpref.app.server call it in the thread pool).
Every read and write is a Store method; every simulation, fit and language call goes through
the Pipeline."""

from __future__ import annotations

import html
import json
import logging
import math
import secrets
import shutil
import string
from contextlib import contextmanager
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Iterator

from gaitpref.app.compute import ComputeQueue, Emit, Work, quiet, streamed
from gaitpref.app.errors import ApiError, or_404
from gaitpref.app.pipeline import PREVIEW_SECONDS, Learned, Pipeline
from gaitpref.app.poses import model_geoms
from gaitpref.files import is_hex
from gaitpref.app.store import NameTaken, NewCandidate, NewResult, Store, StoreConflict
from gaitpref.app.views import (behaviour_json, candidate_fields, candidate_json,
                                is_user_study_set, relative_json, result_fields, result_json,
                                shown_again_rationale)
from gaitpref.errors import GaitprefError
from gaitpref.preference.ranking import Ranking
from gaitpref.task.envelope import ROLLOUT_SECONDS
from gaitpref.task.omega import Omega

log = logging.getLogger("gaitpref.app")

DEFAULT_N = 4


@dataclass(frozen=True)
class Settings:
    data_dir: Path
    db_path: Path | None = None
    backend: str = "offline"
    policy: str = "controller"  # the gait controller; "learned": the shipped robot-format gait policy
    seconds: float = ROLLOUT_SECONDS
    videos: bool = True
    max_queue: int = 8  # requests admitted to the compute path at once (one computes)
    max_sessions: int = 1000  # a session's rollouts take ~2.5 MB without video
    min_free_mb: int = 500  # work that writes rollouts stops below this much free disk

    @property
    def db(self) -> Path:
        return self.db_path or (self.data_dir / "gaitpref.sqlite3")


def static_dir() -> Path:
    return Path(str(resources.files("gaitpref.app").joinpath("static")))


def page_html(body: str, title: str, script: str) -> str:
    """One of the app's pages: the <head> every page shares (static/head.html: the style sheet,
    the import map for three.js, the page's module `script`) before static/`body`."""
    static = static_dir()
    head = string.Template((static / "head.html").read_text()).substitute(title=html.escape(title), script=script)
    return head + (static / body).read_text()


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


class Service:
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

    def video_file(self, digest: str) -> Path:
        """A stored rollout's MP4, rendered now if need be; 503 where this machine cannot."""
        try:
            return self.pipeline.video_path(digest)
        except Exception as exc:  # no GL here, say so rather than 500
            raise ApiError(503, f"the video could not be rendered on this machine: {exc}") from None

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
                       checked: bool = False, emit: Emit = quiet) -> dict:
        """checked: the caller made room already (a study trial starts two sessions)."""
        if not checked:
            self.check_room(new_sessions=1)
        proposals, understanding = self.pipeline.generators.propose(description, n, seed=0, backend=backend)
        # The id is the session's only key (whoever has it may rank, refine and save): 128
        # random bits, and never listed anywhere public.
        session_id = secrets.token_hex(16)
        self.store.create_session(session_id, description, n, backend, self.settings.policy, kind,
                                  understanding=understanding)
        emit({"event": "session", "session_id": session_id, "round": 1,
              "description": description, "n": n, "understanding": understanding})
        return self._first_round(session_id, description, n, proposals, emit)

    def _first_round(self, session_id: str, description: str, n: int,
                     proposals: list[tuple[Omega, str]], emit: Emit = quiet) -> dict:
        head = {"session_id": session_id, "round": 1, "description": description, "n": n,
                "source": "language", "relative_to": None}
        with self.work.track(session_id, "round", 1, emit) as emit:
            candidates = self._simulate_candidates(proposals, emit, head)
            self.store.add_round(session_id, 1, "language", candidates)
        return self.round_json(session_id, 1)

    def _simulate_candidates(self, proposals: list[tuple[Omega, str]], emit: Emit, head: dict,
                             last: Omega | None = None, again: list[tuple[Omega, str, dict]] = ()
                             ) -> list[NewCandidate]:
        """The candidates' rollouts, then those of `again` (omega, why, the stored candidate
        shown again: its rollout as it was); `emit` gets a "preview" of them (their first
        seconds, with the fields the cards show) before the rest is simulated."""
        ids = ["c" + secrets.token_hex(5) for _ in [*proposals, *again]]
        omegas = [o for o, _ in proposals]

        def preview(poses: list[dict]) -> None:
            old_poses = [json.loads(self.pipeline.rollouts.poses_path(row["rollout"]).read_text())
                         for _, _, row in again]
            shown = [*proposals, *((o, why) for o, why, _ in again)]
            emit({"event": "preview", "kind": "round", **head, "seconds": self.settings.seconds,
                  "preview_seconds": min(PREVIEW_SECONDS, self.settings.seconds),
                  "candidates": [{**candidate_fields(cid, i, omega, why, last=last), "poses": p}
                                 for i, (cid, (omega, why), p) in
                                 enumerate(zip(ids, shown, [*poses, *old_poses]))]})
            if self.settings.seconds > PREVIEW_SECONDS:
                emit(_progress("finishing", f"simulating the rest of the {self.settings.seconds:g} s"))

        self._wait_note(emit)
        emit(_progress("simulating", f"simulating {len(omegas)} candidates"))
        stored = self.pipeline.simulate(omegas, on_preview=preview if streamed(emit) else None)
        return ([NewCandidate(cid, omega, why, s.hash, s.summary)
                 for cid, (omega, why), s in zip(ids, proposals, stored)]
                + [NewCandidate(cid, omega, why, row["rollout"], row["summary"])
                   for cid, (omega, why, row) in zip(ids[len(proposals):], again)])

    def _wait_note(self, emit: Emit) -> None:
        if self.pipeline.busy():
            emit(_progress("waiting", "waiting for the simulator: another request is running"))

    def last_result_omega(self, session_id: str, round_: int) -> Omega | None:
        """The deployed result a refine round `round_` was built around (round_ - 1's)."""
        if round_ <= 1:
            return None
        ranking = self.store.latest_ranking(session_id, round_ - 1)
        result = self.store.result_for(ranking["id"]) if ranking else None
        return None if result is None else result["omega_deployed"]

    def _round_head(self, session, round_: int, source: str) -> tuple[dict, Omega | None]:
        """The fields a round's answer starts with, and the result a refine round is built
        around (None for a first round)."""
        last = self.last_result_omega(session["id"], round_) if source == "refine" else None
        return ({"session_id": session["id"], "round": round_, "description": session["description"],
                 "n": session["n"], "source": source,
                 "relative_to": None if last is None else relative_json(round_ - 1, last)}, last)

    def round_json(self, session_id: str, round_: int) -> dict:
        session = self.store.session(session_id)
        source = next(r["source"] for r in self.store.rounds(session_id) if r["round"] == round_)
        head, last = self._round_head(session, round_, source)
        return {**head, "candidates": [candidate_json(r, is_user_study_set(session), last)
                                       for r in self.store.candidates(session_id, round_)]}

    def require_session(self, session_id: str, from_user_study: bool = False):
        """The session; a user-study set only `from_user_study` (the study's own routes, which
        keep its trial's rules: ranked once the finals are shown, closed once rated)."""
        session = or_404(self.store.session(session_id), f"no session {session_id!r}")
        if is_user_study_set(session) and not from_user_study:
            raise ApiError(409, "this session is a set of a user-study trial; it is ranked on "
                                "the study page and cannot be changed here")
        return session

    def history(self, session_id: str) -> dict:
        session = self.require_session(session_id, from_user_study=True)
        blind = is_user_study_set(session)
        rounds = []
        for r in self.store.rounds(session_id):
            rankings = self.store.rankings(session_id, r["round"])
            latest = rankings[-1] if rankings else None
            result = self.store.result_for(latest["id"]) if latest else None
            head, last = self._round_head(session, r["round"], r["source"])
            rounds.append({
                "round": r["round"], "source": r["source"], "created": r["created"],
                "relative_to": head["relative_to"],
                "candidates": [candidate_json(c, blind, last) for c in
                               self.store.candidates(session_id, r["round"])],
                "ranking": latest["ranking"] if latest else None,
                "rankings": [{"order": k["ranking"], "created": k["created"]}
                             for k in rankings],
                "result": result_json(result) if result else None,
            })
        latest_result = self.store.latest_result(session_id)
        return {"session_id": session_id, "description": session["description"],
                "n": session["n"], "policy": session["policy"], "created": session["created"],
                "understanding": session["understanding"],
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
    def submit_ranking(self, session_id: str, order: list[list[str]], from_user_study: bool = False,
                       emit: Emit = quiet) -> dict:
        self.require_session(session_id, from_user_study)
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
             emit: Emit = quiet):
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
                                        on_preview=preview if streamed(emit) else None)[0]
        self.store.add_result(ranking_id, session_id, round_, NewResult(
            learned.omega, learned.deployed, learned.uncertainty,
            _finite(learned.loss), learned.accuracy, stored.hash, stored.summary,
            learned.gait_probabilities))
        return self.store.result_for(ranking_id)

    def _fit_stored(self, ranking) -> object:
        cands = self.store.candidates(ranking["session_id"], ranking["round"])
        index = {c["id"]: i for i, c in enumerate(cands)}
        groups = [[index[cid] for cid in g] for g in ranking["ranking"]]
        return self._fit(ranking["session_id"], ranking["round"], ranking["id"], cands, groups)

    def recover(self) -> int:
        """Make the first round of every session a stop cut off before it had one, and fit
        every ranking whose fit a stop cut off; the number recovered."""
        done = 0
        for session in self.store.sessions_without_rounds():
            if is_user_study_set(session):  # its trial was never stored: nobody can reach it
                continue
            try:
                proposals, _ = self.pipeline.generators.propose(session["description"], session["n"], seed=0,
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

    def refine(self, session_id: str, emit: Emit = quiet) -> dict:
        session = self.require_session(session_id)
        round_ = self.store.latest_round(session_id)
        result = self._result(session_id, round_)
        if result is None:
            raise ApiError(409, f"round {round_} has no ranking yet; rank its candidates first")
        learned = Learned(result["omega"], result["omega_deployed"], result["uncertainty"],
                          result["loss"], result["accuracy"], 0.0, result["gait_probabilities"])
        seed = int(session_id[:8], 16) + round_ if is_hex(session_id[:8]) else round_
        self.check_room()
        head = {"session_id": session_id, "round": round_ + 1, "description": session["description"],
                "n": session["n"], "source": "refine",
                "relative_to": relative_json(round_, learned.deployed)}
        with self.work.track(session_id, "round", round_ + 1, emit) as emit:
            seen = {c["omega"].gait for r in range(1, round_ + 1)
                    for c in self.store.candidates(session_id, r)}
            proposals = self.pipeline.refine(learned, session["n"], seed, seen)
            again = self._shown_again(session_id, round_, [o for o, _ in proposals])
            candidates = self._simulate_candidates(proposals, emit, head, last=learned.deployed, again=again)
            try:
                self.store.add_round(session_id, round_ + 1, "refine", candidates)
            except StoreConflict:
                raise ApiError(409, "another refine of this session finished first; reload it") from None
        return self.round_json(session_id, round_ + 1)

    def _shown_again(self, session_id: str, round_: int, new: list[Omega]) -> list[tuple[Omega, str, dict]]:
        """The last round's candidates a refine round shows again beside its new ones, best
        first (gaitpref.preference.refine, rule 4), so that its one ranking compares every new
        candidate with them: (omega, why, the stored candidate, whose rollout it keeps)."""
        from gaitpref.preference.refine import reshown_candidates

        cands = self.store.candidates(session_id, round_)
        index = {c["id"]: i for i, c in enumerate(cands)}
        groups = self.store.latest_ranking(session_id, round_)["ranking"]
        order = [index[cid] for group in groups for cid in group]
        # a tie shares its place, the next group's counts the tied ones (1, 2, 2, 4)
        above = [sum(len(g) for g in groups[:k]) for k in range(len(groups))]
        place = {index[cid]: above[k] + 1 for k, group in enumerate(groups) for cid in group}
        omegas = [c["omega"] for c in cands]
        return [(omegas[i], shown_again_rationale(round_, place[i]), cands[i])
                for i in reshown_candidates(order, omegas, new)]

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
        return or_404(self.store.behaviour(behaviour_id), f"no behaviour {behaviour_id!r}")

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
    clients and RFC 5987's filename* with the name in UTF-8 (a header is Latin-1, so the
    plain filename keeps to ASCII letters, digits, - and _)."""
    from urllib.parse import quote

    stem = name[:60]
    ascii_stem = "".join(ch if ch.isascii() and (ch.isalnum() or ch in "-_") else "_" for ch in stem)
    return (f'attachment; filename="{ascii_stem or "behaviour"}{suffix}"; '
            f"filename*=UTF-8''{quote(stem + suffix, safe='')}")


def _finite(x: float) -> float:
    return float(x) if math.isfinite(x) else 1e300


