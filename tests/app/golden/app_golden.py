"""The requests of the app's golden set and how their answers are compared (see make_golden)."""

from __future__ import annotations

import re
import sqlite3
from pathlib import Path

STUDY_TOML = """
[study]
title = "Golden study"
n = 3
tasks = ["a fearful dog"]
"""

# a new session's, candidate's, behaviour's and trial's ids are random; times are the clock's
_IDS = re.compile(r"\b(?:[0-9a-f]{32}|[cbt][0-9a-f]{10}|t[0-9a-f]{16})\b")


def normalise(value, names: dict | None = None):
    """`value` with every random id replaced by its order of first appearance and every
    "created" and "since" time by 0, so two runs of the same requests compare equal."""
    names = {} if names is None else names
    if isinstance(value, dict):
        return {k: 0 if k in ("created", "since") else normalise(v, names) for k, v in value.items()}
    if isinstance(value, list):
        return [normalise(v, names) for v in value]
    if isinstance(value, str):
        return _IDS.sub(lambda m: names.setdefault(m.group(0), f"<id{len(names)}>"), value)
    return value


def read_only(path: Path) -> sqlite3.Connection:
    """The committed database, read as it is: immutable, so SQLite writes no -wal or -shm
    beside it (the file is in WAL mode, as the app leaves every database)."""
    return sqlite3.connect(f"file:{path}?mode=ro&immutable=1", uri=True)


def _answer(r) -> dict:
    try:
        body = r.json()
    except ValueError:
        body = r.text
    return {"status": r.status_code, "body": body}


def ask_all(client, db) -> dict:
    """The stored database's reads (exact), refusals (exact), then a new session and its
    ranking (normalised)."""
    sid = db.execute("SELECT id FROM sessions WHERE kind = 'interactive'").fetchone()[0]
    bid = db.execute("SELECT id FROM behaviours").fetchone()[0]
    done, open_ = [r[0] for r in db.execute("SELECT id FROM study_trials ORDER BY completed IS NULL")]
    set_sessions = [r[0] for r in db.execute("SELECT lgpl_session FROM study_trials")]
    c = client
    out = {
        "health": c.get("/api/health"),
        "session": c.get(f"/api/sessions/{sid}"),
        "study_set_session": c.get(f"/api/sessions/{set_sessions[0]}"),
        "behaviours": c.get("/api/behaviours"),
        "behaviour": c.get(f"/api/behaviours/{bid}"),
        "export": c.get(f"/api/behaviours/{bid}/export"),
        "study": c.get("/api/study"),
        "finals_done": c.get(f"/api/study/trials/{done}/finals"),
        "finals_open": c.get(f"/api/study/trials/{open_}/finals"),
        "rate_again": c.post(f"/api/study/trials/{done}/ratings",
                             json={"ratings": {"1": 1, "2": 1, "3": 1, "4": 1}, "best": "1"}),
        "rank_closed_trial": c.post(f"/api/study/trials/{done}/sets/1/ranking",
                                    json={"order": [["x"]]}),
        "no_session": c.get("/api/sessions/nope"),
        "bad_ranking": c.post(f"/api/sessions/{sid}/ranking", json={"order": [["nope"]]}),
        "study_set_refine": c.post(f"/api/sessions/{set_sessions[0]}/refine", json={}),
        "rename_not_owner": c.patch(f"/api/behaviours/{bid}", json={"name": "x", "session_id": "y"}),
        "name_taken": c.post("/api/behaviours", json={"name": "golden DOG", "session_id": sid}),
    }
    out = {k: _answer(v) for k, v in out.items()}
    new = c.post("/api/sessions", json={"description": "a nervous dog", "n": 3})
    names: dict = {}
    out["new_session"] = normalise(_answer(new), names)
    ids = [x["id"] for x in new.json()["candidates"]]
    ranked = c.post(f"/api/sessions/{new.json()['session_id']}/ranking",
                    json={"order": [[ids[2]], [ids[0]], [ids[1]]]})
    out["new_ranking"] = normalise(_answer(ranked), names)
    return out
